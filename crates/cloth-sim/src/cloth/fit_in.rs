//! The fit-in: where a cloth starts (its garment scaled about the placement centre, or given
//! positions) and the reshaping fit-in that morphs each rest shape from a start shape to its
//! own ([`ClothBuilder::fit_in_from`](super::ClothBuilder::fit_in_from)).

use super::Cloth;
use super::rest::flatten;
use crate::error::{ClothError, bad};
use crate::forces::TriangleRest;
use crate::garments::{Garment, Placement};
use crate::params::ClothParams;
use glam::{DVec2, DVec3};
use snug_numerics::gather::gather3;

/// A reshaping fit-in in progress.
#[derive(Debug)]
pub(super) struct Morph {
    /// What it interpolates.
    pub(super) shapes: MorphShapes,
    /// The progress last applied to the rest shapes (NaN before the first).
    pub(super) applied: f64,
}

/// What a reshaping fit-in interpolates.
#[derive(Debug)]
pub(super) enum MorphShapes {
    /// 3D corners to 3D corners (rest shapes given in 3D, or the garment's own geometry):
    /// both near the body and alike in orientation; each blend is flattened.
    Corners {
        from: Vec<[DVec3; 3]>,
        to: Vec<[DVec3; 3]>,
    },
    /// 3D start corners to a pattern: each start shape is flattened and turned onto its
    /// pattern triangle ([`align_onto`]), then blended in the pattern's plane, so the rest
    /// shape ends on the pattern with warp and weft along the pattern's.
    Planar {
        from: Vec<[DVec2; 3]>,
        to: Vec<[DVec2; 3]>,
    },
}

/// `f` turned and moved to best match `t` in the least-squares sense (2D Procrustes): a morph
/// from `f` to `t` then interpolates two like-oriented shapes, so its material directions
/// (warp, weft) go smoothly to those of `t`. `f` is mirrored first when its handedness differs
/// from `t`'s (a clockwise pattern triangle, e.g. a mirrored UV island: `flatten` always gives
/// counter-clockwise ones), so the blend never passes through zero area; a mirror image is an
/// isometry, so the start metric is kept.
fn align_onto(f: [DVec2; 3], t: [DVec2; 3]) -> [DVec2; 3] {
    let area = |q: [DVec2; 3]| (q[1] - q[0]).perp_dot(q[2] - q[0]);
    let f = if area(f) * area(t) < 0.0 {
        f.map(|p| DVec2::new(-p.x, p.y))
    } else {
        f
    };
    let cf = (f[0] + f[1] + f[2]) / 3.0;
    let ct = (t[0] + t[1] + t[2]) / 3.0;
    let (mut dot, mut cross) = (0.0, 0.0);
    for i in 0..3 {
        let (a, b) = (f[i] - cf, t[i] - ct);
        dot += a.dot(b);
        cross += a.perp_dot(b);
    }
    let rot = DVec2::from_angle(cross.atan2(dot));
    f.map(|p| ct + rot.rotate(p - cf))
}

impl MorphShapes {
    /// From each triangle's start corners `from` to its rest shape: in 3D to the given 3D rest
    /// shapes or the garment's geometry, in the plane to a pattern (`rest_uv`).
    pub(super) fn new(
        from: Vec<[DVec3; 3]>,
        rest_shapes: Option<&[[DVec3; 3]]>,
        g: &Garment,
        rest_uv: &[[DVec2; 3]],
    ) -> Self {
        match (rest_shapes, &g.pattern) {
            (Some(r), _) => MorphShapes::Corners {
                from,
                to: r.to_vec(),
            },
            (None, Some(_)) => MorphShapes::Planar {
                from: from
                    .iter()
                    .zip(rest_uv)
                    .map(|(f, t)| align_onto(flatten(*f), *t))
                    .collect(),
                to: rest_uv.to_vec(),
            },
            (None, None) => MorphShapes::Corners {
                from,
                to: g
                    .triangles
                    .iter()
                    .map(|t| gather3(&g.positions, t))
                    .collect(),
            },
        }
    }
}

/// The start positions: `initial` (checked: one finite position per vertex), else the
/// garment's positions scaled by the fit-in's start scale about the placement centre (a mesh
/// garment without a placement of its own: about its bounding-box centre).
pub(super) fn start_positions(
    g: &Garment,
    params: &ClothParams,
    initial: Option<Vec<DVec3>>,
) -> Result<Vec<DVec3>, ClothError> {
    let n = g.positions.len();
    let s0 = params.rest_scale(0.0);
    let centre = if g.pattern.is_some() || g.placement != Placement::default() {
        g.placement.centre
    } else {
        let (lo, hi) = g.positions.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        0.5 * (lo + hi)
    };
    Ok(match initial {
        Some(x) => {
            if x.len() != n {
                return Err(bad(
                    "initial_positions",
                    format!("{} positions for {n} vertices", x.len()),
                ));
            }
            if let Some(i) = x.iter().position(|p| !p.is_finite()) {
                return Err(ClothError::NonFinitePosition { vertex: i });
            }
            x
        }
        None => g
            .positions
            .iter()
            .map(|p| centre + (*p - centre) * s0)
            .collect(),
    })
}

impl Cloth {
    /// Sets the rest shapes of a reshaping fit-in ([`ClothBuilder::fit_in_from`]) for time `t`.
    pub(super) fn apply_morph(&mut self, t: f64) -> Result<(), ClothError> {
        let Some(m) = &mut self.morph else {
            return Ok(());
        };
        let a = match self.params.fit_in {
            Some(f) if f.duration > 0.0 => (t / f.duration).clamp(0.0, 1.0),
            _ => 1.0,
        };
        if a == m.applied {
            return Ok(());
        }
        let n = match &m.shapes {
            MorphShapes::Corners { from, .. } => from.len(),
            MorphShapes::Planar { from, .. } => from.len(),
        };
        let mut rest = Vec::with_capacity(n);
        for k in 0..n {
            let uv = match &m.shapes {
                MorphShapes::Corners { from, to } => {
                    flatten([0, 1, 2].map(|i| from[k][i].lerp(to[k][i], a)))
                }
                MorphShapes::Planar { from, to } => [0, 1, 2].map(|i| from[k][i].lerp(to[k][i], a)),
            };
            let area = 0.5 * (uv[1] - uv[0]).perp_dot(uv[2] - uv[0]).abs();
            match TriangleRest::new(uv).filter(|_| area > 0.0) {
                Some(r) => rest.push(r),
                None => return Err(ClothError::DegenerateTriangle { index: k, area }),
            }
        }
        self.rest = rest;
        m.applied = a;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ClothBuilder;
    use crate::Fabric;
    use crate::garments;

    /// `initial_positions`: the cloth (and its pins) start there, the rest shape stays the
    /// garment's; a wrong count is an error.
    #[test]
    fn initial_positions_start_there_with_the_garment_rest_shape() {
        let g = garments::rectangle(0.2, 0.2, 0.05, Placement::default()).expect("rectangle");
        let fabric = Fabric::preset("jersey").expect("jersey");
        let start: Vec<DVec3> = g.positions.iter().map(|p| *p * 1.1).collect();
        let cloth = ClothBuilder::new(g.clone(), fabric.clone())
            .initial_positions(start.clone())
            .pin([0])
            .build()
            .expect("build");
        assert_eq!(cloth.x, start);
        assert!(
            cloth.max_strain() > 0.09,
            "stretched by 10 %: {}",
            cloth.max_strain()
        );
        let mut cloth = cloth;
        cloth.step(1.0 / 60.0).expect("step");
        assert_eq!(cloth.x[0], start[0]);
        let short = start[..3].to_vec();
        assert!(
            ClothBuilder::new(g.clone(), fabric.clone())
                .initial_positions(short)
                .build()
                .is_err()
        );
        // Rest shapes 10 % larger than the geometry: no strain at the start.
        let big: Vec<[DVec3; 3]> = g
            .triangles
            .iter()
            .map(|t| t.map(|i| g.positions[i as usize] * 1.1))
            .collect();
        let cloth = ClothBuilder::new(g.clone(), fabric.clone())
            .initial_positions(start)
            .rest_shapes(big.clone())
            .build()
            .expect("build");
        assert!(cloth.max_strain().abs() < 1e-9, "{}", cloth.max_strain());
        // A reshaping fit-in from the start geometry (1.1 × the garment) to rest shapes of 0.8 ×
        // the garment: unstrained at the start, 1.1 / 0.8 − 1 = 37.5 % stretched (held by pins)
        // once the fit-in is over.
        let small: Vec<[DVec3; 3]> = big.iter().map(|c| c.map(|p| p / 1.1 * 0.8)).collect();
        let from: Vec<[DVec3; 3]> = big.clone();
        let params = reshape_params();
        let all: Vec<u32> = (0..g.positions.len() as u32).collect();
        let mut cloth = ClothBuilder::new(g.clone(), fabric.clone())
            .params(params)
            .initial_positions(start_of(&g))
            .rest_shapes(small)
            .fit_in_from(from.clone())
            .pin(all)
            .build()
            .expect("build");
        assert!(cloth.max_strain().abs() < 1e-9, "{}", cloth.max_strain());
        for _ in 0..6 {
            cloth.step(0.01).expect("step");
        }
        assert!(
            (cloth.max_strain() - 0.375).abs() < 1e-9,
            "{}",
            cloth.max_strain()
        );
        assert!(
            ClothBuilder::new(g.clone(), fabric.clone())
                .fit_in_from(from)
                .build()
                .is_err(),
            "fit_in_from without params.fit_in"
        );
        assert!(
            ClothBuilder::new(g, fabric)
                .rest_shapes(big[1..].to_vec())
                .build()
                .is_err()
        );
    }

    /// A pattern panel laid out with its warp along X (so flattening its 3D triangles would
    /// put the weft there), started 20 % longer along the warp and turned a quarter about Y:
    /// unstrained at the start; after the reshaping fit-in, held there, it is 20 % stretched
    /// along the warp and not at all along the weft, i.e. the rest shape went to the
    /// pattern's, warp to warp.
    #[test]
    fn reshaping_fit_in_ends_on_the_pattern_axes() {
        let mut g = garments::rectangle(0.2, 0.1, 0.02, Placement::default()).expect("rectangle");
        let lay = glam::DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2);
        for p in &mut g.positions {
            *p = lay * *p; // warp (was +Y) now along −X, weft along −Y
        }
        let turn = glam::DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
        let start: Vec<DVec3> = g
            .positions
            .iter()
            .map(|p| turn * DVec3::new(1.2 * p.x, p.y, p.z))
            .collect();
        let from: Vec<[DVec3; 3]> = g
            .triangles
            .iter()
            .map(|t| t.map(|i| start[i as usize]))
            .collect();
        let params = reshape_params();
        let all: Vec<u32> = (0..g.positions.len() as u32).collect();
        let fabric = Fabric::preset("cotton").expect("cotton");
        let mut cloth = ClothBuilder::new(g, fabric)
            .params(params)
            .initial_positions(start)
            .fit_in_from(from)
            .pin(all)
            .build()
            .expect("build");
        assert!(cloth.max_strain().abs() < 1e-9, "{}", cloth.max_strain());
        for _ in 0..6 {
            cloth.step(0.01).expect("step");
        }
        for [warp, weft, shear] in cloth.triangle_strains() {
            assert!((warp - 0.2).abs() < 1e-9, "warp {warp}");
            assert!(weft.abs() < 1e-9, "weft {weft}");
            assert!(shear.abs() < 1e-9, "shear {shear}");
        }
    }

    #[test]
    fn align_onto_turns_and_matches_handedness() {
        let t = [DVec2::ZERO, DVec2::new(1.0, 0.0), DVec2::new(0.0, 2.0)];
        let rot = DVec2::from_angle(2.5);
        let f = t.map(|p| rot.rotate(p) + DVec2::new(3.0, -1.0));
        let a = align_onto(f, t);
        for i in 0..3 {
            assert!(a[i].distance(t[i]) < 1e-12, "{a:?}");
        }
        // A mirror image is flipped back to the target's handedness (then turned): the blend
        // of the two never has zero area.
        let m = t.map(|p| DVec2::new(-p.x, p.y) + DVec2::new(0.5, 2.0));
        let a = align_onto(m, t);
        for i in 0..3 {
            assert!(a[i].distance(t[i]) < 1e-12, "{a:?}");
        }
    }

    /// Weightless, with a pure-reshape fit-in of 0.05 s (the morph tests).
    fn reshape_params() -> ClothParams {
        ClothParams {
            fit_in: Some(crate::FitIn {
                initial_scale: 1.0,
                duration: 0.05,
            }),
            gravity: DVec3::ZERO,
            ..ClothParams::default()
        }
    }

    fn start_of(g: &Garment) -> Vec<DVec3> {
        g.positions.iter().map(|p| *p * 1.1).collect()
    }
}
