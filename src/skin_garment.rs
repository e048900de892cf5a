//! Garments built from the body's own skin surface (`GarmentShape::SkinShell`): a bra's band,
//! cups and straps, cut from the skin where they sit.
//!
//! The skin triangles whose rest centroid lies in a part's region are copied, their vertices
//! moved out along the skin's vertex normals by the clearance (the collision-free start). Each
//! triangle's rest shape is its start shape with its lengths across the placement axis
//! shortened by the part's `around` and along the axis by its `along` fraction, so a band is
//! tight around the body and a cup or strap is shorter from top to bottom than the skin under
//! it: stretched over the body, it presses the tissue in and carries it toward its top edge.

use anyhow::{Result, bail};
use cloth_sim::Garment;
use glam::DVec3;
use serde::Deserialize;
use skin_sim::Region;
use std::collections::HashMap;

/// One part of a skin shell (band, cups, straps, …).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShellPart {
    /// Name used in messages (default empty).
    #[serde(default)]
    pub name: String,
    /// The skin triangles it is cut from: those whose rest centroid lies in this region
    /// (`Sphere`, `Box`, `Vertices`, `Union`). A triangle in several parts belongs to the last.
    pub select: Region,
    /// How much shorter than the skin the rest shape is across the placement axis (around the
    /// body), in [0, 0.5) (default 0).
    #[serde(default)]
    pub around: f64,
    /// How much shorter than the skin the rest shape is along the placement axis (top to
    /// bottom), in [0, 0.5) (default 0).
    #[serde(default)]
    pub along: f64,
}

/// A shell cut from the skin, ready for the cloth builder.
#[derive(Clone, Debug)]
pub struct Shell {
    /// The garment: start positions (the skin offset by the clearance) and triangles.
    pub garment: Garment,
    /// Per triangle, its rest shape's three corners.
    pub rest: Vec<[DVec3; 3]>,
    /// Garment vertices over the scene's pin region.
    pub pins: Vec<u32>,
    /// Per part, how many triangles it got.
    pub part_triangles: Vec<usize>,
}

/// Range checks of a shell's fields (before the body is built).
pub fn validate(parts: &[ShellPart], clearance: f64) -> Result<()> {
    if parts.is_empty() {
        bail!("field `garment.shape.parts` is empty: give at least one part (e.g. the band)");
    }
    for (k, p) in parts.iter().enumerate() {
        for (what, v) in [("around", p.around), ("along", p.along)] {
            if !(0.0..0.5).contains(&v) {
                bail!(
                    "field `garment.shape.parts[{k}].{what}` = {v}: use a fraction in [0, 0.5) \
                     (0.1 = rest shape 10 % shorter than the skin)"
                );
            }
        }
    }
    if !(clearance > 0.0 && clearance < 0.05) {
        bail!(
            "field `garment.shape.clearance` = {clearance}: use a gap in (0, 0.05) m (the \
             shell starts this far outside the skin)"
        );
    }
    Ok(())
}

/// Cuts the shell from the skin (`skin` rest positions, `tris` its triangles); `axis` is the
/// placement axis ("up" of the garment). Edges longer than `3 · min_edge` are split and edges
/// shorter than `min_edge` collapsed (a scanned skin's tiny triangles, e.g. at the nipples,
/// would make a stiff, light patch of cloth that contact flings about; its long ones would cut
/// through the curved body between their vertices).
pub fn build(
    parts: &[ShellPart],
    clearance: f64,
    min_edge: f64,
    pin: Option<&Region>,
    skin: &[DVec3],
    tris: &[[u32; 3]],
    axis: DVec3,
) -> Result<Shell> {
    validate(parts, clearance)?;
    let Some(a) = axis.try_normalize() else {
        bail!("field `garment.placement.axis` must be a non-zero finite vector");
    };
    let regions: Vec<Region> = parts.iter().map(|p| p.select.prepared()).collect();
    let label = |k: usize| {
        if parts[k].name.is_empty() {
            format!("`garment.shape.parts[{k}]`")
        } else {
            format!("`garment.shape.parts[{k}]` ({})", parts[k].name)
        }
    };
    // Each triangle's part: the last whose region holds its rest centroid.
    let mut part_of: Vec<Option<usize>> = vec![None; tris.len()];
    let mut count = vec![0usize; parts.len()];
    for (t, tri) in tris.iter().enumerate() {
        let c = tri.iter().map(|&i| skin[i as usize]).sum::<DVec3>() / 3.0;
        if let Some(k) = (0..parts.len())
            .rev()
            .find(|&k| regions[k].contains(c, tri))
        {
            part_of[t] = Some(k);
            count[k] += 1;
        }
    }
    if let Some(k) = (0..parts.len()).find(|&k| count[k] == 0) {
        let (lo, hi) = skin.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(l, h), p| (l.min(*p), h.max(*p)),
        );
        bail!(
            "{} selects no skin triangles (none has its rest centroid in {:?}, or later parts \
             take them all); the skin spans {:?} to {:?} m",
            label(k),
            parts[k].select,
            lo.to_array(),
            hi.to_array()
        );
    }
    // Garment vertices: the selected triangles' skin vertices, moved out along the normals.
    let normals = snug_numerics::mesh::vertex_normals(skin, tris);
    let mut map = vec![u32::MAX; skin.len()];
    let mut x: Vec<DVec3> = Vec::new();
    let mut skin_of: Vec<usize> = Vec::new();
    let mut faces: Vec<([u32; 3], usize)> = Vec::new();
    for (t, tri) in tris.iter().enumerate() {
        let Some(k) = part_of[t] else { continue };
        let g = tri.map(|i| {
            if map[i as usize] == u32::MAX {
                map[i as usize] = x.len() as u32;
                x.push(skin[i as usize] + normals[i as usize] * clearance);
                skin_of.push(i as usize);
            }
            map[i as usize]
        });
        faces.push((g, k));
    }
    trim_ears(&x, &mut faces);
    split_long_edges(&mut x, &mut skin_of, &mut faces, 3.0 * min_edge);
    collapse_short_edges(&mut x, &mut faces, min_edge);
    smooth_outside(&mut x, &faces, skin, tris, clearance)?;
    // Compact: only vertices some triangle still uses.
    let mut remap = vec![u32::MAX; x.len()];
    let mut positions = Vec::new();
    let mut kept_skin = Vec::new();
    let mut triangles = Vec::with_capacity(faces.len());
    let mut rest = Vec::with_capacity(faces.len());
    for (f, k) in &faces {
        let g = f.map(|i| {
            if remap[i as usize] == u32::MAX {
                remap[i as usize] = positions.len() as u32;
                positions.push(x[i as usize]);
                kept_skin.push(skin_of[i as usize]);
            }
            remap[i as usize]
        });
        let corners = g.map(|i| positions[i as usize]);
        // Rest shape: lengths along the axis × (1 − along), across it × (1 − around).
        let o = corners[0];
        let (sa, sx) = (1.0 - parts[*k].along, 1.0 - parts[*k].around);
        rest.push(corners.map(|p| {
            let d = p - o;
            let h = d.dot(a);
            o + a * (h * sa) + (d - a * h) * sx
        }));
        triangles.push(g);
    }
    let pins: Vec<u32> = match pin {
        None => Vec::new(),
        Some(r) => {
            let r = r.prepared();
            let v: Vec<u32> = (0..positions.len())
                .filter(|&i| {
                    let j = kept_skin[i];
                    r.contains(skin[j], &[j as u32; 3])
                })
                .map(|i| i as u32)
                .collect();
            if v.is_empty() {
                bail!(
                    "field `garment.shape.pin` = {r:?} holds no vertex of the shell: put it \
                     over the skin the shell is cut from (e.g. the straps' ends)"
                );
            }
            v
        }
    };
    Ok(Shell {
        garment: Garment {
            name: "skin shell".into(),
            positions,
            pattern: None,
            triangles,
            ..Garment::default()
        },
        rest,
        pins,
        part_triangles: count,
    })
}

/// Relaxes the shell (umbrella smoothing, boundary vertices along the boundary only) and keeps
/// every vertex at least `clearance` outside the skin, so the cloth bridges the skin's small
/// folds (nipples, creases) instead of copying them, and starts collision-free.
fn smooth_outside(
    x: &mut [DVec3],
    faces: &[([u32; 3], usize)],
    skin: &[DVec3],
    tris: &[[u32; 3]],
    clearance: f64,
) -> Result<()> {
    let band = coupling::PrismBand::new(3.0 * clearance + 0.01, 3.0 * clearance + 0.01)?;
    let dph = coupling::Dph::build(skin, tris, band)?;
    let mut edges: HashMap<(u32, u32), usize> = HashMap::new();
    for (f, _) in faces {
        for e in 0..3 {
            let (p, q) = (f[e], f[(e + 1) % 3]);
            *edges.entry((p.min(q), p.max(q))).or_default() += 1;
        }
    }
    let mut boundary = vec![false; x.len()];
    for (&(p, q), &n) in &edges {
        if n == 1 {
            boundary[p as usize] = true;
            boundary[q as usize] = true;
        }
    }
    let mut nbr: Vec<Vec<u32>> = vec![Vec::new(); x.len()];
    let mut pairs: Vec<_> = edges.into_iter().collect();
    pairs.sort_unstable();
    for ((p, q), n) in pairs {
        // Boundary vertices follow their boundary neighbours only.
        if !boundary[p as usize] || n == 1 {
            nbr[p as usize].push(q);
        }
        if !boundary[q as usize] || n == 1 {
            nbr[q as usize].push(p);
        }
    }
    let mut hits = Vec::new();
    for _ in 0..10 {
        let old = x.to_vec();
        for (i, ns) in nbr.iter().enumerate() {
            if ns.is_empty() {
                continue;
            }
            let mean = ns.iter().map(|&j| old[j as usize]).sum::<DVec3>() / ns.len() as f64;
            x[i] = old[i].lerp(mean, 0.5);
        }
        dph.query_batch(x, &mut hits);
        for (p, h) in x.iter_mut().zip(&hits) {
            if let Some(h) = h {
                if h.signed_distance < clearance {
                    *p += h.normal * (clearance - h.signed_distance);
                }
            }
        }
    }
    Ok(())
}

/// Splits edges longer than `max_edge` at their midpoints (both triangles sharing one), longest
/// first, until none is left; new vertices take `skin_of` from the edge's first vertex.
fn split_long_edges(
    x: &mut Vec<DVec3>,
    skin_of: &mut Vec<usize>,
    faces: &mut Vec<([u32; 3], usize)>,
    max_edge: f64,
) {
    if max_edge <= 0.0 {
        return;
    }
    for _pass in 0..12 {
        let edges = edge_triangles(faces);
        let mut long: Vec<(f64, (u32, u32))> = edges
            .keys()
            .map(|&(p, q)| (x[p as usize].distance(x[q as usize]), (p, q)))
            .filter(|e| e.0 > max_edge)
            .collect();
        if long.is_empty() {
            return;
        }
        long.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let mut busy = vec![false; faces.len()];
        let mut added = Vec::new();
        for (_, (p, q)) in long {
            let ts = &edges[&(p, q)];
            if ts.iter().any(|&t| busy[t]) {
                continue;
            }
            let m = x.len() as u32;
            x.push(0.5 * (x[p as usize] + x[q as usize]));
            skin_of.push(skin_of[p as usize]);
            for &t in ts {
                busy[t] = true;
                let (f, k) = faces[t];
                // Rotate so the split edge is f[0]–f[1] (in either direction).
                let e = (0..3)
                    .find(|&e| {
                        let (a, b) = (f[e], f[(e + 1) % 3]);
                        (a, b) == (p, q) || (a, b) == (q, p)
                    })
                    .unwrap_or(0);
                let (a, b, c) = (f[e], f[(e + 1) % 3], f[(e + 2) % 3]);
                faces[t] = ([a, m, c], k);
                added.push(([m, b, c], k));
            }
        }
        faces.extend(added);
    }
}

/// Triangle quality `4√3·area / Σ edge²`: 1 for an equilateral triangle, 0 for a degenerate
/// one.
fn quality(p: [DVec3; 3]) -> f64 {
    let a = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
    let l2 =
        p[0].distance_squared(p[1]) + p[1].distance_squared(p[2]) + p[2].distance_squared(p[0]);
    if l2 > 0.0 {
        4.0 * 3f64.sqrt() * a / l2
    } else {
        0.0
    }
}

/// Drops boundary "ears" (triangles with two edges on the boundary) that stick out as spikes
/// (tip angle below 80°): the jagged teeth of a shell cut from a coarse skin along a region's
/// edge.
fn trim_ears(x: &[DVec3], faces: &mut Vec<([u32; 3], usize)>) {
    for _ in 0..3 {
        let mut edges: HashMap<(u32, u32), usize> = HashMap::new();
        for (f, _) in faces.iter() {
            for e in 0..3 {
                let (p, q) = (f[e], f[(e + 1) % 3]);
                *edges.entry((p.min(q), p.max(q))).or_default() += 1;
            }
        }
        let on_boundary = |p: u32, q: u32| edges.get(&(p.min(q), p.max(q))) == Some(&1);
        let before = faces.len();
        faces.retain(|(f, _)| {
            for e in 0..3 {
                let (tip, b, c) = (f[e], f[(e + 1) % 3], f[(e + 2) % 3]);
                if on_boundary(tip, b) && on_boundary(c, tip) && !on_boundary(b, c) {
                    let (u, v) = (
                        x[b as usize] - x[tip as usize],
                        x[c as usize] - x[tip as usize],
                    );
                    let cos = u.dot(v) / (u.length() * v.length()).max(1e-300);
                    if cos > 80f64.to_radians().cos() {
                        return false;
                    }
                }
            }
            true
        });
        if faces.len() == before {
            return;
        }
    }
}

/// Edge (smaller vertex first) → the triangles of `faces` using it.
fn edge_triangles(faces: &[([u32; 3], usize)]) -> HashMap<(u32, u32), Vec<usize>> {
    let mut edges: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (t, (f, _)) in faces.iter().enumerate() {
        for e in 0..3 {
            let (p, q) = (f[e], f[(e + 1) % 3]);
            edges.entry((p.min(q), p.max(q))).or_default().push(t);
        }
    }
    edges
}

/// Collapses edges shorter than `min_edge` into their midpoint (a boundary vertex stays where
/// it is), shortest first, skipping collapses that would pinch the surface (the link condition),
/// join two boundaries through the interior, or flip a triangle. Removed triangles are dropped
/// from `faces`; unused vertices stay in `x`.
fn collapse_short_edges(x: &mut [DVec3], faces: &mut Vec<([u32; 3], usize)>, min_edge: f64) {
    use std::collections::BTreeSet;
    if min_edge <= 0.0 {
        return;
    }
    for _pass in 0..20 {
        let edges = edge_triangles(faces);
        let mut boundary = vec![false; x.len()];
        for (&(p, q), ts) in &edges {
            if ts.len() == 1 {
                boundary[p as usize] = true;
                boundary[q as usize] = true;
            }
        }
        // Short edges, and the shortest edge of every sliver (quality below 0.3).
        let len = |p: u32, q: u32| x[p as usize].distance(x[q as usize]);
        let mut short: Vec<(f64, u32, u32)> = edges
            .keys()
            .map(|&(p, q)| (len(p, q), p, q))
            .filter(|e| e.0 < min_edge)
            .collect();
        for (f, _) in faces.iter() {
            if quality(f.map(|i| x[i as usize])) < 0.3 {
                let (l, p, q) = (0..3)
                    .map(|e| {
                        let (p, q) = (f[e], f[(e + 1) % 3]);
                        (len(p, q), p.min(q), p.max(q))
                    })
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .unwrap_or((0.0, f[0], f[1]));
                short.push((l, p, q));
            }
        }
        short.sort_by(|a, b| a.0.total_cmp(&b.0).then((a.1, a.2).cmp(&(b.1, b.2))));
        short.dedup();
        if short.is_empty() {
            return;
        }
        let mut touched = vec![false; x.len()];
        let mut dead = vec![false; faces.len()];
        let mut vert_faces: Vec<Vec<usize>> = vec![Vec::new(); x.len()];
        for (t, (f, _)) in faces.iter().enumerate() {
            for &i in f {
                vert_faces[i as usize].push(t);
            }
        }
        let mut collapsed = 0;
        for (_, p, q) in short {
            let (pu, qu) = (p as usize, q as usize);
            if touched[pu] || touched[qu] {
                continue;
            }
            let shared = &edges[&(p, q)];
            let is_boundary_edge = shared.len() == 1;
            if boundary[pu] && boundary[qu] && !is_boundary_edge {
                continue;
            }
            // Link condition: the common neighbours are exactly the shared triangles' apexes.
            let ring = |v: usize| -> BTreeSet<u32> {
                vert_faces[v]
                    .iter()
                    .flat_map(|&t| faces[t].0)
                    .filter(|&w| w as usize != v)
                    .collect()
            };
            let (ring_p, ring_q) = (ring(pu), ring(qu));
            let common = ring_p.intersection(&ring_q).count();
            if common != shared.len() {
                continue;
            }
            let target = match (boundary[pu], boundary[qu]) {
                (true, false) => x[pu],
                (false, true) => x[qu],
                _ => 0.5 * (x[pu] + x[qu]),
            };
            // No remaining triangle around p or q may flip or collapse.
            let ok = vert_faces[pu].iter().chain(&vert_faces[qu]).all(|&t| {
                if shared.contains(&t) {
                    return true;
                }
                let f = faces[t].0;
                let old = f.map(|i| x[i as usize]);
                let new = f.map(|i| {
                    if i == p || i == q {
                        target
                    } else {
                        x[i as usize]
                    }
                });
                let n0 = (old[1] - old[0]).cross(old[2] - old[0]);
                let n1 = (new[1] - new[0]).cross(new[2] - new[0]);
                n1.dot(n0) > 0.2 * n0.length() * n1.length()
            });
            if !ok {
                continue;
            }
            x[pu] = target;
            for &t in shared {
                dead[t] = true;
            }
            for &t in &vert_faces[qu] {
                for i in faces[t].0.iter_mut() {
                    if *i == q {
                        *i = p;
                    }
                }
            }
            for v in ring_p.into_iter().chain(ring_q) {
                touched[v as usize] = true;
            }
            touched[pu] = true;
            touched[qu] = true;
            collapsed += 1;
        }
        let mut t = 0;
        faces.retain(|_| {
            t += 1;
            !dead[t - 1]
        });
        if collapsed == 0 {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A closed box-shaped cylinder of `n` × `m` quads around +Y (radius 0.1, height 0.2).
    fn cylinder(n: usize, m: usize) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let mut x = Vec::new();
        for j in 0..=m {
            for i in 0..n {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                x.push(DVec3::new(
                    0.1 * t.cos(),
                    0.2 * j as f64 / m as f64,
                    0.1 * t.sin(),
                ));
            }
        }
        let id = |i: usize, j: usize| (j * n + i % n) as u32;
        let mut tris = Vec::new();
        for j in 0..m {
            for i in 0..n {
                tris.push([id(i, j), id(i, j + 1), id(i + 1, j)]);
                tris.push([id(i + 1, j), id(i, j + 1), id(i + 1, j + 1)]);
            }
        }
        (x, tris)
    }

    fn part(select: Region, around: f64, along: f64) -> ShellPart {
        ShellPart {
            name: "band".into(),
            select,
            around,
            along,
        }
    }

    #[test]
    fn a_band_is_offset_and_shorter_around() {
        let (x, tris) = cylinder(24, 8);
        let band = Region::Box {
            min: [-1.0, 0.05, -1.0],
            max: [1.0, 0.15, 1.0],
        };
        let s = build(
            &[part(band, 0.1, 0.0)],
            0.005,
            0.0,
            None,
            &x,
            &tris,
            DVec3::Y,
        )
        .expect("shell");
        assert_eq!(s.part_triangles, vec![24 * 2 * 4]);
        assert_eq!(s.rest.len(), s.garment.triangles.len());
        // Every vertex 5 mm outside the skin (the normals of a cylinder point radially; the
        // rim's are tilted, so allow a little less there).
        for p in &s.garment.positions {
            let r = (p.x * p.x + p.z * p.z).sqrt();
            assert!(r > 0.1 + 0.004 && r < 0.1 + 0.0051, "{r}");
        }
        // Rest shapes: horizontal edges 10 % shorter, vertical ones unchanged.
        for (t, r) in s.garment.triangles.iter().zip(&s.rest) {
            for e in 0..3 {
                let d0 = s.garment.positions[t[(e + 1) % 3] as usize]
                    - s.garment.positions[t[e] as usize];
                let d1 = r[(e + 1) % 3] - r[e];
                assert!((d1.y - d0.y).abs() < 1e-12);
                let (h0, h1) = (d0.with_y(0.0).length(), d1.with_y(0.0).length());
                assert!((h1 - 0.9 * h0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn bad_input_is_named() {
        let (x, tris) = cylinder(12, 4);
        let nowhere = Region::Sphere {
            centre: [0.0, 5.0, 0.0],
            radius: 0.1,
        };
        let e = build(
            &[part(Region::All, 0.1, 0.0), part(nowhere.clone(), 0.0, 0.1)],
            0.005,
            0.0,
            None,
            &x,
            &tris,
            DVec3::Y,
        )
        .expect_err("empty part")
        .to_string();
        assert!(
            e.contains("parts[1]") && e.contains("no skin triangles"),
            "{e}"
        );
        let e = build(
            &[part(Region::All, 0.1, 0.0)],
            0.005,
            0.0,
            Some(&nowhere),
            &x,
            &tris,
            DVec3::Y,
        )
        .expect_err("empty pin")
        .to_string();
        assert!(e.contains("garment.shape.pin"), "{e}");
        for (around, clearance) in [(0.6, 0.005), (-0.1, 0.005), (0.1, 0.0)] {
            assert!(validate(&[part(Region::All, around, 0.0)], clearance).is_err());
        }
        assert!(validate(&[], 0.005).is_err());
        assert!(
            build(
                &[part(Region::All, 0.1, 0.0)],
                0.005,
                0.0,
                None,
                &x,
                &tris,
                DVec3::ZERO
            )
            .is_err()
        );
        // A pin over the shell holds its vertices.
        let bottom = Region::Box {
            min: [-1.0, -0.01, -1.0],
            max: [1.0, 0.01, 1.0],
        };
        let s = build(
            &[part(Region::All, 0.1, 0.0)],
            0.005,
            0.0,
            Some(&bottom),
            &x,
            &tris,
            DVec3::Y,
        )
        .expect("shell");
        assert_eq!(s.pins.len(), 12);
    }

    /// Remeshing: a shell cut from a coarse skin (26 mm edges) with `min_edge` 5 mm has its
    /// long edges split (none above 3 · min_edge, before smoothing), keeps every vertex at least
    /// the clearance outside the faceted skin, and a later part takes its triangles from an
    /// earlier one.
    #[test]
    fn remeshed_shell_is_finer_and_outside() {
        let (x, tris) = cylinder(24, 8);
        let band = Region::Box {
            min: [-1.0, 0.05, -1.0],
            max: [1.0, 0.15, 1.0],
        };
        let front = Region::Box {
            min: [-1.0, 0.05, 0.05],
            max: [1.0, 0.15, 1.0],
        };
        let parts = [part(band.clone(), 0.1, 0.0), part(front, 0.0, 0.2)];
        let coarse = build(&parts, 0.005, 0.0, None, &x, &tris, DVec3::Y).expect("coarse");
        let fine = build(&parts, 0.005, 0.005, None, &x, &tris, DVec3::Y).expect("fine");
        assert!(coarse.part_triangles[1] > 0);
        assert_eq!(
            coarse.part_triangles.iter().sum::<usize>(),
            coarse.garment.triangles.len()
        );
        assert!(fine.garment.triangles.len() > 4 * coarse.garment.triangles.len());
        let p = &fine.garment.positions;
        let longest = fine
            .garment
            .triangles
            .iter()
            .flat_map(|t| {
                (0..3).map(move |e| p[t[e] as usize].distance(p[t[(e + 1) % 3] as usize]))
            })
            .fold(0.0, f64::max);
        assert!(longest < 0.02, "{longest}");
        // The facets of the skin are 0.1·cos(π/24) from the axis.
        let facet = 0.1 * (std::f64::consts::PI / 24.0).cos();
        for q in p {
            let r = (q.x * q.x + q.z * q.z).sqrt();
            assert!(r >= facet + 0.005 - 1e-9, "{r}");
        }
        assert_eq!(fine.rest.len(), fine.garment.triangles.len());
    }
}
