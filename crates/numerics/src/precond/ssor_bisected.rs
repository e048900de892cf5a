//! Block SSOR-PCG over a separator ordering of the matrix graph, the sweeps of its two halves
//! running in parallel ([`crate::solve::Preconditioner::BlockSsorBisected`]).
//!
//! Plain block SSOR ([`crate::solve::Preconditioner::BlockSsor`]) is a chain of serial sweeps.
//! Here the free rows are split by a breadth-first ordering from a pseudo-peripheral row
//! ([`crate::ordering`]) into two halves that share no block and the separator between them:
//! the rows of the far side next to the near side (for a limb or a torso tube, one
//! cross-section: 86 of 2,496 rows on the bench arm, 200 of 6,600 on the torso). The halves are balanced by stored blocks. The
//! rows are ordered half 0, half 1, separator, each in its original order, a half ascending or
//! descending so that it ends next to the separator (then a forward sweep carries each half's
//! updates into the separator: 11.2 CG iterations per step on the torso bench, 12.2 with
//! the halves in one direction), and the
//! preconditioner is the whole block SSOR of that ordering, `P = (D̃ + L)·D̃⁻¹·(D̃ + U)`,
//! `D̃ = D/ω`, `U = Lᵀ`. Eisenstat's trick gives `Â·p = t + (D̃ + L)⁻¹·(p − (2 − ω)·D̃·t)`,
//! `t = (D̃ + U)⁻¹·p`: per iteration one backward sweep (the separator, then the two halves
//! at once, which then read only the separator's finished rows) and one forward sweep (the
//! two halves at once, then the separator, which reads both). Both sweeps of an iteration
//! run in one `rayon::join`, each thread sweeping its half backward and then forward (a
//! forward row reads the backward sweep's `t` and `ĉ` of its own row only), and the
//! separator's sweeps run inside it too: the first closure sweeps the separator backward and
//! hands its `t` and `ĉ` to the second through a [`Handoff`], sweeps half 0 backward and
//! forward, and hands half 0's rows next to the separator to the second, which sweeps half 1
//! both ways and then the separator forward. A serial sweep between joins let the other
//! worker fall asleep twice per iteration, which cost more than the separator's work; with
//! the two sweeps in one join an iteration has two joins (the sweeps, then the vector
//! update) instead of three. (The set-up's one forward sweep per solve still sweeps the
//! separator after the join.) The waits cannot hang: only a join's second closure waits, on
//! the first, which runs first on the calling thread and never enters rayon itself.
//!
//! The separator's rows (about 3 %) are swept by one thread while the other sweeps its half.
//! With the separator inside `P` the CG takes 1 % (arm) and 11 % (torso) more iterations per
//! step than plain SSOR in the natural order; leaving the blocks between the halves out of
//! `P` (block Jacobi between them) took 32 % and 46 % more (docs/performance.md).
//!
//! Each part is swept in a fixed order and the sums are added in a fixed order, so the
//! result is bit-identical whatever the rayon thread count.

use super::{PatternKey, block_inverse};
use crate::ordering::{self, Adjacency, FreeRows};
use crate::solve::{CgSettings, CgSystem, SolveError, SolveInfo};
use crate::sparse::{BlockMatrix, BlockPattern};
use glam::{DMat3, DVec3};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Below this many free rows the two halves run one after the other on the calling thread
/// (same result).
const PAR_MIN_ROWS: usize = 1024;

/// The bisection and each free row's blocks, rebuilt when the pattern or the constraint mask
/// changes.
#[derive(Clone, Debug, Default)]
struct Bisection {
    key: PatternKey,
    /// Original row of each permuted free row: half 0 is `0..split`, half 1 `split..sep`, the
    /// separator `sep..`, each in original order (the natural ordering's sweeps inside a part),
    /// a half ascending or descending to end next to the separator.
    row: Vec<u32>,
    split: usize,
    sep: usize,
    /// Per permuted row, starts into `slot` / `col` of its runs of blocks and the end: for a
    /// half's row its lower and upper blocks in the half, its blocks into the separator, and
    /// the end twice; for a separator row its lower blocks in half 0, in half 1 and in the
    /// separator, its upper blocks (in the separator), and the end. Each run ascends in
    /// permuted column.
    seg: Vec<[u32; 5]>,
    /// The rows of half 0 that separator rows read (ascending): a separator row's blocks in
    /// half 0 have their index in this list as `col`, so the thread that sweeps half 0 can
    /// hand over just these rows' values to the one that sweeps the separator.
    half0_boundary: Vec<u32>,
    /// Block index into `BlockMatrix::blocks`.
    slot: Vec<u32>,
    /// Permuted column.
    col: Vec<u32>,
}

impl Bisection {
    fn update(&mut self, p: &Arc<BlockPattern>, constrained: &[bool]) {
        if self.key.is_current(p, constrained) {
            return;
        }
        self.row.clear();
        self.seg.clear();
        self.half0_boundary.clear();
        self.slot.clear();
        self.col.clear();
        self.split = 0;
        self.sep = 0;
        let n = p.n();
        let Some(first) = (0..n).find(|&i| !constrained[i]) else {
            return;
        };
        let graph = FreeRows {
            pattern: p,
            constrained,
        };
        let is_free = |i: usize| !constrained[i];
        // Level sets from a pseudo-peripheral row: the last row reached from the first free
        // row (George–Liu).
        let start = ordering::pseudo_peripheral(&graph, first, is_free);
        let order = ordering::breadth_first(&graph, start, is_free);
        let weight = |i: usize| graph.neighbours(i).count() + 1;
        let total: usize = order.iter().map(|&i| weight(i)).sum();
        let touches_half0 =
            |part: &[u8], i: usize| ordering::on_boundary(&graph, i, |j| part[j] == 0);
        // part 0: the first rows of the order, part 1 the rest but the separator (part 2): the
        // rows of part 1 with a neighbour in part 0. Half 0 is sized so that the two halves
        // balance once the separator is taken out of half 1.
        let mut part = vec![1u8; n];
        let mut sep_weight = 0;
        for _ in 0..2 {
            part.fill(1);
            let half0 = ordering::balanced_prefix(&order, weight, total, sep_weight);
            for &i in &order[..half0] {
                part[i] = 0;
            }
            sep_weight = 0;
            for &i in &order {
                if part[i] == 1 && touches_half0(&part, i) {
                    sep_weight += weight(i);
                }
            }
        }
        for &i in &order {
            if part[i] == 1 && touches_half0(&part, i) {
                part[i] = 2;
            }
        }
        // each half in its rows' original order, ascending or descending: whichever ends at
        // the separator (judged by which side of the separator's mean original index the
        // half's lies), so that a forward sweep carries each half's updates into it
        let mean = |h: u8| -> f64 {
            let (sum, count) = (0..n)
                .filter(|&i| !constrained[i] && part[i] == h)
                .fold((0.0, 0usize), |(s, c), i| (s + i as f64, c + 1));
            sum / count.max(1) as f64
        };
        let sep_mean = mean(2);
        for h in 0..3u8 {
            let start = self.row.len();
            self.row.extend(
                (0..n)
                    .filter(|&i| !constrained[i] && part[i] == h)
                    .map(|i| i as u32),
            );
            if h < 2 && mean(h) > sep_mean {
                self.row[start..].reverse();
            }
            match h {
                0 => self.split = self.row.len(),
                1 => self.sep = self.row.len(),
                _ => {}
            }
        }
        let mut perm = vec![u32::MAX; n];
        for (pi, &i) in self.row.iter().enumerate() {
            perm[i as usize] = pi as u32;
        }
        let (split, sep) = (self.split, self.sep);
        let mut run_blocks: Vec<(u32, u32)> = Vec::new();
        for (pi, &i) in self.row.iter().enumerate() {
            let i = i as usize;
            let (a, b) = p.row_range(i);
            // the runs of the row's blocks (see `Bisection::seg`)
            let in_sep = pi >= sep;
            let run = |pj: usize| -> usize {
                match (in_sep, pj >= sep) {
                    (false, false) => usize::from(pj > pi),
                    (false, true) => 2,
                    (true, false) => usize::from(pj >= split),
                    (true, true) => 2 + usize::from(pj > pi),
                }
            };
            // each run in ascending permuted column (a half swept in descending original order
            // has its CSR row the other way round)
            let mut start = [0u32; 4];
            for (r, st) in start.iter_mut().enumerate() {
                *st = self.slot.len() as u32;
                run_blocks.clear();
                for s in a..b {
                    let j = p.col(s) as usize;
                    if j == i || constrained[j] {
                        continue;
                    }
                    let pj = perm[j];
                    if run(pj as usize) == r {
                        run_blocks.push((pj, s as u32));
                    }
                }
                run_blocks.sort_unstable();
                for &(pj, s) in &run_blocks {
                    self.slot.push(s);
                    self.col.push(pj);
                }
            }
            let end = self.slot.len() as u32;
            let seg = if in_sep {
                [start[0], start[1], start[2], start[3], end]
            } else {
                [start[0], start[1], start[2], end, end]
            };
            self.seg.push(seg);
        }
        // the half-0 rows separator rows read, ascending, and each one's place in that list
        let mut read = vec![false; split];
        for q in sep..self.row.len() {
            let [h0, h1, ..] = self.seg[q];
            for &c in &self.col[h0 as usize..h1 as usize] {
                read[c as usize] = true;
            }
        }
        let mut boundary_index = vec![u32::MAX; split];
        for (pj, _) in read.iter().enumerate().filter(|(_, r)| **r) {
            boundary_index[pj] = self.half0_boundary.len() as u32;
            self.half0_boundary.push(pj as u32);
        }
        for q in sep..self.row.len() {
            let [h0, h1, ..] = self.seg[q];
            for c in &mut self.col[h0 as usize..h1 as usize] {
                *c = boundary_index[*c as usize];
            }
        }
    }
}

/// Scratch of the bisected solve (permuted free-row vectors), kept across steps.
#[derive(Clone, Debug, Default)]
pub(crate) struct BisectedWorkspace {
    bis: Bisection,
    v: Vectors,
    /// `D̃⁻¹ = ω·D⁻¹` and `D̃ = D/ω` per permuted row.
    pinv: Vec<DMat3>,
    dg: Vec<DMat3>,
    /// The separator's `t` (rows `k`) and `ĉ` (rows `nsep + k`), handed from the thread that
    /// sweeps it backward to the other, which sweeps its half with `t` and the separator
    /// forward with both.
    hand_t: Handoff,
    /// Half 0's `u` on `Bisection::half0_boundary`, handed to the thread that sweeps the
    /// separator after half 1.
    hand_u: Handoff,
}

/// The vectors one CG round writes.
#[derive(Clone, Debug, Default)]
struct Vectors {
    /// `A·dv` in the original row order.
    product: Vec<DVec3>,
    rhs: Vec<DVec3>,
    r: Vec<DVec3>,
    c: Vec<DVec3>,
    t: Vec<DVec3>,
    u: Vec<DVec3>,
    x: Vec<DVec3>,
    z: Vec<DVec3>,
}

/// The system's own blocks, read through the bisection's slot list in sweep order.
#[derive(Clone, Copy)]
struct Slotted<'a> {
    blocks: &'a [DMat3],
    slot: &'a [u32],
}

impl Slotted<'_> {
    /// `f(block, col[q])` for the blocks `q` in `lo..hi`, in order (one bounds check per
    /// range, not per block).
    #[inline(always)]
    fn each(&self, lo: usize, hi: usize, col: &[u32], mut f: impl FnMut(DMat3, usize)) {
        for (&s, &c) in self.slot[lo..hi].iter().zip(&col[lo..hi]) {
            f(self.blocks[s as usize], c as usize);
        }
    }

    /// [`Slotted::each`] from `hi - 1` down to `lo`.
    #[inline(always)]
    fn each_rev(&self, lo: usize, hi: usize, col: &[u32], mut f: impl FnMut(DMat3, usize)) {
        for (&s, &c) in self.slot[lo..hi].iter().zip(&col[lo..hi]).rev() {
            f(self.blocks[s as usize], c as usize);
        }
    }
}

/// The read-only data of one part's sweeps (a half, or the separator).
#[derive(Clone, Copy)]
struct Half<'a> {
    /// First permuted row of the part.
    off: usize,
    /// First permuted row of the separator.
    sep: usize,
    seg: &'a [[u32; 5]],
    col: &'a [u32],
    blocks: Slotted<'a>,
    pinv: &'a [DMat3],
}

impl Half<'_> {
    /// `(D̃ + L)·y = rhs` on a half's rows for two right-hand sides at once (`rhs`, `y` the
    /// half's rows; each block loaded once, the same values as two separate sweeps). A half's
    /// lower blocks all lie in the half.
    fn lower2(&self, rhs: [&[DVec3]; 2], y: [&mut [DVec3]; 2]) {
        let [ra, rb] = rhs;
        let [ya, yb] = y;
        let off = self.off;
        for o in 0..ya.len() {
            let s = self.seg[off + o];
            let (mut a, mut b) = (ra[o], rb[o]);
            self.blocks
                .each(s[0] as usize, s[1] as usize, self.col, |m, c| {
                    a -= m * ya[c - off];
                    b -= m * yb[c - off];
                });
            let pinv = self.pinv[off + o];
            ya[o] = pinv * a;
            yb[o] = pinv * b;
        }
    }

    /// [`Half::lower2`] on the separator's rows, after both halves: `rhs` and `y` are whole
    /// permuted vectors (a separator row's lower blocks reach into both halves; those in half
    /// 0 name their row through `half0_boundary`).
    fn lower2_separator(&self, half0_boundary: &[u32], rhs: [&[DVec3]; 2], y: [&mut [DVec3]; 2]) {
        let [ra, rb] = rhs;
        let [ya, yb] = y;
        for q in self.sep..ya.len() {
            let s = self.seg[q];
            let (mut a, mut b) = (ra[q], rb[q]);
            self.blocks
                .each(s[0] as usize, s[1] as usize, self.col, |m, c| {
                    let c = half0_boundary[c] as usize;
                    a -= m * ya[c];
                    b -= m * yb[c];
                });
            self.blocks
                .each(s[1] as usize, s[3] as usize, self.col, |m, c| {
                    a -= m * ya[c];
                    b -= m * yb[c];
                });
            let pinv = self.pinv[q];
            ya[q] = pinv * a;
            yb[q] = pinv * b;
        }
    }

    /// `(D̃ + U)·t = c` on a half's rows, first setting `c ← z + β·c` when `beta` is given
    /// (the previous iteration's direction update, fused). `t` and `c` are the half's rows;
    /// `ts(k)` is the separator's `t` at its row `k`, already swept.
    ///
    /// A row subtracts its blocks from the farthest column down to the nearest (the
    /// separator's first): the nearest is usually the row swept just before, whose `t` is the
    /// last to be ready, so the chain from row to row runs through one block product instead
    /// of the whole row's sum (the forward sweeps' ascending columns already end at their
    /// nearest). The torso's solve median is 8.38–8.43 ms in this order, 8.71–8.85 ms with
    /// the nearest column first.
    fn upper(
        &self,
        c: &mut [DVec3],
        z: &[DVec3],
        beta: Option<f64>,
        t: &mut [DVec3],
        ts: impl Fn(usize) -> DVec3,
    ) {
        let (off, sep) = (self.off, self.sep);
        for o in (0..t.len()).rev() {
            if let Some(beta) = beta {
                c[o] = z[o] + beta * c[o];
            }
            let s = self.seg[off + o];
            let mut acc = c[o];
            self.blocks
                .each_rev(s[2] as usize, s[3] as usize, self.col, |m, c| {
                    acc -= m * ts(c - sep);
                });
            self.blocks
                .each_rev(s[1] as usize, s[2] as usize, self.col, |m, c| {
                    acc -= m * t[c - off];
                });
            t[o] = self.pinv[off + o] * acc;
        }
    }

    /// [`Half::upper`] on the separator's rows (`c`, `z`, `t` the separator's), whose upper
    /// blocks all lie in the separator: the first part of a backward sweep.
    fn upper_separator(&self, c: &mut [DVec3], z: &[DVec3], beta: Option<f64>, t: &mut [DVec3]) {
        let sep = self.sep;
        for o in (0..t.len()).rev() {
            if let Some(beta) = beta {
                c[o] = z[o] + beta * c[o];
            }
            let s = self.seg[sep + o];
            let mut acc = c[o];
            self.blocks
                .each_rev(s[3] as usize, s[4] as usize, self.col, |m, c| {
                    acc -= m * t[c - sep];
                });
            t[o] = self.pinv[sep + o] * acc;
        }
    }
}

/// Values one thread hands the other in the middle of an iteration's sweeps (the few rows of
/// its part that the other's rows read), as the bits of their coordinates, with a flag: the writer stores
/// the values and then opens the flag (release), the reader waits for it (acquire) and
/// loads them. Only the reader of a `rayon::join`'s second closure waits, and only on its
/// first: that one runs first on the calling thread, and the second either runs after it
/// there or beside it on another thread, so the wait always ends. The values are the same
/// bits whichever thread computes them.
#[derive(Debug, Default)]
struct Handoff {
    bits: Vec<AtomicU64>,
    ready: AtomicBool,
}

/// See [`Handoff::open_on_drop`].
struct OpenOnDrop<'a>(&'a Handoff);

impl Drop for OpenOnDrop<'_> {
    fn drop(&mut self) {
        self.0.open();
    }
}

impl Clone for Handoff {
    /// A fresh, closed hand-off of the same size (the values are scratch).
    fn clone(&self) -> Self {
        let mut h = Self::default();
        h.resize(self.bits.len() / 3);
        h
    }
}

impl Handoff {
    fn resize(&mut self, rows: usize) {
        self.bits.resize_with(3 * rows, || AtomicU64::new(0));
    }

    fn close(&self) {
        self.ready.store(false, Ordering::Relaxed);
    }

    fn put(&self, k: usize, v: DVec3) {
        for (a, x) in self.bits[3 * k..3 * k + 3].iter().zip(v.to_array()) {
            a.store(x.to_bits(), Ordering::Relaxed);
        }
    }

    fn open(&self) {
        self.ready.store(true, Ordering::Release);
    }

    /// Opens the flag when dropped, so that a writer that panics before [`Handoff::open`]
    /// does not leave its reader waiting (the join then ends and passes the panic on).
    fn open_on_drop(&self) -> OpenOnDrop<'_> {
        OpenOnDrop(self)
    }

    fn wait(&self) {
        while !self.ready.load(Ordering::Acquire) {
            std::hint::spin_loop();
        }
    }

    fn get(&self, k: usize) -> DVec3 {
        let b = &self.bits[3 * k..3 * k + 3];
        DVec3::new(
            f64::from_bits(b[0].load(Ordering::Relaxed)),
            f64::from_bits(b[1].load(Ordering::Relaxed)),
            f64::from_bits(b[2].load(Ordering::Relaxed)),
        )
    }
}

/// Runs `f(0)` and `f(1)` (the two halves), in parallel when the system is large.
fn both<A: Send, B: Send>(
    large: bool,
    f0: impl FnOnce() -> A + Send,
    f1: impl FnOnce() -> B + Send,
) -> (A, B) {
    if large {
        crate::par::join(f0, f1)
    } else {
        (f0(), f1())
    }
}

/// Block SSOR-PCG with the bisected preconditioner (module docs); the same filtering,
/// stopping test and result as [`crate::solve::solve_pcg_with`] up to the preconditioner.
pub(crate) fn solve(
    sys: CgSystem<'_>,
    dv: &mut [DVec3],
    omega: f64,
    ws: &mut BisectedWorkspace,
    initial_product: Option<&mut Vec<DVec3>>,
) -> Result<SolveInfo, SolveError> {
    // One entry into the rayon pool for the whole solve, so the per-iteration joins are cheap.
    crate::par::in_pool(|| solve_in_pool(sys, dv, omega, ws, initial_product))
}

fn solve_in_pool(
    sys: CgSystem<'_>,
    dv: &mut [DVec3],
    omega: f64,
    ws: &mut BisectedWorkspace,
    initial_product: Option<&mut Vec<DVec3>>,
) -> Result<SolveInfo, SolveError> {
    let CgSystem {
        a,
        b,
        constrained,
        settings,
    } = sys;
    let p = &*a.pattern;
    ws.bis.update(&a.pattern, constrained);
    let nf = ws.bis.row.len();
    let split = ws.bis.split;
    // the separator's `t` and `ĉ` (rows `k` and `nsep + k`)
    ws.hand_t.resize(2 * (nf - ws.bis.sep));
    ws.hand_u.resize(ws.bis.half0_boundary.len());
    let v = &mut ws.v;
    // every vector but `x` is written before it is read
    for v in [&mut v.rhs, &mut v.r, &mut v.c, &mut v.t, &mut v.u, &mut v.z] {
        v.resize(nf, DVec3::ZERO);
    }
    v.product.resize(p.n(), DVec3::ZERO);
    let large = nf >= PAR_MIN_ROWS;
    ws.pinv.resize(nf, DMat3::ZERO);
    ws.dg.resize(nf, DMat3::ZERO);
    {
        let rows = &ws.bis.row;
        let diag = |off: usize, pinv: &mut [DMat3], dg: &mut [DMat3]| {
            for (o, (pi, di)) in pinv.iter_mut().zip(dg.iter_mut()).enumerate() {
                let d = a.blocks[p.diag_slot(rows[off + o] as usize)];
                *pi = omega * block_inverse(d);
                *di = d * (1.0 / omega);
            }
        };
        let (p0, p1) = ws.pinv.split_at_mut(split);
        let (d0, d1) = ws.dg.split_at_mut(split);
        both(large, || diag(0, p0, d0), || diag(split, p1, d1));
    }
    match initial_product {
        Some(q) if q.len() == v.product.len() => std::mem::swap(q, &mut v.product),
        _ => a.mul_vec(dv, &mut v.product),
    }
    let ctx = CgRun {
        a,
        b,
        constrained,
        settings,
        omega,
        bis: &ws.bis,
        pinv: &ws.pinv,
        dg: &ws.dg,
        hand_t: &ws.hand_t,
        hand_u: &ws.hand_u,
        large,
    };
    let slotted = Slotted {
        blocks: &a.blocks,
        slot: &ws.bis.slot,
    };
    ctx.run(slotted, v, dv, settings.max_iterations)
}

/// What the CG run of one solve reads.
struct CgRun<'a> {
    a: &'a BlockMatrix,
    b: &'a [DVec3],
    constrained: &'a [bool],
    settings: &'a CgSettings,
    omega: f64,
    bis: &'a Bisection,
    pinv: &'a [DMat3],
    dg: &'a [DMat3],
    hand_t: &'a Handoff,
    hand_u: &'a Handoff,
    large: bool,
}

impl CgRun<'_> {
    /// The CG run from `dv`, whose product `A·dv` is in `v.product`, adding its correction to
    /// `dv`. At most `max_iterations` iterations.
    fn run(
        &self,
        blocks: Slotted<'_>,
        v: &mut Vectors,
        dv: &mut [DVec3],
        max_iterations: usize,
    ) -> Result<SolveInfo, SolveError> {
        let (bis, dg, large) = (self.bis, self.dg, self.large);
        let nf = bis.row.len();
        let (split, sep) = (bis.split, bis.sep);
        let w2 = 2.0 - self.omega;
        let parts = [0, split, sep].map(|off| Half {
            off,
            sep,
            seg: &bis.seg,
            col: &bis.col,
            blocks,
            pinv: self.pinv,
        });
        let (hand_t, hand_u) = (self.hand_t, self.hand_u);
        let energy = |y: &[DVec3]| -> f64 { (0..nf).map(|q| y[q].dot(dg[q] * y[q])).sum() };
        // δ0 = (Sb)ᵀ P⁻¹ (Sb) = b̂ᵀ D̃ b̂, b̂ = (D̃ + L)⁻¹ Sb (into `u`, free until the loop),
        // and r̂ = (D̃ + L)⁻¹ S(b − A·dv), in one pair of sweeps; ĉ = D̃ r̂. CG runs on
        // ŷ = (D̃ + U)·e for the correction e of `dv`, but `x` accumulates e itself: ŷ moves
        // by α·ĉ, so e moves by α·(D̃ + U)⁻¹ĉ = α·t, which the iteration's backward sweep has
        // just computed (no closing sweep)
        v.x.clear();
        v.x.resize(nf, DVec3::ZERO);
        for (q, &i) in bis.row.iter().enumerate() {
            v.rhs[q] = self.b[i as usize];
            v.c[q] = self.b[i as usize] - v.product[i as usize];
        }
        {
            let (b0, b1) = v.rhs[..sep].split_at(split);
            let (c0, c1) = v.c[..sep].split_at(split);
            let (u0, u1) = v.u[..sep].split_at_mut(split);
            let (r0, r1) = v.r[..sep].split_at_mut(split);
            both(
                large,
                || parts[0].lower2([b0, c0], [u0, r0]),
                || parts[1].lower2([b1, c1], [u1, r1]),
            );
        }
        parts[2].lower2_separator(&bis.half0_boundary, [&v.rhs, &v.c], [&mut v.u, &mut v.r]);
        let delta0 = energy(&v.u);
        if !delta0.is_finite() {
            return Err(SolveError::NonFinite);
        }
        if delta0 == 0.0 {
            return Ok(SolveInfo::default());
        }
        let stop = self.settings.threshold(self.a, self.constrained, delta0);
        for q in 0..nf {
            v.c[q] = dg[q] * v.r[q];
        }
        let mut delta: f64 = (0..nf).map(|q| v.r[q].dot(v.c[q])).sum();
        let (r, c, t, u, x, z) = (&mut v.r, &mut v.c, &mut v.t, &mut v.u, &mut v.x, &mut v.z);
        let mut beta = None;
        let mut it = 0;
        while delta > stop && it < max_iterations {
            // One join per iteration for both sweeps, each thread running its half's backward
            // sweep and then its forward sweep (a forward row needs the backward sweep's `t`
            // and `ĉ` of its own row only):
            // - backward, t = (D̃ + U)⁻¹ ĉ after ĉ ← z + β ĉ when `beta` is given: the
            //   separator first, on the calling thread, which hands its `t` and `ĉ` over and goes
            //   on with half 0; half 1 waits for the hand-off;
            // - forward, u = (D̃ + L)⁻¹ (ĉ − (2 − ω) D̃ t): each half right after its backward
            //   sweep, then the separator on the thread of half 1, once half 0 has handed over
            //   its rows next to it; q̂ = t + u; ĉᵀq̂.
            let nsep = nf - sep;
            let cq = {
                let (c01, cs) = c.split_at_mut(sep);
                let (z01, zs) = z.split_at(sep);
                let (t01, ts) = t.split_at_mut(sep);
                let (u01, us) = u.split_at_mut(sep);
                let (c0, c1) = c01.split_at_mut(split);
                let (z0, z1) = z01.split_at(split);
                let (t0, t1) = t01.split_at_mut(split);
                let (u0, u1) = u01.split_at_mut(split);
                // the forward sweep of half `h` (`cc`, `tt`, `us`: its rows)
                let sweep = |h: usize, cc: &[DVec3], tt: &[DVec3], us: &mut [DVec3]| -> f64 {
                    let hf = parts[h];
                    let mut cq = 0.0;
                    let off = hf.off;
                    for o in 0..us.len() {
                        let q = off + o;
                        let s = hf.seg[q];
                        let mut acc = cc[o] - w2 * (dg[q] * tt[o]);
                        hf.blocks
                            .each(s[0] as usize, s[1] as usize, hf.col, |m, c| {
                                acc -= m * us[c - off];
                            });
                        us[o] = hf.pinv[q] * acc;
                        cq += cc[o].dot(tt[o] + us[o]);
                    }
                    cq
                };
                // the separator's forward sweep (its `t` and `ĉ` through the hand-off)
                let separator = |u1: &[DVec3], us: &mut [DVec3]| -> f64 {
                    let sp = parts[2];
                    let mut cq = 0.0;
                    for (o, q) in (sep..nf).enumerate() {
                        let s = sp.seg[q];
                        let (cc, tt) = (hand_t.get(nsep + o), hand_t.get(o));
                        let mut acc = cc - w2 * (dg[q] * tt);
                        sp.blocks
                            .each(s[0] as usize, s[1] as usize, sp.col, |m, c| {
                                acc -= m * hand_u.get(c);
                            });
                        sp.blocks
                            .each(s[1] as usize, s[2] as usize, sp.col, |m, c| {
                                acc -= m * u1[c - split];
                            });
                        sp.blocks
                            .each(s[2] as usize, s[3] as usize, sp.col, |m, c| {
                                acc -= m * us[c - sep];
                            });
                        us[o] = sp.pinv[q] * acc;
                        cq += cc.dot(tt + us[o]);
                    }
                    cq
                };
                hand_t.close();
                hand_u.close();
                let (a0, (a1, a2)) = both(
                    large,
                    || {
                        let _opened_t = hand_t.open_on_drop();
                        let _opened_u = hand_u.open_on_drop();
                        parts[2].upper_separator(cs, zs, beta, ts);
                        for (k, (&tv, &cv)) in ts.iter().zip(cs.iter()).enumerate() {
                            hand_t.put(k, tv);
                            hand_t.put(nsep + k, cv);
                        }
                        hand_t.open();
                        parts[0].upper(c0, z0, beta, t0, |k| ts[k]);
                        let a0 = sweep(0, c0, t0, u0);
                        for (k, &q) in bis.half0_boundary.iter().enumerate() {
                            hand_u.put(k, u0[q as usize]);
                        }
                        hand_u.open();
                        a0
                    },
                    || {
                        hand_t.wait();
                        parts[1].upper(c1, z1, beta, t1, |k| hand_t.get(k));
                        let a1 = sweep(1, c1, t1, u1);
                        hand_u.wait();
                        (a1, separator(u1, us))
                    },
                );
                a0 + a1 + a2
            };
            if cq <= 0.0 || !cq.is_finite() {
                if !cq.is_finite() {
                    return Err(SolveError::NonFinite);
                }
                break;
            }
            let alpha = delta / cq;
            let old = delta;
            delta = {
                let (tt, uu) = (&*t, &*u);
                let (x0, x1) = x.split_at_mut(split);
                let (r0, r1) = r.split_at_mut(split);
                let (z0, z1) = z.split_at_mut(split);
                let update = |off: usize, xs: &mut [DVec3], rs: &mut [DVec3], zs: &mut [DVec3]| {
                    let mut d = 0.0;
                    for o in 0..xs.len() {
                        let q = off + o;
                        xs[o] += alpha * tt[q];
                        rs[o] -= alpha * (tt[q] + uu[q]);
                        zs[o] = dg[q] * rs[o];
                        d += rs[o].dot(zs[o]);
                    }
                    d
                };
                let (d0, d1) = both(
                    large,
                    || update(0, x0, r0, z0),
                    || update(split, x1, r1, z1),
                );
                d0 + d1
            };
            beta = Some(delta / old);
            it += 1;
        }
        if !delta.is_finite() {
            return Err(SolveError::NonFinite);
        }
        if it > 0 {
            for (q, &i) in bis.row.iter().enumerate() {
                dv[i as usize] += x[q];
            }
        }
        Ok(SolveInfo {
            iterations: it,
            relative_residual: (delta / delta0).max(0.0).sqrt(),
            refinements: 0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The segments of every row hold each of its free off-diagonal blocks once, in the
    /// runs `Bisection::seg` describes (each ascending), and no block couples the two halves.
    fn check_segments(b: &Bisection, p: &BlockPattern, constrained: &[bool]) {
        let (split, sep) = (b.split, b.sep);
        let half = |q: usize| usize::from(q >= split);
        for (pi, s) in b.seg.iter().enumerate() {
            let i = b.row[pi] as usize;
            let free = (0..p.n())
                .filter(|&j| j != i && !constrained[j] && p.slot(i as u32, j as u32).is_some())
                .count();
            assert_eq!((s[4] - s[0]) as usize, free, "row {i}");
            assert!(s.windows(2).all(|w| w[0] <= w[1]));
            // permuted column of each block (a separator row's blocks in half 0 name it
            // through the boundary list)
            let pcol = |q: usize| -> usize {
                let c = b.col[q] as usize;
                if pi >= sep && q < s[1] as usize {
                    b.half0_boundary[c] as usize
                } else {
                    c
                }
            };
            for q in s[0] as usize..s[4] as usize {
                assert_eq!(p.col(b.slot[q] as usize), b.row[pcol(q)]);
                let run_start = s.contains(&(q as u32));
                assert!(run_start || pcol(q - 1) < pcol(q), "row {i}");
            }
            let cols = |lo: u32, hi: u32| (lo as usize..hi as usize).map(pcol);
            if pi < sep {
                assert!(cols(s[0], s[1]).all(|c| c < pi && half(c) == half(pi)));
                assert!(cols(s[1], s[2]).all(|c| c > pi && c < sep && half(c) == half(pi)));
                assert!(cols(s[2], s[3]).all(|c| c >= sep));
                assert_eq!(s[3], s[4]);
            } else {
                assert!(cols(s[0], s[1]).all(|c| c < split));
                assert!(cols(s[1], s[2]).all(|c| (split..sep).contains(&c)));
                assert!(cols(s[2], s[3]).all(|c| c >= sep && c < pi));
                assert!(cols(s[3], s[4]).all(|c| c > pi));
            }
        }
        // the boundary list is exactly the half-0 rows that separator rows read
        let mut read: Vec<u32> = (sep..b.row.len())
            .flat_map(|q| {
                let s = b.seg[q];
                (s[0] as usize..s[1] as usize).map(|k| b.half0_boundary[b.col[k] as usize])
            })
            .collect();
        read.sort_unstable();
        read.dedup();
        assert_eq!(read, b.half0_boundary);
    }

    /// A path graph 0–1–…–9, bisected from the end 9: half 0 is 5–9, the separator the one
    /// row of the other side next to it (4), half 1 the rest, both halves ordered towards
    /// the separator.
    #[test]
    fn bisection_of_a_path_has_a_one_row_separator() {
        let n = 10;
        let pairs: Vec<(u32, u32)> = (0..n as u32 - 1).map(|i| (i, i + 1)).collect();
        let p = Arc::new(BlockPattern::symmetric(n, pairs));
        let mut b = Bisection::default();
        b.update(&p, &[false; 10]);
        // half 0 runs towards the separator: down from 9
        assert_eq!(b.row, [9, 8, 7, 6, 5, 0, 1, 2, 3, 4]);
        assert_eq!((b.split, b.sep), (5, 9));
        check_segments(&b, &p, &[false; 10]);
        // a constrained row is left out
        let mut mask = [false; 10];
        mask[3] = true;
        b.update(&p, &mask);
        assert_eq!(b.row.len(), 9);
        assert!(!b.row.contains(&3));
        check_segments(&b, &p, &mask);
    }

    /// A 12 × 12 grid with diagonals (like a triangulated sheet): the separator is one line
    /// of the grid, small against the halves, which balance.
    #[test]
    fn bisection_of_a_grid_has_a_small_separator() {
        let w = 12u32;
        let id = |x: u32, y: u32| y * w + x;
        let mut pairs = Vec::new();
        for y in 0..w {
            for x in 0..w {
                if x + 1 < w {
                    pairs.push((id(x, y), id(x + 1, y)));
                }
                if y + 1 < w {
                    pairs.push((id(x, y), id(x, y + 1)));
                }
                if x + 1 < w && y + 1 < w {
                    pairs.push((id(x, y), id(x + 1, y + 1)));
                }
            }
        }
        let n = (w * w) as usize;
        let p = Arc::new(BlockPattern::symmetric(n, pairs));
        let mut constrained = vec![false; n];
        constrained[0] = true;
        let mut b = Bisection::default();
        b.update(&p, &constrained);
        assert_eq!(b.row.len(), n - 1);
        let (h0, h1, s) = (b.split, b.sep - b.split, b.row.len() - b.sep);
        assert!(s > 0 && s <= 2 * w as usize, "separator {s}");
        assert!(h0.abs_diff(h1) <= w as usize, "halves {h0} / {h1}");
        check_segments(&b, &p, &constrained);
    }
}
