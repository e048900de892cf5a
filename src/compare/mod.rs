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

mod page_html;
mod surfaces;

pub use surfaces::{SurfaceData, SurfacesError, write_surfaces};

use crate::output_dir::{safe_name, write_atomic};
use crate::page::{StillMesh, VIEWER_FILE, VIEWER_JS, linear, still_glb};
use crate::stats::percentile;
use anyhow::{Context, Result, bail};
use glam::DVec3;
use page_html::compare_html;
use serde_json::Value;
use snug_output::ColourMap;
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
