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
use crate::warm_start::SubspaceWarmStart;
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

/// A velocity constraint on one vertex for one solve (Baraff & Witkin 1998 §5.3; a contact).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DirectionConstraint {
    /// The constrained vertex (block row).
    pub vertex: u32,
    /// `Some(n)`: only `Δv·n` is prescribed (a sliding contact, free in the plane
    /// perpendicular to `n`; `n` need not be unit length). `None`: all of `Δv` is prescribed
    /// (a sticking contact).
    pub normal: Option<DVec3>,
    /// The prescribed `Δv` (for a plane constraint only its part along `n` counts), m/s.
    pub dv: DVec3,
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
    /// The CG start of [`ImplicitSystem::solve_warm_started`].
    warm: SubspaceWarmStart,
    preconditioner: Preconditioner,
    cholesky: Option<CholeskySolver>,
    /// Per row: whether a [`DirectionConstraint`] holds it, its filter `S` (`I − n nᵀ` or 0)
    /// and the prescribed part `z` of `Δv`.
    dir_on: Vec<bool>,
    dir_s: Vec<DMat3>,
    dir_z: Vec<DVec3>,
    /// The constrained rows before the transform (blocks in pattern order, then `b`), for
    /// [`ImplicitSystem::constraint_forces`].
    dir_rows: Vec<u32>,
    dir_row_blocks: Vec<DMat3>,
    dir_row_rhs: Vec<DVec3>,
    scratch: Vec<DVec3>,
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
            warm: SubspaceWarmStart::default(),
            preconditioner: Preconditioner::default(),
            cholesky: None,
            dir_on: Vec::new(),
            dir_s: Vec::new(),
            dir_z: Vec::new(),
            dir_rows: Vec::new(),
            dir_row_blocks: Vec::new(),
            dir_row_rhs: Vec::new(),
            scratch: Vec::new(),
        }
    }

    /// Holds the rows of `constraints` to their prescribed velocities in the next solve, by
    /// transforming the assembled system: with `S_i` the row's filter (`I − n nᵀ` for a plane
    /// constraint, `0` for a fixed one, identity for free rows) and `z` the prescribed parts,
    /// `Δv = S·u + z` where `(S·A·S + α(I − S))·u = S·(b − A·z)`. The matrix stays symmetric
    /// positive definite on the same pattern (so a Cholesky symbolic factorisation is
    /// reused). Call [`ImplicitSystem::finish_direction_constraints`] on the solution.
    /// Rows that [`ImplicitSystem::solve`] treats as fully constrained must not be listed;
    /// out-of-range rows, zero normals and non-finite values are ignored; a later constraint
    /// on the same row replaces an earlier one.
    pub fn apply_direction_constraints(&mut self, constraints: &[DirectionConstraint]) {
        let n = self.rhs.len();
        self.dir_on.clear();
        self.dir_on.resize(n, false);
        self.dir_s.clear();
        self.dir_s.resize(n, DMat3::IDENTITY);
        self.dir_z.clear();
        self.dir_z.resize(n, DVec3::ZERO);
        self.dir_rows.clear();
        self.dir_row_blocks.clear();
        self.dir_row_rhs.clear();
        for c in constraints {
            let i = c.vertex as usize;
            if i >= n || !c.dv.is_finite() {
                continue;
            }
            let (filter, z) = match c.normal {
                Some(nrm) => {
                    let Some(nrm) = nrm.try_normalize() else {
                        continue;
                    };
                    (DMat3::IDENTITY - outer(nrm), nrm * nrm.dot(c.dv))
                }
                None => (DMat3::ZERO, c.dv),
            };
            self.dir_on[i] = true;
            self.dir_s[i] = filter;
            self.dir_z[i] = z;
        }
        let pattern = self.matrix.pattern.clone();
        for i in 0..n {
            if self.dir_on[i] {
                let (lo, hi) = pattern.row_range(i);
                self.dir_rows.push(i as u32);
                self.dir_row_blocks
                    .extend_from_slice(&self.matrix.blocks[lo..hi]);
                self.dir_row_rhs.push(self.rhs[i]);
            }
        }
        if self.dir_rows.is_empty() {
            return;
        }
        // b ← b − A·z
        self.scratch.resize(n, DVec3::ZERO);
        self.matrix.mul_vec(&self.dir_z, &mut self.scratch);
        for (b, az) in self.rhs.iter_mut().zip(&self.scratch) {
            *b -= *az;
        }
        for i in 0..n {
            let (lo, hi) = pattern.row_range(i);
            let on_i = self.dir_on[i];
            for slot in lo..hi {
                let j = pattern.col(slot) as usize;
                if !on_i && !self.dir_on[j] {
                    continue;
                }
                let mut m = self.matrix.blocks[slot];
                if on_i {
                    m = self.dir_s[i] * m;
                }
                if self.dir_on[j] {
                    m *= self.dir_s[j];
                }
                self.matrix.blocks[slot] = m;
            }
            if on_i {
                let d = pattern.diag_slot(i);
                // The removed directions get the row's mass scale, for conditioning.
                let scale = self.dir_row_scale(i);
                self.matrix.blocks[d] += scale * (DMat3::IDENTITY - self.dir_s[i]);
                self.rhs[i] = self.dir_s[i] * self.rhs[i];
            }
        }
    }

    /// Trace/3 of row `i`'s saved (untransformed) diagonal block, at least the smallest
    /// positive number.
    fn dir_row_scale(&self, i: usize) -> f64 {
        let k = self.dir_rows.partition_point(|&r| (r as usize) < i);
        let pattern = &self.matrix.pattern;
        let mut offset = 0;
        for &r in &self.dir_rows[..k] {
            let (lo, hi) = pattern.row_range(r as usize);
            offset += hi - lo;
        }
        let (lo, _) = pattern.row_range(i);
        let b = self.dir_row_blocks[offset + pattern.diag_slot(i) - lo];
        ((b.x_axis.x + b.y_axis.y + b.z_axis.z) / 3.0).max(f64::MIN_POSITIVE)
    }

    /// Completes a solve after [`ImplicitSystem::apply_direction_constraints`]:
    /// `Δv_i = S_i·u_i + z_i` on the constrained rows (exact even when the solver stopped at
    /// a tolerance).
    pub fn finish_direction_constraints(&self, dv: &mut [DVec3]) {
        for (i, d) in dv.iter_mut().enumerate() {
            if self.dir_on.get(i).copied().unwrap_or(false) {
                *d = self.dir_s[i] * *d + self.dir_z[i];
            }
        }
    }

    /// The force each constraint of the last [`ImplicitSystem::apply_direction_constraints`]
    /// exerted on its vertex over the step, N: `(A·Δv − b)_i / h` with the untransformed row,
    /// for the finished solution `dv`. Appended to `out` as `(vertex, force)` in row order.
    pub fn constraint_forces(&self, dv: &[DVec3], out: &mut Vec<(u32, DVec3)>) {
        let pattern = &self.matrix.pattern;
        let mut offset = 0;
        for (k, &r) in self.dir_rows.iter().enumerate() {
            let (lo, hi) = pattern.row_range(r as usize);
            let mut acc = -self.dir_row_rhs[k];
            for slot in lo..hi {
                acc += self.dir_row_blocks[offset + slot - lo] * dv[pattern.col(slot) as usize];
            }
            offset += hi - lo;
            let h = if self.h > 0.0 { self.h } else { 1.0 };
            out.push((r, acc / h));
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

    /// The preconditioner of [`LinearSolver::Cg`].
    #[must_use]
    pub fn preconditioner(&self) -> Preconditioner {
        self.preconditioner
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

    /// [`ImplicitSystem::solve`] for one step of a sequence: with [`LinearSolver::Cg`], CG
    /// starts from the Galerkin projection onto the last two solutions
    /// (a Galerkin warm start, whose product `A·dv` also spares CG its first one) instead of
    /// `dv`'s free rows, and the solution is recorded for the next call. With Cholesky it is
    /// [`ImplicitSystem::solve`].
    pub fn solve_warm_started(
        &mut self,
        solver: &LinearSolver,
        constrained: &[bool],
        dv: &mut [DVec3],
    ) -> Result<SolveInfo, SolveError> {
        let n = self.rhs.len();
        if matches!(solver, LinearSolver::Cg(_)) && constrained.len() == n && dv.len() == n {
            let (m, b, w) = (&self.matrix, &self.rhs, &mut self.warm);
            self.cg
                .set_initial_product(|q| w.apply_with_product(m, b, constrained, dv, Some(q)) > 0);
        }
        let info = self.solve(solver, constrained, dv);
        match &info {
            Ok(_) => self.warm.record(dv, constrained),
            Err(_) => self.warm.clear(),
        }
        info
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

fn outer(n: DVec3) -> DMat3 {
    DMat3::from_cols(n * n.x, n * n.y, n * n.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every CG preconditioner path.
    const PRECONDITIONERS: [Preconditioner; 3] = [
        Preconditioner::BlockJacobi,
        Preconditioner::BlockSsor(1.4),
        Preconditioner::BlockSsorBisected(1.4),
    ];

    /// The warm-start tests' system: a 2,500-row SPD strip (large enough for the parallel
    /// paths) with every 19th row constrained, on preconditioner `pre`.
    fn strip_system(pre: Preconditioner) -> (ImplicitSystem, Vec<bool>) {
        let n = 2500;
        let a = crate::solve::tests::spd_with(n, 30);
        let mut sys = ImplicitSystem::new(a.pattern.clone());
        sys.matrix = a;
        sys.set_preconditioner(pre);
        (sys, (0..n).map(|i| i % 19 == 0).collect())
    }

    /// `‖b − A·x‖ / ‖b‖` over the free rows.
    fn free_relative_residual(sys: &ImplicitSystem, x: &[DVec3], c: &[bool]) -> f64 {
        let mut y = vec![DVec3::ZERO; x.len()];
        sys.matrix.mul_vec(x, &mut y);
        let (mut r2, mut b2) = (0.0, 0.0);
        for i in (0..x.len()).filter(|&i| !c[i]) {
            r2 += (sys.rhs[i] - y[i]).length_squared();
            b2 += sys.rhs[i].length_squared();
        }
        (r2 / b2).sqrt()
    }

    /// A product handed over for a solve that returns early (zero right-hand side) is not
    /// left for the next solve: a plain solve from another start afterwards still converges
    /// to the true solution, on every preconditioner path.
    #[test]
    fn a_handed_over_product_never_goes_stale() {
        let settings = LinearSolver::Cg(CgSettings {
            tolerance: 1e-10,
            max_iterations: 3000,
            absolute_tolerance: 0.0,
        });
        for pre in PRECONDITIONERS {
            let (mut sys, c) = strip_system(pre);
            let n = c.len();
            let b: Vec<DVec3> = (0..n)
                .map(|i| DVec3::new((i % 7) as f64, 1.0, -0.5))
                .collect();
            let mut dv = vec![DVec3::ZERO; n];
            for _ in 0..2 {
                sys.rhs = b.clone();
                sys.solve_warm_started(&settings, &c, &mut dv)
                    .expect("warm");
            }
            sys.rhs = vec![DVec3::ZERO; n];
            let mut zero = vec![DVec3::ZERO; n];
            sys.solve_warm_started(&settings, &c, &mut zero)
                .expect("zero rhs");
            sys.rhs = b;
            let mut x = vec![DVec3::splat(0.3); n];
            sys.solve(&settings, &c, &mut x).expect("plain");
            let r = free_relative_residual(&sys, &x, &c);
            assert!(r <= 1e-6, "{pre:?}: {r}");
        }
    }

    /// `solve_warm_started` over a sequence whose solutions alternate in sign (a period-two
    /// wobble) on a drift solves every system to the tolerance, for each preconditioner (so each path
    /// takes over the warm start's product `A·dv`), and needs fewer iterations than
    /// starting from the last solution.
    #[test]
    fn warm_started_solves_follow_an_alternating_sequence() {
        let settings = LinearSolver::Cg(CgSettings {
            tolerance: 1e-8,
            max_iterations: 2000,
            absolute_tolerance: 0.0,
        });
        for pre in PRECONDITIONERS {
            let (mut sys, c) = strip_system(pre);
            let n = c.len();
            let base: Vec<DVec3> = (0..n)
                .map(|i| DVec3::new((i % 7) as f64 - 3.0, 1.0, ((i * 5) % 11) as f64 * 0.1))
                .collect();
            let other: Vec<DVec3> = (0..n)
                .map(|i| DVec3::new(0.5, ((i * 3) % 13) as f64 * 0.2 - 1.0, (i % 4) as f64))
                .collect();
            let (mut warm_it, mut last_it) = (0, 0);
            let mut dv_warm = vec![DVec3::ZERO; n];
            let mut dv_last = vec![DVec3::ZERO; n];
            for step in 0..8 {
                // solutions sign·x₁ + 0.3·step·x₂: two directions, both in every later span
                let sign = if step % 2 == 0 { 1.0 } else { -1.0 };
                let drift = 0.3 * step as f64;
                sys.rhs = (0..n).map(|i| sign * base[i] + drift * other[i]).collect();
                let w = sys
                    .solve_warm_started(&settings, &c, &mut dv_warm)
                    .expect("warm");
                let l = sys.solve(&settings, &c, &mut dv_last).expect("last");
                if step >= 2 {
                    warm_it += w.iterations;
                    last_it += l.iterations;
                }
                let r = free_relative_residual(&sys, &dv_warm, &c);
                assert!(r <= 1e-5, "{pre:?} step {step}: residual {r}");
            }
            assert!(
                2 * warm_it < last_it,
                "{pre:?}: {warm_it} warm vs {last_it} from the last solution"
            );
        }
    }

    /// A fully fixed row: the free row solves `A₁₁·Δv₁ = b₁ − A₁₀·z`, the fixed one gets `z`,
    /// and the constraint force is the fixed row's residual over `h`.
    #[test]
    fn fixed_constraint_eliminates_the_row_and_reports_its_force() {
        let p = Arc::new(BlockPattern::symmetric(2, [(0, 1)]));
        let mut sys = ImplicitSystem::new(p.clone());
        let h = 0.02;
        let k = DMat3::from_cols_array(&[-60.0, 5.0, 0.0, 5.0, -45.0, 1.0, 0.0, 1.0, -50.0]);
        let z = DVec3::new(0.3, -0.2, 0.1);
        let assemble = |sys: &mut ImplicitSystem| {
            sys.begin(h, &[0.2, 0.4]);
            sys.add_force(0, DVec3::new(0.5, 1.0, -1.0));
            sys.add_force(1, DVec3::new(-2.0, 0.3, 0.7));
            let (s00, s11) = (p.diag_slot(0), p.diag_slot(1));
            let (s01, s10) = (p.slot(0, 1).expect("slot"), p.slot(1, 0).expect("slot"));
            sys.add_dfdx(0, s00, k, DVec3::ZERO);
            sys.add_dfdx(0, s01, -k, DVec3::ZERO);
            sys.add_dfdx(1, s10, -k, DVec3::ZERO);
            sys.add_dfdx(1, s11, k, DVec3::ZERO);
        };
        assemble(&mut sys);
        let (a11, a10, a00, a01) = (
            sys.matrix.blocks[p.diag_slot(1)],
            sys.matrix.blocks[p.slot(1, 0).expect("slot")],
            sys.matrix.blocks[p.diag_slot(0)],
            sys.matrix.blocks[p.slot(0, 1).expect("slot")],
        );
        let (b0, b1) = (sys.rhs[0], sys.rhs[1]);
        let want1 = a11.inverse() * (b1 - a10 * z);
        let want_force = (a00 * z + a01 * want1 - b0) / h;
        sys.apply_direction_constraints(&[DirectionConstraint {
            vertex: 0,
            normal: None,
            dv: z,
        }]);
        let mut dv = [DVec3::ZERO; 2];
        sys.solve(&LinearSolver::Cholesky, &[false, false], &mut dv)
            .expect("solve");
        sys.finish_direction_constraints(&mut dv);
        assert!((dv[0] - z).length() < 1e-14);
        assert!((dv[1] - want1).length() < 1e-12, "{:?} vs {want1:?}", dv[1]);
        let mut f = Vec::new();
        sys.constraint_forces(&dv, &mut f);
        assert!((f[0].1 - want_force).length() < 1e-9 * want_force.length());
    }

    /// Two particles joined by a stiff spring, one constrained along x: the transformed system
    /// gives the minimiser of the step's quadratic energy over the constrained set (checked
    /// against a dense solve with the constraint eliminated), with both solvers.
    #[test]
    fn direction_constraint_matches_eliminated_solve() {
        let p = Arc::new(BlockPattern::symmetric(2, [(0, 1)]));
        let mut sys = ImplicitSystem::new(p.clone());
        let h = 0.05;
        let masses = [0.3, 0.5];
        let k = DMat3::from_cols_array(&[-40.0, 3.0, 1.0, 3.0, -25.0, 2.0, 1.0, 2.0, -30.0]);
        let v = [DVec3::new(0.2, -0.1, 0.3), DVec3::new(-0.4, 0.2, 0.1)];
        let f = [DVec3::new(1.0, -2.0, 0.5), DVec3::new(-1.0, 2.0, -0.5)];
        let nrm = DVec3::new(1.0, 2.0, -2.0).normalize();
        let dvn = 0.07;
        let assemble = |sys: &mut ImplicitSystem| {
            sys.begin(h, &masses);
            for i in 0..2 {
                sys.add_force(i, f[i]);
            }
            // K on the (0,0), (1,1) blocks and −K off-diagonal: a linear spring.
            let s00 = p.diag_slot(0);
            let s11 = p.diag_slot(1);
            let s01 = p.slot(0, 1).expect("slot");
            let s10 = p.slot(1, 0).expect("slot");
            sys.add_dfdx(0, s00, k, v[0]);
            sys.add_dfdx(0, s01, -k, v[1]);
            sys.add_dfdx(1, s10, -k, v[0]);
            sys.add_dfdx(1, s11, k, v[1]);
        };
        // Reference: minimise ½ΔvᵀAΔv − bᵀΔv over Δv_0 = t1·e1 + t2·e2 + dvn·n (6 → 5
        // unknowns), by dense normal equations.
        assemble(&mut sys);
        let a = sys.matrix.to_dense();
        let b: Vec<f64> = sys.rhs.iter().flat_map(|r| r.to_array()).collect();
        let e1 = nrm.any_orthonormal_vector();
        let e2 = nrm.cross(e1);
        // Basis matrix B (6×5) and offset z (6).
        let mut basis = vec![[0.0; 5]; 6];
        for r in 0..3 {
            basis[r][0] = e1[r];
            basis[r][1] = e2[r];
            basis[3 + r][2 + r] = 1.0;
        }
        let z: Vec<f64> = (0..6)
            .map(|r| if r < 3 { dvn * nrm[r] } else { 0.0 })
            .collect();
        let mut bab = [[0.0; 5]; 5];
        let mut rhs = [0.0; 5];
        for p_ in 0..5 {
            for q in 0..5 {
                for r in 0..6 {
                    for c in 0..6 {
                        bab[p_][q] += basis[r][p_] * a[r][c] * basis[c][q];
                    }
                }
            }
            for r in 0..6 {
                let az: f64 = (0..6).map(|c| a[r][c] * z[c]).sum();
                rhs[p_] += basis[r][p_] * (b[r] - az);
            }
        }
        // Gaussian elimination (SPD, tiny).
        for col in 0..5 {
            for row in col + 1..5 {
                let m = bab[row][col] / bab[col][col];
                for c in col..5 {
                    bab[row][c] -= m * bab[col][c];
                }
                rhs[row] -= m * rhs[col];
            }
        }
        let mut y = [0.0; 5];
        for row in (0..5).rev() {
            let s: f64 = (row + 1..5).map(|c| bab[row][c] * y[c]).sum();
            y[row] = (rhs[row] - s) / bab[row][row];
        }
        let want: Vec<f64> = (0..6)
            .map(|r| z[r] + (0..5).map(|c| basis[r][c] * y[c]).sum::<f64>())
            .collect();
        for solver in [
            LinearSolver::Cholesky,
            LinearSolver::Cg(CgSettings {
                tolerance: 1e-12,
                max_iterations: 100,
                absolute_tolerance: 0.0,
            }),
        ] {
            assemble(&mut sys);
            sys.apply_direction_constraints(&[DirectionConstraint {
                vertex: 0,
                normal: Some(nrm * 3.0),
                dv: nrm * dvn + nrm.any_orthonormal_vector() * 5.0,
            }]);
            let mut dv = [DVec3::ZERO; 2];
            sys.solve(&solver, &[false, false], &mut dv).expect("solve");
            sys.finish_direction_constraints(&mut dv);
            // The constraint force is along the normal only, and balances the row.
            let mut f = Vec::new();
            sys.constraint_forces(&dv, &mut f);
            assert_eq!(f.len(), 1);
            assert_eq!(f[0].0, 0);
            assert!(
                f[0].1.reject_from(nrm).length() < 1e-7 * f[0].1.length().max(1.0),
                "{solver:?}: tangential constraint force {:?}",
                f[0].1
            );
            assert!(
                (dv[0].dot(nrm) - dvn).abs() < 1e-14,
                "{solver:?}: constraint"
            );
            let got: Vec<f64> = dv.iter().flat_map(|d| d.to_array()).collect();
            for r in 0..6 {
                assert!(
                    (got[r] - want[r]).abs() < 1e-9,
                    "{solver:?}: row {r}: {} vs {}",
                    got[r],
                    want[r]
                );
            }
        }
        // No constraints: the transform is the identity.
        assemble(&mut sys);
        let before = sys.matrix.blocks.clone();
        sys.apply_direction_constraints(&[]);
        assert_eq!(sys.matrix.blocks, before);
    }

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
