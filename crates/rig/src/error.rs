//! Errors of the rig: bad rig files, bad weights, bad motions and BVH files.

use std::path::PathBuf;

/// Everything that can go wrong loading a rig, binding a motion or posing a figure.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// A file could not be read.
    #[error("{path}: cannot read it: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A file is larger than this kind of file may be.
    #[error("{path}: larger than the {limit_mb} MB a {kind} may have; is it the right file?")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// What it should be (rig, BVH motion).
        kind: &'static str,
        /// The limit, MB.
        limit_mb: u64,
    },
    /// A rig file is not the JSON a rig is.
    #[error("{path}: not a rig file: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the JSON reader said (line and column).
        message: String,
    },
    /// A bone of a rig is malformed.
    #[error("rig bone {index} `{name}`: {problem}")]
    Bone {
        /// Its index in the rig's bone list.
        index: usize,
        /// Its name.
        name: String,
        /// What is wrong and what to do.
        problem: String,
    },
    /// A vertex's skinning weights are malformed.
    #[error("rig weights of vertex {vertex}: {problem}")]
    Weight {
        /// The vertex (index in the figure's skin surface).
        vertex: usize,
        /// What is wrong.
        problem: String,
    },
    /// The rig's weights do not cover the mesh it is applied to.
    #[error(
        "the rig has weights for {rig} vertices but the mesh has {mesh}: the rig belongs to another figure"
    )]
    VertexCount {
        /// Vertices in the rig's weight list.
        rig: usize,
        /// Vertices of the mesh.
        mesh: usize,
    },
    /// A motion names a bone the rig does not have.
    #[error("{context}: bone `{name}` is not in the rig (bones: {known})")]
    UnknownBone {
        /// Where the name was found (motion track, BVH name map, region).
        context: String,
        /// The name.
        name: String,
        /// Some of the rig's bone names, to pick from.
        known: String,
    },
    /// A keyframe of a motion is malformed.
    #[error("motion track `{track}`, key {key}: {problem}")]
    Key {
        /// The track (bone name, or `root`).
        track: String,
        /// The key's index in the track.
        key: usize,
        /// What is wrong and what to do.
        problem: String,
    },
    /// A motion parameter is out of range.
    #[error("motion `{field}` = {value}: {expected}")]
    Parameter {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it should be.
        expected: &'static str,
    },
    /// A BVH motion file is malformed.
    #[error("{path}:{line}: BVH: {problem}")]
    Bvh {
        /// The file.
        path: PathBuf,
        /// The line (1-based; 0 when the whole file is at fault).
        line: usize,
        /// What is wrong.
        problem: String,
    },
}
