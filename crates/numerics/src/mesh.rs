//! Triangle surfaces shared by both engines: a flat [`TriMesh`] and a strict OBJ reader.
//!
//! The reader ([`read_obj`]) parses with the `tobj` crate: `v x y z` and `f a b c [d ...]`
//! lines (polygons are fan-triangulated, `a/b/c` index forms and negative indices are
//! understood), with objects and groups merged into one mesh. Errors name the file and, for a
//! malformed line, the line.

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
    /// A face refers to a vertex the file does not have.
    #[error(
        "{path}: a face index is out of range (the file has {vertices} vertices; indices start at 1, negative ones count back from the last vertex read)"
    )]
    IndexOutOfRange {
        /// The file.
        path: PathBuf,
        /// How many `v` lines the file has.
        vertices: usize,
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

/// Reads an OBJ file's vertices and faces (see [`parse_obj`] for what is understood).
pub fn read_obj(path: impl AsRef<Path>) -> Result<TriMesh, MeshError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_obj(&text, path)
}

/// Parses OBJ text with [`tobj`]; `path` is only used in error messages.
///
/// Positions keep the file's order and numbering, including vertices no face uses; polygons
/// are fan-triangulated (`a b c d` gives `a b c`, `a c d`); `o`, `g` and `usemtl` are ignored,
/// so every face lands in one mesh over one vertex list.
///
/// tobj numbers vertices in the order faces first use them and drops unused ones, so the text
/// it is given starts with one extra polygon through every vertex in file order, which makes
/// its numbering the file's; the triangles of that polygon are then dropped. Grouping lines
/// are blanked (not removed, so line numbers hold) because each group would restart the
/// numbering.
pub fn parse_obj(text: &str, path: &Path) -> Result<TriMesh, MeshError> {
    let n_vertices = text.lines().filter(|l| first_word(l) == Some("v")).count();
    // At least three corners, so that tobj keeps the polygon as a face.
    let corners = n_vertices.max(3);
    let mut input = String::with_capacity(text.len() + 8 * corners);
    if n_vertices > 0 {
        input.push('f');
        for k in 0..corners {
            input.push_str(&format!(" {}", k.min(n_vertices - 1) + 1));
        }
    }
    input.push('\n');
    for line in text.lines() {
        if !matches!(first_word(line), Some("o" | "g" | "usemtl" | "mtllib")) {
            input.push_str(line);
        }
        input.push('\n');
    }
    let options = tobj::LoadOptions {
        single_index: false,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    let mut reader = LineCounter {
        inner: input.as_bytes(),
        newlines: 0,
    };
    let loaded = tobj::load_obj_buf(&mut reader, &options, |_| {
        Ok((Vec::new(), Default::default()))
    });
    let models = match loaded {
        Ok((models, _materials)) => models,
        Err(tobj::LoadError::FaceVertexOutOfBounds) => {
            return Err(MeshError::IndexOutOfRange {
                path: path.to_path_buf(),
                vertices: n_vertices,
            });
        }
        Err(e) => {
            return Err(MeshError::Parse {
                path: path.to_path_buf(),
                // The failing line is the last one read; the extra polygon is line 0.
                line: reader.newlines.saturating_sub(1).max(1),
                message: describe(e),
            });
        }
    };
    let mut mesh = TriMesh::default();
    if let Some(model) = models.into_iter().next() {
        let m = model.mesh;
        mesh.positions = m
            .positions
            .chunks_exact(3)
            .map(|c| DVec3::new(c[0], c[1], c[2]))
            .collect();
        let skip = if n_vertices > 0 { 3 * (corners - 2) } else { 0 };
        mesh.triangles = m
            .indices
            .get(skip..)
            .unwrap_or(&[])
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect();
    }
    if let Some(vertex) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(MeshError::NonFinite {
            path: path.to_path_buf(),
            vertex,
        });
    }
    if mesh.triangles.is_empty() {
        return Err(MeshError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(mesh)
}

/// The keyword a line starts with.
fn first_word(line: &str) -> Option<&str> {
    line.split_whitespace().next()
}

/// What a tobj error means for an OBJ line.
fn describe(e: tobj::LoadError) -> String {
    use tobj::LoadError as E;
    match e {
        E::PositionParseError => "a vertex (`v`) needs three numbers".into(),
        E::ScalingByZeroError => "a vertex (`v`) has weight w = 0".into(),
        E::ColorParseError => "a vertex (`v`) has extra values that are neither w nor r g b".into(),
        E::TexcoordParseError => "a texture coordinate (`vt`) needs two numbers".into(),
        E::NormalParseError => "a normal (`vn`) needs three numbers".into(),
        E::FaceParseError => {
            "a face (`f`) corner is not an integer index (or `v/vt/vn` of them)".into()
        }
        other => format!("OBJ error: {other}"),
    }
}

/// A byte reader that counts the newlines tobj has consumed, to name the line an error is on.
struct LineCounter<'a> {
    inner: &'a [u8],
    newlines: usize,
}

impl std::io::Read for LineCounter<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = buf.len().min(self.inner.len());
        buf[..n].copy_from_slice(&self.inner[..n]);
        std::io::BufRead::consume(self, n);
        Ok(n)
    }
}

impl std::io::BufRead for LineCounter<'_> {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        Ok(self.inner)
    }

    fn consume(&mut self, amt: usize) {
        let (done, rest) = self.inner.split_at(amt.min(self.inner.len()));
        self.newlines += done.iter().filter(|&&b| b == b'\n').count();
        self.inner = rest;
    }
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

    #[test]
    fn keeps_file_order_and_unused_vertices() {
        // The first face uses the last vertex first; vertex 4 is used by no face.
        let m = parse_obj(
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 5 5 5\nv 0 0 1\nf 5 1 2\nf 1 3 2\n",
            Path::new("t.obj"),
        )
        .expect("valid");
        assert_eq!(m.positions.len(), 5);
        assert_eq!(m.positions[3], DVec3::splat(5.0));
        assert_eq!(m.positions[4], DVec3::Z);
        assert_eq!(m.triangles, vec![[4, 0, 1], [0, 2, 1]]);
    }

    #[test]
    fn triangulates_polygons_and_merges_groups() {
        let text = "o a\nv 0 0 0\nv 1 0 0\nv 2 1 0\nv 1 2 0\nv 0 1 0\ng first\nusemtl red\n\
                    f 1 2 3 4 5\ng second\nf 2//1 3//1 4//1 5//1\n";
        let m = parse_obj(text, Path::new("t.obj")).expect("valid");
        assert_eq!(m.positions.len(), 5);
        assert_eq!(
            m.triangles,
            vec![[0, 1, 2], [0, 2, 3], [0, 3, 4], [1, 2, 3], [1, 3, 4]]
        );
    }

    #[test]
    fn negative_indices_count_back_from_the_last_vertex_read() {
        let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 0 0 1\nf -4/-1 -1 -3\n";
        let m = parse_obj(text, Path::new("t.obj")).expect("valid");
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 3, 1]]);
    }

    #[test]
    fn broken_files_name_file_and_problem() {
        let p = Path::new("bad.obj");
        let e = read_obj("/nonexistent/snug/none.obj").expect_err("missing file");
        assert!(matches!(e, MeshError::Io { .. }), "{e}");
        assert!(e.to_string().contains("/nonexistent/snug/none.obj"), "{e}");

        let e = parse_obj("# c\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", p).expect_err("bad face");
        assert!(
            matches!(e, MeshError::Parse { line: 5, .. }),
            "wrong line in {e}"
        );
        assert!(e.to_string().starts_with("bad.obj:5: a face"), "{e}");

        let e = parse_obj("v 0 0\nv 1 0 0\n", p).expect_err("short vertex");
        assert!(matches!(e, MeshError::Parse { line: 1, .. }), "{e}");

        let e = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\n", p).expect_err("no faces");
        assert!(matches!(e, MeshError::Empty { .. }), "{e}");
        assert!(parse_obj("", p).is_err());

        for face in ["f 1 2 4", "f 0 1 2", "f -4 1 2"] {
            let e = parse_obj(&format!("v 0 0 0\nv 1 0 0\nv 0 1 0\n{face}\n"), p).expect_err(face);
            assert!(
                matches!(e, MeshError::IndexOutOfRange { vertices: 3, .. }),
                "{face}: {e}"
            );
            assert!(e.to_string().contains("bad.obj"), "{e}");
        }

        let e = parse_obj("v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n", p).expect_err("NaN");
        assert!(matches!(e, MeshError::NonFinite { vertex: 1, .. }), "{e}");
    }

    /// Every shipped MakeHuman mesh reads as its `v` lines in file order and its `f` lines
    /// (plain 1-based triangles in these files), bit for bit.
    #[test]
    fn shipped_meshes_match_their_lines() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/makehuman");
        let mut checked = 0;
        for sex in ["female", "male"] {
            let dir = std::fs::read_dir(root.join(sex)).expect("assets/makehuman is shipped");
            for entry in dir {
                let path = entry.expect("directory entry").path();
                if path.extension().is_none_or(|e| e != "obj") {
                    continue;
                }
                let text = std::fs::read_to_string(&path).expect("readable");
                let mut positions = Vec::new();
                let mut triangles = Vec::new();
                for line in text.lines() {
                    let w: Vec<&str> = line.split_whitespace().collect();
                    match w.first() {
                        Some(&"v") => positions.push(DVec3::new(
                            w[1].parse().expect("x"),
                            w[2].parse().expect("y"),
                            w[3].parse().expect("z"),
                        )),
                        Some(&"f") => {
                            assert_eq!(w.len(), 4, "{}: {line}", path.display());
                            let i = |k: usize| w[k].parse::<u32>().expect("index") - 1;
                            triangles.push([i(1), i(2), i(3)]);
                        }
                        _ => {}
                    }
                }
                let m = read_obj(&path).expect("shipped mesh reads");
                assert_eq!(m.triangles, triangles, "{}", path.display());
                assert_eq!(m.positions.len(), positions.len(), "{}", path.display());
                for (a, b) in m.positions.iter().zip(&positions) {
                    assert_eq!(
                        a.to_array().map(f64::to_bits),
                        b.to_array().map(f64::to_bits)
                    );
                }
                checked += 1;
            }
        }
        assert_eq!(checked, 10, "expected 5 meshes per figure");
    }
}
