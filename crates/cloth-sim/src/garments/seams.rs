//! Seam measures and the seam-closing move.

use glam::DVec3;

/// Largest distance between the two vertices of a seam pair at positions `x` (pairs out of
/// range are skipped).
pub(crate) fn seam_gap(seams: &[[u32; 2]], x: &[DVec3]) -> f64 {
    seams
        .iter()
        .filter_map(|&[a, b]| Some(x.get(a as usize)?.distance(*x.get(b as usize)?)))
        .fold(0.0, f64::max)
}

/// For each vertex, the move to the mean position of the vertices joined to it by seams
/// (directly or through a chain of seam pairs; zero for unsewn vertices): applied to all, it
/// closes every seam.
#[must_use]
pub fn seam_closing_moves(pos: &[DVec3], seams: &[[u32; 2]]) -> Vec<DVec3> {
    let n = pos.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for &[a, b] in seams {
        let (ra, rb) = (root(&mut parent, a as usize), root(&mut parent, b as usize));
        if ra != rb {
            parent[ra.max(rb)] = ra.min(rb);
        }
    }
    let mut sum = vec![(DVec3::ZERO, 0usize); n];
    let roots: Vec<usize> = (0..n).map(|i| root(&mut parent, i)).collect();
    for (i, &r) in roots.iter().enumerate() {
        sum[r].0 += pos[i];
        sum[r].1 += 1;
    }
    roots
        .iter()
        .enumerate()
        .map(|(i, &r)| sum[r].0 / sum[r].1 as f64 - pos[i])
        .collect()
}
