//! Traversal and exact point–triangle distances.

use super::{Dph, LEAF, NONE, Node, SurfaceHit};
use glam::DVec3;
use snug_numerics::gather::gather3;
use snug_numerics::par::prelude::*;

/// Which feature of a triangle a closest point lies on. Edge `k` runs from vertex `k` to
/// vertex `(k + 1) % 3`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Feature {
    /// The interior of the face.
    Face,
    /// The interior of edge `k`.
    Edge(u8),
    /// Vertex `k`.
    Vertex(u8),
}

/// The closest point of a triangle to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestPoint {
    /// The closest point.
    pub point: DVec3,
    /// Its barycentric coordinates with respect to `(a, b, c)`.
    pub barycentric: [f64; 3],
    /// The feature it lies on.
    pub feature: Feature,
}

/// Closest point of segment `a`–`b` to `p` as the parameter in `[0, 1]`.
fn segment_param(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let len2 = ab.length_squared();
    if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The exact closest point of triangle `(a, b, c)` to `p` (Ericson, *Real-Time Collision
/// Detection*, §5.1.5: Voronoi regions of vertices, then edges, then the face).
///
/// Never panics; for a degenerate triangle it returns the closest point of its edges.
#[must_use]
pub fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> ClosestPoint {
    let vertex = |k: u8| {
        let mut barycentric = [0.0; 3];
        barycentric[k as usize] = 1.0;
        ClosestPoint {
            point: [a, b, c][k as usize],
            barycentric,
            feature: Feature::Vertex(k),
        }
    };
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return vertex(0);
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return vertex(1);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 && d1 - d3 > 0.0 {
        let v = d1 / (d1 - d3);
        return ClosestPoint {
            point: a + v * ab,
            barycentric: [1.0 - v, v, 0.0],
            feature: Feature::Edge(0),
        };
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return vertex(2);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 && d2 - d6 > 0.0 {
        let w = d2 / (d2 - d6);
        return ClosestPoint {
            point: a + w * ac,
            barycentric: [1.0 - w, 0.0, w],
            feature: Feature::Edge(2),
        };
    }
    let va = d3 * d6 - d5 * d4;
    let (e1, e2) = (d4 - d3, d5 - d6);
    if va <= 0.0 && e1 >= 0.0 && e2 >= 0.0 && e1 + e2 > 0.0 {
        let w = e1 / (e1 + e2);
        return ClosestPoint {
            point: b + w * (c - b),
            barycentric: [0.0, 1.0 - w, w],
            feature: Feature::Edge(1),
        };
    }
    let sum = va + vb + vc;
    if sum > 0.0 && sum.is_finite() {
        let v = vb / sum;
        let w = vc / sum;
        return ClosestPoint {
            point: a + ab * v + ac * w,
            barycentric: [1.0 - v - w, v, w],
            feature: Feature::Face,
        };
    }
    // Degenerate triangle (or non-finite input): best of the three edges.
    let mut best: Option<(f64, ClosestPoint)> = None;
    for k in 0..3u8 {
        let (i, j) = (k as usize, (k as usize + 1) % 3);
        let (pi, pj) = ([a, b, c][i], [a, b, c][j]);
        let t = segment_param(p, pi, pj);
        let q = pi + t * (pj - pi);
        let d2 = (p - q).length_squared();
        if best.is_none_or(|(bd, _)| d2 < bd) {
            let mut barycentric = [0.0; 3];
            barycentric[i] = 1.0 - t;
            barycentric[j] = t;
            best = Some((
                d2,
                ClosestPoint {
                    point: q,
                    barycentric,
                    feature: Feature::Edge(k),
                },
            ));
        }
    }
    best.map_or_else(|| vertex(0), |(_, c)| c)
}

/// Smallest batch that is bucketed before querying (below, sorting costs more than it saves).
const SORT_MIN: usize = 2048;

/// Points per group of [`Dph::query_batch`] (consecutive in Morton order; one walk of the
/// hierarchy per group, see `query_group`).
const GROUP: usize = 16;

/// Smallest parallel work item of [`Dph::query_batch`].
const BATCH_CHUNK: usize = 512;

/// Bits of the batch bucketing key: `2^BUCKET_BITS` buckets, shared out between the axes
/// so that the cells are about cubic (an axis twice as long gets one bit more).
const BUCKET_BITS: u32 = 14;

/// Buckets of the batch bucketing.
const BUCKETS: usize = 1 << BUCKET_BITS;

/// Reused buffers of [`Dph::query_batch`].
#[derive(Default)]
struct BatchScratch {
    keys: Vec<u32>,
    /// Per axis, the key bits of each cell coordinate (Morton interleaving).
    spread: [Vec<u32>; 3],
    count: Vec<u32>,
    order: Vec<u32>,
    results: Vec<Option<SurfaceHit>>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<BatchScratch> = std::cell::RefCell::new(BatchScratch::default());
}

/// Most one-ring refinement steps per query (see [`Dph::query`]).
const MAX_WALK: usize = 4;

/// `+1` or `−1` (zero counts as outside).
#[inline]
fn sign_of(x: f64) -> f64 {
    if x < 0.0 { -1.0 } else { 1.0 }
}

impl Dph {
    /// The closest triangle among the prisms containing `p`, with the exact signed distance
    /// (positive outside), or `None` if `p` lies in no prism (outside the band) or is not
    /// finite.
    ///
    /// When the closest point on the winning triangle lies on an edge or a vertex, the
    /// triangles around that feature are also tried (up to four such one-ring steps), which
    /// repairs the cases where a tilted side plane kept the point out of the prism of the
    /// truly closest triangle (see the module docs, "Measured misses").
    #[must_use]
    pub fn query(&self, p: DVec3) -> Option<SurfaceHit> {
        if !self.root_box.contains(p) {
            return None;
        }
        let (t, h, cp, best_d2) = self.containing_closest(p)?;
        Some(self.finish(p, t, h, cp, best_d2))
    }

    /// The exact signed closest point of `triangle` to `p`, refined over the one-ring as
    /// [`Dph::query`] finishes (up to four steps to a closer triangle around the closest
    /// point's edge or vertex), with the same sign rule: the part of a query that remains once
    /// its winning prism is known (the benches measure it, docs/performance.md). Started from
    /// the answer's triangle it gives [`Dph::query`]'s answer again, unless that query's walk
    /// stopped at its four-step cap. It is a local answer: no prism or band test, and the walk
    /// stops at once when the closest point of `triangle` is interior to its face, so a caller
    /// tracking a point from its last answer gets the closest point of that neighbourhood,
    /// not necessarily of the surface. `None` if `p` is not finite or `triangle` is out of
    /// range.
    #[must_use]
    pub fn closest_from(&self, p: DVec3, triangle: u32) -> Option<SurfaceHit> {
        if !p.is_finite() {
            return None;
        }
        let tri = *self.triangles.get(triangle as usize)?;
        let [a, b, c] = gather3(&self.positions, &tri);
        let cp = closest_point_on_triangle(p, a, b, c);
        let d2 = (p - cp.point).length_squared();
        // the height as the query computes it for a containing prism (same plane, same bits)
        let h = self.leaves[self.tri_leaf[triangle as usize] as usize]
            .face
            .eval(p);
        Some(self.finish(p, triangle, h, cp, d2))
    }

    /// Among the prisms containing `p` (inside the root box), the triangle with the smallest
    /// exact distance: `(triangle, height over it, closest point, squared distance)`.
    #[inline]
    fn containing_closest(&self, p: DVec3) -> Option<(u32, f64, ClosestPoint, f64)> {
        let (cap_out, cap_in, tol) = (
            self.band.d_out + self.tol,
            self.band.d_in + self.tol,
            self.tol,
        );
        let mut best_d2 = f64::INFINITY;
        let mut best: Option<(u32, f64, ClosestPoint)> = None;
        let caps = [cap_out, cap_in, tol];
        if self.root & LEAF != 0 {
            self.test_leaf(self.root & !LEAF, p, caps, &mut best_d2, &mut best);
        } else {
            // Rounding to nearest is monotone, so the outward-rounded f32 boxes still
            // contain the rounded point whenever the exact box contains `p`.
            let pf = [p.x as f32, p.y as f32, p.z as f32];
            self.visit(
                |node| node.contains_mask(pf),
                |_, node, mask| self.test_slots(node, mask, p, caps, &mut best_d2, &mut best),
            );
        }
        let (t, h, cp) = best?;
        Some((t, h, cp, best_d2))
    }

    /// Depth-first walk of the inner nodes whose slots `select` picks: calls `leaf_slots`
    /// with every visited node (index and node) and its picked leaf slots (before descending), in the order
    /// that [`Dph::query`] uses. Needs an inner root.
    #[inline(always)]
    fn visit(&self, select: impl Fn(&Node) -> u32, mut leaf_slots: impl FnMut(u32, &Node, u32)) {
        // Median splits keep the depth ≤ 17 for n < 2^31; each level pushes ≤ 3.
        let mut stack = [0u32; 64];
        let mut sp = 0usize;
        let mut cur = self.root;
        loop {
            let node = &self.nodes[cur as usize];
            let picked = select(node);
            let leaf_hits = picked & node.leaf_mask;
            if leaf_hits != 0 {
                leaf_slots(cur, node, leaf_hits);
            }
            let mut inner = picked & !node.leaf_mask;
            if inner != 0 {
                cur = node.child[inner.trailing_zeros() as usize];
                inner &= inner - 1;
                while inner != 0 {
                    stack[sp] = node.child[inner.trailing_zeros() as usize];
                    sp += 1;
                    inner &= inner - 1;
                }
                continue;
            }
            if sp == 0 {
                break;
            }
            sp -= 1;
            cur = stack[sp];
        }
    }

    /// Tests the leaf slots `mask` of `node` (whose boxes contain `p`): the f32 packet
    /// filter of all of them at once, then the exact test of its survivors.
    #[inline(always)]
    fn test_slots(
        &self,
        node: &Node,
        mask: u32,
        p: DVec3,
        caps: [f64; 3],
        best_d2: &mut f64,
        best: &mut Option<(u32, f64, ClosestPoint)>,
    ) {
        let o = self.packet_origin;
        let q = [(p.x - o.x) as f32, (p.y - o.y) as f32, (p.z - o.z) as f32];
        let mut m = mask & self.packets[node.packet as usize].contains_mask(q, self.packet_limits);
        while m != 0 {
            let k = m.trailing_zeros() as usize;
            m &= m - 1;
            self.test_leaf(node.child[k] & !LEAF, p, caps, best_d2, best);
        }
    }

    /// [`Dph::query`] of the points `points[order[i]]` (all inside one small region, for
    /// example one Morton bucket) into `out[i]`: one walk collects the leaf slots whose
    /// boxes overlap the points' box, then each point tests only those. Gives exactly the
    /// answers of [`Dph::query`]: a point's containing leaf boxes all overlap the group's
    /// box, and the collected slots keep the walk's order, of which each point's own walk
    /// is a subsequence (same ties).
    fn query_group(
        &self,
        points: &[DVec3],
        order: &[u32],
        out: &mut [Option<SurfaceHit>],
        slots: &mut Vec<(u32, u32)>,
    ) {
        if self.root & LEAF != 0 {
            for (o, &i) in out.iter_mut().zip(order) {
                *o = self.query(points[i as usize]);
            }
            return;
        }
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for &i in order {
            let p = points[i as usize];
            if self.root_box.contains(p) {
                for (a, x) in p.to_array().into_iter().enumerate() {
                    lo[a] = lo[a].min(x as f32);
                    hi[a] = hi[a].max(x as f32);
                }
            }
        }
        slots.clear();
        if lo[0] <= hi[0] {
            self.visit(
                |node| node.overlap_mask(lo, hi),
                |index, _, mask| slots.push((index, mask)),
            );
        }
        let caps = [
            self.band.d_out + self.tol,
            self.band.d_in + self.tol,
            self.tol,
        ];
        for (o, &i) in out.iter_mut().zip(order) {
            let p = points[i as usize];
            *o = if self.root_box.contains(p) {
                let pf = [p.x as f32, p.y as f32, p.z as f32];
                let mut best_d2 = f64::INFINITY;
                let mut best: Option<(u32, f64, ClosestPoint)> = None;
                for &(n, mask) in slots.iter() {
                    let node = &self.nodes[n as usize];
                    let m = mask & node.contains_mask(pf);
                    if m != 0 {
                        self.test_slots(node, m, p, caps, &mut best_d2, &mut best);
                    }
                }
                best.map(|(t, h, cp)| self.finish(p, t, h, cp, best_d2))
            } else {
                None
            };
        }
    }

    /// Updates `best` with leaf `li` if its prism contains `p` and it is closer.
    #[inline(always)]
    fn test_leaf(
        &self,
        li: u32,
        p: DVec3,
        [cap_out, cap_in, tol]: [f64; 3],
        best_d2: &mut f64,
        best: &mut Option<(u32, f64, ClosestPoint)>,
    ) {
        let leaf = &self.leaves[li as usize];
        // Cap planes first: one dot product rejects most boxes a point is in; a prism
        // whose height already exceeds the best distance cannot improve it.
        let h = leaf.face.eval(p);
        if h <= cap_out
            && h >= -cap_in
            && h * h < *best_d2
            && leaf.sides[0].eval(p) <= tol
            && leaf.sides[1].eval(p) <= tol
            && leaf.sides[2].eval(p) <= tol
        {
            let [a, b, c] = leaf.verts;
            let cp = closest_point_on_triangle(p, a, b, c);
            let d2 = (p - cp.point).length_squared();
            if d2 < *best_d2 {
                *best_d2 = d2;
                *best = Some((leaf.triangle, h, cp));
            }
        }
    }

    /// One-ring refinement and sign of the containing-prism answer.
    fn finish(
        &self,
        p: DVec3,
        mut t: u32,
        mut h: f64,
        mut cp: ClosestPoint,
        mut best_d2: f64,
    ) -> SurfaceHit {
        // One-ring refinement: a closest point on an edge or vertex may have a closer
        // triangle around that feature whose prism excluded the point.
        for _ in 0..MAX_WALK {
            let tri = self.triangles[t as usize];
            let feature_vertices: &[u32] = match cp.feature {
                Feature::Face => break,
                Feature::Edge(k) => &[tri[k as usize], tri[(k as usize + 1) % 3]],
                Feature::Vertex(k) => &[tri[k as usize]],
            };
            let mut improved = false;
            for &v in feature_vertices {
                let (s, e) = (self.fan_start[v as usize], self.fan_start[v as usize + 1]);
                for &u in &self.fan[s as usize..e as usize] {
                    if u == t {
                        continue;
                    }
                    let [a, b, c] = gather3(&self.positions, &self.triangles[u as usize]);
                    let cu = closest_point_on_triangle(p, a, b, c);
                    let d2 = (p - cu.point).length_squared();
                    if d2 < best_d2 {
                        best_d2 = d2;
                        h = self.face_normals[u as usize].dot(p - a);
                        (t, cp, improved) = (u, cu, true);
                    }
                }
            }
            if !improved {
                break;
            }
        }
        let normal = self.face_normals[t as usize];
        let sign = match cp.feature {
            Feature::Face => sign_of(h),
            Feature::Edge(k) => {
                let nb = self.neighbors[t as usize][k as usize];
                let pseudo = if nb == NONE {
                    normal
                } else {
                    normal + self.face_normals[nb as usize]
                };
                sign_of((p - cp.point).dot(pseudo))
            }
            Feature::Vertex(k) => {
                let v = self.triangles[t as usize][k as usize];
                sign_of((p - cp.point).dot(self.vertex_pseudo_normal(v)))
            }
        };
        SurfaceHit {
            triangle: t,
            signed_distance: sign * best_d2.sqrt(),
            barycentric: cp.barycentric,
            point: cp.point,
            normal,
        }
    }

    /// Angle-weighted pseudo-normal (unnormalised) of vertex `v` over its fan.
    fn vertex_pseudo_normal(&self, v: u32) -> DVec3 {
        let (s, e) = (self.fan_start[v as usize], self.fan_start[v as usize + 1]);
        let mut sum = DVec3::ZERO;
        for &u in &self.fan[s as usize..e as usize] {
            let tri = self.triangles[u as usize];
            let Some(j) = tri.iter().position(|&x| x == v) else {
                continue;
            };
            let p0 = self.positions[tri[j] as usize];
            let e1 = self.positions[tri[(j + 1) % 3] as usize] - p0;
            let e2 = self.positions[tri[(j + 2) % 3] as usize] - p0;
            sum += e1.cross(e2).length().atan2(e1.dot(e2)) * self.face_normals[u as usize];
        }
        sum
    }

    /// [`Dph::query`] for many points, in parallel (rayon). `out` is cleared and refilled,
    /// `out[i]` answering `points[i]`; its capacity is reused. Deterministic: every point is
    /// answered independently.
    ///
    /// Large batches are first bucketed along a Morton curve over the hierarchy's box (a
    /// counting sort) and answered in groups of consecutive points, one walk of the
    /// hierarchy per group (see the module docs, "Layout"); the answers, identical to
    /// [`Dph::query`]'s, are scattered back in input order.
    pub fn query_batch(&self, points: &[DVec3], out: &mut Vec<Option<SurfaceHit>>) {
        out.clear();
        out.resize(points.len(), None);
        if points.len() < SORT_MIN {
            out.par_iter_mut()
                .zip(points.par_iter())
                .with_min_len(BATCH_CHUNK)
                .for_each(|(o, &p)| *o = self.query(p));
            return;
        }
        SCRATCH.with(|cell| {
            let mut fresh = BatchScratch::default();
            let mut guard = cell.try_borrow_mut();
            // A nested call on this thread (rayon work stealing) gets its own buffers.
            let scratch = guard.as_deref_mut().unwrap_or(&mut fresh);
            self.bucket_order(points, scratch);
            let BatchScratch { order, results, .. } = scratch;
            results.clear();
            results.resize(points.len(), None);
            results
                .par_chunks_mut(GROUP)
                .zip(order.par_chunks(GROUP))
                .with_min_len(BATCH_CHUNK / GROUP)
                .for_each_init(Vec::new, |slots, (r, o)| {
                    self.query_group(points, o, r, slots);
                });
            for (r, &i) in results.iter().zip(order.iter()) {
                out[i as usize] = *r;
            }
        });
    }

    /// Fills `scratch.order` with the point indices sorted by their Morton bucket (stable,
    /// so ties keep the input order). The root box is cut into `2^BUCKET_BITS` about cubic
    /// cells (bits given to the longest remaining cell side first), numbered along the
    /// Morton curve with the axes' bits interleaved from the most significant level down.
    fn bucket_order(&self, points: &[DVec3], scratch: &mut BatchScratch) {
        let BatchScratch {
            order,
            keys,
            count,
            spread,
            ..
        } = scratch;
        let lo = self.root_box.min;
        let extent = (self.root_box.max - lo).max(DVec3::splat(1e-300));
        let mut bits = [0u32; 3];
        let mut cell = extent.to_array();
        for _ in 0..BUCKET_BITS {
            let a = if cell[0] >= cell[1] && cell[0] >= cell[2] {
                0
            } else if cell[1] >= cell[2] {
                1
            } else {
                2
            };
            bits[a] += 1;
            cell[a] *= 0.5;
        }
        // Key bit of (axis, level), from the top: levels high to low, axes in order.
        let mut position = [[0u32; BUCKET_BITS as usize]; 3];
        let mut next = BUCKET_BITS;
        for level in (0..bits.iter().copied().max().unwrap_or(0)).rev() {
            for a in 0..3 {
                if level < bits[a] {
                    next -= 1;
                    position[a][level as usize] = next;
                }
            }
        }
        for a in 0..3 {
            let table = &mut spread[a];
            table.clear();
            table.extend((0..1u32 << bits[a]).map(|c| {
                (0..bits[a]).fold(0, |k, l| k | (((c >> l) & 1) << position[a][l as usize]))
            }));
        }
        let cells = DVec3::new(
            f64::from(1u32 << bits[0]),
            f64::from(1u32 << bits[1]),
            f64::from(1u32 << bits[2]),
        );
        let scale = cells / extent;
        let top = cells - DVec3::ONE;
        keys.clear();
        keys.extend(points.iter().map(|&p| {
            let q = ((p - lo) * scale).clamp(DVec3::ZERO, top);
            // NaN clamps to NaN and converts to 0.
            spread[0][q.x as usize] | spread[1][q.y as usize] | spread[2][q.z as usize]
        }));
        count.clear();
        count.resize(BUCKETS + 1, 0);
        for &k in keys.iter() {
            count[k as usize + 1] += 1;
        }
        for b in 0..BUCKETS {
            count[b + 1] += count[b];
        }
        order.clear();
        order.resize(points.len(), 0);
        for (i, &k) in keys.iter().enumerate() {
            let slot = &mut count[k as usize];
            order[*slot as usize] = i as u32;
            *slot += 1;
        }
    }
}

/// Brute-force reference: the triangle with the smallest exact distance to `p` over all
/// triangles (ties: the lowest index), signed with the angle-weighted pseudo-normal of the
/// closest feature (correct inside/outside for closed, consistently oriented manifolds).
///
/// O(n) per call. Triangles with an index out of range are skipped; `None` if no triangle
/// is usable or `p` is not finite.
#[must_use]
pub fn brute_force_closest(
    positions: &[DVec3],
    triangles: &[[u32; 3]],
    p: DVec3,
) -> Option<SurfaceHit> {
    if !p.is_finite() {
        return None;
    }
    let corners = |tri: &[u32; 3]| -> Option<[DVec3; 3]> {
        let g = |v: u32| positions.get(v as usize).copied();
        Some([g(tri[0])?, g(tri[1])?, g(tri[2])?])
    };
    let face_normal = |v: [DVec3; 3]| (v[1] - v[0]).cross(v[2] - v[0]).normalize_or_zero();
    let mut best: Option<(usize, f64, ClosestPoint)> = None;
    for (t, tri) in triangles.iter().enumerate() {
        let Some([a, b, c]) = corners(tri) else {
            continue;
        };
        let cp = closest_point_on_triangle(p, a, b, c);
        let d2 = (p - cp.point).length_squared();
        if best.is_none_or(|(_, bd, _)| d2 < bd) {
            best = Some((t, d2, cp));
        }
    }
    let (t, d2, cp) = best?;
    let tri = triangles[t];
    let v = corners(&tri)?;
    let normal = face_normal(v);
    let pseudo = match cp.feature {
        Feature::Face => normal,
        Feature::Edge(k) => {
            let (a, b) = (tri[k as usize], tri[(k as usize + 1) % 3]);
            let mut sum = normal;
            let mut shared = 0;
            let mut other = DVec3::ZERO;
            for (u, o) in triangles.iter().enumerate() {
                if u != t && o.contains(&a) && o.contains(&b) {
                    if let Some(ov) = corners(o) {
                        other = face_normal(ov);
                        shared += 1;
                    }
                }
            }
            if shared == 1 {
                sum += other;
            }
            sum
        }
        Feature::Vertex(k) => {
            let vi = tri[k as usize];
            let mut sum = DVec3::ZERO;
            for o in triangles {
                if let (Some(j), Some(ov)) = (o.iter().position(|&x| x == vi), corners(o)) {
                    let e1 = ov[(j + 1) % 3] - ov[j];
                    let e2 = ov[(j + 2) % 3] - ov[j];
                    let angle = e1.cross(e2).length().atan2(e1.dot(e2));
                    sum += angle * face_normal(ov);
                }
            }
            sum
        }
    };
    Some(SurfaceHit {
        triangle: t as u32,
        signed_distance: sign_of((p - cp.point).dot(pseudo)) * d2.sqrt(),
        barycentric: cp.barycentric,
        point: cp.point,
        normal,
    })
}

#[cfg(test)]
impl Dph {
    /// (inner nodes visited, leaf boxes entered, prisms containing `p`).
    pub(crate) fn traversal_stats(&self, p: DVec3) -> (usize, usize, usize) {
        let (mut inner, mut leaves, mut prisms) = (0, 0, 0);
        let mut stack = vec![(self.root, self.root_box)];
        while let Some((c, bx)) = stack.pop() {
            if !bx.contains(p) {
                continue;
            }
            if c & LEAF == 0 {
                inner += 1;
                let node = &self.nodes[c as usize];
                for k in 0..super::WIDTH {
                    if node.child[k] != NONE {
                        stack.push((node.child[k], node.slot_box(k)));
                    }
                }
            } else {
                leaves += 1;
                let leaf = &self.leaves[(c & !LEAF) as usize];
                let h = leaf.face.eval(p);
                if h <= self.band.d_out
                    && h >= -self.band.d_in
                    && leaf.sides.iter().all(|s| s.eval(p) <= self.tol)
                {
                    prisms += 1;
                }
            }
        }
        (inner, leaves, prisms)
    }
}
