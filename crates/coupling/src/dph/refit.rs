//! Refit after a deformation with fixed topology: normals, half-angle planes, leaf boxes,
//! then inner boxes bottom up. Only what depends on a vertex that moved is recomputed (a
//! garment on a limb moves a few thousand of a body's vertices): the faces around the moved
//! vertices, their edges, the leaves on those edges and the nodes above them. The result is
//! bit-identical to recomputing everything. Allocates nothing once its scratch has grown.

use super::build::{check_surface, check_triangle};
use super::{
    Aabb, Dph, DphError, Edge, FLIP, LEAF, Leaf, MAX_TILT_DEGREES, NONE, Node, Packet, Plane,
    PrismBand, WIDTH,
};
use glam::DVec3;
use snug_numerics::gather::gather3;
use snug_numerics::par::prelude::*;

impl Dph {
    /// Refits the hierarchy to new positions of the same surface (same vertex count and
    /// triangles as at build): no rebuild, no allocation once its scratch has grown; the work
    /// is O(n) to find the moved vertices plus O(what depends on them).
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
        // The faces around the vertices that moved (bit for bit).
        let m = &mut self.marks;
        m.begin(
            self.triangles.len(),
            self.edges.len(),
            self.leaves.len(),
            self.nodes.len(),
        );
        m.vertices.clear();
        let same = |p: DVec3, q: DVec3| {
            p.x.to_bits() == q.x.to_bits()
                && p.y.to_bits() == q.y.to_bits()
                && p.z.to_bits() == q.z.to_bits()
        };
        for (v, (p, q)) in positions.iter().zip(&self.positions).enumerate() {
            if !same(*p, *q) {
                m.vertices.push(v as u32);
                let (a, b) = (self.fan_start[v] as usize, self.fan_start[v + 1] as usize);
                for &f in &self.fan[a..b] {
                    if m.face[f as usize] != m.generation {
                        m.face[f as usize] = m.generation;
                        m.faces.push(f);
                    }
                }
            }
        }
        if m.vertices.is_empty() {
            return Ok(());
        }
        if 2 * m.faces.len() > self.triangles.len() {
            check_surface(positions, &self.triangles)?;
            self.positions.copy_from_slice(positions);
            self.update_geometry(false);
            return Ok(());
        }
        // Only moved vertices and their faces can have become non-finite or degenerate; the
        // first offender by index, as the full check reports it.
        if let Some(&v) = m
            .vertices
            .iter()
            .find(|&&v| !positions[v as usize].is_finite())
        {
            return Err(DphError::NonFinitePosition { vertex: v as usize });
        }
        m.faces.sort_unstable();
        for &f in &m.faces {
            check_triangle(positions, f as usize, self.triangles[f as usize])?;
        }
        for &v in &m.vertices {
            self.positions[v as usize] = positions[v as usize];
        }
        self.update_moved();
        Ok(())
    }

    /// Recomputes what depends on the faces in `self.marks.faces` (their vertices moved):
    /// their normals, their edges, the leaves on those edges, and the nodes above the leaves.
    fn update_moved(&mut self) {
        let Self {
            band,
            triangles,
            edges,
            tri_edges,
            edge_dir,
            edge_half,
            positions,
            nodes,
            packets,
            packet_origin,
            leaves,
            face_normals,
            leaf_boxes,
            tol,
            tri_leaf,
            leaf_node,
            node_parent,
            marks: m,
            ..
        } = self;
        let g = m.generation;
        for &f in &m.faces {
            face_normals[f as usize] = face_normal(positions, triangles[f as usize]);
        }
        m.edges.clear();
        for &f in &m.faces {
            for r in tri_edges[f as usize] {
                let e = (r & !FLIP) as usize;
                if m.edge[e] != g {
                    m.edge[e] = g;
                    m.edges.push(e as u32);
                    (edge_dir[e], edge_half[e]) = edge_geometry(&edges[e], positions, face_normals);
                }
            }
        }
        // The leaves of the moved faces and of their edges' faces (a non-manifold edge lists
        // only its first face, and its half-angle plane is zero: its other faces depend on it
        // only through their own vertices, i.e. when they moved themselves).
        m.affected.clear();
        m.affected.extend_from_slice(&m.faces);
        for &e in &m.edges {
            m.affected
                .extend(edges[e as usize].faces.iter().filter(|&&f| f != NONE));
        }
        for &f in &m.affected {
            {
                let li = tri_leaf[f as usize] as usize;
                if m.leaf[li] == g {
                    continue;
                }
                m.leaf[li] = g;
                let t = leaves[li].triangle as usize;
                let inputs = LeafInputs {
                    edge_dir,
                    edge_half,
                    positions,
                    face_normals,
                    band: *band,
                    tol: *tol,
                };
                leaf_boxes[li] = compute_leaf(&mut leaves[li], triangles[t], tri_edges[t], &inputs);
                let mut node = leaf_node[li];
                while node != NONE && m.node[node as usize] != g {
                    m.node[node as usize] = g;
                    node = node_parent[node as usize];
                }
            }
        }
        for i in (0..nodes.len()).rev() {
            if m.node[i] == g {
                refit_node(nodes, packets, leaves, leaf_boxes, *packet_origin, i);
            }
        }
        self.update_root();
    }

    /// The root box and the packet filter's limits, from the nodes.
    fn update_root(&mut self) {
        let (root, nodes, band) = (self.root, &self.nodes, self.band);
        self.root_box = if root & LEAF != 0 {
            self.leaf_boxes[(root & !LEAF) as usize]
        } else {
            let node = &nodes[root as usize];
            (0..WIDTH).fold(Aabb::EMPTY, |b, k| {
                if node.child[k] == NONE {
                    b
                } else {
                    b.union(node.slot_box(k))
                }
            })
        };
        // Every queried point and every vertex lies in the root box, so |p − origin| ≤ r.
        // The f32 evaluation of a unit-normal plane at such a point, with rounded
        // coefficients and point, errs by at most about 16 · 2⁻²⁴ · r ≈ 1e-6 · r; the slack
        // is four times that.
        let origin = self.packet_origin;
        let r = (self.root_box.max - origin)
            .abs()
            .max((self.root_box.min - origin).abs())
            .length();
        let slack = 4e-6 * r + self.tol;
        self.packet_limits = [
            super::round_up(band.d_out + slack),
            super::round_up(band.d_in + slack),
            super::round_up(slack),
        ];
    }

    /// Recomputes everything derived from `self.positions` (which passed `check_surface`);
    /// `recentre` (at build) also sets the packets' origin to the centre of the leaf boxes.
    /// Later refits keep that origin, so that a refit of only what moved gives the same
    /// state bit for bit (the origin only bounds the packets' `f32` rounding, and
    /// `packet_limits` follow it).
    pub(super) fn update_geometry(&mut self, recentre: bool) {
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
            packet_limits: _,
            root: _,
            root_box: _,
            leaves,
            face_normals,
            leaf_boxes,
            fan_start: _,
            fan: _,
            tol,
            tri_leaf: _,
            leaf_node: _,
            node_parent: _,
            marks: _,
        } = self;

        // 1. Unit face normals.
        let (band, tol) = (*band, *tol);
        let positions = &*positions;
        let normals = |(n, tri): (&mut DVec3, &[u32; 3])| *n = face_normal(positions, *tri);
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
        let edge_pass = |((edge, dir), half): ((&Edge, &mut DVec3), &mut DVec3)| {
            (*dir, *half) = edge_geometry(edge, positions, face_normals);
        };
        if triangles.len() >= PAR_MIN {
            edges
                .par_iter()
                .zip(edge_dir.par_iter_mut())
                .zip(edge_half.par_iter_mut())
                .with_min_len(PAR_MIN / 2)
                .for_each(edge_pass);
        } else {
            edges
                .iter()
                .zip(edge_dir.iter_mut())
                .zip(edge_half.iter_mut())
                .for_each(edge_pass);
        }

        // 3. Leaf planes and boxes (independent per leaf).
        let (edge_dir, edge_half) = (&*edge_dir, &*edge_half);
        let leaf_pass = |(leaf, bx): (&mut Leaf, &mut Aabb)| {
            let t = leaf.triangle as usize;
            let inputs = LeafInputs {
                edge_dir,
                edge_half,
                positions,
                face_normals,
                band,
                tol,
            };
            *bx = compute_leaf(leaf, triangles[t], tri_edges[t], &inputs);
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

        // 4. Packet origin (at build): the centre of all leaf boxes.
        if recentre {
            let all = leaf_boxes.iter().fold(Aabb::EMPTY, |a, b| a.union(*b));
            *packet_origin = (all.min + all.max) * 0.5;
        }

        // 5. The leaf slots' boxes and packet planes (each node's own, in parallel), then the
        // inner slots in reverse depth-first order: children before parents.
        let origin = *packet_origin;
        if leaves.len() >= PAR_MIN {
            // nodes with a leaf slot own consecutive packets, in node order
            let cut = nodes.len() / 2;
            let first_packet = nodes[cut..]
                .iter()
                .find(|n| n.packet != NONE)
                .map_or(packets.len(), |n| n.packet as usize);
            let (n0, n1) = nodes.split_at_mut(cut);
            let (p0, p1) = packets.split_at_mut(first_packet);
            let leaves = &*leaves;
            snug_numerics::par::join(
                || refit_leaf_slots(n0, p0, 0, leaves, leaf_boxes, origin),
                || refit_leaf_slots(n1, p1, first_packet, leaves, leaf_boxes, origin),
            );
        } else {
            refit_leaf_slots(nodes, packets, 0, leaves, leaf_boxes, origin);
        }
        for i in (0..nodes.len()).rev() {
            refit_inner_slots(nodes, i);
        }
        // 6. The root box and the limits of the packet filter.
        self.update_root();
    }
}

/// Unit normal of a triangle (zero if degenerate).
fn face_normal(positions: &[DVec3], tri: [u32; 3]) -> DVec3 {
    let [a, b, c] = gather3(positions, &tri);
    (b - a).cross(c - a).normalize_or_zero()
}

/// Unit direction `a → b` of an edge and the unit normal of its half-angle plane (zero at
/// a boundary, non-manifold or folded-back edge).
fn edge_geometry(edge: &Edge, positions: &[DVec3], face_normals: &[DVec3]) -> (DVec3, DVec3) {
    let e = (positions[edge.b as usize] - positions[edge.a as usize]).normalize();
    let half = if edge.faces[1] != NONE {
        // Half-angle plane: contains the edge and n + n'; it vanishes only for a fold back
        // (n' = −n).
        let w =
            e.cross(face_normals[edge.faces[0] as usize] + face_normals[edge.faces[1] as usize]);
        let len = w.length();
        if len > 1e-9 {
            w * (1.0 / len)
        } else {
            DVec3::ZERO
        }
    } else {
        DVec3::ZERO
    };
    (e, half)
}

/// Node `i`'s slot boxes from its children (leaf boxes, or the children's own slots) and the
/// packet planes of its leaf slots.
fn refit_node(
    nodes: &mut [Node],
    packets: &mut [Packet],
    leaves: &[Leaf],
    leaf_boxes: &[Aabb],
    origin: DVec3,
    i: usize,
) {
    // the two kinds of slot write disjoint lanes: their order does not matter
    refit_leaf_slots(&mut nodes[i..=i], packets, 0, leaves, leaf_boxes, origin);
    refit_inner_slots(nodes, i);
}

/// The boxes and packet planes of the leaf slots of `nodes`, whose packets are `packets`
/// (the first one numbered `first_packet`).
fn refit_leaf_slots(
    nodes: &mut [Node],
    packets: &mut [Packet],
    first_packet: usize,
    leaves: &[Leaf],
    leaf_boxes: &[Aabb],
    origin: DVec3,
) {
    for node in nodes.iter_mut().filter(|n| n.leaf_mask != 0) {
        let packet = &mut packets[node.packet as usize - first_packet];
        let mut m = node.leaf_mask;
        while m != 0 {
            let k = m.trailing_zeros() as usize;
            m &= m - 1;
            let li = (node.child[k] & !LEAF) as usize;
            node.set_slot_box(k, leaf_boxes[li]);
            let leaf = &leaves[li];
            packet.set_plane(0, k, &leaf.face, origin);
            for (j, side) in leaf.sides.iter().enumerate() {
                packet.set_plane(j + 1, k, side, origin);
            }
        }
    }
}

/// Node `i`'s inner slot boxes from its children's slots (which must be current).
fn refit_inner_slots(nodes: &mut [Node], i: usize) {
    for k in 0..WIDTH {
        let c = nodes[i].child[k];
        if c == NONE || c & LEAF != 0 {
            continue;
        }
        let [lo, hi] = nodes[c as usize].union_f32();
        let node = &mut nodes[i];
        for a in 0..3 {
            node.min[a][k] = lo[a];
            node.max[a][k] = hi[a];
        }
    }
}

/// Which faces, edges, leaves and nodes a refit recomputes: an entry is marked when its
/// stamp equals the current generation, so nothing is cleared between refits.
#[derive(Clone, Debug, Default)]
pub(super) struct RefitMarks {
    generation: u32,
    face: Vec<u32>,
    edge: Vec<u32>,
    leaf: Vec<u32>,
    node: Vec<u32>,
    /// The moved vertices, ascending.
    vertices: Vec<u32>,
    /// The marked faces and edges.
    pub(super) faces: Vec<u32>,
    edges: Vec<u32>,
    /// Faces whose leaves are recomputed (the marked faces and their edges' faces).
    affected: Vec<u32>,
}

impl RefitMarks {
    /// Starts a new generation (stamps sized to the hierarchy; all reset on wrap-around).
    fn begin(&mut self, faces: usize, edges: usize, leaves: usize, nodes: usize) {
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.face.clear();
            self.edge.clear();
            self.leaf.clear();
            self.node.clear();
            self.generation = 1;
        }
        self.face.resize(faces, 0);
        self.edge.resize(edges, 0);
        self.leaf.resize(leaves, 0);
        self.node.resize(nodes, 0);
        self.faces.clear();
        self.edges.clear();
    }
}

/// Fewest triangles for which the refit passes run in parallel (and twice their smallest
/// work item). Below it, rayon's fork/join costs more than the work.
const PAR_MIN: usize = 2048;

/// Sine and cosine of [`MAX_TILT_DEGREES`] (80°).
const SIN_MAX: f64 = 0.984_807_753_012_208_f64;
/// See [`SIN_MAX`].
const COS_MAX: f64 = 0.173_648_177_666_930_33_f64;
const _: () = assert!(MAX_TILT_DEGREES == 80.0);

/// What every leaf's [`compute_leaf`] reads: per edge its direction and half-angle plane
/// normal, the surface's positions and face normals, the band and the tolerance.
#[derive(Clone, Copy)]
struct LeafInputs<'a> {
    edge_dir: &'a [DVec3],
    edge_half: &'a [DVec3],
    positions: &'a [DVec3],
    face_normals: &'a [DVec3],
    band: PrismBand,
    tol: f64,
}

/// Recomputes the leaf's planes (face plane and the three half-angle side planes, exact and
/// unclamped) and corner positions in place, and returns its box ([`leaf_box`], fused so
/// that edge directions are computed once).
fn compute_leaf(
    leaf: &mut Leaf,
    tri: [u32; 3],
    tri_edges: [u32; 3],
    inputs: &LeafInputs<'_>,
) -> Aabb {
    let LeafInputs {
        edge_dir,
        edge_half,
        positions,
        face_normals,
        band,
        tol,
    } = *inputs;
    let v = gather3(positions, &tri);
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
