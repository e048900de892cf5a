//! The fit-report page `snug run` writes (`index.html`), opened from disk in a real browser.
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
