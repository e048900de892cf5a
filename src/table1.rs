//! `snug table1`: the paper's Table 1 columns (tets, FPS, phase shares) measured on the
//! machine it runs on, beside the paper's figures.

use crate::scene::Scene;
use crate::simulate::{RunOptions, run};
use anyhow::Result;
use std::fmt::Write as _;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// (scene file, paper row: tets, FPS, %F+I, %GC, %collision)
const ROWS: &[(&str, &str)] = &[
    (
        "scenes/bracelet.ron",
        "bracelet: 15360 tets, 10.9 FPS, 74 / 14 / 12 %",
    ),
    ("scenes/bra.ron", "bra: 11148 tets, 4.8 FPS, 66 / 8 / 26 %"),
    (
        "scenes/skirt-m.ron",
        "skirt (some regions): 15951 tets, 4.1 FPS, 67 / 8 / 25 %",
    ),
    (
        "scenes/skirt-l.ron",
        "skirt (some regions): 15951 tets, 4.1 FPS, 67 / 8 / 25 %",
    ),
    (
        "scenes/skirt-all-regions.ron",
        "skirt (all regions): 40722 tets, 2.2 FPS, 70 / 20 / 10 %",
    ),
    ("scenes/belt.ron", "-"),
    // Paper Fig. 6 (trousers; no Table 1 row), on the MakeHuman female figure.
    ("scenes/trousers.ron", "-"),
    // Virtual humans (MakeHuman female; paper Fig. 2, 5, 7 on a scanned body).
    (
        "scenes/human-bracelet.ron",
        "bracelet: 15360 tets, 10.9 FPS, 74 / 14 / 12 %",
    ),
    (
        "scenes/human-bra.ron",
        "bra: 11148 tets, 4.8 FPS, 66 / 8 / 26 %",
    ),
    (
        "scenes/human-skirt-m.ron",
        "skirt (some regions): 15951 tets, 4.1 FPS, 67 / 8 / 25 %",
    ),
    (
        "scenes/human-skirt-l.ron",
        "skirt (some regions): 15951 tets, 4.1 FPS, 67 / 8 / 25 %",
    ),
    ("scenes/human-belt.ron", "-"),
    // MakeHuman male, tights (paper Fig. 6: trousers; no Table 1 row).
    ("scenes/human-tights.ron", "-"),
    // Moving figures (beyond the paper).
    ("scenes/human-arm-raise-bracelet.ron", "-"),
];

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    format!("{cpu}, {cores} cores")
}

/// What `snug table1` runs: which scenes, how long, how often.
pub struct Table1Options<'a> {
    /// Steps per scene run.
    pub steps: usize,
    /// Runs per scene, in rounds over all the scenes (so that a slow phase of the machine
    /// does not fall on one scene's runs only); the table gives the median FPS and, with
    /// more than one run, the range.
    pub repeat: usize,
    /// Only these scenes (file stems such as `bracelet`); all when empty.
    pub only: &'a [String],
}

/// One scene's runs.
struct Row {
    scene: String,
    tets: usize,
    paper: &'static str,
    fps: Vec<f64>,
    /// Phase seconds summed over the runs: forces + integrator, constraints, collision.
    phases: [f64; 3],
}

/// Runs the scenes and returns the table as Markdown (a machine line, then the table).
///
/// # Errors
/// A scene file missing from `scenes/` under the current directory, a scene that fails to
/// load or run, `repeat` = 0, or an unknown name in `only`.
pub fn table1(o: &Table1Options<'_>, stop: Arc<AtomicBool>) -> Result<String> {
    anyhow::ensure!(o.repeat >= 1, "--repeat must be at least 1");
    let stem = |f: &str| {
        Path::new(f)
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("")
            .to_string()
    };
    for name in o.only {
        if !ROWS.iter().any(|(f, _)| stem(f) == *name) {
            let names: Vec<String> = ROWS.iter().map(|(f, _)| stem(f)).collect();
            anyhow::bail!(
                "--only: no Table 1 scene named `{name}`; the scenes are {}",
                names.join(", ")
            );
        }
    }
    let selected: Vec<(&str, &'static str)> = ROWS
        .iter()
        .filter(|(f, _)| o.only.is_empty() || o.only.contains(&stem(f)))
        .copied()
        .collect();
    // the scene files are named relative to the repository root: a missing one is an error,
    // not a row left out of the table
    let missing: Vec<&str> = selected
        .iter()
        .map(|(f, _)| *f)
        .filter(|f| !Path::new(f).exists())
        .collect();
    anyhow::ensure!(
        missing.is_empty(),
        "table1 reads its scenes from scenes/ under the current directory ({}), and {} of them \
         {} missing: {}; run it from the snug repository root",
        std::env::current_dir()
            .map(|d| d.display().to_string())
            .unwrap_or_else(|_| "unknown".into()),
        missing.len(),
        if missing.len() == 1 { "is" } else { "are" },
        missing.join(", ")
    );
    let mut rows: Vec<Row> = Vec::new();
    for round in 0..o.repeat {
        for (k, (file, paper)) in selected.iter().enumerate() {
            let scene = Scene::load(Path::new(file))?;
            let opts = RunOptions {
                steps: Some(o.steps),
                no_skin: false,
                quiet: true,
                no_pictures: true,
            };
            let r = run(&scene, None, &opts, stop.clone())?;
            let p = &r.phase_seconds;
            if round == 0 {
                rows.push(Row {
                    scene: r.scene.clone(),
                    tets: r.tets,
                    paper,
                    fps: Vec::new(),
                    phases: [0.0; 3],
                });
            }
            let row = &mut rows[k];
            row.fps.push(r.steps_per_second);
            for (acc, v) in row.phases.iter_mut().zip([
                p.forces_integrator,
                p.geometric_constraints,
                p.collision,
            ]) {
                *acc += v;
            }
        }
    }
    let mut md = String::new();
    let runs = if o.repeat > 1 {
        format!(
            " (median and range of {} runs per scene, taken in {} rounds over the scenes)",
            o.repeat, o.repeat
        )
    } else {
        String::new()
    };
    let _ = writeln!(
        md,
        "Machine: {}; {} steps per scene at the scene's dt; FPS = coupled steps per second{runs}.\n",
        machine(),
        o.steps
    );
    let _ = writeln!(
        md,
        "| scene | tets | FPS | forces + integrator | geometric constraints | collision | paper |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for row in &rows {
        let mut fps = row.fps.clone();
        fps.sort_by(f64::total_cmp);
        let n = fps.len();
        let median = if n % 2 == 1 {
            fps[n / 2]
        } else {
            0.5 * (fps[n / 2 - 1] + fps[n / 2])
        };
        let fps_text = if n > 1 {
            format!("{median:.1} ({:.1}–{:.1})", fps[0], fps[n - 1])
        } else {
            format!("{median:.1}")
        };
        let [fi, gc, co] = row.phases;
        let tot = (fi + gc + co).max(1e-12);
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.0} % | {:.0} % | {:.0} % | {} |",
            row.scene,
            row.tets,
            fps_text,
            100.0 * fi / tot,
            100.0 * gc / tot,
            100.0 * co / tot,
            row.paper
        );
    }
    Ok(md)
}
