//! The preconditioners of [`crate::solve::solve_pcg_with`] ([`crate::solve::Preconditioner`]):
//! [`jacobi`] (inverse diagonal blocks), [`ssor`] (block SSOR in the natural order) and
//! [`ssor_bisected`] (block SSOR over a separator ordering, its two halves swept in parallel),
//! and the per-row structures they share.

pub(crate) mod jacobi;
pub(crate) mod ssor;
pub(crate) mod ssor_bisected;

use crate::sparse::BlockPattern;
use glam::{DMat3, DVec3};
use std::sync::Arc;

/// For each free row, its slots whose column is free too (the search direction is zero on
/// constrained rows, so the other blocks multiply zeros); rebuilt when the pattern or the
/// constraint mask changes.
#[derive(Clone, Debug, Default)]
pub(crate) struct FreeSlots {
    key: PatternKey,
    pub(crate) ptr: Vec<u32>,
    pub(crate) slots: Vec<u32>,
    /// Position in `slots` of each free row's diagonal slot.
    pub(crate) diag: Vec<u32>,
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
    pub(crate) fn update(&mut self, p: &Arc<BlockPattern>, constrained: &[bool]) {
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
