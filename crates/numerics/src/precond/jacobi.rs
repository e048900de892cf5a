//! Block Jacobi: the inverse 3×3 diagonal blocks.

use super::block_inverse;
use crate::solve::pcg::for_rows;
use crate::sparse::BlockMatrix;
use glam::{DMat3, DVec3};

/// Inverts every diagonal block into `pinv`.
pub(crate) fn jacobi_setup(a: &BlockMatrix, pinv: &mut [DMat3]) {
    let p = &*a.pattern;
    for (i, pi) in pinv.iter_mut().enumerate() {
        *pi = block_inverse(a.blocks[p.diag_slot(i)]);
    }
}

/// `z = P⁻¹ r` on free rows (`z = 0` on constrained rows).
pub(crate) fn jacobi_apply(constrained: &[bool], pinv: &[DMat3], r: &[DVec3], z: &mut [DVec3]) {
    for_rows(z, |i, zi| {
        *zi = if constrained[i] {
            DVec3::ZERO
        } else {
            pinv[i] * r[i]
        };
    });
}
