//! Orderings and bisections of block graphs (one node per 3×3 block row, or per mesh vertex).
//!
//! The one place for the graph work of snug's solvers and its parallel sweeps:
//!
//! - [`minimum_degree`]: faer's approximate minimum degree (AMD) of a graph, and
//!   [`nested_dissection`]: a geometric nested dissection with minimum-degree leaves. The
//!   sparse Cholesky ([`crate::solve::CholeskySolver`]) analyses both and keeps the cheaper.
//! - [`breadth_first`] and [`pseudo_peripheral`]: level-set orders, from which the bisected
//!   block SSOR splits the free rows into two halves and the separator between them.
//! - The pieces of a cut: [`bounding_box`], [`longest_axis`] / [`shortest_axis`],
//!   [`sort_along`] (nodes in order along an axis), [`balanced_prefix`] (the first nodes of an
//!   order that carry half the weight) and [`on_boundary`] (a node with a neighbour across a
//!   cut). The nested dissection cuts at the median along the longest axis; skin-sim's split
//!   of the tets for its two-thread volume constraint cuts across the *shortest* axis, balanced
//!   by tets (a cut across a limb's length would put a garment's ring of compressed tissue in
//!   one half), and keeps the straddling tets as its interface instead of a vertex separator.
//!
//! Every routine is deterministic: ties are broken by node index, so an ordering depends only
//! on the graph and the positions.

use crate::sparse::BlockPattern;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::SymbolicSparseColMat;
use faer::sparse::linalg::amd;
use glam::DVec3;
use std::collections::VecDeque;

/// Parts of at most this many nodes are ordered by minimum degree instead of being bisected
/// ([`nested_dissection`]).
pub const DISSECTION_LEAF: usize = 64;

/// Why an ordering could not be computed.
#[derive(Debug, thiserror::Error, Clone, Copy, PartialEq, Eq)]
pub enum OrderingError {
    /// The graph has more nodes or edges than faer's `u32` indices hold.
    #[error("the graph is too large for 32-bit indices")]
    IndexOverflow,
    /// faer's workspace could not be allocated.
    #[error("out of memory for the ordering's workspace")]
    OutOfMemory,
}

impl From<faer::sparse::FaerError> for OrderingError {
    fn from(e: faer::sparse::FaerError) -> Self {
        match e {
            faer::sparse::FaerError::IndexOverflow => Self::IndexOverflow,
            _ => Self::OutOfMemory,
        }
    }
}

/// The neighbours of each node of an undirected graph.
pub trait Adjacency {
    /// Number of nodes (`0..node_count()`).
    fn node_count(&self) -> usize;
    /// The neighbours of node `v`, in a fixed order.
    fn neighbours(&self, v: usize) -> impl Iterator<Item = usize> + '_;
}

/// A symmetric graph in compressed sparse rows: the neighbours of node `v` are
/// `idx[ptr[v]..ptr[v + 1]]`, sorted (a node may list itself).
#[derive(Clone, Copy, Debug)]
pub struct Graph<'a> {
    ptr: &'a [u32],
    idx: &'a [u32],
}

impl<'a> Graph<'a> {
    /// The graph of `ptr` (`n + 1` offsets, the first `0`) and `idx` (sorted per node, both
    /// directions of each edge). `None` if the offsets do not fit `idx`.
    #[must_use]
    pub fn new(ptr: &'a [u32], idx: &'a [u32]) -> Option<Self> {
        let fits = ptr.first() == Some(&0)
            && ptr.windows(2).all(|w| w[0] <= w[1])
            && ptr.last().is_some_and(|&e| e as usize == idx.len());
        let n = ptr.len().saturating_sub(1);
        (fits && idx.iter().all(|&j| (j as usize) < n)).then_some(Self { ptr, idx })
    }

    /// The neighbours of `v` as stored.
    #[must_use]
    pub fn row(&self, v: u32) -> &'a [u32] {
        &self.idx[self.ptr[v as usize] as usize..self.ptr[v as usize + 1] as usize]
    }
}

impl Adjacency for Graph<'_> {
    fn node_count(&self) -> usize {
        self.ptr.len() - 1
    }

    fn neighbours(&self, v: usize) -> impl Iterator<Item = usize> + '_ {
        self.row(v as u32).iter().map(|&j| j as usize)
    }
}

/// The free block rows of a [`BlockPattern`]: row `i` is a node if `!constrained[i]`, and its
/// neighbours are the other free rows it shares a block with, in the pattern's column order.
#[derive(Clone, Copy, Debug)]
pub struct FreeRows<'a> {
    /// The block pattern.
    pub pattern: &'a BlockPattern,
    /// Per block row: left out of the graph.
    pub constrained: &'a [bool],
}

impl Adjacency for FreeRows<'_> {
    fn node_count(&self) -> usize {
        self.pattern.n()
    }

    fn neighbours(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        let (a, b) = self.pattern.row_range(i);
        (a..b)
            .map(move |k| self.pattern.col(k) as usize)
            .filter(move |&j| j != i && !self.constrained[j])
    }
}

/// An elimination order: `perm[k]` is the node eliminated `k`-th, `inverse[v]` the place of
/// node `v`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Permutation {
    /// Node of each place.
    pub perm: Vec<u32>,
    /// Place of each node.
    pub inverse: Vec<u32>,
}

impl Permutation {
    /// The permutation whose order is `perm` (each node once).
    #[must_use]
    pub fn from_order(perm: Vec<u32>) -> Self {
        let mut inverse = vec![0u32; perm.len()];
        for (k, &v) in perm.iter().enumerate() {
            inverse[v as usize] = k as u32;
        }
        Self { perm, inverse }
    }
}

/// Minimum-degree ordering (faer's AMD with its default control) of `graph`.
pub fn minimum_degree(graph: Graph<'_>) -> Result<Permutation, OrderingError> {
    let n = graph.node_count();
    let mut perm = vec![0u32; n];
    let mut inverse = vec![0u32; n];
    if n == 0 {
        return Ok(Permutation { perm, inverse });
    }
    let g = SymbolicSparseColMat::new_checked(n, n, graph.ptr.to_vec(), None, graph.idx.to_vec());
    let req = amd::order_scratch::<u32>(n, graph.idx.len());
    let mut mem = MemBuffer::try_new(req).map_err(|_| OrderingError::OutOfMemory)?;
    amd::order(
        &mut perm,
        &mut inverse,
        g.as_ref(),
        amd::Control::default(),
        MemStack::new(&mut mem),
    )?;
    Ok(Permutation { perm, inverse })
}

/// Geometric nested dissection of `graph` with node `positions`: bisect at the median along
/// the [`longest_axis`] of the part's bounding box, take the smaller side of the cut's
/// boundary as the separator, order both halves recursively, then the separator; parts of at
/// most [`DISSECTION_LEAF`] nodes by [`minimum_degree`] of their induced subgraph.
///
/// # Panics
/// If `positions` has fewer entries than the graph has nodes.
pub fn nested_dissection(
    graph: Graph<'_>,
    positions: &[DVec3],
) -> Result<Permutation, OrderingError> {
    let n = graph.node_count();
    assert!(positions.len() >= n, "one position per node");
    let mut ws = Dissection {
        graph,
        pos: positions,
        mark: vec![0u8; n],
        local: vec![u32::MAX; n],
        perm: Vec::with_capacity(n),
    };
    ws.dissect((0..n as u32).collect())?;
    Ok(Permutation::from_order(ws.perm))
}

/// Working state of [`nested_dissection`].
struct Dissection<'a> {
    graph: Graph<'a>,
    pos: &'a [DVec3],
    /// Per node: 0 outside the current part, 1 / 2 its halves, 3 separator.
    mark: Vec<u8>,
    /// Per node: index in the current leaf (`u32::MAX` outside).
    local: Vec<u32>,
    perm: Vec<u32>,
}

impl Dissection<'_> {
    fn dissect(&mut self, mut nodes: Vec<u32>) -> Result<(), OrderingError> {
        if nodes.len() <= DISSECTION_LEAF {
            return self.leaf(&nodes);
        }
        let pos = self.pos;
        let (lo, hi) = bounding_box(nodes.iter().map(|&v| pos[v as usize]));
        sort_along(&mut nodes, pos, longest_axis(hi - lo));
        let half = nodes.len() / 2;
        for (k, &v) in nodes.iter().enumerate() {
            self.mark[v as usize] = if k < half { 1 } else { 2 };
        }
        let boundary = |this: &Self, part: &[u32], other: u8| -> Vec<u32> {
            part.iter()
                .copied()
                .filter(|&v| on_boundary(&this.graph, v as usize, |w| this.mark[w] == other))
                .collect()
        };
        let sl = boundary(self, &nodes[..half], 2);
        let sr = boundary(self, &nodes[half..], 1);
        let sep = if sl.len() <= sr.len() { sl } else { sr };
        for &v in &sep {
            self.mark[v as usize] = 3;
        }
        let side = |this: &Self, part: &[u32], s: u8| -> Vec<u32> {
            part.iter()
                .copied()
                .filter(|&v| this.mark[v as usize] == s)
                .collect()
        };
        let left = side(self, &nodes[..half], 1);
        let right = side(self, &nodes[half..], 2);
        for &v in &nodes {
            self.mark[v as usize] = 0;
        }
        self.dissect(left)?;
        self.dissect(right)?;
        self.perm.extend_from_slice(&sep);
        Ok(())
    }

    /// Minimum degree on the subgraph induced by `nodes`.
    fn leaf(&mut self, nodes: &[u32]) -> Result<(), OrderingError> {
        for (k, &v) in nodes.iter().enumerate() {
            self.local[v as usize] = k as u32;
        }
        let mut sp = vec![0u32];
        let mut si = Vec::new();
        for &v in nodes {
            let start = si.len();
            si.extend(
                self.graph
                    .row(v)
                    .iter()
                    .map(|&w| self.local[w as usize])
                    .filter(|&l| l != u32::MAX),
            );
            si[start..].sort_unstable();
            sp.push(si.len() as u32);
        }
        for &v in nodes {
            self.local[v as usize] = u32::MAX;
        }
        let p = minimum_degree(Graph { ptr: &sp, idx: &si })?;
        self.perm.extend(p.perm.iter().map(|&k| nodes[k as usize]));
        Ok(())
    }
}

/// Breadth-first order of the nodes `v` of `graph` with `is_node(v)`, from `start` and then
/// from each unvisited node in ascending order (for the other components). Neighbours are
/// visited in the graph's order; `graph` must not list non-nodes as neighbours.
pub fn breadth_first(
    graph: &impl Adjacency,
    start: usize,
    is_node: impl Fn(usize) -> bool,
) -> Vec<usize> {
    let n = graph.node_count();
    let mut seen = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut queue = VecDeque::new();
    let starts = std::iter::once(start).chain((0..n).filter(|&i| is_node(i)));
    for s in starts {
        if seen[s] || !is_node(s) {
            continue;
        }
        seen[s] = true;
        queue.push_back(s);
        while let Some(i) = queue.pop_front() {
            order.push(i);
            for j in graph.neighbours(i) {
                if !seen[j] {
                    seen[j] = true;
                    queue.push_back(j);
                }
            }
        }
    }
    order
}

/// A pseudo-peripheral node (George–Liu): the last node the [`breadth_first`] order from
/// `first` reaches (`first` itself if it reaches nothing).
pub fn pseudo_peripheral(
    graph: &impl Adjacency,
    first: usize,
    is_node: impl Fn(usize) -> bool,
) -> usize {
    breadth_first(graph, first, is_node)
        .last()
        .copied()
        .unwrap_or(first)
}

/// The length of the prefix of `order` whose nodes carry half the weight: nodes are taken
/// while twice the weight taken plus `reserve` is below `total` (`reserve`: weight the
/// caller will move out of the rest, so that the two sides balance after it).
pub fn balanced_prefix<T: Copy>(
    order: &[T],
    weight: impl Fn(T) -> usize,
    total: usize,
    reserve: usize,
) -> usize {
    let mut acc = 0;
    for (k, &v) in order.iter().enumerate() {
        if 2 * acc + reserve >= total {
            return k;
        }
        acc += weight(v);
    }
    order.len()
}

/// Whether node `v` has a neighbour `w` with `across(w)` (it lies on the boundary of a cut).
pub fn on_boundary(graph: &impl Adjacency, v: usize, across: impl Fn(usize) -> bool) -> bool {
    graph.neighbours(v).any(across)
}

/// The componentwise minimum and maximum of `points` (`(+∞, −∞)` if there are none).
pub fn bounding_box(points: impl Iterator<Item = DVec3>) -> (DVec3, DVec3) {
    points.fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(p), hi.max(p)),
    )
}

/// The axis (0, 1, 2) of the largest component of `extent`; on ties the first.
#[must_use]
pub fn longest_axis(extent: DVec3) -> usize {
    if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    }
}

/// The axis (0, 1, 2) of the smallest component of `extent` (by `total_cmp`); on ties the
/// first.
#[must_use]
pub fn shortest_axis(extent: DVec3) -> usize {
    let ext = extent.to_array();
    (0..3)
        .min_by(|&a, &b| ext[a].total_cmp(&ext[b]))
        .unwrap_or(0)
}

/// Sorts `nodes` by their coordinate along `axis` (`positions[v][axis]`, by `total_cmp`),
/// ties by node index.
pub fn sort_along(nodes: &mut [u32], positions: &[DVec3], axis: usize) {
    nodes.sort_unstable_by(|&a, &b| {
        positions[a as usize][axis]
            .total_cmp(&positions[b as usize][axis])
            .then(a.cmp(&b))
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CSR of a `w × w` grid with diagonals, each node listing itself.
    fn grid(w: u32) -> (Vec<u32>, Vec<u32>, Vec<DVec3>) {
        let id = |x: i64, y: i64| (y * i64::from(w) + x) as u32;
        let (mut ptr, mut idx, mut pos) = (vec![0u32], Vec::new(), Vec::new());
        for y in 0..i64::from(w) {
            for x in 0..i64::from(w) {
                let mut row = Vec::new();
                for (dx, dy) in [(-1, -1), (0, -1), (-1, 0), (0, 0), (1, 0), (0, 1), (1, 1)] {
                    let (a, b) = (x + dx, y + dy);
                    if (0..i64::from(w)).contains(&a) && (0..i64::from(w)).contains(&b) {
                        row.push(id(a, b));
                    }
                }
                row.sort_unstable();
                idx.extend(row);
                ptr.push(idx.len() as u32);
                pos.push(DVec3::new(x as f64, 0.5 * y as f64, 0.0));
            }
        }
        (ptr, idx, pos)
    }

    fn is_permutation(p: &Permutation, n: usize) -> bool {
        let mut seen = vec![false; n];
        p.perm.len() == n
            && p.perm
                .iter()
                .all(|&v| !std::mem::replace(&mut seen[v as usize], true))
            && p.perm
                .iter()
                .enumerate()
                .all(|(k, &v)| p.inverse[v as usize] == k as u32)
    }

    /// Both orderings are permutations; the dissection of a large grid eliminates a grid line
    /// (the separator of the first cut, across the longer x extent) last.
    #[test]
    fn orderings_are_permutations_and_the_dissection_ends_with_a_separator() {
        let (ptr, idx, pos) = grid(20);
        let g = Graph::new(&ptr, &idx).expect("graph");
        let n = 400;
        assert!(is_permutation(&minimum_degree(g).expect("amd"), n));
        let nd = nested_dissection(g, &pos).expect("nd");
        assert!(is_permutation(&nd, n));
        let last: Vec<u32> = nd.perm[n - 20..].to_vec();
        let x = pos[last[0] as usize].x;
        assert!(last.iter().all(|&v| pos[v as usize].x == x), "{last:?}");
    }

    /// Breadth-first from a corner of a path reaches the other end last; constrained rows are
    /// left out; the prefix that carries half the weight is half the path.
    #[test]
    fn breadth_first_on_free_rows_and_a_balanced_prefix() {
        let n = 10;
        let pairs: Vec<(u32, u32)> = (0..n as u32 - 1).map(|i| (i, i + 1)).collect();
        let p = BlockPattern::symmetric(n, pairs);
        let mut constrained = vec![false; n];
        let rows = FreeRows {
            pattern: &p,
            constrained: &constrained,
        };
        assert_eq!(pseudo_peripheral(&rows, 4, |i| !constrained[i]), 9);
        let order = breadth_first(&rows, 9, |i| !constrained[i]);
        assert_eq!(order, [9, 8, 7, 6, 5, 4, 3, 2, 1, 0]);
        assert_eq!(balanced_prefix(&order, |_| 1, n, 0), 5);
        assert_eq!(balanced_prefix(&order, |_| 1, n, 2), 4);
        assert!(on_boundary(&rows, 4, |j| j == 5));
        constrained[3] = true;
        let rows = FreeRows {
            pattern: &p,
            constrained: &constrained,
        };
        let order = breadth_first(&rows, 9, |i| !constrained[i]);
        assert_eq!(order, [9, 8, 7, 6, 5, 4, 0, 1, 2]);
    }

    /// Axis choice and sorting break ties the documented way.
    #[test]
    fn axes_and_sorting_break_ties_by_index() {
        assert_eq!(longest_axis(DVec3::new(1.0, 1.0, 0.5)), 0);
        assert_eq!(longest_axis(DVec3::new(0.5, 1.0, 1.0)), 1);
        assert_eq!(shortest_axis(DVec3::new(1.0, 0.5, 0.5)), 1);
        let pos = [DVec3::X, DVec3::ZERO, DVec3::X, DVec3::NEG_X];
        let mut nodes = vec![0, 1, 2, 3];
        sort_along(&mut nodes, &pos, 0);
        assert_eq!(nodes, [3, 1, 0, 2]);
        let (lo, hi) = bounding_box(pos.iter().copied());
        assert_eq!((lo, hi), (DVec3::NEG_X, DVec3::X));
        assert!(Graph::new(&[0, 2], &[0]).is_none());
    }
}
