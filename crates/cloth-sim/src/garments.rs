//! Garment descriptions and procedural generators for the scenes.
//!
//! A [`Garment`] is a triangle mesh with optional per-vertex pattern coordinates (the flat
//! sewing-pattern panels, metres), seams (vertex pairs to be sewn) and suggested pins. The
//! generators build panels as quad-split grids and place them in 3D around a [`Placement`]
//! axis. Pattern conventions: `u` (weft) runs around the body, `v` (warp, the grain line) runs
//! along the garment's length, so woven garments are cut on the straight grain.
//!
//! `resolution` is the target edge length in metres: a panel of area `A` gets about
//! `A / resolution²` vertices.

use crate::error::{ClothError, bad, positive};
use glam::{DVec2, DVec3};
use snug_numerics::mesh::TriMesh;
use std::f64::consts::{PI, TAU};
use std::path::Path;

/// Where a generated garment sits: a centre and an "up" axis (unit length after
/// [`Placement::frame`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Placement {
    /// The garment's reference point, m (band: its middle; tube and trousers: the waist ring
    /// centre; bra: the middle of the band). Default: origin.
    pub centre: DVec3,
    /// The body axis the garment wraps around ("up"). Default `+Y`.
    pub axis: DVec3,
}

impl Default for Placement {
    fn default() -> Self {
        Self {
            centre: DVec3::ZERO,
            axis: DVec3::Y,
        }
    }
}

impl Placement {
    /// Unit axis and two unit vectors `(e1, e2)` with `e1 × e2 = axis`; `e2` is the garment's
    /// front, `e1` its left side. Error if the axis is zero or not finite.
    pub fn frame(&self) -> Result<(DVec3, DVec3, DVec3), ClothError> {
        if !self.centre.is_finite() {
            return Err(bad("placement.centre", "must be finite"));
        }
        let a = self
            .axis
            .try_normalize()
            .ok_or_else(|| bad("placement.axis", "must be a non-zero finite vector"))?;
        // Prefer e2 = world +Z projected (front), falling back to +X.
        let refv = if a.cross(DVec3::Z).length() > 1e-6 {
            DVec3::Z
        } else {
            DVec3::X
        };
        let e2 = (refv - a * a.dot(refv)).normalize();
        let e1 = e2.cross(a);
        Ok((a, e1, e2))
    }
}

/// A cloth description: mesh, pattern coordinates, seams and suggested pins.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Garment {
    /// What it is, for messages.
    pub name: String,
    /// Initial 3D vertex positions, m (at size factor 1).
    pub positions: Vec<DVec3>,
    /// Per-vertex pattern coordinates `(u = weft, v = warp)`, m. `None`: the rest shape is the
    /// initial geometry, each triangle flattened into its own plane.
    pub pattern: Option<Vec<DVec2>>,
    /// Triangles (counter-clockwise in the pattern; outward normal in 3D for the generators).
    pub triangles: Vec<[u32; 3]>,
    /// Vertex pairs sewn together by zero-length springs.
    pub seams: Vec<[u32; 2]>,
    /// Vertices a user would typically pin (hanging points, straps).
    pub suggested_pins: Vec<u32>,
    /// The placement the generator used.
    pub placement: Placement,
    /// Per vertex, the point on the garment's own axis it was generated around (the centre of
    /// its ring: the waist axis for a yoke, a leg's axis for a trouser leg), from which a
    /// fitting pass can push it out onto a body; a vertex equal to its centre (a flat panel)
    /// has no such direction. Empty for garments read from a mesh.
    pub centres: Vec<DVec3>,
}

impl Garment {
    /// Number of vertices.
    #[must_use]
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// A garment from a 3D mesh without pattern coordinates (rest shape from its geometry).
    #[must_use]
    pub fn from_mesh(name: impl Into<String>, mesh: TriMesh) -> Self {
        Self {
            name: name.into(),
            positions: mesh.positions,
            pattern: None,
            triangles: mesh.triangles,
            ..Self::default()
        }
    }

    /// Reads an OBJ garment (rest shape from its geometry).
    pub fn from_obj(path: impl AsRef<Path>) -> Result<Self, ClothError> {
        let path = path.as_ref();
        let mesh = snug_numerics::mesh::read_obj(path)?;
        Ok(Self::from_mesh(path.display().to_string(), mesh))
    }

    /// Sews two vertex polylines together pairwise (`a[k]` to `b[k]`): an edge-pair seam
    /// resolved to vertex pairs. Both must have the same length.
    pub fn sew(&mut self, a: &[u32], b: &[u32]) -> Result<(), ClothError> {
        if a.len() != b.len() {
            return Err(bad(
                "seam",
                format!(
                    "the two sides have {} and {} vertices; they must match",
                    a.len(),
                    b.len()
                ),
            ));
        }
        self.seams.extend(a.iter().zip(b).map(|(&p, &q)| [p, q]));
        Ok(())
    }

    /// Maximum distance between the two vertices of any seam pair at positions `x`.
    #[must_use]
    pub fn max_seam_gap(&self, x: &[DVec3]) -> f64 {
        seam_gap(&self.seams, x)
    }
}

pub(crate) fn seam_gap(seams: &[[u32; 2]], x: &[DVec3]) -> f64 {
    seams
        .iter()
        .filter_map(|&[a, b]| Some(x.get(a as usize)?.distance(*x.get(b as usize)?)))
        .fold(0.0, f64::max)
}

/// Incremental builder of grid panels.
#[derive(Default)]
struct Panels {
    pos: Vec<DVec3>,
    uv: Vec<DVec2>,
    centres: Vec<DVec3>,
    tris: Vec<[u32; 3]>,
}

impl Panels {
    /// Adds an `(nu+1) × (nv+1)` grid; `f(i, j)` gives `(pattern, position, centre)` (see
    /// [`Garment::centres`]). Returns the index function base, or an error naming the
    /// resolution if the garment would have more than [`MAX_GARMENT_VERTICES`] vertices.
    fn grid(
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

    fn finish(self, name: &str, seams: Vec<[u32; 2]>, pins: Vec<u32>, pl: Placement) -> Garment {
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
struct Grid {
    base: u32,
    nu: usize,
}

impl Grid {
    fn at(&self, i: usize, j: usize) -> u32 {
        self.base + (j * (self.nu + 1) + i) as u32
    }
}

/// The most vertices a generated garment may have (its indices are `u32`; the scenes'
/// garments have a few hundred to a few thousand).
pub const MAX_GARMENT_VERTICES: usize = 4_000_000;

fn divisions(field: &str, length: f64, resolution: f64, min: usize) -> Result<usize, ClothError> {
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

/// A flat rectangular panel `width × height` in the plane of `e1` (across) and the axis (up),
/// centred at `placement.centre`; suggested pins are the two top corners.
pub fn rectangle(
    width: f64,
    height: f64,
    resolution: f64,
    placement: Placement,
) -> Result<Garment, ClothError> {
    let (a, e1, _) = placement.frame()?;
    let nu = divisions("width", width, resolution, 1)?;
    let nv = divisions("height", height, resolution, 1)?;
    let mut p = Panels::default();
    let g = p.grid(nu, nv, |i, j| {
        let u = width * i as f64 / nu as f64;
        let v = height * j as f64 / nv as f64;
        let pos = placement.centre + e1 * (u - 0.5 * width) + a * (v - 0.5 * height);
        (DVec2::new(u, v), pos, pos)
    })?;
    let pins = vec![g.at(0, nv), g.at(nu, nv)];
    Ok(p.finish("rectangle", Vec::new(), pins, placement))
}

/// A band (bracelet, belt, waistband): a strip of rest circumference `circumference` and
/// width `width`, wrapped once around the axis at `radius` and closed by a seam (its two short
/// edges coincide initially). No suggested pins.
pub fn band(
    circumference: f64,
    width: f64,
    resolution: f64,
    radius: f64,
    placement: Placement,
) -> Result<Garment, ClothError> {
    positive("radius", radius)?;
    let (a, e1, e2) = placement.frame()?;
    let nu = divisions("circumference", circumference, resolution, 6)?;
    let nv = divisions("width", width, resolution, 1)?;
    let mut p = Panels::default();
    let g = p.grid(nu, nv, |i, j| {
        let u = circumference * i as f64 / nu as f64;
        let v = width * j as f64 / nv as f64;
        let th = -PI / 2.0 + TAU * i as f64 / nu as f64;
        let ring = placement.centre + a * (v - 0.5 * width);
        let pos = ring + radius * (th.cos() * e1 + th.sin() * e2);
        (DVec2::new(u, v), pos, ring)
    })?;
    let seams = (0..=nv).map(|j| [g.at(0, j), g.at(nu, j)]).collect();
    Ok(p.finish("band", seams, Vec::new(), placement))
}

/// Sizes of a tube or skirt (a truncated cone), m.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TubeSize {
    /// Circumference of the top (waist) edge.
    pub top_circumference: f64,
    /// Circumference of the bottom (hem) edge.
    pub bottom_circumference: f64,
    /// Length along the axis.
    pub length: f64,
}

/// Column angle of a ring, starting at the back (−e2) and going counter-clockwise about the axis.
fn ring_point(centre: DVec3, e1: DVec3, e2: DVec3, r: f64, t: f64) -> DVec3 {
    let th = -PI / 2.0 + TAU * t;
    centre + r * (th.cos() * e1 + th.sin() * e2)
}

/// Adds one conical tube panel (top at `top`, hanging down the axis), seam at the back. Its
/// ring centres shift by `lean` per metre down (a leg leaning out; zero for a straight tube).
#[allow(clippy::too_many_arguments)]
fn add_tube(
    p: &mut Panels,
    seams: &mut Vec<[u32; 2]>,
    top: DVec3,
    lean: DVec3,
    frame: (DVec3, DVec3, DVec3),
    size: TubeSize,
    nu: usize,
    resolution: f64,
) -> Result<Grid, ClothError> {
    positive("top_circumference", size.top_circumference)?;
    positive("bottom_circumference", size.bottom_circumference)?;
    let nv = divisions("length", size.length, resolution, 1)?;
    let (a, e1, e2) = frame;
    // The pattern is the cone's exact development (an annular sector; a rectangle for a
    // cylinder), so the 3D cone is the unstrained rest shape: a trapezoid pattern would stretch
    // the slant by sqrt(1 + (Δr/length)²) and bow the waist and hem edges.
    let (r_top, r_bot) = (
        size.top_circumference / TAU,
        size.bottom_circumference / TAU,
    );
    let slant = (size.length * size.length + (r_bot - r_top).powi(2)).sqrt();
    let dr = r_bot - r_top;
    let g = p.grid(nu, nv, |i, j| {
        let f = j as f64 / nv as f64; // 0 at the hem, 1 at the top
        let c =
            size.bottom_circumference + (size.top_circumference - size.bottom_circumference) * f;
        let t = i as f64 / nu as f64;
        let uv = if dr.abs() < 1e-9 * slant {
            DVec2::new((t - 0.5) * c, f * slant)
        } else {
            // distance from the cone's apex along the slant: ρ = r·slant/|Δr|; the sector angle
            // is 2π·|Δr|/slant at every height
            let rho = (c / TAU) * slant / dr.abs();
            let th = (t - 0.5) * TAU * dr.abs() / slant;
            let sign = if dr > 0.0 { -1.0 } else { 1.0 };
            DVec2::new(rho * th.sin(), sign * rho * th.cos())
        };
        let ring = top + (lean - a) * (1.0 - f) * size.length;
        (uv, ring_point(ring, e1, e2, c / TAU, t), ring)
    })?;
    seams.extend((0..=nv).map(|j| [g.at(0, j), g.at(nu, j)]));
    Ok(g)
}

/// A tube or skirt: one conical panel sewn closed along a back seam, its top ring centred at
/// `placement.centre`, hanging down the axis. Suggested pins: four points of the top ring.
pub fn tube(size: TubeSize, resolution: f64, placement: Placement) -> Result<Garment, ClothError> {
    let frame = placement.frame()?;
    let nu = divisions(
        "top_circumference",
        size.top_circumference.max(size.bottom_circumference),
        resolution,
        6,
    )?;
    let mut p = Panels::default();
    let mut seams = Vec::new();
    let g = add_tube(
        &mut p,
        &mut seams,
        placement.centre,
        DVec3::ZERO,
        frame,
        size,
        nu,
        resolution,
    )?;
    let nv = (p.pos.len() / (nu + 1)) - 1;
    let pins = (0..4).map(|k| g.at(k * nu / 4, nv)).collect();
    Ok(p.finish("tube", seams, pins, placement))
}

/// Sizes of a pair of trousers, m.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrousersSize {
    /// Waist circumference (top edge).
    pub waist: f64,
    /// Hip circumference (bottom of the yoke, where the legs start).
    pub hip: f64,
    /// Thigh circumference (top of each leg).
    pub thigh: f64,
    /// Hem circumference (bottom of each leg).
    pub hem: f64,
    /// Rise: waist to crotch, along the axis.
    pub rise: f64,
    /// Inseam: leg length, crotch to hem.
    pub inseam: f64,
    /// Distance between the two legs' centres at the crotch (default: the legs' top rings
    /// side by side, `max(hip / 2π, thigh / π)`); set it to the body's, e.g. for legs apart.
    #[serde(default)]
    pub leg_spacing: Option<f64>,
    /// How far each leg leans out from the axis, degrees (default 0: legs parallel; an A-pose
    /// figure's legs lean out a few degrees). Only the 3D start shape leans; the pattern is
    /// the same.
    #[serde(default)]
    pub leg_splay_deg: f64,
}

/// Trousers: a yoke tube (waist → hip) and two leg tubes (thigh → hem). Each leg's top ring is
/// sewn to half of the yoke's bottom ring (outer arc) and to the other leg (inner arc: the
/// crotch seam). Legs sit at ±e1. Suggested pins: four points of the waist.
pub fn trousers(
    size: TrousersSize,
    resolution: f64,
    placement: Placement,
) -> Result<Garment, ClothError> {
    let frame = placement.frame()?;
    let (a, e1, _) = frame;
    positive("hip", size.hip)?;
    positive("thigh", size.thigh)?;
    positive("rise", size.rise)?;
    if let Some(s) = size.leg_spacing {
        positive("leg_spacing", s)?;
    }
    if !size.leg_splay_deg.is_finite() || size.leg_splay_deg.abs() >= 45.0 {
        return Err(bad(
            "leg_splay_deg",
            format!(
                "{} degrees; a leg may lean at most 45 degrees from the axis",
                size.leg_splay_deg
            ),
        ));
    }
    let mut nu = divisions("hip", size.hip.max(size.waist), resolution, 8)?;
    nu += nu % 2;
    let half = nu / 2;
    let du = size.hip / nu as f64;
    let m = ((size.thigh / du).round() as usize).max(half + 2);
    let mut p = Panels::default();
    let mut seams = Vec::new();
    let yoke = TubeSize {
        top_circumference: size.waist,
        bottom_circumference: size.hip,
        length: size.rise,
    };
    let gy = add_tube(
        &mut p,
        &mut seams,
        placement.centre,
        DVec3::ZERO,
        frame,
        yoke,
        nu,
        resolution,
    )?;
    let ny = p.pos.len() / (nu + 1) - 1;
    let leg = TubeSize {
        top_circumference: size.thigh,
        bottom_circumference: size.hem,
        length: size.inseam,
    };
    let leg_top = placement.centre - a * size.rise;
    let off = e1
        * size
            .leg_spacing
            .map_or((0.5 * size.hip / TAU).max(size.thigh / TAU), |s| 0.5 * s);
    let lean = e1 * size.leg_splay_deg.to_radians().tan();
    let n0 = p.pos.len();
    let ga = add_tube(
        &mut p,
        &mut seams,
        leg_top + off,
        lean,
        frame,
        leg,
        m,
        resolution,
    )?;
    let nl = (p.pos.len() - n0) / (m + 1) - 1;
    let gb = add_tube(
        &mut p,
        &mut seams,
        leg_top - off,
        -lean,
        frame,
        leg,
        m,
        resolution,
    )?;
    // Outer arcs to the yoke's bottom ring (row 0 of the yoke is its hem).
    for k in 0..=half {
        seams.push([ga.at(k, nl), gy.at(k, 0)]);
        seams.push([gb.at(m - half + k, nl), gy.at(half + k, 0)]);
    }
    // Crotch seam: A's inner arc (front → back) to B's inner arc (front → back).
    for t in 0..=(m - half) {
        seams.push([ga.at(half + t, nl), gb.at(m - half - t, nl)]);
    }
    // Close the seams in the start shape: the yoke's bottom ring lies on the legs' outer arcs
    // and the two inner arcs meet between the legs. Every seam group moves to its mean; the
    // move fades out linearly up the yoke (to the waist) and down each leg (to the hem), so the
    // garment starts sewn (the pattern, i.e. the rest shape, is unchanged).
    let delta = seam_closing_moves(&p.pos, &seams);
    let yoke_moves: Vec<DVec3> = (0..=nu).map(|i| delta[gy.at(i, 0) as usize]).collect();
    for j in 0..=ny {
        let w = 1.0 - j as f64 / ny as f64;
        for (i, d) in yoke_moves.iter().enumerate() {
            p.pos[gy.at(i, j) as usize] += *d * w;
        }
    }
    for g in [ga, gb] {
        let moves: Vec<DVec3> = (0..=m).map(|k| delta[g.at(k, nl) as usize]).collect();
        for j in 0..=nl {
            let w = j as f64 / nl as f64;
            for (k, d) in moves.iter().enumerate() {
                p.pos[g.at(k, j) as usize] += *d * w;
            }
        }
    }
    let pins = (0..4).map(|k| gy.at(k * nu / 4, ny)).collect();
    Ok(p.finish("trousers", seams, pins, placement))
}

/// For each vertex, the move to the mean position of the vertices joined to it by seams
/// (directly or through a chain of seam pairs; zero for unsewn vertices): applied to all, it
/// closes every seam.
#[must_use]
pub fn seam_closing_moves(pos: &[DVec3], seams: &[[u32; 2]]) -> Vec<DVec3> {
    let n = pos.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for &[a, b] in seams {
        let (ra, rb) = (root(&mut parent, a as usize), root(&mut parent, b as usize));
        if ra != rb {
            parent[ra.max(rb)] = ra.min(rb);
        }
    }
    let mut sum = vec![(DVec3::ZERO, 0usize); n];
    let roots: Vec<usize> = (0..n).map(|i| root(&mut parent, i)).collect();
    for (i, &r) in roots.iter().enumerate() {
        sum[r].0 += pos[i];
        sum[r].1 += 1;
    }
    roots
        .iter()
        .enumerate()
        .map(|(i, &r)| sum[r].0 / sum[r].1 as f64 - pos[i])
        .collect()
}

/// Sizes of a bra, m.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BraSize {
    /// Underbust (band) rest circumference.
    pub underbust: f64,
    /// Band width along the axis.
    pub band_width: f64,
    /// Width of each cup's base (sewn to the band's top edge).
    pub cup_width: f64,
    /// Height of each cup patch at its centre.
    pub cup_height: f64,
}

/// A bra: a chest band (closed by a back seam) and two cup patches whose bottom edges are sewn
/// to the band's top edge either side of a centre gore. The cups are flat pattern patches
/// (no darts), placed bulging forward. Suggested pins: each cup's top (strap points) and the
/// band's back centre.
pub fn bra(size: BraSize, resolution: f64, placement: Placement) -> Result<Garment, ClothError> {
    let (a, e1, e2) = placement.frame()?;
    positive("cup_width", size.cup_width)?;
    positive("cup_height", size.cup_height)?;
    let mut nu = divisions("underbust", size.underbust, resolution, 16)?;
    nu += (4 - nu % 4) % 4;
    let nv = divisions("band_width", size.band_width, resolution, 1)?;
    let r = size.underbust / TAU;
    let du = size.underbust / nu as f64;
    let nc = ((size.cup_width / du).round() as usize).max(2);
    let gore = 1usize;
    if 2 * (nc + gore) > nu / 2 {
        return Err(bad(
            "cup_width",
            format!(
                "two cups of {} m plus the centre gore do not fit on the front half of a {} m band",
                size.cup_width, size.underbust
            ),
        ));
    }
    let nh = divisions("cup_height", size.cup_height, resolution, 2)?;
    let mut p = Panels::default();
    let mut seams = Vec::new();
    let bottom = placement.centre - a * 0.5 * size.band_width;
    let gb = p.grid(nu, nv, |i, j| {
        let v = size.band_width * j as f64 / nv as f64;
        let t = i as f64 / nu as f64;
        (
            DVec2::new(size.underbust * t, v),
            ring_point(bottom + a * v, e1, e2, r, t),
            bottom + a * v,
        )
    })?;
    seams.extend((0..=nv).map(|j| [gb.at(0, j), gb.at(nu, j)]));
    let front = nu / 2;
    let mut pins = vec![gb.at(0, nv / 2)];
    let top = bottom + a * size.band_width;
    let depth = 0.45 * size.cup_height;
    for start in [front + gore, front - gore - nc] {
        let gc = p.grid(nc, nh, |k, j| {
            let s = k as f64 / nc as f64;
            let t = j as f64 / nh as f64;
            let profile = 1.0 - 0.6 * (2.0 * s - 1.0).powi(2);
            let hgt = size.cup_height * t * profile;
            let uv = DVec2::new(size.cup_width * (s - 0.5), hgt);
            let tt = (start as f64 + s * nc as f64) / nu as f64;
            let base = ring_point(top, e1, e2, r, tt);
            let radial = (base - top).normalize_or_zero();
            let bulge = depth * (PI * t).sin() * profile;
            (
                uv,
                base + a * (0.8 * hgt) + radial * bulge,
                top + a * (0.8 * hgt),
            )
        })?;
        for k in 0..=nc {
            seams.push([gc.at(k, 0), gb.at(start + k, nv)]);
        }
        pins.push(gc.at(nc / 2, nh));
    }
    Ok(p.finish("bra", seams, pins, placement))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolution_controls_vertex_count() {
        let pl = Placement::default();
        let a = band(0.2, 0.03, 0.01, 0.035, pl).expect("band");
        let b = band(0.2, 0.03, 0.005, 0.035, pl).expect("band");
        assert!(
            b.vertex_count() > 3 * a.vertex_count(),
            "{} {}",
            a.vertex_count(),
            b.vertex_count()
        );
        assert!(band(0.2, 0.03, -1.0, 0.035, pl).is_err());
        assert!(band(0.2, f64::NAN, 0.01, 0.035, pl).is_err());
    }

    /// A resolution that would give millions of vertices is refused before the mesh is
    /// allocated, naming the resolution (a skirt at 0.11 mm used to abort on allocation).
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

    fn trousers_size(leg_spacing: Option<f64>, leg_splay_deg: f64) -> TrousersSize {
        TrousersSize {
            waist: 0.7,
            hip: 0.9,
            thigh: 0.5,
            hem: 0.3,
            rise: 0.28,
            inseam: 0.4,
            leg_spacing,
            leg_splay_deg,
        }
    }

    /// Every ring vertex lies in its ring's plane (perpendicular to the axis through its
    /// centre) at the ring's radius; the trouser legs' centres sit at ±leg_spacing / 2 at the
    /// crotch and lean out by `leg_splay_deg` (the crotch and hem rows only: the rows next to
    /// the yoke are moved to close the seams).
    #[test]
    fn ring_centres_are_the_rings_axes() {
        let pl = Placement::default();
        let b = band(0.3, 0.04, 0.01, 0.05, pl).expect("band");
        for (p, c) in b.positions.iter().zip(&b.centres) {
            assert!(((*p - *c).length() - 0.05).abs() < 1e-12);
            assert!((*p - *c).dot(DVec3::Y).abs() < 1e-12);
        }
        let t = tube(
            TubeSize {
                top_circumference: 0.6,
                bottom_circumference: 0.9,
                length: 0.4,
            },
            0.02,
            pl,
        )
        .expect("tube");
        for (p, c) in t.positions.iter().zip(&t.centres) {
            assert!((*p - *c).dot(DVec3::Y).abs() < 1e-12);
            assert!(c.x.abs() < 1e-12 && c.z.abs() < 1e-12);
            let r = (*p - *c).length();
            assert!((0.6 / TAU - 1e-9..=0.9 / TAU + 1e-9).contains(&r), "{r}");
        }
        let (spacing, splay) = (0.24, 10.0_f64);
        let g = trousers(trousers_size(Some(spacing), splay), 0.02, pl).expect("trousers");
        let crotch = -0.28;
        let hem = crotch - 0.4;
        let leg_centres: Vec<DVec3> = g
            .centres
            .iter()
            .copied()
            .filter(|c| c.x.abs() > 1e-9)
            .collect();
        assert!(!leg_centres.is_empty());
        for c in &leg_centres {
            // on one of the two leaning axes
            let expect = 0.5 * spacing + (crotch - c.y) * splay.to_radians().tan();
            assert!((c.x.abs() - expect).abs() < 1e-9, "{c:?}");
        }
        let at_hem = leg_centres
            .iter()
            .filter(|c| (c.y - hem).abs() < 1e-9)
            .count();
        assert!(at_hem > 0);
        // Hem rings are untouched by the seam closing: at the leg's hem radius.
        for (p, c) in g.positions.iter().zip(&g.centres) {
            if (c.y - hem).abs() < 1e-9 {
                assert!(((*p - *c).length() - 0.3 / TAU).abs() < 1e-9);
            }
        }
        assert!(g.max_seam_gap(&g.positions) < 1e-12, "starts sewn");
        // The default: legs side by side, parallel.
        let d = trousers(trousers_size(None, 0.0), 0.02, pl).expect("trousers");
        let xs: Vec<f64> = d
            .centres
            .iter()
            .map(|c| c.x.abs())
            .filter(|&x| x > 1e-9)
            .collect();
        let want = (0.5 * 0.9 / TAU).max(0.5 / TAU);
        assert!(xs.iter().all(|x| (x - want).abs() < 1e-9), "{want}");
        assert!(trousers(trousers_size(Some(-0.1), 0.0), 0.02, pl).is_err());
        assert!(trousers(trousers_size(None, 50.0), 0.02, pl).is_err());
        assert!(trousers(trousers_size(None, f64::NAN), 0.02, pl).is_err());
    }

    #[test]
    fn generators_produce_consistent_meshes() {
        let pl = Placement::default();
        let gs = [
            rectangle(0.5, 0.4, 0.05, pl).expect("rect"),
            band(0.2, 0.03, 0.01, 0.035, pl).expect("band"),
            tube(
                TubeSize {
                    top_circumference: 0.7,
                    bottom_circumference: 1.0,
                    length: 0.5,
                },
                0.03,
                pl,
            )
            .expect("tube"),
            trousers(
                TrousersSize {
                    waist: 0.8,
                    hip: 1.0,
                    thigh: 0.6,
                    hem: 0.4,
                    rise: 0.25,
                    inseam: 0.75,
                    leg_spacing: None,
                    leg_splay_deg: 0.0,
                },
                0.04,
                pl,
            )
            .expect("trousers"),
            bra(
                BraSize {
                    underbust: 0.75,
                    band_width: 0.06,
                    cup_width: 0.15,
                    cup_height: 0.12,
                },
                0.015,
                pl,
            )
            .expect("bra"),
        ];
        for g in &gs {
            let n = g.vertex_count() as u32;
            assert!(g.triangles.iter().flatten().all(|&i| i < n), "{}", g.name);
            assert!(g.seams.iter().flatten().all(|&i| i < n), "{}", g.name);
            assert!(g.suggested_pins.iter().all(|&i| i < n), "{}", g.name);
            assert_eq!(g.pattern.as_ref().map(Vec::len), Some(g.vertex_count()));
            assert_eq!(g.centres.len(), g.vertex_count(), "{}", g.name);
        }
        // Bands and tubes start closed.
        assert!(gs[1].max_seam_gap(&gs[1].positions) < 1e-12);
        assert!(gs[2].max_seam_gap(&gs[2].positions) < 1e-12);
    }
}
