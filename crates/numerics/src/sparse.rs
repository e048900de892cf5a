//! Symmetric 3×3 block-sparse matrices with a pattern built once.
//!
//! [`BlockPattern`] is the symbolic part: block-CSR row pointers and sorted column indices, both
//! triangles stored (so a row-parallel product needs no atomics). Element kernels look up the
//! slot of each `(i, j)` block once at set-up ([`BlockPattern::slot`]) and afterwards add into
//! [`BlockMatrix::blocks`] by slot, with no search in the hot loop.

use crate::par::prelude::*;
use glam::{DMat3, DVec3};
use std::sync::Arc;

/// Rows below this many blocks are multiplied serially (rayon overhead dominates).
const PAR_ROWS: usize = 2048;

/// Block-CSR sparsity pattern of an `n × n` block matrix.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BlockPattern {
    n: usize,
    row_ptr: Vec<u32>,
    cols: Vec<u32>,
    diag: Vec<u32>,
}

impl BlockPattern {
    /// Builds the pattern of a symmetric matrix from undirected pairs `(i, j)`; the diagonal is
    /// always present and each pair is stored both ways. Duplicates are merged.
    ///
    /// # Panics
    /// If an index is `>= n` (a programming error in the caller's topology).
    #[track_caller]
    pub fn symmetric(n: usize, pairs: impl IntoIterator<Item = (u32, u32)>) -> Self {
        let mut adj: Vec<Vec<u32>> = (0..n as u32).map(|i| vec![i]).collect();
        for (i, j) in pairs {
            assert!(
                (i as usize) < n && (j as usize) < n,
                "block index out of range"
            );
            if i != j {
                adj[i as usize].push(j);
                adj[j as usize].push(i);
            }
        }
        let mut row_ptr = Vec::with_capacity(n + 1);
        let mut cols = Vec::new();
        let mut diag = Vec::with_capacity(n);
        row_ptr.push(0);
        for (i, row) in adj.iter_mut().enumerate() {
            row.sort_unstable();
            row.dedup();
            let d = row.binary_search(&(i as u32)).unwrap_or(0);
            diag.push((cols.len() + d) as u32);
            cols.extend_from_slice(row);
            row_ptr.push(cols.len() as u32);
        }
        Self {
            n,
            row_ptr,
            cols,
            diag,
        }
    }

    /// Number of block rows.
    #[must_use]
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of stored blocks.
    #[must_use]
    pub fn nnz(&self) -> usize {
        self.cols.len()
    }

    /// The slot of block `(i, j)`, if it is in the pattern.
    #[must_use]
    pub fn slot(&self, i: u32, j: u32) -> Option<usize> {
        let (a, b) = self.row_range(i as usize);
        self.cols[a..b].binary_search(&j).ok().map(|k| a + k)
    }

    /// Slot of the diagonal block of row `i`.
    #[must_use]
    pub fn diag_slot(&self, i: usize) -> usize {
        self.diag[i] as usize
    }

    /// Slot range `[start, end)` of row `i`.
    #[must_use]
    pub fn row_range(&self, i: usize) -> (usize, usize) {
        (self.row_ptr[i] as usize, self.row_ptr[i + 1] as usize)
    }

    /// Column (block) index of a slot.
    #[must_use]
    pub fn col(&self, slot: usize) -> u32 {
        self.cols[slot]
    }

    /// All column indices, slot-ordered.
    #[must_use]
    pub fn cols(&self) -> &[u32] {
        &self.cols
    }
}

/// Numeric values on a shared [`BlockPattern`].
#[derive(Clone, Debug)]
pub struct BlockMatrix {
    /// The symbolic pattern (shared, built once).
    pub pattern: Arc<BlockPattern>,
    /// One 3×3 block per slot of `pattern`.
    pub blocks: Vec<DMat3>,
}

impl BlockMatrix {
    /// A zero matrix on `pattern`.
    #[must_use]
    pub fn zeros(pattern: Arc<BlockPattern>) -> Self {
        let blocks = vec![DMat3::ZERO; pattern.nnz()];
        Self { pattern, blocks }
    }

    /// Sets every block to zero, keeping the pattern.
    pub fn clear(&mut self) {
        self.blocks.fill(DMat3::ZERO);
    }

    /// Adds `m` to the block at `slot`.
    #[inline]
    pub fn add(&mut self, slot: usize, m: DMat3) {
        self.blocks[slot] += m;
    }

    /// `y = A·x`.
    ///
    /// # Panics
    /// If `x` or `y` do not have `n` entries.
    #[track_caller]
    pub fn mul_vec(&self, x: &[DVec3], y: &mut [DVec3]) {
        let p = &*self.pattern;
        assert!(x.len() == p.n && y.len() == p.n, "dimension mismatch");
        let row = |i: usize| {
            let (a, b) = p.row_range(i);
            let mut s = DVec3::ZERO;
            for k in a..b {
                s += self.blocks[k] * x[p.cols[k] as usize];
            }
            s
        };
        if p.n >= PAR_ROWS {
            y.par_iter_mut()
                .enumerate()
                .for_each(|(i, yi)| *yi = row(i));
        } else {
            for (i, yi) in y.iter_mut().enumerate() {
                *yi = row(i);
            }
        }
    }

    /// The dense `3n × 3n` matrix (tests and small debugging only).
    #[must_use]
    pub fn to_dense(&self) -> Vec<Vec<f64>> {
        let p = &*self.pattern;
        let mut d = vec![vec![0.0; 3 * p.n]; 3 * p.n];
        for i in 0..p.n {
            let (a, b) = p.row_range(i);
            for k in a..b {
                let j = p.cols[k] as usize;
                for r in 0..3 {
                    for c in 0..3 {
                        d[3 * i + r][3 * j + c] = self.blocks[k].col(c)[r];
                    }
                }
            }
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_symmetric_sorted() {
        let p = BlockPattern::symmetric(4, [(0, 2), (2, 0), (3, 1), (1, 1)]);
        assert_eq!(p.nnz(), 4 + 4);
        assert!(p.slot(0, 2).is_some() && p.slot(2, 0).is_some());
        assert!(p.slot(0, 1).is_none());
        for i in 0..4 {
            assert_eq!(p.col(p.diag_slot(i)), i as u32);
        }
    }

    #[test]
    fn mul_matches_dense() {
        let p = Arc::new(BlockPattern::symmetric(3, [(0, 1), (1, 2)]));
        let mut a = BlockMatrix::zeros(p.clone());
        let mut v = 1.0;
        for s in 0..p.nnz() {
            a.blocks[s] = DMat3::from_cols_array(&[v, 2.0, 0.5, -1.0, v, 3.0, 0.0, 1.0, v]);
            v += 1.0;
        }
        let x = [
            DVec3::new(1.0, 2.0, 3.0),
            DVec3::new(-1.0, 0.5, 2.0),
            DVec3::X,
        ];
        let mut y = [DVec3::ZERO; 3];
        a.mul_vec(&x, &mut y);
        let d = a.to_dense();
        let xf: Vec<f64> = x.iter().flat_map(|v| v.to_array()).collect();
        for r in 0..9 {
            let e: f64 = (0..9).map(|c| d[r][c] * xf[c]).sum();
            assert!((e - y[r / 3][r % 3]).abs() < 1e-12);
        }
    }
}
