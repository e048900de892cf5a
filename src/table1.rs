//! `snug table1`: the paper's Table 1 columns on this machine.

use crate::run::{RunOptions, run};
use crate::scene::Scene;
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

/// Runs the scenes and prints (and optionally writes) the table.
pub fn table1(markdown: Option<&Path>, steps: usize, stop: Arc<AtomicBool>) -> Result<()> {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "Machine: {}; {} steps per scene at the scene's dt; FPS = coupled steps per second.\n",
        machine(),
        steps
    );
    let _ = writeln!(
        md,
        "| scene | tets | FPS | forces + integrator | geometric constraints | collision | paper |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for (file, paper) in ROWS {
        let path = Path::new(file);
        if !path.exists() {
            continue;
        }
        let scene = Scene::load(path)?;
        let opts = RunOptions {
            steps: Some(steps),
            no_skin: false,
            quiet: true,
            no_pictures: true,
        };
        let r = run(&scene, None, &opts, stop.clone())?;
        let p = &r.phase_seconds;
        let tot = (p.forces_integrator + p.geometric_constraints + p.collision).max(1e-12);
        let _ = writeln!(
            md,
            "| {} | {} | {:.1} | {:.0} % | {:.0} % | {:.0} % | {} |",
            r.scene,
            r.tets,
            r.steps_per_second,
            100.0 * p.forces_integrator / tot,
            100.0 * p.geometric_constraints / tot,
            100.0 * p.collision / tot,
            paper
        );
    }
    say_raw!("{md}");
    if let Some(m) = markdown {
        std::fs::write(m, &md)?;
    }
    Ok(())
}
