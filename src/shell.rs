//! Garment shells from OBJ files fitted to the body (`GarmentShape::FittedObj`): midpoint
//! subdivision, clipping to a height range, and starting the shell outside the skin.

use anyhow::{Result, bail};
use cloth_sim::Garment;
use coupling::{Dph, PrismBand};
use glam::{DVec2, DVec3};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashMap;

/// How a garment was started on the body: a [`crate::scene::GarmentShape::FittedObj`] shell,
/// or a procedural garment with `garment.start_on_body`.
#[derive(Clone, Copy, Debug, Serialize, PartialEq, Default)]
pub struct ShellFit {
    /// Shell vertices after subdivision (before clipping).
    pub vertices: usize,
    /// Vertices that started inside the skin and were moved out along the ray from their
    /// ring centre (`start_on_body` only; 0 for a shell).
    pub pushed_along_rays: usize,
    /// `start_on_body` only: the largest ratio of a start edge's length to its final rest
    /// length (pattern × size factor), i.e. how far the body stretches the garment at the end
    /// of the fit-in if it stayed put; the fit-in reshapes from the start shape to that.
    pub start_stretch_max: Option<f64>,
    /// Vertices that started inside the skin or closer to it than `clearance_m`, pushed out
    /// along the skin's normal (for `start_on_body`: moved after the ray pass, by the normal
    /// pushes, the crease pushes or the seam closing).
    pub pushed_out: usize,
    /// Largest such push, m (for `start_on_body`: the largest total move of a vertex).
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
                    if g.centres.len() + 1 == g.positions.len() {
                        let c = 0.5 * (g.centres[a as usize] + g.centres[b as usize]);
                        g.centres.push(c);
                    }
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
/// 5 cm inside the skin are an error naming `field` (the garment does not belong to this
/// body).
pub fn push_outside(
    g: &mut Garment,
    skin: &[DVec3],
    skin_tris: &[[u32; 3]],
    clearance: f64,
    field: &str,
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
            "`{field}`: a garment vertex had to move {max_push:.3} m to get outside the skin; \
             the garment does not fit this body"
        );
    }
    Ok(ShellFit {
        vertices: g.positions.len(),
        pushed_along_rays: 0,
        start_stretch_max: None,
        pushed_out: moved.iter().filter(|&&m| m).count(),
        max_push_m: max_push,
        clearance_m: clearance,
        min_distance_before_m: min_before,
        rest_scale: 1.0,
    })
}

/// Möller–Trumbore: the ray parameter `t` and barycentrics `(u, v, w)` of the ray's
/// intersection with the plane of triangle `tri`, or `None` if it runs parallel to it.
fn ray_triangle(origin: DVec3, dir: DVec3, [a, b, c]: [DVec3; 3]) -> Option<(f64, [f64; 3])> {
    let (e1, e2) = (b - a, c - a);
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-14 {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - a;
    let u = s.dot(p) * inv;
    let q = s.cross(e1);
    let v = dir.dot(q) * inv;
    Some((e2.dot(q) * inv, [u, v, 1.0 - u - v]))
}

/// The crossings `t > 0` of the ray with the skin, ascending; `None` when the ray passes
/// within a relative 1e-7 of a triangle's edge or vertex (where counting the crossings of the
/// triangles sharing it is not reliable).
fn ray_crossings_exact(
    origin: DVec3,
    dir: DVec3,
    skin: &[DVec3],
    skin_tris: &[[u32; 3]],
) -> Option<Vec<f64>> {
    const NEAR: f64 = 1e-7;
    let mut ts = Vec::new();
    for tri in skin_tris {
        let Some((t, bary)) = ray_triangle(origin, dir, tri.map(|i| skin[i as usize])) else {
            continue;
        };
        let inside = bary.iter().all(|&x| x >= -NEAR);
        if !inside || t <= 0.0 {
            continue;
        }
        if bary.iter().any(|&x| x < NEAR) {
            return None;
        }
        ts.push(t);
    }
    ts.sort_by(f64::total_cmp);
    Some(ts)
}

/// Where the ray `origin + t·dir` (`dir` unit) crosses the skin, `t > 0`, ascending. A ray
/// that grazes an edge or a vertex is re-cast, tilted by 1e-4 rad about a fixed set of axes
/// (deterministic), so that each crossing counts once; the direction used is returned.
fn ray_crossings(
    origin: DVec3,
    dir: DVec3,
    skin: &[DVec3],
    skin_tris: &[[u32; 3]],
) -> (DVec3, Vec<f64>) {
    let (e1, e2) = dir.any_orthonormal_pair();
    let tilts = [
        DVec3::ZERO,
        e1,
        e2,
        -e1,
        -e2,
        (e1 + e2) * std::f64::consts::FRAC_1_SQRT_2,
    ];
    let mut d = dir;
    for tilt in tilts {
        d = (dir + 1e-4 * tilt).normalize();
        if let Some(ts) = ray_crossings_exact(origin, d, skin, skin_tris) {
            return (d, ts);
        }
    }
    // Grazing every way (not seen in practice): count along the last tilt, half-open.
    let mut ts: Vec<f64> = skin_tris
        .iter()
        .filter_map(|tri| ray_triangle(origin, d, tri.map(|i| skin[i as usize])))
        .filter(|&(t, [u, v, w])| t > 0.0 && (0.0..1.0).contains(&u) && v >= 0.0 && w > 0.0)
        .map(|(t, _)| t)
        .collect();
    ts.sort_by(f64::total_cmp);
    (d, ts)
}

/// Starts a procedural garment on the body from the inside out: every vertex inside the skin
/// (an odd number of skin crossings beyond it along the ray from its ring centre,
/// [`Garment::centres`], through it) moves out along that ray to `clearance` beyond the first
/// crossing; then every vertex still inside or closer than `clearance` goes out along the skin
/// normal ([`push_outside`]), and so does every edge or triangle whose midpoint is (an edge
/// across a crease); seam partners pushed apart meet at their mean. Returns the fit. A push
/// longer than 10 cm is an error (the garment is not on this part of the body).
pub fn start_on_body(
    g: &mut Garment,
    skin: &[DVec3],
    skin_tris: &[[u32; 3]],
    clearance: f64,
    size_factor: f64,
) -> Result<ShellFit> {
    if g.centres.len() != g.positions.len() {
        bail!(
            "`garment.start_on_body`: garment `{}` has no ring centres to push it out from; it \
             applies to the procedural Band, Tube, Trousers and Bra",
            g.name
        );
    }
    let Some(pattern) = g.pattern.clone() else {
        bail!(
            "`garment.start_on_body`: garment `{}` has no pattern",
            g.name
        );
    };
    let original = g.positions.clone();
    let moved: Vec<Option<(DVec3, f64)>> = g
        .positions
        .par_iter()
        .zip(&g.centres)
        .map(|(&p, &c)| {
            let r = p - c;
            let len = r.length();
            if len < 1e-9 {
                return None;
            }
            let (dir, ts) = ray_crossings(c, r / len, skin, skin_tris);
            let beyond: Vec<f64> = ts.into_iter().filter(|&t| t > len).collect();
            if beyond.len() % 2 == 1 {
                let to = c + dir * (beyond[0] + clearance);
                Some((to, to.distance(p)))
            } else {
                None
            }
        })
        .collect();
    let mut pushed = 0;
    for (i, m) in moved.iter().enumerate() {
        if let Some((to, d)) = m {
            if *d > 0.1 {
                bail!(
                    "`garment.start_on_body`: garment vertex {i} at {:.3?} m would move {d:.3} m \
                     to get outside the skin; the garment is not on this part of the body \
                     (check `garment.placement` and the sizes)",
                    g.positions[i].to_array()
                );
            }
            g.positions[i] = *to;
            pushed += 1;
        }
    }
    let after_rays = g.positions.clone();
    // Seam partners pushed onto different surfaces (a crotch seam's two inner arcs onto the
    // two thighs) meet again at their mean; after the second normal push coincident partners
    // stay coincident (the push depends on the position only).
    const FIELD: &str = "garment.start_on_body";
    close_seams(g);
    push_outside(g, skin, skin_tris, clearance, FIELD)?;
    push_spans_outside(g, skin, skin_tris, clearance)?;
    close_seams(g);
    push_outside(g, skin, skin_tris, clearance, FIELD)?;
    // Every vertex must end outside the skin, none moved absurdly far in total.
    let band = PrismBand::new((4.0 * clearance).max(0.01), 0.05)?;
    let dph = Dph::build(skin, skin_tris, band)?;
    let mut hits = Vec::new();
    dph.query_batch(&g.positions, &mut hits);
    if let Some((i, d)) = hits
        .iter()
        .enumerate()
        .filter_map(|(i, h)| h.map(|h| (i, h.signed_distance)))
        .find(|&(_, d)| d < 0.0)
    {
        bail!(
            "`{FIELD}`: garment vertex {i} is still {:.4} m inside the skin after the pushes; \
             the garment does not fit this part of the body (check `garment.placement` and the \
             sizes)",
            -d
        );
    }
    if let Some((i, d)) = g
        .positions
        .iter()
        .zip(&original)
        .map(|(p, q)| p.distance(*q))
        .enumerate()
        .find(|&(_, d)| d > 0.15)
    {
        bail!(
            "`{FIELD}`: garment vertex {i} had to move {d:.3} m in all to get outside the \
             skin; the garment is not on this part of the body (check `garment.placement` \
             and the sizes)"
        );
    }
    let mut scale: f64 = 1.0;
    for t in &g.triangles {
        for e in 0..3 {
            let (a, b) = (t[e] as usize, t[(e + 1) % 3] as usize);
            let rest = pattern[a].distance(pattern[b]) * size_factor;
            if rest > 1e-12 {
                scale = scale.max(g.positions[a].distance(g.positions[b]) / rest);
            }
        }
    }
    // Closest approach before any push (the first normal push's own figure is after the rays).
    dph.query_batch(&original, &mut hits);
    let min_before = hits
        .iter()
        .flatten()
        .map(|h| h.signed_distance)
        .reduce(f64::min);
    let near = clearance + 0.01;
    if !hits.iter().flatten().any(|h| h.signed_distance < near) {
        let mut after = Vec::new();
        dph.query_batch(&g.positions, &mut after);
        if !after.iter().flatten().any(|h| h.signed_distance < near) {
            bail!(
                "`{FIELD}`: no vertex of garment `{}` comes within {near:.3} m of the skin (the \
                 clearance plus 1 cm); it is not on the body (check `garment.placement` and the \
                 sizes)",
                g.name
            );
        }
    }
    let moved_by = |from: &[DVec3]| {
        g.positions
            .iter()
            .zip(from)
            .filter(|(p, q)| p.distance(**q) > 1e-12)
            .count()
    };
    Ok(ShellFit {
        vertices: g.positions.len(),
        pushed_along_rays: pushed,
        start_stretch_max: Some(scale),
        pushed_out: moved_by(&after_rays),
        max_push_m: g
            .positions
            .iter()
            .zip(&original)
            .map(|(p, q)| p.distance(*q))
            .fold(0.0, f64::max),
        clearance_m: clearance,
        min_distance_before_m: min_before,
        rest_scale: size_factor,
    })
}

/// Moves every group of vertices joined by seams to the group's mean position.
fn close_seams(g: &mut Garment) {
    let moves = cloth_sim::garments::seam_closing_moves(&g.positions, &g.seams);
    for (p, d) in g.positions.iter_mut().zip(moves) {
        *p += d;
    }
}

/// Moves the vertices of every cloth edge and triangle whose midpoint or centroid (the
/// contact's subdivision points) lies inside the skin or nearer than `clearance` (an edge
/// bridging a crease, e.g. across the crotch) out along the skin normal there, each vertex by
/// the largest push any of its edges or triangles asks for; up to four passes.
fn push_spans_outside(
    g: &mut Garment,
    skin: &[DVec3],
    skin_tris: &[[u32; 3]],
    clearance: f64,
) -> Result<()> {
    let band = PrismBand::new((4.0 * clearance).max(0.01), 0.05)?;
    let dph = Dph::build(skin, skin_tris, band)?;
    let mut spans: Vec<Vec<u32>> = g.triangles.iter().map(|t| t.to_vec()).collect();
    let mut edges: Vec<(u32, u32)> = g
        .triangles
        .iter()
        .flat_map(|t| (0..3).map(move |e| (t[e].min(t[(e + 1) % 3]), t[e].max(t[(e + 1) % 3]))))
        .collect();
    edges.sort_unstable();
    edges.dedup();
    spans.extend(edges.iter().map(|&(a, b)| vec![a, b]));
    let (mut points, mut hits) = (Vec::new(), Vec::new());
    for _ in 0..4 {
        points.clear();
        points.extend(
            spans.iter().map(|s| {
                s.iter().map(|&i| g.positions[i as usize]).sum::<DVec3>() / s.len() as f64
            }),
        );
        dph.query_batch(&points, &mut hits);
        let mut push = vec![DVec3::ZERO; g.positions.len()];
        let mut any = false;
        for (s, h) in spans.iter().zip(&hits) {
            if let Some(h) = h {
                if h.signed_distance < clearance - 1e-9 {
                    let d = h.normal * (clearance - h.signed_distance);
                    for &i in s {
                        if d.length_squared() > push[i as usize].length_squared() {
                            push[i as usize] = d;
                        }
                    }
                    any = true;
                }
            }
        }
        if !any {
            break;
        }
        for (i, d) in push.iter().enumerate() {
            if *d != DVec3::ZERO {
                g.positions[i] += *d;
            }
        }
    }
    Ok(())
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
    let mut centres = Vec::new();
    if g.centres.len() == g.positions.len() {
        centres = vec![DVec3::ZERO; positions.len()];
        for (old, &new) in map.iter().enumerate() {
            if new != u32::MAX {
                centres[new as usize] = g.centres[old];
            }
        }
    }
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
        centres,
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

    /// `clip_below` alone keeps the part above and remaps seams and pattern coordinates; a
    /// height above the garment's top keeps nothing.
    #[test]
    fn clip_below_keeps_the_part_above_and_remaps_seams() {
        let g = tube();
        let (n0, s0) = (g.positions.len(), g.seams.len());
        let c = clip_range(g, Some(-0.2), None).expect("clip");
        assert!(c.positions.len() < n0 && !c.positions.is_empty());
        assert!(c.positions.iter().all(|p| p.y >= 0.8 - 1e-12));
        assert!(c.seams.len() < s0 && !c.seams.is_empty());
        let n = c.positions.len() as u32;
        assert!(
            c.triangles
                .iter()
                .flatten()
                .chain(c.seams.iter().flatten())
                .all(|&i| i < n)
        );
        assert_eq!(c.pattern.as_ref().map(Vec::len), Some(c.positions.len()));
        assert!(clip_range(tube(), Some(0.5), None).is_err());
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

    /// A closed elliptic cylinder (semi-axes 0.12 × 0.08 m, y in [0.8, 1.2], capped),
    /// outward-facing triangles.
    fn elliptic_body() -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let (na, rings) = (48u32, 9u32);
        let mut p = Vec::new();
        for j in 0..rings {
            let y = 0.8 + 0.4 * f64::from(j) / f64::from(rings - 1);
            for i in 0..na {
                let th = std::f64::consts::TAU * f64::from(i) / f64::from(na);
                p.push(DVec3::new(0.12 * th.cos(), y, 0.08 * th.sin()));
            }
        }
        let (bottom, top) = (p.len() as u32, p.len() as u32 + 1);
        p.push(DVec3::new(0.0, 0.8, 0.0));
        p.push(DVec3::new(0.0, 1.2, 0.0));
        let mut t = Vec::new();
        for j in 0..rings - 1 {
            for i in 0..na {
                let (a, b) = (j * na + i, j * na + (i + 1) % na);
                let (c, d) = (a + na, b + na);
                t.push([a, c, b]);
                t.push([b, c, d]);
            }
        }
        for i in 0..na {
            let k = (i + 1) % na;
            t.push([bottom, i, k]);
            t.push([top, (rings - 1) * na + k, (rings - 1) * na + i]);
        }
        // outward: positive enclosed volume
        let vol: f64 = t
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| p[i as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum();
        assert!(vol > 0.0, "{vol}");
        (p, t)
    }

    #[test]
    fn ray_crossings_count_a_closed_body_twice() {
        let (skin, tris) = elliptic_body();
        // through two vertices of the ring at y = 1 (x = ±0.12): re-cast, two crossings
        let c = DVec3::new(-0.5, 1.0, 0.0);
        let (_, ts) = ray_crossings(c, DVec3::X, &skin, &tris);
        assert_eq!(ts.len(), 2, "{ts:?}");
        assert!(
            (ts[0] - 0.38).abs() < 1e-5 && (ts[1] - 0.62).abs() < 1e-5,
            "{ts:?}"
        );
        // from inside: one crossing, also exactly through a vertex of the top rim (a vertex
        // that is the first corner of none of its triangles) and along a shared edge
        let o = DVec3::new(0.0, 1.0, 0.0);
        let (_, inside) = ray_crossings(o, DVec3::Z, &skin, &tris);
        assert_eq!(inside.len(), 1);
        assert!((inside[0] - 0.08).abs() < 1e-3, "{inside:?}");
        let rim = skin[8 * 48];
        let (_, ts) = ray_crossings(o, (rim - o).normalize(), &skin, &tris);
        assert_eq!(ts.len(), 1, "through the rim vertex: {ts:?}");
        let mid = 0.5 * (skin[4 * 48] + skin[4 * 48 + 1]);
        let (_, ts) = ray_crossings(o, (mid - o).normalize(), &skin, &tris);
        assert_eq!(ts.len(), 1, "through a shared edge: {ts:?}");
        // missing the body: none
        assert!(
            ray_crossings(DVec3::new(0.0, 2.0, 0.0), DVec3::X, &skin, &tris)
                .1
                .is_empty()
        );
    }

    /// A band generated inside the body (radius 6 cm in a 12 × 8 cm ellipse) is moved out
    /// along its rays to `clearance` off the skin, stays closed, and reports its start
    /// stretch; a mesh garment (no ring centres) is refused.
    #[test]
    fn start_on_body_moves_a_band_out_along_its_rays() {
        let (skin, tris) = elliptic_body();
        let pl = Placement {
            centre: DVec3::new(0.0, 1.0, 0.0),
            axis: DVec3::Y,
        };
        let mut g = garments::band(0.45, 0.04, 0.01, 0.06, pl).expect("band");
        let centres = g.centres.clone();
        let fit = start_on_body(&mut g, &skin, &tris, 0.003, 1.0).expect("start");
        assert_eq!(fit.pushed_along_rays, g.positions.len());
        let band = PrismBand::new(0.02, 0.05).expect("band");
        let dph = Dph::build(&skin, &tris, band).expect("dph");
        for (i, (p, c)) in g.positions.iter().zip(&centres).enumerate() {
            let h = dph.query(*p).expect("near the skin");
            assert!(h.signed_distance > 0.003 - 1e-6, "vertex {i}: {h:?}");
            assert!(h.signed_distance < 0.006, "vertex {i}: {h:?}");
            // still on its ray from the ring centre (y unchanged, direction kept)
            assert!((p.y - c.y).abs() < 1e-3, "vertex {i}");
        }
        assert!(g.max_seam_gap(&g.positions) < 1e-12);
        // The ellipse's perimeter (0.634 m) over the band's 0.45 m: about 1.4.
        let s = fit.start_stretch_max.expect("stretch");
        assert!((1.3..1.8).contains(&s), "{s}");
        // no ring centres
        let mut mesh = Garment::from_mesh(
            "patch",
            snug_numerics::mesh::TriMesh {
                positions: vec![DVec3::ZERO, DVec3::X, DVec3::Y],
                triangles: vec![[0, 1, 2]],
            },
        );
        let e = start_on_body(&mut mesh, &skin, &tris, 0.003, 1.0).expect_err("no centres");
        assert!(e.to_string().contains("start_on_body"), "{e}");
        // far from the body: the push limit names the vertex
        let far = Placement {
            centre: DVec3::new(0.0, 1.0, 0.0),
            axis: DVec3::Y,
        };
        let mut tiny = garments::band(0.05, 0.02, 0.01, 0.005, far).expect("band");
        let e = start_on_body(&mut tiny, &skin, &tris, 0.003, 1.0).expect_err("too far");
        assert!(e.to_string().contains("garment vertex"), "{e}");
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
        let fit = push_outside(&mut g, &skin, &tris, 0.0015, "garment.shape").expect("push");
        assert_eq!(fit.pushed_out, 2);
        assert!((g.positions[1].y - 0.0015).abs() < 1e-12);
        assert!((g.positions[2].y - 0.0015).abs() < 1e-12);
        assert_eq!(g.positions[0], DVec3::new(0.0, 0.01, 0.0));
        assert!((fit.max_push_m - 0.0045).abs() < 1e-12);
        assert!((fit.min_distance_before_m.expect("hit") + 0.003).abs() < 1e-12);
    }
}
