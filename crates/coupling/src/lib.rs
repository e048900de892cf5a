//! # coupling: where snug's cloth and skin engines meet (paper §5)
//!
//! What it is: the only crate that sees both `cloth-sim` and `skin-sim`. It owns
//! * [`dph`] — the Distance Prism Hierarchy over the skin surface (closest triangle and signed
//!   distance for points within a band around the skin);
//! * [`exchange`] — the Bridson-style impulse exchange: inelastic normal impulse through a
//!   virtual particle, Coulomb friction, position correction, subdivided cloth triangles;
//! * [`reaction`] — the quasi-static contact reaction that carries a garment's squeeze to the
//!   skin;
//! * [`stepper`] — [`CoupledStepper`]: the cloth engine and the skin engine each on their own
//!   thread, driven over crossbeam channels, synchronised only at collision.
//!
//! What it is not: a general collision library (it answers point-vs-skin queries only), a
//! self-collision handler for cloth, or either engine: it drives `SkinBody` and `Cloth` through
//! their public APIs.
//!
//! The signed distance of a point 2 mm below one face of a closed tetrahedron:
//!
//! ```
//! use coupling::{Dph, PrismBand};
//! use glam::DVec3;
//!
//! let x = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
//! let triangles = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]; // counter-clockwise from outside
//! let dph = Dph::build(&x, &triangles, PrismBand::new(0.005, 0.005)?)?;
//! let hit = dph.query(DVec3::new(0.25, 0.25, -0.002)).ok_or("outside the band")?;
//! assert_eq!(hit.triangle, 0);
//! assert!((hit.signed_distance - 0.002).abs() < 1e-12);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod dph;
pub mod exchange;
pub mod extremes;
pub mod reaction;
pub mod stepper;

pub use dph::{Dph, PrismBand, SurfaceHit};
pub use exchange::{ContactParams, ExchangeScratch, ExchangeStats};
pub use extremes::{Extreme, StateExtremes};
pub use stepper::{CoupledStepStats, CoupledStepper, CouplingError};
