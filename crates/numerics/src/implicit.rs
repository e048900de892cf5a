//! Assembly of one implicit-Euler step (Baraff & Witkin 1998, eq. 6):
//!
//! ```text
//! (M − h·∂f/∂v − h²·∂f/∂x) · Δv = h · (f₀ + h · ∂f/∂x · v₀),   v₁ = v₀ + Δv,   x₁ = x₀ + h·v₁
//! ```
//!
//! Forces add their value with [`ImplicitSystem::add_force`], their position Jacobian block
//! `K_ij = ∂f_i/∂x_j` with [`ImplicitSystem::add_dfdx`] (which also adds `h²·K_ij·v_j` to the
//! right-hand side) and their velocity Jacobian with [`ImplicitSystem::add_dfdv`]. Keeping the
//! matrix symmetric positive definite is the caller's job: pass negative semi-definite `K`
//! and `D` (e.g. clamp a spring's transverse term under compression).

use crate::solve::{
    CgSettings, CgWorkspace, CholeskySolver, Preconditioner, SolveError, SolveInfo, solve_pcg_with,
};
use crate::sparse::{BlockMatrix, BlockPattern};
use glam::{DMat3, DVec3};
use std::sync::Arc;

/// Which linear solver a step uses.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum LinearSolver {
    /// Preconditioned CG with the given settings (preconditioner:
    /// [`ImplicitSystem::set_preconditioner`], default block Jacobi).
    Cg(CgSettings),
    /// faer sparse Cholesky (symbolic once, numeric every step).
    #[default]
    Cholesky,
}

/// The implicit-Euler linear system of one step, on a pattern built once.
#[derive(Debug)]
pub struct ImplicitSystem {
    /// `A = M − h·D − h²·K`.
    pub matrix: BlockMatrix,
    /// `b = h·(f + h·K·v)`.
    pub rhs: Vec<DVec3>,
    h: f64,
    cg: CgWorkspace,
    preconditioner: Preconditioner,
    cholesky: Option<CholeskySolver>,
}

impl ImplicitSystem {
    /// A system on `pattern`.
    #[must_use]
    pub fn new(pattern: Arc<BlockPattern>) -> Self {
        let n = pattern.n();
        Self {
            matrix: BlockMatrix::zeros(pattern),
            rhs: vec![DVec3::ZERO; n],
            h: 0.0,
            cg: CgWorkspace::default(),
            preconditioner: Preconditioner::default(),
            cholesky: None,
        }
    }

    /// The block pattern.
    #[must_use]
    pub fn pattern(&self) -> &Arc<BlockPattern> {
        &self.matrix.pattern
    }

    /// Starts a step of size `h`: `A = M` (lumped), `b = 0`.
    ///
    /// # Panics
    /// If `masses` does not have one entry per block row.
    #[track_caller]
    pub fn begin(&mut self, h: f64, masses: &[f64]) {
        assert_eq!(masses.len(), self.rhs.len(), "one mass per vertex");
        self.h = h;
        self.matrix.clear();
        self.rhs.fill(DVec3::ZERO);
        for (i, &m) in masses.iter().enumerate() {
            let s = self.matrix.pattern.diag_slot(i);
            self.matrix.blocks[s] = DMat3::from_diagonal(DVec3::splat(m));
        }
    }

    /// Sets the step size for a system whose matrix and right-hand side the caller fills
    /// directly (instead of through [`ImplicitSystem::begin`] and the `add_*` methods).
    pub fn set_step_size(&mut self, h: f64) {
        self.h = h;
    }

    /// Chooses the preconditioner of [`LinearSolver::Cg`] (default block Jacobi).
    pub fn set_preconditioner(&mut self, preconditioner: Preconditioner) {
        self.preconditioner = preconditioner;
    }

    /// The step size of the current step.
    #[must_use]
    pub fn h(&self) -> f64 {
        self.h
    }

    /// Adds force `f` on vertex `i`.
    #[inline]
    pub fn add_force(&mut self, i: usize, f: DVec3) {
        self.rhs[i] += self.h * f;
    }

    /// Adds `K = ∂f_i/∂x_j` at `slot` (which must be the `(i, j)` slot) given `v_j`.
    #[inline]
    pub fn add_dfdx(&mut self, i: usize, slot: usize, k: DMat3, v_j: DVec3) {
        let h2 = self.h * self.h;
        self.matrix.blocks[slot] -= h2 * k;
        self.rhs[i] += h2 * (k * v_j);
    }

    /// Adds `D = ∂f_i/∂v_j` at `slot`.
    #[inline]
    pub fn add_dfdv(&mut self, slot: usize, d: DMat3) {
        self.matrix.blocks[slot] -= self.h * d;
    }

    /// Solves for `Δv`. `dv` holds the prescribed `Δv` of constrained rows on entry.
    pub fn solve(
        &mut self,
        solver: &LinearSolver,
        constrained: &[bool],
        dv: &mut [DVec3],
    ) -> Result<SolveInfo, SolveError> {
        match solver {
            LinearSolver::Cg(s) => solve_pcg_with(
                &self.matrix,
                &self.rhs,
                constrained,
                dv,
                s,
                self.preconditioner,
                &mut self.cg,
            ),
            LinearSolver::Cholesky => {
                let fresh = match &self.cholesky {
                    Some(c) => !c.matches(&self.matrix.pattern, constrained),
                    None => true,
                };
                if fresh {
                    self.cholesky = Some(CholeskySolver::new(
                        self.matrix.pattern.clone(),
                        constrained,
                    )?);
                }
                match self.cholesky.as_mut() {
                    Some(c) => c.solve(&self.matrix, &self.rhs, dv),
                    None => Err(SolveError::NonFinite),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One particle on a spring to the origin (1D along x): implicit Euler is
    /// v₁ = (v₀ − h·k/m·x₀) / (1 + h²·k/m).
    #[test]
    fn single_spring_matches_closed_form() {
        let p = Arc::new(BlockPattern::symmetric(1, []));
        let mut sys = ImplicitSystem::new(p);
        let (m, k, h) = (2.0, 50.0, 0.1);
        let x0 = DVec3::new(0.3, 0.0, 0.0);
        let v0 = DVec3::new(-0.1, 0.0, 0.0);
        sys.begin(h, &[m]);
        sys.add_force(0, -k * x0);
        sys.add_dfdx(0, 0, DMat3::from_diagonal(DVec3::splat(-k)), v0);
        for solver in [
            LinearSolver::Cholesky,
            LinearSolver::Cg(CgSettings::default()),
        ] {
            let mut dv = [DVec3::ZERO];
            sys.solve(&solver, &[false], &mut dv).expect("solve");
            let v1 = v0 + dv[0];
            let expect = (v0.x - h * k / m * x0.x) / (1.0 + h * h * k / m);
            assert!(
                (v1.x - expect).abs() < 1e-9,
                "{solver:?}: {} vs {expect}",
                v1.x
            );
        }
    }
}
