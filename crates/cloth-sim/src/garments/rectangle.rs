//! The flat rectangular panel.

use super::panels::{Panels, divisions};
use super::{Garment, Placement};
use crate::error::ClothError;
use glam::DVec2;

/// A flat rectangular panel `width × height` in the plane of `e1` (across) and the axis (up),
/// centred at `placement.centre`; suggested pins are the two top corners.
pub fn rectangle(
    width: f64,
    height: f64,
    resolution: f64,
    placement: Placement,
) -> Result<Garment, ClothError> {
    let (a, e1, _) = placement.frame()?;
    let nu = divisions("width", width, resolution, 1)?;
    let nv = divisions("height", height, resolution, 1)?;
    let mut p = Panels::default();
    let g = p.grid(nu, nv, |i, j| {
        let u = width * i as f64 / nu as f64;
        let v = height * j as f64 / nv as f64;
        let pos = placement.centre + e1 * (u - 0.5 * width) + a * (v - 0.5 * height);
        (DVec2::new(u, v), pos, pos)
    })?;
    let pins = vec![g.at(0, nv), g.at(nu, nv)];
    Ok(p.finish("rectangle", Vec::new(), pins, placement))
}
