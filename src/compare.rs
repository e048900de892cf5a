//! `snug compare OUT_A OUT_B`: a page with two runs side by side (size M against L, soft
//! against rigid, one fabric against another) and the difference map on the body.
//!
//! Its inputs are two output folders of `snug run`. Besides `report.json` (the figures and
//! the per-step series), it reads [`SURFACES_FILE`], the end state of the run that
//! [`write_surfaces`] writes beside the page: the skin surface and its per-vertex contact
//! pressure and normal displacement, the garment and its per-triangle strain, in the compact
//! little-endian layout of [`SurfaceData`] (`docs/page.md`).
//!
//! The page ([`write_compare`]) is self-contained like `index.html`: the two end states in two
//! `<model-viewer>` views with one camera (an orbit of either view turns the others), the same
//! colour maps on both (pressure, indentation, strain, on one shared scale), the difference
//! map A − B of pressure (kPa) and indentation (mm) on the body in a diverging map centred on
//! 0, the two reports' headline figures in one table with a difference column, and the
//! per-step series of both runs overlaid in SVG plots. Two bodies whose surface meshes differ
//! are still shown side by side, without the difference map; the page says why.

use crate::output_dir::{safe_name, write_atomic};
use crate::page::{
    STYLE, StillMesh, Surfaces, VIEWER_FILE, VIEWER_JS, escape, linear, sig3, still_glb,
    vertex_means,
};
use crate::stats::percentile;
use anyhow::{Context, Result, anyhow, bail};
use base64::Engine;
use base64::engine::general_purpose::STANDARD as BASE64;
use glam::DVec3;
use plotters::prelude::*;
use serde_json::Value;
use snug_output::ColourMap;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The file of the end state a run writes beside its page, read by `snug compare`.
pub const SURFACES_FILE: &str = "surfaces.bin";

/// The first bytes of [`SURFACES_FILE`] (format version 1).
const MAGIC: &[u8; 8] = b"SNUGSRF1";

/// The largest [`SURFACES_FILE`] compare reads, bytes (about 10 million vertices).
pub const MAX_SURFACES_BYTES: u64 = 512 << 20;

/// The largest `report.json` compare reads, bytes.
pub const MAX_REPORT_BYTES: u64 = 64 << 20;

/// The end state of a run, as [`SURFACES_FILE`] stores it. Little-endian, in this order:
///
/// | bytes | content |
/// |---|---|
/// | 8 | `SNUGSRF1` |
/// | 4 × 4 | `u32` skin vertices `ns`, skin triangles `nt`, garment vertices `ng`, garment triangles `ngt` (0, 0 for a bare figure) |
/// | 12 `ns` | `f32` skin positions x, y, z, m |
/// | 12 `nt` | `u32` skin triangles (vertex indices) |
/// | 4 `ns` | `f32` contact pressure per skin vertex (the mean of its triangles'), Pa |
/// | 4 `ns` | `f32` displacement per skin vertex from rest along the rest normal, m (inward negative) |
/// | 12 `ng` | `f32` garment positions, m |
/// | 12 `ngt` | `u32` garment triangles |
/// | 4 `ngt` | `f32` strain per garment triangle (its largest of warp, weft, shear; 0.01 = 1 %) |
#[derive(Clone, Debug, PartialEq)]
pub struct SurfaceData {
    /// Skin surface positions, m.
    pub skin: Vec<[f32; 3]>,
    /// Skin surface triangles.
    pub skin_tris: Vec<[u32; 3]>,
    /// Contact pressure per skin vertex, Pa.
    pub pressure_pa: Vec<f32>,
    /// Displacement per skin vertex from rest along the rest normal, m (inward negative).
    pub normal_disp_m: Vec<f32>,
    /// Garment positions, m (empty for a bare figure).
    pub garment: Vec<[f32; 3]>,
    /// Garment triangles.
    pub garment_tris: Vec<[u32; 3]>,
    /// Strain per garment triangle (0.01 = 1 %).
    pub garment_strain: Vec<f32>,
}

/// Why a [`SURFACES_FILE`] could not be decoded.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum SurfacesError {
    /// It does not start with `SNUGSRF1`.
    #[error("not a snug surfaces file (it does not start with SNUGSRF1)")]
    Magic,
    /// Its length does not match the counts in its header.
    #[error("{found} bytes where its header announces {expected}")]
    Length {
        /// The length the header's counts give.
        expected: u64,
        /// The file's length.
        found: u64,
    },
    /// A triangle names a vertex that is not there.
    #[error("a {mesh} triangle names vertex {index} of {count}")]
    Index {
        /// `skin` or `garment`.
        mesh: &'static str,
        /// The vertex index.
        index: u32,
        /// The mesh's vertex count.
        count: usize,
    },
    /// A position or value is NaN or infinite.
    #[error("a {what} is not finite")]
    NonFinite {
        /// What it is.
        what: &'static str,
    },
}

impl SurfaceData {
    /// The end state of a run from the page's [`Surfaces`].
    #[must_use]
    pub fn from_surfaces(s: &Surfaces<'_>) -> Self {
        let f3 = |p: &DVec3| [p.x as f32, p.y as f32, p.z as f32];
        let pressure_pa = match s.contact {
            Some((_, p)) => vertex_means(s.skin.len(), s.skin_tris, p),
            None => vec![0.0; s.skin.len()],
        };
        let (garment, garment_tris, garment_strain) = match s.contact {
            Some((cloth, _)) => (
                cloth.x.iter().map(f3).collect(),
                cloth.triangles.clone(),
                cloth
                    .triangle_strains()
                    .iter()
                    .map(|e| e[0].abs().max(e[1].abs()).max(e[2].abs()) as f32)
                    .collect(),
            ),
            None => (Vec::new(), Vec::new(), Vec::new()),
        };
        Self {
            skin: s.skin.iter().map(f3).collect(),
            skin_tris: s.skin_tris.to_vec(),
            pressure_pa: pressure_pa.iter().map(|&p| p as f32).collect(),
            normal_disp_m: s.disp.iter().map(|&d| d as f32).collect(),
            garment,
            garment_tris,
            garment_strain,
        }
    }

    /// The file's bytes.
    #[must_use]
    pub fn encode(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(self.encoded_len());
        b.extend_from_slice(MAGIC);
        for n in [
            self.skin.len(),
            self.skin_tris.len(),
            self.garment.len(),
            self.garment_tris.len(),
        ] {
            b.extend_from_slice(&(n as u32).to_le_bytes());
        }
        let f = |b: &mut Vec<u8>, v: &[f32]| v.iter().for_each(|x| b.extend(x.to_le_bytes()));
        let u = |b: &mut Vec<u8>, v: &[[u32; 3]]| {
            v.iter().flatten().for_each(|x| b.extend(x.to_le_bytes()));
        };
        f(&mut b, self.skin.as_flattened());
        u(&mut b, &self.skin_tris);
        f(&mut b, &self.pressure_pa);
        f(&mut b, &self.normal_disp_m);
        f(&mut b, self.garment.as_flattened());
        u(&mut b, &self.garment_tris);
        f(&mut b, &self.garment_strain);
        b
    }

    /// The length of [`SurfaceData::encode`], bytes.
    #[must_use]
    pub fn encoded_len(&self) -> usize {
        24 + 20 * self.skin.len()
            + 12 * self.skin_tris.len()
            + 12 * self.garment.len()
            + 16 * self.garment_tris.len()
    }

    /// Reads the file's bytes.
    ///
    /// # Errors
    /// A wrong magic or length, a triangle index out of range, a non-finite value.
    pub fn decode(bytes: &[u8]) -> Result<Self, SurfacesError> {
        if bytes.len() < 24 || &bytes[..8] != MAGIC {
            return Err(SurfacesError::Magic);
        }
        let word = |i: usize| {
            u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]) as u64
        };
        let (ns, nt, ng, ngt) = (word(8), word(12), word(16), word(20));
        let expected = 24 + 20 * ns + 12 * nt + 12 * ng + 16 * ngt;
        if expected != bytes.len() as u64 {
            return Err(SurfacesError::Length {
                expected,
                found: bytes.len() as u64,
            });
        }
        let mut at = 24;
        let mut take = |n: u64| {
            let s = &bytes[at..at + n as usize * 4];
            at += n as usize * 4;
            s.chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]])
                .collect::<Vec<[u8; 4]>>()
        };
        let floats =
            |w: Vec<[u8; 4]>| -> Vec<f32> { w.into_iter().map(f32::from_le_bytes).collect() };
        let ints =
            |w: Vec<[u8; 4]>| -> Vec<u32> { w.into_iter().map(u32::from_le_bytes).collect() };
        let triples_f = |v: Vec<f32>| v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let triples_u = |v: Vec<u32>| v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let d = Self {
            skin: triples_f(floats(take(3 * ns))),
            skin_tris: triples_u(ints(take(3 * nt))),
            pressure_pa: floats(take(ns)),
            normal_disp_m: floats(take(ns)),
            garment: triples_f(floats(take(3 * ng))),
            garment_tris: triples_u(ints(take(3 * ngt))),
            garment_strain: floats(take(ngt)),
        };
        for (mesh, tris, count) in [
            ("skin", &d.skin_tris, d.skin.len()),
            ("garment", &d.garment_tris, d.garment.len()),
        ] {
            if let Some(&index) = tris.iter().flatten().find(|&&i| i as usize >= count) {
                return Err(SurfacesError::Index { mesh, index, count });
            }
        }
        for (what, v) in [
            ("skin position", d.skin.as_flattened()),
            ("skin pressure", &d.pressure_pa),
            ("skin displacement", &d.normal_disp_m),
            ("garment position", d.garment.as_flattened()),
            ("garment strain", &d.garment_strain),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(SurfacesError::NonFinite { what });
            }
        }
        Ok(d)
    }

    /// The skin indentation per vertex, mm (inward displacement, 0 where the skin bulges).
    fn indentation_mm(&self) -> Vec<f64> {
        self.normal_disp_m
            .iter()
            .map(|&d| (-f64::from(d) * 1e3).max(0.0))
            .collect()
    }

    /// The contact pressure per skin vertex, kPa.
    fn pressure_kpa(&self) -> Vec<f64> {
        self.pressure_pa
            .iter()
            .map(|&p| f64::from(p) / 1e3)
            .collect()
    }

    /// The garment strain per vertex (the mean of its triangles'), %.
    fn strain_pct(&self) -> Vec<f64> {
        let pct: Vec<f64> = self
            .garment_strain
            .iter()
            .map(|&e| 100.0 * f64::from(e))
            .collect();
        vertex_means(self.garment.len(), &self.garment_tris, &pct)
    }

    fn has_garment(&self) -> bool {
        !self.garment.is_empty()
    }
}

/// Writes [`SURFACES_FILE`] into the output folder `o`.
///
/// # Errors
/// The file cannot be written.
pub fn write_surfaces(o: &Path, s: &Surfaces<'_>) -> Result<()> {
    let bytes = SurfaceData::from_surfaces(s).encode();
    write_atomic(&o.join(SURFACES_FILE), |w| w.write_all(&bytes))
}

/// One run read back from its output folder.
struct Run {
    /// The folder, as given.
    dir: PathBuf,
    /// Its label on the page: the scene's name.
    name: String,
    /// `report.json`.
    report: Value,
    /// [`SURFACES_FILE`].
    surfaces: SurfaceData,
}

/// Reads `path` if it is a regular file of at most `limit` bytes.
fn read_limited(path: &Path, limit: u64, what: &str) -> Result<Vec<u8>> {
    let meta =
        std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?;
    if !meta.is_file() {
        bail!("{} is not a file", path.display());
    }
    if meta.len() > limit {
        bail!(
            "{} is {} bytes, more than the {limit} a {what} may have",
            path.display(),
            meta.len()
        );
    }
    std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))
}

/// Reads the run in the output folder `dir`, refusing a folder that is not a complete snug
/// output.
fn read_run(dir: &Path) -> Result<Run> {
    let shown = dir.display();
    if !dir.is_dir() {
        bail!("{shown} is not a folder");
    }
    let report_path = dir.join("report.json");
    if !report_path.exists() {
        bail!("{shown} is not a snug output folder: it has no report.json");
    }
    let bytes = read_limited(&report_path, MAX_REPORT_BYTES, "report.json")?;
    let report: Value = serde_json::from_slice(&bytes)
        .with_context(|| format!("{} is not JSON", report_path.display()))?;
    let Some(status) = report.get("status").and_then(Value::as_str) else {
        bail!(
            "{} is not a snug report: it has no status",
            report_path.display()
        );
    };
    if status != "complete" {
        bail!("{shown}: the run is not complete (report.json's status is `{status}`)");
    }
    let surfaces_path = dir.join(SURFACES_FILE);
    if !surfaces_path.exists() {
        bail!(
            "{shown} has no {SURFACES_FILE} (the end state compare needs): run the scene again \
             with `snug run`"
        );
    }
    let bytes = read_limited(&surfaces_path, MAX_SURFACES_BYTES, SURFACES_FILE)?;
    let surfaces = SurfaceData::decode(&bytes)
        .with_context(|| format!("cannot read {}", surfaces_path.display()))?;
    let name = report
        .get("scene")
        .and_then(Value::as_str)
        .unwrap_or("run")
        .to_owned();
    Ok(Run {
        dir: dir.to_owned(),
        name,
        report,
        surfaces,
    })
}

/// The default output folder of `snug compare A B`: `compare-<A>-<B>` (the folders' names
/// through [`safe_name`]) next to `a`.
#[must_use]
pub fn default_out(a: &Path, b: &Path) -> PathBuf {
    let name = |p: &Path| {
        let n = p
            .canonicalize()
            .ok()
            .and_then(|c| c.file_name().map(|n| n.to_string_lossy().into_owned()))
            .or_else(|| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .unwrap_or_default();
        safe_name(&n)
    };
    let parent = a
        .canonicalize()
        .ok()
        .and_then(|c| c.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."));
    parent.join(format!("compare-{}-{}", name(a), name(b)))
}

/// What [`write_compare`] wrote.
#[derive(Debug)]
pub struct CompareSummary {
    /// The page.
    pub page: PathBuf,
    /// Why there is no difference map (the bodies' surface meshes differ), if there is none.
    pub no_difference: Option<String>,
}

/// Compares the runs in the output folders `a` and `b`: writes `index.html`, [`VIEWER_FILE`]
/// and the difference maps as `difference-pressure.glb` (with garments) and
/// `difference-indentation.glb` into `out` (default [`default_out`]).
///
/// # Errors
/// A folder that is not a snug output, a run that is not complete, a folder without
/// [`SURFACES_FILE`] or with a damaged one, `out` holding a run (a `report.json`: one of the
/// two folders, or another run's), a file that cannot be written.
pub fn write_compare(a: &Path, b: &Path, out: Option<&Path>) -> Result<CompareSummary> {
    let mut ra = read_run(a)?;
    let mut rb = read_run(b)?;
    if ra.name == rb.name {
        // two runs of one scene: tell them apart by their folders
        for r in [&mut ra, &mut rb] {
            if let Some(f) = r.dir.file_name() {
                r.name = format!("{} ({})", r.name, f.to_string_lossy());
            }
        }
    }
    let out = out.map_or_else(|| default_out(a, b), Path::to_path_buf);
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    if out.join("report.json").exists() {
        bail!(
            "the comparison would overwrite the page of the run in {}: give another --out",
            out.display()
        );
    }
    write_atomic(&out.join(VIEWER_FILE), |w| w.write_all(VIEWER_JS))?;
    let (sa, sb) = (&ra.surfaces, &rb.surfaces);
    let no_difference = if sa.skin_tris != sb.skin_tris || sa.skin.len() != sb.skin.len() {
        Some(format!(
            "The two bodies have different surface meshes ({}: {} vertices, {} triangles; {}: \
             {} vertices, {} triangles): they are shown side by side, without a difference map.",
            ra.name,
            sa.skin.len(),
            sa.skin_tris.len(),
            rb.name,
            sb.skin.len(),
            sb.skin_tris.len()
        ))
    } else {
        None
    };
    let diffs = if no_difference.is_none() {
        difference_maps(sa, sb)?
    } else {
        Vec::new()
    };
    for d in &diffs {
        write_atomic(&out.join(format!("difference-{}.glb", d.name)), |w| {
            w.write_all(&d.glbs[0])
        })?;
    }
    let views = view_maps(sa, sb)?;
    let html = compare_html(&ra, &rb, &views, &diffs, no_difference.as_deref())?;
    let page = out.join("index.html");
    write_atomic(&page, |w| w.write_all(html.as_bytes()))?;
    Ok(CompareSummary {
        page,
        no_difference,
    })
}

/// One colour map on the page: a GLB per view, with the legend's range.
struct Map {
    /// Its key on the page.
    name: &'static str,
    /// Its label in the switch.
    label: &'static str,
    /// The legend's range, in `unit`.
    range: (f64, f64),
    /// The legend's unit.
    unit: &'static str,
    /// The GLB of each view (two for the side-by-side views, one for a difference map).
    glbs: Vec<Vec<u8>>,
}

/// Positions as `DVec3`.
fn dvec(p: &[[f32; 3]]) -> Vec<DVec3> {
    p.iter()
        .map(|c| DVec3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2])))
        .collect()
}

/// How a still GLB of one run shows its garment.
enum Garment<'a> {
    /// Not at all (a map on the skin).
    Hidden,
    /// In its plain colour.
    Plain,
    /// In these per-vertex colours.
    Coloured(&'a [[f32; 3]]),
}

/// A still GLB of one run's end state, the skin coloured when given.
fn run_glb(
    s: &SurfaceData,
    skin_colours: Option<&[[f32; 3]]>,
    garment: Garment<'_>,
) -> Result<Vec<u8>> {
    let skin = dvec(&s.skin);
    let garment_x = dvec(&s.garment);
    let skin_mesh: StillMesh<'_> = (&skin, &s.skin_tris, skin_colours);
    let garment_mesh: Option<StillMesh<'_>> = match garment {
        _ if !s.has_garment() => None,
        Garment::Hidden => None,
        Garment::Plain => Some((&garment_x, &s.garment_tris, None)),
        Garment::Coloured(c) => Some((&garment_x, &s.garment_tris, Some(c))),
    };
    still_glb(skin_mesh, garment_mesh)
}

/// The 99th percentile of the positive values (at least `floor`).
fn top(v: &[f64], floor: f64) -> f64 {
    let positive: Vec<f64> = v.iter().copied().filter(|&x| x > 0.0).collect();
    percentile(&positive, 0.99).max(floor)
}

/// Viridis colours (linear RGB) over `(0, hi)`.
fn viridis(v: &[f64], hi: f64) -> Vec<[f32; 3]> {
    v.iter()
        .map(|&x| linear(ColourMap::Viridis.map(x, (0.0, hi))))
        .collect()
}

/// A colour map on the skin: key, label, unit, its values per vertex, whether it is shown.
type SkinMap = (
    &'static str,
    &'static str,
    &'static str,
    fn(&SurfaceData) -> Vec<f64>,
    bool,
);

/// The side-by-side views: the plain end states, then each colour map on one scale for both
/// (the skin's maps without the garment, the garment's on the plain skin).
fn view_maps(a: &SurfaceData, b: &SurfaceData) -> Result<Vec<Map>> {
    let mut maps = vec![Map {
        name: "plain",
        label: "the end state",
        range: (0.0, 0.0),
        unit: "",
        glbs: vec![
            run_glb(a, None, Garment::Plain)?,
            run_glb(b, None, Garment::Plain)?,
        ],
    }];
    let garment = a.has_garment() || b.has_garment();
    let skin_maps: [SkinMap; 2] = [
        (
            "pressure",
            "Contact pressure (kPa)",
            "kPa",
            SurfaceData::pressure_kpa,
            garment,
        ),
        (
            "indentation",
            "Skin indentation (mm)",
            "mm",
            SurfaceData::indentation_mm,
            true,
        ),
    ];
    for (name, label, unit, values, shown) in skin_maps {
        if !shown {
            continue;
        }
        let (va, vb) = (values(a), values(b));
        let hi = top(&va, 1e-3).max(top(&vb, 1e-3));
        maps.push(Map {
            name,
            label,
            range: (0.0, hi),
            unit,
            glbs: vec![
                run_glb(a, Some(&viridis(&va, hi)), Garment::Hidden)?,
                run_glb(b, Some(&viridis(&vb, hi)), Garment::Hidden)?,
            ],
        });
    }
    if garment {
        let (va, vb) = (a.strain_pct(), b.strain_pct());
        let hi = top(&va, 1e-2).max(top(&vb, 1e-2));
        maps.push(Map {
            name: "strain",
            label: "Garment strain (%)",
            range: (0.0, hi),
            unit: "%",
            glbs: vec![
                run_glb(a, None, Garment::Coloured(&viridis(&va, hi)))?,
                run_glb(b, None, Garment::Coloured(&viridis(&vb, hi)))?,
            ],
        });
    }
    Ok(maps)
}

/// The difference maps A − B on A's body (the two share its topology): contact pressure in
/// kPa (when either run has a garment) and indentation in mm, each in the blue–white–red
/// map over ±(the 99th percentile of |A − B|), white at 0.
fn difference_maps(a: &SurfaceData, b: &SurfaceData) -> Result<Vec<Map>> {
    let mut maps = Vec::new();
    let mut add = |name, label, unit, va: Vec<f64>, vb: Vec<f64>, floor: f64| -> Result<()> {
        let d: Vec<f64> = va.iter().zip(&vb).map(|(x, y)| x - y).collect();
        let abs: Vec<f64> = d.iter().map(|x| x.abs()).collect();
        let m = top(&abs, floor);
        let colours: Vec<[f32; 3]> = d
            .iter()
            .map(|&x| linear(ColourMap::Diverging.map(x, (-m, m))))
            .collect();
        let skin = dvec(&a.skin);
        maps.push(Map {
            name,
            label,
            range: (-m, m),
            unit,
            glbs: vec![still_glb((&skin, &a.skin_tris, Some(&colours)), None)?],
        });
        Ok(())
    };
    if a.has_garment() || b.has_garment() {
        add(
            "pressure",
            "Contact pressure A − B (kPa)",
            "kPa",
            a.pressure_kpa(),
            b.pressure_kpa(),
            1e-3,
        )?;
    }
    add(
        "indentation",
        "Skin indentation A − B (mm)",
        "mm",
        a.indentation_mm(),
        b.indentation_mm(),
        1e-3,
    )?;
    Ok(maps)
}

/// One row of the figures table: its label, where the value is in `report.json`, the factor
/// into the unit, and the unit.
type Figure = (&'static str, &'static str, f64, &'static str);

/// The headline figures of `report.json`, grouped under headings.
const FIGURES: [(&str, &[Figure]); 6] = [
    (
        "Run",
        &[
            ("Coupled steps", "/steps", 1.0, ""),
            ("Time step", "/dt", 1e3, "ms"),
            ("Tissue tetrahedra", "/tets", 1.0, ""),
            ("Skin vertices", "/skin_vertices", 1.0, ""),
            ("Garment vertices", "/cloth_vertices", 1.0, ""),
            ("Wall-clock time of the steps", "/wall_seconds", 1.0, "s"),
            ("Steps per second", "/steps_per_second", 1.0, "1/s"),
        ],
    ),
    (
        "Contact",
        &[
            ("Peak pressure", "/contact/max_pressure_kpa", 1.0, "kPa"),
            (
                "95th-percentile pressure",
                "/contact/p95_pressure_kpa",
                1.0,
                "kPa",
            ),
            (
                "Mean pressure (loaded triangles)",
                "/contact/mean_pressure_kpa",
                1.0,
                "kPa",
            ),
            (
                "Contacts at the last step",
                "/contact/contacts_last_step",
                1.0,
                "",
            ),
            (
                "Deepest penetration, last step",
                "/contact/max_penetration_m",
                1e3,
                "mm",
            ),
            (
                "Deepest penetration, any step",
                "/contact/max_penetration_any_step_m",
                1e3,
                "mm",
            ),
        ],
    ),
    (
        "Garment",
        &[
            ("Largest strain", "/garment/max_strain", 100.0, "%"),
            (
                "Mean strain (area-weighted)",
                "/garment/mean_strain",
                100.0,
                "%",
            ),
            ("Widest seam gap", "/garment/max_seam_gap_m", 1e3, "mm"),
            (
                "Deepest sink below the unloaded skin",
                "/garment/max_sink_m",
                1e3,
                "mm",
            ),
            (
                "Mean sink below the unloaded skin",
                "/garment/mean_sink_m",
                1e3,
                "mm",
            ),
            (
                "Slip over the body since its fit-in, net",
                "/garment/slip/net_m",
                1e3,
                "mm",
            ),
            (
                "Slip over the body since its fit-in, mean",
                "/garment/slip/mean_m",
                1e3,
                "mm",
            ),
        ],
    ),
    (
        "Skin and tissue",
        &[
            ("Largest indentation", "/skin/max_indentation_m", 1e3, "mm"),
            (
                "99th-percentile indentation",
                "/skin/p99_indentation_m",
                1e3,
                "mm",
            ),
            ("Largest bulge", "/skin/max_bulge_m", 1e3, "mm"),
            (
                "Tissue volume change",
                "/volume/total_change_rel",
                100.0,
                "%",
            ),
            (
                "Smallest tet volume ratio",
                "/volume/tet_ratio_min",
                1.0,
                "",
            ),
            ("Largest tet volume ratio", "/volume/tet_ratio_max", 1.0, ""),
        ],
    ),
    (
        "The same garment on the rigid body",
        &[
            (
                "95th-percentile pressure",
                "/rigid_baseline/p95_pressure_kpa",
                1.0,
                "kPa",
            ),
            ("Largest strain", "/rigid_baseline/max_strain", 100.0, "%"),
            (
                "Deepest sink below the unloaded skin",
                "/rigid_baseline/max_sink_m",
                1e3,
                "mm",
            ),
        ],
    ),
    (
        "Body",
        &[("Rigid (no soft tissue): 1 = yes", "/rigid_skin", 1.0, "")],
    ),
];

/// A figure of `report.json` in its unit (booleans as 0 or 1), if present.
fn figure(report: &Value, pointer: &str, factor: f64) -> Option<f64> {
    let v = report.pointer(pointer)?;
    v.as_f64()
        .or_else(|| v.as_bool().map(|b| f64::from(u8::from(b))))
        .map(|x| x * factor)
}

/// One per-step series of `report.json`'s `series`, plotted for both runs.
const SERIES: [(&str, &str, &str, &str, f64); 5] = [
    (
        "pressure",
        "Peak contact pressure",
        "pressure (kPa)",
        "max_pressure_kpa",
        1.0,
    ),
    (
        "penetration",
        "Deepest garment point below the skin",
        "penetration (mm)",
        "max_penetration_m",
        1e3,
    ),
    (
        "contacts",
        "Garment-skin contacts",
        "contacts",
        "contacts",
        1.0,
    ),
    (
        "volume",
        "Tissue volume change from the start",
        "volume change (%)",
        "volume_change_rel",
        100.0,
    ),
    (
        "worst_outside",
        "Worst tet outside its volume range",
        "outside range (% of rest volume)",
        "worst_outside_rel",
        100.0,
    ),
];

/// The points (t in s, value in its unit) of one series of a run.
fn series(report: &Value, field: &str, factor: f64) -> Vec<(f64, f64)> {
    report
        .get("series")
        .and_then(Value::as_array)
        .map(|s| {
            s.iter()
                .filter_map(|p| Some((p.get("t")?.as_f64()?, p.get(field)?.as_f64()? * factor)))
                .collect()
        })
        .unwrap_or_default()
}

/// The colours of run A and run B in the plots.
const COLOUR_A: RGBColor = RGBColor(31, 84, 180);
const COLOUR_B: RGBColor = RGBColor(214, 96, 20);

/// One plot of both runs' series (label, points) as SVG text, with a legend.
fn overlay_svg(title: &str, y_label: &str, runs: [(&str, &[(f64, f64)]); 2]) -> Result<String> {
    let [(la, a), (lb, b)] = runs;
    crate::page::lines_svg(title, y_label, &[(la, a, COLOUR_A), (lb, b, COLOUR_B)])
}

/// `x` for the figures table: integers as they are, tiny values with an exponent, the rest
/// with three significant digits.
fn number(x: f64) -> String {
    if x == 0.0 {
        "0".to_owned()
    } else if x.fract() == 0.0 && x.abs() < 1e15 {
        format!("{x:.0}")
    } else if x.abs() < 1e-3 {
        format!("{x:.2e}")
    } else {
        sig3(x)
    }
}

/// `data:` URI of a GLB.
fn glb_uri(glb: &[u8]) -> String {
    format!("data:model/gltf-binary;base64,{}", BASE64.encode(glb))
}

/// The CSS gradient of a colour map.
fn gradient(map: ColourMap) -> String {
    let stops: Vec<String> = (0..=10)
        .map(|i| {
            let [r, g, b] = map
                .sample(i as f32 / 10.0)
                .map(|c| (c * 255.0).round() as u8);
            format!("#{r:02x}{g:02x}{b:02x}")
        })
        .collect();
    format!("linear-gradient(to right,{})", stops.join(","))
}

/// The page's extra CSS (beside the fit-report page's).
const COMPARE_STYLE: &str = ".pair{display:flex;gap:1em}.pair figure{flex:1;max-width:none}.pair model-viewer{height:480px}\
     #view-diff{background-color:#777}";

/// Keeps the views on one camera and swaps their colour maps.
const SCRIPT: &str = r#"
const views = [...document.querySelectorAll('model-viewer')];
const first = document.getElementById('view-a');
function copyCamera(from) {
  if (!from.loaded) return;
  const o = from.getCameraOrbit();
  const t = from.getCameraTarget();
  const f = from.getFieldOfView();
  for (const v of views) {
    if (v === from || !v.loaded) continue;
    v.cameraOrbit = `${o.theta}rad ${o.phi}rad ${o.radius}m`;
    v.cameraTarget = `${t.x}m ${t.y}m ${t.z}m`;
    v.fieldOfView = `${f}deg`;
    v.jumpCameraToGoal();
  }
}
for (const v of views) {
  v.addEventListener('camera-change', (e) => {
    if (e.detail && e.detail.source === 'user-interaction') copyCamera(v);
  });
  v.addEventListener('load', () => {
    if (v === first) copyCamera(first);
    else if (first.loaded) {
      const o = first.getCameraOrbit();
      const t = first.getCameraTarget();
      v.cameraOrbit = `${o.theta}rad ${o.phi}rad ${o.radius}m`;
      v.cameraTarget = `${t.x}m ${t.y}m ${t.z}m`;
      v.fieldOfView = `${first.getFieldOfView()}deg`;
      v.jumpCameraToGoal();
    }
  });
}
function legend(id, m) {
  const el = document.getElementById(id);
  el.hidden = !m || !m.unit;
  if (m && m.unit) {
    el.querySelector('.lo').textContent = m.lo;
    el.querySelector('.hi').textContent = m.hi;
    el.querySelector('.unit').textContent = m.unit;
  }
}
const map = document.getElementById('map');
map.addEventListener('change', () => {
  const m = VIEWS[map.value];
  document.getElementById('view-a').src = m.src[0];
  document.getElementById('view-b').src = m.src[1];
  legend('legend', m);
});
const diff = document.getElementById('diff');
if (diff) {
  diff.addEventListener('change', () => {
    const m = DIFFS[diff.value];
    document.getElementById('view-diff').src = m.src[0];
    legend('diff-legend', m);
  });
  legend('diff-legend', DIFFS[diff.value]);
}
"#;

/// The maps as a script constant (`name` → the views' sources, legend range, unit).
fn maps_json(maps: &[Map]) -> Value {
    Value::Object(
        maps.iter()
            .map(|m| {
                (
                    m.name.to_owned(),
                    serde_json::json!({
                        "src": m.glbs.iter().map(|g| glb_uri(g)).collect::<Vec<_>>(),
                        "lo": sig3(m.range.0),
                        "hi": sig3(m.range.1),
                        "unit": m.unit,
                    }),
                )
            })
            .collect(),
    )
}

/// A `<select>` over `maps` and its legend.
fn switch(id: &str, legend_id: &str, maps: &[Map], colour: ColourMap, diverging: bool) -> String {
    let mut h = format!("<div class=\"controls\"><label>Show <select id=\"{id}\">");
    for m in maps {
        let _ = write!(h, "<option value=\"{}\">{}</option>", m.name, m.label);
    }
    let note = if diverging {
        " (white at 0: red where A is higher, blue where B is)"
    } else {
        ""
    };
    let _ = writeln!(
        h,
        "</select></label><span id=\"{legend_id}\" hidden><span class=\"lo\"></span>\
         <span class=\"bar\" style=\"background:{}\"></span><span class=\"hi\"></span> \
         <span class=\"unit\"></span>{note}</span></div>",
        gradient(colour),
    );
    h
}

/// The comparison page's HTML.
fn compare_html(
    a: &Run,
    b: &Run,
    views: &[Map],
    diffs: &[Map],
    no_difference: Option<&str>,
) -> Result<String> {
    let (na, nb) = (escape(&a.name), escape(&b.name));
    let title = format!("{na} vs {nb}");
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <title>{title}</title>\n<style>{STYLE}{COMPARE_STYLE}</style>\n\
         <script src=\"{VIEWER_FILE}\"></script>\n</head>\n<body data-page=\"compare\">\n\
         <h1>{title}</h1>\n<p class=\"note\">A: {na} ({}); B: {nb} ({}).</p>\n",
        escape(&a.dir.display().to_string()),
        escape(&b.dir.display().to_string()),
    );
    for (run, label) in [(a, "A"), (b, "B")] {
        if run.report.get("rigid_skin").and_then(Value::as_bool) == Some(true) {
            let _ = writeln!(
                h,
                "<p class=\"note\">{label}: the body was rigid (no soft tissue).</p>"
            );
        }
        if run.report.get("garment").is_none_or(Value::is_null) {
            let _ = writeln!(
                h,
                "<p class=\"note\">{label}: a bare figure (no garment, no contact).</p>"
            );
        }
    }
    let plain = views
        .first()
        .ok_or_else(|| anyhow!("no view of the end states"))?;
    h.push_str("<h2>3-D views</h2>\n");
    h.push_str(&switch("map", "legend", views, ColourMap::Viridis, false));
    let _ = write!(
        h,
        "<div class=\"pair\"><figure><model-viewer id=\"view-a\" alt=\"A: {na}, the end state\" \
         camera-controls interaction-prompt=\"none\" shadow-intensity=\"0\" max-camera-orbit=\"auto auto 100m\" loading=\"eager\" src=\"{}\">\
         <div slot=\"progress-bar\"></div></model-viewer><figcaption>A: {na}</figcaption></figure>\
         <figure><model-viewer id=\"view-b\" alt=\"B: {nb}, the end state\" camera-controls \
         interaction-prompt=\"none\" shadow-intensity=\"0\" max-camera-orbit=\"auto auto 100m\" loading=\"eager\" src=\"{}\">\
         <div slot=\"progress-bar\"></div></model-viewer><figcaption>B: {nb}</figcaption></figure>\
         </div>\n<p class=\"note\">The end state of each run, on one camera: drag either view \
         to orbit both, scroll to zoom. Each colour map has one scale for both runs.</p>\n",
        glb_uri(&plain.glbs[0]),
        glb_uri(&plain.glbs[1]),
    );
    h.push_str("<h2>Difference map</h2>\n");
    match (no_difference, diffs.first()) {
        (None, Some(first)) => {
            h.push_str(&switch(
                "diff",
                "diff-legend",
                diffs,
                ColourMap::Diverging,
                true,
            ));
            let _ = write!(
                h,
                "<model-viewer id=\"view-diff\" alt=\"A − B on A's body\" camera-controls \
                 interaction-prompt=\"none\" shadow-intensity=\"0\" max-camera-orbit=\"auto auto 100m\" loading=\"eager\" src=\"{}\">\
                 <div slot=\"progress-bar\"></div></model-viewer>\n<p class=\"note\">A − B per \
                 skin vertex on A's body at the end, the scale symmetric about 0 up to the \
                 99th percentile of |A − B|.</p>\n",
                glb_uri(&first.glbs[0])
            );
        }
        (why, _) => {
            let _ = writeln!(
                h,
                "<p class=\"note\" id=\"no-difference\">{}</p>",
                escape(why.unwrap_or("No difference map."))
            );
        }
    }
    let _ = writeln!(
        h,
        "<script>const VIEWS = {}; const DIFFS = {};</script>\n<script>{SCRIPT}</script>",
        maps_json(views),
        maps_json(diffs)
    );
    h.push_str(
        "<h2>Figures</h2>\n<table id=\"figures\">\n<tr><th>Quantity</th><th>A</th><th>B</th>\
         <th>A − B</th><th>Unit</th></tr>\n",
    );
    for (group, rows) in FIGURES {
        let values: Vec<_> = rows
            .iter()
            .map(|&(what, pointer, factor, unit)| {
                (
                    what,
                    figure(&a.report, pointer, factor),
                    figure(&b.report, pointer, factor),
                    unit,
                )
            })
            .filter(|r| r.1.is_some() || r.2.is_some())
            .collect();
        if values.is_empty() {
            continue;
        }
        let _ = writeln!(h, "<tr><th class=\"group\" colspan=\"5\">{group}</th></tr>");
        let show = |v: Option<f64>| v.map_or_else(|| "–".to_owned(), number);
        for (what, va, vb, unit) in values {
            let d = va.zip(vb).map(|(x, y)| x - y);
            let _ = writeln!(
                h,
                "<tr><td>{what}</td><td class=\"v\">{}</td><td class=\"v\">{}</td>\
                 <td class=\"v\">{}</td><td>{unit}</td></tr>",
                show(va),
                show(vb),
                show(d)
            );
        }
    }
    h.push_str("</table>\n<h2>Per-step series</h2>\n");
    let garment = |r: &Run| r.surfaces.has_garment();
    let mut plots = String::new();
    for (name, title, y_label, field, factor) in SERIES {
        let (pa, pb) = (
            series(&a.report, field, factor),
            series(&b.report, field, factor),
        );
        let contact = matches!(name, "pressure" | "penetration" | "contacts");
        if (pa.is_empty() && pb.is_empty()) || (contact && !garment(a) && !garment(b)) {
            continue;
        }
        let svg = overlay_svg(
            title,
            y_label,
            [
                (&format!("A: {}", a.name), &pa),
                (&format!("B: {}", b.name), &pb),
            ],
        )
        .with_context(|| format!("cannot draw the plot `{name}`"))?;
        let _ = writeln!(plots, "<figure id=\"plot-{name}\">{svg}</figure>");
    }
    if plots.is_empty() {
        h.push_str("<p class=\"note\">Still figures: no per-step series.</p>\n");
    } else {
        let _ = writeln!(h, "<div class=\"grid\" id=\"plots\">\n{plots}</div>");
    }
    h.push_str("</body>\n</html>\n");
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> SurfaceData {
        SurfaceData {
            skin: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            skin_tris: vec![[0, 1, 2]],
            pressure_pa: vec![10.0, 20.0, 30.0],
            normal_disp_m: vec![-1e-3, 0.0, 2e-3],
            garment: vec![[0.0, 0.0, 0.1], [1.0, 0.0, 0.1], [0.0, 1.0, 0.1]],
            garment_tris: vec![[0, 2, 1]],
            garment_strain: vec![0.05],
        }
    }

    #[test]
    fn surfaces_round_trip() {
        let s = sample();
        let bytes = s.encode();
        assert_eq!(bytes.len(), s.encoded_len());
        assert_eq!(SurfaceData::decode(&bytes), Ok(s));
    }

    #[test]
    fn damaged_surfaces_are_refused() {
        let bytes = sample().encode();
        assert_eq!(
            SurfaceData::decode(&bytes[..bytes.len() - 1]),
            Err(SurfacesError::Length {
                expected: bytes.len() as u64,
                found: bytes.len() as u64 - 1
            })
        );
        let mut wrong = bytes.clone();
        wrong[0] = b'X';
        assert_eq!(SurfaceData::decode(&wrong), Err(SurfacesError::Magic));
        let mut s = sample();
        s.skin_tris[0][2] = 3;
        assert!(matches!(
            SurfaceData::decode(&s.encode()),
            Err(SurfacesError::Index {
                mesh: "skin",
                index: 3,
                ..
            })
        ));
        let mut s = sample();
        s.pressure_pa[1] = f32::NAN;
        assert!(matches!(
            SurfaceData::decode(&s.encode()),
            Err(SurfacesError::NonFinite { .. })
        ));
    }

    #[test]
    fn numbers_keep_integers_and_tiny_values_readable() {
        assert_eq!(number(20.0), "20");
        assert_eq!(number(-1.5e-14), "-1.50e-14");
        assert_eq!(number(0.1234), "0.123");
    }

    #[test]
    fn indentation_is_the_inward_displacement() {
        let mm = sample().indentation_mm();
        assert!(
            (mm[0] - 1.0).abs() < 1e-6 && mm[1] == 0.0 && mm[2] == 0.0,
            "{mm:?}"
        );
    }

    #[test]
    fn overlay_has_both_lines_and_a_legend() {
        let svg = overlay_svg(
            "Peak",
            "pressure (kPa)",
            [
                ("A: m", &[(0.0, 1.0), (0.1, 2.0)]),
                ("B: l", &[(0.0, 0.5), (0.1, 1.5)]),
            ],
        )
        .expect("plot");
        assert!(svg.matches("<polyline").count() >= 2, "{svg}");
        assert!(svg.contains("A: m") && svg.contains("B: l"), "{svg}");
    }
}
