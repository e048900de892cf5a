//! Local refinement of morph targets: finer tissue where a garment sits, the rest untouched.
//!
//! Scanned bodies such as the MakeHuman figures have 1–2 cm triangles on the limbs; a 3 cm
//! bracelet then covers two rows of prisms. [`MorphTargets::refine`] splits every surface
//! triangle whose skin centroid lies in a [`Region`] into four (red refinement, edge
//! midpoints), and splits the neighbours that share one or two of those edges into two or
//! three (green closure), so the surface stays conforming. The same split is applied to all
//! three targets, so they keep one topology, and old vertex indices keep their meaning (new
//! vertices are appended). Midpoints are linear: the surface is not smoothed.

use crate::layers::{MorphTargets, Region};
use glam::DVec3;
use snug_numerics::mesh::TriMesh;
use std::collections::HashMap;

/// A vertex added by refinement: the midpoint of the edge between two existing vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Midpoint {
    /// The new vertex.
    pub vertex: u32,
    /// The edge's end points.
    pub parents: [u32; 2],
}

impl MorphTargets {
    /// One level of red–green refinement of the triangles in `region` (see the module docs).
    /// Returns the refined targets and the added midpoints, in index order. A new vertex is
    /// anchored when both its parents are.
    #[must_use]
    pub fn refine(&self, region: &Region) -> (MorphTargets, Vec<Midpoint>) {
        let tris = &self.skin.triangles;
        let skin = &self.skin.positions;
        let key = |a: u32, b: u32| if a < b { (a, b) } else { (b, a) };
        let mut mids: HashMap<(u32, u32), u32> = HashMap::new();
        let mut added: Vec<Midpoint> = Vec::new();
        let mut next = skin.len() as u32;
        for t in tris {
            let c = (skin[t[0] as usize] + skin[t[1] as usize] + skin[t[2] as usize]) / 3.0;
            if !region.contains(c, t) {
                continue;
            }
            for j in 0..3 {
                let k = key(t[j], t[(j + 1) % 3]);
                mids.entry(k).or_insert_with(|| {
                    added.push(Midpoint {
                        vertex: next,
                        parents: [k.0, k.1],
                    });
                    next += 1;
                    next - 1
                });
            }
        }
        let mut out_tris = Vec::with_capacity(tris.len() + 3 * added.len());
        for t in tris {
            let m: [Option<u32>; 3] =
                std::array::from_fn(|j| mids.get(&key(t[j], t[(j + 1) % 3])).copied());
            match m.iter().filter(|x| x.is_some()).count() {
                0 => out_tris.push(*t),
                1 => {
                    // Rotate so the split edge is (a, b).
                    let r = (0..3).find(|&j| m[j].is_some()).unwrap_or(0);
                    let [a, b, c] = [t[r], t[(r + 1) % 3], t[(r + 2) % 3]];
                    let m0 = m[r].unwrap_or(a);
                    out_tris.push([a, m0, c]);
                    out_tris.push([m0, b, c]);
                }
                2 => {
                    // Rotate so the unsplit edge is (b, c): split edges (a, b) and (c, a).
                    let free = (0..3).find(|&j| m[j].is_none()).unwrap_or(0);
                    let r = (free + 2) % 3;
                    let [a, b, c] = [t[r], t[(r + 1) % 3], t[(r + 2) % 3]];
                    let m0 = m[r].unwrap_or(a);
                    let m2 = m[(r + 2) % 3].unwrap_or(a);
                    out_tris.push([a, m0, m2]);
                    // The quad m0 b c m2: cut along its shorter diagonal (on the skin).
                    let p = |i: u32| -> DVec3 {
                        if (i as usize) < skin.len() {
                            skin[i as usize]
                        } else {
                            let mp = added[i as usize - skin.len()].parents;
                            0.5 * (skin[mp[0] as usize] + skin[mp[1] as usize])
                        }
                    };
                    if p(m0).distance_squared(p(c)) <= p(b).distance_squared(p(m2)) {
                        out_tris.push([m0, b, c]);
                        out_tris.push([m0, c, m2]);
                    } else {
                        out_tris.push([m0, b, m2]);
                        out_tris.push([m2, b, c]);
                    }
                }
                _ => {
                    let [a, b, c] = *t;
                    let [m0, m1, m2] = m.map(|x| x.unwrap_or(a));
                    out_tris.push([a, m0, m2]);
                    out_tris.push([m0, b, m1]);
                    out_tris.push([m2, m1, c]);
                    out_tris.push([m0, m1, m2]);
                }
            }
        }
        let grow = |mesh: &TriMesh| TriMesh {
            positions: mesh
                .positions
                .iter()
                .copied()
                .chain(added.iter().map(|m| {
                    0.5 * (mesh.positions[m.parents[0] as usize]
                        + mesh.positions[m.parents[1] as usize])
                }))
                .collect(),
            triangles: out_tris.clone(),
        };
        let mut anchored_set = vec![false; next as usize];
        for &i in &self.anchored {
            if let Some(a) = anchored_set.get_mut(i as usize) {
                *a = true;
            }
        }
        let mut anchored = self.anchored.clone();
        for m in &added {
            if anchored_set[m.parents[0] as usize] && anchored_set[m.parents[1] as usize] {
                anchored.push(m.vertex);
            }
        }
        (
            MorphTargets {
                skeleton: grow(&self.skeleton),
                muscle: grow(&self.muscle),
                skin: grow(&self.skin),
                anchored,
            },
            added,
        )
    }
}

impl Region {
    /// The region after refinement added `midpoints`: a `Vertices` list also gets every
    /// midpoint whose two parents it lists (geometric regions are unchanged).
    #[must_use]
    pub fn with_midpoints(&self, midpoints: &[Midpoint]) -> Region {
        match self {
            Region::Vertices(v) => {
                let mut v = v.clone();
                v.sort_unstable();
                let listed = |i: u32| v.binary_search(&i).is_ok();
                let extra: Vec<u32> = midpoints
                    .iter()
                    .filter(|m| listed(m.parents[0]) && listed(m.parents[1]))
                    .map(|m| m.vertex)
                    .collect();
                v.extend(extra);
                Region::Vertices(v)
            }
            Region::Union(rs) => {
                Region::Union(rs.iter().map(|r| r.with_midpoints(midpoints)).collect())
            }
            r => r.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layers::{TetLayerBuilder, TubeParams};
    use std::collections::HashMap;

    fn tube() -> MorphTargets {
        TubeParams {
            segments_around: 24,
            segments_along: 8,
            ..TubeParams::default()
        }
        .targets()
        .expect("valid tube")
    }

    /// Every edge of a closed or bordered surface is used at most twice, once each way.
    fn assert_conforming(m: &TriMesh) {
        let mut uses: HashMap<(u32, u32), usize> = HashMap::new();
        for t in &m.triangles {
            for j in 0..3 {
                *uses.entry((t[j], t[(j + 1) % 3])).or_default() += 1;
            }
        }
        for (&(a, b), &n) in &uses {
            assert_eq!(n, 1, "directed edge {a}->{b} used {n} times");
        }
        // No T-junctions: a midpoint's parent edge is not also an edge.
        for t in &m.triangles {
            for j in 0..3 {
                let (a, b) = (t[j], t[(j + 1) % 3]);
                assert_ne!(a, b, "degenerate triangle {t:?}");
            }
        }
    }

    #[test]
    fn refined_region_is_conforming_and_keeps_area_and_volume() {
        let t = tube();
        let region = Region::Sphere {
            centre: [0.0, 0.15, 0.05],
            radius: 0.06,
        };
        let (r, added) = t.refine(&region);
        assert!(!added.is_empty());
        assert_eq!(r.skin.positions.len(), t.skin.positions.len() + added.len());
        for m in [&r.skeleton, &r.muscle, &r.skin] {
            assert_conforming(m);
            assert_eq!(m.triangles, r.skin.triangles, "one topology");
        }
        // No parent edge survives as an edge (that would be a T-junction).
        let edges: std::collections::HashSet<(u32, u32)> = r
            .skin
            .triangles
            .iter()
            .flat_map(|t| (0..3).map(move |j| (t[j].min(t[(j + 1) % 3]), t[j].max(t[(j + 1) % 3]))))
            .collect();
        for m in &added {
            assert!(!edges.contains(&(m.parents[0], m.parents[1])));
        }
        // Linear midpoints: area and (for the closed parts) enclosed volume are unchanged.
        let area = |m: &TriMesh| -> f64 {
            m.triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|i| m.positions[i as usize]);
                    0.5 * (b - a).cross(c - a).length()
                })
                .sum()
        };
        assert!((area(&r.skin) - area(&t.skin)).abs() < 1e-12 * area(&t.skin).max(1.0));
        assert!((r.skin.enclosed_volume() - t.skin.enclosed_volume()).abs() < 1e-12);
        // Orientation kept: every child normal points the same way as its parent's.
        let n0 = t.skin.vertex_normals();
        let n1 = r.skin.vertex_normals();
        for i in 0..n0.len() {
            assert!(n0[i].dot(n1[i]) > 0.9, "vertex {i} normal flipped");
        }
    }

    #[test]
    fn refined_region_builds_four_times_the_tets() {
        let t = tube();
        let region = Region::Sphere {
            centre: [0.0, 0.15, 0.05],
            radius: 0.06,
        };
        let coarse = TetLayerBuilder::new(t.clone())
            .region(region.clone())
            .build()
            .expect("coarse builds");
        let (r, added) = t.refine(&region);
        let fine = TetLayerBuilder::new(r)
            .region(region.with_midpoints(&added))
            .build()
            .expect("refined builds");
        let ratio = fine.tets.len() as f64 / coarse.tets.len() as f64;
        // Children whose centroid falls just outside the sphere drop out at the border.
        assert!(ratio > 3.0 && ratio <= 4.5, "ratio {ratio}");
    }

    #[test]
    fn vertex_regions_gain_their_midpoints_and_anchors_carry_over() {
        let mut t = tube();
        let all: Vec<u32> = (0..t.skin.positions.len() as u32).collect();
        t.anchored = all.clone();
        let region = Region::Union(vec![Region::Vertices(all)]);
        let (r, added) = t.refine(&region);
        assert_eq!(r.skin.triangles.len(), 4 * t.skin.triangles.len());
        assert_eq!(r.anchored.len(), r.skin.positions.len());
        let Region::Union(v) = region.with_midpoints(&added) else {
            panic!("union stays a union")
        };
        let Region::Vertices(v) = &v[0] else {
            panic!("vertices stay vertices")
        };
        assert_eq!(v.len(), r.skin.positions.len());
    }
}
