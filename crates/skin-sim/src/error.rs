//! Errors of the tissue engine.

use std::path::PathBuf;

/// Everything that can go wrong building or stepping a [`crate::SkinBody`].
#[derive(Debug, thiserror::Error)]
pub enum SkinError {
    /// A mesh file could not be read.
    #[error(transparent)]
    Mesh(#[from] snug_numerics::mesh::MeshError),
    /// The three morph targets do not share one topology.
    #[error(
        "morph target {path} does not match target 1: {detail}; all three targets must be morph targets of one mesh (same vertex order and triangles)"
    )]
    TopologyMismatch {
        /// The offending file (or generator name).
        path: PathBuf,
        /// What differs.
        detail: String,
    },
    /// A surface read from a file is not closed: an edge with one triangle, or more than two.
    #[error(
        "{path}: the surface is not closed: {boundary} edges have only one triangle and {non_manifold} more than two (first: the edge between vertices {edge:?}, 0-based); the body's surfaces must be closed"
    )]
    OpenSurface {
        /// The file.
        path: PathBuf,
        /// Edges with one triangle.
        boundary: usize,
        /// Edges with more than two.
        non_manifold: usize,
        /// The lowest such edge, vertex indices.
        edge: (u32, u32),
    },
    /// Triangles of a surface read from a file are wound against their neighbours.
    #[error(
        "{path}: mixed orientation: {wrong} of {triangles} triangles are wound against their neighbours (first: triangle {first}, 0-based); wind every face counter-clockwise seen from outside"
    )]
    MixedOrientation {
        /// The file.
        path: PathBuf,
        /// Triangles wound against the majority of their connected piece.
        wrong: usize,
        /// Triangles in the surface.
        triangles: usize,
        /// The lowest-numbered of them.
        first: usize,
    },
    /// A closed surface read from a file is wound inward (negative signed volume).
    #[error(
        "{path}: the surface is inside out: its {triangles} triangles enclose a signed volume of {volume:.4e} m³ (negative: every face is wound clockwise seen from outside); reverse the vertex order of every face (`f a b c` → `f a c b`)"
    )]
    InsideOut {
        /// The file.
        path: PathBuf,
        /// The signed volume of the piece, m³.
        volume: f64,
        /// Triangles of the piece.
        triangles: usize,
    },
    /// A surface triangle has (near) zero area.
    #[error(
        "surface triangle {triangle} (vertices {vertices:?}) is degenerate (area {area:.3e} m²); remove or repair it"
    )]
    DegenerateTriangle {
        /// Triangle index in the input surface.
        triangle: usize,
        /// Its vertex indices.
        vertices: [u32; 3],
        /// Its area.
        area: f64,
    },
    /// A tet could not be made positive even after thinning the layers.
    #[error(
        "the prism of surface triangle {triangle} in tet layer {layer} gives a tet of volume {volume:.3e} m³ (inverted or flat) even after repair; check the morph targets there"
    )]
    InvertedTet {
        /// Surface triangle index.
        triangle: usize,
        /// Tet layer (0 = skeleton→muscle, 1 = muscle→skin).
        layer: usize,
        /// Its signed volume.
        volume: f64,
    },
    /// A material or builder parameter is out of range.
    #[error("invalid parameter `{field}` = {value}: {expected}")]
    Parameter {
        /// The field name, as in the scene file.
        field: &'static str,
        /// The given value.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// The active region selects no triangles.
    #[error(
        "the active region selects no surface triangles; widen it (centre/size in metres, Y up)"
    )]
    EmptyRegion,
    /// The simulation blew up.
    #[error(
        "tissue vertex {vertex} has a non-finite position after step {step}; lower dt or the stiffnesses"
    )]
    NonFinite {
        /// The vertex.
        vertex: usize,
        /// The step number.
        step: u64,
    },
    /// The geometric constraint left tets inverted: the layers pass through each other.
    #[error(
        "after step {step} the geometric constraint left {count} tets inverted (first: tet {tet}, volume {ratio:.3}× its rest volume): the tissue is crushed through its layers; lower the load on the skin (a garment's tightness, external forces) or dt, or stiffen the tissue"
    )]
    Crushed {
        /// Tets inverted after the constraint.
        count: usize,
        /// The lowest-numbered of them.
        tet: usize,
        /// Its volume over its rest volume (≤ 0).
        ratio: f64,
        /// The step number.
        step: u64,
    },
    /// The linear solve failed.
    #[error("implicit solve failed: {0}")]
    Solve(#[from] snug_numerics::solve::SolveError),
    /// Kinematic targets have the wrong length.
    #[error(
        "kinematic targets: expected {expected} positions (one per inner-layer vertex), got {got}"
    )]
    KinematicLength {
        /// Expected.
        expected: usize,
        /// Got.
        got: usize,
    },
    /// A pose put a vertex at a non-finite position.
    #[error(
        "the pose puts vertex {vertex} at a non-finite position; check the motion and the rig's weights"
    )]
    NonFinitePose {
        /// The vertex (index in the tissue mesh).
        vertex: usize,
    },
    /// A vertex that no simulated tet holds was asked to be freed.
    #[error(
        "vertex {vertex} (of {vertices}) is in no simulated tet, so it cannot be freed; widen the region instead"
    )]
    NotSimulated {
        /// The vertex.
        vertex: usize,
        /// Vertices of the mesh.
        vertices: usize,
    },
}
