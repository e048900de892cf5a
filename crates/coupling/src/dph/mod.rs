//! The Distance Prism Hierarchy (DPH): signed closest-triangle queries against the skin
//! surface inside a thin band (paper §5.1).
//!
//! # What it is
//!
//! A DPH is a bounding-volume hierarchy whose leaves hold, besides their triangle, a
//! *distance prism* around it (after Sigg, Peikert and Gross 2003, "Signed distance
//! transform using graphics hardware"). The prism of triangle `t` with outward unit normal
//! `n` is the convex region bounded by five planes:
//!
//! * two **caps** parallel to `t`, at height `+d_out` (outside) and `−d_in` (inside);
//! * three **side planes**, one through each edge of `t`, tilted to the *half-angle plane*
//!   between `t` and the triangle `t'` across that edge: the plane through the edge that
//!   contains the mean normal direction `n + n'`, i.e. the plane of points equally far from
//!   the two triangles' planes. Its outward normal is `normalize(ê × (n + n'))`, `ê` the edge
//!   direction in `t`'s counter-clockwise order. At a boundary edge (or a non-manifold edge
//!   shared by more than two triangles, or an edge whose neighbour is folded exactly back,
//!   `n + n' ≈ 0`) the side plane is the plane through the edge perpendicular to `t`.
//!
//! With tilted sides the prism is a triangular frustum (or, when the three side planes meet
//! between the caps, a truncated trihedral cone whose apex lies between the caps).
//!
//! # Why containment implies closest feature
//!
//! Two prisms sharing an edge use the *same* half-angle plane with opposite orientation, so
//! across every edge the band is split exactly between the two triangles: on `t`'s side of
//! the plane a point is at least as close to `t`'s plane as to `t'`'s. If the projection of
//! a point `p` onto `t` lies inside `t` and `|h| ≤ d` (its height over `t`), `p` is in `t`'s
//! prism; conversely, if `t` is the closest triangle and its closest point is an interior
//! point of `t`, then `p` cannot be on the far side of any of `t`'s half-angle planes (it
//! would then be closer to the neighbour's plane and, its projection lying inside the
//! neighbour, to the neighbour). Points whose closest feature is an **edge** are split by the
//! half-angle plane of that edge between its two triangles, and the one whose prism holds the
//! point reports the edge point. Around a **vertex**, however, the prisms of the fan of
//! triangles do not tile space exactly: each prism's wedge at the vertex is bounded by two
//! planes that meet in a line through the vertex, and consecutive wedges share one plane but
//! not the line, so near a non-planar vertex the wedges overlap in some directions and leave
//! small gaps in others. Overlaps are harmless (the query takes, among *all* prisms that
//! contain the point, the triangle with the smallest exact distance). Gaps are where the DPH
//! can miss: a point there is in no prism of its closest triangle. The paper accepts this;
//! see *Measured misses* below.
//!
//! The query does not trust the prism for the distance: for every containing prism it
//! computes the exact point–triangle distance (Ericson's Voronoi-region method,
//! [`closest_point_on_triangle`]), so the reported distance is exact whenever the closest
//! triangle's prism contains the point. A prism can only be skipped early when its cap
//! height `|h|` (a lower bound of the exact distance) is already no better than the best.
//!
//! # Sign
//!
//! The sign is positive on the side of the outward normal (triangles are counter-clockwise
//! seen from outside). When the closest point is interior to the face, the sign is that of
//! the height over the face. When it lies on an edge or a vertex, the sign is that of
//! `(p − q) · N` with the angle-weighted pseudo-normal `N` of that feature
//! (Bærentzen and Aanæs 2005): the sum of the two face normals for an edge, the sum of the
//! incident face normals weighted by their corner angles for a vertex (computed at query
//! time over the vertex's fan, only for the few answers that end on a vertex). For a closed,
//! consistently oriented manifold this sign is provably the inside/outside sign when `q` is
//! the globally closest point.
//!
//! # Sharp creases: the tilt clamp
//!
//! At a very sharp crease (neighbours folded almost back onto each other) the half-angle
//! plane becomes nearly parallel to the triangle and the frustum's corners, the intersections
//! of the side planes with the cap planes, fly off to infinity. For the *bounding box* only,
//! each side plane's tilt away from the perpendicular is clamped to
//! [`MAX_TILT_DEGREES`] (80°) by rotating its normal about the edge; the corners are then
//! computed from the clamped planes. Where a clamp happened, the leaf box is additionally
//! grown to the triangle's box inflated by `max(d_out, d_in)`. The containment test itself
//! keeps the exact (unclamped) planes, intersected with the leaf box: this only discards
//! points that are farther than the band from the triangle, so no point of the band is lost
//! and neighbouring prisms still share their half-angle planes exactly.
//!
//! # Refit
//!
//! The topology is fixed, so after each skin step [`Dph::refit`] recomputes, in O(n) and
//! without allocating, the face normals, the edge directions and half-angle plane normals
//! (once per undirected edge: the second triangle of an edge takes the exact negation, so
//! this gives bit for bit the planes a per-triangle computation would), the leaf planes
//! and boxes (in parallel for large surfaces), and then the inner boxes and the leaf
//! packets bottom up (nodes are stored in depth-first order, so a reverse sweep visits
//! children before parents). Only what depends on a vertex that moved (bit for bit) is
//! recomputed: the faces around it, their edges, the leaves on those edges and the nodes
//! above them, so a body of which only a region is simulated pays for that region; the
//! packets' origin is fixed at build, and the result is the same bit for bit as recomputing
//! everything (which it does when more than half the faces moved).
//!
//! # Layout
//!
//! The hierarchy is 4-ary (each inner node takes two levels of median splits, cut at
//! multiples of four, and a node over at most four triangles holds them all as leaf
//! slots, so almost all leaves sit four to a *bottom* node). Inner nodes live in one flat
//! `Vec` in depth-first order; each holds its up to four children's boxes inline, as `f32`
//! rounded outward (so they stay conservative) in structure-of-arrays form, and four child
//! references (inner node index, flagged leaf record index, or none). One node fetch and a
//! few packed comparisons decide where to descend, and leaves need no node of their own.
//!
//! A node with leaf slots also has a *packet*: the five prism planes of those leaves in
//! `f32`, relative to the centre of the hierarchy's box, structure of arrays (four cache
//! lines). The slots whose boxes contain the point are filtered by the packet, all four
//! with packed arithmetic, against the band and side limits widened by a bound of the
//! `f32` rounding (4·10⁻⁶ of the box's half-diagonal), so the filter never drops a prism
//! the exact test accepts (`packet_filter_is_conservative`). Only its survivors (about one
//! per query) touch their leaf record (the exact `f64` planes, precomputed at refit, and
//! the three corner positions, in the same depth-first order): the exact cap and side
//! tests, then the exact closest point for a containing prism whose height is below the
//! best distance so far.
//!
//! [`Dph::query_batch`] buckets large batches along a Morton curve (2¹⁴ about cubic
//! cells) and queries them in groups of 16 consecutive points: one walk collects, in walk
//! order, the leaf slots whose boxes overlap the group's box, and each point then tests
//! only those (box, packet, exact). Every leaf box containing a point overlaps the group's
//! box, and a point's own walk visits a subsequence of the same order, so the answers are
//! those of [`Dph::query`], ties included.
//!
//! # One-ring refinement (beyond the paper)
//!
//! When the band is thick compared with the local triangle size, a tilted side plane can
//! keep a point out of the prism of its truly closest triangle even though the point's
//! closest point on a *neighbouring* triangle is found. Whenever the winning closest point
//! lies on an edge or a vertex, [`Dph::query`] therefore also tries the triangles around
//! that feature (up to four steps). On the body this cut the misses from 12 to 4 of 8,351
//! points (±5 mm) and from 13 to 4 of 5,695 (±10 mm).
//!
//! # Measured misses
//!
//! The tests (`tests.rs`, seeded) compare against brute force and the generalized winding
//! number. A *miss* is a point inside the band for which the DPH returns nothing, a
//! distance more than 1e-9 above the true minimum, or a sign that disagrees with the
//! winding number.
//!
//! * icosphere (1,280 triangles, ±5 mm, plus after a refit): 0 of 4,603 and 0 of 4,000;
//! * cross-shaped extruded solid with a slot (1,016 triangles, 5 mm cells, ±4 mm: sharp
//!   90° convex and concave creases, saddle vertices, bands of two walls meeting in the
//!   slot; plus after a refit): 0 of 22,235 and 0 of 6,000;
//! * MakeHuman female skin (26,756 triangles): ±5 mm 4 of 8,351 (0.048 %), after a refit
//!   0 of 4,000; ±10 mm 4 of 5,695 (0.070 %). No point was ever in *no* prism.
//!
//! Where they are: all body misses are on the head and the feet (ears at |x| ≈ 6–7 cm and
//! the mouth, y ≈ 0.62–0.68 m; toes at y ≈ −0.80 m): small triangles with strong creases.
//! Two per band are *distance* misses: the DPH's triangle shares a vertex with the true
//! closest one (one-ring refinement does not start because the DPH's own closest point is
//! interior to its face, or the closer triangle is two rings away). The other two are
//! *sign* disagreements at the closed mouth (x ≈ 0), where the brute-force pseudo-normal
//! sign agrees with the DPH and only the winding number disagrees (most likely the lips
//! touch or interpenetrate there, so "inside" is ill-defined); they are not DPH errors. The theory's vertex gaps (see above) were
//! never hit on these surfaces: the prisms' overlaps around vertices are larger than their
//! gaps at these band/triangle-size ratios.

mod build;
mod query;
mod refit;
#[cfg(test)]
mod tests;
mod validate;

use glam::DVec3;
use snug_numerics::gather::gather3;

pub use query::{ClosestPoint, Feature, brute_force_closest, closest_point_on_triangle};

/// Index of a node in [`Dph`]'s flat node array.
pub type NodeIndex = u32;

/// Marker for "no index" (boundary edge, inner node without a leaf record).
pub(crate) const NONE: u32 = u32::MAX;

/// Largest tilt of a side plane away from the plane perpendicular to its triangle that is
/// used for the prism corners (the bounding box); see the module docs, "the tilt clamp".
pub const MAX_TILT_DEGREES: f64 = 80.0;

/// Why a DPH could not be built or refitted, or is inconsistent.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DphError {
    /// The surface has no triangles.
    #[error("the surface has no triangles; a DPH needs at least one")]
    EmptyMesh,
    /// A band distance is zero, negative or not finite.
    #[error("invalid prism band d_out = {d_out}, d_in = {d_in}: both must be finite and > 0")]
    InvalidBand {
        /// The outside distance given.
        d_out: f64,
        /// The inside distance given.
        d_in: f64,
    },
    /// A triangle references a vertex that does not exist.
    #[error("triangle {triangle} references vertex {vertex}, but there are only {len} positions")]
    IndexOutOfRange {
        /// The triangle.
        triangle: usize,
        /// The offending vertex index.
        vertex: u32,
        /// The number of positions.
        len: usize,
    },
    /// A triangle has (numerically) zero area or repeats a vertex.
    #[error("triangle {triangle} is degenerate (zero area or repeated vertex)")]
    DegenerateTriangle {
        /// The triangle.
        triangle: usize,
    },
    /// A position is NaN or infinite.
    #[error("vertex {vertex} has a non-finite position")]
    NonFinitePosition {
        /// The vertex.
        vertex: usize,
    },
    /// `refit` was given a different number of positions than `build`.
    #[error("refit got {got} positions, but the DPH was built over {expected}")]
    PositionCountMismatch {
        /// The count at build time.
        expected: usize,
        /// The count given now.
        got: usize,
    },
    /// The mesh has more triangles than a `u32` node index can address.
    #[error("too many triangles ({0}); at most 2^31 - 1 are supported")]
    TooManyTriangles(usize),
    /// [`Dph::validate`] found an inconsistency.
    #[error("DPH node {node} is inconsistent: {reason}")]
    Invalid {
        /// The node (or triangle, as the reason says).
        node: usize,
        /// What is wrong.
        reason: &'static str,
    },
}

/// Thickness of the band covered by the prisms: `d_out` outside the surface, `d_in` inside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrismBand {
    /// Distance of the outer cap from the triangle (metres, > 0).
    pub d_out: f64,
    /// Distance of the inner cap from the triangle (metres, > 0).
    pub d_in: f64,
}

impl PrismBand {
    /// A validated band.
    ///
    /// # Errors
    /// [`DphError::InvalidBand`] unless both distances are finite and positive.
    pub fn new(d_out: f64, d_in: f64) -> Result<Self, DphError> {
        let band = Self { d_out, d_in };
        band.validate()?;
        Ok(band)
    }

    /// Checks that both distances are finite and positive.
    ///
    /// # Errors
    /// [`DphError::InvalidBand`] otherwise.
    pub fn validate(&self) -> Result<(), DphError> {
        let ok = |d: f64| d.is_finite() && d > 0.0;
        if ok(self.d_out) && ok(self.d_in) {
            Ok(())
        } else {
            Err(DphError::InvalidBand {
                d_out: self.d_out,
                d_in: self.d_in,
            })
        }
    }
}

/// The answer of a query: the closest triangle among the prisms containing the point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// Index of the triangle (into the triangle list given to [`Dph::build`]).
    pub triangle: u32,
    /// Exact point–triangle distance, positive outside the surface.
    pub signed_distance: f64,
    /// Barycentric coordinates of [`Self::point`] with respect to the triangle's vertices.
    pub barycentric: [f64; 3],
    /// The closest point on the triangle.
    pub point: DVec3,
    /// The triangle's outward unit normal.
    pub normal: DVec3,
}

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: DVec3,
    /// Upper corner.
    pub max: DVec3,
}

impl Aabb {
    /// The empty box (min = +∞, max = −∞).
    pub const EMPTY: Self = Self {
        min: DVec3::splat(f64::INFINITY),
        max: DVec3::splat(f64::NEG_INFINITY),
    };

    /// The smallest box containing both.
    #[inline]
    #[must_use]
    pub fn union(self, other: Self) -> Self {
        Self {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// The box grown to contain `p`.
    #[inline]
    #[must_use]
    pub fn grow(self, p: DVec3) -> Self {
        Self {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// Whether `p` lies in the closed box (false for NaN).
    #[inline]
    #[must_use]
    pub fn contains(&self, p: DVec3) -> bool {
        // Non-short-circuit `&`: branch-free, the traversal's hottest test.
        (p.x >= self.min.x)
            & (p.y >= self.min.y)
            & (p.z >= self.min.z)
            & (p.x <= self.max.x)
            & (p.y <= self.max.y)
            & (p.z <= self.max.z)
    }

    /// Whether `other` lies in this box.
    #[inline]
    #[must_use]
    pub fn contains_box(&self, other: &Self) -> bool {
        self.contains(other.min) && self.contains(other.max)
    }
}

/// An undirected edge from `a` to `b` (its first triangle's direction) with its triangles
/// (`faces[1]` is [`NONE`] unless exactly two triangles share it).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Edge {
    pub(crate) a: u32,
    pub(crate) b: u32,
    pub(crate) faces: [u32; 2],
}

/// Flag of a triangle's edge reference whose direction is `b → a`.
pub(crate) const FLIP: u32 = 1 << 31;

/// Flag of a child reference that points at a leaf record instead of an inner node.
pub(crate) const LEAF: u32 = 1 << 31;

/// Branching factor of the hierarchy.
pub(crate) const WIDTH: usize = 4;

/// An inner node of the flat 4-ary hierarchy, holding its children's boxes inline in
/// structure-of-arrays form (`f32`, rounded outward, so they stay conservative) so that one
/// node fetch (two cache lines) and six 4-wide comparisons decide which subtrees to enter.
/// A child reference is an inner node index, `LEAF | leaf record index`, or [`NONE`] for an
/// unused slot (whose box is empty: min = +∞, max = −∞).
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
pub(crate) struct Node {
    /// Lower corners of the children's boxes, by axis then slot.
    pub(crate) min: [[f32; WIDTH]; 3],
    /// Upper corners of the children's boxes, by axis then slot.
    pub(crate) max: [[f32; WIDTH]; 3],
    /// The children.
    pub(crate) child: [u32; WIDTH],
    /// Bit `k` is set iff slot `k` holds a leaf.
    pub(crate) leaf_mask: u32,
    /// Index of this node's [`Packet`] (the prism planes of its leaf slots), or [`NONE`]
    /// if it has no leaf slot.
    pub(crate) packet: u32,
}

impl Node {
    /// A node with all slots unused.
    pub(crate) const EMPTY: Self = Self {
        min: [[f32::INFINITY; WIDTH]; 3],
        max: [[f32::NEG_INFINITY; WIDTH]; 3],
        child: [NONE; WIDTH],
        leaf_mask: 0,
        packet: NONE,
    };

    /// Bit `k` is set iff `p` (already rounded to `f32`) lies in the box of slot `k`.
    ///
    /// Written as lane-wise maxima of `min − p` and `p − max` so that it compiles to a
    /// handful of packed instructions; the sign of an IEEE difference is exact (no
    /// flush-to-zero), so `d ≤ 0` iff `min ≤ p ≤ max` on every axis. An unused slot gives
    /// `+∞`.
    #[inline(always)]
    pub(crate) fn contains_mask(&self, p: [f32; 3]) -> u32 {
        self.overlap_mask(p, p)
    }

    /// Bit `k` is set iff the box of slot `k` overlaps the closed box `[lo, hi]` (`f32`).
    #[inline(always)]
    pub(crate) fn overlap_mask(&self, lo: [f32; 3], hi: [f32; 3]) -> u32 {
        #[inline(always)]
        fn fmax(a: f32, b: f32) -> f32 {
            if a > b { a } else { b }
        }
        let mut d = [f32::NEG_INFINITY; WIDTH];
        for a in 0..3 {
            for k in 0..WIDTH {
                d[k] = fmax(fmax(d[k], self.min[a][k] - hi[a]), lo[a] - self.max[a][k]);
            }
        }
        let mut mask = 0;
        for (k, &dk) in d.iter().enumerate() {
            mask |= u32::from(dk <= 0.0) << k;
        }
        mask
    }

    /// The box of slot `k` (exact conversion of the stored `f32` corners).
    pub(crate) fn slot_box(&self, k: usize) -> Aabb {
        let g = |c: &[[f32; WIDTH]; 3]| {
            DVec3::new(f64::from(c[0][k]), f64::from(c[1][k]), f64::from(c[2][k]))
        };
        Aabb {
            min: g(&self.min),
            max: g(&self.max),
        }
    }

    /// Stores `b` in slot `k`, rounding outward to `f32`.
    pub(crate) fn set_slot_box(&mut self, k: usize, b: Aabb) {
        for a in 0..3 {
            self.min[a][k] = round_down(b.min[a]);
            self.max[a][k] = round_up(b.max[a]);
        }
    }

    /// The union of all slot boxes, in `f32` (`[min, max]` by axis).
    pub(crate) fn union_f32(&self) -> [[f32; 3]; 2] {
        let mut u = [[f32::INFINITY; 3], [f32::NEG_INFINITY; 3]];
        for a in 0..3 {
            for k in 0..WIDTH {
                u[0][a] = u[0][a].min(self.min[a][k]);
                u[1][a] = u[1][a].max(self.max[a][k]);
            }
        }
        u
    }
}

/// Largest `f32` not above `x` (`x` finite or infinite).
#[inline]
pub(crate) fn round_down(x: f64) -> f32 {
    let f = x as f32;
    if f64::from(f) > x { next_down(f) } else { f }
}

/// The next `f32` towards −∞ (`f32::next_down`, which needs Rust 1.86; MSRV is 1.85).
#[inline]
fn next_down(f: f32) -> f32 {
    if f.is_nan() || f == f32::NEG_INFINITY {
        f
    } else if f == 0.0 {
        -f32::from_bits(1)
    } else if f > 0.0 {
        f32::from_bits(f.to_bits() - 1)
    } else {
        f32::from_bits(f.to_bits() + 1)
    }
}

/// Smallest `f32` not below `x`.
#[inline]
pub(crate) fn round_up(x: f64) -> f32 {
    let f = x as f32;
    if f64::from(f) < x { -next_down(-f) } else { f }
}

/// The prism planes of a node's leaf slots in `f32`, relative to [`Dph`]'s packet origin,
/// in structure-of-arrays form: `planes[j][c][k]` is coefficient `c` (`n_x`, `n_y`, `n_z`,
/// offset) of plane `j` (0 the face, 1 to 3 the sides) of slot `k`. A conservative filter
/// (see [`Packet::contains_mask`]) in front of the exact `f64` test; four cache lines decide
/// all four slots without touching the leaf records. An unused slot has a zero face normal
/// and offset −∞, so it never passes.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
pub(crate) struct Packet {
    pub(crate) planes: [[[f32; WIDTH]; 4]; 4],
}

impl Packet {
    /// A packet with all slots unused.
    pub(crate) const EMPTY: Self = {
        let mut planes = [[[0.0; WIDTH]; 4]; 4];
        planes[0][3] = [f32::NEG_INFINITY; WIDTH];
        Self { planes }
    };

    /// Stores plane `j` of slot `k`: `normal · (x − origin) = offset − normal · origin`.
    pub(crate) fn set_plane(&mut self, j: usize, k: usize, plane: &Plane, origin: DVec3) {
        let n = plane.normal;
        let o = plane.offset - n.dot(origin);
        self.planes[j][0][k] = n.x as f32;
        self.planes[j][1][k] = n.y as f32;
        self.planes[j][2][k] = n.z as f32;
        self.planes[j][3][k] = o as f32;
    }

    /// Bit `k` is set if `q = p − origin` (rounded to `f32`) may lie in slot `k`'s prism:
    /// its face height is within `[−lim[1], lim[0]]` and every side value is at most
    /// `lim[2]`. The limits include a bound of the `f32` rounding errors, so every point
    /// that passes the exact `f64` test passes this one.
    #[inline(always)]
    pub(crate) fn contains_mask(&self, q: [f32; 3], lim: [f32; 3]) -> u32 {
        #[inline(always)]
        fn fmax(a: f32, b: f32) -> f32 {
            if a > b { a } else { b }
        }
        // Lane-wise, like `Node::contains_mask`, so that it compiles to packed instructions:
        // d ≤ 0 iff h ≤ lim[0], h ≥ −lim[1] and every side value ≤ lim[2] (exact signs of
        // IEEE differences; an unused slot gives h = +∞).
        let mut v = [[0.0f32; WIDTH]; 4];
        for (vj, c) in v.iter_mut().zip(&self.planes) {
            for k in 0..WIDTH {
                vj[k] = c[0][k] * q[0] + c[1][k] * q[1] + c[2][k] * q[2] - c[3][k];
            }
        }
        let mut d = [0.0f32; WIDTH];
        for k in 0..WIDTH {
            let h = v[0][k];
            let s = fmax(fmax(v[1][k], v[2][k]), v[3][k]);
            d[k] = fmax(fmax(h - lim[0], -lim[1] - h), s - lim[2]);
        }
        let mut mask = 0;
        for (k, &dk) in d.iter().enumerate() {
            mask |= u32::from(dk <= 0.0) << k;
        }
        mask
    }
}

/// A plane `normal · x = offset`.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Plane {
    pub(crate) normal: DVec3,
    pub(crate) offset: f64,
}

impl Plane {
    #[inline]
    pub(crate) fn eval(&self, p: DVec3) -> f64 {
        self.normal.dot(p) - self.offset
    }
}

/// Hot per-leaf data, in depth-first leaf order.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Leaf {
    /// The triangle's plane (unit outward normal, offset `n · a`).
    pub(crate) face: Plane,
    /// The three side planes (outward unit normals), edge `k` from vertex `k` to `k + 1`.
    pub(crate) sides: [Plane; 3],
    /// The triangle's corner positions.
    pub(crate) verts: [DVec3; 3],
    /// The triangle index.
    pub(crate) triangle: u32,
}

/// The Distance Prism Hierarchy over one triangle surface.
///
/// Build once with [`Dph::build`], call [`Dph::refit`] after every deformation, query with
/// [`Dph::query`] / [`Dph::query_batch`]. It keeps its own copy of the positions.
#[derive(Debug, Clone)]
pub struct Dph {
    band: PrismBand,
    triangles: Vec<[u32; 3]>,
    /// Triangle across edge `k` (from vertex `k` to `k + 1`), or [`NONE`].
    neighbors: Vec<[u32; 3]>,
    /// The undirected edges, each once.
    edges: Vec<Edge>,
    /// Per triangle edge `k`, its index into `edges`, [`FLIP`] set if it runs `b → a`.
    tri_edges: Vec<[u32; 3]>,
    /// Unit direction `a → b` of every edge (refit buffer).
    edge_dir: Vec<DVec3>,
    /// Unit normal of every manifold edge's half-angle plane, for its first triangle's
    /// direction (the other triangle's is its exact negation); zero where the triangle's
    /// own perpendicular plane is used (boundary, non-manifold, folded back). Refit buffer.
    edge_half: Vec<DVec3>,
    positions: Vec<DVec3>,
    /// Inner nodes in depth-first order (a parent before its children).
    nodes: Vec<Node>,
    /// `f32` prism planes of the nodes with leaf slots ([`Node::packet`]).
    packets: Vec<Packet>,
    /// Origin of the packets' coordinates (centre of the leaf boxes at build; kept by refits,
    /// so that a partial refit equals a full one).
    packet_origin: DVec3,
    /// Limits of [`Packet::contains_mask`]: outer cap, inner cap, sides (set at refit).
    packet_limits: [f32; 3],
    /// The root reference (an inner node, or a leaf for a one-triangle surface).
    root: u32,
    /// The box of the whole hierarchy.
    root_box: Aabb,
    leaves: Vec<Leaf>,
    /// Unit face normals, by triangle.
    face_normals: Vec<DVec3>,
    /// Leaf boxes by leaf record (refit buffer, reused).
    leaf_boxes: Vec<Aabb>,
    /// Vertex → incident triangles (CSR): triangles of vertex `v` are
    /// `fan[fan_start[v]..fan_start[v + 1]]`.
    fan_start: Vec<u32>,
    /// See `fan_start`.
    fan: Vec<u32>,
    /// Slack of the containment tests (relative to the surface size).
    tol: f64,
    /// Triangle → its leaf record.
    tri_leaf: Vec<u32>,
    /// Leaf record → the node holding it.
    leaf_node: Vec<u32>,
    /// Inner node → its parent ([`NONE`] at the root).
    node_parent: Vec<u32>,
    /// What the last refit recomputed (scratch).
    marks: refit::RefitMarks,
}

impl Dph {
    /// The band the prisms cover.
    #[must_use]
    pub fn band(&self) -> PrismBand {
        self.band
    }

    /// Number of triangles.
    #[must_use]
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Number of inner nodes (about `triangles / 3`: the tree is 4-ary and leaves are stored
    /// inline in their parents).
    #[must_use]
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// The triangles, as given to [`Dph::build`].
    #[must_use]
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The positions of the last build or refit.
    #[must_use]
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// The unit area-weighted normal of vertex `v` at the positions of the last build or
    /// refit (zero where the weighted sum vanishes): the same numbers, bit for bit, as
    /// `snug_numerics::mesh::vertex_normals` gives for `v` (its triangles' cross products
    /// summed in triangle order), from `v`'s own triangles only.
    ///
    /// # Panics
    /// If `v` is not a vertex of the surface.
    #[must_use]
    pub fn vertex_normal(&self, v: u32) -> DVec3 {
        let (s, e) = (
            self.fan_start[v as usize] as usize,
            self.fan_start[v as usize + 1] as usize,
        );
        self.fan[s..e]
            .iter()
            .fold(DVec3::ZERO, |n, &t| {
                let [a, b, c] = gather3(&self.positions, &self.triangles[t as usize]);
                n + (b - a).cross(c - a)
            })
            .normalize_or_zero()
    }

    /// The box of the whole band (the root node's box).
    #[must_use]
    pub fn bounds(&self) -> Aabb {
        self.root_box
    }

    /// Number of edges without a (unique, manifold) neighbour triangle.
    #[must_use]
    pub fn boundary_edge_count(&self) -> usize {
        self.neighbors
            .iter()
            .flatten()
            .filter(|&&n| n == NONE)
            .count()
    }
}
