//! Garment descriptions and procedural generators for the scenes.
//!
//! A [`Garment`] is a triangle mesh with optional per-vertex pattern coordinates (the flat
//! sewing-pattern panels, metres), seams (vertex pairs to be sewn) and suggested pins. The
//! generators build panels as quad-split grids and place them in 3D around a [`Placement`]
//! axis. Pattern conventions: `u` (weft) runs around the body, `v` (warp, the grain line) runs
//! along the garment's length, so woven garments are cut on the straight grain.
//!
//! `resolution` is the target edge length in metres: a panel of area `A` gets about
//! `A / resolution²` vertices.

mod band;
mod bra;
mod panels;
mod rectangle;
mod seams;
mod trousers;
mod tube;

pub use band::band;
pub use bra::{BraSize, bra};
pub use panels::MAX_GARMENT_VERTICES;
pub use rectangle::rectangle;
pub use seams::seam_closing_moves;
pub(crate) use seams::seam_gap;
pub use trousers::{TrousersSize, trousers};
pub use tube::{TubeSize, tube};

use crate::error::{ClothError, bad};
use glam::{DVec2, DVec3};
use snug_numerics::mesh::TriMesh;
use std::path::Path;

/// Where a generated garment sits: a centre and an "up" axis (unit length after
/// [`Placement::frame`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct Placement {
    /// The garment's reference point, m (band: its middle; tube and trousers: the waist ring
    /// centre; bra: the middle of the band). Default: origin.
    pub centre: DVec3,
    /// The body axis the garment wraps around ("up"). Default `+Y`.
    pub axis: DVec3,
}

impl Default for Placement {
    fn default() -> Self {
        Self {
            centre: DVec3::ZERO,
            axis: DVec3::Y,
        }
    }
}

impl Placement {
    /// Unit axis and two unit vectors `(e1, e2)` with `e1 × e2 = axis`; `e2` is the garment's
    /// front, `e1` its left side. Error if the axis is zero or not finite.
    pub fn frame(&self) -> Result<(DVec3, DVec3, DVec3), ClothError> {
        if !self.centre.is_finite() {
            return Err(bad("placement.centre", "must be finite"));
        }
        let a = self
            .axis
            .try_normalize()
            .ok_or_else(|| bad("placement.axis", "must be a non-zero finite vector"))?;
        // Prefer e2 = world +Z projected (front), falling back to +X.
        let refv = if a.cross(DVec3::Z).length() > 1e-6 {
            DVec3::Z
        } else {
            DVec3::X
        };
        let e2 = (refv - a * a.dot(refv)).normalize();
        let e1 = e2.cross(a);
        Ok((a, e1, e2))
    }
}

/// A cloth description: mesh, pattern coordinates, seams and suggested pins.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Garment {
    /// What it is, for messages.
    pub name: String,
    /// Initial 3D vertex positions, m (at size factor 1).
    pub positions: Vec<DVec3>,
    /// Per-vertex pattern coordinates `(u = weft, v = warp)`, m. `None`: the rest shape is the
    /// initial geometry, each triangle flattened into its own plane.
    pub pattern: Option<Vec<DVec2>>,
    /// Triangles (counter-clockwise in the pattern; outward normal in 3D for the generators).
    pub triangles: Vec<[u32; 3]>,
    /// Vertex pairs sewn together by zero-length springs.
    pub seams: Vec<[u32; 2]>,
    /// Vertices a user would typically pin (hanging points, straps).
    pub suggested_pins: Vec<u32>,
    /// The placement the generator used.
    pub placement: Placement,
    /// Per vertex, the point on the garment's own axis it was generated around (the centre of
    /// its ring: the waist axis for a yoke, a leg's axis for a trouser leg), from which a
    /// fitting pass can push it out onto a body; a vertex equal to its centre (a flat panel)
    /// has no such direction. Empty for garments read from a mesh.
    pub centres: Vec<DVec3>,
}

impl Garment {
    /// Number of vertices.
    #[must_use]
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// A garment from a 3D mesh without pattern coordinates (rest shape from its geometry).
    #[must_use]
    pub fn from_mesh(name: impl Into<String>, mesh: TriMesh) -> Self {
        Self {
            name: name.into(),
            positions: mesh.positions,
            pattern: None,
            triangles: mesh.triangles,
            ..Self::default()
        }
    }

    /// Reads an OBJ garment (rest shape from its geometry).
    pub fn from_obj(path: impl AsRef<Path>) -> Result<Self, ClothError> {
        let path = path.as_ref();
        let mesh = snug_numerics::mesh::read_obj(path)?;
        Ok(Self::from_mesh(path.display().to_string(), mesh))
    }

    /// Sews two vertex polylines together pairwise (`a[k]` to `b[k]`): an edge-pair seam
    /// resolved to vertex pairs. Both must have the same length.
    pub fn sew(&mut self, a: &[u32], b: &[u32]) -> Result<(), ClothError> {
        if a.len() != b.len() {
            return Err(bad(
                "seam",
                format!(
                    "the two sides have {} and {} vertices; they must match",
                    a.len(),
                    b.len()
                ),
            ));
        }
        self.seams.extend(a.iter().zip(b).map(|(&p, &q)| [p, q]));
        Ok(())
    }

    /// Maximum distance between the two vertices of any seam pair at positions `x`.
    #[must_use]
    pub fn max_seam_gap(&self, x: &[DVec3]) -> f64 {
        seam_gap(&self.seams, x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generators_produce_consistent_meshes() {
        let pl = Placement::default();
        let gs = [
            rectangle(0.5, 0.4, 0.05, pl).expect("rect"),
            band(0.2, 0.03, 0.01, 0.035, pl).expect("band"),
            tube(
                TubeSize {
                    top_circumference: 0.7,
                    bottom_circumference: 1.0,
                    length: 0.5,
                },
                0.03,
                pl,
            )
            .expect("tube"),
            trousers(
                TrousersSize {
                    waist: 0.8,
                    hip: 1.0,
                    thigh: 0.6,
                    hem: 0.4,
                    rise: 0.25,
                    inseam: 0.75,
                    leg_spacing: None,
                    leg_splay_deg: 0.0,
                },
                0.04,
                pl,
            )
            .expect("trousers"),
            bra(
                BraSize {
                    underbust: 0.75,
                    band_width: 0.06,
                    cup_width: 0.15,
                    cup_height: 0.12,
                },
                0.015,
                pl,
            )
            .expect("bra"),
        ];
        for g in &gs {
            let n = g.vertex_count() as u32;
            assert!(g.triangles.iter().flatten().all(|&i| i < n), "{}", g.name);
            assert!(g.seams.iter().flatten().all(|&i| i < n), "{}", g.name);
            assert!(g.suggested_pins.iter().all(|&i| i < n), "{}", g.name);
            assert_eq!(g.pattern.as_ref().map(Vec::len), Some(g.vertex_count()));
            assert_eq!(g.centres.len(), g.vertex_count(), "{}", g.name);
        }
        // Bands and tubes start closed.
        assert!(gs[1].max_seam_gap(&gs[1].positions) < 1e-12);
        assert!(gs[2].max_seam_gap(&gs[2].positions) < 1e-12);
    }
}
