//! Block SSOR-PCG on the two halves of a breadth-first bisection of the matrix graph, the two
//! halves' sweeps running in parallel ([`crate::solve::Preconditioner::BlockSsorBisected`]).
//!
//! Plain block SSOR ([`crate::solve::Preconditioner::BlockSsor`]) is a chain of serial sweeps.
//! Here the free rows are split into two halves with a small interface (the two ends of a
//! breadth-first ordering from a pseudo-peripheral row, balanced by stored blocks: for a limb
//! or a torso tube the interface is one cross-section). The preconditioner is block SSOR on
//! each half, `P = (D̃ + L')·D̃⁻¹·(D̃ + U')`, `L'` the strictly lower blocks inside a half and
//! `U' = L'ᵀ`; the blocks coupling the halves, `C = A − D − L' − U'`, stay in the operator.
//! Eisenstat's trick then gives `Â·p = t + (D̃ + L')⁻¹·(p − (2 − ω)·D̃·t + C·t)`,
//! `t = (D̃ + U')⁻¹·p`: per iteration one backward sweep per half, then one forward sweep per
//! half that also applies the (few) coupling blocks to `t`, each pair running on two threads.
//! Each half is swept in a fixed order and the two halves' sums are added in a fixed order,
//! so the result is bit-identical whatever the rayon thread count.

use crate::prefetch::{Prefetch, ROWS_AHEAD};
use crate::solve::{CgSettings, PatternKey, SolveError, SolveInfo, block_inverse};
use crate::sparse::{BlockMatrix, BlockPattern};
use glam::{DMat3, DVec3, Mat3};
use std::collections::VecDeque;
use std::sync::Arc;

/// Below this many free rows the two halves run one after the other on the calling thread
/// (same result).
const PAR_MIN_ROWS: usize = 1024;

/// The bisection and each free row's blocks, rebuilt when the pattern or the constraint mask
/// changes.
#[derive(Clone, Debug, Default)]
struct Bisection {
    key: PatternKey,
    /// Original row of each permuted free row: half 0 is `0..split`, half 1 `split..`, each
    /// in ascending original order (the natural ordering's sweeps inside a half).
    row: Vec<u32>,
    split: usize,
    /// Per permuted row: starts of its in-half lower, in-half upper and coupling blocks and
    /// the end, into `slot` / `col`.
    seg: Vec<[u32; 4]>,
    /// Block index into `BlockMatrix::blocks`.
    slot: Vec<u32>,
    /// Permuted column.
    col: Vec<u32>,
}

/// Free neighbours of free row `i`.
fn neighbours<'a>(
    p: &'a BlockPattern,
    constrained: &'a [bool],
    i: usize,
) -> impl Iterator<Item = usize> + 'a {
    let (a, b) = p.row_range(i);
    (a..b)
        .map(move |k| p.col(k) as usize)
        .filter(move |&j| j != i && !constrained[j])
}

/// Breadth-first order of the free rows from `start` (then from each unvisited free row in
/// ascending order, for other components).
fn bfs_order(p: &BlockPattern, constrained: &[bool], start: usize) -> Vec<usize> {
    let n = p.n();
    let mut seen = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut queue = VecDeque::new();
    let starts = std::iter::once(start).chain((0..n).filter(|&i| !constrained[i]));
    for s in starts {
        if seen[s] || constrained[s] {
            continue;
        }
        seen[s] = true;
        queue.push_back(s);
        while let Some(i) = queue.pop_front() {
            order.push(i);
            for j in neighbours(p, constrained, i) {
                if !seen[j] {
                    seen[j] = true;
                    queue.push_back(j);
                }
            }
        }
    }
    order
}

impl Bisection {
    fn update(&mut self, p: &Arc<BlockPattern>, constrained: &[bool]) {
        if self.key.is_current(p, constrained) {
            return;
        }
        self.row.clear();
        self.seg.clear();
        self.slot.clear();
        self.col.clear();
        self.split = 0;
        let n = p.n();
        let Some(first) = (0..n).find(|&i| !constrained[i]) else {
            return;
        };
        // Pseudo-peripheral start: the last row reached from the first free row (George–Liu).
        let probe = bfs_order(p, constrained, first);
        let start = probe.last().copied().unwrap_or(first);
        let order = bfs_order(p, constrained, start);
        let weight = |i: usize| neighbours(p, constrained, i).count() + 1;
        let total: usize = order.iter().map(|&i| weight(i)).sum();
        let mut half = vec![1u8; n];
        let mut acc = 0;
        for &i in &order {
            if 2 * acc >= total {
                break;
            }
            half[i] = 0;
            acc += weight(i);
        }
        for h in 0..2u8 {
            self.row.extend(
                (0..n)
                    .filter(|&i| !constrained[i] && half[i] == h)
                    .map(|i| i as u32),
            );
            if h == 0 {
                self.split = self.row.len();
            }
        }
        let mut perm = vec![u32::MAX; n];
        for (pi, &i) in self.row.iter().enumerate() {
            perm[i as usize] = pi as u32;
        }
        for (pi, &i) in self.row.iter().enumerate() {
            let i = i as usize;
            let (a, b) = p.row_range(i);
            let mut seg = [self.slot.len() as u32; 4];
            // 0: lower in the half, 1: upper in the half, 2: the other half
            for part in 0..3 {
                seg[part] = self.slot.len() as u32;
                for k in a..b {
                    let j = p.col(k) as usize;
                    if j == i || constrained[j] {
                        continue;
                    }
                    let pj = perm[j] as usize;
                    let same_half = (pj < self.split) == (pi < self.split);
                    let kind = if !same_half {
                        2
                    } else if pj < pi {
                        0
                    } else {
                        1
                    };
                    if kind == part {
                        self.slot.push(k as u32);
                        self.col.push(pj as u32);
                    }
                }
            }
            seg[3] = self.slot.len() as u32;
            self.seg.push(seg);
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
    /// The off-diagonal free blocks in sweep order, rounded to `f32` (mixed precision only).
    packed: Vec<Mat3>,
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

/// How the sweeps read an off-diagonal block, by its position `q` in the sweep order.
trait SweepBlocks: Copy + Send + Sync {
    /// `f(block, col[q])` for the blocks `q` in `lo..hi`, in order (one bounds check per
    /// range, not per block).
    fn each(&self, lo: usize, hi: usize, col: &[u32], f: impl FnMut(DMat3, usize));
    /// [`SweepBlocks::each`] from `hi - 1` down to `lo`.
    fn each_rev(&self, lo: usize, hi: usize, col: &[u32], f: impl FnMut(DMat3, usize));
    /// Prefetches the blocks `lo..hi` (a hint: no effect on results).
    fn prefetch(&self, pf: Prefetch, lo: usize, hi: usize);
}

/// The system's own `f64` blocks, through the bisection's slot list.
#[derive(Clone, Copy)]
struct Slotted<'a> {
    blocks: &'a [DMat3],
    slot: &'a [u32],
}

impl SweepBlocks for Slotted<'_> {
    #[inline(always)]
    fn each(&self, lo: usize, hi: usize, col: &[u32], mut f: impl FnMut(DMat3, usize)) {
        for (&s, &c) in self.slot[lo..hi].iter().zip(&col[lo..hi]) {
            f(self.blocks[s as usize], c as usize);
        }
    }
    #[inline(always)]
    fn each_rev(&self, lo: usize, hi: usize, col: &[u32], mut f: impl FnMut(DMat3, usize)) {
        for (&s, &c) in self.slot[lo..hi].iter().zip(&col[lo..hi]).rev() {
            f(self.blocks[s as usize], c as usize);
        }
    }
    /// A segment's slots ascend inside one CSR row, so its blocks lie between its first and
    /// last slot's.
    #[inline(always)]
    fn prefetch(&self, pf: Prefetch, lo: usize, hi: usize) {
        if hi > lo {
            let (a, b) = (self.slot[lo] as usize, self.slot[hi - 1] as usize);
            pf.range(&self.blocks[a], &self.blocks[b]);
        }
    }
}

/// `f32` copies in sweep order ([`BisectedWorkspace::packed`]), widened to `f64` for each
/// product: half the memory traffic of [`Slotted`], which bounds the sweeps once the blocks
/// outgrow the cache.
#[derive(Clone, Copy)]
struct Packed<'a>(&'a [Mat3]);

impl SweepBlocks for Packed<'_> {
    #[inline(always)]
    fn each(&self, lo: usize, hi: usize, col: &[u32], mut f: impl FnMut(DMat3, usize)) {
        for (m, &c) in self.0[lo..hi].iter().zip(&col[lo..hi]) {
            f(widen(m), c as usize);
        }
    }
    #[inline(always)]
    fn each_rev(&self, lo: usize, hi: usize, col: &[u32], mut f: impl FnMut(DMat3, usize)) {
        for (m, &c) in self.0[lo..hi].iter().zip(&col[lo..hi]).rev() {
            f(widen(m), c as usize);
        }
    }
    #[inline(always)]
    fn prefetch(&self, pf: Prefetch, lo: usize, hi: usize) {
        if hi > lo {
            pf.range(&self.0[lo], &self.0[hi - 1]);
        }
    }
}

/// An `f32` block widened to `f64`.
#[inline(always)]
fn widen(m: &Mat3) -> DMat3 {
    DMat3::from_cols(
        m.x_axis.as_dvec3(),
        m.y_axis.as_dvec3(),
        m.z_axis.as_dvec3(),
    )
}

/// The read-only data of one half's sweeps.
#[derive(Clone, Copy)]
struct Half<'a, B> {
    /// First permuted row of the half.
    off: usize,
    seg: &'a [[u32; 4]],
    col: &'a [u32],
    blocks: B,
    pinv: &'a [DMat3],
    /// Each sweep asks for the blocks of the row [`ROWS_AHEAD`] rows ahead.
    pf: Prefetch,
}

impl<B: SweepBlocks> Half<'_, B> {
    /// `(D̃ + L')·y = rhs` on this half for two right-hand sides at once (`rhs`, `y` the
    /// half's rows; each block loaded once, the same values as two separate sweeps).
    fn lower2(&self, rhs: [&[DVec3]; 2], y: [&mut [DVec3]; 2]) {
        let [ra, rb] = rhs;
        let [ya, yb] = y;
        let off = self.off;
        for o in 0..ya.len() {
            if o + ROWS_AHEAD < ya.len() {
                let ahead = self.seg[off + o + ROWS_AHEAD];
                self.blocks
                    .prefetch(self.pf, ahead[0] as usize, ahead[1] as usize);
            }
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

    /// `(D̃ + U')·t = c` on this half, first setting `c ← z + β·c` when `beta` is given (the
    /// previous iteration's direction update, fused).
    ///
    /// A row subtracts its blocks from the farthest column down to the nearest: the nearest
    /// is usually the row swept just before, whose `t` is the last to be ready, so the chain
    /// from row to row runs through one block product instead of the whole row's sum (the
    /// forward sweeps' ascending columns already end at their nearest). Measured: the torso's
    /// solve median 8.71–8.85 → 8.38–8.43 ms (docs/benchmarks.md, session 12).
    fn upper(&self, c: &mut [DVec3], z: &[DVec3], beta: Option<f64>, t: &mut [DVec3]) {
        let off = self.off;
        for o in (0..t.len()).rev() {
            if let Some(beta) = beta {
                c[o] = z[o] + beta * c[o];
            }
            if o >= ROWS_AHEAD {
                let ahead = self.seg[off + o - ROWS_AHEAD];
                self.blocks
                    .prefetch(self.pf, ahead[1] as usize, ahead[2] as usize);
            }
            let s = self.seg[off + o];
            let mut acc = c[o];
            self.blocks
                .each_rev(s[1] as usize, s[2] as usize, self.col, |m, c| {
                    acc -= m * t[c - off];
                });
            t[o] = self.pinv[off + o] * acc;
        }
    }
}

/// Runs `f(0)` and `f(1)` (the two halves), in parallel when the system is large.
fn both<A: Send, B: Send>(
    large: bool,
    f0: impl FnOnce() -> A + Send,
    f1: impl FnOnce() -> B + Send,
) -> (A, B) {
    if large {
        rayon::join(f0, f1)
    } else {
        (f0(), f1())
    }
}

/// The most `f32` rounds (the first and its refinements) of a mixed-precision solve before it
/// finishes with an `f64` round.
const MIXED_ROUNDS: usize = 4;

/// Block SSOR-PCG with the bisected preconditioner (module docs); the same filtering,
/// stopping test and result as [`crate::solve::solve_pcg_with`] up to the preconditioner.
///
/// With `mixed`, the sweeps (which also apply the operator, by Eisenstat's trick) read `f32`
/// copies of the off-diagonal blocks, so CG solves a system within `f32` rounding of `A`.
/// Its answer is then checked against `A` itself: the residual `b − A·dv` is computed in
/// `f64` and measured against the same threshold as the iterations', in their norm (the
/// preconditioner's, within `f32` rounding of the `f64` solve's). If it is above the
/// threshold, CG runs again from `dv` on that residual (iterative refinement); after
/// [`MIXED_ROUNDS`] `f32` rounds in all, or if CG breaks down on the `f32` operator, a last
/// round reads the `f64` blocks. So a returned `dv` passes the same test against `A` as the
/// `f64` solve's, unless the iteration cap was hit.
#[allow(clippy::too_many_arguments)]
pub(crate) fn solve(
    a: &BlockMatrix,
    b: &[DVec3],
    constrained: &[bool],
    dv: &mut [DVec3],
    settings: &CgSettings,
    omega: f64,
    mixed: bool,
    ws: &mut BisectedWorkspace,
    initial_product: Option<&mut Vec<DVec3>>,
) -> Result<SolveInfo, SolveError> {
    // One entry into the rayon pool for the whole solve, so the per-iteration joins are cheap.
    rayon::scope(|_| {
        solve_in_pool(
            a,
            b,
            constrained,
            dv,
            settings,
            omega,
            mixed,
            ws,
            initial_product,
        )
    })
}

#[allow(clippy::too_many_arguments)]
fn solve_in_pool(
    a: &BlockMatrix,
    b: &[DVec3],
    constrained: &[bool],
    dv: &mut [DVec3],
    settings: &CgSettings,
    omega: f64,
    mixed: bool,
    ws: &mut BisectedWorkspace,
    initial_product: Option<&mut Vec<DVec3>>,
) -> Result<SolveInfo, SolveError> {
    let p = &*a.pattern;
    ws.bis.update(&a.pattern, constrained);
    let nf = ws.bis.row.len();
    let split = ws.bis.split;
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
    let ctx = RoundContext {
        a,
        b,
        constrained,
        settings,
        omega,
        bis: &ws.bis,
        pinv: &ws.pinv,
        dg: &ws.dg,
        large,
    };
    let slotted = Slotted {
        blocks: &a.blocks,
        slot: &ws.bis.slot,
    };
    if !mixed {
        let round = ctx.round(slotted, v, dv, None, settings.max_iterations)?;
        return Ok(round.info(round.iterations, 0));
    }
    {
        let slot = &ws.bis.slot;
        let cut = ws.bis.seg.get(split).map_or(slot.len(), |s| s[0] as usize);
        ws.packed.resize(slot.len(), Mat3::ZERO);
        let (q0, q1) = ws.packed.split_at_mut(cut);
        let pack = |first: usize, out: &mut [Mat3]| {
            for (o, m) in out.iter_mut().enumerate() {
                *m = a.blocks[slot[first + o] as usize].as_mat3();
            }
        };
        both(large, || pack(0, q0), || pack(cut, q1));
    }
    let packed = Packed(&ws.packed);
    let first = ctx.round(packed, v, dv, None, settings.max_iterations)?;
    if first.delta0 == 0.0 {
        return Ok(SolveInfo::default());
    }
    let norm = Some((first.delta0, first.stop));
    let mut iterations = first.iterations;
    let mut refinements = 0;
    for _ in 1..MIXED_ROUNDS {
        // the answer's residual against `A` in `f64`: a round from it that starts below the
        // threshold runs no iteration and certifies `dv`; otherwise it refines `dv`
        a.mul_vec(dv, &mut v.product);
        let left = settings.max_iterations.saturating_sub(iterations);
        let round = ctx.round(packed, v, dv, norm, left)?;
        if round.iterations == 0 {
            if round.delta <= first.stop || left == 0 {
                return Ok(round.info(iterations, refinements));
            }
            break; // CG broke down on the f32 operator: finish in f64
        }
        iterations += round.iterations;
        refinements += 1;
    }
    // the last word in f64: from the true residual, f64 sweeps
    a.mul_vec(dv, &mut v.product);
    let left = settings.max_iterations.saturating_sub(iterations);
    let round = ctx.round(slotted, v, dv, norm, left)?;
    let refinements = refinements + usize::from(round.iterations > 0);
    Ok(round.info(iterations + round.iterations, refinements))
}

/// What one CG round ended with.
struct Round {
    iterations: usize,
    /// `δ = r̂ᵀ D̃ r̂` at the end (at the start, if no iteration ran).
    delta: f64,
    /// The solve's `δ₀` and stopping threshold.
    delta0: f64,
    stop: f64,
}

impl Round {
    fn info(&self, iterations: usize, refinements: usize) -> SolveInfo {
        if self.delta0 == 0.0 {
            return SolveInfo::default();
        }
        SolveInfo {
            iterations,
            relative_residual: (self.delta / self.delta0).max(0.0).sqrt(),
            refinements,
        }
    }
}

/// What every round of one solve shares.
struct RoundContext<'a> {
    a: &'a BlockMatrix,
    b: &'a [DVec3],
    constrained: &'a [bool],
    settings: &'a CgSettings,
    omega: f64,
    bis: &'a Bisection,
    pinv: &'a [DMat3],
    dg: &'a [DMat3],
    large: bool,
}

impl RoundContext<'_> {
    /// One CG run from `dv`, whose product `A·dv` is in `v.product`, adding its correction to
    /// `dv`. `norm` is the solve's `(δ₀, threshold)` from its first round (`None`: this is the
    /// first round, and they are computed from `b`). At most `max_iterations` iterations.
    fn round<B: SweepBlocks>(
        &self,
        blocks: B,
        v: &mut Vectors,
        dv: &mut [DVec3],
        norm: Option<(f64, f64)>,
        max_iterations: usize,
    ) -> Result<Round, SolveError> {
        let (bis, dg, large) = (self.bis, self.dg, self.large);
        let nf = bis.row.len();
        let split = bis.split;
        let w2 = 2.0 - self.omega;
        let halves = [0, split].map(|off| Half {
            off,
            seg: &bis.seg,
            col: &bis.col,
            blocks,
            pinv: self.pinv,
            pf: Prefetch::new(),
        });
        let energy = |y: &[DVec3]| -> f64 { (0..nf).map(|q| y[q].dot(dg[q] * y[q])).sum() };
        // δ0 = (Sb)ᵀ P⁻¹ (Sb) = b̂ᵀ D̃ b̂, b̂ = (D̃ + L')⁻¹ Sb (into `u`, free until the loop),
        // and r̂ = (D̃ + L')⁻¹ S(b − A·dv), in one pair of sweeps; ĉ = D̃ r̂, x̂ = 0
        v.x.clear();
        v.x.resize(nf, DVec3::ZERO);
        for (q, &i) in bis.row.iter().enumerate() {
            v.rhs[q] = self.b[i as usize];
            v.c[q] = self.b[i as usize] - v.product[i as usize];
        }
        {
            let (b0, b1) = v.rhs.split_at(split);
            let (c0, c1) = v.c.split_at(split);
            let (u0, u1) = v.u.split_at_mut(split);
            let (r0, r1) = v.r.split_at_mut(split);
            both(
                large,
                || halves[0].lower2([b0, c0], [u0, r0]),
                || halves[1].lower2([b1, c1], [u1, r1]),
            );
        }
        let (delta0, stop) = match norm {
            Some(n) => n,
            None => {
                let delta0 = energy(&v.u);
                if !delta0.is_finite() {
                    return Err(SolveError::NonFinite);
                }
                if delta0 == 0.0 {
                    return Ok(Round {
                        iterations: 0,
                        delta: 0.0,
                        delta0,
                        stop: 0.0,
                    });
                }
                let stop = self.settings.threshold(self.a, self.constrained, delta0);
                (delta0, stop)
            }
        };
        for q in 0..nf {
            v.c[q] = dg[q] * v.r[q];
        }
        let mut delta: f64 = (0..nf).map(|q| v.r[q].dot(v.c[q])).sum();
        let (r, c, t, u, x, z) = (&mut v.r, &mut v.c, &mut v.t, &mut v.u, &mut v.x, &mut v.z);
        let mut beta = None;
        let mut it = 0;
        while delta > stop && it < max_iterations {
            // t = (D̃ + U')⁻¹ ĉ (after ĉ ← z + β ĉ)
            {
                let (c0, c1) = c.split_at_mut(split);
                let (z0, z1) = z.split_at(split);
                let (t0, t1) = t.split_at_mut(split);
                both(
                    large,
                    || halves[0].upper(c0, z0, beta, t0),
                    || halves[1].upper(c1, z1, beta, t1),
                );
            }
            // u = (D̃ + L')⁻¹ (ĉ − (2 − ω) D̃ t + C t); q̂ = t + u; ĉᵀq̂
            let cq = {
                let (tt, cc) = (&*t, &*c);
                let (u0, u1) = u.split_at_mut(split);
                let sweep = |h: usize, us: &mut [DVec3]| -> f64 {
                    let hf = halves[h];
                    let mut cq = 0.0;
                    let off = hf.off;
                    for o in 0..us.len() {
                        let q = off + o;
                        if o + ROWS_AHEAD < us.len() {
                            let ahead = hf.seg[q + ROWS_AHEAD];
                            hf.blocks
                                .prefetch(hf.pf, ahead[0] as usize, ahead[1] as usize);
                            hf.blocks
                                .prefetch(hf.pf, ahead[2] as usize, ahead[3] as usize);
                        }
                        let s = hf.seg[q];
                        let mut acc = cc[q] - w2 * (dg[q] * tt[q]);
                        hf.blocks
                            .each(s[2] as usize, s[3] as usize, hf.col, |m, c| {
                                acc += m * tt[c];
                            });
                        hf.blocks
                            .each(s[0] as usize, s[1] as usize, hf.col, |m, c| {
                                acc -= m * us[c - off];
                            });
                        us[o] = hf.pinv[q] * acc;
                        cq += cc[q].dot(tt[q] + us[o]);
                    }
                    cq
                };
                let (a0, a1) = both(large, || sweep(0, u0), || sweep(1, u1));
                a0 + a1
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
                let (tt, uu, cc) = (&*t, &*u, &*c);
                let (x0, x1) = x.split_at_mut(split);
                let (r0, r1) = r.split_at_mut(split);
                let (z0, z1) = z.split_at_mut(split);
                let update = |off: usize, xs: &mut [DVec3], rs: &mut [DVec3], zs: &mut [DVec3]| {
                    let mut d = 0.0;
                    for o in 0..xs.len() {
                        let q = off + o;
                        xs[o] += alpha * cc[q];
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
            // e = (D̃ + U')⁻¹ x̂
            let (x0, x1) = x.split_at_mut(split);
            let (t0, t1) = t.split_at_mut(split);
            let (z0, z1) = z.split_at(split);
            both(
                large,
                || halves[0].upper(x0, z0, None, t0),
                || halves[1].upper(x1, z1, None, t1),
            );
            for (q, &i) in bis.row.iter().enumerate() {
                dv[i as usize] += t[q];
            }
        }
        Ok(Round {
            iterations: it,
            delta,
            delta0,
            stop,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A path graph 0–1–…–9: the bisection is the two ends, balanced, and every row's blocks
    /// are split into lower / upper in its half and the one coupling block at the cut.
    #[test]
    fn bisection_of_a_path_has_one_coupling() {
        let n = 10;
        let pairs: Vec<(u32, u32)> = (0..n as u32 - 1).map(|i| (i, i + 1)).collect();
        let p = Arc::new(BlockPattern::symmetric(n, pairs));
        let mut b = Bisection::default();
        b.update(&p, &[false; 10]);
        assert_eq!(b.row.len(), 10);
        assert_eq!(b.split, 5);
        let couplings: usize = b.seg.iter().map(|s| (s[3] - s[2]) as usize).sum();
        assert_eq!(
            couplings, 2,
            "one edge across the cut, seen from both sides"
        );
        for (pi, s) in b.seg.iter().enumerate() {
            for q in s[0] as usize..s[1] as usize {
                assert!((b.col[q] as usize) < pi);
            }
            for q in s[1] as usize..s[2] as usize {
                assert!((b.col[q] as usize) > pi);
            }
        }
        // a constrained row is left out
        let mut mask = [false; 10];
        mask[3] = true;
        b.update(&p, &mask);
        assert_eq!(b.row.len(), 9);
        assert!(!b.row.contains(&3));
    }
}
