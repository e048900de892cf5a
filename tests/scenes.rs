//! The shipped scenes: every one validates, and the paper's figures hold on them (Fig. 7:
//! size M squeezes the waist more than size L; Fig. 5/6: the garment with and without soft
//! tissue). The runs call the library and check its typed [`Report`].

use snug::{Report, RunOptions, Scene};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

fn snug() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_snug"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// A run of a shipped scene: its report and the (non-empty) files it wrote.
struct Run {
    report: Report,
    files: Vec<String>,
}

/// Runs `scene` (relative to the package root) into a temporary directory, with the scene's
/// steps unless `steps` is given, on the rigid body if `no_skin`.
fn run(scene: &str, steps: Option<usize>, no_skin: bool) -> Run {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(scene);
    let out = std::env::temp_dir().join(format!(
        "snug-scenes-{}-{}-{}",
        std::process::id(),
        path.file_stem().and_then(|s| s.to_str()).unwrap_or("x"),
        usize::from(no_skin)
    ));
    let _ = std::fs::remove_dir_all(&out);
    let s = Scene::load(&path).unwrap_or_else(|e| panic!("{scene}: {e:#}"));
    let opts = RunOptions {
        steps,
        no_skin,
        quiet: true,
        no_pictures: false,
    };
    let report = snug::run(&s, Some(&out), &opts, Arc::new(AtomicBool::new(false)))
        .unwrap_or_else(|e| panic!("{scene}: {e:#}"));
    // Which pictures were written, for the tests that care.
    let files = std::fs::read_dir(&out)
        .expect("out dir")
        .filter_map(|e| e.ok())
        .filter(|e| e.metadata().map(|m| m.len() > 0).unwrap_or(false))
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    let _ = std::fs::remove_dir_all(&out);
    Run { report, files }
}

/// The report as JSON, for failure messages.
fn json(r: &Report) -> String {
    serde_json::to_string_pretty(r).unwrap_or_default()
}

/// What every shipped scene keeps: no cloth point deeper than 0.1 × the cloth thickness
/// after any coupled step, and the tissue volume within 1 %.
fn assert_sound(r: &Report) {
    let t = r.contact.cloth_thickness_m;
    assert!(
        r.contact.max_penetration_any_step_m <= 0.1 * t,
        "{}",
        json(r)
    );
    assert!(r.volume.total_change_rel.abs() < 0.01, "{}", json(r));
}

/// The tissue is in the paper's range of simulated tets (11,000–41,000).
fn assert_paper_tets(r: &Report) {
    let tets = r.tets;
    assert!(
        (11_000..=41_000).contains(&tets),
        "paper range 11k-41k: {tets}"
    );
}

/// A `compare_rigid` run wrote the pictures of both runs, the sink map and the maps.
fn assert_rigid_comparison_pictures(files: &[String]) {
    for want in [
        "garment.png",
        "garment_rigid.png",
        "garment_sink.png",
        "displacement.png",
        "pressure.png",
        "strain.png",
    ] {
        assert!(files.iter().any(|f| f == want), "{want} missing: {files:?}");
    }
}

/// The rigid-body baseline of a `compare_rigid` run.
fn rigid(r: &Report) -> &snug::report::RigidBaseline {
    r.rigid_baseline
        .as_ref()
        .unwrap_or_else(|| panic!("no rigid_baseline: {}", json(r)))
}

/// The garment's depth below the unloaded skin (`compare_rigid` runs).
fn sink(r: &Report) -> f64 {
    r.garment
        .as_ref()
        .expect("garment")
        .max_sink_m
        .expect("garment.max_sink_m")
}

/// The mean skin displacement in the scene's probe region.
fn probe(r: &Report) -> [f64; 3] {
    r.skin.probe_mean_displacement_m.expect("probe")
}

/// How the garment was started on the body.
fn shell_fit(r: &Report) -> snug::shell::ShellFit {
    r.garment
        .as_ref()
        .expect("garment")
        .shell_fit
        .expect("garment.shell_fit")
}

#[test]
fn every_shipped_scene_validates() {
    let mut n = 0;
    for e in
        std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes")).expect("scenes")
    {
        let p: PathBuf = e.expect("entry").path();
        if p.extension().and_then(|s| s.to_str()) != Some("ron") {
            continue;
        }
        let o = snug().arg("check").arg(&p).output().expect("run");
        assert!(
            o.status.success(),
            "{}: {}",
            p.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        n += 1;
    }
    assert!(n >= 4, "expected the shipped scenes, found {n}");
}

/// Fig. 7: the same skirt pattern in M and L. M indents the waist more, presses harder and is
/// strained more; neither sinks into the skin. Pressure and strain are compared by robust
/// figures (95th percentile of the loaded triangles' pressure, area-weighted mean stretch):
/// the single-triangle maxima of both sizes sit where the round pattern meets the sides of
/// the elliptic hips (max stretch 4.8 % in both), not at the waist the sizes differ in.
#[test]
fn skirt_m_squeezes_more_than_l() {
    // the scenes' own 120 steps (2 s): the skirts have settled after their 0.4 s fit-in
    let m = run("scenes/skirt-m.ron", None, false).report;
    let l = run("scenes/skirt-l.ron", None, false).report;
    for r in [&m, &l] {
        assert_sound(r);
    }
    // (the shipped scenes: p99 indentation 0.15 vs 0.065 mm, max 0.32 vs 0.18 mm, p95 pressure
    // 0.10 vs 0.047 kPa; L's maximum is one vertex where its hem touches down at the back)
    let both = || format!("{}\n{}", json(&m), json(&l));
    assert!(
        m.skin.p99_indentation_m > 1.5 * l.skin.p99_indentation_m,
        "{}",
        both()
    );
    assert!(m.skin.max_indentation_m > l.skin.max_indentation_m);
    assert!(
        m.contact.p95_pressure_kpa > 1.5 * l.contact.p95_pressure_kpa,
        "{}",
        both()
    );
    assert!(m.contact.mean_pressure_kpa > l.contact.mean_pressure_kpa);
    assert!(
        m.garment.as_ref().expect("garment").mean_strain
            > 1.5 * l.garment.as_ref().expect("garment").mean_strain,
        "{}",
        both()
    );
}

/// Fig. 7 on the MakeHuman figure: MakeHuman's skirt helper in M and L (compare_rigid
/// scenes, so the rigid-body baseline runs too). M presses harder, is stretched more, sinks
/// deeper below the unloaded skin than L; on the rigid body neither sinks; no penetration and
/// the tissue keeps its volume.
#[test]
fn human_skirt_m_squeezes_more_than_l() {
    let m = run("scenes/human-skirt-m.ron", None, false);
    let l = run("scenes/human-skirt-l.ron", None, false);
    for Run { report: r, files } in [&m, &l] {
        assert_sound(r);
        assert!(rigid(r).max_sink_m < 1e-6, "{}", json(r));
        assert!(r.tets >= 11_000, "paper range 11k-41k");
        for want in [
            "garment.png",
            "garment_rigid.png",
            "garment_sink.png",
            "displacement.png",
        ] {
            assert!(files.iter().any(|f| f == want), "{want} missing: {files:?}");
        }
    }
    let (m, l) = (&m.report, &l.report);
    // The shipped scenes: p95 pressure 0.76 vs 0.13 kPa, mean strain 3.2 vs 0.42 %, sink below
    // the unloaded skin 1.34 vs 0.11 mm, indentation 2.56 vs 1.31 mm (p99 0.23 vs 0.033 mm).
    assert!(
        m.contact.p95_pressure_kpa > 2.0 * l.contact.p95_pressure_kpa,
        "{}\n{}",
        json(m),
        json(l)
    );
    assert!(m.contact.mean_pressure_kpa > 2.0 * l.contact.mean_pressure_kpa);
    assert!(
        m.garment.as_ref().expect("garment").mean_strain
            > 2.0 * l.garment.as_ref().expect("garment").mean_strain
    );
    assert!(sink(m) > 2.0 * sink(l));
    assert!(m.skin.max_indentation_m > 1.3 * l.skin.max_indentation_m);
    assert!(m.skin.p99_indentation_m > 2.0 * l.skin.p99_indentation_m);
}

/// Paper Fig. 5a/6a: on the rigid body the same garment cannot move the skin.
#[test]
fn rigid_baseline_does_not_deform() {
    let r = run("scenes/bracelet.ron", Some(40), true).report;
    assert_eq!(r.skin.max_indentation_m, 0.0);
    assert!(r.rigid_skin);
    assert!(r.contact.contacts_last_step > 0);
}

/// The bra cut from the female figure's skin (SkinShell): with soft tissue it lifts the
/// breasts (the mean upward displacement of their skin from rest is positive; 0.036 mm in
/// the full 90 steps, the garment held by static friction), while on the rigid body (compare_rigid) the same bra cannot move them; it
/// presses like a bra (kPa), starts and stays out of the skin, and the tissue keeps its
/// volume.
#[test]
fn human_bra_lifts_the_breasts() {
    let Run { report: r, files } = run("scenes/human-bra.ron", None, false);
    let lift = probe(&r)[1];
    assert!(lift > 2e-5, "lift {lift} m: {}", json(&r));
    assert!(r.skin.probe_vertices > 100);
    assert_eq!(
        rigid(&r).probe_mean_displacement_m,
        Some([0.0; 3]),
        "{}",
        json(&r)
    );
    assert!(rigid(&r).contacts_last_step > 0);
    assert_sound(&r);
    // kPa-level pressing: about 0.46 kPa, and sensitive to solver changes that agree to
    // rounding (the contact trajectory, and so this percentile, moves with them); no pressing
    // at all (a broken exchange) gives 0
    let p95 = r.contact.p95_pressure_kpa;
    assert!(p95 > 0.3 && p95 < 20.0, "{}", json(&r));
    assert_paper_tets(&r);
    assert_rigid_comparison_pictures(&files);
}

/// Fig. 6 on the MakeHuman male figure: the tights helper shell, cut waist to knees and made
/// 12 % smaller intrinsically, put on from the shell as shipped (nothing starts inside the
/// skin), still holds the hips and thighs at the end, compresses the soft tissue (the rigid
/// run's garment does not sink), without penetration and keeping the tissue volume.
#[test]
fn human_tights_compress_the_buttocks() {
    let Run { report: r, files } = run("scenes/human-tights.ron", None, false);
    assert_paper_tets(&r);
    let fit = shell_fit(&r);
    assert!(fit.max_push_m < 0.005, "{fit:?}");
    assert!(r.contact.contacts_last_step > 500, "{}", json(&r));
    assert!(rigid(&r).contacts_last_step > 500, "{}", json(&r));
    assert_sound(&r);
    // The rigid body is not squeezed; the soft one is, and the garment sinks into it.
    assert!(rigid(&r).max_sink_m < 1e-5, "{}", json(&r));
    assert!(r.skin.max_indentation_m > 3e-4, "{}", json(&r));
    assert!(sink(&r) > 10.0 * rigid(&r).max_sink_m);
    // Tight: stretched on average, with pressure on the buttocks.
    assert!(
        r.garment.as_ref().expect("garment").mean_strain > 0.02,
        "{}",
        json(&r)
    );
    assert!(r.contact.p95_pressure_kpa > 0.1, "{}", json(&r));
    assert_rigid_comparison_pictures(&files);
}

/// The paper's bra scene (Table 1, Fig. 5) on the procedural torso: the chest band with cups,
/// started on the body and held by its strap points, stays on the chest (contacts at the end;
/// on this straight tube without them it rides off the lower end), presses the breast bulges
/// in (−z, toward the body) where the rigid run cannot move them, without penetration and
/// keeping the tissue volume.
#[test]
fn bra_stays_on_and_presses_the_breasts() {
    let r = run("scenes/bra.ron", None, false).report;
    let tets = r.tets;
    assert!((11_000..=13_000).contains(&tets), "paper 11,148: {tets}");
    let fit = shell_fit(&r);
    assert!(fit.pushed_along_rays > 100, "{fit:?}");
    assert!(r.contact.contacts_last_step > 500, "{}", json(&r));
    assert_sound(&r);
    // sewn: the cups stay on the band (about 1.2 mm)
    assert!(
        r.garment.as_ref().expect("garment").max_seam_gap_m < 0.004,
        "{}",
        json(&r)
    );
    // about −0.067 mm (inward) and +0.055 mm (up)
    let [_, up, inward] = probe(&r);
    assert!(
        inward < -2e-5,
        "bulges pressed in by {inward} m: {}",
        json(&r)
    );
    assert!(up > 0.0, "and lifted: {}", json(&r));
    assert_eq!(
        rigid(&r).probe_mean_displacement_m,
        Some([0.0; 3]),
        "{}",
        json(&r)
    );
    let p95 = r.contact.p95_pressure_kpa;
    assert!(p95 > 0.1 && p95 < 20.0, "{}", json(&r));
}

/// The paper's trousers scene (Fig. 6) on the MakeHuman female figure: the procedural
/// Trousers pattern, started on the body from the inside out, stays sewn, holds the hips and
/// thighs, squeezes the buttocks (the rigid run's garment does not sink), without
/// penetration and keeping the tissue volume within 1 %.
#[test]
fn trousers_squeeze_the_hips_and_buttocks() {
    let r = run("scenes/trousers.ron", None, false).report;
    assert_paper_tets(&r);
    let fit = shell_fit(&r);
    assert!(fit.pushed_along_rays > 500, "{fit:?}");
    assert!(fit.max_push_m < 0.1, "{fit:?}");
    for (key, n) in [
        ("contact", r.contact.contacts_last_step),
        ("rigid_baseline", rigid(&r).contacts_last_step),
    ] {
        assert!(n > 1000, "{key}: {}", json(&r));
    }
    // the 8-12 % tight jersey squeezes 3.6 mm deep and the volume changes by −0.87 %
    assert_sound(&r);
    // sewn (about 2.2 mm, under 14.5 % mean strain)
    assert!(
        r.garment.as_ref().expect("garment").max_seam_gap_m < 0.004,
        "{}",
        json(&r)
    );
    assert!(rigid(&r).max_sink_m < 1e-5, "{}", json(&r));
    assert!(r.skin.max_indentation_m > 1e-3, "{}", json(&r));
    assert!(sink(&r) > 10.0 * rigid(&r).max_sink_m);
    assert!(
        r.garment.as_ref().expect("garment").mean_strain > 0.05,
        "{}",
        json(&r)
    );
    assert!(r.contact.p95_pressure_kpa > 0.5, "{}", json(&r));
}

/// A run stopped before its first step (the stop flag already set, as a signal right after a
/// frame would leave it) still writes whole outputs: the last state is the frame already
/// written, not written twice (which the animation writer refuses), and the report says the
/// run was interrupted.
#[test]
fn a_run_stopped_right_after_a_frame_writes_its_outputs_once() {
    for scene in ["scenes/bracelet.ron", "scenes/human-run-bare.ron"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(scene);
        let out = std::env::temp_dir().join(format!(
            "snug-scenes-{}-stopped-{}",
            std::process::id(),
            path.file_stem().and_then(|s| s.to_str()).unwrap_or("x"),
        ));
        let _ = std::fs::remove_dir_all(&out);
        let s = Scene::load(&path).unwrap_or_else(|e| panic!("{scene}: {e:#}"));
        let opts = RunOptions {
            steps: Some(5),
            quiet: true,
            ..RunOptions::default()
        };
        let report = snug::run(&s, Some(&out), &opts, Arc::new(AtomicBool::new(true)))
            .unwrap_or_else(|e| panic!("{scene}: {e:#}"));
        assert!(
            report.interrupted && report.steps == 0,
            "{scene}: {}",
            json(&report)
        );
        assert!(out.join("animation.glb").is_file(), "{scene}: no animation");
        let _ = std::fs::remove_dir_all(&out);
    }
}
