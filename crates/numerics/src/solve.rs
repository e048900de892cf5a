//! Linear solvers for the implicit-Euler system: filtered PCG (block-Jacobi or block-SSOR
//! preconditioner) and sparse Cholesky.
//!
//! Both solve `A·Δv = b` where some block rows are *constrained*: their `Δv` is prescribed
//! (zero for a pinned vertex, `v_target − v` for a kinematic one) and taken from the input
//! `dv` slice. PCG does this with Baraff–Witkin's filter (1998, §5.3); Cholesky eliminates the
//! constrained rows and factors the free block (symbolic analysis once, numeric every step).

use crate::sparse::{BlockMatrix, BlockPattern};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use glam::{DMat3, DVec3};
use rayon::prelude::*;
use std::sync::Arc;

/// faer parallelism of the Cholesky kernels (see [`CholeskySolver`]).
const PAR: Par = Par::Seq;

/// Why a solve failed.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum SolveError {
    /// The system matrix is not positive definite (Cholesky pivot at block row `row`).
    #[error(
        "system matrix is not positive definite (near block row {row}); reduce the time step or stiffness"
    )]
    NotPositiveDefinite {
        /// Block row (vertex) where factorisation failed, if known.
        row: usize,
    },
    /// The right-hand side or the result contains NaN/∞.
    #[error("non-finite value in the linear system (the simulation blew up); reduce the time step")]
    NonFinite,
    /// The constrained mask does not match the matrix.
    #[error("constraint mask has {got} entries, the system has {expected}")]
    MaskLength {
        /// Expected entries.
        expected: usize,
        /// Given entries.
        got: usize,
    },
}

/// What a solve did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveInfo {
    /// CG iterations (0 for Cholesky).
    pub iterations: usize,
    /// Final relative residual `‖r‖_P / ‖b‖_P` (PCG) or 0 (Cholesky).
    pub relative_residual: f64,
    /// Refinement rounds of [`Preconditioner::BlockSsorBisectedMixed`]: rounds after the first
    /// that the `f64` check of the answer asked for (0 when the first answer passed; 0 for
    /// every other solver).
    pub refinements: usize,
}

/// Settings of the preconditioned conjugate gradient.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CgSettings {
    /// Relative tolerance on the preconditioned residual (default `1e-6`).
    pub tolerance: f64,
    /// Iteration cap (default `200`).
    pub max_iterations: usize,
    /// Absolute floor on the error, as an RMS velocity in m/s (default `0`: off). CG also
    /// stops once the preconditioned residual `δ = rᵀP⁻¹r` (≈ `eᵀDe` for the Δv error `e`,
    /// `D` the diagonal blocks, mass-dominated) is at most `absolute_tolerance² · Σ tr(Dᵢ)/3`
    /// over the free rows: near equilibrium the right-hand side `b` is small and the relative
    /// test alone asks for errors far below anything visible.
    pub absolute_tolerance: f64,
}

impl Default for CgSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-6,
            max_iterations: 200,
            absolute_tolerance: 0.0,
        }
    }
}

impl CgSettings {
    /// The stopping threshold on `δ` for a system whose initial `δ` is `delta0`.
    pub(crate) fn threshold(&self, a: &BlockMatrix, constrained: &[bool], delta0: f64) -> f64 {
        let rel = self.tolerance * self.tolerance * delta0;
        if self.absolute_tolerance <= 0.0 {
            return rel;
        }
        let p = &*a.pattern;
        let mass: f64 = (0..p.n())
            .filter(|&i| !constrained[i])
            .map(|i| {
                let d = a.blocks[p.diag_slot(i)];
                (d.x_axis.x + d.y_axis.y + d.z_axis.z) / 3.0
            })
            .sum();
        rel.max(self.absolute_tolerance * self.absolute_tolerance * mass)
    }
}

/// Scratch vectors of [`solve_pcg`], reused across steps so a step does not allocate.
#[derive(Clone, Debug, Default)]
pub struct CgWorkspace {
    r: Vec<DVec3>,
    c: Vec<DVec3>,
    q: Vec<DVec3>,
    s: Vec<DVec3>,
    pinv: Vec<DMat3>,
    partial: Vec<f64>,
    free: FreeSlots,
    t: Vec<DVec3>,
    z: Vec<DVec3>,
    bisected: crate::ssor_bisected::BisectedWorkspace,
    /// `A·dv` of the next solve's starting `dv`, if the caller knows it
    /// ([`CgWorkspace::set_initial_product`]); used once.
    initial_product: Vec<DVec3>,
    initial_product_set: bool,
}

impl CgWorkspace {
    /// Hands the next solve `A·dv` for its starting `dv` (all rows), so it skips that
    /// product; `fill` writes it. Used by the next solve only, and only if its length fits.
    pub fn set_initial_product(&mut self, fill: impl FnOnce(&mut Vec<DVec3>) -> bool) {
        self.initial_product_set = fill(&mut self.initial_product);
    }

    /// `q = A·dv`: the product handed over by [`CgWorkspace::set_initial_product`] if `known`
    /// (the flag, taken once at the top of [`solve_pcg_with`]), else computed.
    fn initial_residual_product(
        initial: &mut Vec<DVec3>,
        known: bool,
        a: &BlockMatrix,
        dv: &[DVec3],
        q: &mut Vec<DVec3>,
    ) {
        if known && initial.len() == q.len() {
            std::mem::swap(initial, q);
        } else {
            a.mul_vec(dv, q);
        }
    }
}

/// For each free row, its slots whose column is free too (the search direction is zero on
/// constrained rows, so the other blocks multiply zeros); rebuilt when the pattern or the
/// constraint mask changes.
#[derive(Clone, Debug, Default)]
struct FreeSlots {
    key: PatternKey,
    ptr: Vec<u32>,
    slots: Vec<u32>,
    /// Position in `slots` of each free row's diagonal slot.
    diag: Vec<u32>,
}

/// The pattern and constraint mask a cached per-row structure was built for.
#[derive(Clone, Debug, Default)]
pub(crate) struct PatternKey {
    pattern: Option<Arc<BlockPattern>>,
    constrained: Vec<bool>,
}

impl PatternKey {
    /// Whether `p` (the same `Arc`) and `constrained` are the stored ones; if not, stores them
    /// (the caller then rebuilds) and returns `false`.
    pub(crate) fn is_current(&mut self, p: &Arc<BlockPattern>, constrained: &[bool]) -> bool {
        if self.pattern.as_ref().is_some_and(|q| Arc::ptr_eq(q, p))
            && self.constrained == constrained
        {
            return true;
        }
        self.pattern = Some(p.clone());
        self.constrained.clear();
        self.constrained.extend_from_slice(constrained);
        false
    }
}

impl FreeSlots {
    fn update(&mut self, p: &Arc<BlockPattern>, constrained: &[bool]) {
        if self.key.is_current(p, constrained) {
            return;
        }
        self.ptr.clear();
        self.slots.clear();
        self.diag.clear();
        self.ptr.push(0);
        for i in 0..p.n() {
            let below = p.row_range(i).0..p.diag_slot(i);
            self.diag.push(
                (self.slots.len() + below.filter(|&k| !constrained[p.col(k) as usize]).count())
                    as u32,
            );
            if !constrained[i] {
                let (a, b) = p.row_range(i);
                self.slots.extend(
                    (a..b)
                        .filter(|&k| !constrained[p.col(k) as usize])
                        .map(|k| k as u32),
                );
            }
            self.ptr.push(self.slots.len() as u32);
        }
    }
}

/// Rows per parallel chunk of the vector kernels; the chunking is fixed, so every reduction is
/// summed in the same order whatever the rayon thread count.
const CHUNK: usize = 512;
/// Below this many rows the vector kernels run serially.
const PAR_MIN: usize = 4 * CHUNK;

/// `Σ_chunks f(lo, hi)` over a fixed chunking (deterministic), in parallel when large.
fn chunked_sum(n: usize, partial: &mut Vec<f64>, f: impl Fn(usize, usize) -> f64 + Sync) -> f64 {
    let chunks = n.div_ceil(CHUNK);
    if n < PAR_MIN {
        return (0..chunks)
            .map(|c| f(c * CHUNK, ((c + 1) * CHUNK).min(n)))
            .sum();
    }
    partial.resize(chunks, 0.0);
    partial
        .par_iter_mut()
        .enumerate()
        .for_each(|(c, p)| *p = f(c * CHUNK, ((c + 1) * CHUNK).min(n)));
    partial.iter().sum()
}

/// Runs `f(first_row, rows)` over fixed chunks of `y` (in parallel when large) and returns the
/// sum of the chunk results in chunk order (deterministic, like [`chunked_sum`]).
fn chunked_rows(
    y: &mut [DVec3],
    partial: &mut [f64],
    f: impl Fn(usize, &mut [DVec3]) -> f64 + Sync,
) -> f64 {
    if y.len() >= PAR_MIN {
        y.par_chunks_mut(CHUNK)
            .zip(partial.par_iter_mut())
            .enumerate()
            .for_each(|(c, (ys, p))| *p = f(c * CHUNK, ys));
    } else {
        for (c, (ys, p)) in y.chunks_mut(CHUNK).zip(partial.iter_mut()).enumerate() {
            *p = f(c * CHUNK, ys);
        }
    }
    partial[..y.len().div_ceil(CHUNK)].iter().sum()
}

/// Runs `f(row, &mut y[row])` for every row, in fixed parallel chunks when large.
fn for_rows(y: &mut [DVec3], f: impl Fn(usize, &mut DVec3) + Sync) {
    if y.len() >= PAR_MIN {
        y.par_chunks_mut(CHUNK).enumerate().for_each(|(c, ys)| {
            for (o, yi) in ys.iter_mut().enumerate() {
                f(c * CHUNK + o, yi);
            }
        });
    } else {
        for (i, yi) in y.iter_mut().enumerate() {
            f(i, yi);
        }
    }
}

/// Inverse of a 3×3 block, or of its first diagonal entry if it is singular.
pub(crate) fn block_inverse(d: DMat3) -> DMat3 {
    let det = d.determinant();
    if det.abs() > 1e-300 && det.is_finite() {
        d.inverse()
    } else {
        let s = d.x_axis.x.abs().max(1e-300);
        DMat3::from_diagonal(DVec3::splat(1.0 / s))
    }
}

/// Inverts every diagonal block into `pinv`.
fn jacobi_setup(a: &BlockMatrix, pinv: &mut [DMat3]) {
    let p = &*a.pattern;
    for (i, pi) in pinv.iter_mut().enumerate() {
        *pi = block_inverse(a.blocks[p.diag_slot(i)]);
    }
}

/// `z = P⁻¹ r` on free rows (`z = 0` on constrained rows).
fn jacobi_apply(constrained: &[bool], pinv: &[DMat3], r: &[DVec3], z: &mut [DVec3]) {
    for_rows(z, |i, zi| {
        *zi = if constrained[i] {
            DVec3::ZERO
        } else {
            pinv[i] * r[i]
        };
    });
}

/// Preconditioner of [`solve_pcg_with`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Preconditioner {
    /// Inverse 3×3 diagonal blocks (parallel, cheap, many iterations on stiff systems).
    #[default]
    BlockJacobi,
    /// Block SSOR with relaxation `ω` in `(0, 2)` (`1`: symmetric Gauss–Seidel),
    /// `P ∝ (D/ω + L)·(D/ω)⁻¹·(D/ω + Lᵀ)` over the free rows: SPD for any SPD `A` (no
    /// breakdown, unlike incomplete factorisations), fewer iterations, but each application is
    /// a serial forward and backward sweep. Needs a symmetric matrix. An `ω` outside `(0, 2)`
    /// is taken as `1`.
    BlockSsor(f64),
    /// Block SSOR with relaxation `ω` over the free rows ordered by a breadth-first bisection:
    /// two halves that share no block, then the separator between them (one cross-section
    /// of a limb). The two halves' sweeps run on two threads and the small separator's on
    /// one; the preconditioner is the whole SSOR of that ordering, so CG takes within about
    /// 10 % of [`Preconditioner::BlockSsor`]'s iterations (`src/ssor_bisected.rs`). Needs a
    /// symmetric matrix; bit-identical whatever the thread count.
    BlockSsorBisected(f64),
    /// [`Preconditioner::BlockSsorBisected`] with the sweeps reading `f32` copies of the
    /// off-diagonal blocks (vectors, diagonal blocks and sums stay `f64`): half the bytes per
    /// iteration. CG then solves a system within `f32` rounding of `A`, so every answer is
    /// checked against `A` in `f64` (the residual `b − A·Δv`, against the same threshold as
    /// the iterations, in their norm) and refined from that residual until it passes (at most
    /// four `f32` rounds in all, then one in `f64`; [`SolveInfo::refinements`]). The returned
    /// `Δv` thus passes the same test as the `f64` solve's (unless the iteration cap was hit);
    /// it is another answer within the tolerance, not the same bits. The copy and the check
    /// cost about two iterations: on the 2-core bench machine this pays only while memory
    /// bandwidth is contended (docs/benchmarks.md, session 10), so no engine uses it by
    /// default. Needs a symmetric matrix.
    BlockSsorBisectedMixed(f64),
}

/// `(D + L)·y = r` over the free rows (zero on constrained rows); `L` the strictly lower free
/// blocks, `D⁻¹` given as `pinv`.
fn lower_solve(
    a: &BlockMatrix,
    fs: &FreeSlots,
    constrained: &[bool],
    pinv: &[DMat3],
    r: &[DVec3],
    y: &mut [DVec3],
) {
    let (cols, blocks) = (a.pattern.cols(), &a.blocks[..]);
    for i in 0..y.len() {
        if constrained[i] {
            y[i] = DVec3::ZERO;
            continue;
        }
        let mut acc = r[i];
        for &k in &fs.slots[fs.ptr[i] as usize..fs.diag[i] as usize] {
            let k = k as usize;
            acc -= blocks[k] * y[cols[k] as usize];
        }
        y[i] = pinv[i] * acc;
    }
}

/// `(D + U)·y = r` over the free rows (zero on constrained rows), `U = Lᵀ`.
fn upper_solve(
    a: &BlockMatrix,
    fs: &FreeSlots,
    constrained: &[bool],
    pinv: &[DMat3],
    r: &[DVec3],
    y: &mut [DVec3],
) {
    let (cols, blocks) = (a.pattern.cols(), &a.blocks[..]);
    for i in (0..y.len()).rev() {
        if constrained[i] {
            y[i] = DVec3::ZERO;
            continue;
        }
        let mut acc = r[i];
        for &k in &fs.slots[fs.diag[i] as usize + 1..fs.ptr[i + 1] as usize] {
            let k = k as usize;
            acc -= blocks[k] * y[cols[k] as usize];
        }
        y[i] = pinv[i] * acc;
    }
}

/// PCG with the block SSOR preconditioner `P = (D̃ + L)·D̃⁻¹·(D̃ + U)`, `D̃ = D/ω` (a scalar
/// factor, irrelevant to CG, dropped), run with Eisenstat's trick (1981): CG on
/// `Â = (D̃ + L)⁻¹·A·(D̃ + U)⁻¹` preconditioned by `D̃`, whose product
/// `Â·p = t + (D̃ + L)⁻¹·(p − (2 − ω)·D̃·t)`, `t = (D̃ + U)⁻¹·p`, costs one forward and one
/// backward sweep and no separate product with `A`. The iterates are those of SSOR-PCG on the
/// correction `A_ff·e = S(b − A·dv)` from `e = 0` (the same stopping test,
/// `rᵀP⁻¹r ≤ tol²·(Sb)ᵀP⁻¹(Sb)`). Serial, hence independent of the thread count.
fn solve_pcg_ssor(
    a: &BlockMatrix,
    b: &[DVec3],
    constrained: &[bool],
    dv: &mut [DVec3],
    settings: &CgSettings,
    omega: f64,
    ws: &mut CgWorkspace,
    known: bool,
) -> Result<SolveInfo, SolveError> {
    let n = a.pattern.n();
    for v in [
        &mut ws.r, &mut ws.c, &mut ws.q, &mut ws.s, &mut ws.t, &mut ws.z,
    ] {
        v.resize(n, DVec3::ZERO);
    }
    ws.pinv.resize(n, DMat3::ZERO);
    ws.free.update(&a.pattern, constrained);
    jacobi_setup(a, &mut ws.pinv);
    // D̃⁻¹ = ω·D⁻¹
    for pi in &mut ws.pinv {
        *pi = omega * *pi;
    }
    let p = &*a.pattern;
    let (cols, blocks) = (p.cols(), &a.blocks[..]);
    let d = |i: usize| blocks[p.diag_slot(i)] * (1.0 / omega);
    let w2 = 2.0 - omega;
    let (fs, pinv) = (&ws.free, &ws.pinv);
    // δ0 = (Sb)ᵀ P⁻¹ (Sb) = b̂ᵀ D̃ b̂, b̂ = (D̃ + L)⁻¹ Sb
    lower_solve(a, fs, constrained, pinv, b, &mut ws.r);
    let delta0: f64 = (0..n).map(|i| ws.r[i].dot(d(i) * ws.r[i])).sum();
    if !delta0.is_finite() {
        return Err(SolveError::NonFinite);
    }
    if delta0 == 0.0 {
        return Ok(SolveInfo::default());
    }
    // r̂ = (D̃ + L)⁻¹ S(b − A·dv), ĉ = D̃ r̂, x̂ = 0
    CgWorkspace::initial_residual_product(&mut ws.initial_product, known, a, dv, &mut ws.q);
    for i in 0..n {
        ws.t[i] = if constrained[i] {
            DVec3::ZERO
        } else {
            b[i] - ws.q[i]
        };
    }
    lower_solve(a, fs, constrained, pinv, &ws.t, &mut ws.r);
    let (r, c, u, x, t, z) = (
        &mut ws.r, &mut ws.c, &mut ws.q, &mut ws.s, &mut ws.t, &mut ws.z,
    );
    for i in 0..n {
        c[i] = d(i) * r[i];
        x[i] = DVec3::ZERO;
    }
    let mut delta: f64 = (0..n).map(|i| r[i].dot(c[i])).sum();
    let stop = settings.threshold(a, constrained, delta0);
    let mut it = 0;
    while delta > stop && it < settings.max_iterations {
        // t = (D̃ + U)⁻¹ ĉ; u = (D̃ + L)⁻¹ (ĉ − (2 − ω) D̃ t); q̂ = t + u
        upper_solve(a, fs, constrained, pinv, c, t);
        let mut cq = 0.0;
        for i in 0..n {
            if constrained[i] {
                u[i] = DVec3::ZERO;
                continue;
            }
            let mut acc = c[i] - w2 * (d(i) * t[i]);
            for &k in &fs.slots[fs.ptr[i] as usize..fs.diag[i] as usize] {
                let k = k as usize;
                acc -= blocks[k] * u[cols[k] as usize];
            }
            u[i] = pinv[i] * acc;
            cq += c[i].dot(t[i] + u[i]);
        }
        if cq <= 0.0 || !cq.is_finite() {
            if !cq.is_finite() {
                return Err(SolveError::NonFinite);
            }
            break;
        }
        let alpha = delta / cq;
        let old = delta;
        delta = 0.0;
        for i in 0..n {
            x[i] += alpha * c[i];
            r[i] -= alpha * (t[i] + u[i]);
            z[i] = d(i) * r[i];
            delta += r[i].dot(z[i]);
        }
        let beta = delta / old;
        for i in 0..n {
            c[i] = z[i] + beta * c[i];
        }
        it += 1;
    }
    if !delta.is_finite() {
        return Err(SolveError::NonFinite);
    }
    // e = (D̃ + U)⁻¹ x̂
    upper_solve(a, fs, constrained, pinv, x, t);
    for i in 0..n {
        if !constrained[i] {
            dv[i] += t[i];
        }
    }
    Ok(SolveInfo {
        iterations: it,
        relative_residual: (delta / delta0).max(0.0).sqrt(),
        refinements: 0,
    })
}

/// [`solve_pcg_with`] with the block-Jacobi preconditioner.
pub fn solve_pcg(
    a: &BlockMatrix,
    b: &[DVec3],
    constrained: &[bool],
    dv: &mut [DVec3],
    settings: &CgSettings,
    ws: &mut CgWorkspace,
) -> Result<SolveInfo, SolveError> {
    solve_pcg_with(
        a,
        b,
        constrained,
        dv,
        settings,
        Preconditioner::BlockJacobi,
        ws,
    )
}

/// Preconditioned CG with Baraff–Witkin filtering (1998, §5.3).
///
/// On entry `dv` holds the prescribed values on constrained rows (and a warm start elsewhere);
/// on exit it holds the solution. `constrained[i]` marks rows whose `dv` is prescribed. The
/// iteration stops when `‖r‖²_{P⁻¹} ≤ tol²·‖Sb‖²_{P⁻¹}` (`S` the filter). Reductions use a
/// fixed chunking, so the result is bit-identical whatever the rayon thread count. Each
/// iteration runs three row passes (product and `cᵀq`; updates, preconditioner and `rᵀs`;
/// the new direction), each over the same fixed chunks; block symmetric Gauss–Seidel adds
/// its serial sweeps.
pub fn solve_pcg_with(
    a: &BlockMatrix,
    b: &[DVec3],
    constrained: &[bool],
    dv: &mut [DVec3],
    settings: &CgSettings,
    preconditioner: Preconditioner,
    ws: &mut CgWorkspace,
) -> Result<SolveInfo, SolveError> {
    // a product handed over for this solve is used by it or by nobody (early returns too)
    let known = std::mem::take(&mut ws.initial_product_set);
    let n = a.pattern.n();
    if constrained.len() != n {
        return Err(SolveError::MaskLength {
            expected: n,
            got: constrained.len(),
        });
    }
    let relax = |omega: f64| {
        if omega > 0.0 && omega < 2.0 {
            omega
        } else {
            1.0
        }
    };
    match preconditioner {
        Preconditioner::BlockSsor(omega) => {
            return solve_pcg_ssor(a, b, constrained, dv, settings, relax(omega), ws, known);
        }
        Preconditioner::BlockSsorBisected(omega)
        | Preconditioner::BlockSsorBisectedMixed(omega) => {
            let mixed = matches!(preconditioner, Preconditioner::BlockSsorBisectedMixed(_));
            return crate::ssor_bisected::solve(
                a,
                b,
                constrained,
                dv,
                settings,
                relax(omega),
                mixed,
                &mut ws.bisected,
                known.then_some(&mut ws.initial_product),
            );
        }
        Preconditioner::BlockJacobi => {}
    }
    for v in [&mut ws.r, &mut ws.c, &mut ws.q, &mut ws.s] {
        v.resize(n, DVec3::ZERO);
    }
    ws.pinv.resize(n, DMat3::ZERO);
    ws.partial.resize(n.div_ceil(CHUNK), 0.0);
    ws.free.update(&a.pattern, constrained);
    jacobi_setup(a, &mut ws.pinv);
    // δ0 = (Sb)ᵀ P⁻¹ (Sb)
    jacobi_apply(constrained, &ws.pinv, b, &mut ws.s);
    let delta0 = {
        let s = &ws.s;
        chunked_sum(n, &mut ws.partial, |lo, hi| {
            (lo..hi).map(|i| b[i].dot(s[i])).sum()
        })
    };
    if !delta0.is_finite() {
        return Err(SolveError::NonFinite);
    }
    if delta0 == 0.0 {
        return Ok(SolveInfo::default());
    }
    // r = S(b − A·dv), c = P⁻¹ r
    CgWorkspace::initial_residual_product(&mut ws.initial_product, known, a, dv, &mut ws.q);
    {
        let q = &ws.q;
        for_rows(&mut ws.r, |i, ri| {
            *ri = if constrained[i] {
                DVec3::ZERO
            } else {
                b[i] - q[i]
            };
        });
    }
    jacobi_apply(constrained, &ws.pinv, &ws.r, &mut ws.c);
    let mut delta = {
        let (r, c) = (&ws.r, &ws.c);
        chunked_sum(n, &mut ws.partial, |lo, hi| {
            (lo..hi).map(|i| r[i].dot(c[i])).sum()
        })
    };
    let stop = settings.threshold(a, constrained, delta0);
    let (cols, blocks) = (a.pattern.cols(), &a.blocks[..]);
    let (fptr, fslots) = (&ws.free.ptr, &ws.free.slots);
    let pinv = &ws.pinv;
    let mut it = 0;
    while delta > stop && it < settings.max_iterations {
        // q = S·A·c and cᵀq
        let cq = {
            let c = &ws.c;
            chunked_rows(&mut ws.q, &mut ws.partial, |lo, qs| {
                for (o, qi) in qs.iter_mut().enumerate() {
                    let i = lo + o;
                    *qi = if constrained[i] {
                        DVec3::ZERO
                    } else {
                        let mut acc = DVec3::ZERO;
                        for &k in &fslots[fptr[i] as usize..fptr[i + 1] as usize] {
                            let k = k as usize;
                            acc += blocks[k] * c[cols[k] as usize];
                        }
                        acc
                    };
                }
                qs.iter()
                    .enumerate()
                    .map(|(o, qi)| c[lo + o].dot(*qi))
                    .sum()
            })
        };
        if cq <= 0.0 || !cq.is_finite() {
            if !cq.is_finite() {
                return Err(SolveError::NonFinite);
            }
            break;
        }
        let alpha = delta / cq;
        // dv += α c, r −= α q, s = P⁻¹ r and rᵀs
        let old = delta;
        delta = {
            let (c, q) = (&ws.c, &ws.q);
            let (r, s) = (&mut ws.r, &mut ws.s);
            let pass = |lo: usize, dvs: &mut [DVec3], rs: &mut [DVec3], ss: &mut [DVec3]| {
                for (o, x) in dvs.iter_mut().enumerate() {
                    *x += alpha * c[lo + o];
                }
                for (o, ri) in rs.iter_mut().enumerate() {
                    *ri -= alpha * q[lo + o];
                }
                for (o, si) in ss.iter_mut().enumerate() {
                    let i = lo + o;
                    *si = if constrained[i] {
                        DVec3::ZERO
                    } else {
                        pinv[i] * rs[o]
                    };
                }
                rs.iter().zip(ss.iter()).map(|(ri, si)| ri.dot(*si)).sum()
            };
            if n >= PAR_MIN {
                dv.par_chunks_mut(CHUNK)
                    .zip(r.par_chunks_mut(CHUNK).zip(s.par_chunks_mut(CHUNK)))
                    .zip(ws.partial.par_iter_mut())
                    .enumerate()
                    .for_each(|(ch, ((d, (r, s)), p))| *p = pass(ch * CHUNK, d, r, s));
            } else {
                for (ch, ((d, (r, s)), p)) in dv
                    .chunks_mut(CHUNK)
                    .zip(r.chunks_mut(CHUNK).zip(s.chunks_mut(CHUNK)))
                    .zip(ws.partial.iter_mut())
                    .enumerate()
                {
                    *p = pass(ch * CHUNK, d, r, s);
                }
            }
            ws.partial.iter().sum()
        };
        let beta = delta / old;
        {
            let s = &ws.s;
            for_rows(&mut ws.c, |i, c| *c = s[i] + beta * *c);
        }
        it += 1;
    }
    if !delta.is_finite() {
        return Err(SolveError::NonFinite);
    }
    Ok(SolveInfo {
        iterations: it,
        relative_residual: (delta / delta0).max(0.0).sqrt(),
        refinements: 0,
    })
}

/// faer's scratch memory (a newtype so the solver can derive `Debug`).
struct Scratch(MemBuffer);

impl std::fmt::Debug for Scratch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Scratch")
    }
}

/// Sparse Cholesky of the free rows of a [`BlockMatrix`], with the symbolic factorisation
/// (AMD ordering, elimination tree, supernodes) done once per pattern and constraint set.
///
/// The numeric factorisation reuses the factor and scratch buffers, so [`CholeskySolver::solve`]
/// does not allocate. It always uses faer's supernodal kernel, sequentially: on the 3-DOF
/// block matrices here the auto-selected simplicial kernel was 5–20× slower, and faer's rayon
/// parallelism slower than sequential on 2 cores (docs/performance.md); sequential
/// also keeps the result independent of the thread count.
#[derive(Debug)]
pub struct CholeskySolver {
    pattern: Arc<BlockPattern>,
    constrained: Vec<bool>,
    /// Reduced scalar index of each block row's first DOF (`u32::MAX` if constrained).
    reduced: Vec<u32>,
    symbolic: SymbolicCholesky<u32>,
    csc: SymbolicSparseColMat<u32>,
    /// For each CSC value: (block slot, row in block, col in block).
    source: Vec<(u32, u8, u8)>,
    values: Vec<f64>,
    factor: Vec<f64>,
    scratch: Scratch,
    rhs: Vec<f64>,
    tmp: Vec<DVec3>,
    adc: Vec<DVec3>,
}

impl CholeskySolver {
    /// Symbolic analysis for `pattern` with the given constrained rows.
    pub fn new(pattern: Arc<BlockPattern>, constrained: &[bool]) -> Result<Self, SolveError> {
        let n = pattern.n();
        if constrained.len() != n {
            return Err(SolveError::MaskLength {
                expected: n,
                got: constrained.len(),
            });
        }
        let mut reduced = vec![u32::MAX; n];
        let mut m = 0u32;
        for i in 0..n {
            if !constrained[i] {
                reduced[i] = m;
                m += 3;
            }
        }
        // Lower triangle, column-major: column (j, c) holds rows (i, r) with 3i+r >= 3j+c.
        // The block pattern is symmetric, so row j's slots list the blocks of column j.
        let mut col_ptr = vec![0u32];
        let mut row_idx = Vec::new();
        let mut source = Vec::new();
        for j in 0..n {
            if constrained[j] {
                continue;
            }
            let (a, b) = pattern.row_range(j);
            for c in 0..3u8 {
                let gc = reduced[j] + c as u32;
                for k in a..b {
                    let i = pattern.col(k) as usize;
                    if constrained[i] {
                        continue;
                    }
                    for r in 0..3u8 {
                        let gr = reduced[i] + r as u32;
                        if gr >= gc {
                            row_idx.push(gr);
                            // Block (j, i) transposed is block (i, j); A symmetric, so value
                            // A[gr][gc] = block(j,i)[c][r] = block_slot_k col r, row c.
                            source.push((k as u32, c, r));
                        }
                    }
                }
                col_ptr.push(row_idx.len() as u32);
            }
        }
        // Rows within a column must be sorted: pattern columns are sorted by block, and
        // within a block by r, so row indices are increasing.
        let m = m as usize;
        let csc = SymbolicSparseColMat::new_checked(m, m, col_ptr, None, row_idx);
        let symbolic = factorize_symbolic_cholesky(
            csc.as_ref(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                ..Default::default()
            },
        )
        .map_err(|_| SolveError::NotPositiveDefinite { row: 0 })?;
        let req = symbolic
            .factorize_numeric_llt_scratch::<f64>(PAR, Default::default())
            .or(symbolic.solve_in_place_scratch::<f64>(1, PAR));
        let scratch = Scratch(
            MemBuffer::try_new(req).map_err(|_| SolveError::NotPositiveDefinite { row: 0 })?,
        );
        let nv = source.len();
        Ok(Self {
            pattern,
            constrained: constrained.to_vec(),
            reduced,
            factor: vec![0.0; symbolic.len_val()],
            symbolic,
            csc,
            source,
            values: vec![0.0; nv],
            scratch,
            rhs: vec![0.0; m],
            tmp: vec![DVec3::ZERO; n],
            adc: vec![DVec3::ZERO; n],
        })
    }

    /// Whether this factorisation was analysed for `constrained`.
    #[must_use]
    pub fn matches(&self, pattern: &Arc<BlockPattern>, constrained: &[bool]) -> bool {
        Arc::ptr_eq(&self.pattern, pattern) && self.constrained == constrained
    }

    /// Stored entries of the Cholesky factor (a measure of fill-in).
    #[must_use]
    pub fn factor_len(&self) -> usize {
        self.factor.len()
    }

    /// Factors `a` numerically and solves; `dv` holds the prescribed values of constrained rows
    /// on entry and the solution on exit.
    pub fn solve(
        &mut self,
        a: &BlockMatrix,
        b: &[DVec3],
        dv: &mut [DVec3],
    ) -> Result<SolveInfo, SolveError> {
        let n = self.pattern.n();
        for (v, &(slot, c, r)) in self.values.iter_mut().zip(&self.source) {
            // block col c, row r  → DMat3 column-major: col(c)[r]; we stored (c=row-in-block
            // of the transposed block) so read column r, component c of block (j,i).
            *v = a.blocks[slot as usize].col(r as usize)[c as usize];
        }
        // rhs_free = b − A_fc · dv_c
        for (i, t) in self.tmp.iter_mut().enumerate() {
            *t = if self.constrained[i] {
                dv[i]
            } else {
                DVec3::ZERO
            };
        }
        a.mul_vec(&self.tmp, &mut self.adc);
        for i in 0..n {
            if !self.constrained[i] {
                let k = self.reduced[i] as usize;
                let r = b[i] - self.adc[i];
                self.rhs[k..k + 3].copy_from_slice(&r.to_array());
            }
        }
        if self.rhs.iter().any(|x| !x.is_finite()) || self.values.iter().any(|x| !x.is_finite()) {
            return Err(SolveError::NonFinite);
        }
        let mat = SparseColMatRef::new(self.csc.as_ref(), &self.values);
        let stack = MemStack::new(&mut self.scratch.0);
        let llt = self
            .symbolic
            .factorize_numeric_llt(
                &mut self.factor,
                mat,
                Side::Lower,
                LltRegularization {
                    dynamic_regularization_delta: 0.0,
                    dynamic_regularization_epsilon: 0.0,
                },
                PAR,
                stack,
                Default::default(),
            )
            .map_err(|_| SolveError::NotPositiveDefinite { row: 0 })?;
        let m = self.rhs.len();
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut self.rhs, m, 1),
            PAR,
            MemStack::new(&mut self.scratch.0),
        );
        for i in 0..n {
            if !self.constrained[i] {
                let k = self.reduced[i] as usize;
                dv[i] = DVec3::new(self.rhs[k], self.rhs[k + 1], self.rhs[k + 2]);
            }
        }
        Ok(SolveInfo::default())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A random SPD block matrix on a chain pattern.
    fn spd(n: usize) -> BlockMatrix {
        spd_with(n, 1)
    }

    /// A 3,000-row SPD strip (large enough for the bisected halves to run in parallel), its
    /// right-hand side and every 11th row constrained.
    fn strip_system() -> (usize, BlockMatrix, Vec<DVec3>, Vec<bool>) {
        let n = 3000;
        let b = (0..n)
            .map(|i| DVec3::new((i % 13) as f64, 1.0, -0.5))
            .collect();
        let c = (0..n).map(|i| i % 11 == 0).collect();
        (n, spd_with(n, 40), b, c)
    }

    /// The bisected SSOR gives bit-identical results on one and two rayon threads (the
    /// system is large enough for its halves to run in parallel), and about as many iterations
    /// as plain SSOR.
    #[test]
    fn bisected_ssor_is_thread_count_independent() {
        let (n, a, b, c) = strip_system();
        let settings = CgSettings {
            tolerance: 1e-8,
            max_iterations: 1000,
            absolute_tolerance: 0.0,
        };
        let run = |threads: usize, pre: Preconditioner| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            pool.install(|| {
                let mut x = vec![DVec3::ZERO; n];
                let mut ws = CgWorkspace::default();
                let info =
                    solve_pcg_with(&a, &b, &c, &mut x, &settings, pre, &mut ws).expect("pcg");
                (x, info.iterations)
            })
        };
        let mut it1 = 0;
        for pre in [
            Preconditioner::BlockSsorBisectedMixed(1.0),
            Preconditioner::BlockSsorBisected(1.0),
        ] {
            let (x1, i1) = run(1, pre);
            let (x2, i2) = run(2, pre);
            assert_eq!(i1, i2, "{pre:?}");
            assert!(
                x1.iter()
                    .zip(&x2)
                    .all(|(p, q)| p.to_array() == q.to_array()),
                "{pre:?}"
            );
            it1 = i1;
        }
        let (_, plain) = run(2, Preconditioner::BlockSsor(1.0));
        // exact SSOR in the separator ordering: 24 iterations here, as many as plain SSOR in
        // the natural one (dropping the coupling between the halves instead took 34)
        assert!(
            it1 <= plain + plain / 10 + 1,
            "bisected {it1} vs plain {plain}"
        );
    }

    /// The bisected solve's hand-offs between its two threads, many times over on two
    /// threads: every run gives the one-thread run's bits and a small true residual (a
    /// hand-off read before it is written would show in either).
    #[test]
    fn bisected_ssor_hand_offs_hold_over_many_runs() {
        let (n, a, b, c) = strip_system();
        let settings = CgSettings {
            tolerance: 1e-10,
            max_iterations: 1000,
            absolute_tolerance: 0.0,
        };
        let pre = Preconditioner::BlockSsorBisected(1.4);
        let solve = |threads: usize, runs: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            pool.install(|| {
                (0..runs)
                    .map(|_| {
                        let mut x = vec![DVec3::ZERO; n];
                        let mut ws = CgWorkspace::default();
                        solve_pcg_with(&a, &b, &c, &mut x, &settings, pre, &mut ws).expect("pcg");
                        x
                    })
                    .collect::<Vec<_>>()
            })
        };
        let one = solve(1, 1).pop().expect("run");
        let bn = b.iter().map(|v| v.length_squared()).sum::<f64>().sqrt();
        assert!(residual(&a, &b, &one, &c) <= 1e-8 * bn);
        for x in solve(2, 30) {
            assert!(
                x.iter()
                    .zip(&one)
                    .all(|(p, q)| p.to_array() == q.to_array())
            );
        }
    }

    /// A matrix graph of two separate chains: the bisection may find no separator, and the
    /// bisected solve still solves the system (against the exact answer).
    #[test]
    fn bisected_ssor_solves_a_disconnected_system() {
        let n = 2400;
        let pairs: Vec<(u32, u32)> = (0..n as u32 - 1)
            .filter(|&i| i + 1 != n as u32 / 2)
            .map(|i| (i, i + 1))
            .collect();
        let p = Arc::new(BlockPattern::symmetric(n, pairs.iter().copied()));
        let mut a = BlockMatrix::zeros(p.clone());
        for &(i, j) in &pairs {
            let k = DMat3::from_diagonal(DVec3::new(3.0, 2.0, 1.0));
            a.add(p.diag_slot(i as usize), k);
            a.add(p.diag_slot(j as usize), k);
            a.add(p.slot(i, j).expect("off"), -k);
            a.add(p.slot(j, i).expect("off"), -k);
        }
        for i in 0..n {
            a.add(p.diag_slot(i), DMat3::IDENTITY * 0.1);
        }
        let b: Vec<DVec3> = (0..n)
            .map(|i| DVec3::new(1.0, (i % 7) as f64, -1.0))
            .collect();
        let c = vec![false; n];
        let settings = CgSettings {
            tolerance: 1e-10,
            max_iterations: 5000,
            absolute_tolerance: 0.0,
        };
        let mut x = vec![DVec3::ZERO; n];
        let mut ws = CgWorkspace::default();
        solve_pcg_with(
            &a,
            &b,
            &c,
            &mut x,
            &settings,
            Preconditioner::BlockSsorBisected(1.4),
            &mut ws,
        )
        .expect("pcg");
        let bn = b.iter().map(|v| v.length_squared()).sum::<f64>().sqrt();
        assert!(residual(&a, &b, &x, &c) <= 1e-8 * bn);
    }

    /// The mixed-precision sweeps' `f64` check: at a loose tolerance the first answer passes
    /// it (no refinement, and the `f64` sweeps' iteration count), at a tolerance below the
    /// `f32` operator's rounding it asks for refinement rounds, which bring the true residual
    /// down to the `f64` solve's.
    #[test]
    fn mixed_sweeps_refine_only_when_the_f64_check_fails() {
        let (n, a, b, c) = strip_system();
        let bn = b.iter().map(|v| v.length_squared()).sum::<f64>().sqrt();
        let run = |tolerance: f64, pre: Preconditioner| {
            let settings = CgSettings {
                tolerance,
                max_iterations: 1000,
                absolute_tolerance: 0.0,
            };
            let mut x = vec![DVec3::ZERO; n];
            let mut ws = CgWorkspace::default();
            let info = solve_pcg_with(&a, &b, &c, &mut x, &settings, pre, &mut ws).expect("pcg");
            (info, residual(&a, &b, &x, &c) / bn)
        };
        let (loose, _) = run(1e-4, Preconditioner::BlockSsorBisectedMixed(1.4));
        let (loose64, _) = run(1e-4, Preconditioner::BlockSsorBisected(1.4));
        assert_eq!(loose.refinements, 0, "{loose:?}");
        assert_eq!(loose.iterations, loose64.iterations);
        assert_eq!(loose64.refinements, 0);
        let (tight, res) = run(1e-12, Preconditioner::BlockSsorBisectedMixed(1.4));
        let (_, res64) = run(1e-12, Preconditioner::BlockSsorBisected(1.4));
        assert!(tight.refinements >= 1, "{tight:?}");
        assert!(tight.relative_residual <= 1e-12, "{tight:?}");
        assert!(
            res <= 10.0 * res64 + 1e-13,
            "mixed {res:e} vs f64 {res64:e}"
        );
    }

    /// A seeded generator of uniform numbers in `[−0.5, 0.5)` (64-bit LCG) for the tests.
    pub(crate) fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        }
    }

    /// A random SPD block matrix coupling `i` to `i + 1` and `i + stride` (a strip of width
    /// `stride`; large enough `n` exercises the parallel vector kernels).
    pub(crate) fn spd_with(n: usize, stride: usize) -> BlockMatrix {
        let edges: Vec<(u32, u32)> = (0..n)
            .flat_map(|i| [(i, i + 1), (i, i + stride)])
            .filter(|&(i, j)| j < n && i != j)
            .map(|(i, j)| (i as u32, j as u32))
            .collect();
        let p = Arc::new(BlockPattern::symmetric(n, edges.iter().copied()));
        let mut a = BlockMatrix::zeros(p.clone());
        let mut rnd = uniform(12345);
        // A = Σ_edges Bᵀ B style: add k·[I −I; −I I] with random symmetric PSD k, plus diag.
        for &(ii, jj) in &edges {
            let g = DMat3::from_cols_array(&std::array::from_fn(|_| rnd()));
            let k = 30.0 * g * g.transpose();
            a.add(p.slot(ii, ii).expect("diag"), k);
            a.add(p.slot(jj, jj).expect("diag"), k);
            a.add(p.slot(ii, jj).expect("off"), -k);
            a.add(p.slot(jj, ii).expect("off"), -k);
        }
        for i in 0..n {
            a.add(p.diag_slot(i), DMat3::IDENTITY * (0.5 + rnd().abs()));
        }
        a
    }

    fn residual(a: &BlockMatrix, b: &[DVec3], x: &[DVec3], c: &[bool]) -> f64 {
        let mut y = vec![DVec3::ZERO; x.len()];
        a.mul_vec(x, &mut y);
        (0..x.len())
            .filter(|&i| !c[i])
            .map(|i| (y[i] - b[i]).length_squared())
            .sum::<f64>()
            .sqrt()
    }

    #[test]
    fn pcg_and_cholesky_agree_with_constraints() {
        for (n, stride) in [(40, 1), (300, 7), (3000, 40)] {
            agree(n, stride);
        }
    }

    fn agree(n: usize, stride: usize) {
        let a = spd_with(n, stride);
        let b: Vec<DVec3> = (0..n).map(|i| DVec3::new(i as f64, 1.0, -0.5)).collect();
        let c: Vec<bool> = (0..n).map(|i| i % 7 == 0).collect();
        let z: Vec<DVec3> = (0..n)
            .map(|i| if c[i] { DVec3::splat(0.3) } else { DVec3::ZERO })
            .collect();
        let settings = CgSettings {
            tolerance: 1e-12,
            max_iterations: 1000,
            absolute_tolerance: 0.0,
        };
        let mut x2 = z.clone();
        let mut ch = CholeskySolver::new(a.pattern.clone(), &c).expect("sym");
        ch.solve(&a, &b, &mut x2).expect("llt");
        let bn = b.iter().map(|v| v.length_squared()).sum::<f64>().sqrt();
        assert!(residual(&a, &b, &x2, &c) < 1e-10 * bn);
        for pre in [
            Preconditioner::BlockJacobi,
            Preconditioner::BlockSsor(1.0),
            Preconditioner::BlockSsor(1.4),
            Preconditioner::BlockSsorBisected(1.0),
            Preconditioner::BlockSsorBisected(1.4),
            // its `f32` operator alone leaves a residual near 1e-7·‖b‖: the `f64` check and
            // the refinement rounds are what reach 1e-10 here
            Preconditioner::BlockSsorBisectedMixed(1.4),
        ] {
            // from zero and from a warm start
            for warm in [0.0, 0.1] {
                let mut x1: Vec<DVec3> = (0..n)
                    .map(|i| if c[i] { z[i] } else { warm * DVec3::ONE })
                    .collect();
                let mut ws = CgWorkspace::default();
                let info =
                    solve_pcg_with(&a, &b, &c, &mut x1, &settings, pre, &mut ws).expect("pcg");
                let res = residual(&a, &b, &x1, &c);
                assert!(res < 1e-10 * bn, "{pre:?} {info:?} {res}");
                for i in 0..n {
                    assert!((x1[i] - x2[i]).length() < 1e-7 * (1.0 + x2[i].length()));
                    if c[i] {
                        assert_eq!(x1[i], z[i]);
                        assert_eq!(x2[i], z[i]);
                    }
                }
            }
        }
    }

    #[test]
    fn absolute_tolerance_stops_near_equilibrium_with_a_small_error() {
        // A right-hand side 1e-6 of the usual size (a body near equilibrium): the relative
        // test alone iterates to an error of ~1e-12 m/s; the floor of 1e-6 m/s stops early
        // with an RMS error (diagonal-weighted, vs Cholesky) of the floor's order.
        let (n, stride) = (3000, 40);
        let a = spd_with(n, stride);
        let b: Vec<DVec3> = (0..n)
            .map(|i| 1e-6 * DVec3::new((i % 13) as f64, 1.0, -0.5))
            .collect();
        let c: Vec<bool> = (0..n).map(|i| i % 7 == 0).collect();
        let mut exact = vec![DVec3::ZERO; n];
        let mut ch = CholeskySolver::new(a.pattern.clone(), &c).expect("sym");
        ch.solve(&a, &b, &mut exact).expect("llt");
        let atol = 1e-6;
        let p = &*a.pattern;
        let rms_error = |x: &[DVec3]| {
            let (mut e2, mut m) = (0.0, 0.0);
            for i in (0..n).filter(|&i| !c[i]) {
                let d = a.blocks[p.diag_slot(i)];
                let e = x[i] - exact[i];
                e2 += e.dot(d * e);
                m += (d.x_axis.x + d.y_axis.y + d.z_axis.z) / 3.0;
            }
            (e2 / m).sqrt()
        };
        for pre in [Preconditioner::BlockJacobi, Preconditioner::BlockSsor(1.4)] {
            let mut its = [0; 2];
            for (k, abs) in [0.0, atol].into_iter().enumerate() {
                let settings = CgSettings {
                    tolerance: 1e-10,
                    max_iterations: 2000,
                    absolute_tolerance: abs,
                };
                let mut x = vec![DVec3::ZERO; n];
                let info = solve_pcg_with(
                    &a,
                    &b,
                    &c,
                    &mut x,
                    &settings,
                    pre,
                    &mut CgWorkspace::default(),
                )
                .expect("pcg");
                its[k] = info.iterations;
                let err = rms_error(&x);
                if abs > 0.0 {
                    assert!(
                        err < 10.0 * atol && err > 1e-3 * atol,
                        "{pre:?}: error {err}"
                    );
                } else {
                    assert!(err < 1e-3 * atol, "{pre:?}: error {err}");
                }
            }
            assert!(its[1] < its[0] / 2, "{pre:?}: iterations {its:?}");
        }
    }

    #[test]
    fn cholesky_rejects_indefinite() {
        let n = 5;
        let mut a = spd(n);
        a.add(a.pattern.diag_slot(2), DMat3::IDENTITY * -1e3);
        let c = vec![false; n];
        let mut ch = CholeskySolver::new(a.pattern.clone(), &c).expect("sym");
        let mut x = vec![DVec3::ZERO; n];
        let b = vec![DVec3::ONE; n];
        assert!(matches!(
            ch.solve(&a, &b, &mut x),
            Err(SolveError::NotPositiveDefinite { .. })
        ));
    }
}
