//! # skin-sim: layered soft tissue after the coupled cloth/skin paper (§3–4)
//!
//! What it is: a mass-spring-and-volume model of the soft tissue between a rigid skeleton-level
//! surface and the skin. Three surfaces of one topology (morph targets) give three triangle
//! layers and two layers of tets ([`layers`]); edge springs, per-tet volume forces and a
//! whole-object volume force act on them ([`forces`]); an implicit Euler step
//! (Baraff–Witkin) integrates them, and a geometric constraint keeps each tet's volume in a
//! range (all the tets outside it projected jointly, [`joint_projection`], or one after the
//! other as in the paper, [`constraint`]). As an option ([`Elasticity::FiniteElement`]) a
//! corotated linear element per tet takes the edge springs' place and a nodal volume
//! force the per-tet one's ([`fem`]). [`SkinBody`] is the embeddable engine: build,
//! `step(dt)`, read the skin surface, push on it.
//!
//! What it is not: a general finite-element solver (one element, one mesh kind), a collision
//! detector (see the `coupling` crate) or a cloth engine. It does not know cloth exists.
//!
//! ```
//! use skin_sim::{SkinBody, TissueMaterial, layers::{TubeParams, TetLayerBuilder}};
//! let targets = TubeParams { segments_around: 12, segments_along: 6, ..TubeParams::default() }
//!     .targets()?;
//! let mesh = TetLayerBuilder::new(targets).build()?;
//! let mut body = SkinBody::new(mesh, TissueMaterial::default())?;
//! body.step(1.0 / 60.0)?;
//! assert!(body.total_volume() > 0.0);
//! # Ok::<(), skin_sim::SkinError>(())
//! ```

mod assembly;
pub mod body;
mod bulge;
pub mod constraint;
pub mod error;
pub mod fem;
pub mod forces;
pub mod joint_projection;
pub mod layers;
pub mod material;
pub mod orientation;
pub mod partition;
pub mod refine;

pub use body::{DEFAULT_CG, SSOR_OMEGA, SkinBody, SkinSolverParams, SkinStepStats};
pub use error::SkinError;
pub use layers::{LayerProportions, Region, TetLayerBuilder, TissueMesh};
pub use material::{Elasticity, LayerMaterial, TissueMaterial, VolumeProjection, VolumeRange};
