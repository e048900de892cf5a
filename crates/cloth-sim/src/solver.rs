//! The cloth's sparse Cholesky: symbolic analysis once, a numeric factorisation every step.
//!
//! It solves the same system as `snug_numerics::solve::CholeskySolver` (constrained rows
//! eliminated, faer's supernodal kernel, sequential) to the same accuracy, more cheaply:
//!
//! - **Mixed precision.** Each step factors the free block in `f32` (faer's dense kernels
//!   run about 1.6× faster than in `f64`) and solves in `f64` by conjugate gradients
//!   preconditioned with that factor of the *same* matrix, to a relative residual of
//!   [`MIXED_TOLERANCE`] (`1e-10`; 3–5 iterations on the skirts of the bench). If the `f32`
//!   factorisation fails (not positive definite in single precision) or CG has not converged
//!   within [`MIXED_MAX_ITERATIONS`], the step factors in `f64` and solves directly.
//! - **Ordering.** Both a minimum-degree ordering (faer's AMD) of the 3×3-block graph and a
//!   geometric nested dissection of it are analysed; the one whose factorisation needs fewer
//!   floating-point operations (counted from the supernodal structure) is kept. The choice
//!   depends only on the mesh, the constraints and the positions at analysis time.
//! - **Pre-permuted storage.** The lower triangle is stored directly in the chosen order, so
//!   faer neither permutes the matrix before each factorisation nor the right-hand side in
//!   each triangular solve; each step copies the block values into place through a
//!   precomputed map.
//!
//! Everything runs on one thread in a fixed order (faer `Par::Seq`, serial dot products,
//! row-parallel products summed per row in a fixed order), so the result does not depend on
//! the rayon thread count.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::amd;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use glam::DVec3;
use snug_numerics::solve::{SolveError, SolveInfo};
use snug_numerics::sparse::{BlockMatrix, BlockPattern};
use std::sync::Arc;

/// Parts of at most this many blocks are ordered by minimum degree instead of being bisected.
const ND_LEAF: usize = 64;

/// faer's scratch memory (a newtype so the solver can derive `Debug`).
struct Scratch(MemBuffer);

impl std::fmt::Debug for Scratch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Scratch")
    }
}

/// A symbolic factorisation in a given block order, with its value map.
struct Analysis {
    symbolic: SymbolicCholesky<u32>,
    csc: SymbolicSparseColMat<u32>,
    source: Vec<(u32, u8, u8)>,
    /// Permuted scalar index of each block row's first DOF (`u32::MAX` if constrained).
    position: Vec<u32>,
}

/// Sparse Cholesky of the free rows of the cloth's system (see the module docs).
#[derive(Debug)]
pub(crate) struct ClothCholesky {
    pattern: Arc<BlockPattern>,
    constrained: Vec<bool>,
    /// Permuted scalar index of each block row's first DOF (`u32::MAX` if constrained).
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

impl std::fmt::Debug for Analysis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Analysis")
    }
}

fn analysis_failed<E>(_: E) -> SolveError {
    SolveError::NotPositiveDefinite { row: 0 }
}

impl ClothCholesky {
    /// Symbolic analysis for `pattern` with the given constrained rows; `positions` (one per
    /// block row) drive the nested dissection.
    pub(crate) fn new(
        pattern: Arc<BlockPattern>,
        constrained: &[bool],
        positions: &[DVec3],
    ) -> Result<Self, SolveError> {
        let n = pattern.n();
        if constrained.len() != n || positions.len() != n {
            return Err(SolveError::MaskLength {
                expected: n,
                got: constrained.len().min(positions.len()),
            });
        }
        // Block graph of the free rows (both triangles, sorted).
        let mut compact = vec![u32::MAX; n];
        let mut free = Vec::new();
        for i in 0..n {
            if !constrained[i] {
                compact[i] = free.len() as u32;
                free.push(i);
            }
        }
        let mut ptr = vec![0u32];
        let mut idx = Vec::new();
        for &j in &free {
            let (a, b) = pattern.row_range(j);
            idx.extend(
                (a..b)
                    .map(|k| compact[pattern.col(k) as usize])
                    .filter(|&c| c != u32::MAX),
            );
            ptr.push(idx.len() as u32);
        }
        let pos: Vec<DVec3> = free.iter().map(|&i| positions[i]).collect();
        let by_amd = analyse(&pattern, &compact, &free, &amd_order(&ptr, &idx)?)?;
        let by_nd = analyse(
            &pattern,
            &compact,
            &free,
            &nested_dissection(&ptr, &idx, &pos)?,
        )?;
        let best = if flops(&by_nd.symbolic) < flops(&by_amd.symbolic) {
            by_nd
        } else {
            by_amd
        };
        let Analysis {
            symbolic,
            csc,
            source,
            position,
        } = best;
        let req = symbolic
            .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default())
            .or(symbolic.factorize_numeric_llt_scratch::<f32>(Par::Seq, Default::default()))
            .or(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        let scratch = Scratch(MemBuffer::try_new(req).map_err(analysis_failed)?);
        let m = 3 * free.len();
        let (nv, nl) = (source.len(), symbolic.len_val());
        Ok(Self {
            pattern,
            constrained: constrained.to_vec(),
            position,
            factor: Vec::new(),
            symbolic,
            csc,
            values: Vec::new(),
            source,
            scratch,
            rhs: vec![0.0; m],
            tmp: vec![DVec3::ZERO; n],
            adc: vec![DVec3::ZERO; n],
            values32: vec![0.0; nv],
            factor32: vec![0.0; nl],
            rhs32: vec![0.0; m],
            r: vec![DVec3::ZERO; n],
            z: vec![DVec3::ZERO; n],
            p: vec![DVec3::ZERO; n],
            q: vec![DVec3::ZERO; n],
        })
    }

    /// Whether this factorisation was analysed for `pattern` and `constrained`.
    pub(crate) fn matches(&self, pattern: &Arc<BlockPattern>, constrained: &[bool]) -> bool {
        Arc::ptr_eq(&self.pattern, pattern) && self.constrained == constrained
    }

    /// Stored entries of the Cholesky factor (a measure of fill-in).
    #[cfg(test)]
    pub(crate) fn factor_len(&self) -> usize {
        self.symbolic.len_val()
    }

    /// Factors `a` numerically and solves `A·Δv = b` on the free rows; `dv` holds the
    /// prescribed values of constrained rows on entry and the solution on exit.
    pub(crate) fn solve(
        &mut self,
        a: &BlockMatrix,
        b: &[DVec3],
        dv: &mut [DVec3],
    ) -> Result<SolveInfo, SolveError> {
        match self.solve_mixed(a, b, dv)? {
            Some(info) => Ok(info),
            None => self.solve_direct(a, b, dv),
        }
    }

    /// Factors `a` in `f64` and solves directly (the fallback of [`ClothCholesky::solve`]).
    pub(crate) fn solve_direct(
        &mut self,
        a: &BlockMatrix,
        b: &[DVec3],
        dv: &mut [DVec3],
    ) -> Result<SolveInfo, SolveError> {
        // Allocated on first use only: most runs never need the f64 factor.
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
                LltRegularization {
                    dynamic_regularization_delta: 0.0,
                    dynamic_regularization_epsilon: 0.0,
                },
                Par::Seq,
                MemStack::new(&mut self.scratch.0),
                Default::default(),
            )
            .map_err(|_| SolveError::NotPositiveDefinite { row: 0 })?;
        let m = self.rhs.len();
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut self.rhs, m, 1),
            Par::Seq,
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
}

impl ClothCholesky {
    /// Mixed precision: factors `a` in `f32` and runs `f64` CG preconditioned with that
    /// factor. `None` if the `f32` factorisation fails or CG does not converge.
    pub(crate) fn solve_mixed(
        &mut self,
        a: &BlockMatrix,
        b: &[DVec3],
        dv: &mut [DVec3],
    ) -> Result<Option<SolveInfo>, SolveError> {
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
                LltRegularization {
                    dynamic_regularization_delta: 0.0,
                    dynamic_regularization_epsilon: 0.0,
                },
                Par::Seq,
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
            Par::Seq,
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

/// Relative tolerance of the mixed-precision CG: `‖r‖_{P⁻¹} ≤ tol·‖b‖_{P⁻¹}`.
const MIXED_TOLERANCE: f64 = 1e-10;
/// Iteration cap of the mixed-precision CG (beyond it: `f64` factorisation).
const MIXED_MAX_ITERATIONS: usize = 12;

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

/// Symbolic factorisation of the free rows in block order `perm` (`perm[k]` = the compact
/// free index eliminated `k`-th), the lower triangle stored already permuted.
fn analyse(
    pattern: &BlockPattern,
    compact: &[u32],
    free: &[usize],
    (perm, inv): &(Vec<u32>, Vec<u32>),
) -> Result<Analysis, SolveError> {
    let n = pattern.n();
    let mut position = vec![u32::MAX; n];
    for (f, &i) in free.iter().enumerate() {
        position[i] = 3 * inv[f];
    }
    let m = 3 * free.len();
    // faer's symbolic analysis without a permutation reads the upper triangle, the numeric
    // factorisation the lower one (without transposing it): build both patterns.
    let (upper, _) = triangle(pattern, compact, perm, free, &position, false);
    let (csc, source) = triangle(pattern, compact, perm, free, &position, true);
    let upper = SymbolicSparseColMat::new_checked(m, m, upper.0, None, upper.1);
    let csc = SymbolicSparseColMat::new_checked(m, m, csc.0, None, csc.1);
    let symbolic = factorize_symbolic_cholesky(
        upper.as_ref(),
        Side::Upper,
        SymmetricOrdering::Identity,
        CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
            ..Default::default()
        },
    )
    .map_err(analysis_failed)?;
    Ok(Analysis {
        symbolic,
        csc,
        source,
        position,
    })
}

/// The lower (or upper) triangle of the free rows in block order `perm`, in scalar CSC form
/// (`(col_ptr, row_idx)`, rows sorted), and for each entry the block slot, row and column to
/// read its value from.
type Csc = (Vec<u32>, Vec<u32>);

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

/// Minimum-degree ordering (faer's AMD) of a symmetric graph given as sorted CSR (both
/// triangles): `(perm, inverse)` with `perm[k]` the node eliminated `k`-th.
fn amd_order(ptr: &[u32], idx: &[u32]) -> Result<(Vec<u32>, Vec<u32>), SolveError> {
    let n = ptr.len() - 1;
    let mut perm = vec![0u32; n];
    let mut inv = vec![0u32; n];
    if n == 0 {
        return Ok((perm, inv));
    }
    let g = SymbolicSparseColMat::new_checked(n, n, ptr.to_vec(), None, idx.to_vec());
    let req = amd::order_scratch::<u32>(n, idx.len());
    let mut mem = MemBuffer::try_new(req).map_err(analysis_failed)?;
    amd::order(
        &mut perm,
        &mut inv,
        g.as_ref(),
        amd::Control::default(),
        MemStack::new(&mut mem),
    )
    .map_err(analysis_failed)?;
    Ok((perm, inv))
}

/// Geometric nested dissection of a symmetric graph (sorted CSR, both triangles) with node
/// positions: bisect at the median of the longest bounding-box axis, take the smaller side of
/// the cut's boundary as the separator, order both halves recursively, then the separator;
/// parts of at most [`ND_LEAF`] nodes by minimum degree. Returns `(perm, inverse)` as
/// [`amd_order`].
fn nested_dissection(
    ptr: &[u32],
    idx: &[u32],
    pos: &[DVec3],
) -> Result<(Vec<u32>, Vec<u32>), SolveError> {
    let n = ptr.len() - 1;
    let mut ws = Dissection {
        ptr,
        idx,
        pos,
        mark: vec![0u8; n],
        local: vec![u32::MAX; n],
        perm: Vec::with_capacity(n),
    };
    ws.dissect((0..n as u32).collect())?;
    let perm = ws.perm;
    let mut inv = vec![0u32; n];
    for (k, &v) in perm.iter().enumerate() {
        inv[v as usize] = k as u32;
    }
    Ok((perm, inv))
}

/// Working state of [`nested_dissection`].
struct Dissection<'a> {
    ptr: &'a [u32],
    idx: &'a [u32],
    pos: &'a [DVec3],
    /// Per node: 0 outside the current part, 1 / 2 its halves, 3 separator.
    mark: Vec<u8>,
    /// Per node: index in the current leaf (`u32::MAX` outside).
    local: Vec<u32>,
    perm: Vec<u32>,
}

impl Dissection<'_> {
    fn neighbours(&self, v: u32) -> &[u32] {
        &self.idx[self.ptr[v as usize] as usize..self.ptr[v as usize + 1] as usize]
    }

    fn dissect(&mut self, mut nodes: Vec<u32>) -> Result<(), SolveError> {
        if nodes.len() <= ND_LEAF {
            return self.leaf(&nodes);
        }
        let pos = self.pos;
        let (lo, hi) = nodes.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), &v| (lo.min(pos[v as usize]), hi.max(pos[v as usize])),
        );
        let ext = hi - lo;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        nodes.sort_unstable_by(|&a, &b| {
            pos[a as usize][axis]
                .total_cmp(&pos[b as usize][axis])
                .then(a.cmp(&b))
        });
        let half = nodes.len() / 2;
        for (k, &v) in nodes.iter().enumerate() {
            self.mark[v as usize] = if k < half { 1 } else { 2 };
        }
        let boundary = |this: &Self, part: &[u32], other: u8| -> Vec<u32> {
            part.iter()
                .copied()
                .filter(|&v| {
                    this.neighbours(v)
                        .iter()
                        .any(|&w| this.mark[w as usize] == other)
                })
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
    fn leaf(&mut self, nodes: &[u32]) -> Result<(), SolveError> {
        for (k, &v) in nodes.iter().enumerate() {
            self.local[v as usize] = k as u32;
        }
        let mut sp = vec![0u32];
        let mut si = Vec::new();
        for &v in nodes {
            let start = si.len();
            si.extend(
                self.neighbours(v)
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
        let (p, _) = amd_order(&sp, &si)?;
        self.perm.extend(p.iter().map(|&k| nodes[k as usize]));
        Ok(())
    }
}
