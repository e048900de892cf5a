//! # cloth-sim: snug's garment engine, usable alone
//!
//! **What it is.** An implicit (Baraff & Witkin 1998) cloth simulator for garment prototyping:
//! triangle meshes whose rest shape comes from 2D sewing-pattern coordinates (or from a 3D OBJ,
//! each triangle flattened into its own plane), with
//!
//! - Baraff–Witkin stretch (warp and weft separately) and shear, in physical units (N/m);
//! - quadratic bending (Bergou et al. 2006: constant Hessian, exactly linear force), N·m;
//! - condition damping per force, gravity, optional linear air drag;
//! - pins and handles (vertices held or moved along a prescribed path) via constrained rows;
//! - seams (zero-length springs between panels), size grading and a fit-in phase;
//! - [`garments`]: procedural rectangle, band, tube/skirt, trousers and bra;
//! - [`Fabric`] presets with sources (`docs/fabrics.md`);
//! - per-triangle strain output for strain maps.
//!
//! **What it is not.** It has no collision handling (neither with bodies nor self-collision):
//! the `coupling` crate resolves cloth–body contact by writing [`Cloth::x`] and [`Cloth::v`]
//! between steps. It models no plasticity, hysteresis or nonlinear (crimp) stress–strain
//! curves: stiffnesses are linearised.
//!
//! ## A step
//! Each [`Cloth::step`] evaluates the triangle kernels in parallel (rayon) into per-element
//! buffers, then gathers them into the shared implicit system in a fixed order (results are
//! bit-identical for any thread count), adds the precomputed linear forces (bending, seams,
//! drag), and solves `(M − h·∂f/∂v − h²·∂f/∂x)·Δv = h·(f + h·∂f/∂x·v)` with
//! sparse Cholesky (default: [`snug_numerics::solve::CholeskySolver`], faer's supernodal factor
//! of each step's matrix in single precision refined by CG to a relative residual of 1e-10 in
//! double, with a double-precision fallback) or
//! [`snug_numerics`]' warm-started block-Jacobi CG (unconverged on stiff fabrics). Indefinite
//! Jacobian parts are clamped (see [`forces`]) so the system is SPD. The matrix keeps the
//! mesh's one-ring stencil: bending's wing–wing couplings are lumped onto the diagonal (a
//! stiffer, still SPD matrix) while the right-hand side keeps the exact bending force
//! (`docs/model.md`, "Integration").
//!
//! ```
//! use cloth_sim::{ClothBuilder, ClothParams, Fabric, garments};
//! let square = garments::rectangle(0.4, 0.4, 0.04, Default::default())?;
//! let mut cloth = ClothBuilder::new(square, Fabric::preset("cotton")?)
//!     .pin_suggested()
//!     .build()?;
//! for _ in 0..10 {
//!     cloth.step(1.0 / 60.0)?;
//! }
//! assert!(cloth.max_strain() < 0.05);
//! # Ok::<(), cloth_sim::ClothError>(())
//! ```

mod cloth;
mod error;
pub mod fabric;
pub mod forces;
pub mod garments;
mod par;
mod params;

pub use cloth::{Cloth, ClothBuilder, ContactHold};
pub use error::ClothError;
pub use fabric::Fabric;
pub use garments::{Garment, Placement};
pub use params::{Attachment, ClothParams, ClothStepStats, Damping, FitIn, Motion};
pub use snug_numerics::implicit::LinearSolver;
pub use snug_numerics::solve::CgSettings;
