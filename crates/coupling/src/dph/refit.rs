//! O(n) refit after a deformation with fixed topology: normals, half-angle planes,
//! pseudo-normals, leaf boxes, then inner boxes bottom up. Allocates nothing.

use super::build::check_surface;
use super::{
    Aabb, Dph, DphError, FLIP, LEAF, Leaf, MAX_TILT_DEGREES, NONE, Plane, PrismBand, WIDTH,
};
use glam::DVec3;
use rayon::prelude::*;

impl Dph {
    /// Refits the hierarchy to new positions of the same surface (same vertex count and
    /// triangles as at build). O(n), no allocation, no rebuild.
    ///
    /// # Errors
    /// [`DphError::PositionCountMismatch`], [`DphError::NonFinitePosition`] or
    /// [`DphError::DegenerateTriangle`]; on error the DPH keeps its previous state.
    pub fn refit(&mut self, positions: &[DVec3]) -> Result<(), DphError> {
        if positions.len() != self.positions.len() {
            return Err(DphError::PositionCountMismatch {
                expected: self.positions.len(),
                got: positions.len(),
            });
        }
        check_surface(positions, &self.triangles)?;
        self.positions.copy_from_slice(positions);
        self.update_geometry();
        Ok(())
    }

    /// Recomputes everything derived from `self.positions` (which passed `check_surface`).
    pub(super) fn update_geometry(&mut self) {
        let Self {
            band,
            triangles,
            neighbors: _,
            edges,
            tri_edges,
            edge_dir,
            edge_half,
            positions,
            nodes,
            packets,
            packet_origin,
            packet_limits,
            root,
            root_box,
            leaves,
            face_normals,
            leaf_boxes,
            fan_start: _,
            fan: _,
            tol,
        } = self;

        // 1. Unit face normals.
        let (band, tol) = (*band, *tol);
        let positions = &*positions;
        let normals = |(n, tri): (&mut DVec3, &[u32; 3])| {
            let [a, b, c] = tri.map(|v| positions[v as usize]);
            *n = (b - a).cross(c - a).normalize_or_zero();
        };
        if triangles.len() >= PAR_MIN {
            face_normals
                .par_iter_mut()
                .zip(triangles.par_iter())
                .with_min_len(PAR_MIN / 2)
                .for_each(normals);
        } else {
            face_normals
                .iter_mut()
                .zip(triangles.iter())
                .for_each(normals);
        }

        // 2. Edge directions and half-angle plane normals, each edge once (short
        // independent iterations, so the square roots and divisions overlap). A triangle
        // running an edge the other way would compute the exact negations (−(b − a) is
        // exact, n + n' = n' + n), so the per-triangle planes are what they always were.
        let face_normals = &*face_normals;
        for ((edge, dir), half) in edges
            .iter()
            .zip(edge_dir.iter_mut())
            .zip(edge_half.iter_mut())
        {
            let e = (positions[edge.b as usize] - positions[edge.a as usize]).normalize();
            *dir = e;
            *half = if edge.faces[1] != NONE {
                // Half-angle plane: contains the edge and n + n'; it vanishes only for a
                // fold back (n' = −n).
                let w = e.cross(
                    face_normals[edge.faces[0] as usize] + face_normals[edge.faces[1] as usize],
                );
                let len = w.length();
                if len > 1e-9 {
                    w * (1.0 / len)
                } else {
                    DVec3::ZERO
                }
            } else {
                DVec3::ZERO
            };
        }

        // 3. Leaf planes and boxes (independent per leaf).
        let (edge_dir, edge_half) = (&*edge_dir, &*edge_half);
        let leaf_pass = |(leaf, bx): (&mut Leaf, &mut Aabb)| {
            let t = leaf.triangle as usize;
            *bx = compute_leaf(
                leaf,
                triangles[t],
                tri_edges[t],
                [edge_dir, edge_half],
                positions,
                face_normals,
                band,
                tol,
            );
        };
        if leaves.len() >= PAR_MIN {
            leaves
                .par_iter_mut()
                .zip(leaf_boxes.par_iter_mut())
                .with_min_len(PAR_MIN / 2)
                .for_each(leaf_pass);
        } else {
            leaves
                .iter_mut()
                .zip(leaf_boxes.iter_mut())
                .for_each(leaf_pass);
        }

        // 4. Packet origin: the centre of all leaf boxes.
        let all = leaf_boxes.iter().fold(Aabb::EMPTY, |a, b| a.union(*b));
        let origin = (all.min + all.max) * 0.5;
        *packet_origin = origin;

        // 5. Inner nodes in reverse depth-first order: children before parents; the
        // packets of the leaf slots on the way.
        for i in (0..nodes.len()).rev() {
            for k in 0..WIDTH {
                let c = nodes[i].child[k];
                if c == NONE {
                    continue;
                }
                if c & LEAF != 0 {
                    let li = (c & !LEAF) as usize;
                    nodes[i].set_slot_box(k, leaf_boxes[li]);
                    let leaf = &leaves[li];
                    let packet = &mut packets[nodes[i].packet as usize];
                    packet.set_plane(0, k, &leaf.face, origin);
                    for (j, side) in leaf.sides.iter().enumerate() {
                        packet.set_plane(j + 1, k, side, origin);
                    }
                } else {
                    let [lo, hi] = nodes[c as usize].union_f32();
                    let node = &mut nodes[i];
                    for a in 0..3 {
                        node.min[a][k] = lo[a];
                        node.max[a][k] = hi[a];
                    }
                }
            }
        }
        *root_box = if *root & LEAF != 0 {
            leaf_boxes[(*root & !LEAF) as usize]
        } else {
            let node = &nodes[*root as usize];
            (0..WIDTH).fold(Aabb::EMPTY, |b, k| {
                if node.child[k] == NONE {
                    b
                } else {
                    b.union(node.slot_box(k))
                }
            })
        };

        // 6. Limits of the packet filter. Every queried point and every vertex lies in the
        // root box, so |p − origin| ≤ r. The f32 evaluation of a unit-normal plane at such a
        // point, with rounded coefficients and point, errs by at most about
        // 16 · 2⁻²⁴ · r ≈ 1e-6 · r; the slack is four times that.
        let r = (root_box.max - origin)
            .abs()
            .max((root_box.min - origin).abs())
            .length();
        let slack = 4e-6 * r + tol;
        *packet_limits = [
            super::round_up(band.d_out + slack),
            super::round_up(band.d_in + slack),
            super::round_up(slack),
        ];
    }
}

/// Fewest triangles for which the refit passes run in parallel (and twice their smallest
/// work item). Below it, rayon's fork/join costs more than the work.
const PAR_MIN: usize = 8192;

/// Sine and cosine of [`MAX_TILT_DEGREES`] (80°).
const SIN_MAX: f64 = 0.984_807_753_012_208_f64;
/// See [`SIN_MAX`].
const COS_MAX: f64 = 0.173_648_177_666_930_33_f64;
const _: () = assert!(MAX_TILT_DEGREES == 80.0);

/// Recomputes the leaf's planes (face plane and the three half-angle side planes, exact and
/// unclamped) and corner positions in place, and returns its box ([`leaf_box`], fused so
/// that edge directions are computed once).
#[allow(clippy::too_many_arguments)]
fn compute_leaf(
    leaf: &mut Leaf,
    tri: [u32; 3],
    tri_edges: [u32; 3],
    [edge_dir, edge_half]: [&[DVec3]; 2],
    positions: &[DVec3],
    face_normals: &[DVec3],
    band: PrismBand,
    tol: f64,
) -> Aabb {
    let v = tri.map(|i| positions[i as usize]);
    let n = face_normals[leaf.triangle as usize];
    let mut clamped = false;
    let mut m_clamped = [DVec3::ZERO; 3];
    for k in 0..3 {
        let a = v[k];
        let r = tri_edges[k];
        let i = (r & !FLIP) as usize;
        let (e, half) = if r & FLIP == 0 {
            (edge_dir[i], edge_half[i])
        } else {
            (-edge_dir[i], -edge_half[i])
        };
        // Outward in-plane normal of the edge (CCW triangle: interior on the left).
        let s = e.cross(n);
        // The half-angle plane's normal (e × (n + n')) · s = 1 + n·n' ≥ 0 points out of the
        // triangle; where there is none, the plane perpendicular to the triangle.
        let m = if half == DVec3::ZERO { s } else { half };
        leaf.sides[k] = Plane {
            normal: m,
            offset: m.dot(a),
        };
        m_clamped[k] = if m.dot(s) < COS_MAX {
            clamped = true;
            s * COS_MAX + n * (SIN_MAX * m.dot(n).signum())
        } else {
            m
        };
    }
    leaf.face = Plane {
        normal: n,
        offset: n.dot(v[0]),
    };
    leaf.verts = v;
    let r = band.d_out.max(band.d_in);
    let tri_box = v.iter().fold(Aabb::EMPTY, |b, &p| b.grow(p));
    let (mut lo, mut hi) = (tri_box.min - DVec3::splat(r), tri_box.max + DVec3::splat(r));
    if !clamped {
        let mut c = Aabb::EMPTY;
        for i in 0..3 {
            let w = m_clamped[(i + 2) % 3].cross(m_clamped[i]);
            let w = w * (1.0 / w.dot(n));
            c = c.grow(v[i] + band.d_out * w).grow(v[i] - band.d_in * w);
        }
        lo = lo.max(c.min);
        hi = hi.min(c.max);
    }
    Aabb {
        min: lo - DVec3::splat(tol),
        max: hi + DVec3::splat(tol),
    }
}

/// The six corners of the prism's frustum (`[outer caps at v0, v1, v2, inner caps at v0,
/// v1, v2]`), computed from the side planes with their tilt clamped to
/// [`MAX_TILT_DEGREES`], and whether any clamp happened.
pub(super) fn prism_corners(leaf: &Leaf, band: PrismBand) -> ([DVec3; 6], bool) {
    let (sin_max, cos_max) = (SIN_MAX, COS_MAX);
    let n = leaf.face.normal;
    let v = leaf.verts;
    let mut clamped = false;
    let mut m = [DVec3::ZERO; 3];
    for k in 0..3 {
        let e = (v[(k + 1) % 3] - v[k]).normalize();
        let s = e.cross(n);
        let mk = leaf.sides[k].normal;
        m[k] = if mk.dot(s) < cos_max {
            clamped = true;
            s * cos_max + n * (sin_max * mk.dot(n).signum())
        } else {
            mk
        };
    }
    let mut corners = [DVec3::ZERO; 6];
    for i in 0..3 {
        // The line through v_i shared by the side planes of edges i − 1 and i, scaled so
        // that it rises by 1 along n.
        let w = m[(i + 2) % 3].cross(m[i]);
        let w = w * (1.0 / w.dot(n));
        corners[i] = v[i] + band.d_out * w;
        corners[i + 3] = v[i] - band.d_in * w;
    }
    (corners, clamped)
}

/// The triangle's box inflated by the larger band distance: holds every point of the band
/// of this triangle.
pub(super) fn band_box(leaf: &Leaf, band: PrismBand) -> Aabb {
    let r = DVec3::splat(band.d_out.max(band.d_in));
    let b = leaf.verts.iter().fold(Aabb::EMPTY, |b, &p| b.grow(p));
    Aabb {
        min: b.min - r,
        max: b.max + r,
    }
}

/// The leaf box: box of the (clamped) prism corners intersected with the band box (or the
/// band box alone where the tilt was clamped), grown by the containment slack.
#[cfg(test)]
pub(super) fn leaf_box(leaf: &Leaf, band: PrismBand, tol: f64) -> Aabb {
    let outer = band_box(leaf, band);
    let (corners, clamped) = prism_corners(leaf, band);
    let b = if clamped {
        outer
    } else {
        let c = corners.iter().fold(Aabb::EMPTY, |b, &p| b.grow(p));
        Aabb {
            min: c.min.max(outer.min),
            max: c.max.min(outer.max),
        }
    };
    Aabb {
        min: b.min - DVec3::splat(tol),
        max: b.max + DVec3::splat(tol),
    }
}
