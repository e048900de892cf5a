//! # coupling: where snug's cloth and skin engines meet (paper §5)
//!
//! What it is: the only crate that sees both `cloth-sim` and `skin-sim`. It owns
//! * [`dph`] — the Distance Prism Hierarchy over the skin surface (closest triangle and signed
//!   distance for points within a band around the skin);
//! * [`exchange`] — the Bridson-style impulse exchange: inelastic normal impulse through a
//!   virtual particle, Coulomb friction, position correction, subdivided cloth triangles;
//! * [`stepper`] — [`CoupledStepper`]: the cloth engine and the skin engine each on their own
//!   thread, driven over crossbeam channels, synchronised only at collision.
//!
//! What it is not: a general collision library (it answers point-vs-skin queries only) or a
//! self-collision handler for cloth.

pub mod dph;
pub mod exchange;
pub mod stepper;

pub use dph::{Dph, PrismBand, SurfaceHit};
pub use exchange::{ContactParams, ExchangeScratch, ExchangeStats};
pub use stepper::{CoupledStepStats, CoupledStepper, CouplingError};
