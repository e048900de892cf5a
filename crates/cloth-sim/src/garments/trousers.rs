//! Trousers: a yoke tube and two leg tubes, sewn at the hip and the crotch.

use super::panels::{Panels, divisions};
use super::seams::seam_closing_moves;
use super::tube::{TubePanel, TubeSize, add_tube};
use super::{Garment, Placement};
use crate::error::{ClothError, bad, positive};
use glam::DVec3;
use std::f64::consts::TAU;

/// Sizes of a pair of trousers, m.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct TrousersSize {
    /// Waist circumference (top edge).
    pub waist: f64,
    /// Hip circumference (bottom of the yoke, where the legs start).
    pub hip: f64,
    /// Thigh circumference (top of each leg).
    pub thigh: f64,
    /// Hem circumference (bottom of each leg).
    pub hem: f64,
    /// Rise: waist to crotch, along the axis.
    pub rise: f64,
    /// Inseam: leg length, crotch to hem.
    pub inseam: f64,
    /// Distance between the two legs' centres at the crotch (default: the legs' top rings
    /// side by side, `max(hip / 2π, thigh / π)`); set it to the body's, e.g. for legs apart.
    #[cfg_attr(feature = "serde", serde(default))]
    pub leg_spacing: Option<f64>,
    /// How far each leg leans out from the axis, degrees (default 0: legs parallel; an A-pose
    /// figure's legs lean out a few degrees). Only the 3D start shape leans; the pattern is
    /// the same.
    #[cfg_attr(feature = "serde", serde(default))]
    pub leg_splay_deg: f64,
}

/// Trousers: a yoke tube (waist → hip) and two leg tubes (thigh → hem). Each leg's top ring is
/// sewn to half of the yoke's bottom ring (outer arc) and to the other leg (inner arc: the
/// crotch seam). Legs sit at ±e1. Suggested pins: four points of the waist.
pub fn trousers(
    size: TrousersSize,
    resolution: f64,
    placement: Placement,
) -> Result<Garment, ClothError> {
    let frame = placement.frame()?;
    let (a, e1, _) = frame;
    positive("hip", size.hip)?;
    positive("thigh", size.thigh)?;
    positive("rise", size.rise)?;
    if let Some(s) = size.leg_spacing {
        positive("leg_spacing", s)?;
    }
    if !size.leg_splay_deg.is_finite() || size.leg_splay_deg.abs() >= 45.0 {
        return Err(bad(
            "leg_splay_deg",
            format!(
                "{} degrees; a leg may lean at most 45 degrees from the axis",
                size.leg_splay_deg
            ),
        ));
    }
    let mut nu = divisions("hip", size.hip.max(size.waist), resolution, 8)?;
    nu += nu % 2;
    let half = nu / 2;
    let du = size.hip / nu as f64;
    let m = ((size.thigh / du).round() as usize).max(half + 2);
    let mut p = Panels::default();
    let mut seams = Vec::new();
    let yoke = TubeSize {
        top_circumference: size.waist,
        bottom_circumference: size.hip,
        length: size.rise,
    };
    let yoke = TubePanel {
        top: placement.centre,
        lean: DVec3::ZERO,
        frame,
        size: yoke,
        nu,
        resolution,
    };
    let gy = add_tube(&mut p, &mut seams, &yoke)?;
    let ny = p.pos.len() / (nu + 1) - 1;
    let leg = TubeSize {
        top_circumference: size.thigh,
        bottom_circumference: size.hem,
        length: size.inseam,
    };
    let leg_top = placement.centre - a * size.rise;
    let off = e1
        * size
            .leg_spacing
            .map_or((0.5 * size.hip / TAU).max(size.thigh / TAU), |s| 0.5 * s);
    let lean = e1 * size.leg_splay_deg.to_radians().tan();
    let n0 = p.pos.len();
    let leg = TubePanel {
        top: leg_top + off,
        lean,
        frame,
        size: leg,
        nu: m,
        resolution,
    };
    let ga = add_tube(&mut p, &mut seams, &leg)?;
    let nl = (p.pos.len() - n0) / (m + 1) - 1;
    let gb = add_tube(
        &mut p,
        &mut seams,
        &TubePanel {
            top: leg_top - off,
            lean: -lean,
            ..leg
        },
    )?;
    // Outer arcs to the yoke's bottom ring (row 0 of the yoke is its hem).
    for k in 0..=half {
        seams.push([ga.at(k, nl), gy.at(k, 0)]);
        seams.push([gb.at(m - half + k, nl), gy.at(half + k, 0)]);
    }
    // Crotch seam: A's inner arc (front → back) to B's inner arc (front → back).
    for t in 0..=(m - half) {
        seams.push([ga.at(half + t, nl), gb.at(m - half - t, nl)]);
    }
    // Close the seams in the start shape: the yoke's bottom ring lies on the legs' outer arcs
    // and the two inner arcs meet between the legs. Every seam group moves to its mean; the
    // move fades out linearly up the yoke (to the waist) and down each leg (to the hem), so the
    // garment starts sewn (the pattern, i.e. the rest shape, is unchanged).
    let delta = seam_closing_moves(&p.pos, &seams);
    let yoke_moves: Vec<DVec3> = (0..=nu).map(|i| delta[gy.at(i, 0) as usize]).collect();
    for j in 0..=ny {
        let w = 1.0 - j as f64 / ny as f64;
        for (i, d) in yoke_moves.iter().enumerate() {
            p.pos[gy.at(i, j) as usize] += *d * w;
        }
    }
    for g in [ga, gb] {
        let moves: Vec<DVec3> = (0..=m).map(|k| delta[g.at(k, nl) as usize]).collect();
        for j in 0..=nl {
            let w = j as f64 / nl as f64;
            for (k, d) in moves.iter().enumerate() {
                p.pos[g.at(k, j) as usize] += *d * w;
            }
        }
    }
    let pins = (0..4).map(|k| gy.at(k * nu / 4, ny)).collect();
    Ok(p.finish("trousers", seams, pins, placement))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::garments::{band, tube};

    fn trousers_size(leg_spacing: Option<f64>, leg_splay_deg: f64) -> TrousersSize {
        TrousersSize {
            waist: 0.7,
            hip: 0.9,
            thigh: 0.5,
            hem: 0.3,
            rise: 0.28,
            inseam: 0.4,
            leg_spacing,
            leg_splay_deg,
        }
    }

    /// Every ring vertex lies in its ring's plane (perpendicular to the axis through its
    /// centre) at the ring's radius; the trouser legs' centres sit at ±leg_spacing / 2 at the
    /// crotch and lean out by `leg_splay_deg` (the crotch and hem rows only: the rows next to
    /// the yoke are moved to close the seams).
    #[test]
    fn ring_centres_are_the_rings_axes() {
        let pl = Placement::default();
        let b = band(0.3, 0.04, 0.01, 0.05, pl).expect("band");
        for (p, c) in b.positions.iter().zip(&b.centres) {
            assert!(((*p - *c).length() - 0.05).abs() < 1e-12);
            assert!((*p - *c).dot(DVec3::Y).abs() < 1e-12);
        }
        let t = tube(
            TubeSize {
                top_circumference: 0.6,
                bottom_circumference: 0.9,
                length: 0.4,
            },
            0.02,
            pl,
        )
        .expect("tube");
        for (p, c) in t.positions.iter().zip(&t.centres) {
            assert!((*p - *c).dot(DVec3::Y).abs() < 1e-12);
            assert!(c.x.abs() < 1e-12 && c.z.abs() < 1e-12);
            let r = (*p - *c).length();
            assert!((0.6 / TAU - 1e-9..=0.9 / TAU + 1e-9).contains(&r), "{r}");
        }
        let (spacing, splay) = (0.24, 10.0_f64);
        let g = trousers(trousers_size(Some(spacing), splay), 0.02, pl).expect("trousers");
        let crotch = -0.28;
        let hem = crotch - 0.4;
        let leg_centres: Vec<DVec3> = g
            .centres
            .iter()
            .copied()
            .filter(|c| c.x.abs() > 1e-9)
            .collect();
        assert!(!leg_centres.is_empty());
        for c in &leg_centres {
            // on one of the two leaning axes
            let expect = 0.5 * spacing + (crotch - c.y) * splay.to_radians().tan();
            assert!((c.x.abs() - expect).abs() < 1e-9, "{c:?}");
        }
        let at_hem = leg_centres
            .iter()
            .filter(|c| (c.y - hem).abs() < 1e-9)
            .count();
        assert!(at_hem > 0);
        // Hem rings are untouched by the seam closing: at the leg's hem radius.
        for (p, c) in g.positions.iter().zip(&g.centres) {
            if (c.y - hem).abs() < 1e-9 {
                assert!(((*p - *c).length() - 0.3 / TAU).abs() < 1e-9);
            }
        }
        assert!(g.max_seam_gap(&g.positions) < 1e-12, "starts sewn");
        // The default: legs side by side, parallel.
        let d = trousers(trousers_size(None, 0.0), 0.02, pl).expect("trousers");
        let xs: Vec<f64> = d
            .centres
            .iter()
            .map(|c| c.x.abs())
            .filter(|&x| x > 1e-9)
            .collect();
        let want = (0.5 * 0.9 / TAU).max(0.5 / TAU);
        assert!(xs.iter().all(|x| (x - want).abs() < 1e-9), "{want}");
        assert!(trousers(trousers_size(Some(-0.1), 0.0), 0.02, pl).is_err());
        assert!(trousers(trousers_size(None, 50.0), 0.02, pl).is_err());
        assert!(trousers(trousers_size(None, f64::NAN), 0.02, pl).is_err());
    }
}
