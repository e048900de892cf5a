//! The bra: a chest band and two cup patches sewn to its top edge.

use super::panels::{Panels, divisions, ring_point};
use super::{Garment, Placement};
use crate::error::{ClothError, bad, positive};
use glam::DVec2;
use std::f64::consts::{PI, TAU};

/// Sizes of a bra, m.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct BraSize {
    /// Underbust (band) rest circumference.
    pub underbust: f64,
    /// Band width along the axis.
    pub band_width: f64,
    /// Width of each cup's base (sewn to the band's top edge).
    pub cup_width: f64,
    /// Height of each cup patch at its centre.
    pub cup_height: f64,
}

/// A bra: a chest band (closed by a back seam) and two cup patches whose bottom edges are sewn
/// to the band's top edge either side of a centre gore. The cups are flat pattern patches
/// (no darts), placed bulging forward. Suggested pins: each cup's top (strap points) and the
/// band's back centre.
pub fn bra(size: BraSize, resolution: f64, placement: Placement) -> Result<Garment, ClothError> {
    let (a, e1, e2) = placement.frame()?;
    positive("cup_width", size.cup_width)?;
    positive("cup_height", size.cup_height)?;
    let mut nu = divisions("underbust", size.underbust, resolution, 16)?;
    nu += (4 - nu % 4) % 4;
    let nv = divisions("band_width", size.band_width, resolution, 1)?;
    let r = size.underbust / TAU;
    let du = size.underbust / nu as f64;
    let nc = ((size.cup_width / du).round() as usize).max(2);
    let gore = 1usize;
    if 2 * (nc + gore) > nu / 2 {
        return Err(bad(
            "cup_width",
            format!(
                "two cups of {} m plus the centre gore do not fit on the front half of a {} m band",
                size.cup_width, size.underbust
            ),
        ));
    }
    let nh = divisions("cup_height", size.cup_height, resolution, 2)?;
    let mut p = Panels::default();
    let mut seams = Vec::new();
    let bottom = placement.centre - a * 0.5 * size.band_width;
    let gb = p.grid(nu, nv, |i, j| {
        let v = size.band_width * j as f64 / nv as f64;
        let t = i as f64 / nu as f64;
        (
            DVec2::new(size.underbust * t, v),
            ring_point(bottom + a * v, e1, e2, r, t),
            bottom + a * v,
        )
    })?;
    seams.extend((0..=nv).map(|j| [gb.at(0, j), gb.at(nu, j)]));
    let front = nu / 2;
    let mut pins = vec![gb.at(0, nv / 2)];
    let top = bottom + a * size.band_width;
    let depth = 0.45 * size.cup_height;
    for start in [front + gore, front - gore - nc] {
        let gc = p.grid(nc, nh, |k, j| {
            let s = k as f64 / nc as f64;
            let t = j as f64 / nh as f64;
            let profile = 1.0 - 0.6 * (2.0 * s - 1.0).powi(2);
            let hgt = size.cup_height * t * profile;
            let uv = DVec2::new(size.cup_width * (s - 0.5), hgt);
            let tt = (start as f64 + s * nc as f64) / nu as f64;
            let base = ring_point(top, e1, e2, r, tt);
            let radial = (base - top).normalize_or_zero();
            let bulge = depth * (PI * t).sin() * profile;
            (
                uv,
                base + a * (0.8 * hgt) + radial * bulge,
                top + a * (0.8 * hgt),
            )
        })?;
        for k in 0..=nc {
            seams.push([gc.at(k, 0), gb.at(start + k, nv)]);
        }
        pins.push(gc.at(nc / 2, nh));
    }
    Ok(p.finish("bra", seams, pins, placement))
}
