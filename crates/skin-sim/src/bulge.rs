//! The bulge weights of the whole-object volume force (Hong et al. 2006): 1 at the deformed
//! skin vertices (the seeds), falling to 0 at geodesic (edge-path) distance `radius` on the
//! rest shape, `w = (1 − (d/r)²)²`.
//!
//! The distance of a vertex is the smallest float sum over the edge paths from any seed,
//! `D(u) = min_p fl(D(p) + |x_u − x_p|)` over its neighbours `p` (path sums below `radius`
//! only). Because adding a non-negative length never decreases a float, every correct
//! shortest-path search computes these very numbers, whatever order it relaxes edges in.
//! [`BulgeWeights::update`] uses that:
//! - the same seed list as last time keeps the weights;
//! - a few seeds added or removed search again only the vertices within `radius` of them (the
//!   others' distances cannot change: no path shorter than `radius` joins them to a changed
//!   seed), starting from the kept distances of their neighbours outside;
//! - otherwise (the first call, or many changed seeds) Dijkstra runs over the whole surface.
//!
//! All three give the same weights bit for bit (tested against a fresh search over random
//! changes of the seed set).

use glam::DVec3;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// A Dijkstra queue entry: (distance, vertex), min-heap order.
#[derive(Clone, Debug, PartialEq)]
struct Item(f64, u32);
impl Eq for Item {}
impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

/// What [`BulgeWeights::update`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum BulgeUpdate {
    /// The seed list was the last call's: weights kept.
    Kept,
    /// Only the vertices near the changed seeds were searched again.
    Patched,
    /// Dijkstra over the whole surface.
    Searched,
}

/// A full search replaces the patch when more than this fraction of the seeds changed (the
/// patch searches the changed seeds' surroundings twice).
const PATCH_MAX_CHANGED: f64 = 0.25;

/// Bulge weights over a surface graph, kept between calls (module docs).
#[derive(Clone, Debug)]
pub(crate) struct BulgeWeights {
    radius: f64,
    /// CSR adjacency over all vertices and each edge's rest length (the same float both ways).
    adj_ptr: Vec<u32>,
    adj: Vec<u32>,
    len: Vec<f64>,
    weights: Vec<f64>,
    dist: Vec<f64>,
    /// The last call's seeds in their order (`None` before the first call).
    seeds: Option<Vec<u32>>,
    /// Whether each vertex is one of `seeds`.
    is_seed: Vec<bool>,
    /// Distance from this call's changed seeds (`INFINITY` outside their surroundings).
    reach: Vec<f64>,
    /// Vertices with a finite `reach` (to reset it).
    region: Vec<u32>,
    /// The changed seeds (scratch), and a per-vertex mark of this call's seeds.
    changed: Vec<u32>,
    mark: Vec<u32>,
    stamp: u32,
    heap: BinaryHeap<Item>,
}

impl BulgeWeights {
    /// Weights on `n` vertices at `rest` positions, over the edges of `triangles`.
    pub(crate) fn new(rest: &[DVec3], triangles: &[[u32; 3]], radius: f64) -> Self {
        let n = rest.len();
        let mut nbrs: Vec<(u32, u32)> = Vec::with_capacity(triangles.len() * 6);
        for f in triangles {
            for (a, b) in [(0, 1), (1, 2), (2, 0)] {
                nbrs.push((f[a], f[b]));
                nbrs.push((f[b], f[a]));
            }
        }
        nbrs.sort_unstable();
        nbrs.dedup();
        let mut adj_ptr = vec![0u32; n + 1];
        for &(a, _) in &nbrs {
            adj_ptr[a as usize + 1] += 1;
        }
        for i in 0..n {
            adj_ptr[i + 1] += adj_ptr[i];
        }
        let adj: Vec<u32> = nbrs.iter().map(|&(_, b)| b).collect();
        let len = nbrs
            .iter()
            .map(|&(a, b)| rest[a as usize].distance(rest[b as usize]))
            .collect();
        Self {
            radius,
            adj_ptr,
            adj,
            len,
            weights: vec![0.0; n],
            dist: vec![f64::INFINITY; n],
            seeds: None,
            is_seed: vec![false; n],
            reach: vec![f64::INFINITY; n],
            region: Vec::new(),
            changed: Vec::new(),
            mark: vec![0; n],
            stamp: 0,
            heap: BinaryHeap::with_capacity(n),
        }
    }

    /// The weights of the last [`BulgeWeights::update`] (0 before the first).
    pub(crate) fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// The last call's seeds (`None` before the first call).
    #[cfg(test)]
    pub(crate) fn seeds(&self) -> Option<&[u32]> {
        self.seeds.as_deref()
    }

    /// Forgets the last call's distances, so that the next call searches the whole surface.
    #[cfg(test)]
    pub(crate) fn forget(&mut self) {
        self.seeds = None;
        self.is_seed.fill(false);
    }

    /// The weights for the seed vertices `seeds` (each once).
    pub(crate) fn update(&mut self, seeds: &[u32]) -> BulgeUpdate {
        let Some(mut last) = self.seeds.take() else {
            self.search_all(seeds);
            return BulgeUpdate::Searched;
        };
        if last.as_slice() == seeds {
            self.seeds = Some(last);
            return BulgeUpdate::Kept;
        }
        // the changed seeds: new ones not seeds before, and old ones not seeds now
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.mark.fill(0);
            self.stamp = 1;
        }
        self.changed.clear();
        for &s in seeds {
            self.mark[s as usize] = self.stamp;
            if !self.is_seed[s as usize] {
                self.changed.push(s);
            }
        }
        for &s in &last {
            if self.mark[s as usize] != self.stamp {
                self.changed.push(s);
            }
        }
        let most = seeds.len().max(last.len()) as f64;
        if self.changed.len() as f64 > PATCH_MAX_CHANGED * most {
            self.seeds = Some(last);
            self.search_all(seeds);
            return BulgeUpdate::Searched;
        }
        for &s in &last {
            self.is_seed[s as usize] = false;
        }
        for &s in seeds {
            self.is_seed[s as usize] = true;
        }
        last.clear();
        last.extend_from_slice(seeds);
        self.seeds = Some(last);
        self.patch();
        BulgeUpdate::Patched
    }

    /// Dijkstra from `seeds` over the whole surface.
    fn search_all(&mut self, seeds: &[u32]) {
        self.weights.fill(0.0);
        self.dist.fill(f64::INFINITY);
        self.heap.clear();
        for &i in seeds {
            self.dist[i as usize] = 0.0;
            self.heap.push(Item(0.0, i));
        }
        self.relax_queue(false);
        if let Some(last) = &self.seeds {
            for &s in last {
                self.is_seed[s as usize] = false;
            }
        }
        for &s in seeds {
            self.is_seed[s as usize] = true;
        }
        match &mut self.seeds {
            Some(last) => {
                last.clear();
                last.extend_from_slice(seeds);
            }
            None => self.seeds = Some(seeds.to_vec()),
        }
    }

    /// Searches again the vertices within `radius` of `changed` (`is_seed` already this call's
    /// set): only their distances can differ from the last call's.
    fn patch(&mut self) {
        let r = self.radius;
        // the surroundings: distance from the changed seeds below r
        self.heap.clear();
        self.region.clear();
        for &s in &self.changed {
            if self.reach[s as usize] != 0.0 {
                self.reach[s as usize] = 0.0;
                self.region.push(s);
                self.heap.push(Item(0.0, s));
            }
        }
        while let Some(Item(d, i)) = self.heap.pop() {
            let iu = i as usize;
            if d > self.reach[iu] {
                continue;
            }
            for k in self.adj_ptr[iu] as usize..self.adj_ptr[iu + 1] as usize {
                let j = self.adj[k] as usize;
                let nd = d + self.len[k];
                if nd < r && nd < self.reach[j] {
                    if self.reach[j] == f64::INFINITY {
                        self.region.push(j as u32);
                    }
                    self.reach[j] = nd;
                    self.heap.push(Item(nd, j as u32));
                }
            }
        }
        // the surroundings start afresh: seeds at 0, the others from their kept neighbours
        for &u in &self.region {
            let u = u as usize;
            self.weights[u] = 0.0;
            self.dist[u] = if self.is_seed[u] { 0.0 } else { f64::INFINITY };
        }
        for &u in &self.region {
            let u = u as usize;
            if self.is_seed[u] {
                continue;
            }
            for k in self.adj_ptr[u] as usize..self.adj_ptr[u + 1] as usize {
                let w = self.adj[k] as usize;
                if self.reach[w] == f64::INFINITY {
                    let nd = self.dist[w] + self.len[k];
                    if nd < r && nd < self.dist[u] {
                        self.dist[u] = nd;
                    }
                }
            }
        }
        for &u in &self.region {
            let d = self.dist[u as usize];
            if d < r {
                self.heap.push(Item(d, u));
            }
        }
        self.relax_queue(true);
        for &u in &self.region {
            self.reach[u as usize] = f64::INFINITY;
        }
    }

    /// Dijkstra from the queued vertices; with `inside`, only into vertices of finite `reach`
    /// (a vertex outside keeps its distance: a path through the surroundings cannot shorten
    /// it, see [`BulgeWeights::patch`]).
    fn relax_queue(&mut self, inside: bool) {
        let r = self.radius;
        while let Some(Item(d, i)) = self.heap.pop() {
            let iu = i as usize;
            if d > self.dist[iu] {
                continue;
            }
            let s = d / r;
            self.weights[iu] = (1.0 - s * s).powi(2);
            for k in self.adj_ptr[iu] as usize..self.adj_ptr[iu + 1] as usize {
                let j = self.adj[k] as usize;
                if inside && self.reach[j] == f64::INFINITY {
                    continue;
                }
                let nd = d + self.len[k];
                if nd < r && nd < self.dist[j] {
                    self.dist[j] = nd;
                    self.heap.push(Item(nd, j as u32));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A jittered `n × n` grid of triangles (two per cell), edge about 1 cm.
    fn grid(n: usize, seed: u64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let mut s = seed;
        let mut rnd = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let pos = (0..n * n)
            .map(|q| {
                let (i, j) = ((q % n) as f64, (q / n) as f64);
                DVec3::new(i + 0.3 * rnd(), j + 0.3 * rnd(), 0.2 * rnd()) * 0.01
            })
            .collect();
        let id = |i: usize, j: usize| (i + n * j) as u32;
        let mut tris = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                tris.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                tris.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        (pos, tris)
    }

    fn bits(w: &[f64]) -> Vec<u64> {
        w.iter().map(|w| w.to_bits()).collect()
    }

    /// Over random sequences of seed sets (a few seeds added or removed, reordered, cleared,
    /// replaced), the kept and patched weights equal a fresh whole-surface search bit for
    /// bit, and every kind of update happens.
    #[test]
    fn patched_weights_equal_a_fresh_search() {
        let (pos, tris) = grid(30, 7);
        let mut kept = BulgeWeights::new(&pos, &tris, 0.06);
        let mut fresh = BulgeWeights::new(&pos, &tris, 0.06);
        let mut s = 99u64;
        let mut rnd = move |m: usize| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) as usize) % m
        };
        let mut seeds: Vec<u32> = (0..40).map(|k| (k * 7 + 300) as u32).collect();
        let mut counts = [0usize; 3];
        for round in 0..300 {
            match rnd(10) {
                0 => seeds.reverse(),
                1 if round % 50 == 0 => seeds.clear(),
                2 if round % 37 == 0 => {
                    seeds = (0..60).map(|_| rnd(900) as u32).collect();
                }
                3..=6 => {
                    for _ in 0..1 + rnd(3) {
                        let v = rnd(900) as u32;
                        if !seeds.contains(&v) {
                            seeds.push(v);
                        }
                    }
                }
                7..=8 if !seeds.is_empty() => {
                    for _ in 0..1 + rnd(2).min(seeds.len() - 1) {
                        let k = rnd(seeds.len());
                        seeds.remove(k);
                    }
                }
                _ => {}
            }
            seeds.sort_unstable();
            seeds.dedup();
            if rnd(2) == 0 {
                seeds.reverse();
            }
            let how = kept.update(&seeds);
            counts[how as usize] += 1;
            fresh.forget();
            assert_eq!(fresh.update(&seeds), BulgeUpdate::Searched);
            assert_eq!(bits(kept.weights()), bits(fresh.weights()), "round {round}");
            assert_eq!(bits(&kept.dist), bits(&fresh.dist), "round {round}");
            assert_eq!(kept.seeds(), Some(seeds.as_slice()));
            assert!(kept.reach.iter().all(|r| *r == f64::INFINITY));
        }
        // Kept, Patched, Searched in declaration order
        assert!(counts.iter().all(|&c| c > 0), "{counts:?}");
        assert!(counts[1] > 100, "{counts:?}");
    }

    /// The weights themselves: 1 at a seed, `(1 − (d/r)²)²` along a straight row of edges,
    /// 0 at and beyond the radius.
    #[test]
    fn weights_fall_from_one_to_zero_at_the_radius() {
        let pos: Vec<DVec3> = (0..10)
            .map(|i| DVec3::new(0.01 * i as f64, 0.0, 0.0))
            .collect();
        // a strip of triangles over the row and a parallel row 1 m away (never nearer)
        let mut all = pos.clone();
        all.extend(pos.iter().map(|p| *p + DVec3::new(0.0, 1.0, 0.0)));
        let tris: Vec<[u32; 3]> = (0..9u32).map(|i| [i, i + 1, i + 10]).collect();
        let mut b = BulgeWeights::new(&all, &tris, 0.045);
        b.update(&[0]);
        let w = b.weights();
        assert_eq!(w[0], 1.0);
        for (i, wi) in w.iter().enumerate().take(5).skip(1) {
            let s = 0.01 * i as f64 / 0.045;
            assert!((wi - (1.0 - s * s).powi(2)).abs() < 1e-12, "{i}: {wi}");
        }
        assert!(w[5..10].iter().all(|&x| x == 0.0));
        // moving the seed to the other end patches the weights to the mirror image
        assert_eq!(b.update(&[9]), BulgeUpdate::Searched);
        assert_eq!(b.weights()[9], 1.0);
        assert!(b.weights()[..5].iter().all(|&x| x == 0.0));
    }
}
