//! Triangle surfaces shared by both engines: a flat [`TriMesh`] and a strict OBJ reader.
//!
//! The reader accepts `v x y z` and `f a b c [d ...]` lines (polygons are fan-triangulated,
//! `a/b/c` index forms and negative indices are understood); everything else is ignored.
//! Errors name the file and line.

use crate::gather::gather3;
use glam::DVec3;
use std::path::{Path, PathBuf};

/// A triangle surface: one `Vec` of positions, one of vertex-index triples.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions in metres.
    pub positions: Vec<DVec3>,
    /// Triangles as counter-clockwise (outward normal) vertex-index triples.
    pub triangles: Vec<[u32; 3]>,
}

/// Why a mesh could not be read or is unusable.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file could not be opened or read.
    #[error("cannot read mesh file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A line of the file is malformed.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong and what to do.
        message: String,
    },
    /// The file parsed but holds no triangles.
    #[error("{path}: the mesh has no triangles (need at least one `f` line)")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// A coordinate is NaN or infinite.
    #[error("{path}: vertex {vertex} has a non-finite coordinate")]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// 0-based vertex index.
        vertex: usize,
    },
}

impl TriMesh {
    /// Area-weighted vertex normals (unit length; zero for isolated vertices).
    #[must_use]
    pub fn vertex_normals(&self) -> Vec<DVec3> {
        vertex_normals(&self.positions, &self.triangles)
    }

    /// Axis-aligned bounds `(min, max)`; `None` for an empty mesh.
    #[must_use]
    pub fn bounds(&self) -> Option<(DVec3, DVec3)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p))),
        )
    }

    /// Signed volume enclosed by the surface (divergence theorem); positive for an outward-facing
    /// closed surface.
    #[must_use]
    pub fn enclosed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = gather3(&self.positions, t);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }
}

/// Area-weighted unit vertex normals of a triangle soup over `positions`.
#[must_use]
pub fn vertex_normals(positions: &[DVec3], triangles: &[[u32; 3]]) -> Vec<DVec3> {
    let mut n = Vec::new();
    vertex_normals_into(positions, triangles, &mut n);
    n
}

/// [`vertex_normals`] into `n` (resized to one entry per position; no allocation once `n`
/// has the capacity).
pub fn vertex_normals_into(positions: &[DVec3], triangles: &[[u32; 3]], n: &mut Vec<DVec3>) {
    n.clear();
    n.resize(positions.len(), DVec3::ZERO);
    for t in triangles {
        let [a, b, c] = gather3(positions, t);
        let fn_ = (b - a).cross(c - a);
        for &i in t {
            n[i as usize] += fn_;
        }
    }
    for v in n.iter_mut() {
        *v = v.normalize_or_zero();
    }
}

/// Reads an OBJ file's vertices and faces.
pub fn read_obj(path: impl AsRef<Path>) -> Result<TriMesh, MeshError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_obj(&text, path)
}

/// Parses OBJ text; `path` is only used in error messages.
pub fn parse_obj(text: &str, path: &Path) -> Result<TriMesh, MeshError> {
    let mut mesh = TriMesh::default();
    let err = |line: usize, message: String| MeshError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut faces: Vec<(usize, Vec<i64>)> = Vec::new();
    for (ln, raw) in text.lines().enumerate() {
        let line = ln + 1;
        let raw = raw.split('#').next().unwrap_or("");
        let mut it = raw.split_whitespace();
        match it.next() {
            Some("v") => {
                let mut c = [0.0f64; 3];
                for (k, slot) in c.iter_mut().enumerate() {
                    let tok = it.next().ok_or_else(|| {
                        err(line, format!("vertex needs 3 coordinates, found {k}"))
                    })?;
                    *slot = tok
                        .parse()
                        .map_err(|_| err(line, format!("'{tok}' is not a number")))?;
                }
                let p = DVec3::from_array(c);
                if !p.is_finite() {
                    return Err(MeshError::NonFinite {
                        path: path.to_path_buf(),
                        vertex: mesh.positions.len(),
                    });
                }
                mesh.positions.push(p);
            }
            Some("f") => {
                let mut idx = Vec::with_capacity(4);
                for tok in it {
                    let first = tok.split('/').next().unwrap_or("");
                    let i: i64 = first
                        .parse()
                        .map_err(|_| err(line, format!("face index '{tok}' is not an integer")))?;
                    idx.push(i);
                }
                if idx.len() < 3 {
                    return Err(err(
                        line,
                        format!("face needs at least 3 vertices, found {}", idx.len()),
                    ));
                }
                faces.push((line, idx));
            }
            _ => {}
        }
    }
    let n = mesh.positions.len() as i64;
    for (line, idx) in faces {
        let mut resolved = Vec::with_capacity(idx.len());
        for i in idx {
            let r = if i > 0 { i - 1 } else { n + i };
            if i == 0 || r < 0 || r >= n {
                return Err(err(
                    line,
                    format!("face index {i} is out of range (the file has {n} vertices)"),
                ));
            }
            resolved.push(r as u32);
        }
        for k in 1..resolved.len() - 1 {
            mesh.triangles
                .push([resolved[0], resolved[k], resolved[k + 1]]);
        }
    }
    if mesh.triangles.is_empty() {
        return Err(MeshError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_quads_and_slashes() {
        let m = parse_obj(
            "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1 2/2 3/3 4/4\n",
            Path::new("t.obj"),
        )
        .expect("valid");
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn names_bad_line() {
        let e = parse_obj("v 0 0 0\nv 1 x 0\n", Path::new("t.obj")).expect_err("must fail");
        assert!(e.to_string().contains("t.obj:2"), "{e}");
        let e = parse_obj("v 0 0 0\nf 1 2 3\n", Path::new("t.obj")).expect_err("must fail");
        assert!(e.to_string().contains("out of range"), "{e}");
    }

    #[test]
    fn tetra_volume() {
        let m = parse_obj(
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
            Path::new("t.obj"),
        )
        .expect("valid");
        assert!((m.enclosed_volume() - 1.0 / 6.0).abs() < 1e-15);
    }
}
