//! The tube or skirt: one conical panel sewn closed along a back seam.

use super::panels::{Grid, Panels, divisions, ring_point};
use super::{Garment, Placement};
use crate::error::{ClothError, positive};
use glam::{DVec2, DVec3};
use std::f64::consts::TAU;

/// Sizes of a tube or skirt (a truncated cone), m.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct TubeSize {
    /// Circumference of the top (waist) edge.
    pub top_circumference: f64,
    /// Circumference of the bottom (hem) edge.
    pub bottom_circumference: f64,
    /// Length along the axis.
    pub length: f64,
}

/// One conical tube panel of a generated garment (a tube, a trouser yoke or leg).
#[derive(Clone, Copy, Debug)]
pub(super) struct TubePanel {
    /// Centre of the top ring, m.
    pub(super) top: DVec3,
    /// How far the ring centres shift per metre down (a leg leaning out; zero for a straight
    /// tube).
    pub(super) lean: DVec3,
    /// The placement's frame `(axis, e1, e2)` ([`Placement::frame`]).
    pub(super) frame: (DVec3, DVec3, DVec3),
    /// The cone's sizes.
    pub(super) size: TubeSize,
    /// Columns around the ring.
    pub(super) nu: usize,
    /// Target edge length, m (sets the rows along the length).
    pub(super) resolution: f64,
}

/// Adds one conical tube panel (top at `tp.top`, hanging down the axis) to `p`, seam at the
/// back (its pairs added to `seams`).
pub(super) fn add_tube(
    p: &mut Panels,
    seams: &mut Vec<[u32; 2]>,
    tp: &TubePanel,
) -> Result<Grid, ClothError> {
    let TubePanel {
        top,
        lean,
        frame,
        size,
        nu,
        resolution,
    } = *tp;
    positive("top_circumference", size.top_circumference)?;
    positive("bottom_circumference", size.bottom_circumference)?;
    let nv = divisions("length", size.length, resolution, 1)?;
    let (a, e1, e2) = frame;
    // The pattern is the cone's exact development (an annular sector; a rectangle for a
    // cylinder), so the 3D cone is the unstrained rest shape: a trapezoid pattern would stretch
    // the slant by sqrt(1 + (Δr/length)²) and bow the waist and hem edges.
    let (r_top, r_bot) = (
        size.top_circumference / TAU,
        size.bottom_circumference / TAU,
    );
    let slant = (size.length * size.length + (r_bot - r_top).powi(2)).sqrt();
    let dr = r_bot - r_top;
    let g = p.grid(nu, nv, |i, j| {
        let f = j as f64 / nv as f64; // 0 at the hem, 1 at the top
        let c =
            size.bottom_circumference + (size.top_circumference - size.bottom_circumference) * f;
        let t = i as f64 / nu as f64;
        let uv = if dr.abs() < 1e-9 * slant {
            DVec2::new((t - 0.5) * c, f * slant)
        } else {
            // distance from the cone's apex along the slant: ρ = r·slant/|Δr|; the sector angle
            // is 2π·|Δr|/slant at every height
            let rho = (c / TAU) * slant / dr.abs();
            let th = (t - 0.5) * TAU * dr.abs() / slant;
            let sign = if dr > 0.0 { -1.0 } else { 1.0 };
            DVec2::new(rho * th.sin(), sign * rho * th.cos())
        };
        let ring = top + (lean - a) * (1.0 - f) * size.length;
        (uv, ring_point(ring, e1, e2, c / TAU, t), ring)
    })?;
    seams.extend((0..=nv).map(|j| [g.at(0, j), g.at(nu, j)]));
    Ok(g)
}

/// A tube or skirt: one conical panel sewn closed along a back seam, its top ring centred at
/// `placement.centre`, hanging down the axis. Suggested pins: four points of the top ring.
pub fn tube(size: TubeSize, resolution: f64, placement: Placement) -> Result<Garment, ClothError> {
    let frame = placement.frame()?;
    let nu = divisions(
        "top_circumference",
        size.top_circumference.max(size.bottom_circumference),
        resolution,
        6,
    )?;
    let mut p = Panels::default();
    let mut seams = Vec::new();
    let tp = TubePanel {
        top: placement.centre,
        lean: DVec3::ZERO,
        frame,
        size,
        nu,
        resolution,
    };
    let g = add_tube(&mut p, &mut seams, &tp)?;
    let nv = (p.pos.len() / (nu + 1)) - 1;
    let pins = (0..4).map(|k| g.at(k * nu / 4, nv)).collect();
    Ok(p.finish("tube", seams, pins, placement))
}
