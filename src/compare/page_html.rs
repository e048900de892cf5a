//! The comparison page's HTML: the figures table with its difference column, the overlaid
//! series plots, the views with their colour-map switches and the script that keeps one camera.

use super::{Map, Run};
use crate::page::{STYLE, VIEWER_FILE, escape, sig3};
use anyhow::{Context, Result, anyhow};
use base64::Engine;
use base64::engine::general_purpose::STANDARD as BASE64;
use plotters::prelude::*;
use serde_json::Value;
use snug_output::ColourMap;
use std::fmt::Write as _;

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
pub(super) fn compare_html(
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

    #[test]
    fn numbers_keep_integers_and_tiny_values_readable() {
        assert_eq!(number(20.0), "20");
        assert_eq!(number(-1.5e-14), "-1.50e-14");
        assert_eq!(number(0.1234), "0.123");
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
