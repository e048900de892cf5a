//! # snug-numerics: the numerics both of snug's engines share
//!
//! What it is: the small set of pieces both `skin-sim` and `cloth-sim` need and neither should
//! copy — [`mesh`] (triangle surfaces and a strict OBJ reader), [`sparse`] (symmetric 3×3
//! block-sparse matrices whose pattern is built once), [`solve`] (block-Jacobi or block-SSOR
//! preconditioned, constraint-filtered CG after Baraff–Witkin 1998, and a faer sparse
//! Cholesky in `f64` or mixed precision), [`ordering`] (minimum-degree and nested-dissection
//! orderings, level-set bisection and the pieces of a geometric cut) and [`implicit`]
//! (assembly of the implicit-Euler system `(M − h·D − h²·K)·Δv = h·(f + h·K·v)`,
//! Baraff–Witkin's eq. 6).
//!
//! What it is not: a general linear-algebra library or a physics engine. It knows nothing of
//! tissue or cloth; the engines assemble their forces into an [`implicit::ImplicitSystem`].
//!
//! One implicit step of a particle (vertex 1) hanging from a fixed one (vertex 0) on a spring
//! of stiffness `k`, stretched by 1 cm along x:
//!
//! ```
//! use snug_numerics::implicit::{ImplicitSystem, LinearSolver};
//! use snug_numerics::sparse::BlockPattern;
//! use snug_numerics::{DMat3, DVec3};
//! use std::sync::Arc;
//!
//! let pattern = Arc::new(BlockPattern::symmetric(2, [(0, 1)]));
//! let (h, m, k, stretch) = (0.01, 1.0, 100.0, 0.01);
//! let mut sys = ImplicitSystem::new(pattern.clone());
//! sys.begin(h, &[m, m]);
//! let kxx = DMat3::from_diagonal(DVec3::new(k, 0.0, 0.0));
//! let off = pattern.slot(0, 1).ok_or("no slot")?;
//! sys.add_force(1, DVec3::new(-k * stretch, 0.0, 0.0));
//! sys.add_dfdx(1, pattern.diag_slot(1), -kxx, DVec3::ZERO);
//! sys.add_dfdx(1, off, kxx, DVec3::ZERO);
//! let mut dv = vec![DVec3::ZERO; 2];
//! sys.solve(&LinearSolver::Cholesky, &[true, false], &mut dv)?;
//! // (m + h²k)·Δv = h·f
//! let expected = h * (-k * stretch) / (m + h * h * k);
//! assert!((dv[1].x - expected).abs() < 1e-12 && dv[0] == DVec3::ZERO);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod mesh;
pub mod par;

pub use glam::{DMat3, DVec3};
pub mod gather;
pub mod implicit;
pub mod ordering;
mod precond;
pub mod solve;
pub mod sparse;
mod warm_start;
