//! The fit-report page `snug run` writes (`index.html`) and the comparison page of
//! `snug compare`, opened from disk in a real browser.
//!
//! Needs Debian's `chromium` at `/usr/bin/chromium` and the pinned `playwright-core`
//! (`npm ci --prefix tools/browser-test`); `.ci/run` installs both. Without them the browser
//! test prints why and skips, except under CI (`CI` set), where it fails.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs `snug run SCENE --steps STEPS --out OUT --quiet` and returns the output folder.
fn run_scene(scene: &str, steps: usize, out: &str) -> PathBuf {
    run_scene_with(scene, steps, out, &[])
}

/// [`run_scene`] with extra arguments (e.g. `--no-skin`).
fn run_scene_with(scene: &str, steps: usize, out: &str, extra: &[&str]) -> PathBuf {
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(out);
    let _ = std::fs::remove_dir_all(&out);
    let status = Command::new(env!("CARGO_BIN_EXE_snug"))
        .current_dir(root())
        .args([
            "run",
            scene,
            "--steps",
            &steps.to_string(),
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .args(extra)
        .status()
        .expect("run snug");
    assert!(status.success(), "snug run {scene} failed");
    out
}

/// Whether the browser and the driver are installed; prints why not (and fails under CI).
fn browser_available() -> bool {
    let chromium = Path::new("/usr/bin/chromium");
    let driver = root().join("tools/browser-test/node_modules/playwright-core");
    let mut missing = Vec::new();
    if !chromium.exists() {
        missing.push("chromium (/usr/bin/chromium: `apt-get install chromium`)");
    }
    if !driver.is_dir() {
        missing
            .push("playwright-core (`npm ci --prefix tools/browser-test` from the workspace root)");
    }
    if missing.is_empty() {
        return true;
    }
    let why = format!("the browser test needs {}", missing.join(" and "));
    assert!(std::env::var_os("CI").is_none(), "{why}");
    println!("SKIPPED: {why}");
    false
}

/// Validates a GLB with the pinned Khronos validator (`tools/gltf-validator`), when installed.
fn assert_valid_glb(glb: &Path) {
    let dir = root().join("tools/gltf-validator");
    if !dir.join("node_modules/gltf-validator").is_dir() {
        assert!(
            std::env::var_os("CI").is_none(),
            "the glTF validator is not installed: `npm ci --prefix tools/gltf-validator`"
        );
        println!("SKIPPED: GLB validation (`npm ci --prefix tools/gltf-validator`)");
        return;
    }
    let out = Command::new("node")
        .arg(dir.join("validate.cjs"))
        .arg(glb)
        .output()
        .expect("run node");
    assert!(
        out.status.success(),
        "{} is not valid glTF:\n{}{}",
        glb.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A coupled run's page: the files beside it, its content, and in headless chromium the
/// model loads and is drawn, play and the scrubber move the animation, each colour map loads,
/// changes the picture and shows its legend, the table and the plots are there, and the
/// console stays clean.
#[test]
fn coupled_run_page_works_in_chromium() {
    let out = run_scene("scenes/human-arm-raise-bracelet.ron", 30, "page-coupled");
    let html = std::fs::read_to_string(out.join("index.html")).expect("index.html");
    assert!(html.contains("<title>human-arm-raise-bracelet</title>"));
    assert!(html.contains("Slip over the body since its fit-in, net"));
    assert!(html.contains("src=\"data:model/gltf-binary;base64,"));
    assert!(html.contains("<script src=\"model-viewer-umd.min.js\"></script>"));
    assert!(out.join("model-viewer-umd.min.js").is_file());
    for plot in ["pressure", "penetration", "volume", "worst_outside"] {
        let svg = std::fs::read_to_string(out.join(format!("plots/{plot}.svg")))
            .unwrap_or_else(|e| panic!("plots/{plot}.svg: {e}"));
        assert!(svg.contains("<polyline"), "plots/{plot}.svg has no line");
        assert!(
            html.contains(&format!("id=\"plot-{plot}\"")),
            "{plot} not on the page"
        );
    }
    for unit in ["kPa", "mm", "%"] {
        assert!(
            html.contains(&format!("<td>{unit}</td>")),
            "no figure in {unit}"
        );
    }
    assert!(html.matches("data:image/png;base64,").count() >= 4);
    for map in ["pressure", "indentation", "strain"] {
        assert!(
            html.contains(&format!("<option value=\"{map}\">")),
            "no {map} map"
        );
    }
    assert_valid_glb(&out.join("animation.glb"));

    if !browser_available() {
        return;
    }
    let shot = out.join("page.png");
    let check = Command::new("node")
        .arg(root().join("tools/browser-test/check_page.cjs"))
        .arg(out.join("index.html"))
        .arg("--screenshot")
        .arg(&shot)
        .output()
        .expect("run node");
    let report = String::from_utf8_lossy(&check.stdout);
    assert!(
        check.status.success(),
        "the page failed in chromium:\n{report}{}",
        String::from_utf8_lossy(&check.stderr)
    );
    assert!(report.contains("\"ok\": true"), "{report}");
    assert!(shot.is_file(), "no screenshot at {}", shot.display());
}

/// A bare figure's page: the animation and the tissue series, no contact series or figures.
#[test]
fn bare_run_page_has_no_contact() {
    let out = run_scene("scenes/human-run-bare.ron", 20, "page-bare");
    let html = std::fs::read_to_string(out.join("index.html")).expect("index.html");
    assert!(html.contains("<title>human-run-bare</title>"));
    assert!(html.contains("src=\"data:model/gltf-binary;base64,"));
    assert!(html.contains("A bare figure: no garment, no contact."));
    assert!(out.join("plots/volume.svg").is_file());
    assert!(!out.join("plots/pressure.svg").exists());
    assert!(!html.contains("Peak pressure"));
    assert!(html.contains("<option value=\"indentation\">"));
    assert!(!html.contains("<option value=\"pressure\">"));
}

/// Runs `snug compare A B` (with `--out OUT` when given).
fn compare(a: &Path, b: &Path, out: Option<&Path>) -> std::process::Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_snug"));
    c.current_dir(root()).arg("compare").arg(a).arg(b);
    if let Some(o) = out {
        c.arg("--out").arg(o);
    }
    c.output().expect("run snug compare")
}

/// Runs `check_page.cjs` on `page` and asserts that every check passed.
fn assert_page_ok_in_chromium(page: &Path) {
    let check = Command::new("node")
        .arg(root().join("tools/browser-test/check_page.cjs"))
        .arg(page)
        .output()
        .expect("run node");
    let report = String::from_utf8_lossy(&check.stdout);
    assert!(
        check.status.success(),
        "{} failed in chromium:\n{report}{}",
        page.display(),
        String::from_utf8_lossy(&check.stderr)
    );
    assert!(report.contains("\"ok\": true"), "{report}");
}

/// `snug compare` of a soft and a rigid run of one scene: `surfaces.bin` beside each run, the
/// comparison folder next to the first, its page (both views, the difference map, the table
/// with its difference column, the overlaid plots), valid difference GLBs, and in chromium
/// both views and the difference map load and are drawn, one drag orbits all views, the maps
/// switch on both, and the console stays clean.
#[test]
fn compare_page_works_in_chromium() {
    let a = run_scene_with("scenes/human-arm-raise-bracelet.ron", 20, "cmp-soft", &[]);
    let b = run_scene_with(
        "scenes/human-arm-raise-bracelet.ron",
        20,
        "cmp-rigid",
        &["--no-skin"],
    );
    let report = std::fs::read_to_string(a.join("report.json")).expect("report.json");
    let bytes = std::fs::read(a.join(snug::compare::SURFACES_FILE)).expect("surfaces.bin");
    let s = snug::compare::SurfaceData::decode(&bytes).expect("surfaces.bin decodes");
    assert!(report.contains(&format!("\"skin_vertices\": {},", s.skin.len())));
    assert!(report.contains(&format!("\"cloth_vertices\": {},", s.garment.len())));
    assert!(s.pressure_pa.iter().any(|&p| p > 0.0), "no pressure stored");
    assert!(
        s.normal_disp_m.iter().any(|&d| d < 0.0),
        "no indentation stored"
    );
    assert!(
        s.garment_strain.iter().any(|&e| e > 0.0),
        "no strain stored"
    );

    let out = a
        .parent()
        .expect("parent")
        .join("compare-cmp-soft-cmp-rigid");
    let _ = std::fs::remove_dir_all(&out);
    let done = compare(&a, &b, None);
    assert!(
        done.status.success(),
        "snug compare failed: {}",
        String::from_utf8_lossy(&done.stderr)
    );
    let html = std::fs::read_to_string(out.join("index.html")).expect("index.html");
    assert!(out.join("model-viewer-umd.min.js").is_file());
    assert!(html.contains("<body data-page=\"compare\">"));
    assert!(html.contains("<script src=\"model-viewer-umd.min.js\"></script>"));
    assert!(
        !html.contains("src=\"http"),
        "the page loads from the network"
    );
    for id in [
        "view-a",
        "view-b",
        "view-diff",
        "plot-pressure",
        "plot-volume",
    ] {
        assert!(html.contains(&format!("id=\"{id}\"")), "no #{id}");
    }
    assert!(html.contains("<th>A − B</th>"));
    assert!(html.contains("human-arm-raise-bracelet (cmp-rigid)"));
    assert!(html.contains("B: the body was rigid (no soft tissue)."));
    assert!(!html.contains("different surface meshes"));
    for map in ["pressure", "indentation"] {
        let glb = out.join(format!("difference-{map}.glb"));
        assert!(glb.is_file(), "no {}", glb.display());
        assert_valid_glb(&glb);
    }

    if !browser_available() {
        return;
    }
    assert_page_ok_in_chromium(&out.join("index.html"));
}

/// `snug compare` refuses, naming the folder and why, a folder that is not a snug output, a
/// run that is not complete, a folder without `surfaces.bin` and an `--out` that is one of its
/// inputs; two bodies of different topology are shown side by side without a difference map,
/// and the page says so.
#[test]
fn compare_refuses_what_it_cannot_compare() {
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let a = run_scene("scenes/skirt-m.ron", 10, "cmp-refuse-a");
    let refused = |b: &Path, out: Option<&Path>, why: &str| {
        let done = compare(&a, b, out);
        let err = String::from_utf8_lossy(&done.stderr);
        assert!(
            !done.status.success(),
            "compare with {} passed",
            b.display()
        );
        assert!(err.contains(why), "no `{why}` in: {err}");
        err.into_owned()
    };
    let folder = |name: &str| {
        let d = tmp.join(name);
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("mkdir");
        d
    };

    let empty = folder("cmp-refuse-empty");
    let err = refused(
        &empty,
        None,
        "is not a snug output folder: it has no report.json",
    );
    assert!(err.contains(&empty.display().to_string()), "{err}");

    let stopped = folder("cmp-refuse-interrupted");
    let report = std::fs::read_to_string(a.join("report.json")).expect("report.json");
    assert!(report.contains("\"status\": \"complete\""));
    std::fs::write(
        stopped.join("report.json"),
        report.replace("\"status\": \"complete\"", "\"status\": \"interrupted\""),
    )
    .expect("write");
    std::fs::copy(a.join("surfaces.bin"), stopped.join("surfaces.bin")).expect("copy");
    let err = refused(&stopped, None, "the run is not complete");
    assert!(
        err.contains("interrupted") && err.contains("cmp-refuse-interrupted"),
        "{err}"
    );

    let old = folder("cmp-refuse-no-surfaces");
    std::fs::write(old.join("report.json"), &report).expect("write");
    refused(&old, None, "has no surfaces.bin");

    let damaged = folder("cmp-refuse-damaged");
    std::fs::write(damaged.join("report.json"), &report).expect("write");
    std::fs::write(damaged.join("surfaces.bin"), b"SNUGSRF1 not really").expect("write");
    refused(&damaged, None, "surfaces.bin");

    refused(&a, Some(&a), "would overwrite the page of");

    let bare = run_scene("scenes/human-run-bare.ron", 5, "cmp-refuse-bare");
    let out = tmp.join("cmp-refuse-topology");
    let _ = std::fs::remove_dir_all(&out);
    let done = compare(&a, &bare, Some(&out));
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    assert!(String::from_utf8_lossy(&done.stderr).contains("no difference map"));
    let html = std::fs::read_to_string(out.join("index.html")).expect("index.html");
    assert!(html.contains("id=\"no-difference\""));
    assert!(html.contains("The two bodies have different surface meshes"));
    assert!(!html.contains("id=\"view-diff\""));
    assert!(!out.join("difference-indentation.glb").exists());
    assert!(html.contains("id=\"view-a\"") && html.contains("id=\"view-b\""));
}
