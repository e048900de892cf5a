//! `index.html`: the fit-report page a run writes beside its other outputs, for a person to
//! open from disk (no server, no network).
//!
//! The page shows the animation (`animation.glb`) in 3-D with Google's `<model-viewer>`
//! (orbit, play/pause, a time scrubber), the report's headline figures as a table with units,
//! the run's PNG maps, and the per-step series of [`Report::series`] as SVG plots drawn with
//! `plotters` (also written as `plots/<name>.svg`). It works from `file://`: the viewer is
//! the classic-script (UMD) build of model-viewer, copied beside the page as
//! [`VIEWER_FILE`] (vendored under `assets/viewer/`), and the model and pictures are embedded
//! as `data:` URIs, since Chromium refuses ES modules and `fetch` of sibling files there.
//!
//! A switch above the view replaces the animation by the final state with a colour map on
//! the surfaces (contact pressure on the skin in kPa, indentation of the skin in mm, strain
//! of the garment in %), each a still GLB with per-vertex colours (`COLOR_0`) embedded in the
//! page, with a legend in its unit.
//!
//! It is not a viewer of its own: all 3-D drawing is model-viewer's (three.js).

use crate::output_dir::write_atomic;
use crate::report::{Report, StepSample};
use crate::scene::Scene;
use crate::stats::percentile;
use anyhow::{Context, Result, anyhow};
use base64::Engine;
use base64::engine::general_purpose::STANDARD as BASE64;
use cloth_sim::Cloth;
use glam::DVec3;
use plotters::prelude::*;
use snug_output::{ColourMap, GlbAnimation, GlbMesh};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

/// The viewer script's file name beside `index.html`.
pub const VIEWER_FILE: &str = "model-viewer-umd.min.js";

/// The name of the animation in the GLB of `snug_output::GlbAnimation`.
const ANIMATION_NAME: &str = "frames";

/// The vendored model-viewer UMD build (see `assets/viewer/README.md`).
pub(crate) const VIEWER_JS: &[u8] = include_bytes!("../assets/viewer/model-viewer-umd.min.js");

/// The final PNG maps a run may write, with their captions, in page order.
const PICTURES: [(&str, &str); 7] = [
    (
        "garment.png",
        "The garment on the body at the end of the run.",
    ),
    (
        "pressure.png",
        "Contact pressure on the skin, kPa (averaged over the last steps; the colour scale \
         stops at the 99th percentile of the loaded triangles, the title gives the peak).",
    ),
    (
        "displacement.png",
        "Skin displacement from rest along the rest normal, mm (inward negative).",
    ),
    (
        "strain.png",
        "Garment strain, % (each triangle's largest stretch).",
    ),
    (
        "garment_rigid.png",
        "The same garment on the rigid body (no soft tissue).",
    ),
    (
        "garment_sink.png",
        "The garment's depth below the unloaded skin, mm.",
    ),
    (
        "tissue_slice.png",
        "A horizontal cut through the tissue, coloured by layer.",
    ),
];

/// One per-step series of the report, as a plot.
struct Series {
    /// File stem of `plots/<name>.svg` and the element id on the page.
    name: &'static str,
    /// Plot title.
    title: &'static str,
    /// Y axis label, with the unit.
    y_label: &'static str,
    /// The value of one step, in the axis' unit.
    value: fn(&StepSample) -> f64,
    /// Only for runs with a garment (contact series).
    garment_only: bool,
}

const SERIES: [Series; 6] = [
    Series {
        name: "pressure",
        title: "Peak contact pressure",
        y_label: "pressure (kPa)",
        value: |s| s.max_pressure_kpa,
        garment_only: true,
    },
    Series {
        name: "penetration",
        title: "Deepest garment point below the skin",
        y_label: "penetration (mm)",
        value: |s| s.max_penetration_m * 1e3,
        garment_only: true,
    },
    Series {
        name: "contacts",
        title: "Garment-skin contacts",
        y_label: "contacts",
        value: |s| s.contacts as f64,
        garment_only: true,
    },
    Series {
        name: "volume",
        title: "Tissue volume change from the start",
        y_label: "volume change (%)",
        value: |s| s.volume_change_rel * 100.0,
        garment_only: false,
    },
    Series {
        name: "worst_outside",
        title: "Worst tet outside its volume range",
        y_label: "outside range (% of rest volume)",
        value: |s| s.worst_outside_rel * 100.0,
        garment_only: false,
    },
    Series {
        name: "tets_outside",
        title: "Tets outside their volume range",
        y_label: "tets",
        value: |s| s.tets_outside_range as f64,
        garment_only: false,
    },
];

/// The state at the end of a run, on which the page's colour maps are drawn.
#[derive(Clone, Copy)]
pub struct Surfaces<'a> {
    /// The skin surface at the end.
    pub skin: &'a [DVec3],
    /// The skin surface triangles.
    pub skin_tris: &'a [[u32; 3]],
    /// Per skin vertex, its displacement from rest along the rest normal, m (inward negative).
    pub disp: &'a [f64],
    /// The garment at the end and the contact pressure per skin triangle, Pa (none for a
    /// bare figure).
    pub contact: Option<(&'a Cloth, &'a [f64])>,
}

/// One colour map of the 3-D view: a still GLB of the final state with per-vertex colours.
struct SurfaceMap {
    /// Its key on the page.
    name: &'static str,
    /// Its label in the switch.
    label: &'static str,
    /// The legend's range, in `unit`.
    range: (f64, f64),
    /// The legend's unit.
    unit: &'static str,
    /// The GLB.
    glb: Vec<u8>,
}

/// Writes `index.html`, [`VIEWER_FILE`], `plots/*.svg` and the end state for `snug compare`
/// ([`crate::compare::SURFACES_FILE`]) into the output folder `o`, from
/// the files the run already wrote there (`animation.glb`, the PNG maps), its `report` and
/// the final state `surfaces` (the colour maps).
///
/// # Errors
/// A file that cannot be read or written, a plot that cannot be drawn, a map that cannot be
/// encoded.
pub fn write_page(o: &Path, scene: &Scene, report: &Report, surfaces: &Surfaces<'_>) -> Result<()> {
    crate::compare::write_surfaces(o, surfaces)?;
    let viewer = o.join(VIEWER_FILE);
    write_atomic(&viewer, |w| w.write_all(VIEWER_JS))?;
    let glb_path = o.join("animation.glb");
    let glb = if glb_path.exists() {
        Some(
            std::fs::read(&glb_path)
                .with_context(|| format!("cannot read {}", glb_path.display()))?,
        )
    } else {
        None
    };
    let plots = write_plots(o, report)?;
    let maps = if glb.is_some() {
        surface_maps(surfaces)?
    } else {
        Vec::new()
    };
    let html = page_html(
        scene,
        report,
        glb.as_deref(),
        &maps,
        &pictures(o, scene, report)?,
        &plots,
    );
    let index = o.join("index.html");
    write_atomic(&index, |w| w.write_all(html.as_bytes()))
}

/// Linear RGB (glTF `COLOR_0`) of an sRGB colour.
pub(crate) fn linear(c: [f32; 3]) -> [f32; 3] {
    c.map(|x| {
        if x <= 0.04045 {
            x / 12.92
        } else {
            ((x + 0.055) / 1.055).powf(2.4)
        }
    })
}

/// Per vertex of a mesh with `n` vertices, the mean of `per_triangle` over its triangles.
pub(crate) fn vertex_means(n: usize, tris: &[[u32; 3]], per_triangle: &[f64]) -> Vec<f64> {
    let mut sum = vec![0.0; n];
    let mut count = vec![0u32; n];
    for (t, v) in tris.iter().zip(per_triangle) {
        for &i in t {
            if let Some(s) = sum.get_mut(i as usize) {
                *s += v;
                count[i as usize] += 1;
            }
        }
    }
    sum.iter()
        .zip(&count)
        .map(|(s, &c)| if c > 0 { s / f64::from(c) } else { 0.0 })
        .collect()
}

/// Viridis colours (linear RGB) of `values` over `(0, top)`.
fn colours(values: &[f64], top: f64) -> Vec<[f32; 3]> {
    values
        .iter()
        .map(|&v| linear(ColourMap::Viridis.map(v, (0.0, top))))
        .collect()
}

/// A mesh of a still GLB: positions, triangles, per-vertex linear RGB colours (or none for
/// its plain colour).
pub(crate) type StillMesh<'a> = (&'a [DVec3], &'a [[u32; 3]], Option<&'a [[f32; 3]]>);

/// A still GLB of the final state: the skin, and the garment when given.
pub(crate) fn still_glb(skin: StillMesh<'_>, garment: Option<StillMesh<'_>>) -> Result<Vec<u8>> {
    let skin_frames = [skin.0.to_vec()];
    let garment_frames = garment.map(|g| [g.0.to_vec()]);
    let mut glb = GlbAnimation::new(&[0.0]);
    let skin_mesh = GlbMesh {
        name: "skin",
        triangles: skin.1,
        frames: &skin_frames,
        colour: Some(SKIN_COLOUR),
    };
    glb = match skin.2 {
        Some(c) => glb.mesh_with_colours(skin_mesh, c),
        None => glb.mesh(skin_mesh),
    };
    if let (Some(g), Some(frames)) = (garment, &garment_frames) {
        let mesh = GlbMesh {
            name: "garment 0",
            triangles: g.1,
            frames,
            colour: Some(GARMENT_COLOUR),
        };
        glb = match g.2 {
            Some(c) => glb.mesh_with_colours(mesh, c),
            None => glb.mesh(mesh),
        };
    }
    Ok(glb.to_bytes()?)
}

/// The skin's and the garment's linear base colours in the 3-D view (as in `animation.glb`).
const SKIN_COLOUR: [f32; 4] = [0.85, 0.55, 0.42, 1.0];
const GARMENT_COLOUR: [f32; 4] = [0.05, 0.15, 0.6, 1.0];

/// The colour maps of the final state: contact pressure (kPa) and garment strain (%) with a
/// garment, and the skin's indentation (mm). Each colour scale stops at the 99th percentile
/// of the nonzero values, so one hot vertex does not wash the map out.
fn surface_maps(s: &Surfaces<'_>) -> Result<Vec<SurfaceMap>> {
    let top = |v: &[f64], floor: f64| {
        let nonzero: Vec<f64> = v.iter().copied().filter(|&x| x > 0.0).collect();
        percentile(&nonzero, 0.99).max(floor)
    };
    let mut maps = Vec::new();
    if let Some((_, pressure)) = s.contact {
        let kpa: Vec<f64> = pressure.iter().map(|p| p / 1e3).collect();
        let per_vertex = vertex_means(s.skin.len(), s.skin_tris, &kpa);
        let hi = top(&per_vertex, 1e-3);
        maps.push(SurfaceMap {
            name: "pressure",
            label: "Contact pressure (kPa)",
            range: (0.0, hi),
            unit: "kPa",
            glb: still_glb((s.skin, s.skin_tris, Some(&colours(&per_vertex, hi))), None)?,
        });
    }
    let indentation: Vec<f64> = s.disp.iter().map(|d| (-d * 1e3).max(0.0)).collect();
    let hi = top(&indentation, 1e-3);
    maps.push(SurfaceMap {
        name: "indentation",
        label: "Skin indentation (mm)",
        range: (0.0, hi),
        unit: "mm",
        glb: still_glb(
            (s.skin, s.skin_tris, Some(&colours(&indentation, hi))),
            None,
        )?,
    });
    if let Some((cloth, _)) = s.contact {
        let strain: Vec<f64> = cloth
            .triangle_strains()
            .iter()
            .map(|e| 100.0 * e[0].abs().max(e[1].abs()).max(e[2].abs()))
            .collect();
        let per_vertex = vertex_means(cloth.x.len(), &cloth.triangles, &strain);
        let hi = top(&per_vertex, 1e-2);
        maps.push(SurfaceMap {
            name: "strain",
            label: "Garment strain (%)",
            range: (0.0, hi),
            unit: "%",
            glb: still_glb(
                (s.skin, s.skin_tris, None),
                Some((&cloth.x, &cloth.triangles, Some(&colours(&per_vertex, hi)))),
            )?,
        });
    }
    Ok(maps)
}

/// The PNG maps present in `o` (the final ones, then the `pictures_at` snapshots), each
/// as (caption, PNG bytes).
fn pictures(o: &Path, scene: &Scene, report: &Report) -> Result<Vec<(String, Vec<u8>)>> {
    let mut names: Vec<(String, String)> = PICTURES
        .iter()
        .map(|(f, c)| ((*f).to_owned(), (*c).to_owned()))
        .collect();
    for (_, t) in scene.picture_steps(report.steps) {
        for (what, caption) in [
            ("garment", "The garment on the body"),
            ("pressure", "Contact pressure on the skin, kPa"),
            (
                "displacement",
                "Skin displacement along the rest normal, mm",
            ),
        ] {
            names.push((
                format!("{what}_t{t:.2}.png"),
                format!("{caption}, t = {t:.2} s."),
            ));
        }
    }
    let mut out = Vec::new();
    for (file, caption) in names {
        let path = o.join(&file);
        if path.exists() {
            let bytes =
                std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
            out.push((caption, bytes));
        }
    }
    Ok(out)
}

/// Draws the report's per-step series, writes each as `plots/<name>.svg` and returns them as
/// (name, SVG text); none for a still figure (an empty series).
fn write_plots(o: &Path, report: &Report) -> Result<Vec<(&'static str, String)>> {
    if report.series.is_empty() {
        return Ok(Vec::new());
    }
    let dir = o.join("plots");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut plots = Vec::new();
    for s in SERIES
        .iter()
        .filter(|s| report.garment.is_some() || !s.garment_only)
    {
        let points: Vec<(f64, f64)> = report.series.iter().map(|p| (p.t, (s.value)(p))).collect();
        let svg = plot_svg(s.title, s.y_label, &points)
            .with_context(|| format!("cannot draw the plot `{}`", s.name))?;
        let path = dir.join(format!("{}.svg", s.name));
        write_atomic(&path, |w| w.write_all(svg.as_bytes()))?;
        plots.push((s.name, svg));
    }
    Ok(plots)
}

/// One line plot of `points` (t in s, value) as SVG text.
fn plot_svg(title: &str, y_label: &str, points: &[(f64, f64)]) -> Result<String> {
    lines_svg(title, y_label, &[("", points, RGBColor(31, 84, 180))])
}

/// One series of a line plot: its label, its points (t in s, value) and its colour.
pub(crate) type Line<'a> = (&'a str, &'a [(f64, f64)], RGBColor);

/// A line plot of several series as SVG text, with a legend when there is more than one.
pub(crate) fn lines_svg(title: &str, y_label: &str, runs: &[Line<'_>]) -> Result<String> {
    let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in runs.iter().flat_map(|r| r.1) {
        let (x, y) = (finite(x), finite(y));
        (x0, x1) = (x0.min(x), x1.max(x));
        (y0, y1) = (y0.min(y), y1.max(y));
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = if y1 > y0 {
        0.05 * (y1 - y0)
    } else {
        0.5 * y0.abs().max(1e-3)
    };
    let (y0, y1) = (y0 - pad, y1 + pad);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (560, 300)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(y_label)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        for &(label, points, colour) in runs {
            let series = chart
                .draw_series(LineSeries::new(
                    points.iter().map(|&(x, y)| (finite(x), finite(y))),
                    colour.stroke_width(2),
                ))
                .map_err(|e| anyhow!("{e}"))?;
            if runs.len() > 1 {
                series.label(label.to_owned()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            }
        }
        if runs.len() > 1 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
        }
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    Ok(svg)
}

/// `s` with the HTML special characters escaped.
pub(crate) fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// `x` with three significant digits (integers as they are): 0.0123, 4.56, 789, 12345.
pub(crate) fn sig3(x: f64) -> String {
    let a = x.abs();
    if !x.is_finite() {
        format!("{x}")
    } else if a == 0.0 {
        "0".to_owned()
    } else if a >= 100.0 {
        format!("{x:.0}")
    } else {
        let decimals = (2.0 - a.log10().floor()).max(0.0) as usize;
        format!("{x:.decimals$}")
    }
}

/// One row of the figures table: quantity, value, unit.
type Row = (&'static str, String, &'static str);

/// The headline figures as rows, grouped under headings.
fn figures(report: &Report) -> Vec<(&'static str, Vec<Row>)> {
    let r = report;
    let mm = |m: f64| sig3(m * 1e3);
    let pct = |f: f64| sig3(f * 100.0);
    let mut groups = vec![(
        "Run",
        vec![
            ("Coupled steps", r.steps.to_string(), ""),
            ("Time step", sig3(r.dt * 1e3), "ms"),
            ("Simulated time", sig3(r.steps as f64 * r.dt), "s"),
            ("Tissue tetrahedra", r.tets.to_string(), ""),
            ("Skin vertices", r.skin_vertices.to_string(), ""),
            ("Garment vertices", r.cloth_vertices.to_string(), ""),
            ("Wall-clock time of the steps", sig3(r.wall_seconds), "s"),
            ("Steps per second", sig3(r.steps_per_second), "1/s"),
        ],
    )];
    if r.garment.is_some() {
        let c = &r.contact;
        groups.push((
            "Contact",
            vec![
                ("Peak pressure", sig3(c.max_pressure_kpa), "kPa"),
                ("95th-percentile pressure", sig3(c.p95_pressure_kpa), "kPa"),
                (
                    "Mean pressure (loaded triangles)",
                    sig3(c.mean_pressure_kpa),
                    "kPa",
                ),
                (
                    "Contacts at the last step",
                    c.contacts_last_step.to_string(),
                    "",
                ),
                (
                    "Deepest penetration, last step",
                    mm(c.max_penetration_m),
                    "mm",
                ),
                (
                    "Deepest penetration, any step",
                    mm(c.max_penetration_any_step_m),
                    "mm",
                ),
                ("Cloth thickness kept", mm(c.cloth_thickness_m), "mm"),
            ],
        ));
    }
    if let Some(g) = &r.garment {
        let mut rows = vec![
            ("Largest strain", pct(g.max_strain), "%"),
            ("Mean strain (area-weighted)", pct(g.mean_strain), "%"),
            ("Widest seam gap", mm(g.max_seam_gap_m), "mm"),
        ];
        if let Some(s) = g.max_sink_m {
            rows.push(("Deepest sink below the unloaded skin", mm(s), "mm"));
        }
        if let Some(s) = g.mean_sink_m {
            rows.push(("Mean sink below the unloaded skin", mm(s), "mm"));
        }
        if let Some(s) = &g.slip {
            rows.push((
                "Slip over the body since its fit-in, net",
                mm(s.net_m),
                "mm",
            ));
            rows.push((
                "Slip over the body since its fit-in, mean",
                mm(s.mean_m),
                "mm",
            ));
        }
        groups.push(("Garment", rows));
    }
    let s = &r.skin;
    let mut skin = vec![
        ("Largest indentation", mm(s.max_indentation_m), "mm"),
        ("99th-percentile indentation", mm(s.p99_indentation_m), "mm"),
        ("Largest bulge", mm(s.max_bulge_m), "mm"),
    ];
    if let Some(d) = s.probe_mean_displacement_m {
        skin.push((
            "Probe region mean displacement (x, y, z)",
            format!("{}, {}, {}", mm(d[0]), mm(d[1]), mm(d[2])),
            "mm",
        ));
    }
    skin.push(("Tissue volume change", pct(r.volume.total_change_rel), "%"));
    skin.push((
        "Tet volume ratio, min / max",
        format!(
            "{} / {}",
            sig3(r.volume.tet_ratio_min),
            sig3(r.volume.tet_ratio_max)
        ),
        "",
    ));
    groups.push(("Skin and tissue", skin));
    if let Some(b) = &r.rigid_baseline {
        groups.push((
            "The same garment on the rigid body",
            vec![
                ("95th-percentile pressure", sig3(b.p95_pressure_kpa), "kPa"),
                (
                    "Mean pressure (loaded triangles)",
                    sig3(b.mean_pressure_kpa),
                    "kPa",
                ),
                (
                    "Contacts at the last step",
                    b.contacts_last_step.to_string(),
                    "",
                ),
                ("Largest strain", pct(b.max_strain), "%"),
                ("Mean strain (area-weighted)", pct(b.mean_strain), "%"),
                (
                    "Deepest sink below the unloaded skin",
                    mm(b.max_sink_m),
                    "mm",
                ),
            ],
        ));
    }
    groups
}

pub(crate) const STYLE: &str = "body{font-family:system-ui,sans-serif;margin:0 auto;max-width:1200px;\
padding:1em;color:#222}h1{margin:.2em 0}.note{color:#666}\
model-viewer{width:100%;height:600px;background-color:#f2f2f2;display:block}\
.controls{display:flex;gap:1em;align-items:center;margin:.5em 0 1.5em}\
.controls input{flex:1}.bar{display:inline-block;width:240px;height:14px;\
margin:0 .5em;vertical-align:middle;border:1px solid #999}table{border-collapse:collapse;margin-bottom:1.5em}\
td,th{padding:.25em .8em;border-bottom:1px solid #ddd;text-align:left}\
td.v{text-align:right;font-variant-numeric:tabular-nums}th.group{background:#eee}\
.grid{display:flex;flex-wrap:wrap;gap:1em}figure{margin:0;max-width:560px}\
figure img{max-width:100%;border:1px solid #ddd}figcaption{font-size:.9em;color:#444}";

/// Wires the play/pause button and the scrubber to model-viewer's `play()`, `pause()` and
/// `currentTime`.
const SCRIPT: &str = r#"
const mv = document.getElementById('view');
const play = document.getElementById('play');
const scrub = document.getElementById('scrub');
const time = document.getElementById('time');
function show() {
  time.textContent = mv.duration > 0
    ? mv.currentTime.toFixed(2) + ' / ' + mv.duration.toFixed(2) + ' s'
    : 'the end state';
  scrub.value = mv.currentTime;
  play.textContent = mv.paused ? 'Play' : 'Pause';
}
mv.addEventListener('load', () => {
  const animated = mv.duration > 0;
  if (animated) scrub.max = mv.duration;
  scrub.disabled = !animated;
  play.disabled = !animated;
  show();
});
const map = document.getElementById('map');
if (map) {
  const sources = { animation: mv.getAttribute('src') };
  for (const [key, m] of Object.entries(MAPS)) sources[key] = m.src;
  map.addEventListener('change', () => {
    const m = MAPS[map.value];
    mv.pause();
    mv.src = sources[map.value];
    document.getElementById('legend').hidden = !m;
    if (m) {
      document.getElementById('legend-lo').textContent = m.lo;
      document.getElementById('legend-hi').textContent = m.hi;
      document.getElementById('legend-unit').textContent = m.unit;
    }
  });
}
play.addEventListener('click', () => { if (mv.paused) mv.play(); else mv.pause(); show(); });
scrub.addEventListener('input', () => { mv.pause(); mv.currentTime = Number(scrub.value); show(); });
(function tick() { if (mv.loaded && !mv.paused) show(); requestAnimationFrame(tick); })();
"#;

/// The switch between the animation and the colour maps, its legend, and the maps' GLBs as
/// a script constant `MAPS`.
fn map_switch(maps: &[SurfaceMap]) -> String {
    let stops: Vec<String> = (0..=10)
        .map(|i| {
            let [r, g, b] = ColourMap::Viridis
                .sample(i as f32 / 10.0)
                .map(|c| (c * 255.0).round() as u8);
            format!("#{r:02x}{g:02x}{b:02x}")
        })
        .collect();
    let mut h = String::from(
        "<div class=\"controls\"><label>Show <select id=\"map\">\
         <option value=\"animation\">the animation</option>",
    );
    for m in maps {
        let _ = write!(
            h,
            "<option value=\"{}\">the end state: {}</option>",
            m.name, m.label
        );
    }
    let _ = writeln!(
        h,
        "</select></label><span id=\"legend\" hidden><span id=\"legend-lo\"></span>\
         <span class=\"bar\" style=\"background:linear-gradient(to right,{})\"></span>\
         <span id=\"legend-hi\"></span> <span id=\"legend-unit\"></span></span></div>",
        stops.join(",")
    );
    let table: serde_json::Map<String, serde_json::Value> = maps
        .iter()
        .map(|m| {
            (
                m.name.to_owned(),
                serde_json::json!({
                    "src": format!("data:model/gltf-binary;base64,{}", BASE64.encode(&m.glb)),
                    "lo": sig3(m.range.0),
                    "hi": sig3(m.range.1),
                    "unit": m.unit,
                }),
            )
        })
        .collect();
    let _ = writeln!(
        h,
        "<script>const MAPS = {};</script>",
        serde_json::Value::Object(table)
    );
    h
}

/// The page's HTML.
fn page_html(
    scene: &Scene,
    report: &Report,
    glb: Option<&[u8]>,
    maps: &[SurfaceMap],
    pictures: &[(String, Vec<u8>)],
    plots: &[(&str, String)],
) -> String {
    let name = escape(&scene.name);
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <title>{name}</title>\n<style>{STYLE}</style>\n\
         <script src=\"{VIEWER_FILE}\"></script>\n</head>\n<body>\n<h1>{name}</h1>\n"
    );
    let mut notes = Vec::new();
    if report.rigid_skin {
        notes.push("The body was rigid (no soft tissue).");
    }
    if report.interrupted {
        notes.push("The run was stopped early: the figures hold the state at the last step.");
    }
    if report.garment.is_none() {
        notes.push("A bare figure: no garment, no contact.");
    }
    for n in notes {
        let _ = writeln!(h, "<p class=\"note\">{n}</p>");
    }
    h.push_str("<h2>3-D view</h2>\n");
    if let Some(glb) = glb {
        if !maps.is_empty() {
            h.push_str(&map_switch(maps));
        }
        let _ = write!(
            h,
            "<model-viewer id=\"view\" alt=\"{name}: the figure and garment\" camera-controls \
             animation-name=\"{ANIMATION_NAME}\" interaction-prompt=\"none\" shadow-intensity=\"0\" \
             src=\"data:model/gltf-binary;base64,{}\">\
             <div slot=\"progress-bar\"></div></model-viewer>\n\
             <div class=\"controls\"><button id=\"play\" disabled>Play</button>\
             <input id=\"scrub\" type=\"range\" min=\"0\" max=\"1\" step=\"0.001\" value=\"0\" \
             disabled aria-label=\"time\"><span id=\"time\"></span></div>\n\
             <p class=\"note\">Drag to orbit, scroll to zoom.</p>\n<script>{SCRIPT}</script>\n",
            BASE64.encode(glb)
        );
    } else {
        h.push_str("<p class=\"note\">This run wrote no animation.</p>\n");
    }
    h.push_str("<h2>Figures</h2>\n<table id=\"figures\">\n");
    for (group, rows) in figures(report) {
        let _ = writeln!(h, "<tr><th class=\"group\" colspan=\"3\">{group}</th></tr>");
        for (what, value, unit) in rows {
            let _ = writeln!(
                h,
                "<tr><td>{what}</td><td class=\"v\">{value}</td><td>{unit}</td></tr>"
            );
        }
    }
    h.push_str("</table>\n");
    if !pictures.is_empty() {
        h.push_str("<h2>Maps</h2>\n<div class=\"grid\" id=\"maps\">\n");
        for (caption, png) in pictures {
            let caption = escape(caption);
            let _ = writeln!(
                h,
                "<figure><img alt=\"{caption}\" src=\"data:image/png;base64,{}\">\
                 <figcaption>{caption}</figcaption></figure>",
                BASE64.encode(png)
            );
        }
        h.push_str("</div>\n");
    }
    h.push_str("<h2>Per-step series</h2>\n");
    if plots.is_empty() {
        h.push_str("<p class=\"note\">A still figure: no per-step series.</p>\n");
    } else {
        h.push_str("<div class=\"grid\" id=\"plots\">\n");
        for (name, svg) in plots {
            let _ = writeln!(
                h,
                "<figure id=\"plot-{name}\">{svg}<figcaption>plots/{name}.svg</figcaption></figure>"
            );
        }
        h.push_str("</div>\n");
    }
    h.push_str("</body>\n</html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sig3_keeps_three_significant_digits() {
        assert_eq!(sig3(0.012345), "0.0123");
        assert_eq!(sig3(4.5678), "4.57");
        assert_eq!(sig3(78.91), "78.9");
        assert_eq!(sig3(789.1), "789");
        assert_eq!(sig3(0.0), "0");
    }

    #[test]
    fn escape_quotes_markup() {
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }

    #[test]
    fn plot_is_svg_with_its_labels() {
        let svg = plot_svg(
            "Peak",
            "pressure (kPa)",
            &[(0.0, 1.0), (0.1, 3.0), (0.2, 2.0)],
        )
        .expect("plot");
        assert!(svg.starts_with("<svg"), "{svg}");
        assert!(
            svg.contains("pressure (kPa)") && svg.contains("<polyline"),
            "{svg}"
        );
    }
}
