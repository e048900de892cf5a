//! Shared numerics for snug's two engines.
//!
//! What it is: the small set of pieces both `skin-sim` and `cloth-sim` need and neither should
//! copy — [`mesh`] (triangle surfaces and a strict OBJ reader), [`sparse`] (symmetric 3×3
//! block-sparse matrices whose pattern is built once), [`solve`] (block-Jacobi or block-SSOR
//! preconditioned, constraint-filtered CG after Baraff–Witkin 1998, and a faer sparse
//! Cholesky),
//! [`implicit`] (assembly of the implicit-Euler system `(M − h·D − h²·K)·Δv = h·(f + h·K·v)`),
//! and [`gather`] (an element's vertex values without a stack copy).
//!
//! What it is not: a general linear-algebra library or a physics engine. It knows nothing of
//! tissue or cloth.

pub mod mesh;
pub mod section;

pub use glam::{DMat3, DVec3};
pub mod gather;
pub mod implicit;
mod precond;
pub mod solve;
pub mod sparse;
mod warm_start;
