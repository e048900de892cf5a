//! `snug`: the coupled scene runner library.
//!
//! It reads a scene (the RON format of `docs/scene-format.md`: a soft-tissue body, a garment,
//! contact parameters, steps and camera), builds the tissue body ([`body`]) and the garment
//! sized and put on around it ([`garment`], [`fit`]), steps both engines coupled through the
//! `coupling` crate's DPH and impulse exchange ([`simulate`]), and returns what the run measured
//! as a typed [`Report`] ([`report`]); given an output directory it also writes `report.json`,
//! OBJ frames, `tissue.vtu`, PNG maps and `animation.glb` ([`outputs`]), and the fit-report
//! page `index.html` ([`page`]; two runs side by side: [`compare`]). The `snug` binary is a
//! thin command line over this library, and [`table1`] is its Table 1 analogue. Every input
//! file is read through [`input`] (a size limit per kind of file) and every output is written
//! through [`output_dir`] (safe folder names, atomic writes, no symlink followed); a scene's
//! memory is estimated before it is built ([`memory`]) and every step's state is checked for a
//! blow-up ([`guard`]); the limits are listed in `docs/limits.md`.
//!
//! It is not an engine: the tissue model lives in `skin-sim`, the cloth in `cloth-sim`, their
//! contact in `coupling`; embed those crates directly to simulate without scenes.
//!
//! # Example
//!
//! Two coupled steps of the shipped bracelet scene, written into a temporary directory:
//!
//! ```
//! use std::path::Path;
//! use std::sync::Arc;
//! use std::sync::atomic::AtomicBool;
//!
//! # fn main() -> anyhow::Result<()> {
//! let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/bracelet.ron");
//! let scene = snug::Scene::load(&path)?;
//! let out = std::env::temp_dir().join(format!("snug-doc-{}", std::process::id()));
//! let opts = snug::RunOptions {
//!     steps: Some(2),
//!     quiet: true,
//!     no_pictures: true, // report.json, tissue.vtu and the frames only
//!     ..Default::default()
//! };
//! let report = snug::run(&scene, Some(&out), &opts, Arc::new(AtomicBool::new(false)))?;
//! assert_eq!(report.steps, 2);
//! assert!(report.volume.total_change_rel.abs() < 0.01);
//! assert!(out.join("report.json").exists());
//! std::fs::remove_dir_all(&out)?;
//! # Ok(())
//! # }
//! ```

pub mod anchors;
pub mod bare;
pub mod body;
pub mod compare;
pub mod fit;
pub mod garment;
pub mod guard;
pub mod input;
pub mod landmarks;
pub mod memory;
pub mod motion;
pub mod output_dir;
pub mod outputs;
pub mod page;
pub mod report;
pub mod scene;
pub mod section;
pub mod shell;
pub mod simulate;
pub mod skin_garment;
pub mod slice;
pub mod slip;
pub mod stats;
pub mod table1;

pub use report::Report;
pub use scene::Scene;
pub use simulate::{RunOptions, run};

/// The README's Rust examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
