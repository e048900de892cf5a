//! The mesh's topology as the step uses it: bending hinges, the system's sparsity pattern and
//! the gather lists from per-triangle buffers to matrix slots and right-hand-side rows.

use crate::error::{ClothError, bad};
use crate::forces::Hinge;
use glam::DVec2;
use snug_numerics::sparse::BlockPattern;
use std::collections::HashMap;

/// Hinges from the interior edges (those of exactly two triangles), in edge order, with their
/// rest corners from `rest_uv`.
pub(super) fn hinges(triangles: &[[u32; 3]], rest_uv: &[[DVec2; 3]]) -> Vec<Hinge> {
    let mut edges: HashMap<(u32, u32), Vec<(usize, usize)>> = HashMap::new();
    for (k, t) in triangles.iter().enumerate() {
        for e in 0..3 {
            let (a, b) = (t[e], t[(e + 1) % 3]);
            edges.entry((a.min(b), a.max(b))).or_default().push((k, e));
        }
    }
    let mut hinge_edges: Vec<_> = edges.into_iter().filter(|(_, v)| v.len() == 2).collect();
    hinge_edges.sort_unstable_by_key(|(k, _)| *k);
    let mut hinges = Vec::with_capacity(hinge_edges.len());
    for (_, tris) in &hinge_edges {
        let (t1, e1) = tris[0];
        let (t2, e2) = tris[1];
        let tri1 = triangles[t1];
        let tri2 = triangles[t2];
        let a = tri1[e1];
        let b = tri1[(e1 + 1) % 3];
        let c = tri1[(e1 + 2) % 3];
        // Corner indices of a, b and the opposite vertex in triangle 2.
        let la2 = (0..3).find(|&q| tri2[q] == a).unwrap_or(e2);
        let lb2 = (0..3).find(|&q| tri2[q] == b).unwrap_or((e2 + 1) % 3);
        let ld2 = 3 - la2 - lb2;
        let d = tri2[ld2];
        let u1 = rest_uv[t1];
        let u2 = rest_uv[t2];
        let c1 = [u1[e1], u1[(e1 + 1) % 3], u1[(e1 + 2) % 3]];
        let c2 = [u2[la2], u2[lb2], u2[ld2]];
        if let Some(h) = Hinge::new([a, b, c, d], c1, c2) {
            hinges.push(h);
        }
    }
    hinges
}

/// The system's sparsity pattern: triangle edges and seams. A hinge's two wing vertices share
/// no edge, so their bending coupling is lumped onto the diagonal (see
/// [`WingCouplings`](super::linear::WingCouplings)).
pub(super) fn sparsity(n: usize, triangles: &[[u32; 3]], seams: &[[u32; 2]]) -> BlockPattern {
    let mut pairs = Vec::with_capacity(3 * triangles.len() + seams.len());
    for t in triangles {
        pairs.extend([(t[0], t[1]), (t[1], t[2]), (t[0], t[2])]);
    }
    pairs.extend(seams.iter().map(|s| (s[0], s[1])));
    BlockPattern::symmetric(n, pairs)
}

/// The slot of block `(i, j)` in `pattern`, or an error naming it.
pub(super) fn slot(pattern: &BlockPattern, i: u32, j: u32) -> Result<usize, ClothError> {
    pattern
        .slot(i, j)
        .ok_or_else(|| bad("pattern", format!("missing block ({i}, {j})")))
}

/// Gather lists (CSR): which per-triangle blocks sum into each matrix slot, and which
/// per-triangle right-hand-side entries into each vertex row.
#[derive(Debug)]
pub(super) struct GatherLists {
    /// Slot → sources in the flattened per-triangle blocks.
    pub(super) slot_ptr: Vec<u32>,
    /// The sources, slot by slot.
    pub(super) slot_src: Vec<u32>,
    /// Vertex → sources in the flattened per-triangle right-hand sides.
    pub(super) vert_ptr: Vec<u32>,
    /// The sources, vertex by vertex.
    pub(super) vert_src: Vec<u32>,
}

impl GatherLists {
    /// The lists of `n` vertices' `triangles` on `pattern`.
    pub(super) fn new(
        pattern: &BlockPattern,
        n: usize,
        triangles: &[[u32; 3]],
    ) -> Result<Self, ClothError> {
        let nnz = pattern.nnz();
        let mut slot_count = vec![0u32; nnz + 1];
        let mut tri_slots = Vec::with_capacity(9 * triangles.len());
        for t in triangles {
            for i in 0..3 {
                for j in 0..3 {
                    let s = slot(pattern, t[i], t[j])?;
                    tri_slots.push(s);
                    slot_count[s + 1] += 1;
                }
            }
        }
        let slot_ptr = prefix(&mut slot_count);
        let mut fill = slot_ptr.clone();
        let mut slot_src = vec![0u32; tri_slots.len()];
        for (src, &s) in tri_slots.iter().enumerate() {
            slot_src[fill[s] as usize] = src as u32;
            fill[s] += 1;
        }
        let mut vert_count = vec![0u32; n + 1];
        for t in triangles {
            for &i in t {
                vert_count[i as usize + 1] += 1;
            }
        }
        let vert_ptr = prefix(&mut vert_count);
        let mut fill = vert_ptr.clone();
        let mut vert_src = vec![0u32; 3 * triangles.len()];
        for (k, t) in triangles.iter().enumerate() {
            for (c, &i) in t.iter().enumerate() {
                vert_src[fill[i as usize] as usize] = (3 * k + c) as u32;
                fill[i as usize] += 1;
            }
        }
        Ok(Self {
            slot_ptr,
            slot_src,
            vert_ptr,
            vert_src,
        })
    }
}

/// Exclusive prefix sum of `counts` (whose entry 0 is 0), returned as pointers.
pub(super) fn prefix(counts: &mut [u32]) -> Vec<u32> {
    for i in 1..counts.len() {
        counts[i] += counts[i - 1];
    }
    counts.to_vec()
}
