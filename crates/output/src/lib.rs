//! Files people can open from a snug run.
//!
//! `snug-output` turns simulation state into standard files:
//!
//! * [`obj`]: Wavefront OBJ triangle meshes ([`write_obj`]).
//! * [`vtu`]: ParaView `.vtu` tet meshes with point/cell data
//!   ([`VtuWriter`]) and `.pvd` time-series collections ([`write_pvd`]).
//! * [`gltf`]: binary glTF 2.0 (`.glb`) animations of several meshes, encoded
//!   as morph targets with a STEP weights track ([`GlbAnimation`]); opens in
//!   Blender, three.js and Babylon.js.
//! * [`render`]: a small headless software rasteriser ([`RenderScene`],
//!   [`View`]) producing PNG images ([`Image`]) with a colour legend and a
//!   title drawn in a built-in 5×7 bitmap font.
//!
//! What it is **not**: not a general renderer (no perspective, shadows,
//! textures or transparency in the rasteriser), not a file *reader*, and not
//! a complete glTF/VTK implementation; it writes exactly the subset above.
//! Geometry comes in as `f64` [`glam::DVec3`]; files store `f64` (OBJ, VTU)
//! or `f32` (glTF, as the format requires), and rasterisation runs in `f32`.
//!
//! All fallible functions return [`OutputError`]; input problems (length
//! mismatches, out-of-range indices) are errors naming the field, never
//! panics.
//!
//! ```
//! use glam::DVec3;
//!
//! let x = [DVec3::ZERO, DVec3::X, DVec3::Y];
//! let mut obj = Vec::new();
//! snug_output::write_obj_to(&mut obj, &x, &[[0, 1, 2]], None)?;
//! assert!(String::from_utf8(obj)?.contains("f 1 2 3"));
//! // an index past the vertex list is an error, not a panic
//! assert!(snug_output::write_obj_to(Vec::new(), &x, &[[0, 1, 3]], None).is_err());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod colour;
pub mod error;
pub mod font;
pub mod gltf;
pub mod image;
pub mod mesh;
pub mod obj;
pub mod render;
pub mod vtu;

pub use colour::{ColourMap, symmetric_range, value_range};
pub use error::OutputError;
pub use gltf::{GlbAnimation, GlbMesh};
pub use image::{Image, Legend};
pub use mesh::{bounds, vertex_normals};
pub use obj::{write_obj, write_obj_to};
pub use render::{Colouring, MeshLayer, RenderScene, Shading, View};
pub use vtu::{VtuWriter, write_pvd};
