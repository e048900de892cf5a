//! Garment shells from OBJ files fitted to the body (`GarmentShape::FittedObj`): midpoint
//! subdivision, clipping to a height range, and starting the shell outside the skin.

use anyhow::{Result, bail};
use cloth_sim::Garment;
use coupling::{Dph, PrismBand};
use glam::{DVec2, DVec3};
use serde::Serialize;
use std::collections::HashMap;

/// How a [`crate::scene::GarmentShape::FittedObj`] shell was put on the body.
#[derive(Clone, Copy, Debug, Serialize, PartialEq, Default)]
pub struct ShellFit {
    /// Shell vertices after subdivision (before clipping).
    pub vertices: usize,
    /// Vertices that started inside the skin or closer to it than `clearance_m`, pushed out
    /// along the skin's normal.
    pub pushed_out: usize,
    /// Largest such push, m.
    pub max_push_m: f64,
    /// The clearance they were pushed to, m.
    pub clearance_m: f64,
    /// Smallest signed distance of a shell vertex to the skin before the push, m (negative:
    /// inside); `None` if no vertex lies within the search band.
    pub min_distance_before_m: Option<f64>,
    /// Rest scale of the metric at the end of the fit-in (`(1 − tightness) × size_factor`).
    pub rest_scale: f64,
}

/// Splits every triangle into four at its edge midpoints, `levels` times. Pattern
/// coordinates are interpolated; garments with seams are refused (a split seam edge would
/// leave its midpoint unsewn).
pub fn subdivide(mut g: Garment, levels: u32) -> Result<Garment> {
    if levels == 0 {
        return Ok(g);
    }
    if !g.seams.is_empty() {
        bail!(
            "`garment.shape.subdivide`: the garment has {} seam pairs; only seamless shells \
             can be subdivided",
            g.seams.len()
        );
    }
    for _ in 0..levels {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut tris = Vec::with_capacity(4 * g.triangles.len());
        for t in &g.triangles {
            let mut m = [0u32; 3];
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                let key = (a.min(b), a.max(b));
                m[e] = *mid.entry(key).or_insert_with(|| {
                    let i = g.positions.len() as u32;
                    let pa = g.positions[a as usize];
                    let pb = g.positions[b as usize];
                    g.positions.push(0.5 * (pa + pb));
                    if let Some(p) = g.pattern.as_mut() {
                        let uv: DVec2 = 0.5 * (p[a as usize] + p[b as usize]);
                        p.push(uv);
                    }
                    i
                });
            }
            tris.push([t[0], m[0], m[2]]);
            tris.push([m[0], t[1], m[1]]);
            tris.push([m[2], m[1], t[2]]);
            tris.push([m[0], m[1], m[2]]);
        }
        g.triangles = tris;
    }
    Ok(g)
}

/// Moves every shell vertex that lies inside the skin, or closer to it than `clearance`, out
/// to `clearance` along the normal of its closest skin triangle (three passes, for vertices
/// near a crease whose push brings them close to a neighbouring triangle). Vertices more than
/// 5 cm inside the skin are an error (the shell does not belong to this body).
pub fn push_outside(
    g: &mut Garment,
    skin: &[DVec3],
    skin_tris: &[[u32; 3]],
    clearance: f64,
) -> Result<ShellFit> {
    let band = PrismBand::new((4.0 * clearance).max(0.01), 0.05)?;
    let dph = Dph::build(skin, skin_tris, band)?;
    let mut hits = Vec::new();
    dph.query_batch(&g.positions, &mut hits);
    let min_before = hits
        .iter()
        .flatten()
        .map(|h| h.signed_distance)
        .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d))));
    let mut moved = vec![false; g.positions.len()];
    let start = g.positions.clone();
    for _ in 0..3 {
        dph.query_batch(&g.positions, &mut hits);
        let mut any = false;
        for (i, h) in hits.iter().enumerate() {
            if let Some(h) = h {
                if h.signed_distance < clearance - 1e-9 {
                    g.positions[i] = h.point + h.normal * clearance;
                    moved[i] = true;
                    any = true;
                }
            }
        }
        if !any {
            break;
        }
    }
    // Deep vertices are outside the band (no hit) but were never close: check the start.
    let max_push = (0..g.positions.len())
        .filter(|&i| moved[i])
        .map(|i| g.positions[i].distance(start[i]))
        .fold(0.0, f64::max);
    if max_push > 0.05 {
        bail!(
            "`garment.shape`: a shell vertex had to move {max_push:.3} m to get outside the \
             skin; the shell does not fit this body"
        );
    }
    Ok(ShellFit {
        vertices: g.positions.len(),
        pushed_out: moved.iter().filter(|&&m| m).count(),
        max_push_m: max_push,
        clearance_m: clearance,
        min_distance_before_m: min_before,
        rest_scale: 1.0,
    })
}

/// Keeps the triangles whose vertices all lie in `[below, above]` along the placement axis
/// (from its centre; `None`: unbounded) and the vertices they use; seams and pins are
/// remapped. A range that keeps no triangle is an error naming the fields.
pub fn clip_range(g: Garment, below: Option<f64>, above: Option<f64>) -> Result<Garment> {
    if below.is_none() && above.is_none() {
        return Ok(g);
    }
    if let (Some(b), Some(a)) = (below, above) {
        if b >= a {
            bail!(
                "`garment.clip_below` = {b} m is not below `garment.clip_above` = {a} m: \
                 nothing would be kept"
            );
        }
    }
    let ax = g.placement.axis.normalize_or_zero();
    let c = g.placement.centre;
    let keep_v: Vec<bool> = g
        .positions
        .iter()
        .map(|p| {
            let h = (*p - c).dot(ax);
            below.is_none_or(|b| h >= b) && above.is_none_or(|a| h <= a)
        })
        .collect();
    let tris: Vec<[u32; 3]> = g
        .triangles
        .iter()
        .copied()
        .filter(|t| t.iter().all(|&i| keep_v[i as usize]))
        .collect();
    if tris.is_empty() {
        let f = |o: Option<f64>| o.map_or("None".to_string(), |v| format!("{v} m"));
        bail!(
            "`garment.clip_below` = {} / `garment.clip_above` = {} (along the placement axis \
             from centre {:?}) remove the whole garment: no triangle lies in that range",
            f(below),
            f(above),
            c
        );
    }
    let mut map = vec![u32::MAX; g.positions.len()];
    let mut positions = Vec::new();
    let mut pattern = g.pattern.as_ref().map(|_| Vec::new());
    for t in &tris {
        for &i in t {
            if map[i as usize] == u32::MAX {
                map[i as usize] = positions.len() as u32;
                positions.push(g.positions[i as usize]);
                if let (Some(out), Some(src)) = (pattern.as_mut(), g.pattern.as_ref()) {
                    out.push(src[i as usize]);
                }
            }
        }
    }
    let remap = |i: u32| map[i as usize];
    Ok(Garment {
        triangles: tris.iter().map(|t| t.map(remap)).collect(),
        seams: g
            .seams
            .iter()
            .filter(|s| s.iter().all(|&i| map[i as usize] != u32::MAX))
            .map(|s| s.map(remap))
            .collect(),
        suggested_pins: g
            .suggested_pins
            .iter()
            .map(|&i| map[i as usize])
            .filter(|&i| i != u32::MAX)
            .collect(),
        positions,
        pattern,
        ..g
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use cloth_sim::Placement;
    use cloth_sim::garments::{self, TubeSize};

    fn tube() -> Garment {
        let pl = Placement {
            centre: DVec3::new(0.0, 1.0, 0.0),
            axis: DVec3::Y,
        };
        let size = TubeSize {
            top_circumference: 0.7,
            bottom_circumference: 1.0,
            length: 0.4,
        };
        garments::tube(size, 0.05, pl).expect("tube")
    }

    #[test]
    fn clip_range_keeps_the_band_and_rejects_empty_ranges() {
        let g = tube();
        let n0 = g.positions.len();
        let c = clip_range(g, Some(-0.3), Some(-0.1)).expect("clip");
        assert!(c.positions.len() < n0 && !c.positions.is_empty());
        assert!(
            c.positions
                .iter()
                .all(|p| p.y >= 0.7 - 1e-12 && p.y <= 0.9 + 1e-12)
        );
        let n = c.positions.len() as u32;
        assert!(c.triangles.iter().flatten().all(|&i| i < n));
        // above the garment's top: nothing left, and the message names the fields
        let e = clip_range(tube(), Some(0.1), None).expect_err("empty");
        assert!(e.to_string().contains("clip_below"), "{e}");
        let e = clip_range(tube(), None, Some(-0.5)).expect_err("empty");
        assert!(e.to_string().contains("clip_above"), "{e}");
        // a range between two vertex rows keeps no whole triangle
        assert!(clip_range(tube(), Some(-0.201), Some(-0.199)).is_err());
        // an inverted range
        let e = clip_range(tube(), Some(-0.1), Some(-0.3)).expect_err("inverted");
        assert!(e.to_string().contains("not below"), "{e}");
    }

    #[test]
    fn subdivision_quadruples_triangles_and_keeps_the_area() {
        let mut g = tube();
        g.seams.clear();
        let area = |g: &Garment| {
            g.triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|i| g.positions[i as usize]);
                    0.5 * (b - a).cross(c - a).length()
                })
                .sum::<f64>()
        };
        let (t0, a0) = (g.triangles.len(), area(&g));
        let s = subdivide(g, 2).expect("subdivide");
        assert_eq!(s.triangles.len(), 16 * t0);
        assert!((area(&s) - a0).abs() < 1e-9 * a0);
        assert_eq!(s.pattern.as_ref().map(Vec::len), Some(s.positions.len()));
        assert!(
            subdivide(tube(), 1).is_err(),
            "a tube with seams is refused"
        );
    }

    #[test]
    fn push_outside_moves_only_the_vertices_too_close() {
        // skin: the plane y = 0 (two triangles, normal +Y)
        let skin = [
            DVec3::new(-1.0, 0.0, -1.0),
            DVec3::new(1.0, 0.0, -1.0),
            DVec3::new(1.0, 0.0, 1.0),
            DVec3::new(-1.0, 0.0, 1.0),
        ];
        let tris = [[0, 2, 1], [0, 3, 2]];
        let mut g = Garment::from_mesh(
            "patch",
            snug_numerics::mesh::TriMesh {
                positions: vec![
                    DVec3::new(0.0, 0.01, 0.0),
                    DVec3::new(0.1, -0.003, 0.0),
                    DVec3::new(0.0, 0.0005, 0.1),
                ],
                triangles: vec![[0, 1, 2]],
            },
        );
        let fit = push_outside(&mut g, &skin, &tris, 0.0015).expect("push");
        assert_eq!(fit.pushed_out, 2);
        assert!((g.positions[1].y - 0.0015).abs() < 1e-12);
        assert!((g.positions[2].y - 0.0015).abs() < 1e-12);
        assert_eq!(g.positions[0], DVec3::new(0.0, 0.01, 0.0));
        assert!((fit.max_push_m - 0.0045).abs() < 1e-12);
        assert!((fit.min_distance_before_m.expect("hit") + 0.003).abs() < 1e-12);
    }
}
