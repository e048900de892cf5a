//! Linear solvers for the implicit-Euler system: filtered PCG (block-Jacobi or block-SSOR
//! preconditioner) and sparse Cholesky.
//!
//! Both solve `A·Δv = b` where some block rows are *constrained*: their `Δv` is prescribed
//! (zero for a pinned vertex, `v_target − v` for a kinematic one) and taken from the input
//! `dv` slice. PCG does this with Baraff–Witkin's filter (1998, §5.3); Cholesky eliminates the
//! constrained rows and factors the free block (symbolic analysis once, numeric every step).

mod cholesky;
pub(crate) mod pcg;

pub use cholesky::{
    CholeskyOptions, CholeskyOrdering, CholeskyPrecision, CholeskySolver, MIXED_MAX_ITERATIONS,
    MIXED_TOLERANCE,
};
pub use pcg::{CgWorkspace, solve_pcg, solve_pcg_with};

use crate::sparse::BlockMatrix;
use glam::DVec3;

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
    /// Iterative-refinement rounds after the first solve (0: no solver here refines).
    pub refinements: usize,
}

/// The system one CG solve works on: `A·Δv = b` with the `constrained` rows prescribed,
/// solved to `settings`.
#[derive(Clone, Copy)]
pub(crate) struct CgSystem<'a> {
    pub(crate) a: &'a BlockMatrix,
    pub(crate) b: &'a [DVec3],
    pub(crate) constrained: &'a [bool],
    pub(crate) settings: &'a CgSettings,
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
    /// 10 % of [`Preconditioner::BlockSsor`]'s iterations (`src/precond/ssor_bisected.rs`). Needs a
    /// symmetric matrix; bit-identical whatever the thread count.
    BlockSsorBisected(f64),
}

#[cfg(test)]
pub(crate) mod tests;
