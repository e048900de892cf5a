//! The extremes of an engine's state after a step, for a runner's blow-up checks: the first
//! non-finite vertex, the fastest vertex, the most stretched triangle and the deepest cloth
//! vertex below the skin. Each is a single pass over data the step already holds.

use crate::dph::SurfaceHit;
use glam::DVec3;

/// The largest value of a quantity over the elements, with the element and its position.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Extreme {
    /// The value (0 when there are no elements).
    pub value: f64,
    /// The element (a vertex or a triangle) it belongs to.
    pub index: usize,
    /// Where that element is, m (a triangle's centroid).
    pub at: DVec3,
}

impl Extreme {
    fn keep(&mut self, value: f64, index: usize, at: impl FnOnce() -> DVec3) {
        if value > self.value {
            *self = Self {
                value,
                index,
                at: at(),
            };
        }
    }
}

/// What a runner checks after a step of one engine (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StateExtremes {
    /// The first vertex whose position or velocity is not finite, and that position.
    pub non_finite: Option<(usize, DVec3)>,
    /// The fastest vertex, m/s.
    pub speed: Extreme,
    /// The most stretched triangle: its larger of the warp and weft strains (cloth only).
    pub strain: Extreme,
    /// The deepest cloth vertex below the skin, m (cloth only).
    pub penetration: Extreme,
}

impl StateExtremes {
    /// The non-finite and speed figures of the vertices `x` moving at `v`.
    #[must_use]
    pub fn of_motion(x: &[DVec3], v: &[DVec3]) -> Self {
        let mut out = Self::default();
        for (i, (p, w)) in x.iter().zip(v).enumerate() {
            if !(p.is_finite() && w.is_finite()) {
                out.non_finite.get_or_insert((i, *p));
                continue;
            }
            out.speed.keep(w.length_squared(), i, || *p);
        }
        out.speed.value = out.speed.value.sqrt();
        out
    }

    /// Adds the strain figure of `triangles` over `x`, from their `[warp, weft, shear]`
    /// strains (a non-finite strain counts as infinite).
    pub fn add_strains(&mut self, x: &[DVec3], triangles: &[[u32; 3]], strains: &[[f64; 3]]) {
        for (t, (tri, e)) in triangles.iter().zip(strains).enumerate() {
            // `f64::max` would drop a NaN
            let s = if e[0].is_nan() || e[1].is_nan() {
                f64::INFINITY
            } else {
                e[0].max(e[1])
            };
            self.strain.keep(s, t, || {
                tri.iter().map(|&i| x[i as usize]).sum::<DVec3>() / 3.0
            });
        }
    }

    /// Adds the penetration figure from each cloth vertex's query `hits` at `x`.
    pub fn add_penetration(&mut self, x: &[DVec3], hits: &[Option<SurfaceHit>]) {
        for (i, h) in hits.iter().enumerate() {
            if let (Some(h), Some(p)) = (h, x.get(i)) {
                self.penetration.keep(-h.signed_distance, i, || *p);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_fastest_and_the_first_non_finite_vertex() {
        let x = [
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(f64::NAN, 0.0, 0.0),
            DVec3::Y,
        ];
        let v = [
            DVec3::X,
            DVec3::new(0.0, 3.0, 4.0),
            DVec3::ZERO,
            DVec3::splat(f64::INFINITY),
        ];
        let e = StateExtremes::of_motion(&x, &v);
        assert_eq!(e.non_finite.map(|n| n.0), Some(2));
        assert_eq!(
            (e.speed.value, e.speed.index, e.speed.at),
            (5.0, 1, DVec3::X)
        );
    }

    #[test]
    fn a_nan_strain_counts_as_infinite() {
        let x = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
        let tris = [[0, 1, 2], [0, 1, 3]];
        let mut e = StateExtremes::default();
        e.add_strains(&x, &tris, &[[0.1, 0.2, 0.0], [f64::NAN, 0.0, 0.0]]);
        assert_eq!((e.strain.value, e.strain.index), (f64::INFINITY, 1));
        let mut e = StateExtremes::default();
        e.add_strains(&x, &tris, &[[0.1, 0.2, 0.0], [0.0, 0.05, 0.0]]);
        assert_eq!((e.strain.value, e.strain.index), (0.2, 0));
        assert_eq!(e.strain.at, DVec3::new(1.0, 1.0, 0.0) / 3.0);
    }
}
