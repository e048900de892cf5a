//! The simulator: [`Cloth`], its [`ClothBuilder`] and the implicit step.

use crate::error::{ClothError, bad};
use crate::fabric::Fabric;
use crate::forces::{self, Hinge, Jacobian, Membrane, TriangleRest};
#[cfg(test)]
use crate::garments::Placement;
use crate::garments::{Garment, seam_gap};
use crate::params::{Attachment, ClothParams, ClothStepStats, Motion};
use crate::solver::ClothCholesky;
use glam::{DMat3, DVec2, DVec3};
use rayon::prelude::*;
use snug_numerics::gather::{gather3, gather4};
use snug_numerics::implicit::{DirectionConstraint, ImplicitSystem, LinearSolver};
use snug_numerics::solve::SolveError;
use snug_numerics::sparse::BlockPattern;
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

/// Elements per rayon task in the per-triangle kernel.
const TRI_CHUNK: usize = 512;
/// Slots / rows per rayon task in the gather passes.
const GATHER_CHUNK: usize = 2048;

/// A simulated garment. Positions `x` and velocities `v` are public: a coupling layer may
/// write them between steps (velocity changes, position corrections), except for vertices
/// where [`Cloth::is_pinned`] is true.
#[derive(Debug)]
pub struct Cloth {
    /// Positions, m.
    pub x: Vec<DVec3>,
    /// Velocities, m/s.
    pub v: Vec<DVec3>,
    /// Lumped vertex masses, kg (density × true-size rest area / 3 per triangle).
    pub mass: Vec<f64>,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
    fabric: Fabric,
    params: ClothParams,
    time: f64,
    rest: Vec<TriangleRest>,
    rest_uv: Vec<[DVec2; 3]>,
    hinges: Vec<Hinge>,
    seams: Vec<[u32; 2]>,
    attachments: Vec<Attachment>,
    /// Per vertex: index into `attachments`, or `u32::MAX`.
    driver: Vec<u32>,
    anchor: Vec<DVec3>,
    constrained: Vec<bool>,
    pattern: Arc<BlockPattern>,
    system: ImplicitSystem,
    /// Per slot: the bending Hessian at scale 1 (scalar × I), wing couplings lumped.
    bend_l: Vec<f64>,
    /// The bending couplings left out of `bend_l`'s pattern.
    wings: WingCouplings,
    /// Per slot: the unit seam Laplacian (scalar × I).
    seam_l: Vec<f64>,
    /// Per slot: minus the lumped vertex area on the diagonal (drag).
    drag_l: Vec<f64>,
    /// Per triangle: right-hand-side contribution of its three vertices.
    tri_rhs: Vec<[DVec3; 3]>,
    /// Per triangle: its nine `−(h²K + hD)` blocks, row-major.
    tri_blocks: Vec<[DMat3; 9]>,
    /// CSR: slot → sources in `tri_blocks` (flattened).
    slot_ptr: Vec<u32>,
    slot_src: Vec<u32>,
    /// CSR: vertex → sources in `tri_rhs` (flattened).
    vert_ptr: Vec<u32>,
    vert_src: Vec<u32>,
    dv: Vec<DVec3>,
    /// The cloth's own sparse Cholesky (used when `params.solver` is `Cholesky`).
    cholesky: Option<ClothCholesky>,
    /// Contact holds for the next step only (see [`Cloth::set_contact_constraints`]).
    contacts: Vec<DirectionConstraint>,
    /// Forces of the last step's holds.
    contact_forces: Vec<(u32, DVec3)>,
    /// A reshaping fit-in: per triangle the corners it starts from and goes to, and the
    /// progress last applied to `rest`.
    morph: Option<Morph>,
}

#[derive(Debug)]
struct Morph {
    shapes: MorphShapes,
    applied: f64,
}

/// What a reshaping fit-in interpolates.
#[derive(Debug)]
enum MorphShapes {
    /// 3D corners to 3D corners (rest shapes given in 3D, or the garment's own geometry):
    /// both near the body and alike in orientation; each blend is flattened.
    Corners {
        from: Vec<[DVec3; 3]>,
        to: Vec<[DVec3; 3]>,
    },
    /// 3D start corners to a pattern: each start shape is flattened and turned onto its
    /// pattern triangle ([`align_onto`]), then blended in the pattern's plane, so the rest
    /// shape ends on the pattern with warp and weft along the pattern's.
    Planar {
        from: Vec<[DVec2; 3]>,
        to: Vec<[DVec2; 3]>,
    },
}

/// `f` turned and moved to best match `t` in the least-squares sense (2D Procrustes): a morph
/// from `f` to `t` then interpolates two like-oriented shapes, so its material directions
/// (warp, weft) go smoothly to those of `t`. `f` is mirrored first when its handedness differs
/// from `t`'s (a clockwise pattern triangle, e.g. a mirrored UV island: `flatten` always gives
/// counter-clockwise ones), so the blend never passes through zero area; a mirror image is an
/// isometry, so the start metric is kept.
fn align_onto(f: [DVec2; 3], t: [DVec2; 3]) -> [DVec2; 3] {
    let area = |q: [DVec2; 3]| (q[1] - q[0]).perp_dot(q[2] - q[0]);
    let f = if area(f) * area(t) < 0.0 {
        f.map(|p| DVec2::new(-p.x, p.y))
    } else {
        f
    };
    let cf = (f[0] + f[1] + f[2]) / 3.0;
    let ct = (t[0] + t[1] + t[2]) / 3.0;
    let (mut dot, mut cross) = (0.0, 0.0);
    for i in 0..3 {
        let (a, b) = (f[i] - cf, t[i] - ct);
        dot += a.dot(b);
        cross += a.perp_dot(b);
    }
    let rot = DVec2::from_angle(cross.atan2(dot));
    f.map(|p| ct + rot.rotate(p - cf))
}

/// A contact hold for one cloth step (see [`Cloth::set_contact_constraints`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactHold {
    /// The cloth vertex.
    pub vertex: u32,
    /// The body's outward surface normal there.
    pub normal: DVec3,
    /// The velocity to end the step with, m/s (only its normal part unless `stick`).
    pub velocity: DVec3,
    /// Hold all three directions (static friction) instead of only the normal one.
    pub stick: bool,
}

/// Builds a [`Cloth`] from a [`Garment`], a [`Fabric`] and [`ClothParams`].
///
/// ```
/// use cloth_sim::{ClothBuilder, ClothParams, Fabric, garments};
/// let square = garments::rectangle(0.3, 0.3, 0.05, Default::default())?;
/// let mut cloth = ClothBuilder::new(square, Fabric::preset("cotton")?)
///     .params(ClothParams::default())
///     .pin_suggested()
///     .build()?;
/// cloth.step(1.0 / 60.0)?;
/// # Ok::<(), cloth_sim::ClothError>(())
/// ```
#[derive(Clone, Debug)]
pub struct ClothBuilder {
    garment: Garment,
    fabric: Fabric,
    params: ClothParams,
    attachments: Vec<Attachment>,
    initial: Option<Vec<DVec3>>,
    rest_shapes: Option<Vec<[DVec3; 3]>>,
    rest_from: Option<Vec<[DVec3; 3]>>,
}

impl ClothBuilder {
    /// A builder with default parameters and no pins.
    #[must_use]
    pub fn new(garment: Garment, fabric: Fabric) -> Self {
        Self {
            garment,
            fabric,
            params: ClothParams::default(),
            attachments: Vec::new(),
            initial: None,
            rest_shapes: None,
            rest_from: None,
        }
    }

    /// A fit-in that reshapes instead of scaling: during `params.fit_in` (required) each
    /// triangle's rest shape goes linearly, corner by corner, from these three 3D corners
    /// (flattened, then turned and moved onto the rest shape) to its rest shape: the pattern,
    /// [`ClothBuilder::rest_shapes`] or its geometry (the fit-in's progress
    /// `min(t / duration, 1)`; its `initial_scale` still scales on top, 1 for a pure reshape).
    /// With `from` the start geometry, a garment whose parts are shortened by different
    /// amounts, or a pattern garment started on a body, starts unstrained and tightens
    /// smoothly, its warp and weft ending along the pattern's.
    #[must_use]
    pub fn fit_in_from(mut self, from: Vec<[DVec3; 3]>) -> Self {
        self.rest_from = Some(from);
        self
    }

    /// Gives every triangle its own rest shape: three 3D corners (in the triangle's vertex
    /// order), flattened into their own plane like an OBJ garment's triangles, instead of the
    /// rest shape from the pattern or the garment's positions. The rest shapes need not fit
    /// together (e.g. a shell whose parts are shortened by different amounts).
    #[must_use]
    pub fn rest_shapes(mut self, corners: Vec<[DVec3; 3]>) -> Self {
        self.rest_shapes = Some(corners);
        self
    }

    /// Starts the cloth at these positions (one per garment vertex) instead of the garment's
    /// positions scaled by the fit-in start; the rest shape still comes from the garment. For a
    /// garment whose rest shape is not a scaled copy of a collision-free start (e.g. a shell
    /// offset from the body whose rest shape is smaller in some directions than in others).
    /// Pins and handles start here too.
    #[must_use]
    pub fn initial_positions(mut self, x: Vec<DVec3>) -> Self {
        self.initial = Some(x);
        self
    }

    /// Sets the parameters.
    #[must_use]
    pub fn params(mut self, params: ClothParams) -> Self {
        self.params = params;
        self
    }

    /// Pins vertices where they start.
    #[must_use]
    pub fn pin(mut self, vertices: impl IntoIterator<Item = u32>) -> Self {
        self.attachments.push(Attachment {
            vertices: vertices.into_iter().collect(),
            motion: Motion::Fixed,
        });
        self
    }

    /// Pins the garment's suggested pins.
    #[must_use]
    pub fn pin_suggested(self) -> Self {
        let p = self.garment.suggested_pins.clone();
        self.pin(p)
    }

    /// Drives vertices along a prescribed motion (a handle). A vertex listed in several
    /// attachments follows the last.
    #[must_use]
    pub fn attach(mut self, attachment: Attachment) -> Self {
        self.attachments.push(attachment);
        self
    }

    /// Validates everything and precomputes rest data, the sparsity pattern and slots.
    pub fn build(self) -> Result<Cloth, ClothError> {
        Cloth::build(self)
    }
}

/// Rest frame of a 3D triangle flattened into its own plane: weft (u) along the projection of
/// `X` (or `Z` when the triangle faces `X`), warp (v) perpendicular in the plane.
fn flatten(p: [DVec3; 3]) -> [DVec2; 3] {
    let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
    let refv = if n.x.abs() < 0.9 { DVec3::X } else { DVec3::Z };
    let u = (refv - n * n.dot(refv)).normalize_or_zero();
    let v = n.cross(u);
    p.map(|q| DVec2::new((q - p[0]).dot(u), (q - p[0]).dot(v)))
}

impl Cloth {
    /// Shorthand for `ClothBuilder::new(garment, fabric).params(params).build()` (no pins).
    pub fn from_garment(
        garment: Garment,
        fabric: Fabric,
        params: ClothParams,
    ) -> Result<Self, ClothError> {
        ClothBuilder::new(garment, fabric).params(params).build()
    }

    fn build(b: ClothBuilder) -> Result<Self, ClothError> {
        let ClothBuilder {
            garment: g,
            fabric,
            params,
            attachments,
            initial,
            rest_shapes,
            rest_from,
        } = b;
        fabric.validate()?;
        params.validate()?;
        let n = g.positions.len();
        if g.triangles.is_empty() {
            return Err(ClothError::Empty);
        }
        if let Some(i) = g.positions.iter().position(|p| !p.is_finite()) {
            return Err(ClothError::NonFinitePosition { vertex: i });
        }
        let check = |what: String, i: u32| -> Result<(), ClothError> {
            if (i as usize) < n {
                Ok(())
            } else {
                Err(ClothError::BadIndex {
                    what,
                    vertex: i.into(),
                    n,
                })
            }
        };
        for (k, t) in g.triangles.iter().enumerate() {
            for &i in t {
                check(format!("triangle {k}"), i)?;
            }
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                return Err(ClothError::DegenerateTriangle {
                    index: k,
                    area: 0.0,
                });
            }
        }
        for (k, s) in g.seams.iter().enumerate() {
            for &i in s {
                check(format!("seam {k}"), i)?;
            }
        }
        for (k, a) in attachments.iter().enumerate() {
            for &i in &a.vertices {
                check(format!("attachment {k}"), i)?;
            }
            a.motion.validate(&format!("attachment {k}.motion"))?;
        }
        if let Some(p) = &g.pattern {
            if p.len() != n {
                return Err(ClothError::BadPatternCoordinate {
                    vertex: p.len().min(n),
                    reason: format!("{} pattern coordinates for {n} vertices", p.len()),
                });
            }
            if let Some(i) = p.iter().position(|q| !q.is_finite()) {
                return Err(ClothError::BadPatternCoordinate {
                    vertex: i,
                    reason: "not finite".into(),
                });
            }
        }
        if let Some(r) = &rest_shapes {
            if r.len() != g.triangles.len() {
                return Err(bad(
                    "rest_shapes",
                    format!(
                        "{} rest shapes for {} triangles",
                        r.len(),
                        g.triangles.len()
                    ),
                ));
            }
            if let Some(k) = r.iter().position(|c| !c.iter().all(|p| p.is_finite())) {
                return Err(bad("rest_shapes", format!("triangle {k} is not finite")));
            }
        }
        if let Some(r) = &rest_from {
            if r.len() != g.triangles.len() {
                return Err(bad(
                    "fit_in_from",
                    format!("{} shapes for {} triangles", r.len(), g.triangles.len()),
                ));
            }
            if let Some(k) = r.iter().position(|c| !c.iter().all(|p| p.is_finite())) {
                return Err(bad("fit_in_from", format!("triangle {k} is not finite")));
            }
            if params.fit_in.is_none() {
                return Err(bad(
                    "fit_in_from",
                    "needs params.fit_in (its duration is the reshaping time)",
                ));
            }
        }
        // Rest shape per triangle.
        let mut rest = Vec::with_capacity(g.triangles.len());
        let mut rest_uv = Vec::with_capacity(g.triangles.len());
        for (k, t) in g.triangles.iter().enumerate() {
            let uv = match (&rest_shapes, &g.pattern) {
                (Some(r), _) => flatten(r[k]),
                (None, Some(p)) => gather3(p, t),
                (None, None) => flatten(gather3(&g.positions, t)),
            };
            let longest = (0..3)
                .map(|e| uv[e].distance_squared(uv[(e + 1) % 3]))
                .fold(0.0, f64::max);
            let area = 0.5 * (uv[1] - uv[0]).perp_dot(uv[2] - uv[0]).abs();
            let r = TriangleRest::new(uv).filter(|_| area > 1e-10 * longest && area > 0.0);
            match r {
                Some(r) => rest.push(r),
                None => return Err(ClothError::DegenerateTriangle { index: k, area }),
            }
            rest_uv.push(uv);
        }
        // A reshaping fit-in goes from each start shape to the triangle's rest shape: in 3D
        // to 3D rest shapes or the garment's geometry, in the plane to a pattern.
        let morph = rest_from.map(|from| match (&rest_shapes, &g.pattern) {
            (Some(r), _) => MorphShapes::Corners {
                from,
                to: r.clone(),
            },
            (None, Some(_)) => MorphShapes::Planar {
                from: from
                    .iter()
                    .zip(&rest_uv)
                    .map(|(f, t)| align_onto(flatten(*f), *t))
                    .collect(),
                to: rest_uv.clone(),
            },
            (None, None) => MorphShapes::Corners {
                from,
                to: g
                    .triangles
                    .iter()
                    .map(|t| gather3(&g.positions, t))
                    .collect(),
            },
        });
        // Hinges from interior edges (exactly two triangles).
        let mut edges: HashMap<(u32, u32), Vec<(usize, usize)>> = HashMap::new();
        for (k, t) in g.triangles.iter().enumerate() {
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                edges.entry((a.min(b), a.max(b))).or_default().push((k, e));
            }
        }
        let mut hinge_edges: Vec<_> = edges.into_iter().filter(|(_, v)| v.len() == 2).collect();
        hinge_edges.sort_unstable_by_key(|(k, _)| *k);
        let mut hinges = Vec::with_capacity(hinge_edges.len());
        for (_, tris) in &hinge_edges {
            let (t1, e1) = tris[0];
            let (t2, e2) = tris[1];
            let tri1 = g.triangles[t1];
            let tri2 = g.triangles[t2];
            let a = tri1[e1];
            let b = tri1[(e1 + 1) % 3];
            let c = tri1[(e1 + 2) % 3];
            // Corner indices of a, b and the opposite vertex in triangle 2.
            let la2 = (0..3).find(|&q| tri2[q] == a).unwrap_or(e2);
            let lb2 = (0..3).find(|&q| tri2[q] == b).unwrap_or((e2 + 1) % 3);
            let ld2 = 3 - la2 - lb2;
            let d = tri2[ld2];
            let u1 = rest_uv[t1];
            let u2 = rest_uv[t2];
            let c1 = [u1[e1], u1[(e1 + 1) % 3], u1[(e1 + 2) % 3]];
            let c2 = [u2[la2], u2[lb2], u2[ld2]];
            if let Some(h) = Hinge::new([a, b, c, d], c1, c2) {
                hinges.push(h);
            }
        }
        // Masses and lumped areas at true size.
        let sf2 = params.size_factor * params.size_factor;
        let mut mass = vec![0.0; n];
        let mut varea = vec![0.0; n];
        for (t, r) in g.triangles.iter().zip(&rest) {
            for &i in t {
                varea[i as usize] += r.area * sf2 / 3.0;
            }
        }
        for i in 0..n {
            if varea[i] <= 0.0 {
                return Err(ClothError::IsolatedVertex { vertex: i });
            }
            mass[i] = fabric.density * varea[i];
        }
        // Sparsity pattern: triangle edges and seams. A hinge's two wing vertices share no
        // edge, so their bending coupling is lumped onto the diagonal (see `WingCouplings`).
        let mut pairs = Vec::with_capacity(3 * g.triangles.len() + g.seams.len());
        for t in &g.triangles {
            pairs.extend([(t[0], t[1]), (t[1], t[2]), (t[0], t[2])]);
        }
        pairs.extend(g.seams.iter().map(|s| (s[0], s[1])));
        let pattern = Arc::new(BlockPattern::symmetric(n, pairs));
        let nnz = pattern.nnz();
        let slot = |i: u32, j: u32| -> Result<usize, ClothError> {
            pattern
                .slot(i, j)
                .ok_or_else(|| bad("pattern", format!("missing block ({i}, {j})")))
        };
        // Linear forces as scalar matrices.
        let mut bend_l = vec![0.0; nnz];
        let mut wing_pairs = Vec::new();
        for h in &hinges {
            for a in 0..4 {
                for b in 0..4 {
                    let (i, j) = (h.vertices[a], h.vertices[b]);
                    let l = -fabric.bending * h.inv_area * h.weights[a] * h.weights[b];
                    match pattern.slot(i, j) {
                        Some(s) => bend_l[s] += l,
                        None => {
                            bend_l[slot(i, i)?] -= l.abs();
                            wing_pairs.push((i, j, l));
                        }
                    }
                }
            }
        }
        let wings = WingCouplings::new(n, wing_pairs);
        let mut seam_l = vec![0.0; nnz];
        for &[a, b] in &g.seams {
            if a == b {
                continue;
            }
            seam_l[slot(a, a)?] -= 1.0;
            seam_l[slot(b, b)?] -= 1.0;
            seam_l[slot(a, b)?] += 1.0;
            seam_l[slot(b, a)?] += 1.0;
        }
        let mut drag_l = vec![0.0; nnz];
        for i in 0..n {
            drag_l[pattern.diag_slot(i)] = -varea[i];
        }
        // Gather lists: slot ← triangle blocks, vertex ← triangle rhs.
        let mut slot_count = vec![0u32; nnz + 1];
        let mut tri_slots = Vec::with_capacity(9 * g.triangles.len());
        for t in &g.triangles {
            for i in 0..3 {
                for j in 0..3 {
                    let s = slot(t[i], t[j])?;
                    tri_slots.push(s);
                    slot_count[s + 1] += 1;
                }
            }
        }
        let slot_ptr = prefix(&mut slot_count);
        let mut fill = slot_ptr.clone();
        let mut slot_src = vec![0u32; tri_slots.len()];
        for (src, &s) in tri_slots.iter().enumerate() {
            slot_src[fill[s] as usize] = src as u32;
            fill[s] += 1;
        }
        let mut vert_count = vec![0u32; n + 1];
        for t in &g.triangles {
            for &i in t {
                vert_count[i as usize + 1] += 1;
            }
        }
        let vert_ptr = prefix(&mut vert_count);
        let mut fill = vert_ptr.clone();
        let mut vert_src = vec![0u32; 3 * g.triangles.len()];
        for (k, t) in g.triangles.iter().enumerate() {
            for (c, &i) in t.iter().enumerate() {
                vert_src[fill[i as usize] as usize] = (3 * k + c) as u32;
                fill[i as usize] += 1;
            }
        }
        // Initial state: scaled about the placement centre (a mesh garment without a
        // placement of its own: about its bounding-box centre).
        let s0 = params.rest_scale(0.0);
        let centre = if g.pattern.is_some() || g.placement != crate::garments::Placement::default()
        {
            g.placement.centre
        } else {
            let (lo, hi) = g.positions.iter().fold(
                (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
                |(lo, hi), p| (lo.min(*p), hi.max(*p)),
            );
            0.5 * (lo + hi)
        };
        let x: Vec<DVec3> = match initial {
            Some(x) => {
                if x.len() != n {
                    return Err(bad(
                        "initial_positions",
                        format!("{} positions for {n} vertices", x.len()),
                    ));
                }
                if let Some(i) = x.iter().position(|p| !p.is_finite()) {
                    return Err(ClothError::NonFinitePosition { vertex: i });
                }
                x
            }
            None => g
                .positions
                .iter()
                .map(|p| centre + (*p - centre) * s0)
                .collect(),
        };
        let mut driver = vec![u32::MAX; n];
        for (k, a) in attachments.iter().enumerate() {
            for &i in &a.vertices {
                driver[i as usize] = k as u32;
            }
        }
        let constrained: Vec<bool> = driver.iter().map(|&d| d != u32::MAX).collect();
        let ntri = g.triangles.len();
        let mut cloth = Self {
            anchor: x.clone(),
            v: vec![DVec3::ZERO; n],
            x,
            mass,
            triangles: g.triangles,
            fabric,
            params,
            time: 0.0,
            rest,
            rest_uv,
            hinges,
            seams: g.seams,
            attachments,
            driver,
            constrained,
            system: ImplicitSystem::new(pattern.clone()),
            pattern,
            bend_l,
            wings,
            seam_l,
            drag_l,
            tri_rhs: vec![[DVec3::ZERO; 3]; ntri],
            tri_blocks: vec![[DMat3::ZERO; 9]; ntri],
            slot_ptr,
            slot_src,
            vert_ptr,
            vert_src,
            dv: vec![DVec3::ZERO; n],
            cholesky: None,
            contacts: Vec::new(),
            contact_forces: Vec::new(),
            morph: None,
        };
        if let Some(shapes) = morph {
            cloth.morph = Some(Morph {
                shapes,
                applied: f64::NAN,
            });
            cloth.apply_morph(0.0)?;
        }
        Ok(cloth)
    }

    /// Sets the rest shapes of a reshaping fit-in ([`ClothBuilder::fit_in_from`]) for time `t`.
    fn apply_morph(&mut self, t: f64) -> Result<(), ClothError> {
        let Some(m) = &mut self.morph else {
            return Ok(());
        };
        let a = match self.params.fit_in {
            Some(f) if f.duration > 0.0 => (t / f.duration).clamp(0.0, 1.0),
            _ => 1.0,
        };
        if a == m.applied {
            return Ok(());
        }
        let n = match &m.shapes {
            MorphShapes::Corners { from, .. } => from.len(),
            MorphShapes::Planar { from, .. } => from.len(),
        };
        let mut rest = Vec::with_capacity(n);
        for k in 0..n {
            let uv = match &m.shapes {
                MorphShapes::Corners { from, to } => {
                    flatten([0, 1, 2].map(|i| from[k][i].lerp(to[k][i], a)))
                }
                MorphShapes::Planar { from, to } => [0, 1, 2].map(|i| from[k][i].lerp(to[k][i], a)),
            };
            let area = 0.5 * (uv[1] - uv[0]).perp_dot(uv[2] - uv[0]).abs();
            match TriangleRest::new(uv).filter(|_| area > 0.0) {
                Some(r) => rest.push(r),
                None => return Err(ClothError::DegenerateTriangle { index: k, area }),
            }
        }
        self.rest = rest;
        m.applied = a;
        Ok(())
    }

    /// Simulation time, s.
    #[must_use]
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The fabric's thickness, m.
    #[must_use]
    pub fn thickness(&self) -> f64 {
        self.fabric.thickness
    }

    /// The fabric.
    #[must_use]
    pub fn fabric(&self) -> &Fabric {
        &self.fabric
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &ClothParams {
        &self.params
    }

    /// Number of vertices.
    #[must_use]
    pub fn vertex_count(&self) -> usize {
        self.x.len()
    }

    /// True if vertex `i` is pinned or handle-driven (a coupling layer must not move it);
    /// false for free vertices and out-of-range indices.
    #[must_use]
    pub fn is_pinned(&self, i: usize) -> bool {
        self.constrained.get(i).copied().unwrap_or(false)
    }

    /// The seam vertex pairs.
    #[must_use]
    pub fn seams(&self) -> &[[u32; 2]] {
        &self.seams
    }

    /// Largest distance between the two vertices of a seam, m.
    #[must_use]
    pub fn max_seam_gap(&self) -> f64 {
        seam_gap(&self.seams, &self.x)
    }

    /// Rest scale now (size factor × fit-in ramp).
    #[must_use]
    pub fn rest_scale(&self) -> f64 {
        self.params.rest_scale(self.time)
    }

    /// Current rest length of the mesh edge `(a, b)`, m; `None` if no triangle has that edge.
    #[must_use]
    pub fn rest_edge_length(&self, a: u32, b: u32) -> Option<f64> {
        let s = self.rest_scale();
        self.triangles
            .iter()
            .zip(&self.rest_uv)
            .find_map(|(t, uv)| {
                let ia = t.iter().position(|&q| q == a)?;
                let ib = t.iter().position(|&q| q == b)?;
                Some(uv[ia].distance(uv[ib]) * s)
            })
    }

    /// Per-triangle `[warp, weft, shear]` strain relative to the current rest shape:
    /// `|w_v| − 1`, `|w_u| − 1` and `w_u·w_v` (≈ the shear angle in radians for small strain).
    #[must_use]
    pub fn triangle_strains(&self) -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        self.triangle_strains_into(&mut out);
        out
    }

    /// [`Cloth::triangle_strains`] into `out` (cleared first; no allocation once `out` has the
    /// capacity).
    pub fn triangle_strains_into(&self, out: &mut Vec<[f64; 3]>) {
        let s = self.rest_scale();
        out.clear();
        out.extend(
            self.triangles
                .iter()
                .zip(&self.rest)
                .map(|(t, r)| r.strain(&gather3(&self.x, t), s)),
        );
    }

    /// The largest stretch strain (warp or weft, positive = elongation) over all triangles.
    #[must_use]
    pub fn max_strain(&self) -> f64 {
        let s = self.rest_scale();
        self.triangles
            .iter()
            .zip(&self.rest)
            .map(|(t, r)| {
                let e = r.strain(&gather3(&self.x, t), s);
                e[0].max(e[1])
            })
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Kinetic energy, J.
    #[must_use]
    pub fn kinetic_energy(&self) -> f64 {
        self.v
            .iter()
            .zip(&self.mass)
            .map(|(v, m)| 0.5 * m * v.length_squared())
            .sum()
    }

    fn membrane(&self) -> Membrane {
        let f = &self.fabric;
        let d = &self.params.damping;
        Membrane {
            k_weft: f.stretch_weft,
            k_warp: f.stretch_warp,
            k_shear: f.shear,
            d_weft: d.stretch * f.stretch_weft,
            d_warp: d.stretch * f.stretch_warp,
            d_shear: d.shear * f.shear,
        }
    }

    /// Internal (elastic, damping and seam) forces at the current state, N. Excludes gravity,
    /// drag and constraints. For diagnostics and tests; allocates (see
    /// [`Cloth::internal_forces_into`]).
    #[must_use]
    pub fn internal_forces(&self) -> Vec<DVec3> {
        let mut f = Vec::new();
        self.internal_forces_into(&mut f);
        f
    }

    /// [`Cloth::internal_forces`] into `f` (resized to one entry per vertex; no allocation once
    /// `f` has the capacity).
    pub fn internal_forces_into(&self, f: &mut Vec<DVec3>) {
        let s = self.rest_scale();
        let m = self.membrane();
        f.clear();
        f.resize(self.x.len(), DVec3::ZERO);
        for (t, r) in self.triangles.iter().zip(&self.rest) {
            let xs = gather3(&self.x, t);
            let vs = gather3(&self.v, t);
            let fe = forces::membrane_force(r, &m, s, &xs, &vs);
            for c in 0..3 {
                f[t[c] as usize] += fe[c];
            }
        }
        // Bending (linear): the lumped matrix plus what lumping took out, i.e. the exact
        // per-hinge forces (`assembled_bending_matches_elements`).
        let (inv_s2, bd) = (1.0 / (s * s), self.params.damping.bend);
        let (x, v) = (&self.x, &self.v);
        for (i, fi) in f.iter_mut().enumerate() {
            let (a, b) = self.pattern.row_range(i);
            let mut fb = self.wings.force(i, x, v, bd);
            for slot in a..b {
                let j = self.pattern.col(slot) as usize;
                fb += self.bend_l[slot] * (x[j] + bd * v[j]);
            }
            *fi += inv_s2 * fb;
        }
        self.add_seam_forces(f);
    }

    /// Adds the seam springs' forces (with damping) to `f`.
    fn add_seam_forces(&self, f: &mut [DVec3]) {
        let k = self.params.seam_stiffness_for(&self.fabric);
        for &[a, b] in &self.seams {
            let (a, b) = (a as usize, b as usize);
            let e = forces::seam_spring(
                k,
                k * self.params.damping.seam,
                &[self.x[a], self.x[b]],
                &[self.v[a], self.v[b]],
            );
            f[a] += e.force[0];
            f[b] += e.force[1];
        }
    }

    /// Elastic energy (stretch, shear, bending, seams) at the current state, J.
    #[must_use]
    pub fn elastic_energy(&self) -> f64 {
        let s = self.rest_scale();
        let m = self.membrane();
        let z3 = [DVec3::ZERO; 3];
        let z4 = [DVec3::ZERO; 4];
        let mut e = 0.0;
        for (t, r) in self.triangles.iter().zip(&self.rest) {
            let xs = gather3(&self.x, t);
            e += forces::membrane(r, &m, s, &xs, &z3, Jacobian::Exact).energy;
        }
        for h in &self.hinges {
            let xs = gather4(&self.x, &h.vertices);
            e += forces::bending(h, self.fabric.bending, 0.0, s, &xs, &z4).energy;
        }
        let k = self.params.seam_stiffness_for(&self.fabric);
        for &[a, b] in &self.seams {
            e += 0.5 * k * self.x[a as usize].distance_squared(self.x[b as usize]);
        }
        e
    }

    /// Replaces (or adds) an attachment at run time: its vertices follow `motion` from their
    /// current positions, with offsets measured from `motion.offset(now)`.
    pub fn attach(&mut self, attachment: Attachment) -> Result<(), ClothError> {
        let n = self.x.len();
        let k = self.attachments.len();
        for &i in &attachment.vertices {
            if i as usize >= n {
                return Err(ClothError::BadIndex {
                    what: format!("attachment {k}"),
                    vertex: i.into(),
                    n,
                });
            }
        }
        attachment
            .motion
            .validate(&format!("attachment {k}.motion"))?;
        let off = attachment.motion.offset(self.time);
        for &i in &attachment.vertices {
            self.driver[i as usize] = k as u32;
            self.constrained[i as usize] = true;
            self.anchor[i as usize] = self.x[i as usize] - off;
        }
        self.attachments.push(attachment);
        Ok(())
    }

    /// Contact constraints for the next step only (Baraff & Witkin 1998 §5.3). Each
    /// [`ContactHold`] ends the step with velocity `velocity` along its normal (a sliding
    /// contact, free in the tangent plane) or in full (`stick`: a static-friction contact
    /// moving with the body). A coupling layer passes the vertices pressing on a body, so the
    /// implicit solve cannot pull a tight garment through, or along, the surface it lies on in
    /// one step; the force each hold needed is read back with [`Cloth::contact_forces`].
    /// Pinned vertices, out-of-range indices and non-finite entries are ignored; the list is
    /// cleared by [`Cloth::step`].
    pub fn set_contact_constraints(&mut self, holds: impl IntoIterator<Item = ContactHold>) {
        self.contacts.clear();
        for h in holds {
            let k = h.vertex as usize;
            if k >= self.x.len() || self.constrained[k] || !h.velocity.is_finite() {
                continue;
            }
            let Some(n) = h.normal.try_normalize() else {
                continue;
            };
            self.contacts.push(DirectionConstraint {
                vertex: h.vertex,
                normal: if h.stick { None } else { Some(n) },
                dv: h.velocity - self.v[k],
            });
        }
    }

    /// The force each contact hold of the last step exerted on its vertex, N (`(vertex,
    /// force)`; empty if the step had none).
    #[must_use]
    pub fn contact_forces(&self) -> &[(u32, DVec3)] {
        &self.contact_forces
    }

    /// Frees vertex `i` (no-op if it is not constrained or out of range).
    pub fn release(&mut self, i: usize) {
        if i < self.x.len() {
            self.driver[i] = u32::MAX;
            self.constrained[i] = false;
        }
    }

    /// Solves the assembled system with [`ClothCholesky`] (analysed on first use and whenever
    /// the constrained set changes).
    fn solve_cholesky(&mut self) -> Result<snug_numerics::solve::SolveInfo, SolveError> {
        let pattern = self.system.pattern();
        let fresh = match &self.cholesky {
            Some(c) => !c.matches(pattern, &self.constrained),
            None => true,
        };
        if fresh {
            self.cholesky = Some(ClothCholesky::new(
                pattern.clone(),
                &self.constrained,
                &self.x,
            )?);
        }
        match self.cholesky.as_mut() {
            Some(c) => c.solve(&self.system.matrix, &self.system.rhs, &mut self.dv),
            None => Err(SolveError::NonFinite),
        }
    }

    /// Advances by one implicit-Euler step of `dt` seconds (Baraff–Witkin 1998).
    ///
    /// Does not allocate after the first step. On error the state is left unchanged. The step
    /// runs on one of rayon's worker threads (one entry into the pool per step), so that its
    /// parallel kernels and solve fork and join inside the pool.
    pub fn step(&mut self, dt: f64) -> Result<ClothStepStats, ClothError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(bad(
                "dt",
                format!("time step must be positive and finite, got {dt}"),
            ));
        }
        rayon::scope(|_| self.step_in_pool(dt))
    }

    /// [`Cloth::step`] on a worker thread.
    fn step_in_pool(&mut self, dt: f64) -> Result<ClothStepStats, ClothError> {
        if let Some(i) =
            (0..self.x.len()).find(|&i| !(self.x[i].is_finite() && self.v[i].is_finite()))
        {
            return Err(ClothError::Blowup {
                vertex: i,
                time: self.time,
            });
        }
        let h = dt;
        let t1 = self.time + h;
        self.apply_morph(t1)?;
        let s = self.params.rest_scale(t1);
        let mem = self.membrane();
        let t_assembly = Instant::now();
        // 1. Per-triangle kernels, in parallel, into per-element buffers.
        {
            let (x, v) = (&self.x, &self.v);
            let kernel = |((rhs, blocks), (rest, t)): ((&mut _, &mut _), (&_, &[u32; 3]))| {
                let xs = gather3(x, t);
                let vs = gather3(v, t);
                (*rhs, *blocks) = forces::membrane_step(rest, &mem, s, &xs, &vs, h);
            };
            if self.triangles.len() >= 2 * TRI_CHUNK {
                self.tri_rhs
                    .par_iter_mut()
                    .zip(self.tri_blocks.par_iter_mut())
                    .zip(self.rest.par_iter().zip(self.triangles.par_iter()))
                    .with_min_len(TRI_CHUNK)
                    .for_each(kernel);
            } else {
                self.tri_rhs
                    .iter_mut()
                    .zip(self.tri_blocks.iter_mut())
                    .zip(self.rest.iter().zip(self.triangles.iter()))
                    .for_each(kernel);
            }
        }
        // 2. Deterministic gather into the system (each output summed by one task in a fixed
        //    order), plus the linear forces (bending, seams, drag) and gravity.
        self.system.begin(h, &self.mass);
        let inv_s2 = 1.0 / (s * s);
        let ks = self.params.seam_stiffness_for(&self.fabric);
        let kd_s = ks * self.params.damping.seam;
        let bd = self.params.damping.bend;
        let air = self.params.air_drag;
        let lin = |slot: usize, bend_l: &[f64], seam_l: &[f64], drag_l: &[f64]| {
            let b = bend_l[slot] * inv_s2;
            let k = b + ks * seam_l[slot];
            let d = bd * b + kd_s * seam_l[slot] + air * drag_l[slot];
            (k, d)
        };
        {
            let tb = self.tri_blocks.as_flattened();
            let (sp, ss) = (&self.slot_ptr, &self.slot_src);
            let (bl, sl, dl) = (&self.bend_l, &self.seam_l, &self.drag_l);
            let gather = |(slot, b): (usize, &mut DMat3)| {
                let mut acc = *b;
                for &src in &ss[sp[slot] as usize..sp[slot + 1] as usize] {
                    acc += tb[src as usize];
                }
                let (k, d) = lin(slot, bl, sl, dl);
                let c = -(h * h * k + h * d);
                acc.x_axis.x += c;
                acc.y_axis.y += c;
                acc.z_axis.z += c;
                *b = acc;
            };
            let blocks = &mut self.system.matrix.blocks;
            if blocks.len() >= 2 * GATHER_CHUNK {
                blocks
                    .par_iter_mut()
                    .enumerate()
                    .with_min_len(GATHER_CHUNK)
                    .for_each(gather);
            } else {
                blocks.iter_mut().enumerate().for_each(gather);
            }
        }
        {
            let tr = self.tri_rhs.as_flattened();
            let (vp, vs) = (&self.vert_ptr, &self.vert_src);
            let (bl, sl, dl) = (&self.bend_l, &self.seam_l, &self.drag_l);
            let (x, v, m) = (&self.x, &self.v, &self.mass);
            let pat = &*self.pattern;
            let wings = &self.wings;
            let g = self.params.gravity;
            let row = |(i, r): (usize, &mut DVec3)| {
                let mut acc = DVec3::ZERO;
                for &src in &vs[vp[i] as usize..vp[i + 1] as usize] {
                    acc += tr[src as usize];
                }
                let mut f = m[i] * g;
                let (a, b) = pat.row_range(i);
                for slot in a..b {
                    let j = pat.col(slot) as usize;
                    let (k, d) = lin(slot, bl, sl, dl);
                    f += k * (x[j] + h * v[j]) + d * v[j];
                }
                // The exact bending force: what lumping took out of `bend_l`.
                f += inv_s2 * wings.force(i, x, v, bd);
                *r = acc + h * f;
            };
            let rhs = &mut self.system.rhs;
            if rhs.len() >= 2 * GATHER_CHUNK {
                rhs.par_iter_mut()
                    .enumerate()
                    .with_min_len(GATHER_CHUNK)
                    .for_each(row);
            } else {
                rhs.iter_mut().enumerate().for_each(row);
            }
        }
        // 3. Constrained rows: Δv = (p(t+h) − x)/h − v. Free rows keep the last Δv (warm start).
        for i in 0..self.x.len() {
            let d = self.driver[i];
            if d != u32::MAX {
                let p = self.anchor[i] + self.attachments[d as usize].motion.offset(t1);
                self.dv[i] = (p - self.x[i]) / h - self.v[i];
            } else if !self.dv[i].is_finite() {
                self.dv[i] = DVec3::ZERO;
            }
        }
        let time = self.time;
        self.system.apply_direction_constraints(&self.contacts);
        self.contacts.clear();
        let t_solve = Instant::now();
        let info = if self.params.solver == LinearSolver::Cholesky {
            self.solve_cholesky()
        } else {
            self.system
                .solve(&self.params.solver, &self.constrained, &mut self.dv)
        };
        let info = info.map_err(|source| match source {
            SolveError::NonFinite => ClothError::Blowup {
                vertex: self
                    .system
                    .rhs
                    .iter()
                    .position(|r| !r.is_finite())
                    .unwrap_or(0),
                time,
            },
            source => ClothError::Solver { time, source },
        })?;
        let t_done = Instant::now();
        self.system.finish_direction_constraints(&mut self.dv);
        self.contact_forces.clear();
        self.system
            .constraint_forces(&self.dv, &mut self.contact_forces);
        // 4. Check, then commit.
        for i in 0..self.x.len() {
            let v1 = self.v[i] + self.dv[i];
            if !(v1.is_finite() && (self.x[i] + h * v1).is_finite()) {
                self.dv.fill(DVec3::ZERO);
                return Err(ClothError::Blowup { vertex: i, time });
            }
        }
        for i in 0..self.x.len() {
            self.v[i] += self.dv[i];
            self.x[i] += h * self.v[i];
        }
        self.time = t1;
        Ok(ClothStepStats {
            iterations: info.iterations,
            relative_residual: info.relative_residual,
            rest_scale: s,
            assembly_seconds: (t_solve - t_assembly).as_secs_f64(),
            solve_seconds: (t_done - t_solve).as_secs_f64(),
        })
    }
}

/// The bending couplings between two vertices that share no triangle edge or seam: the wing
/// vertices of a hinge (`x₂`, `x₃`). Keeping them in the system's sparsity pattern would make
/// its stencil two rings wide and the cloth's Cholesky factor 2–3 times as costly, so the
/// implicit matrix lumps each onto the diagonal instead: an off-diagonal `l·I` (`l` from
/// `bend_l`'s terms) is dropped and `|l|·I` subtracted from the vertex's diagonal. The
/// difference to the exact bending Hessian, `|l|(E_pp + E_qq) ± l(E_pq + E_qp)` per pair, is
/// positive semidefinite, so the matrix stays an over-estimate of the stiffness (stable, like
/// the definite membrane Jacobian). The forces stay exact: the right-hand side adds back
/// `(L − L̃)·x` (and the same for the bending damping), so the static equilibria and the force
/// the coupling sees do not change; only the implicit step damps these modes slightly more.
#[derive(Debug, Default)]
struct WingCouplings {
    /// CSR over vertices: `partner[ptr[p]..ptr[p + 1]]` with coefficients `l`.
    ptr: Vec<u32>,
    partner: Vec<u32>,
    l: Vec<f64>,
}

impl WingCouplings {
    /// From `(p, q, l)` entries (both orders present; repeats summed per entry).
    fn new(n: usize, mut pairs: Vec<(u32, u32, f64)>) -> Self {
        pairs.sort_unstable_by_key(|&(p, q, _)| (p, q));
        let mut count = vec![0u32; n + 1];
        for &(p, _, _) in &pairs {
            count[p as usize + 1] += 1;
        }
        Self {
            ptr: prefix(&mut count),
            partner: pairs.iter().map(|e| e.1).collect(),
            l: pairs.iter().map(|e| e.2).collect(),
        }
    }

    /// `((L − L̃)·(x + bd·v))_p` at scale 1: the exact minus the lumped bending matrix applied
    /// to the positions and, scaled by the relative bending damping `bd`, the velocities.
    fn force(&self, p: usize, x: &[DVec3], v: &[DVec3], bd: f64) -> DVec3 {
        let (a, b) = (self.ptr[p] as usize, self.ptr[p + 1] as usize);
        let mut f = DVec3::ZERO;
        for (&q, &l) in self.partner[a..b].iter().zip(&self.l[a..b]) {
            let q = q as usize;
            f += l.abs() * (x[p] + bd * v[p]) + l * (x[q] + bd * v[q]);
        }
        f
    }
}

/// Exclusive prefix sum of `counts` (whose entry 0 is 0), returned as pointers.
fn prefix(counts: &mut [u32]) -> Vec<u32> {
    for i in 1..counts.len() {
        counts[i] += counts[i - 1];
    }
    counts.to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::garments;

    /// The quadratic bending normalisation: a flat band rolled into a cylinder of radius R
    /// carries ½·B·area/R².
    #[test]
    fn bending_calibrated_on_cylinder() {
        let c = 0.5;
        let r = c / std::f64::consts::TAU;
        let g = garments::band(c, 0.05, 0.0125, r, Placement::default()).expect("band");
        let fabric = Fabric::preset("cotton").expect("cotton");
        let cloth = Cloth::from_garment(g, fabric.clone(), ClothParams::default()).expect("build");
        let z = [DVec3::ZERO; 4];
        let e: f64 = cloth
            .hinges
            .iter()
            .map(|h| {
                let xs = h.vertices.map(|i| cloth.x[i as usize]);
                forces::bending(h, fabric.bending, 0.0, 1.0, &xs, &z).energy
            })
            .sum();
        // 40 columns; the seam column is open (its edges are boundary edges, no hinge).
        let exact = 0.5 * fabric.bending * (c * 0.05) / (r * r) * 39.0 / 40.0;
        assert!(
            (e / exact - 1.0).abs() < 0.005,
            "bending energy {e} vs {exact}"
        );
    }

    /// A step fills in its assembly and solve times (a smoke test of the fields, for both
    /// solvers: each positive; their sum lies within the step's wall time by construction).
    #[test]
    fn step_reports_its_phase_times() {
        let g = garments::band(0.5, 0.05, 0.0125, 0.08, Placement::default()).expect("band");
        let fabric = Fabric::preset("cotton").expect("cotton");
        for solver in [
            LinearSolver::Cholesky,
            LinearSolver::Cg(snug_numerics::solve::CgSettings::default()),
        ] {
            let params = ClothParams {
                solver,
                ..ClothParams::default()
            };
            let mut cloth = Cloth::from_garment(g.clone(), fabric.clone(), params).expect("build");
            let t = Instant::now();
            let s = cloth.step(1.0 / 60.0).expect("step");
            let wall = t.elapsed().as_secs_f64();
            assert!(s.assembly_seconds > 0.0 && s.solve_seconds > 0.0, "{s:?}");
            assert!(
                s.assembly_seconds + s.solve_seconds <= wall,
                "{s:?} vs {wall}"
            );
        }
    }

    /// The implicit step pushes with the exact bending force although its matrix lumps the
    /// wing couplings: over a tiny step from rest, `Δv = h·f/m` with `f` the per-element
    /// forces, on a sheet bent out of plane. Without the lumped part added back to the
    /// right-hand side, Δv is off by 5·10⁻⁴ of its largest value.
    #[test]
    fn step_applies_the_exact_bending_force() {
        let g = garments::rectangle(0.1, 0.1, 0.02, Placement::default()).expect("rect");
        let fabric = Fabric::preset("denim").expect("denim");
        let params = ClothParams {
            gravity: DVec3::ZERO,
            ..ClothParams::default()
        };
        let mut cloth = Cloth::from_garment(g, fabric, params).expect("build");
        assert!(
            !cloth.wings.partner.is_empty(),
            "the sheet has wing couplings"
        );
        for (i, p) in cloth.x.iter_mut().enumerate() {
            p.z += 0.003 * ((i * 7 % 5) as f64 - 2.0);
        }
        let mut f = Vec::new();
        cloth.internal_forces_into(&mut f);
        // Tiny enough that h·D and h²·K are negligible beside M (denim's damping is stiff).
        let h = 1e-12;
        cloth.step(h).expect("step");
        let mut worst: f64 = 0.0;
        let scale = f
            .iter()
            .zip(&cloth.mass)
            .map(|(f, m)| (h * *f / *m).length())
            .fold(0.0, f64::max);
        for i in 0..cloth.x.len() {
            let expect = h * f[i] / cloth.mass[i];
            worst = worst.max((cloth.v[i] - expect).length() / scale);
        }
        assert!(worst < 1e-5, "Δv off by {worst} of its largest value");
    }

    /// `internal_forces_into` (force-only membrane kernel, bending through the lumped matrix
    /// plus the wing couplings) equals the per-element sum of `membrane` and `bending` (plus
    /// the same seam forces), with damping, on a perturbed moving band with a seam.
    #[test]
    fn internal_forces_match_the_elements() {
        let g = garments::band(0.3, 0.05, 0.01, 0.05, Placement::default()).expect("band");
        let fabric = Fabric::preset("denim").expect("denim");
        let mut cloth =
            Cloth::from_garment(g, fabric.clone(), ClothParams::default()).expect("build");
        for (i, (p, v)) in cloth.x.iter_mut().zip(cloth.v.iter_mut()).enumerate() {
            let w = (i * 7 % 5) as f64 - 2.0;
            *p += DVec3::new(0.001 * w, -0.002 * w, 0.003 * w);
            *v = DVec3::new(0.1 * w, 0.05, -0.2 * w);
        }
        assert!(!cloth.seams.is_empty() && !cloth.wings.partner.is_empty());
        let s = cloth.rest_scale();
        let (m, mut f_el) = (cloth.membrane(), vec![DVec3::ZERO; cloth.x.len()]);
        for (t, r) in cloth.triangles.iter().zip(&cloth.rest) {
            let e = forces::membrane(
                r,
                &m,
                s,
                &t.map(|i| cloth.x[i as usize]),
                &t.map(|i| cloth.v[i as usize]),
                Jacobian::Definite,
            );
            for c in 0..3 {
                f_el[t[c] as usize] += e.force[c];
            }
        }
        let bd = cloth.params.damping.bend * fabric.bending;
        for h in &cloth.hinges {
            let xs = h.vertices.map(|i| cloth.x[i as usize]);
            let vs = h.vertices.map(|i| cloth.v[i as usize]);
            let e = forces::bending(h, fabric.bending, bd, s, &xs, &vs);
            for c in 0..4 {
                f_el[h.vertices[c] as usize] += e.force[c];
            }
        }
        cloth.add_seam_forces(&mut f_el);
        let f = cloth.internal_forces();
        let scale = f_el.iter().map(|f| f.length()).fold(0.0, f64::max);
        for i in 0..f.len() {
            let d = (f[i] - f_el[i]).length();
            assert!(d <= 1e-12 * scale, "{i}: {} vs {}", f[i], f_el[i]);
        }
    }

    /// The assembled linear bending matrix reproduces the per-hinge forces.
    #[test]
    fn assembled_bending_matches_elements() {
        let g = garments::rectangle(0.1, 0.1, 0.02, Placement::default()).expect("rect");
        let fabric = Fabric::preset("denim").expect("denim");
        let mut cloth =
            Cloth::from_garment(g, fabric.clone(), ClothParams::default()).expect("build");
        for (i, p) in cloth.x.iter_mut().enumerate() {
            p.z += 0.003 * ((i * 7 % 5) as f64 - 2.0);
        }
        let mut f_el = vec![DVec3::ZERO; cloth.x.len()];
        let z = [DVec3::ZERO; 4];
        for h in &cloth.hinges {
            let xs = h.vertices.map(|i| cloth.x[i as usize]);
            let e = forces::bending(h, fabric.bending, 0.0, 1.0, &xs, &z);
            for c in 0..4 {
                f_el[h.vertices[c] as usize] += e.force[c];
            }
        }
        for i in 0..cloth.x.len() {
            let (a, b) = cloth.pattern.row_range(i);
            let f: DVec3 = (a..b)
                .map(|s| cloth.bend_l[s] * cloth.x[cloth.pattern.col(s) as usize])
                .sum::<DVec3>()
                + cloth.wings.force(i, &cloth.x, &cloth.v, 0.0);
            assert!(
                (f - f_el[i]).length() <= 1e-12 + 1e-9 * f_el[i].length(),
                "{i}: {f} {}",
                f_el[i]
            );
        }
    }

    /// The cloth's Cholesky (mixed precision and its f64 fallback) solves the assembled system
    /// like `snug_numerics`' Cholesky, with pins, a seam and a stiff fabric; its analysis picks
    /// the ordering with fewer flops.
    #[test]
    fn cloth_cholesky_matches_numerics_cholesky() {
        use snug_numerics::solve::CholeskySolver;
        let size = garments::TubeSize {
            top_circumference: 0.5,
            bottom_circumference: 0.6,
            length: 0.25,
        };
        let g = garments::tube(size, 0.02, Placement::default()).expect("tube");
        let fabric = Fabric::preset("denim").expect("denim");
        let mut cloth = ClothBuilder::new(g, fabric)
            .pin_suggested()
            .build()
            .expect("build");
        for _ in 0..5 {
            cloth.step(1.0 / 60.0).expect("step");
        }
        let (a, b) = (&cloth.system.matrix, &cloth.system.rhs);
        let c = &cloth.constrained;
        let n = cloth.x.len();
        let start: Vec<DVec3> = (0..n)
            .map(|i| {
                if c[i] {
                    DVec3::new(0.01, -0.02, 0.005)
                } else {
                    DVec3::ZERO
                }
            })
            .collect();
        let mut reference = start.clone();
        CholeskySolver::new(a.pattern.clone(), c)
            .expect("analysis")
            .solve(a, b, &mut reference)
            .expect("solve");
        let mut ours = ClothCholesky::new(a.pattern.clone(), c, &cloth.x).expect("analysis");
        let scale = reference.iter().map(|v| v.length()).fold(0.0, f64::max);
        let mut mixed = start.clone();
        let info = ours
            .solve_mixed(a, b, &mut mixed)
            .expect("solve")
            .expect("converged");
        assert!(
            info.iterations > 0 && info.relative_residual <= 1e-10,
            "{info:?}"
        );
        let mut direct = start.clone();
        ours.solve_direct(a, b, &mut direct).expect("solve");
        for i in 0..n {
            assert!((mixed[i] - reference[i]).length() <= 1e-8 * scale, "{i}");
            assert!((direct[i] - reference[i]).length() <= 1e-10 * scale, "{i}");
            if c[i] {
                assert_eq!(mixed[i], start[i]);
                assert_eq!(direct[i], start[i]);
            }
        }
        assert!(ours.factor_len() > 0);
    }

    /// `initial_positions`: the cloth (and its pins) start there, the rest shape stays the
    /// garment's; a wrong count is an error.
    #[test]
    fn initial_positions_start_there_with_the_garment_rest_shape() {
        let g = garments::rectangle(0.2, 0.2, 0.05, Placement::default()).expect("rectangle");
        let fabric = Fabric::preset("jersey").expect("jersey");
        let start: Vec<DVec3> = g.positions.iter().map(|p| *p * 1.1).collect();
        let cloth = ClothBuilder::new(g.clone(), fabric.clone())
            .initial_positions(start.clone())
            .pin([0])
            .build()
            .expect("build");
        assert_eq!(cloth.x, start);
        assert!(
            cloth.max_strain() > 0.09,
            "stretched by 10 %: {}",
            cloth.max_strain()
        );
        let mut cloth = cloth;
        cloth.step(1.0 / 60.0).expect("step");
        assert_eq!(cloth.x[0], start[0]);
        let short = start[..3].to_vec();
        assert!(
            ClothBuilder::new(g.clone(), fabric.clone())
                .initial_positions(short)
                .build()
                .is_err()
        );
        // Rest shapes 10 % larger than the geometry: no strain at the start.
        let big: Vec<[DVec3; 3]> = g
            .triangles
            .iter()
            .map(|t| t.map(|i| g.positions[i as usize] * 1.1))
            .collect();
        let cloth = ClothBuilder::new(g.clone(), fabric.clone())
            .initial_positions(start)
            .rest_shapes(big.clone())
            .build()
            .expect("build");
        assert!(cloth.max_strain().abs() < 1e-9, "{}", cloth.max_strain());
        // A reshaping fit-in from the start geometry (1.1 × the garment) to rest shapes of 0.8 ×
        // the garment: unstrained at the start, 1.1 / 0.8 − 1 = 37.5 % stretched (held by pins)
        // once the fit-in is over.
        let small: Vec<[DVec3; 3]> = big.iter().map(|c| c.map(|p| p / 1.1 * 0.8)).collect();
        let from: Vec<[DVec3; 3]> = big.clone();
        let params = reshape_params();
        let all: Vec<u32> = (0..g.positions.len() as u32).collect();
        let mut cloth = ClothBuilder::new(g.clone(), fabric.clone())
            .params(params)
            .initial_positions(start_of(&g))
            .rest_shapes(small)
            .fit_in_from(from.clone())
            .pin(all)
            .build()
            .expect("build");
        assert!(cloth.max_strain().abs() < 1e-9, "{}", cloth.max_strain());
        for _ in 0..6 {
            cloth.step(0.01).expect("step");
        }
        assert!(
            (cloth.max_strain() - 0.375).abs() < 1e-9,
            "{}",
            cloth.max_strain()
        );
        assert!(
            ClothBuilder::new(g.clone(), fabric.clone())
                .fit_in_from(from)
                .build()
                .is_err(),
            "fit_in_from without params.fit_in"
        );
        assert!(
            ClothBuilder::new(g, fabric)
                .rest_shapes(big[1..].to_vec())
                .build()
                .is_err()
        );
    }

    /// A pattern panel laid out with its warp along X (so flattening its 3D triangles would
    /// put the weft there), started 20 % longer along the warp and turned a quarter about Y:
    /// unstrained at the start; after the reshaping fit-in, held there, it is 20 % stretched
    /// along the warp and not at all along the weft, i.e. the rest shape went to the
    /// pattern's, warp to warp.
    #[test]
    fn reshaping_fit_in_ends_on_the_pattern_axes() {
        let mut g = garments::rectangle(0.2, 0.1, 0.02, Placement::default()).expect("rectangle");
        let lay = glam::DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2);
        for p in &mut g.positions {
            *p = lay * *p; // warp (was +Y) now along −X, weft along −Y
        }
        let turn = glam::DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
        let start: Vec<DVec3> = g
            .positions
            .iter()
            .map(|p| turn * DVec3::new(1.2 * p.x, p.y, p.z))
            .collect();
        let from: Vec<[DVec3; 3]> = g
            .triangles
            .iter()
            .map(|t| t.map(|i| start[i as usize]))
            .collect();
        let params = reshape_params();
        let all: Vec<u32> = (0..g.positions.len() as u32).collect();
        let fabric = Fabric::preset("cotton").expect("cotton");
        let mut cloth = ClothBuilder::new(g, fabric)
            .params(params)
            .initial_positions(start)
            .fit_in_from(from)
            .pin(all)
            .build()
            .expect("build");
        assert!(cloth.max_strain().abs() < 1e-9, "{}", cloth.max_strain());
        for _ in 0..6 {
            cloth.step(0.01).expect("step");
        }
        for [warp, weft, shear] in cloth.triangle_strains() {
            assert!((warp - 0.2).abs() < 1e-9, "warp {warp}");
            assert!(weft.abs() < 1e-9, "weft {weft}");
            assert!(shear.abs() < 1e-9, "shear {shear}");
        }
    }

    #[test]
    fn align_onto_turns_and_matches_handedness() {
        let t = [DVec2::ZERO, DVec2::new(1.0, 0.0), DVec2::new(0.0, 2.0)];
        let rot = DVec2::from_angle(2.5);
        let f = t.map(|p| rot.rotate(p) + DVec2::new(3.0, -1.0));
        let a = align_onto(f, t);
        for i in 0..3 {
            assert!(a[i].distance(t[i]) < 1e-12, "{a:?}");
        }
        // A mirror image is flipped back to the target's handedness (then turned): the blend
        // of the two never has zero area.
        let m = t.map(|p| DVec2::new(-p.x, p.y) + DVec2::new(0.5, 2.0));
        let a = align_onto(m, t);
        for i in 0..3 {
            assert!(a[i].distance(t[i]) < 1e-12, "{a:?}");
        }
    }

    /// Weightless, with a pure-reshape fit-in of 0.05 s (the morph tests).
    fn reshape_params() -> ClothParams {
        ClothParams {
            fit_in: Some(crate::FitIn {
                initial_scale: 1.0,
                duration: 0.05,
            }),
            gravity: DVec3::ZERO,
            ..ClothParams::default()
        }
    }

    fn start_of(g: &Garment) -> Vec<DVec3> {
        g.positions.iter().map(|p| *p * 1.1).collect()
    }
}
