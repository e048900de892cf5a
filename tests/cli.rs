//! End-to-end tests of the `snug` binary on real scenes.

use std::path::{Path, PathBuf};
use std::process::Command;

fn snug() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_snug"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("snug-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn bracelet_runs_and_writes_outputs() {
    let out = tmp("bracelet");
    let st = snug()
        .args([
            "run",
            "scenes/bracelet.ron",
            "--steps",
            "60",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .status()
        .expect("run snug");
    assert!(st.success());
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("json");
    for k in [
        "scene",
        "steps",
        "dt",
        "tets",
        "skin_vertices",
        "cloth_vertices",
        "wall_seconds",
        "steps_per_second",
        "phase_seconds",
        "volume",
        "contact",
        "garment",
        "skin",
    ] {
        assert!(rep.get(k).is_some(), "report.json lacks {k}");
    }
    assert_eq!(rep["tets"], 15360);
    assert_eq!(rep["steps"], 60);
    // the phases' parts: each positive, and no more than the phase they are part of
    let (phase, detail) = (&rep["phase_seconds"], &rep["phase_detail_seconds"]);
    let secs = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let skin: f64 = ["skin_global_volume", "skin_assembly", "skin_solve"]
        .iter()
        .map(|k| secs(detail, k))
        .sum();
    let collision = secs(detail, "dph_refit") + secs(detail, "exchange");
    for k in [
        "skin_global_volume",
        "skin_assembly",
        "skin_solve",
        "cloth_step",
        "cloth_assembly",
        "cloth_solve",
        "dph_refit",
        "exchange",
    ] {
        assert!(secs(detail, k) > 0.0, "phase_detail_seconds.{k}: {detail}");
    }
    assert!(
        secs(detail, "cloth_assembly") + secs(detail, "cloth_solve") <= secs(detail, "cloth_step"),
        "{detail}"
    );
    assert!(
        skin <= secs(phase, "forces_integrator"),
        "{detail} vs {phase}"
    );
    assert!(
        (collision - secs(phase, "collision")).abs() <= 1e-9 * secs(phase, "collision").max(1.0),
        "{detail} vs {phase}"
    );
    let thickness = rep["contact"]["cloth_thickness_m"]
        .as_f64()
        .expect("thickness");
    let pen = rep["contact"]["max_penetration_any_step_m"]
        .as_f64()
        .expect("penetration");
    assert!(
        pen <= 0.1 * thickness,
        "penetration {pen} > 0.1 × {thickness}"
    );
    assert!(
        rep["contact"]["contacts_last_step"]
            .as_u64()
            .expect("contacts")
            > 0
    );
    let dv = rep["volume"]["total_change_rel"].as_f64().expect("volume");
    assert!(dv.is_finite() && dv.abs() < 0.01, "volume change {dv}");
    assert!(
        rep["skin"]["max_indentation_m"].as_f64().expect("indent") > 0.0,
        "the band must indent the skin"
    );
    // the bracelet's constraint converges every step: at least one sweep, never stalled, every
    // tet inside its range at the end
    let skin = &rep["skin"];
    let sweeps = skin["mean_constraint_sweeps"].as_f64().expect("sweeps");
    assert!((1.0..=16.0).contains(&sweeps), "{skin}");
    assert_eq!(skin["constraint_stalled_steps"], 0, "{skin}");
    assert_eq!(skin["tets_outside_range_last_step"], 0, "{skin}");
    for f in [
        "garment.png",
        "displacement.png",
        "pressure.png",
        "strain.png",
        "tissue.vtu",
        "animation.glb",
    ] {
        assert!(
            out.join(f).metadata().map(|m| m.len() > 0).unwrap_or(false),
            "{f} missing"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn check_names_line_and_column_of_malformed_ron() {
    let d = tmp("bad");
    std::fs::create_dir_all(&d).expect("dir");
    let f = d.join("bad.ron");
    std::fs::write(
        &f,
        "Scene(\n  name: \"x\",\n  body: (shape: Tube((length: 0.3,)),\n  garment: oops,\n)\n",
    )
    .expect("write");
    let o = snug().arg("check").arg(&f).output().expect("run");
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.ron:4:"), "{err}");
    std::fs::write(
        &f,
        std::fs::read_to_string("scenes/bracelet.ron")
            .expect("scene")
            .replace("dt:", "dtt:"),
    )
    .expect("write");
    let o = snug().arg("check").arg(&f).output().expect("run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("dtt"),
        "unknown fields are errors: {err}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn check_rejects_absurd_parameters_and_missing_meshes() {
    let d = tmp("absurd");
    std::fs::create_dir_all(&d).expect("dir");
    let f = d.join("s.ron");
    let base = std::fs::read_to_string("scenes/bracelet.ron").expect("scene");
    std::fs::write(&f, base.replace("friction: 0.4", "friction: -1.0")).expect("write");
    let o = snug().arg("check").arg(&f).output().expect("run");
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("friction"));
    // absurd sizes: a clear error, not an allocation abort
    for (from, to, field) in [
        ("subdivision: 1", "subdivision: 40", "coupling.subdivision"),
        (
            "segments_around: 32",
            "segments_around: 100000000",
            "segments",
        ),
    ] {
        std::fs::write(&f, base.replace(from, to)).expect("write");
        let o = snug().arg("check").arg(&f).output().expect("run");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(field) && !err.contains("panicked"),
            "{err}"
        );
    }
    let mh =
        "shape: MorphTargets(skeleton: \"nope1.obj\", muscle: \"nope2.obj\", skin: \"nope3.obj\"),";
    let start = base.find("shape: Tube(").expect("tube");
    let end = base[start..].find(")),").expect("end") + start + 3;
    std::fs::write(&f, format!("{}{}{}", &base[..start], mh, &base[end..])).expect("write");
    let o = snug().arg("check").arg(&f).output().expect("run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("nope1.obj"), "{err}");
    // the operating system's reason is said once
    let o = snug()
        .arg("check")
        .arg(d.join("absent.ron"))
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("absent.ron") && err.matches("os error").count() == 1,
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// A fitted shell with a clip range that keeps no triangle, or an absurd tightness, is
/// refused by `snug check` with the field named.
#[test]
fn check_rejects_an_empty_clip_and_a_bad_shell_tightness() {
    let d = tmp("shell");
    std::fs::create_dir_all(&d).expect("dir");
    let f = d.join("s.ron");
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    let base = std::fs::read_to_string("scenes/human-tights.ron")
        .expect("scene")
        .replace("../assets", &assets.display().to_string());
    let empty = base.replace("clip_below: Some(-0.42)", "clip_below: Some(0.8)");
    std::fs::write(
        &f,
        empty.replace("clip_above: Some(0.20)", "clip_above: Some(0.9)"),
    )
    .expect("write");
    let o = snug().arg("check").arg(&f).output().expect("run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("clip_above") && err.contains("no triangle"),
        "{err}"
    );
    std::fs::write(&f, base.replace("tightness: 0.12", "tightness: 0.7")).expect("write");
    let o = snug().arg("check").arg(&f).output().expect("run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("tightness"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

/// `start_on_body` on a shape it does not apply to, with an absurd clearance, or on a garment
/// placed away from the body is refused with the field named.
#[test]
fn check_rejects_a_bad_start_on_body() {
    let d = tmp("start");
    std::fs::create_dir_all(&d).expect("dir");
    let f = d.join("s.ron");
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    let tights = std::fs::read_to_string("scenes/human-tights.ron")
        .expect("scene")
        .replace("../assets", &assets.display().to_string())
        .replace(
            "fabric: Preset",
            "start_on_body: Some(0.004),\n        fabric: Preset",
        );
    std::fs::write(&f, tights).expect("write");
    let o = snug().arg("check").arg(&f).output().expect("run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("start_on_body") && err.contains("Trousers"),
        "{err}"
    );
    let bra = std::fs::read_to_string("scenes/bra.ron").expect("scene");
    std::fs::write(
        &f,
        bra.replace("start_on_body: Some(0.004)", "start_on_body: Some(0.5)"),
    )
    .expect("write");
    let o = snug().arg("check").arg(&f).output().expect("run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("start_on_body") && err.contains("clearance"),
        "{err}"
    );
    // A bra centred 8 cm off the torso's axis: a vertex would cross the torso to get out.
    std::fs::write(
        &f,
        bra.replace("centre: (0.0, 0.13, 0.0)", "centre: (0.08, 0.13, 0.0)"),
    )
    .expect("write");
    let o = snug().arg("check").arg(&f).output().expect("run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("start_on_body") && err.contains("garment vertex"),
        "{err}"
    );
    // ... and 40 cm off: nowhere near the body.
    std::fs::write(
        &f,
        bra.replace("centre: (0.0, 0.13, 0.0)", "centre: (0.4, 0.13, 0.0)"),
    )
    .expect("write");
    let o = snug().arg("check").arg(&f).output().expect("run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("not on the body"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// `snug table1 --only A,B --repeat 2`: two rows, each FPS cell the median with the range
/// of two runs around it; an unknown scene name is an error that lists the scenes, and so is
/// running it where `scenes/` is not.
#[test]
fn table1_repeats_and_filters_scenes() {
    let md = tmp("table1").with_extension("md");
    let st = snug()
        .args([
            "table1",
            "--steps",
            "2",
            "--repeat",
            "2",
            "--only",
            "belt,bracelet",
            "--markdown",
        ])
        .arg(&md)
        .output()
        .expect("run snug");
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let text = std::fs::read_to_string(&md).expect("markdown");
    assert!(text.contains("2 runs per scene"), "{text}");
    let rows: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| scene"))
        .collect();
    assert_eq!(rows.len(), 2, "{text}");
    // in ROWS order, whatever the order given
    assert!(rows[0].starts_with("| bracelet |") && rows[1].starts_with("| belt |"));
    for row in rows {
        let fps = row.split('|').nth(3).expect("FPS cell").trim();
        let nums: Vec<f64> = fps
            .split(['(', ')', '–', ' '])
            .filter(|s| !s.is_empty())
            .map(|s| s.parse().expect("number"))
            .collect();
        assert_eq!(nums.len(), 3, "{fps}");
        assert!(
            nums[1] <= nums[0] && nums[0] <= nums[2] && nums[1] > 0.0,
            "{fps}"
        );
    }
    let bad = snug()
        .args(["table1", "--only", "bracelett"])
        .output()
        .expect("run snug");
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("bracelett") && err.contains("skirt-all-regions"),
        "{err}"
    );
    // run away from the repository root, the scenes are missing: an error naming them, not
    // an empty table
    let elsewhere = tmp("table1-elsewhere");
    std::fs::create_dir_all(&elsewhere).expect("dir");
    let away = snug()
        .current_dir(&elsewhere)
        .args(["table1", "--only", "bracelet", "--steps", "1"])
        .output()
        .expect("run snug");
    assert!(!away.status.success());
    let err = String::from_utf8_lossy(&away.stderr);
    assert!(
        err.contains("scenes/bracelet.ron") && err.contains("repository root"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&elsewhere);
    let _ = std::fs::remove_file(&md);
}

/// The bracelet on a third of the arm (3,840 tets), named `name`: a run of a few steps takes
/// a fraction of a second.
fn small_scene(name: &str, steps: usize) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/bracelet.ron"))
        .expect("scene")
        .replace("name: \"bracelet\"", &format!("name: {name:?}"))
        .replace("length: 0.30", "length: 0.10")
        .replace("segments_along: 40", "segments_along: 10")
        .replace("steps: 180", &format!("steps: {steps}"))
        .replace("output_every: 15", "output_every: 2")
}

/// The files in `dir` and below, relative to it.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() && !p.is_symlink() {
                todo.push(p);
            } else if let Ok(rel) = p.strip_prefix(dir) {
                out.push(rel.to_path_buf());
            }
        }
    }
    out.sort();
    out
}

/// A scene `name` with `..`, a `/`, an absolute path, control characters or nothing writes
/// into one plain folder under `out/`, and nothing else.
#[test]
fn hostile_scene_names_stay_inside_out() {
    let d = tmp("names");
    let cwd = d.join("a/b");
    std::fs::create_dir_all(&cwd).expect("dir");
    let victim = d.join("victim");
    let names = [
        "../../escaped".to_string(),
        victim.display().to_string(),
        String::new(),
        "..".into(),
        ".".into(),
        "x\u{1}y\u{0}z".into(),
    ];
    for name in &names {
        let scene = d.join("s.ron");
        std::fs::write(&scene, small_scene(name, 2)).expect("write");
        let o = snug()
            .current_dir(&cwd)
            .args(["run", "--quiet"])
            .arg(&scene)
            .output()
            .expect("run snug");
        assert!(
            o.status.success(),
            "{name:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    // everything under a/b/out/<one folder per name>, nothing beside it
    let outside: Vec<PathBuf> = files_under(&d)
        .into_iter()
        .filter(|p| !p.starts_with("a/b/out") && p != Path::new("s.ron"))
        .collect();
    assert!(outside.is_empty(), "written outside out/: {outside:?}");
    let folders: Vec<String> = std::fs::read_dir(cwd.join("out"))
        .expect("out/")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(folders.len(), names.len(), "{folders:?}");
    for f in &folders {
        assert!(
            !f.starts_with('.')
                && f.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c)),
            "{f:?}"
        );
        assert!(cwd.join("out").join(f).join("report.json").is_file(), "{f}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Symlinks in the output folder (`report.json` to a file elsewhere, `frames` to a folder
/// elsewhere) are replaced, never written through.
#[cfg(unix)]
#[test]
fn symlinks_in_the_output_folder_are_not_followed() {
    let d = tmp("symlinks");
    let (out, elsewhere) = (d.join("out"), d.join("elsewhere"));
    std::fs::create_dir_all(&out).expect("dir");
    std::fs::create_dir_all(&elsewhere).expect("dir");
    std::fs::write(elsewhere.join("precious.txt"), "keep").expect("write");
    std::os::unix::fs::symlink(elsewhere.join("precious.txt"), out.join("report.json"))
        .expect("link");
    std::os::unix::fs::symlink(elsewhere.join("precious.txt"), out.join("tissue.vtu"))
        .expect("link");
    std::os::unix::fs::symlink(&elsewhere, out.join("frames")).expect("link");
    std::os::unix::fs::symlink(&elsewhere, out.join("plots")).expect("link");
    std::os::unix::fs::symlink(elsewhere.join("precious.txt"), out.join("index.html"))
        .expect("link");
    let scene = d.join("s.ron");
    std::fs::write(&scene, small_scene("links", 2)).expect("write");
    let o = snug()
        .args(["run", "--quiet"])
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run snug");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(elsewhere.join("precious.txt"))
            .ok()
            .as_deref(),
        Some("keep")
    );
    assert_eq!(files_under(&elsewhere), vec![PathBuf::from("precious.txt")]);
    for f in ["report.json", "tissue.vtu", "frames", "plots", "index.html"] {
        assert!(!out.join(f).is_symlink(), "{f} is still a symlink");
    }
    assert!(out.join("frames/skin_00002.obj").is_file());
    assert!(out.join("index.html").is_file() && out.join("plots").is_dir());
    let _ = std::fs::remove_dir_all(&d);
}

/// A run that fails in a folder that held an earlier run does not leave that run's report or
/// pictures: its `report.json` says it failed, and the frames before the failure are kept.
#[test]
fn a_failed_run_does_not_present_the_earlier_report() {
    let d = tmp("stale");
    let out = d.join("out");
    let scene = d.join("s.ron");
    std::fs::create_dir_all(&d).expect("dir");
    std::fs::write(&scene, small_scene("stale", 8)).expect("write");
    let run = || {
        snug()
            .args(["run", "--quiet"])
            .arg(&scene)
            .arg("--out")
            .arg(&out)
            .output()
            .expect("run snug")
    };
    let o = run();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = || -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("json")
    };
    assert_eq!(report()["status"], "complete");
    assert!(out.join("garment.png").is_file() && out.join("frames/skin_00008.obj").is_file());
    // the second run fails at its third frame: a folder stands where it goes
    std::fs::remove_file(out.join("frames/skin_00004.obj")).expect("frame 4");
    std::fs::create_dir_all(out.join("frames/skin_00004.obj")).expect("dir");
    let o = run();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("skin_00004.obj"),
        "{err}"
    );
    let rep = report();
    let status = rep["status"].as_str().unwrap_or("");
    assert!(
        status.starts_with("failed: ") && status.contains("skin_00004.obj"),
        "{rep}"
    );
    assert_eq!(rep["steps"], 0, "{rep}");
    for f in [
        "garment.png",
        "tissue.vtu",
        "animation.glb",
        "frames/skin_00006.obj",
        "frames/skin_00008.obj",
    ] {
        assert!(!out.join(f).exists(), "{f} of the earlier run is left");
    }
    assert!(out.join("frames/skin_00002.obj").is_file());
    let _ = std::fs::remove_dir_all(&d);
}

/// Runs `snug check PATH` with at most 2 GB of address space, so that code reading an endless
/// file whole fails instead of taking the machine's memory.
#[cfg(unix)]
fn check_bounded(path: &Path) -> std::process::Output {
    Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 2000000 && exec \"$0\" check \"$1\"")
        .arg(env!("CARGO_BIN_EXE_snug"))
        .arg(path)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run snug")
}

/// A scene path naming a device or a 5 MB file of junk, and a scene whose mesh is junk or a
/// device, are refused with the file, its kind and the limit named and at most a line of the
/// input quoted.
#[cfg(unix)]
#[test]
fn huge_and_endless_inputs_are_refused() {
    let d = tmp("bounded");
    std::fs::create_dir_all(&d).expect("dir");
    let short = |o: &std::process::Output| {
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(!o.status.success() && !err.contains("panicked"), "{err}");
        assert!(err.len() < 600 && err.lines().count() == 1, "{err}");
        err
    };
    let err = short(&check_bounded(Path::new("/dev/zero")));
    assert!(
        err.contains("/dev/zero") && err.contains("scene file") && err.contains("4 MiB"),
        "{err}"
    );
    let junk = d.join("junk.ron");
    std::fs::write(&junk, format!("Scene(name: \"x\", {}", "a".repeat(5 << 20))).expect("write");
    let err = short(&check_bounded(&junk));
    assert!(err.contains("junk.ron") && err.contains("4 MiB"), "{err}");
    // under the limit, the parser's message quotes at most a short line of the input
    std::fs::write(&junk, format!("Scene(name: \"x\", {}", "a".repeat(3 << 20))).expect("write");
    let err = short(&check_bounded(&junk));
    assert!(err.contains("junk.ron:1:"), "{err}");
    // meshes: a device and a file of junk bytes referenced by the scene
    let base = small_scene("junk mesh", 2);
    let start = base.find("shape: Tube(").expect("tube");
    let end = base[start..].find(")),").expect("end") + start + 3;
    let obj = d.join("junk.obj");
    std::fs::write(
        &obj,
        (0..1u32 << 20)
            .map(|i| (i.wrapping_mul(7919) % 251) as u8)
            .collect::<Vec<u8>>(),
    )
    .expect("write");
    for (mesh, what) in [("/dev/zero", "device"), ("junk.obj", "not UTF-8")] {
        let mh =
            format!("shape: MorphTargets(skeleton: {mesh:?}, muscle: {mesh:?}, skin: {mesh:?}),");
        let scene = d.join("mesh.ron");
        std::fs::write(&scene, format!("{}{}{}", &base[..start], mh, &base[end..])).expect("write");
        let err = short(&check_bounded(&scene));
        assert!(
            err.contains(mesh) && err.contains("OBJ mesh") && err.contains(what),
            "{err}"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// A UTF-8 byte-order mark at the top of a scene is accepted.
#[test]
fn a_scene_with_a_byte_order_mark_is_read() {
    let d = tmp("bom");
    std::fs::create_dir_all(&d).expect("dir");
    let f = d.join("bom.ron");
    std::fs::write(&f, format!("\u{feff}{}", small_scene("bom", 2))).expect("write");
    let o = snug().arg("check").arg(&f).output().expect("run snug");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let _ = std::fs::remove_dir_all(&d);
}

/// SIGTERM during `snug run` stops it at the next step: exit code 130, the frames so far and a
/// report marked interrupted, no temporary file left.
#[cfg(unix)]
#[test]
fn sigterm_stops_a_run_with_its_outputs_written() {
    let d = tmp("sigterm");
    let out = d.join("out");
    let scene = d.join("s.ron");
    std::fs::create_dir_all(&d).expect("dir");
    std::fs::write(&scene, small_scene("long", 1_000_000)).expect("write");
    let mut child = snug()
        .args(["run", "--quiet"])
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run snug");
    // stepping once the frame of step 2 is there
    let started = std::time::Instant::now();
    while !out.join("frames/skin_00002.obj").exists() {
        assert!(
            started.elapsed().as_secs() < 120,
            "the run did not start stepping"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let st = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(st.success());
    let stopped = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        if stopped.elapsed().as_secs() > 120 {
            let _ = child.kill();
            panic!("snug did not stop on SIGTERM");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read as _;
        let _ = e.read_to_string(&mut err);
    }
    assert_eq!(status.code(), Some(130), "{status:?}: {err}");
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("json");
    assert_eq!(rep["status"], "interrupted", "{rep}");
    assert_eq!(rep["interrupted"], true);
    let steps = rep["steps"].as_u64().expect("steps");
    assert!((2..1_000_000).contains(&steps), "{steps}");
    assert!(out.join(format!("frames/skin_{steps:05}.obj")).is_file());
    assert!(out.join("garment.png").is_file() && out.join("animation.glb").is_file());
    let temporary: Vec<PathBuf> = files_under(&out)
        .into_iter()
        .filter(|p| p.to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(temporary.is_empty(), "{temporary:?}");
    let _ = std::fs::remove_dir_all(&d);
}

/// `src` with every face's winding reversed (`f a b c` → `f a c b`).
fn reversed_obj(src: &Path) -> String {
    std::fs::read_to_string(src)
        .expect("obj")
        .lines()
        .map(|l| match l.strip_prefix("f ") {
            Some(f) => {
                let v: Vec<&str> = f.split_whitespace().collect();
                format!("f {} {} {}\n", v[0], v[2], v[1])
            }
            None => format!("{l}\n"),
        })
        .collect()
}

/// A body whose OBJ surfaces are wound inward is refused by `snug check` and `snug run`,
/// naming the file; so is one with a few triangles wound against their neighbours.
#[test]
fn an_inside_out_body_is_refused() {
    let d = tmp("inside-out");
    std::fs::create_dir_all(&d).expect("dir");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let female = root.join("assets/makehuman/female");
    let scene = std::fs::read_to_string(root.join("scenes/human-bracelet.ron")).expect("scene");
    let layers = ["layer1", "layer2", "skin"];
    let with = |reversed: &[&str]| -> PathBuf {
        let mut s = scene.clone();
        for l in layers {
            let from = format!("\"../assets/makehuman/female/{l}.obj\"");
            let to = if reversed.contains(&l) {
                let p = d.join(format!("{l}-reversed.obj"));
                std::fs::write(&p, reversed_obj(&female.join(format!("{l}.obj")))).expect("obj");
                p
            } else {
                female.join(format!("{l}.obj"))
            };
            s = s.replace(&from, &format!("{:?}", to.display().to_string()));
        }
        let p = d.join(format!("scene-{}.ron", reversed.join("-")));
        std::fs::write(&p, s).expect("scene");
        p
    };
    for (reversed, named) in [
        (&layers[..], "layer1-reversed.obj"),
        (&["skin"][..], "skin-reversed.obj"),
    ] {
        let scene = with(reversed);
        let out = d.join("out").display().to_string();
        for args in [
            vec!["check"],
            vec!["run", "--quiet", "--steps", "1", "--out", &out],
        ] {
            let o = snug().args(&args).arg(&scene).output().expect("run snug");
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(
                !o.status.success() && err.contains("inside out") && err.contains(named),
                "{args:?} {reversed:?}: {err}"
            );
        }
    }
    // three faces of the skin wound the wrong way: counted, and the first one named
    let mut text = String::new();
    let mut faces = 0;
    for l in std::fs::read_to_string(female.join("skin.obj"))
        .expect("obj")
        .lines()
    {
        if let Some(f) = l.strip_prefix("f ") {
            faces += 1;
            if [10, 20, 30].contains(&faces) {
                let v: Vec<&str> = f.split_whitespace().collect();
                text += &format!("f {} {} {}\n", v[0], v[2], v[1]);
                continue;
            }
        }
        text += &format!("{l}\n");
    }
    let mixed = d.join("skin-mixed.obj");
    std::fs::write(&mixed, text).expect("obj");
    let s = scene
        .replace(
            "\"../assets/makehuman/female/skin.obj\"",
            &format!("{:?}", mixed.display().to_string()),
        )
        .replace("\"../", &format!("\"{}/", root.display()));
    let p = d.join("scene-mixed.ron");
    std::fs::write(&p, s).expect("scene");
    let o = snug().arg("check").arg(&p).output().expect("run snug");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && err.contains("skin-mixed.obj")
            && err.contains("3 of 26756 triangles are wound against their neighbours")
            && err.contains("triangle 9"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// A garment whose solver is starved (one CG iteration a step) blows up; the run stops at the
/// step where the strain passes its bound, says so, keeps the frames before it and writes a
/// failed report.
#[test]
fn a_blow_up_stops_the_run_with_what_and_when() {
    let d = tmp("blow-up");
    let out = d.join("out");
    std::fs::create_dir_all(&d).expect("dir");
    let scene = d.join("s.ron");
    let text = small_scene("starved", 40).replacen(
        "solver: Cholesky,",
        "solver: Cg((tolerance: 1e-6, max_iterations: 1, absolute_tolerance: 0.0)),",
        1,
    );
    assert!(text.contains("max_iterations: 1"));
    std::fs::write(&scene, text).expect("write");
    let o = snug()
        .args(["run", "--quiet"])
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run snug");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && err.contains("the garment blew up at step 10 (t = 0.167 s)")
            && err.contains("strain")
            && err.contains("at triangle"),
        "{err}"
    );
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("json");
    let status = rep["status"].as_str().unwrap_or("");
    assert!(
        status.starts_with("failed: ") && status.contains("blew up"),
        "{rep}"
    );
    for k in [0, 2, 4, 6, 8] {
        let f = out.join(format!("frames/garment_{k:05}.obj"));
        assert!(f.is_file(), "{} missing", f.display());
    }
    assert!(!out.join("frames/garment_00010.obj").exists());
    let _ = std::fs::remove_dir_all(&d);
}

/// A body refined beyond any machine's memory is refused by `snug check` and `snug run`
/// before it is built, with the estimate; a scene that fits reports its estimate and its
/// measured peak.
#[test]
fn a_scene_that_would_not_fit_in_memory_is_refused() {
    let d = tmp("memory");
    std::fs::create_dir_all(&d).expect("dir");
    // 640 × 640 × 12 = 4.9 million tets before refinement, 315 million after three levels
    let huge = small_scene("huge", 4)
        .replace("segments_around: 32", "segments_around: 640")
        .replace("segments_along: 10", "segments_along: 640")
        .replace(
            "        )),\n        material: (",
            "        )),\n        refine: 3,\n        material: (",
        );
    assert!(
        huge.contains("segments_along: 640") && huge.contains("refine: 3"),
        "{huge}"
    );
    let scene = d.join("huge.ron");
    std::fs::write(&scene, huge).expect("write");
    let out = d.join("out").display().to_string();
    for args in [vec!["check"], vec!["run", "--quiet", "--out", &out]] {
        let o = snug().args(&args).arg(&scene).output().expect("run snug");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("the scene needs an estimated") && err.contains("MB available"),
            "{args:?}: {err}"
        );
    }
    let small = d.join("small.ron");
    std::fs::write(&small, small_scene("small", 2)).expect("write");
    let o = snug().arg("check").arg(&small).output().expect("run snug");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("estimated peak memory: "), "{text}");
    let o = snug()
        .args(["run", "--quiet", "--out", &out])
        .arg(&small)
        .output()
        .expect("run snug");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/report.json")).expect("report"))
            .expect("json");
    let (est, peak) = (
        rep["estimated_memory_mb"].as_f64().unwrap_or(0.0),
        rep["peak_memory_mb"].as_f64().unwrap_or(0.0),
    );
    assert!(est > 40.0 && est < 1000.0, "{rep}");
    if cfg!(target_os = "linux") {
        // measured after the steps, before the outputs the estimate also covers
        assert!(peak > 1.0 && peak < est, "{est} {peak}");
    }
    let _ = std::fs::remove_dir_all(&d);
}
