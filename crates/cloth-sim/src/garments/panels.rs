//! What the generators share: the grid-panel builder, the division count and ring points.

use super::{Garment, Placement};
use crate::error::{ClothError, bad, positive};
use glam::{DVec2, DVec3};
use std::f64::consts::{PI, TAU};

/// The most vertices a generated garment may have (its indices are `u32`; the scenes'
/// garments have a few hundred to a few thousand).
pub const MAX_GARMENT_VERTICES: usize = 4_000_000;

/// Incremental builder of grid panels.
#[derive(Default)]
pub(super) struct Panels {
    pub(super) pos: Vec<DVec3>,
    pub(super) uv: Vec<DVec2>,
    pub(super) centres: Vec<DVec3>,
    pub(super) tris: Vec<[u32; 3]>,
}

impl Panels {
    /// Adds an `(nu+1) × (nv+1)` grid; `f(i, j)` gives `(pattern, position, centre)` (see
    /// [`Garment::centres`]). Returns the index function base, or an error naming the
    /// resolution if the garment would have more than [`MAX_GARMENT_VERTICES`] vertices.
    pub(super) fn grid(
        &mut self,
        nu: usize,
        nv: usize,
        f: impl Fn(usize, usize) -> (DVec2, DVec3, DVec3),
    ) -> Result<Grid, ClothError> {
        let total = (nu + 1)
            .checked_mul(nv + 1)
            .and_then(|n| n.checked_add(self.pos.len()))
            .filter(|&n| n <= MAX_GARMENT_VERTICES);
        if total.is_none() {
            return Err(bad(
                "resolution",
                format!(
                    "the garment would have more than {MAX_GARMENT_VERTICES} vertices \
                     (a panel of {} × {} divisions); use a coarser resolution",
                    nu, nv
                ),
            ));
        }
        let base = self.pos.len() as u32;
        for j in 0..=nv {
            for i in 0..=nu {
                let (uv, p, c) = f(i, j);
                self.uv.push(uv);
                self.pos.push(p);
                self.centres.push(c);
            }
        }
        let g = Grid { base, nu };
        for j in 0..nv {
            for i in 0..nu {
                let (a, b, c, d) = (
                    g.at(i, j),
                    g.at(i + 1, j),
                    g.at(i + 1, j + 1),
                    g.at(i, j + 1),
                );
                self.tris.push([a, b, c]);
                self.tris.push([a, c, d]);
            }
        }
        Ok(g)
    }

    pub(super) fn finish(
        self,
        name: &str,
        seams: Vec<[u32; 2]>,
        pins: Vec<u32>,
        pl: Placement,
    ) -> Garment {
        let mut seams = seams;
        for s in &mut seams {
            s.sort_unstable();
        }
        seams.sort_unstable();
        seams.dedup();
        seams.retain(|s| s[0] != s[1]);
        Garment {
            name: name.to_string(),
            positions: self.pos,
            pattern: Some(self.uv),
            triangles: self.tris,
            seams,
            suggested_pins: pins,
            placement: pl,
            centres: self.centres,
        }
    }
}

#[derive(Clone, Copy)]
pub(super) struct Grid {
    base: u32,
    nu: usize,
}

impl Grid {
    pub(super) fn at(&self, i: usize, j: usize) -> u32 {
        self.base + (j * (self.nu + 1) + i) as u32
    }
}

/// Divisions of `length` at edge length `resolution` (at least `min`); errors name `field`
/// or the resolution.
pub(super) fn divisions(
    field: &str,
    length: f64,
    resolution: f64,
    min: usize,
) -> Result<usize, ClothError> {
    positive(field, length)?;
    positive("resolution", resolution)?;
    let n = (length / resolution).ceil();
    if n > 1e6 {
        return Err(bad(
            "resolution",
            format!("{resolution} m gives more than 10⁶ divisions"),
        ));
    }
    Ok((n as usize).max(min))
}

/// Column angle of a ring, starting at the back (−e2) and going counter-clockwise about the axis.
pub(super) fn ring_point(centre: DVec3, e1: DVec3, e2: DVec3, r: f64, t: f64) -> DVec3 {
    let th = -PI / 2.0 + TAU * t;
    centre + r * (th.cos() * e1 + th.sin() * e2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::garments::{TubeSize, band, rectangle, tube};

    /// A resolution that would give millions of vertices is refused before the mesh is
    /// allocated, naming the resolution (a skirt at 0.11 mm).
    #[test]
    fn oversized_garments_are_refused() {
        let pl = Placement::default();
        let size = TubeSize {
            top_circumference: 0.7,
            bottom_circumference: 1.0,
            length: 0.5,
        };
        let fine = [
            rectangle(10.0, 10.0, 0.004, pl).map(|g| g.vertex_count()),
            tube(size, 0.00011, pl).map(|g| g.vertex_count()),
            band(0.2, 0.03, 0.000_01, 0.035, pl).map(|g| g.vertex_count()),
        ];
        for r in fine {
            let err = r.expect_err("must fail").to_string();
            assert!(
                err.contains("resolution") && err.contains("4000000"),
                "{err}"
            );
        }
        // the same shapes at a usable resolution still build
        assert!(rectangle(10.0, 10.0, 0.05, pl).is_ok());
        assert!(tube(size, 0.01, pl).is_ok());
    }
}
