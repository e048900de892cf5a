//! The Bridson-style exchange between cloth points and the skin surface (paper §5.2,
//! eqs. 7–10).
//!
//! Both sides of a contact are *virtual particles*: a weighted combination of up to three real
//! particles (`Σ w = 1`). A cloth vertex is one particle with weight 1; a point of a subdivided
//! cloth triangle is its three vertices with the point's barycentric weights; the skin side is
//! always the closest skin triangle's three vertices with the closest point's barycentrics. A
//! virtual particle's mass is `m = 1 / Σ_k w_k²/m_k` — for three skin vertices this is eq. 8's
//! `m1m2m3 / (m1m2w3² + m1m3w2² + m2m3w1²)` — so an impulse `I` on it changes the real
//! velocities by `Δv_k = w_k·I/m_k` (eq. 9) and changes its own velocity by exactly `I/m`.
//!
//! Per contact (cloth point closer than the cloth thickness to the skin):
//! 1. if approaching (`(v_c − v_s)·n < 0`), the fully inelastic normal impulse of eq. 7 makes
//!    both normal velocities equal to the momentum-weighted mean;
//! 2. Coulomb friction (eq. 10) scales the relative tangential velocity by
//!    `max(1 − μ·|Δv_n|/|v_t|, 0)` with `Δv_n` the normal velocity change of step 1 — or, for
//!    a cloth vertex, the static load it carried into the skin over the step if larger (step 4), so a
//!    resting or squeezing garment keeps its grip — shared between the two sides by the same
//!    momentum-conserving impulse;
//! 3. position correction moves the cloth point out to `thickness` above the surface without
//!    touching velocities (paper §5.2);
//! 4. (beyond the paper) the quasi-static contact reaction: the compressive normal part
//!    `r = max(0, −f·n)` of the cloth vertex's internal + gravity force, evaluated at the
//!    corrected positions ([`contact_reactions`](crate::reaction::contact_reactions)), is applied to the skin
//!    triangle's vertices (weights `w_k`) as an external force for the skin's next step. With an
//!    implicit cloth step the inelastic impulse alone carries only `m_c·Δv_n`, which for a light
//!    tight garment is orders of magnitude below its tension's normal load (`T/r` per area);
//!    without this term a tight band would not squeeze the tissue. Momentum balance: the cloth
//!    is held by the position constraint, the skin receives the equal and opposite force.
//!    The load is explicit, so its dependence on the skin's position — the garment's normal
//!    stiffness, about `4·T` per cloth vertex for tension `T` — is handed to the skin as an
//!    implicit stiffness `−K·n nᵀ` for its next step. Without it a stiff garment on soft tissue
//!    is an unstable explicit fixed-point iteration (gain `K/k_tissue > 1`: the skirt scenes
//!    blew up within 25 steps); the stiffness vanishes at rest, so the equilibrium is unchanged.
//! 5. (beyond the paper; [`ContactParams::static_friction`]) static friction in the cloth
//!    solve. Friction on velocities alone acts after the implicit cloth step has moved the
//!    cloth by `h·v` with the velocity gravity and tension gave it, so a sticking contact would
//!    creep by `g·h²·sin θ` per step on a slope (68 mm/s at 24.6° and h = 1/60 s). A contact
//!    whose slip step 2 stopped ([`ExchangeStats::sticking`]) is therefore held in the next
//!    cloth solve to the skin point's whole velocity (and back over the skin point it stuck
//!    to), and stays held while the force that hold
//!    exerts stays inside Coulomb's cone (`|f_t| ≤ μ·max(f_n, r)`); outside it the contact is
//!    released to slide with step 2's kinetic friction. The hold's tangential force is not
//!    handed to the skin (the skin feels the garment's normal load and the kinetic impulses):
//!    returning it explicitly makes the garment's in-plane stiffness an explicit load on the
//!    tissue, with loop gain `k·h²/m` of order 10² on a tight band. The stepper's cloth thread
//!    sets these holds.
//!
//! Every exchange conserves linear momentum exactly (tested). Contacts are resolved in a fixed
//! order (cloth vertices, then subdivision points), so results are deterministic.

use crate::dph::{Dph, SurfaceHit};
use glam::{DMat3, DVec3};
use snug_numerics::gather::gather3;

/// Parameters of the exchange.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactParams {
    /// Coulomb friction coefficient μ (static = kinetic; default `0.4`).
    pub friction: f64,
    /// Cloth thickness in m: a cloth point closer than this to the skin is in contact
    /// (default `0.001`, the floor the runner puts under a fabric's own thickness).
    pub thickness: f64,
    /// Subdivision level of cloth triangles: level `s` tests the `(s+1)(s+2)/2 − 3` interior
    /// lattice points of barycentric spacing `1/(s+1)` per triangle (0 = vertices only;
    /// default `1`).
    pub subdivision: u32,
    /// Apply friction during the garment's fit-in phase too (default `false`: the garment is
    /// put on frictionless and slides into place).
    pub fit_in_friction: bool,
    /// Hold the cloth vertices that press on the skin to their normal velocity in the next
    /// cloth solve (Baraff–Witkin contact constraints; beyond the paper; default `true`):
    /// without it a stiff tight garment's implicit step pulls it through the body.
    pub contact_constraints: bool,
    /// Static friction in the cloth solve (beyond the paper; default `true`; needs
    /// `contact_constraints`): a contact that friction stopped is held in the next cloth solve
    /// to the skin point's whole velocity while its hold force stays inside Coulomb's cone
    /// (module docs, step 5). Without it a sticking contact creeps by `g·h²·sin θ` per step.
    pub static_friction: bool,
}

impl Default for ContactParams {
    fn default() -> Self {
        Self {
            friction: 0.4,
            thickness: 0.001,
            subdivision: 1,
            fit_in_friction: false,
            contact_constraints: true,
            static_friction: true,
        }
    }
}

/// What the skin side looks like to the exchange: the skin surface's vertices (surface-local
/// indices, as in the DPH), their velocities and inverse masses (0 = immovable).
#[derive(Clone, Debug, Default)]
pub struct SkinSurface {
    /// Velocities of the surface vertices; the exchange changes these.
    pub v: Vec<DVec3>,
    /// Inverse masses (0 for fixed or rigid).
    pub inv_mass: Vec<f64>,
    /// Triangle areas (m²), for pressure.
    pub area: Vec<f64>,
    /// Contact reaction forces on the surface vertices (N), filled by the exchange and applied
    /// to the skin as external forces during its next step.
    pub force: Vec<DVec3>,
    /// Normal stiffness of the garment at the contacts, as `∂f/∂x` blocks per surface vertex
    /// (`−K·n nᵀ`), applied implicitly by the skin's next step.
    pub stiffness: Vec<DMat3>,
    /// The velocity change each surface vertex is expected to make over the next step: the
    /// skinned pose's, extrapolated from its last three poses (empty for a body that does not
    /// move). The contact holds aim at the skin's velocity at the end of the step the cloth is
    /// about to take, not at the end of the last one: on a limb accelerating at `a` that is the
    /// gap `a·h²` per step (2.8 mm at 10 m/s² and h = 1/60 s) the holds would otherwise open or
    /// close.
    pub dv_ahead: Vec<DVec3>,
}

/// The cloth side: flat arrays of the cloth engine.
pub struct ClothSide<'a> {
    /// Positions (corrected in place).
    pub x: &'a mut [DVec3],
    /// Velocities (changed in place).
    pub v: &'a mut [DVec3],
    /// Inverse masses (0 for pinned or handle vertices).
    pub inv_mass: &'a [f64],
    /// Triangles, for subdivision points.
    pub triangles: &'a [[u32; 3]],
    /// Normal load (N) each cloth vertex carried into the skin in the previous exchange (from
    /// [`contact_reactions`](crate::reaction::contact_reactions)); bounds static friction. Empty for none.
    pub load: &'a [f64],
    /// Step size, s.
    pub dt: f64,
}

/// Result of one exchange.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExchangeStats {
    /// Contacts found (points closer than the thickness).
    pub contacts: usize,
    /// Contacts that exchanged a normal impulse.
    pub impulses: usize,
    /// Deepest penetration (m, ≥ 0) of a cloth point below the skin before correction.
    pub max_depth_before: f64,
    /// Total normal impulse on the skin per skin triangle (N·s).
    pub triangle_impulse: Vec<f64>,
    /// Total normal reaction force on the skin per skin triangle (N), filled by
    /// [`contact_reactions`](crate::reaction::contact_reactions).
    pub triangle_force: Vec<f64>,
    /// Cloth vertices in contact and their hits (for [`contact_reactions`](crate::reaction::contact_reactions)).
    pub vertex_contacts: Vec<(u32, SurfaceHit)>,
    /// Cloth vertices whose contact static friction held in this exchange: the friction budget
    /// covered the impulse that stops their tangential slip (in increasing order).
    pub sticking: Vec<u32>,
}

/// One side of a contact: up to three particles with weights.
#[derive(Clone, Copy)]
struct Virtual {
    idx: [u32; 3],
    w: [f64; 3],
    n: usize,
}

impl Virtual {
    fn inv_mass(&self, inv: &[f64]) -> f64 {
        (0..self.n)
            .map(|k| self.w[k] * self.w[k] * inv[self.idx[k] as usize])
            .sum()
    }
    fn velocity(&self, v: &[DVec3]) -> DVec3 {
        (0..self.n)
            .map(|k| self.w[k] * v[self.idx[k] as usize])
            .sum()
    }
    /// Applies impulse `j` (eq. 9): Δv_k = w_k · j · inv_k.
    fn apply(&self, j: DVec3, v: &mut [DVec3], inv: &[f64]) {
        for k in 0..self.n {
            let i = self.idx[k] as usize;
            v[i] += self.w[k] * inv[i] * j;
        }
    }
    /// Moves the point by `d` by moving the movable particles (weights renormalised).
    fn translate(&self, d: DVec3, x: &mut [DVec3], inv: &[f64]) {
        let s: f64 = (0..self.n)
            .filter(|&k| inv[self.idx[k] as usize] > 0.0)
            .map(|k| self.w[k] * self.w[k])
            .sum();
        if s <= 0.0 {
            return;
        }
        for k in 0..self.n {
            let i = self.idx[k] as usize;
            if inv[i] > 0.0 {
                x[i] += (self.w[k] / s) * d;
            }
        }
    }
}

/// Barycentric lattice points strictly inside a triangle for subdivision level `s`.
#[must_use]
pub fn subdivision_weights(s: u32) -> Vec<[f64; 3]> {
    let n = s + 1;
    let mut out = Vec::new();
    for i in 0..=n {
        for j in 0..=n - i {
            let k = n - i - j;
            if i == n || j == n || k == n {
                continue; // corners are the vertices
            }
            if s == 0 {
                continue;
            }
            out.push([
                i as f64 / n as f64,
                j as f64 / n as f64,
                k as f64 / n as f64,
            ]);
        }
    }
    out
}

/// Exchanges impulses between one cloth point (`cloth`) and the skin at `hit`.
/// Returns the normal impulse on the skin (≥ 0, along −n) and whether static friction held the
/// point (the friction budget covered the impulse that stops its tangential slip).
fn resolve(
    hit: &SurfaceHit,
    skin_tri: [u32; 3],
    cloth: Virtual,
    c: &mut ClothSide<'_>,
    skin: &mut SkinSurface,
    p: &ContactParams,
    load_impulse: f64,
) -> (f64, bool) {
    let skin_v = Virtual {
        idx: skin_tri,
        w: hit.barycentric,
        n: 3,
    };
    let n = hit.normal;
    let inv_c = cloth.inv_mass(c.inv_mass);
    let inv_s = skin_v.inv_mass(&skin.inv_mass);
    let inv_sum = inv_c + inv_s;
    let mut jn = 0.0;
    let mut stuck = false;
    if inv_sum > 0.0 {
        let vc = cloth.velocity(c.v);
        let vs = skin_v.velocity(&skin.v);
        let vrel = vc - vs;
        let vn = vrel.dot(n);
        if vn < 0.0 {
            // eq. 7: both normal velocities become the momentum-weighted mean; the impulse on
            // the cloth side is J = −vn / (1/m_c + 1/m_s) along n.
            jn = -vn / inv_sum;
            let jvec = jn * n;
            cloth.apply(jvec, c.v, c.inv_mass);
            skin_v.apply(-jvec, &mut skin.v, &skin.inv_mass);
        }
        // eq. 10 on the relative tangential velocity. The normal impulse that bounds friction
        // is this step's inelastic impulse or, if larger, the static load carried through the
        // contact over the step (`load_impulse = r·dt`, see `contact_reactions`): a garment
        // resting on or squeezing the skin presses with r even when it no longer approaches.
        // (Not their sum: for a resting patch both are its weight's normal part.)
        let vt = vrel - vn * n;
        let vtl = vt.length();
        let budget = p.friction * jn.max(load_impulse);
        let jt_full = vtl / inv_sum; // impulse that would stop the sliding
        stuck = budget > 0.0 && budget >= jt_full;
        if vtl > 0.0 && budget > 0.0 {
            let jt = budget.min(jt_full) / vtl * -vt;
            cloth.apply(jt, c.v, c.inv_mass);
            skin_v.apply(-jt, &mut skin.v, &skin.inv_mass);
        }
    }
    // position correction (cloth only, velocities unchanged)
    if hit.signed_distance < p.thickness {
        cloth.translate((p.thickness - hit.signed_distance) * n, c.x, c.inv_mass);
    }
    (jn, stuck)
}

/// Buffers of [`exchange`], kept between exchanges so that they do not allocate. After an
/// exchange, `vertex_hits[i]` is cloth vertex `i`'s query at `vertex_x[i]`, its position
/// before the exchange's corrections ([`max_penetration_after`] reuses them).
#[derive(Clone, Debug, Default)]
pub struct ExchangeScratch {
    /// Each cloth vertex's DPH query at `vertex_x`.
    pub vertex_hits: Vec<Option<SurfaceHit>>,
    /// The cloth vertices' positions when `vertex_hits` were queried.
    pub vertex_x: Vec<DVec3>,
    points: Vec<DVec3>,
    point_hits: Vec<Option<SurfaceHit>>,
    moved: Vec<u32>,
    moved_x: Vec<DVec3>,
    subdivision: SubdivisionPoints,
}

/// The subdivision points of the cloth triangles, each once. A point on an edge belongs to
/// both triangles of the edge: they weight the same two vertices by the same two numbers
/// (the third weight is exactly 0), so either computes the same coordinates bit for bit
/// (`w₀a + w₁b + 0·c` and `w₁b + w₀a` are equal: addition commutes, `x + 0 = x`), and one
/// query serves both. An interior point is its triangle's own.
#[derive(Clone, Debug, Default)]
struct SubdivisionPoints {
    level: Option<u32>,
    triangles: Vec<[u32; 3]>,
    /// Per (triangle, lattice point), triangle-major: its index into the unique points.
    index: Vec<u32>,
    /// Per unique point: the (triangle, lattice point) whose weights compute it.
    source: Vec<(u32, u32)>,
}

impl SubdivisionPoints {
    /// Rebuilds the tables if the triangles or the level changed.
    fn update(&mut self, triangles: &[[u32; 3]], level: u32, lattice: &[[f64; 3]]) {
        if self.level == Some(level) && self.triangles == triangles {
            return;
        }
        self.level = Some(level);
        self.triangles = triangles.to_vec();
        self.index.clear();
        self.source.clear();
        let mut on_edge: std::collections::HashMap<(u32, u32, u64), u32> =
            std::collections::HashMap::new();
        for (t, tri) in triangles.iter().enumerate() {
            for (k, w) in lattice.iter().enumerate() {
                let mut fresh = || {
                    self.source.push((t as u32, k as u32));
                    (self.source.len() - 1) as u32
                };
                let zeros = w.iter().filter(|&&x| x == 0.0).count();
                let id = match w.iter().position(|&x| x == 0.0) {
                    Some(z) if zeros == 1 => {
                        // the edge's vertices, keyed by the lower vertex id and its weight
                        let (qa, qb) = ((z + 1) % 3, (z + 2) % 3);
                        let key = if tri[qa] < tri[qb] {
                            (tri[qa], tri[qb], w[qa].to_bits())
                        } else {
                            (tri[qb], tri[qa], w[qb].to_bits())
                        };
                        *on_edge.entry(key).or_insert_with(fresh)
                    }
                    _ => fresh(),
                };
                self.index.push(id);
            }
        }
    }
}

/// Runs the exchange for every cloth vertex and subdivision point against `dph`.
pub fn exchange(
    dph: &Dph,
    skin: &mut SkinSurface,
    mut cloth: ClothSide<'_>,
    p: &ContactParams,
    scratch: &mut ExchangeScratch,
) -> ExchangeStats {
    let ntri = dph.triangle_count();
    skin.force.clear();
    skin.force.resize(skin.v.len(), DVec3::ZERO);
    let mut stats = ExchangeStats {
        triangle_impulse: vec![0.0; ntri],
        triangle_force: vec![0.0; ntri],
        ..ExchangeStats::default()
    };
    let tris = dph.triangles();
    // vertices
    let ExchangeScratch {
        vertex_hits,
        vertex_x,
        points,
        point_hits,
        subdivision,
        ..
    } = scratch;
    vertex_x.clear();
    vertex_x.extend_from_slice(cloth.x);
    dph.query_batch(cloth.x, vertex_hits);
    for i in 0..cloth.x.len() {
        let Some(hit) = vertex_hits[i] else { continue };
        if hit.signed_distance >= p.thickness {
            continue;
        }
        stats.contacts += 1;
        stats.max_depth_before = stats.max_depth_before.max(-hit.signed_distance);
        let v = Virtual {
            idx: [i as u32, 0, 0],
            w: [1.0, 0.0, 0.0],
            n: 1,
        };
        let tri = tris[hit.triangle as usize];
        stats.vertex_contacts.push((i as u32, hit));
        let load = cloth.load.get(i).copied().unwrap_or(0.0) * cloth.dt;
        let (j, stuck) = resolve(&hit, tri, v, &mut cloth, skin, p, load);
        if stuck {
            stats.sticking.push(i as u32);
        }
        if j > 0.0 {
            stats.impulses += 1;
            stats.triangle_impulse[hit.triangle as usize] += j;
        }
    }
    // subdivision points
    let lattice = subdivision_weights(p.subdivision);
    if !lattice.is_empty() {
        // each point once (an edge's points serve both its triangles)
        subdivision.update(cloth.triangles, p.subdivision, &lattice);
        points.clear();
        points.extend(subdivision.source.iter().map(|&(t, k)| {
            let [a, b, c] = gather3(cloth.x, &cloth.triangles[t as usize]);
            let w = lattice[k as usize];
            w[0] * a + w[1] * b + w[2] * c
        }));
        dph.query_batch(points, point_hits);
        for (k, &u) in subdivision.index.iter().enumerate() {
            let u = u as usize;
            let Some(mut hit) = point_hits[u] else {
                continue;
            };
            let t = cloth.triangles[k / lattice.len()];
            let w = lattice[k % lattice.len()];
            // The queries ran on the points before this loop's corrections: an edge midpoint is
            // met once per adjacent triangle, and every point moves the vertices its
            // neighbours share. Take the depth from where the point is now (along the same
            // skin normal), so each is corrected once, not up to a dozen times.
            let now: DVec3 = (0..3).map(|q| w[q] * cloth.x[t[q] as usize]).sum();
            hit.signed_distance += (now - points[u]).dot(hit.normal);
            if hit.signed_distance >= p.thickness {
                continue;
            }
            stats.contacts += 1;
            stats.max_depth_before = stats.max_depth_before.max(-hit.signed_distance);
            let v = Virtual { idx: t, w, n: 3 };
            let (j, _) = resolve(
                &hit,
                tris[hit.triangle as usize],
                v,
                &mut cloth,
                skin,
                p,
                0.0,
            );
            if j > 0.0 {
                stats.impulses += 1;
                stats.triangle_impulse[hit.triangle as usize] += j;
            }
        }
    }
    stats
}

/// Deepest penetration (m, ≥ 0) of the cloth vertices below the skin.
#[must_use]
pub fn max_penetration(dph: &Dph, x: &[DVec3], hits: &mut Vec<Option<SurfaceHit>>) -> f64 {
    dph.query_batch(x, hits);
    deepest(hits)
}

/// [`max_penetration`] at `x` after an [`exchange`] against the same `dph`: only the vertices
/// that moved since their query in the exchange are queried again (a query is a function of
/// the point, so the result is the same as querying all). On return `scratch.vertex_hits`
/// holds every vertex's query at `x`.
#[must_use]
pub fn max_penetration_after(dph: &Dph, x: &[DVec3], scratch: &mut ExchangeScratch) -> f64 {
    let s = scratch;
    if s.vertex_x.len() != x.len() || s.vertex_hits.len() != x.len() {
        return max_penetration(dph, x, &mut s.vertex_hits);
    }
    let same =
        |p: DVec3, q: DVec3| p.to_array().map(f64::to_bits) == q.to_array().map(f64::to_bits);
    s.moved.clear();
    s.moved
        .extend((0..x.len() as u32).filter(|&i| !same(x[i as usize], s.vertex_x[i as usize])));
    s.moved_x.clear();
    s.moved_x.extend(s.moved.iter().map(|&i| x[i as usize]));
    dph.query_batch(&s.moved_x, &mut s.point_hits);
    for (&i, h) in s.moved.iter().zip(&s.point_hits) {
        s.vertex_hits[i as usize] = *h;
    }
    s.vertex_x.copy_from_slice(x);
    deepest(&s.vertex_hits)
}

/// The deepest `−signed_distance` (≥ 0) among `hits`.
fn deepest(hits: &[Option<SurfaceHit>]) -> f64 {
    hits.iter()
        .flatten()
        .map(|h| (-h.signed_distance).max(0.0))
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dph::PrismBand;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    /// Every (triangle, lattice point) of a jittered grid with both diagonal directions gets
    /// a unique point equal bit for bit to its own formula, and the points are shared exactly
    /// along the edges: (edges × edge points) + (triangles × interior points) of them.
    #[test]
    fn subdivision_points_are_shared_along_edges_bit_for_bit() {
        let n = 7;
        let mut rng = Pcg64::seed_from_u64(11);
        let mut rnd = || rng.random_range(-0.5..0.5);
        let x: Vec<DVec3> = (0..n * n)
            .map(|q| {
                let (i, j) = ((q % n) as f64, (q / n) as f64);
                DVec3::new(0.1 * i + 0.03 * rnd(), 0.01 * rnd(), 0.1 * j + 0.03 * rnd())
            })
            .collect();
        let id = |i: usize, j: usize| (i + n * j) as u32;
        let mut tris = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                if (i + j) % 2 == 0 {
                    tris.extend([[a, b, c], [a, c, d]]);
                } else {
                    tris.extend([[b, c, d], [b, d, a]]);
                }
            }
        }
        let mut edges: Vec<(u32, u32)> = tris
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3]))))
            .collect();
        edges.sort_unstable();
        edges.dedup();
        for level in 1..=3u32 {
            let lattice = subdivision_weights(level);
            let on_edge = lattice
                .iter()
                .filter(|w| w.iter().filter(|&&x| x == 0.0).count() == 1)
                .count();
            let mut sub = SubdivisionPoints::default();
            sub.update(&tris, level, &lattice);
            assert_eq!(sub.index.len(), tris.len() * lattice.len());
            assert_eq!(
                sub.source.len(),
                edges.len() * (on_edge / 3) + tris.len() * (lattice.len() - on_edge),
                "level {level}"
            );
            let point = |t: usize, k: usize| {
                let [a, b, c] = tris[t].map(|i| x[i as usize]);
                let w = lattice[k];
                w[0] * a + w[1] * b + w[2] * c
            };
            for (m, &u) in sub.index.iter().enumerate() {
                let (t, k) = (m / lattice.len(), m % lattice.len());
                let (ts, ks) = sub.source[u as usize];
                let (p, q) = (point(t, k), point(ts as usize, ks as usize));
                assert_eq!(
                    p.to_array().map(f64::to_bits),
                    q.to_array().map(f64::to_bits)
                );
            }
        }
    }

    /// A skin square of two triangles in the plane y = 0 (normal +Y) and one cloth triangle
    /// just above it.
    fn setup() -> (Dph, SkinSurface) {
        let p = vec![
            DVec3::new(-1.0, 0.0, -1.0),
            DVec3::new(1.0, 0.0, -1.0),
            DVec3::new(1.0, 0.0, 1.0),
            DVec3::new(-1.0, 0.0, 1.0),
        ];
        // CCW seen from +Y
        let t = vec![[0, 2, 1], [0, 3, 2]];
        let dph = Dph::build(&p, &t, PrismBand::new(0.05, 0.05).expect("band")).expect("dph");
        let skin = SkinSurface {
            v: vec![
                DVec3::new(0.0, 0.1, 0.0),
                DVec3::ZERO,
                DVec3::new(0.02, -0.05, 0.0),
                DVec3::ZERO,
            ],
            inv_mass: vec![1.0 / 0.3, 1.0 / 0.2, 1.0 / 0.4, 1.0 / 0.25],
            area: vec![2.0, 2.0],
            force: Vec::new(),
            stiffness: Vec::new(),
            dv_ahead: Vec::new(),
        };
        (dph, skin)
    }

    fn momentum(skin: &SkinSurface, cv: &[DVec3], cinv: &[f64]) -> DVec3 {
        let s: DVec3 = skin
            .v
            .iter()
            .zip(&skin.inv_mass)
            .map(|(v, i)| *v / *i)
            .sum();
        let c: DVec3 = cv.iter().zip(cinv).map(|(v, i)| *v / *i).sum();
        s + c
    }

    #[test]
    fn exchange_conserves_momentum_and_equalises_normal_velocity() {
        for subdivision in [0, 2] {
            let (dph, mut skin) = setup();
            let mut x = vec![
                DVec3::new(0.1, 0.0005, 0.2),
                DVec3::new(0.5, 0.0008, 0.1),
                DVec3::new(0.2, -0.0004, 0.6),
            ];
            let mut v = vec![
                DVec3::new(0.3, -1.0, 0.1),
                DVec3::new(0.0, -0.5, 0.0),
                DVec3::new(-0.1, -0.8, 0.2),
            ];
            let inv = vec![1.0 / 0.01, 1.0 / 0.012, 1.0 / 0.008];
            let tris = vec![[0u32, 1, 2]];
            let p0 = momentum(&skin, &v, &inv);
            let params = ContactParams {
                friction: 0.5,
                thickness: 0.001,
                subdivision,
                fit_in_friction: false,
                contact_constraints: true,
                static_friction: true,
            };
            let mut scratch = ExchangeScratch::default();
            let st = exchange(
                &dph,
                &mut skin,
                ClothSide {
                    x: &mut x,
                    v: &mut v,
                    inv_mass: &inv,
                    triangles: &tris,
                    load: &[],
                    dt: 1.0 / 60.0,
                },
                &params,
                &mut scratch,
            );
            assert!(st.impulses > 0);
            let p1 = momentum(&skin, &v, &inv);
            assert!((p1 - p0).length() < 1e-12, "momentum {p0} -> {p1}");
            // after the exchange every cloth vertex is at thickness and no longer approaching
            for i in 0..3 {
                let hit = dph.query(x[i]).expect("hit");
                assert!((hit.signed_distance - 0.001).abs() < 1e-12 || hit.signed_distance > 0.001);
            }
            // the incremental penetration check (moved vertices re-queried) is the full one
            let moved = (0..3).filter(|&i| x[i] != scratch.vertex_x[i]).count();
            assert!(moved > 0, "the correction moved vertices");
            let mut fresh = Vec::new();
            let full = max_penetration(&dph, &x, &mut fresh);
            assert_eq!(max_penetration_after(&dph, &x, &mut scratch), full);
            assert_eq!(scratch.vertex_hits, fresh);
            assert_eq!(scratch.vertex_x, x);
        }
    }

    /// Over a ridge, two cloth triangles share an edge whose midpoint (a subdivision point of
    /// both) is closer than the thickness while every vertex is clear: the midpoint ends at the
    /// thickness — corrected once, not once per triangle from the stale query.
    #[test]
    fn a_shared_subdivision_point_is_corrected_once() {
        let p = vec![
            DVec3::new(-1.0, 0.0, -1.0),
            DVec3::new(0.0, 0.01, -1.0),
            DVec3::new(1.0, 0.0, -1.0),
            DVec3::new(-1.0, 0.0, 1.0),
            DVec3::new(0.0, 0.01, 1.0),
            DVec3::new(1.0, 0.0, 1.0),
        ];
        let t = vec![[0, 3, 4], [0, 4, 1], [1, 4, 5], [1, 5, 2]];
        let dph = Dph::build(&p, &t, PrismBand::new(0.05, 0.05).expect("band")).expect("dph");
        let mut skin = SkinSurface {
            v: vec![DVec3::ZERO; 6],
            inv_mass: vec![1.0; 6],
            area: vec![1.0; 4],
            force: Vec::new(),
            stiffness: Vec::new(),
            dv_ahead: Vec::new(),
        };
        let mut x = vec![
            DVec3::new(-0.1, 0.0105, 0.0),
            DVec3::new(0.1, 0.0105, 0.0),
            DVec3::new(0.0, 0.0155, 0.1),
            DVec3::new(0.0, 0.0155, -0.1),
        ];
        let mut v = vec![DVec3::ZERO; 4];
        let inv = vec![100.0; 4];
        let tris = vec![[0u32, 1, 2], [1, 0, 3]];
        for &q in &x {
            assert!(dph.query(q).expect("hit").signed_distance > 0.001);
        }
        let mid = |x: &[DVec3]| 0.5 * (x[0] + x[1]);
        assert!(dph.query(mid(&x)).expect("hit").signed_distance < 0.001);
        let params = ContactParams {
            friction: 0.0,
            thickness: 0.001,
            subdivision: 1,
            fit_in_friction: false,
            contact_constraints: true,
            static_friction: true,
        };
        let mut scratch = ExchangeScratch::default();
        exchange(
            &dph,
            &mut skin,
            ClothSide {
                x: &mut x,
                v: &mut v,
                inv_mass: &inv,
                triangles: &tris,
                load: &[],
                dt: 1.0 / 60.0,
            },
            &params,
            &mut scratch,
        );
        let d = dph.query(mid(&x)).expect("hit").signed_distance;
        assert!(
            (d - 0.001).abs() < 1e-6,
            "midpoint at {d}, want the thickness 0.001"
        );
    }

    #[test]
    fn single_contact_normal_velocities_equal() {
        let (dph, mut skin) = setup();
        let mut x = vec![DVec3::new(0.3, 0.0002, 0.4)];
        let mut v = vec![DVec3::new(0.0, -2.0, 0.0)];
        let inv = vec![1.0 / 0.05];
        let params = ContactParams {
            friction: 0.0,
            thickness: 0.001,
            subdivision: 0,
            fit_in_friction: false,
            contact_constraints: true,
            static_friction: true,
        };
        let mut scratch = ExchangeScratch::default();
        let hit = dph.query(x[0]).expect("hit");
        exchange(
            &dph,
            &mut skin,
            ClothSide {
                x: &mut x,
                v: &mut v,
                inv_mass: &inv,
                triangles: &[],
                load: &[],
                dt: 1.0 / 60.0,
            },
            &params,
            &mut scratch,
        );
        let t = dph.triangles()[hit.triangle as usize];
        let vs: DVec3 = (0..3)
            .map(|k| hit.barycentric[k] * skin.v[t[k] as usize])
            .sum();
        assert!(
            (v[0].y - vs.y).abs() < 1e-12,
            "cloth {} vs virtual {}",
            v[0].y,
            vs.y
        );
        // frictionless: tangential cloth velocity unchanged
        assert!(v[0].x.abs() < 1e-15 && v[0].z.abs() < 1e-15);
    }

    #[test]
    fn friction_sticks_or_slides() {
        // a cloth particle sliding tangentially with a normal approach speed: μ·|vn| ≥ |vt| sticks
        for (mu, sticks) in [(0.6, true), (0.4, false)] {
            let (dph, mut skin) = setup();
            skin.inv_mass.fill(0.0); // rigid skin
            skin.v.fill(DVec3::ZERO);
            let mut x = vec![DVec3::new(0.3, 0.0005, 0.4)];
            let mut v = vec![DVec3::new(0.5, -1.0, 0.0)];
            let params = ContactParams {
                friction: mu,
                thickness: 0.001,
                subdivision: 0,
                fit_in_friction: false,
                contact_constraints: true,
                static_friction: true,
            };
            let mut scratch = ExchangeScratch::default();
            exchange(
                &dph,
                &mut skin,
                ClothSide {
                    x: &mut x,
                    v: &mut v,
                    inv_mass: &[1.0],
                    triangles: &[],
                    load: &[],
                    dt: 1.0 / 60.0,
                },
                &params,
                &mut scratch,
            );
            assert!(v[0].y.abs() < 1e-15);
            assert_eq!(v[0].x.abs() < 1e-12, sticks, "μ = {mu}: vt = {}", v[0].x);
        }
    }
}
