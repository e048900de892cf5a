//! Plane sections of triangle surfaces: the closed curves where a plane cuts a mesh.
//!
//! Used to measure a body where a garment goes (a forearm's or a waist's girth) so that a band
//! can be sized from the body rather than typed in. A vertex lying exactly on the plane counts
//! as being on its positive side, so every crossing is a proper edge crossing and the curves
//! of a closed manifold surface are closed polylines.

use glam::DVec3;
use std::collections::HashMap;

/// One connected curve of a plane section.
#[derive(Clone, Debug, PartialEq)]
pub struct SectionCurve {
    /// The curve's points, in order (each on a mesh edge).
    pub points: Vec<DVec3>,
    /// Whether the last point joins the first (false where the surface has a boundary).
    pub closed: bool,
}

impl SectionCurve {
    /// Length of the polyline (including the closing segment of a closed curve), m.
    #[must_use]
    pub fn length(&self) -> f64 {
        let open: f64 = self.points.windows(2).map(|w| w[0].distance(w[1])).sum();
        match (self.closed, self.points.first(), self.points.last()) {
            (true, Some(a), Some(b)) => open + a.distance(*b),
            _ => open,
        }
    }

    /// How many times the closed curve winds about the line through `centre` along `axis`
    /// (signed, counter-clockwise about `axis` positive; 0 for open curves or curves that do
    /// not enclose the line).
    #[must_use]
    pub fn winding_about(&self, centre: DVec3, axis: DVec3) -> i32 {
        if !self.closed || self.points.len() < 3 {
            return 0;
        }
        let a = axis.normalize_or_zero();
        let mut total = 0.0;
        let n = self.points.len();
        for k in 0..n {
            let p = self.points[k] - centre;
            let q = self.points[(k + 1) % n] - centre;
            let p = p - a * p.dot(a);
            let q = q - a * q.dot(a);
            total += p.cross(q).dot(a).atan2(p.dot(q));
        }
        (total / std::f64::consts::TAU).round() as i32
    }

    /// Centroid of the curve as a wire (points weighted by the length of their two half
    /// segments); the first point for a curve of zero length.
    #[must_use]
    pub fn centroid(&self) -> DVec3 {
        let n = self.points.len();
        let segs = if self.closed { n } else { n.saturating_sub(1) };
        let (mut sum, mut total) = (DVec3::ZERO, 0.0);
        for k in 0..segs {
            let (a, b) = (self.points[k], self.points[(k + 1) % n]);
            let l = a.distance(b);
            sum += l * 0.5 * (a + b);
            total += l;
        }
        if total > 0.0 {
            sum / total
        } else {
            self.points.first().copied().unwrap_or(DVec3::ZERO)
        }
    }

    /// Mean and maximum distance of the points from the line through `centre` along `axis`.
    #[must_use]
    pub fn radii_about(&self, centre: DVec3, axis: DVec3) -> (f64, f64) {
        let a = axis.normalize_or_zero();
        let r: Vec<f64> = self
            .points
            .iter()
            .map(|p| {
                let d = *p - centre;
                (d - a * d.dot(a)).length()
            })
            .collect();
        let mean = r.iter().sum::<f64>() / r.len().max(1) as f64;
        (mean, r.iter().copied().fold(0.0, f64::max))
    }
}

/// The curves where the plane through `origin` with normal `normal` cuts the surface.
/// Returns no curves when the plane misses it (or `normal` is zero).
#[must_use]
pub fn plane_section(
    positions: &[DVec3],
    triangles: &[[u32; 3]],
    origin: DVec3,
    normal: DVec3,
) -> Vec<SectionCurve> {
    let n = normal.normalize_or_zero();
    if n == DVec3::ZERO {
        return Vec::new();
    }
    let side: Vec<f64> = positions.iter().map(|p| (*p - origin).dot(n)).collect();
    let pos = |i: u32| side[i as usize] >= 0.0;
    let key = |a: u32, b: u32| if a < b { (a, b) } else { (b, a) };
    let cut = |(a, b): (u32, u32)| {
        let (sa, sb) = (side[a as usize], side[b as usize]);
        let t = sa / (sa - sb);
        positions[a as usize] + t * (positions[b as usize] - positions[a as usize])
    };
    // Each cut triangle gives one segment between two crossing edges.
    let mut segments: Vec<[(u32, u32); 2]> = Vec::new();
    for t in triangles {
        let mut e = [(0, 0); 2];
        let mut k = 0;
        for j in 0..3 {
            let (a, b) = (t[j], t[(j + 1) % 3]);
            if pos(a) != pos(b) && k < 2 {
                e[k] = key(a, b);
                k += 1;
            }
        }
        if k == 2 {
            segments.push(e);
        }
    }
    let mut by_edge: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (s, e) in segments.iter().enumerate() {
        for &k in e {
            by_edge.entry(k).or_default().push(s);
        }
    }
    let mut used = vec![false; segments.len()];
    let mut curves = Vec::new();
    for start in 0..segments.len() {
        if used[start] {
            continue;
        }
        used[start] = true;
        // Walk forward from the segment's second edge, then backward from its first.
        let walk = |from_edge: (u32, u32), used: &mut Vec<bool>| {
            let mut edges = Vec::new();
            let mut edge = from_edge;
            loop {
                let next = by_edge
                    .get(&edge)
                    .and_then(|v| v.iter().copied().find(|&s| !used[s]));
                let Some(s) = next else { break };
                used[s] = true;
                let [a, b] = segments[s];
                edge = if a == edge { b } else { a };
                edges.push(edge);
            }
            edges
        };
        let [e0, e1] = segments[start];
        let fwd = walk(e1, &mut used);
        let closed = fwd.last() == Some(&e0);
        let mut chain = vec![e0, e1];
        if closed {
            chain.extend_from_slice(&fwd[..fwd.len() - 1]);
        } else {
            chain.extend_from_slice(&fwd);
            let mut back = walk(e0, &mut used);
            back.reverse();
            back.extend_from_slice(&chain);
            chain = back;
        }
        curves.push(SectionCurve {
            points: chain.into_iter().map(cut).collect(),
            closed,
        });
    }
    curves
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    /// A closed cylinder of radius `r` around +Y (ends capped by fans).
    fn cylinder(r: f64, n: usize, rows: usize, cx: f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        for j in 0..=rows {
            for i in 0..n {
                let th = TAU * i as f64 / n as f64;
                p.push(DVec3::new(
                    cx + r * th.cos(),
                    j as f64 / rows as f64,
                    r * th.sin(),
                ));
            }
        }
        let mut t = Vec::new();
        let at = |i: usize, j: usize| (j * n + i % n) as u32;
        for j in 0..rows {
            for i in 0..n {
                t.push([at(i, j), at(i, j + 1), at(i + 1, j)]);
                t.push([at(i + 1, j), at(i, j + 1), at(i + 1, j + 1)]);
            }
        }
        let (b, top) = (p.len() as u32, p.len() as u32 + 1);
        p.push(DVec3::new(cx, 0.0, 0.0));
        p.push(DVec3::new(cx, 1.0, 0.0));
        for i in 0..n {
            t.push([b, at(i, 0), at(i + 1, 0)]);
            t.push([top, at(i + 1, rows), at(i, rows)]);
        }
        (p, t)
    }

    #[test]
    fn cylinder_section_is_its_polygon() {
        let (p, t) = cylinder(0.05, 48, 7, 0.0);
        let c = plane_section(&p, &t, DVec3::new(0.0, 0.43, 0.0), DVec3::Y);
        assert_eq!(c.len(), 1);
        assert!(c[0].closed);
        // One point per vertical and per diagonal edge of the quad-split rows.
        assert_eq!(c[0].points.len(), 96);
        // Between the perimeter of the polygon through the vertical-edge points and 2πr.
        let polygon = 2.0 * 48.0 * 0.05 * (std::f64::consts::PI / 48.0).sin();
        let l = c[0].length();
        assert!(l >= polygon - 1e-12 && l < TAU * 0.05, "{l}");
        assert_eq!(c[0].winding_about(DVec3::ZERO, DVec3::Y).abs(), 1);
        assert_eq!(
            c[0].winding_about(DVec3::new(0.2, 0.0, 0.0), DVec3::Y),
            0,
            "a line outside the curve is not enclosed"
        );
        let g = c[0].centroid();
        assert!(g.x.abs() < 1e-12 && (g.y - 0.43).abs() < 1e-12 && g.z.abs() < 1e-12);
        let (mean, max) = c[0].radii_about(DVec3::ZERO, DVec3::Y);
        assert!(mean <= 0.05 + 1e-12 && mean > 0.049 && (max - 0.05).abs() < 1e-12);
    }

    #[test]
    fn two_bodies_give_two_curves_and_a_miss_gives_none() {
        let (mut p, mut t) = cylinder(0.05, 32, 4, 0.0);
        let (p2, t2) = cylinder(0.03, 24, 4, 0.5);
        let off = p.len() as u32;
        p.extend(p2);
        t.extend(t2.into_iter().map(|x| x.map(|i| i + off)));
        // Through vertex rows (y = 0.25 exactly): vertices on the plane count as positive.
        let c = plane_section(&p, &t, DVec3::new(0.0, 0.25, 0.0), DVec3::Y);
        assert_eq!(c.len(), 2);
        assert!(c.iter().all(|c| c.closed));
        let enclosing: Vec<_> = c
            .iter()
            .filter(|c| c.winding_about(DVec3::new(0.5, 0.0, 0.0), DVec3::Y) != 0)
            .collect();
        assert_eq!(enclosing.len(), 1);
        assert!(
            (enclosing[0]
                .radii_about(DVec3::new(0.5, 0.0, 0.0), DVec3::Y)
                .1
                - 0.03)
                < 1e-9
        );
        assert!(plane_section(&p, &t, DVec3::new(0.0, 2.0, 0.0), DVec3::Y).is_empty());
        assert!(plane_section(&p, &t, DVec3::ZERO, DVec3::ZERO).is_empty());
    }

    #[test]
    fn open_surface_gives_open_curve() {
        // The cylinder without its caps, cut along its axis: two open lines.
        let (p, t) = cylinder(0.05, 16, 3, 0.0);
        let tube = &t[..16 * 3 * 2];
        let c = plane_section(&p, tube, DVec3::new(0.0, 0.0, 0.001), DVec3::Z);
        assert_eq!(c.len(), 2);
        for curve in &c {
            assert!(!curve.closed);
            // Four vertical edges and three diagonals cross the plane.
            assert_eq!(curve.points.len(), 7);
            assert!((curve.length() - 1.0).abs() < 1e-2, "{}", curve.length());
        }
    }
}
