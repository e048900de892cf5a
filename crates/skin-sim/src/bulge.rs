//! The bulge weights of the whole-object volume force (Hong et al. 2006): 1 at the deformed
//! skin vertices (the seeds), falling to 0 at geodesic (edge-path) distance `radius` on the
//! rest shape, `w = (1 − (d/r)²)²`.
//!
//! The distance `D(u)` of a vertex is the minimum, over the edge paths from any seed, of the
//! path's left-to-right float sum of edge lengths (sums below `radius` only; none: no
//! weight). Float addition of a length `l ≥ 0` never lowers a value (`fl(a + l) ≥ a`) and
//! keeps order (`a ≤ b ⇒ fl(a + l) ≤ fl(b + l)`), so every correct shortest-path search gives
//! that minimum, whatever order it relaxes the edges in. [`BulgeWeights::update`] uses that:
//! - the same seed list as last time keeps the weights;
//! - when a few seeds joined or left the list, only the vertices nearer than `radius` to one
//!   of those are searched again, starting from the kept distances of their neighbours
//!   outside (a vertex farther from every changed seed keeps its distance: no path from a
//!   changed seed reaches it below `radius`);
//! - otherwise (the first call, or many changed seeds) Dijkstra runs over the whole surface.
//!
//! All three give the same weights bit for bit (tested against a fresh search over random
//! sequences of seed lists).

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

/// A full search replaces the patch when the seeds that joined plus those that left outnumber
/// this share of the longer of the old and new lists (the patch searches the changed seeds'
/// surroundings twice, so for many it costs more). The share is a guess, not measured: the
/// bench's steady squeeze changes about 0.2 % of the seeds a step, and only its first steps,
/// when hundreds join at once, fall back. It sets only the cost: the weights are the same
/// either way.
const PATCH_MAX_CHANGED_PER: usize = 4;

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
    /// The changed seeds (scratch).
    changed: Vec<u32>,
    /// Per vertex, `stamp` if it is one of this call's seeds.
    in_seeds_now: Vec<u32>,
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
            in_seeds_now: vec![0; n],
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

    /// Forgets the last call's seeds, so that the next call searches the whole surface.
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
            self.in_seeds_now.fill(0);
            self.stamp = 1;
        }
        self.changed.clear();
        for &s in seeds {
            self.in_seeds_now[s as usize] = self.stamp;
            if !self.is_seed[s as usize] {
                self.changed.push(s);
            }
        }
        for &s in &last {
            if self.in_seeds_now[s as usize] != self.stamp {
                self.changed.push(s);
            }
        }
        if self.changed.is_empty() {
            // the same set in another order: the same weights
            last.clear();
            last.extend_from_slice(seeds);
            self.seeds = Some(last);
            return BulgeUpdate::Kept;
        }
        let larger_len = seeds.len().max(last.len());
        if PATCH_MAX_CHANGED_PER * self.changed.len() > larger_len {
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

    /// Searches again the vertices nearer than `radius` to a seed of `changed` (`is_seed`
    /// already this call's set), the region: only their distances can differ from the last
    /// call's. The best path to a region vertex either lies in the region (from a seed in it,
    /// at 0) or leaves it last at some outside vertex, whose distance is kept: each region
    /// vertex starts from its outside neighbours, and Dijkstra then runs inside the region.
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
                let outside = self.adj[k] as usize;
                if self.reach[outside] == f64::INFINITY {
                    let nd = self.dist[outside] + self.len[k];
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
    /// (a vertex outside the region keeps its distance, which is already the minimum over its
    /// neighbours: relaxing into it could not lower it; see [`BulgeWeights::patch`]).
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
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    /// A jittered `n × n` grid of triangles (two per cell), edge about 1 cm.
    fn grid(n: usize, seed: u64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let mut rng = Pcg64::seed_from_u64(seed);
        let mut rnd = move || rng.random_range(0.0..1.0);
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

    /// Over random sequences of seed lists, the kept and patched weights and distances
    /// equal a fresh whole-surface search bit for bit. The sequence reorders, adds, removes,
    /// moves (removes and adds in one call), clears and replaces seeds, and runs a sparse
    /// phase of a few seeds; every kind of update happens, the fallback to a full search
    /// after the first call included, and so do patches that both add and remove.
    #[test]
    fn patched_weights_equal_a_fresh_search() {
        let (pos, tris) = grid(30, 7);
        let mut kept = BulgeWeights::new(&pos, &tris, 0.06);
        let mut fresh = BulgeWeights::new(&pos, &tris, 0.06);
        let mut rng = Pcg64::seed_from_u64(99);
        let mut rnd = move |m: usize| rng.random_range(0..m);
        let add = |seeds: &mut Vec<u32>, v: u32| {
            if !seeds.contains(&v) {
                seeds.push(v);
            }
        };
        let mut seeds: Vec<u32> = (0..40).map(|k| (k * 7 + 300) as u32).collect();
        let mut counts = [0usize; 3];
        let (mut searched_later, mut mixed) = (0, 0);
        for round in 0..400 {
            let before = seeds.clone();
            if round % 50 == 49 {
                seeds.clear();
            } else if round % 37 == 36 {
                let n = if round > 200 { 8 } else { 60 };
                seeds.clear();
                for _ in 0..n {
                    add(&mut seeds, rnd(900) as u32);
                }
            } else {
                match rnd(8) {
                    0 => seeds.reverse(),
                    1..=3 => {
                        for _ in 0..1 + rnd(3) {
                            add(&mut seeds, rnd(900) as u32);
                        }
                    }
                    4..=5 if !seeds.is_empty() => {
                        for _ in 0..(1 + rnd(2)).min(seeds.len()) {
                            let k = rnd(seeds.len());
                            seeds.remove(k);
                        }
                    }
                    6 if !seeds.is_empty() => {
                        let k = rnd(seeds.len());
                        seeds.remove(k);
                        add(&mut seeds, rnd(900) as u32);
                    }
                    _ => {}
                }
            }
            let how = kept.update(&seeds);
            counts[how as usize] += 1;
            if how == BulgeUpdate::Searched && round > 0 {
                searched_later += 1;
            }
            if how == BulgeUpdate::Patched
                && seeds.iter().any(|v| !before.contains(v))
                && before.iter().any(|v| !seeds.contains(v))
            {
                mixed += 1;
            }
            fresh.forget();
            assert_eq!(fresh.update(&seeds), BulgeUpdate::Searched);
            assert_eq!(bits(kept.weights()), bits(fresh.weights()), "round {round}");
            assert_eq!(bits(&kept.dist), bits(&fresh.dist), "round {round}");
            assert_eq!(kept.seeds(), Some(seeds.as_slice()));
            assert!(kept.reach.iter().all(|r| *r == f64::INFINITY));
        }
        // Kept, Patched, Searched in declaration order
        assert!(counts[0] > 0 && counts[1] > 100, "{counts:?}");
        assert!(searched_later > 2 && mixed > 10, "{searched_later} {mixed}");
    }

    /// The stamp that marks this call's seeds wraps around without confusing old marks.
    #[test]
    fn the_seed_stamp_wraps() {
        let (pos, tris) = grid(12, 3);
        let mut kept = BulgeWeights::new(&pos, &tris, 0.03);
        let mut fresh = BulgeWeights::new(&pos, &tris, 0.03);
        kept.update(&(10..30).collect::<Vec<u32>>());
        kept.stamp = u32::MAX - 1;
        for seeds in [
            (11..31).collect::<Vec<u32>>(),
            (12..32).collect(),
            (13..33).collect(),
            (14..34).rev().collect(),
        ] {
            assert_eq!(kept.update(&seeds), BulgeUpdate::Patched);
            fresh.forget();
            fresh.update(&seeds);
            assert_eq!(bits(kept.weights()), bits(fresh.weights()));
        }
        assert!(kept.stamp < 10, "stamp {}", kept.stamp);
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
        // the seed moved to the other end (2 changed seeds of 1: a fresh search): the weights
        // fall the other way
        assert_eq!(b.update(&[9]), BulgeUpdate::Searched);
        let w = b.weights();
        assert_eq!(w[9], 1.0);
        for k in 1..5 {
            let s = 0.01 * k as f64 / 0.045;
            assert!(
                (w[9 - k] - (1.0 - s * s).powi(2)).abs() < 1e-12,
                "{k}: {}",
                w[9 - k]
            );
        }
        assert!(w[..5].iter().all(|&x| x == 0.0));
    }
}
