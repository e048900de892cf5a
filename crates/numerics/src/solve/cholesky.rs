//! Sparse Cholesky of the free rows (faer's supernodal kernel).

use super::{SolveError, SolveInfo};
use crate::sparse::{BlockMatrix, BlockPattern};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use glam::DVec3;
use std::sync::Arc;

/// faer parallelism of the Cholesky kernels (see [`CholeskySolver`]).
const PAR: Par = Par::Seq;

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
