//! The band: a strip wrapped once around the axis and closed by a seam.

use super::panels::{Panels, divisions};
use super::{Garment, Placement};
use crate::error::{ClothError, positive};
use glam::DVec2;
use std::f64::consts::{PI, TAU};

/// A band (bracelet, belt, waistband): a strip of rest circumference `circumference` and
/// width `width`, wrapped once around the axis at `radius` and closed by a seam (its two short
/// edges coincide initially). No suggested pins.
pub fn band(
    circumference: f64,
    width: f64,
    resolution: f64,
    radius: f64,
    placement: Placement,
) -> Result<Garment, ClothError> {
    positive("radius", radius)?;
    let (a, e1, e2) = placement.frame()?;
    let nu = divisions("circumference", circumference, resolution, 6)?;
    let nv = divisions("width", width, resolution, 1)?;
    let mut p = Panels::default();
    let g = p.grid(nu, nv, |i, j| {
        let u = circumference * i as f64 / nu as f64;
        let v = width * j as f64 / nv as f64;
        let th = -PI / 2.0 + TAU * i as f64 / nu as f64;
        let ring = placement.centre + a * (v - 0.5 * width);
        let pos = ring + radius * (th.cos() * e1 + th.sin() * e2);
        (DVec2::new(u, v), pos, ring)
    })?;
    let seams = (0..=nv).map(|j| [g.at(0, j), g.at(nu, j)]).collect();
    Ok(p.finish("band", seams, Vec::new(), placement))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolution_controls_vertex_count() {
        let pl = Placement::default();
        let a = band(0.2, 0.03, 0.01, 0.035, pl).expect("band");
        let b = band(0.2, 0.03, 0.005, 0.035, pl).expect("band");
        assert!(
            b.vertex_count() > 3 * a.vertex_count(),
            "{} {}",
            a.vertex_count(),
            b.vertex_count()
        );
        assert!(band(0.2, 0.03, -1.0, 0.035, pl).is_err());
        assert!(band(0.2, f64::NAN, 0.01, 0.035, pl).is_err());
    }
}
