//! The layered tissue mesh (paper §3.1, Fig. 1): three morph targets of one topology give three
//! triangle layers; each prism between consecutive layers is split into three tets.
//!
//! * Layer `j` = target 1 + `f_j`·(target `j` − target 1) for `j = 2, 3` ([`LayerProportions`]).
//! * Targets that are not nested are repaired before tets are built ([`RepairSettings`]): the
//!   offsets of targets 1 and 2 from the skin are replaced by their component along the skin's
//!   inward vertex normal, clamped to a minimum layer thickness, and thinned where a prism would
//!   still invert (concave places where inward normals cross). [`RepairReport`] says what moved.
//! * Prism split: with the triangle's vertices sorted by global index `a < b < c` and primes
//!   for the upper layer, the tets are `(a,b,c,c')`, `(a,b,b',c')`, `(a,a',b',c')`. Each quad
//!   side is then cut along the diagonal from its lower-index bottom vertex to its higher-index
//!   top vertex whichever prism it belongs to, so neighbouring prisms share faces (conforming).
//!   Each tet is reordered to positive orientation.

use crate::error::SkinError;
use crate::forces::tet_volume;
use glam::DVec3;
use snug_numerics::gather::{gather3, gather4};
use snug_numerics::mesh::{TriMesh, read_obj, vertex_normals};
use std::path::{Path, PathBuf};

/// Three surfaces of one topology: skeleton level, muscle/subcutis boundary, skin.
#[derive(Clone, Debug)]
pub struct MorphTargets {
    /// Target 1: the skeleton-level surface (held fixed).
    pub skeleton: TriMesh,
    /// Target 2: the muscle + subcutis boundary.
    pub muscle: TriMesh,
    /// Target 3: the skin.
    pub skin: TriMesh,
    /// Surface vertices held fixed in every layer (e.g. where a procedural limb joins the body).
    pub anchored: Vec<u32>,
}

impl MorphTargets {
    /// Reads three OBJ files and checks they share one topology.
    pub fn from_obj(skeleton: &Path, muscle: &Path, skin: &Path) -> Result<Self, SkinError> {
        let t = Self {
            skeleton: read_obj(skeleton)?,
            muscle: read_obj(muscle)?,
            skin: read_obj(skin)?,
            anchored: Vec::new(),
        };
        t.check_topology([skeleton, muscle, skin].map(Path::to_path_buf))?;
        Ok(t)
    }

    /// Checks the three targets share vertex count and triangles; `names` label errors.
    pub fn check_topology(&self, names: [PathBuf; 3]) -> Result<(), SkinError> {
        let [_, n2, n3] = names;
        for (m, name) in [(&self.muscle, n2), (&self.skin, n3)] {
            if m.positions.len() != self.skeleton.positions.len() {
                return Err(SkinError::TopologyMismatch {
                    path: name,
                    detail: format!(
                        "{} vertices, target 1 has {}",
                        m.positions.len(),
                        self.skeleton.positions.len()
                    ),
                });
            }
            if m.triangles.len() != self.skeleton.triangles.len() {
                return Err(SkinError::TopologyMismatch {
                    path: name,
                    detail: format!(
                        "{} triangles, target 1 has {}",
                        m.triangles.len(),
                        self.skeleton.triangles.len()
                    ),
                });
            }
            if let Some(t) =
                (0..m.triangles.len()).find(|&t| m.triangles[t] != self.skeleton.triangles[t])
            {
                return Err(SkinError::TopologyMismatch {
                    path: name,
                    detail: format!(
                        "triangle {t} is {:?}, in target 1 it is {:?}",
                        m.triangles[t], self.skeleton.triangles[t]
                    ),
                });
            }
        }
        Ok(())
    }
}

/// Proportions `f2`, `f3` in (0, 1] of targets 2 and 3 (paper Fig. 1b).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct LayerProportions {
    /// Layer 2 = target 1 + f2·(target 2 − target 1) (default `1`).
    pub f2: f64,
    /// Layer 3 = target 1 + f3·(target 3 − target 1) (default `1`).
    pub f3: f64,
}

impl Default for LayerProportions {
    fn default() -> Self {
        Self { f2: 1.0, f3: 1.0 }
    }
}

/// How non-nested targets are repaired.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct RepairSettings {
    /// Minimum thickness in m of the outer tet layer (target 2 → skin), default `0.002`.
    pub min_outer_thickness: f64,
    /// Minimum thickness in m of the inner tet layer (target 1 → target 2), default `0.002`.
    pub min_inner_thickness: f64,
    /// Largest depth in m of target 1 below the skin (default `0.05`).
    pub max_depth: f64,
}

impl Default for RepairSettings {
    fn default() -> Self {
        Self {
            min_outer_thickness: 0.002,
            min_inner_thickness: 0.002,
            max_depth: 0.05,
        }
    }
}

/// What the repair changed.
#[derive(Clone, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct RepairReport {
    /// Vertices whose target-2 offset had a tangential part > 1 mm that was removed.
    pub tangential_removed: usize,
    /// Vertices of target 2 that lay outside the skin or closer than the minimum thickness.
    pub clamped_muscle: usize,
    /// Vertices of target 1 that lay outside target 2 or closer than the minimum thickness.
    pub clamped_skeleton: usize,
    /// Vertices whose depth was capped at `max_depth`.
    pub capped_depth: usize,
    /// Vertices thinned because a prism would have inverted.
    pub thinned_for_inversion: usize,
    /// Surface triangles whose prisms stayed folded even at the thinnest layers; they are not
    /// simulated (their vertices are fixed).
    pub dropped_prisms: usize,
    /// Largest distance in m that target 2 lay outside the skin.
    pub max_muscle_outside: f64,
    /// Largest distance in m that target 1 lay outside the skin.
    pub max_skeleton_outside: f64,
}

impl RepairReport {
    /// Whether anything was changed.
    #[must_use]
    pub fn changed_anything(&self) -> bool {
        self.clamped_muscle
            + self.clamped_skeleton
            + self.capped_depth
            + self.thinned_for_inversion
            + self.tangential_removed
            > 0
    }
}

/// Which surface triangles are simulated.
#[derive(Clone, Debug, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Region {
    /// Every triangle.
    #[default]
    All,
    /// Triangles whose skin centroid lies in the sphere.
    Sphere {
        /// Centre in m.
        centre: [f64; 3],
        /// Radius in m.
        radius: f64,
    },
    /// Triangles whose skin centroid lies in the box.
    Box {
        /// Lower corner in m.
        min: [f64; 3],
        /// Upper corner in m.
        max: [f64; 3],
    },
    /// Triangles all of whose vertices are listed.
    Vertices(Vec<u32>),
    /// Union of regions.
    Union(Vec<Region>),
}

impl Region {
    /// Whether a triangle with skin centroid `c` and vertices `tri` is selected.
    #[must_use]
    pub fn contains(&self, c: DVec3, tri: &[u32; 3]) -> bool {
        match self {
            Region::All => true,
            Region::Sphere { centre, radius } => c.distance(DVec3::from_array(*centre)) <= *radius,
            Region::Box { min, max } => {
                let (lo, hi) = (DVec3::from_array(*min), DVec3::from_array(*max));
                c.cmpge(lo).all() && c.cmple(hi).all()
            }
            Region::Vertices(v) => tri.iter().all(|i| v.binary_search(i).is_ok()),
            Region::Union(rs) => rs.iter().any(|r| r.contains(c, tri)),
        }
    }

    /// The region ready for [`Region::contains`]: `Vertices` lists sorted and deduplicated
    /// (recursively in unions).
    #[must_use]
    pub fn prepared(&self) -> Region {
        match self {
            Region::Vertices(v) => {
                let mut v = v.clone();
                v.sort_unstable();
                v.dedup();
                Region::Vertices(v)
            }
            Region::Union(rs) => Region::Union(rs.iter().map(Region::prepared).collect()),
            r => r.clone(),
        }
    }
}

/// The built tissue mesh.
#[derive(Clone, Debug)]
pub struct TissueMesh {
    /// Rest positions; layer `l` ∈ {0, 1, 2} of surface vertex `i` is index `l·V + i`.
    pub positions: Vec<DVec3>,
    /// Surface vertex count `V`.
    pub surface_vertices: usize,
    /// Surface topology (shared by all three layers).
    pub surface_triangles: Vec<[u32; 3]>,
    /// Tets (positively oriented) of the active triangles.
    pub tets: Vec<[u32; 4]>,
    /// Tet layer of each tet (0 inner, 1 outer).
    pub tet_layer: Vec<u8>,
    /// Surface triangle whose prism each tet comes from.
    pub tet_triangle: Vec<u32>,
    /// Fixed vertices: the skeleton layer, anchored vertices, region borders and everything
    /// outside the active region.
    pub fixed: Vec<bool>,
    /// Whether each surface triangle is simulated.
    pub active_triangles: Vec<bool>,
    /// What the non-nesting repair changed.
    pub repair: RepairReport,
}

impl TissueMesh {
    /// Index of the skin-layer copy of surface vertex `i`.
    #[inline]
    #[must_use]
    pub fn skin_vertex(&self, i: u32) -> u32 {
        2 * self.surface_vertices as u32 + i
    }

    /// Skin triangles over body vertex indices.
    #[must_use]
    pub fn skin_triangles(&self) -> Vec<[u32; 3]> {
        self.surface_triangles
            .iter()
            .map(|t| t.map(|i| self.skin_vertex(i)))
            .collect()
    }
}

/// Builds a [`TissueMesh`] from [`MorphTargets`].
#[derive(Clone, Debug)]
pub struct TetLayerBuilder {
    targets: MorphTargets,
    proportions: LayerProportions,
    repair: RepairSettings,
    region: Region,
}

impl TetLayerBuilder {
    /// A builder with default proportions, repair settings and the whole surface active.
    #[must_use]
    pub fn new(targets: MorphTargets) -> Self {
        Self {
            targets,
            proportions: LayerProportions::default(),
            repair: RepairSettings::default(),
            region: Region::All,
        }
    }

    /// Sets the layer proportions.
    #[must_use]
    pub fn proportions(mut self, p: LayerProportions) -> Self {
        self.proportions = p;
        self
    }

    /// Sets the repair settings.
    #[must_use]
    pub fn repair(mut self, r: RepairSettings) -> Self {
        self.repair = r;
        self
    }

    /// Sets the active region.
    #[must_use]
    pub fn region(mut self, r: Region) -> Self {
        self.region = r;
        self
    }

    /// Repairs the targets, builds the layers and splits the prisms.
    pub fn build(self) -> Result<TissueMesh, SkinError> {
        let Self {
            targets,
            proportions: p,
            repair: rs,
            region,
        } = self;
        let region = region.prepared();
        targets.check_topology(["target 1".into(), "target 2".into(), "target 3".into()])?;
        for (field, f) in [("proportions.f2", p.f2), ("proportions.f3", p.f3)] {
            if !(f > 0.0 && f <= 1.0) {
                return Err(SkinError::Parameter {
                    field,
                    value: f,
                    expected: "a proportion in (0, 1]",
                });
            }
        }
        for (field, v) in [
            ("repair.min_outer_thickness", rs.min_outer_thickness),
            ("repair.min_inner_thickness", rs.min_inner_thickness),
            ("repair.max_depth", rs.max_depth),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(SkinError::Parameter {
                    field,
                    value: v,
                    expected: "a positive length in m",
                });
            }
        }
        let nv = targets.skin.positions.len();
        let tris = targets.skin.triangles.clone();
        let skin = &targets.skin.positions;
        for (t, tri) in tris.iter().enumerate() {
            if tri.iter().any(|&i| i as usize >= nv) {
                return Err(SkinError::TopologyMismatch {
                    path: "target 3".into(),
                    detail: format!("triangle {t} references a vertex ≥ {nv}"),
                });
            }
            let [a, b, c] = gather3(skin, tri);
            let area = 0.5 * (b - a).cross(c - a).length();
            let scale = (b - a).length_squared().max((c - a).length_squared());
            if area.is_nan() || area <= 1e-10 * scale || area < 1e-14 {
                return Err(SkinError::DegenerateTriangle {
                    triangle: t,
                    vertices: *tri,
                    area,
                });
            }
        }
        let normals = vertex_normals(skin, &tris);
        let mut report = RepairReport::default();
        // depths below the skin along the inward normal
        let mut d2 = vec![0.0; nv];
        let mut d1 = vec![0.0; nv];
        for i in 0..nv {
            let n = normals[i];
            let o2 = skin[i] - targets.muscle.positions[i];
            let o1 = skin[i] - targets.skeleton.positions[i];
            let (a2, a1) = (o2.dot(n), o1.dot(n));
            if (o2 - a2 * n).length() > 1e-3 {
                report.tangential_removed += 1;
            }
            report.max_muscle_outside = report.max_muscle_outside.max(-a2);
            report.max_skeleton_outside = report.max_skeleton_outside.max(-a1);
            let mut b2 = a2;
            if b2 < rs.min_outer_thickness {
                b2 = rs.min_outer_thickness;
                report.clamped_muscle += 1;
            }
            let mut b1 = a1;
            if b1 < b2 + rs.min_inner_thickness {
                b1 = b2 + rs.min_inner_thickness;
                report.clamped_skeleton += 1;
            }
            if b1 > rs.max_depth {
                report.capped_depth += 1;
                b1 = rs.max_depth;
                b2 = b2.min(b1 - rs.min_inner_thickness).max(0.5 * b1);
            }
            d2[i] = b2;
            d1[i] = b1;
        }
        // select triangles
        let mut active: Vec<bool> = tris
            .iter()
            .map(|t| {
                let c = t.iter().map(|&i| skin[i as usize]).sum::<DVec3>() / 3.0;
                region.contains(c, t)
            })
            .collect();
        if !active.iter().any(|&a| a) {
            return Err(SkinError::EmptyRegion);
        }
        let layer_positions = |d1: &[f64], d2: &[f64]| -> Vec<DVec3> {
            let mut x = Vec::with_capacity(3 * nv);
            let t1: Vec<DVec3> = (0..nv).map(|i| skin[i] - d1[i] * normals[i]).collect();
            let t2: Vec<DVec3> = (0..nv).map(|i| skin[i] - d2[i] * normals[i]).collect();
            x.extend_from_slice(&t1);
            x.extend((0..nv).map(|i| t1[i] + p.f2 * (t2[i] - t1[i])));
            x.extend((0..nv).map(|i| t1[i] + p.f3 * (skin[i] - t1[i])));
            x
        };
        // thin where prisms invert
        let mut thinned = vec![false; nv];
        let (mut positions, tets, tet_layer, tet_triangle) = loop {
            let positions = layer_positions(&d1, &d2);
            let (tets, layer, tri_of) = split_prisms(&tris, &active, skin);
            let mut bad: Vec<(usize, usize, f64)> = Vec::new();
            for (k, tet) in tets.iter().enumerate() {
                let v = tet_volume(&gather4(&positions, tet));
                // reference: prism height × triangle area scale
                let t = tri_of[k] as usize;
                let [a, b, c] = gather3(skin, &tris[t]);
                let area = 0.5 * (b - a).cross(c - a).length();
                if v <= 1e-3 * area * rs.min_outer_thickness.min(rs.min_inner_thickness) / 3.0 {
                    bad.push((t, layer[k] as usize, v));
                }
            }
            if bad.is_empty() {
                break (positions, tets, layer, tri_of);
            }
            let mut progressed = false;
            for &(t, _, _) in &bad {
                for &i in &tris[t] {
                    let i = i as usize;
                    let floor = rs.min_outer_thickness.min(rs.min_inner_thickness) * 0.02;
                    if d2[i] > floor * 1.0001 || d1[i] > d2[i] + floor * 1.0001 {
                        d2[i] = (d2[i] * 0.8).max(floor);
                        d1[i] = (d1[i] * 0.8).max(d2[i] + floor);
                        progressed = true;
                        thinned[i] = true;
                    }
                }
            }
            if !progressed {
                // Slivers that stay folded at the thinnest allowed layers are left out of the
                // simulation (their vertices become fixed) and reported.
                for &(t, _, _) in &bad {
                    if active[t] {
                        active[t] = false;
                        report.dropped_prisms += 1;
                    }
                }
                if !active.iter().any(|&a| a) {
                    let (t, l, v) = bad[0];
                    return Err(SkinError::InvertedTet {
                        triangle: t,
                        layer: l,
                        volume: v,
                    });
                }
            }
        };
        report.thinned_for_inversion = thinned.iter().filter(|&&t| t).count();
        // fixed flags
        let mut fixed = vec![true; 3 * nv];
        let mut all_active = vec![true; nv];
        let mut touched = vec![false; nv];
        for (t, tri) in tris.iter().enumerate() {
            for &i in tri {
                if active[t] {
                    touched[i as usize] = true;
                } else {
                    all_active[i as usize] = false;
                }
            }
        }
        let mut anchored = vec![false; nv];
        for &a in &targets.anchored {
            if let Some(s) = anchored.get_mut(a as usize) {
                *s = true;
            }
        }
        for i in 0..nv {
            let free = touched[i] && all_active[i] && !anchored[i];
            fixed[nv + i] = !free;
            fixed[2 * nv + i] = !free;
        }
        positions.shrink_to_fit();
        Ok(TissueMesh {
            positions,
            surface_vertices: nv,
            surface_triangles: tris,
            tets,
            tet_layer,
            tet_triangle,
            fixed,
            active_triangles: active,
            repair: report,
        })
    }
}

/// Splits the prisms of active triangles into tets (both tet layers); returns
/// (tets, layer, triangle). Each tet is ordered so it is positive in the ideal right prism over
/// the skin triangle, so a negative volume in the real layers means a folded prism.
fn split_prisms(
    tris: &[[u32; 3]],
    active: &[bool],
    skin: &[DVec3],
) -> (Vec<[u32; 4]>, Vec<u8>, Vec<u32>) {
    let nv = skin.len() as u32;
    let mut tets = Vec::with_capacity(6 * tris.len());
    let mut layer = Vec::with_capacity(6 * tris.len());
    let mut tri_of = Vec::with_capacity(6 * tris.len());
    for (t, tri) in tris.iter().enumerate() {
        if !active[t] {
            continue;
        }
        let mut s = *tri;
        s.sort_unstable();
        let [a, b, c] = s;
        // ideal prism: top = skin triangle, bottom = shifted along −normal by its size
        let [pa, pb, pc] = gather3(skin, tri);
        let n = (pb - pa).cross(pc - pa);
        let off = n.normalize_or_zero() * n.length().sqrt();
        let ideal = |i: u32| {
            if i >= nv {
                skin[(i - nv) as usize]
            } else {
                skin[i as usize] - off
            }
        };
        for l in 0..2u32 {
            let lo = l * nv;
            let hi = (l + 1) * nv;
            for pat in [
                [a, b, c, c + nv],
                [a, b, b + nv, c + nv],
                [a, a + nv, b + nv, c + nv],
            ] {
                let mut tet = pat;
                if tet_volume(&tet.map(ideal)) < 0.0 {
                    tet.swap(2, 3);
                }
                tets.push(tet.map(|i| if i >= nv { i - nv + hi } else { i + lo }));
                layer.push(l as u8);
                tri_of.push(t as u32);
            }
        }
    }
    (tets, layer, tri_of)
}

/// Orients every tet positively (swaps two vertices of negative ones). Called once by the body.
pub fn orient_positive(positions: &[DVec3], tets: &mut [[u32; 4]]) {
    for t in tets {
        if tet_volume(&gather4(positions, t)) < 0.0 {
            t.swap(2, 3);
        }
    }
}

/// Parameters of a procedural tube-shaped body part (limb, torso, hips), axis along +Y.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct TubeParams {
    /// Centre of the bottom ring in m.
    pub base: [f64; 3],
    /// Length along +Y in m (default `0.30`).
    pub length: f64,
    /// Skin semi-axes (x, z) in m (default `(0.04, 0.04)`: a forearm-sized limb).
    pub skin_semi_axes: [f64; 2],
    /// Depth of target 2 (muscle/subcutis boundary) below the skin in m (default `0.01`).
    pub subcutis_depth: f64,
    /// Depth of target 1 (skeleton level) below the skin in m (default `0.025`).
    pub skeleton_depth: f64,
    /// Radius profile along the length: `(t in [0, 1], scale)` pairs, linearly interpolated
    /// (default: constant 1). Use it for waist/hips.
    pub profile: Vec<[f64; 2]>,
    /// Segments around (default `32`).
    pub segments_around: usize,
    /// Segments along (default `40`). 32 × 40 gives the paper's 15,360-tet arm.
    pub segments_along: usize,
    /// Soft-tissue bulges on the skin target (breasts, buttocks): the skin is pushed out along
    /// its normal, the inner targets stay, so the outer tissue layer thickens there.
    pub bumps: Vec<Bump>,
}

/// A smooth bulge of the skin of a [`TubeParams`] body: `height·exp(−d²/(2·radius²))` with `d`
/// the distance on the skin from the bump's centre.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Bump {
    /// Angle around the axis in radians (0 = +X, π/2 = +Z, the front).
    pub around: f64,
    /// Position along the tube, `t` in [0, 1].
    pub along: f64,
    /// Gaussian radius in m.
    pub radius: f64,
    /// Peak height in m.
    pub height: f64,
}

impl Default for TubeParams {
    fn default() -> Self {
        Self {
            base: [0.0, 0.0, 0.0],
            length: 0.30,
            skin_semi_axes: [0.04, 0.04],
            subcutis_depth: 0.01,
            skeleton_depth: 0.025,
            profile: Vec::new(),
            segments_around: 32,
            segments_along: 40,
            bumps: Vec::new(),
        }
    }
}

impl TubeParams {
    /// The most tets a generated tube may have (12 per quad): over a hundred times the paper's
    /// largest body (40,722 tets). [`TubeParams::targets`]' error quotes it.
    pub const MAX_TETS: usize = 5_000_000;

    /// Chooses segment counts so the tube has about `tets` tets (12 per quad), with quads of
    /// roughly equal side.
    #[must_use]
    pub fn with_tet_target(mut self, tets: usize) -> Self {
        let quads = (tets as f64 / 12.0).max(12.0);
        let [a, b] = self.skin_semi_axes;
        let circ = std::f64::consts::PI * (3.0 * (a + b) - ((3.0 * a + b) * (a + 3.0 * b)).sqrt());
        let ratio = circ / self.length.max(1e-6);
        let around = (quads * ratio).sqrt().round().max(6.0);
        self.segments_around = around as usize;
        self.segments_along = (quads / around).round().max(2.0) as usize;
        self
    }

    fn scale_at(&self, t: f64) -> f64 {
        let p = &self.profile;
        if p.is_empty() {
            return 1.0;
        }
        if t <= p[0][0] {
            return p[0][1];
        }
        for w in p.windows(2) {
            if t <= w[1][0] {
                let s = (t - w[0][0]) / (w[1][0] - w[0][0]).max(1e-12);
                return w[0][1] + s * (w[1][1] - w[0][1]);
            }
        }
        p[p.len() - 1][1]
    }

    /// Validates and generates the three targets; the end rings are anchored.
    pub fn targets(&self) -> Result<MorphTargets, SkinError> {
        let checks: [(&'static str, f64, bool); 5] = [
            ("length", self.length, self.length > 0.0),
            (
                "skin_semi_axes",
                self.skin_semi_axes[0].min(self.skin_semi_axes[1]),
                self.skin_semi_axes.iter().all(|&a| a > 0.0),
            ),
            (
                "subcutis_depth",
                self.subcutis_depth,
                self.subcutis_depth > 0.0,
            ),
            (
                "skeleton_depth",
                self.skeleton_depth,
                self.skeleton_depth > self.subcutis_depth
                    && self.skeleton_depth < self.skin_semi_axes[0].min(self.skin_semi_axes[1]),
            ),
            (
                "segments",
                (self.segments_around.min(self.segments_along)) as f64,
                self.segments_around >= 3 && self.segments_along >= 1,
            ),
        ];
        for (field, value, ok) in checks {
            if !ok || !value.is_finite() {
                return Err(SkinError::Parameter {
                    field,
                    value,
                    expected: "positive lengths in m with subcutis_depth < skeleton_depth < the smallest semi-axis, ≥ 3 segments around",
                });
            }
        }
        let tets = self
            .segments_around
            .checked_mul(self.segments_along)
            .and_then(|q| q.checked_mul(12));
        if tets.is_none_or(|t| t > Self::MAX_TETS) {
            return Err(SkinError::Parameter {
                field: "segments",
                value: self.segments_around as f64 * self.segments_along as f64 * 12.0,
                expected: "segments_around × segments_along × 12 tets ≤ 5,000,000 (the paper's largest body has 40,722)",
            });
        }
        if self
            .profile
            .iter()
            .any(|p| p[1].is_nan() || p[1] <= 0.0 || !p[0].is_finite())
        {
            return Err(SkinError::Parameter {
                field: "profile",
                value: f64::NAN,
                expected: "(t, scale) pairs with scale > 0",
            });
        }
        let (na, nl) = (self.segments_around, self.segments_along);
        let base = DVec3::from_array(self.base);
        if self.bumps.iter().any(|b| {
            !(b.radius > 0.0
                && b.height >= 0.0
                && b.height.is_finite()
                && b.along.is_finite()
                && b.around.is_finite())
        }) {
            return Err(SkinError::Parameter {
                field: "bumps",
                value: f64::NAN,
                expected: "bumps with radius > 0 and finite height ≥ 0",
            });
        }
        let mk = |depth: f64| -> Vec<DVec3> {
            let mut x = Vec::with_capacity(na * (nl + 1));
            for j in 0..=nl {
                let t = j as f64 / nl as f64;
                let s = self.scale_at(t);
                for i in 0..na {
                    let th = 2.0 * std::f64::consts::PI * i as f64 / na as f64;
                    let (a, b) = (self.skin_semi_axes[0] * s, self.skin_semi_axes[1] * s);
                    // point on the ellipse and its outward normal
                    let p = DVec3::new(a * th.cos(), 0.0, b * th.sin());
                    let n = DVec3::new(th.cos() / a, 0.0, th.sin() / b).normalize();
                    let mut bulge = 0.0;
                    if depth == 0.0 {
                        let r = 0.5 * (a + b);
                        for bp in &self.bumps {
                            let mut dth = (th - bp.around).rem_euclid(2.0 * std::f64::consts::PI);
                            if dth > std::f64::consts::PI {
                                dth -= 2.0 * std::f64::consts::PI;
                            }
                            let d2 = (r * dth).powi(2) + ((t - bp.along) * self.length).powi(2);
                            bulge += bp.height * (-d2 / (2.0 * bp.radius * bp.radius)).exp();
                        }
                    }
                    x.push(base + p + (bulge - depth) * n + DVec3::Y * (t * self.length));
                }
            }
            x
        };
        let mut tris = Vec::with_capacity(2 * na * nl);
        for j in 0..nl {
            for i in 0..na {
                let i1 = (i + 1) % na;
                let (a, b, c, d) = (j * na + i, j * na + i1, (j + 1) * na + i1, (j + 1) * na + i);
                // θ increases from +X towards +Z; outward normal needs (b−a)×(d−a) outward.
                tris.push([a as u32, d as u32, c as u32]);
                tris.push([a as u32, c as u32, b as u32]);
            }
        }
        let skin = TriMesh {
            positions: mk(0.0),
            triangles: tris.clone(),
        };
        let anchored: Vec<u32> = (0..na as u32)
            .chain((nl * na) as u32..((nl + 1) * na) as u32)
            .collect();
        Ok(MorphTargets {
            skeleton: TriMesh {
                positions: mk(self.skeleton_depth),
                triangles: tris.clone(),
            },
            muscle: TriMesh {
                positions: mk(self.subcutis_depth),
                triangles: tris,
            },
            skin,
            anchored,
        })
    }
}

/// A square slab of tissue in the XZ plane: skin at `y = 0` (normal +Y), target 2 at
/// `−subcutis_depth`, target 1 at `−skeleton_depth`, `segments × segments` quads of side
/// `size / segments`; its border is anchored. For contact tests (a patch dropped on a block,
/// an incline: rotate the three targets' positions).
pub fn slab(
    size: f64,
    segments: usize,
    subcutis_depth: f64,
    skeleton_depth: f64,
) -> Result<MorphTargets, SkinError> {
    for (field, v, ok) in [
        ("size", size, size > 0.0),
        ("subcutis_depth", subcutis_depth, subcutis_depth > 0.0),
        (
            "skeleton_depth",
            skeleton_depth,
            skeleton_depth > subcutis_depth,
        ),
        ("segments", segments as f64, segments >= 2),
    ] {
        if !ok || !v.is_finite() {
            return Err(SkinError::Parameter {
                field,
                value: v,
                expected: "size > 0, 0 < subcutis_depth < skeleton_depth (m), segments ≥ 2",
            });
        }
    }
    let n = segments;
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let grid = |depth: f64| -> Vec<DVec3> {
        (0..=n)
            .flat_map(|j| {
                (0..=n).map(move |i| {
                    DVec3::new(
                        size * (i as f64 / n as f64 - 0.5),
                        -depth,
                        size * (j as f64 / n as f64 - 0.5),
                    )
                })
            })
            .collect()
    };
    let mut tris = Vec::with_capacity(2 * n * n);
    for j in 0..n {
        for i in 0..n {
            tris.push([id(i, j), id(i, j + 1), id(i + 1, j)]);
            tris.push([id(i + 1, j), id(i, j + 1), id(i + 1, j + 1)]);
        }
    }
    let anchored = (0..=n)
        .flat_map(|k| [id(k, 0), id(k, n), id(0, k), id(n, k)])
        .collect();
    let mk = |d| TriMesh {
        positions: grid(d),
        triangles: tris.clone(),
    };
    Ok(MorphTargets {
        skeleton: mk(skeleton_depth),
        muscle: mk(subcutis_depth),
        skin: mk(0.0),
        anchored,
    })
}
