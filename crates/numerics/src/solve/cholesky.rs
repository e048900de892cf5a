//! Sparse Cholesky of the free rows (faer's supernodal kernel): symbolic analysis once per
//! pattern and constraint set, a numeric factorisation every solve.
//!
//! One solver, two choices ([`CholeskyOptions`]):
//!
//! - **Ordering** ([`CholeskyOrdering`]). [`CholeskyOrdering::Amd`] lets faer order the
//!   scalar matrix by its AMD and permute the matrix and right-hand side at each solve.
//!   [`CholeskyOrdering::AmdOrDissection`] analyses both a minimum-degree ordering of the
//!   3×3-block graph and a geometric nested dissection of it ([`crate::ordering`]) and keeps
//!   the one whose factorisation needs fewer floating-point operations (counted from the
//!   supernodal structure); the lower triangle is then stored directly in that order, so faer
//!   permutes neither the matrix nor the right-hand side, and each solve copies the block
//!   values into place through a precomputed map. The choice depends only on the pattern,
//!   the constraints and the positions at analysis time.
//! - **Precision** ([`CholeskyPrecision`]). [`CholeskyPrecision::F64`] factors in `f64` and
//!   solves directly. [`CholeskyPrecision::Mixed`] factors in `f32` (faer's dense kernels run
//!   about 1.6× faster than in `f64`) and solves in `f64` by conjugate gradients
//!   preconditioned with that factor of the *same* matrix, to a relative residual of
//!   [`MIXED_TOLERANCE`] (`1e-10`; 3–5 iterations on the cloth bench's skirts). If the `f32`
//!   factorisation fails (not positive definite in single precision) or CG has not converged
//!   within [`MIXED_MAX_ITERATIONS`], the solve factors in `f64` and solves directly.
//!
//! Everything runs on one thread in a fixed order (faer `Par::Seq`, serial dot products,
//! row-parallel products summed per row in a fixed order), so the result does not depend on
//! the thread count. The supernodal kernel is forced: on the 3-DOF block matrices here the
//! auto-selected simplicial kernel was 5–20× slower, and faer's rayon parallelism slower than
//! sequential on 2 cores (docs/performance.md).

use super::{SolveError, SolveInfo};
use crate::ordering::{self, Graph, Permutation};
use crate::sparse::{BlockMatrix, BlockPattern};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use glam::DVec3;
use std::sync::Arc;

/// faer parallelism of the Cholesky kernels (see the module docs).
const PAR: Par = Par::Seq;

/// Relative tolerance of the mixed-precision CG: `‖r‖_{P⁻¹} ≤ tol·‖b‖_{P⁻¹}`.
pub const MIXED_TOLERANCE: f64 = 1e-10;
/// Iteration cap of the mixed-precision CG (beyond it: `f64` factorisation).
pub const MIXED_MAX_ITERATIONS: usize = 12;

/// How [`CholeskySolver`] orders the free rows for elimination.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum CholeskyOrdering<'a> {
    /// faer's AMD of the scalar matrix, applied by faer at each solve (default).
    #[default]
    Amd,
    /// The cheaper (in factorisation flops) of a minimum-degree ordering of the block graph
    /// and a geometric nested dissection at `positions` (one per block row), with the matrix
    /// stored already permuted.
    AmdOrDissection {
        /// Position of each block row's vertex.
        positions: &'a [DVec3],
    },
}

/// The arithmetic of [`CholeskySolver::solve`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CholeskyPrecision {
    /// `f64` factorisation and direct solve (default).
    #[default]
    F64,
    /// `f32` factorisation as the preconditioner of an `f64` CG, with the `f64` direct solve
    /// as its fallback (module docs).
    Mixed,
}

/// The settings of a [`CholeskySolver`] (defaults: [`CholeskyOrdering::Amd`],
/// [`CholeskyPrecision::F64`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CholeskyOptions<'a> {
    /// Elimination order of the free rows.
    pub ordering: CholeskyOrdering<'a>,
    /// Arithmetic of a solve.
    pub precision: CholeskyPrecision,
}

/// faer's scratch memory (a newtype so the solver can derive `Debug`).
struct Scratch(MemBuffer);

impl std::fmt::Debug for Scratch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Scratch")
    }
}

/// A symbolic factorisation with its value map.
struct Analysis {
    symbolic: SymbolicCholesky<u32>,
    csc: SymbolicSparseColMat<u32>,
    source: Vec<(u32, u8, u8)>,
    /// Scalar index (in the stored order) of each block row's first DOF (`u32::MAX` if
    /// constrained).
    position: Vec<u32>,
}

fn analysis_failed<E>(_: E) -> SolveError {
    SolveError::NotPositiveDefinite { row: 0 }
}

/// Sparse Cholesky of the free rows of a [`BlockMatrix`] (module docs), with the symbolic
/// factorisation (ordering, elimination tree, supernodes) done once per pattern and
/// constraint set.
///
/// The numeric factorisation reuses the factor and scratch buffers, so after the first
/// [`CholeskySolver::solve`] a solve does not allocate.
#[derive(Debug)]
pub struct CholeskySolver {
    pattern: Arc<BlockPattern>,
    constrained: Vec<bool>,
    precision: CholeskyPrecision,
    /// Scalar index (in the stored order) of each block row's first DOF (`u32::MAX` if
    /// constrained).
    position: Vec<u32>,
    symbolic: SymbolicCholesky<u32>,
    csc: SymbolicSparseColMat<u32>,
    /// For each CSC value: (block slot, row in block, col in block) to read.
    source: Vec<(u32, u8, u8)>,
    values: Vec<f64>,
    factor: Vec<f64>,
    scratch: Scratch,
    rhs: Vec<f64>,
    tmp: Vec<DVec3>,
    adc: Vec<DVec3>,
    values32: Vec<f32>,
    factor32: Vec<f32>,
    rhs32: Vec<f32>,
    r: Vec<DVec3>,
    z: Vec<DVec3>,
    p: Vec<DVec3>,
    q: Vec<DVec3>,
}

impl CholeskySolver {
    /// Symbolic analysis for `pattern` with the given constrained rows, with the default
    /// options (faer's AMD, `f64`).
    pub fn new(pattern: Arc<BlockPattern>, constrained: &[bool]) -> Result<Self, SolveError> {
        Self::with_options(pattern, constrained, CholeskyOptions::default())
    }

    /// Symbolic analysis for `pattern` with the given constrained rows and `options`.
    pub fn with_options(
        pattern: Arc<BlockPattern>,
        constrained: &[bool],
        options: CholeskyOptions<'_>,
    ) -> Result<Self, SolveError> {
        let n = pattern.n();
        let positions = match options.ordering {
            CholeskyOrdering::Amd => None,
            CholeskyOrdering::AmdOrDissection { positions } => Some(positions),
        };
        if constrained.len() != n || positions.is_some_and(|p| p.len() != n) {
            return Err(SolveError::MaskLength {
                expected: n,
                got: constrained
                    .len()
                    .min(positions.map_or(usize::MAX, <[DVec3]>::len)),
            });
        }
        let mut compact = vec![u32::MAX; n];
        let mut free = Vec::new();
        for i in 0..n {
            if !constrained[i] {
                compact[i] = free.len() as u32;
                free.push(i);
            }
        }
        let analysis = match positions {
            None => analyse_amd(&pattern, &compact, &free)?,
            Some(positions) => analyse_cheaper(&pattern, &compact, &free, positions)?,
        };
        let Analysis {
            symbolic,
            csc,
            source,
            position,
        } = analysis;
        let f64_req = symbolic.factorize_numeric_llt_scratch::<f64>(PAR, Default::default());
        let req = match options.precision {
            CholeskyPrecision::F64 => f64_req,
            CholeskyPrecision::Mixed => {
                f64_req.or(symbolic.factorize_numeric_llt_scratch::<f32>(PAR, Default::default()))
            }
        }
        .or(symbolic.solve_in_place_scratch::<f64>(1, PAR));
        let scratch = Scratch(MemBuffer::try_new(req).map_err(analysis_failed)?);
        let m = 3 * free.len();
        let mixed = options.precision == CholeskyPrecision::Mixed;
        let (nv, nl) = (source.len(), symbolic.len_val());
        let sized = |len: usize| if mixed { len } else { 0 };
        Ok(Self {
            pattern,
            constrained: constrained.to_vec(),
            precision: options.precision,
            position,
            symbolic,
            csc,
            source,
            values: Vec::new(),
            factor: Vec::new(),
            scratch,
            rhs: vec![0.0; m],
            tmp: vec![DVec3::ZERO; n],
            adc: vec![DVec3::ZERO; n],
            values32: vec![0.0; sized(nv)],
            factor32: vec![0.0; sized(nl)],
            rhs32: vec![0.0; sized(m)],
            r: vec![DVec3::ZERO; sized(n)],
            z: vec![DVec3::ZERO; sized(n)],
            p: vec![DVec3::ZERO; sized(n)],
            q: vec![DVec3::ZERO; sized(n)],
        })
    }

    /// Whether this factorisation was analysed for `pattern` (the same `Arc`) and
    /// `constrained`.
    #[must_use]
    pub fn matches(&self, pattern: &Arc<BlockPattern>, constrained: &[bool]) -> bool {
        Arc::ptr_eq(&self.pattern, pattern) && self.constrained == constrained
    }

    /// Stored entries of the Cholesky factor (a measure of fill-in).
    #[must_use]
    pub fn factor_len(&self) -> usize {
        self.symbolic.len_val()
    }

    /// Factors `a` numerically and solves `A·Δv = b` on the free rows in the solver's
    /// precision; `dv` holds the prescribed values of constrained rows on entry and the
    /// solution on exit.
    pub fn solve(
        &mut self,
        a: &BlockMatrix,
        b: &[DVec3],
        dv: &mut [DVec3],
    ) -> Result<SolveInfo, SolveError> {
        if self.precision == CholeskyPrecision::Mixed {
            if let Some(info) = self.solve_mixed(a, b, dv)? {
                return Ok(info);
            }
        }
        self.solve_direct(a, b, dv)
    }

    /// Factors `a` in `f64` and solves directly (whatever the solver's precision).
    pub fn solve_direct(
        &mut self,
        a: &BlockMatrix,
        b: &[DVec3],
        dv: &mut [DVec3],
    ) -> Result<SolveInfo, SolveError> {
        // Allocated on first use only: most mixed-precision runs never need the f64 factor.
        self.values.resize(self.source.len(), 0.0);
        self.factor.resize(self.symbolic.len_val(), 0.0);
        for (v, &(slot, c, r)) in self.values.iter_mut().zip(&self.source) {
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
        for (i, &p) in self.position.iter().enumerate() {
            if p != u32::MAX {
                let p = p as usize;
                let r = b[i] - self.adc[i];
                self.rhs[p..p + 3].copy_from_slice(&r.to_array());
            }
        }
        if self.rhs.iter().any(|x| !x.is_finite()) || self.values.iter().any(|x| !x.is_finite()) {
            return Err(SolveError::NonFinite);
        }
        let mat = SparseColMatRef::new(self.csc.as_ref(), &self.values);
        let llt = self
            .symbolic
            .factorize_numeric_llt(
                &mut self.factor,
                mat,
                Side::Lower,
                no_regularization(),
                PAR,
                MemStack::new(&mut self.scratch.0),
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
        for (i, &p) in self.position.iter().enumerate() {
            if p != u32::MAX {
                let p = p as usize;
                dv[i] = DVec3::new(self.rhs[p], self.rhs[p + 1], self.rhs[p + 2]);
            }
        }
        Ok(SolveInfo::default())
    }

    /// Mixed precision: factors `a` in `f32` and runs `f64` CG preconditioned with that
    /// factor (whatever the solver's precision). `None` if the `f32` factorisation fails or
    /// CG does not converge; `dv` is then to be solved again.
    pub fn solve_mixed(
        &mut self,
        a: &BlockMatrix,
        b: &[DVec3],
        dv: &mut [DVec3],
    ) -> Result<Option<SolveInfo>, SolveError> {
        let rows = self.tmp.len();
        self.values32.resize(self.source.len(), 0.0);
        self.factor32.resize(self.symbolic.len_val(), 0.0);
        self.rhs32.resize(self.rhs.len(), 0.0);
        for v in [&mut self.r, &mut self.z, &mut self.p, &mut self.q] {
            v.resize(rows, DVec3::ZERO);
        }
        let mut finite = true;
        for (v, &(slot, c, r)) in self.values32.iter_mut().zip(&self.source) {
            let x = a.blocks[slot as usize].col(r as usize)[c as usize];
            finite &= x.is_finite();
            *v = x as f32;
        }
        if !finite || b.iter().any(|x| !x.is_finite()) {
            return Err(SolveError::NonFinite);
        }
        let mat = SparseColMatRef::new(self.csc.as_ref(), &self.values32);
        if self
            .symbolic
            .factorize_numeric_llt(
                &mut self.factor32,
                mat,
                Side::Lower,
                no_regularization(),
                PAR,
                MemStack::new(&mut self.scratch.0),
                Default::default(),
            )
            .is_err()
        {
            return Ok(None);
        }
        let n = dv.len();
        let (mut r, mut z, mut p, mut q) = (
            std::mem::take(&mut self.r),
            std::mem::take(&mut self.z),
            std::mem::take(&mut self.p),
            std::mem::take(&mut self.q),
        );
        // x0: prescribed on constrained rows, 0 on free rows; r = S(b − A·x0).
        for i in 0..n {
            z[i] = if self.constrained[i] {
                dv[i]
            } else {
                DVec3::ZERO
            };
        }
        a.mul_vec(&z, &mut q);
        for i in 0..n {
            if self.constrained[i] {
                r[i] = DVec3::ZERO;
            } else {
                r[i] = b[i] - q[i];
                dv[i] = DVec3::ZERO;
            }
        }
        self.apply32(&r, &mut z);
        p.copy_from_slice(&z);
        let delta0 = dot(&r, &z);
        let mut delta = delta0;
        let mut it = 0;
        let tol = MIXED_TOLERANCE * MIXED_TOLERANCE;
        let mut ok = delta0.is_finite();
        while ok && delta > tol * delta0 {
            if it == MIXED_MAX_ITERATIONS {
                ok = false;
                break;
            }
            masked_mul(a, &self.constrained, &p, &mut q);
            let pq = dot(&p, &q);
            if !(pq > 0.0 && pq.is_finite()) {
                ok = false;
                break;
            }
            let alpha = delta / pq;
            for i in 0..n {
                dv[i] += alpha * p[i];
                r[i] -= alpha * q[i];
            }
            self.apply32(&r, &mut z);
            let old = delta;
            delta = dot(&r, &z);
            let beta = delta / old;
            for i in 0..n {
                p[i] = z[i] + beta * p[i];
            }
            it += 1;
        }
        (self.r, self.z, self.p, self.q) = (r, z, p, q);
        Ok(ok.then_some(SolveInfo {
            iterations: it,
            relative_residual: if delta0 > 0.0 {
                (delta / delta0).max(0.0).sqrt()
            } else {
                0.0
            },
            refinements: 0,
        }))
    }

    /// `z = (L₃₂L₃₂ᵀ)⁻¹ r` on free rows (in `f32`), `0` on constrained rows.
    fn apply32(&mut self, r: &[DVec3], z: &mut [DVec3]) {
        for (i, &p) in self.position.iter().enumerate() {
            if p != u32::MAX {
                let p = p as usize;
                let v = r[i];
                self.rhs32[p] = v.x as f32;
                self.rhs32[p + 1] = v.y as f32;
                self.rhs32[p + 2] = v.z as f32;
            }
        }
        let m = self.rhs32.len();
        LltRef::new(&self.symbolic, &self.factor32).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut self.rhs32, m, 1),
            PAR,
            MemStack::new(&mut self.scratch.0),
        );
        for (i, &p) in self.position.iter().enumerate() {
            z[i] = if p == u32::MAX {
                DVec3::ZERO
            } else {
                let p = p as usize;
                DVec3::new(
                    f64::from(self.rhs32[p]),
                    f64::from(self.rhs32[p + 1]),
                    f64::from(self.rhs32[p + 2]),
                )
            };
        }
    }
}

/// No dynamic regularisation: a non-positive pivot is an error.
fn no_regularization<T: faer::traits::RealField>() -> LltRegularization<T> {
    LltRegularization {
        dynamic_regularization_delta: T::zero_impl(),
        dynamic_regularization_epsilon: T::zero_impl(),
    }
}

/// Serial dot product (fixed order).
fn dot(a: &[DVec3], b: &[DVec3]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x.dot(*y)).sum()
}

/// `y_i = (A·x)_i` on free rows, `0` on constrained rows (rows in parallel when large; each
/// row summed in a fixed order).
fn masked_mul(a: &BlockMatrix, constrained: &[bool], x: &[DVec3], y: &mut [DVec3]) {
    a.mul_vec(x, y);
    for (yi, &c) in y.iter_mut().zip(constrained) {
        if c {
            *yi = DVec3::ZERO;
        }
    }
}

/// The symbolic parameters of every analysis: faer's defaults with the supernodal kernel
/// forced.
fn symbolic_params() -> CholeskySymbolicParams<'static> {
    CholeskySymbolicParams {
        supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
        ..Default::default()
    }
}

/// [`CholeskyOrdering::Amd`]: the lower triangle of the free rows in their natural order,
/// faer's AMD of it.
fn analyse_amd(
    pattern: &BlockPattern,
    compact: &[u32],
    free: &[usize],
) -> Result<Analysis, SolveError> {
    let n = pattern.n();
    let mut position = vec![u32::MAX; n];
    for (f, &i) in free.iter().enumerate() {
        position[i] = 3 * f as u32;
    }
    let natural: Vec<u32> = (0..free.len() as u32).collect();
    let m = 3 * free.len();
    let ((col_ptr, row_idx), source) = triangle(pattern, compact, &natural, free, &position, true);
    let csc = SymbolicSparseColMat::new_checked(m, m, col_ptr, None, row_idx);
    let symbolic = factorize_symbolic_cholesky(
        csc.as_ref(),
        Side::Lower,
        SymmetricOrdering::Amd,
        symbolic_params(),
    )
    .map_err(analysis_failed)?;
    Ok(Analysis {
        symbolic,
        csc,
        source,
        position,
    })
}

/// [`CholeskyOrdering::AmdOrDissection`]: both block orderings analysed, the one with fewer
/// flops kept.
fn analyse_cheaper(
    pattern: &BlockPattern,
    compact: &[u32],
    free: &[usize],
    positions: &[DVec3],
) -> Result<Analysis, SolveError> {
    // Block graph of the free rows (both triangles and the diagonal, sorted).
    let mut ptr = vec![0u32];
    let mut idx = Vec::new();
    for &j in free {
        let (a, b) = pattern.row_range(j);
        idx.extend(
            (a..b)
                .map(|k| compact[pattern.col(k) as usize])
                .filter(|&c| c != u32::MAX),
        );
        ptr.push(idx.len() as u32);
    }
    let graph = Graph::new(&ptr, &idx).ok_or(SolveError::NotPositiveDefinite { row: 0 })?;
    let pos: Vec<DVec3> = free.iter().map(|&i| positions[i]).collect();
    let by_amd = analyse_permuted(
        pattern,
        compact,
        free,
        &ordering::minimum_degree(graph).map_err(analysis_failed)?,
    )?;
    let by_nd = analyse_permuted(
        pattern,
        compact,
        free,
        &ordering::nested_dissection(graph, &pos).map_err(analysis_failed)?,
    )?;
    Ok(if flops(&by_nd.symbolic) < flops(&by_amd.symbolic) {
        by_nd
    } else {
        by_amd
    })
}

/// Symbolic factorisation of the free rows in block order `order` (`perm[k]` = the compact
/// free index eliminated `k`-th), the lower triangle stored already permuted.
fn analyse_permuted(
    pattern: &BlockPattern,
    compact: &[u32],
    free: &[usize],
    order: &Permutation,
) -> Result<Analysis, SolveError> {
    let n = pattern.n();
    let mut position = vec![u32::MAX; n];
    for (f, &i) in free.iter().enumerate() {
        position[i] = 3 * order.inverse[f];
    }
    let m = 3 * free.len();
    // faer's symbolic analysis without a permutation reads the upper triangle, the numeric
    // factorisation the lower one (without transposing it): build both patterns.
    let (upper, _) = triangle(pattern, compact, &order.perm, free, &position, false);
    let (csc, source) = triangle(pattern, compact, &order.perm, free, &position, true);
    let upper = SymbolicSparseColMat::new_checked(m, m, upper.0, None, upper.1);
    let csc = SymbolicSparseColMat::new_checked(m, m, csc.0, None, csc.1);
    let symbolic = factorize_symbolic_cholesky(
        upper.as_ref(),
        Side::Upper,
        SymmetricOrdering::Identity,
        symbolic_params(),
    )
    .map_err(analysis_failed)?;
    Ok(Analysis {
        symbolic,
        csc,
        source,
        position,
    })
}

/// A scalar CSC pattern: `(col_ptr, row_idx)`, rows sorted within each column.
type Csc = (Vec<u32>, Vec<u32>);

/// The lower (or upper) triangle of the free rows in block order `perm`, in scalar CSC form,
/// and for each entry the block slot, row and column to read its value from.
fn triangle(
    pattern: &BlockPattern,
    compact: &[u32],
    perm: &[u32],
    free: &[usize],
    position: &[u32],
    lower: bool,
) -> (Csc, Vec<(u32, u8, u8)>) {
    let mut col_ptr = Vec::with_capacity(3 * perm.len() + 1);
    col_ptr.push(0u32);
    let mut row_idx = Vec::new();
    let mut source = Vec::new();
    let mut column: Vec<(u32, (u32, u8, u8))> = Vec::new();
    for &f in perm {
        let j = free[f as usize];
        let (a, b) = pattern.row_range(j);
        for c in 0..3u8 {
            let gc = position[j] + c as u32;
            column.clear();
            for k in a..b {
                let i = pattern.col(k) as usize;
                if compact[i] == u32::MAX {
                    continue;
                }
                for r in 0..3u8 {
                    let gr = position[i] + r as u32;
                    if (gr >= gc) == lower || gr == gc {
                        // A[gr][gc] = block(i, j)[r][c] = block(j, i)[c][r] (A symmetric).
                        column.push((gr, (k as u32, c, r)));
                    }
                }
            }
            column.sort_unstable_by_key(|e| e.0);
            row_idx.extend(column.iter().map(|e| e.0));
            source.extend(column.iter().map(|e| e.1));
            col_ptr.push(row_idx.len() as u32);
        }
    }
    ((col_ptr, row_idx), source)
}

/// Multiply–adds of a numeric factorisation, from the supernodal structure: a supernode of
/// width `w` with `r` rows below it costs about `Σ_{t<w} (w − t + r)²`.
fn flops(symbolic: &SymbolicCholesky<u32>) -> f64 {
    match symbolic.raw() {
        SymbolicCholeskyRaw::Supernodal(s) => {
            let (begin, end, rows) = (
                s.supernode_begin(),
                s.supernode_end(),
                s.col_ptr_for_row_idx(),
            );
            (0..s.n_supernodes())
                .map(|k| {
                    let w = (end[k] - begin[k]) as f64;
                    let r = (rows[k + 1] - rows[k]) as f64;
                    // Σ_{u=1..w} (u + r)² in closed form.
                    w * r * r + r * w * (w + 1.0) + w * (w + 1.0) * (2.0 * w + 1.0) / 6.0
                })
                .sum()
        }
        SymbolicCholeskyRaw::Simplicial(_) => symbolic.len_val() as f64,
    }
}
