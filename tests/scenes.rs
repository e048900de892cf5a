//! The shipped scenes: every one validates, and the paper's Fig. 7 comparison holds
//! (size M squeezes the waist more than size L).

use std::path::{Path, PathBuf};
use std::process::Command;

fn snug() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_snug"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn report(scene: &str, steps: Option<usize>, extra: &[&str]) -> serde_json::Value {
    let out = std::env::temp_dir().join(format!(
        "snug-scenes-{}-{}-{}",
        std::process::id(),
        Path::new(scene)
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("x"),
        extra.len()
    ));
    let _ = std::fs::remove_dir_all(&out);
    let mut c = snug();
    c.args(["run", scene, "--quiet"]);
    if let Some(n) = steps {
        c.args(["--steps", &n.to_string()]);
    }
    let o = c
        .arg("--out")
        .arg(&out)
        .args(extra)
        .output()
        .expect("run snug");
    assert!(
        o.status.success(),
        "{scene}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let mut r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("json");
    // Which pictures were written, for the tests that care.
    let files: Vec<serde_json::Value> = std::fs::read_dir(&out)
        .expect("out dir")
        .filter_map(|e| e.ok())
        .filter(|e| e.metadata().map(|m| m.len() > 0).unwrap_or(false))
        .map(|e| e.file_name().to_string_lossy().into_owned().into())
        .collect();
    r["files"] = files.into();
    let _ = std::fs::remove_dir_all(&out);
    r
}

/// What every shipped scene keeps: no cloth point deeper than 0.1 × the cloth thickness
/// after any coupled step, and the tissue volume within 1 %.
fn assert_sound(r: &serde_json::Value) {
    let g = |a: &str, b: &str| r[a][b].as_f64().expect("number");
    let t = g("contact", "cloth_thickness_m");
    assert!(g("contact", "max_penetration_any_step_m") <= 0.1 * t, "{r}");
    assert!(g("volume", "total_change_rel").abs() < 0.01, "{r}");
}

/// The tissue is in the paper's range of simulated tets (11,000–41,000).
fn assert_paper_tets(r: &serde_json::Value) {
    let tets = r["tets"].as_u64().expect("tets");
    assert!(
        (11_000..=41_000).contains(&tets),
        "paper range 11k-41k: {tets}"
    );
}

/// A `compare_rigid` run wrote the pictures of both runs, the sink map and the maps.
fn assert_rigid_comparison_pictures(r: &serde_json::Value) {
    let files = r["files"].as_array().expect("files");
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
    let m = report("scenes/skirt-m.ron", None, &[]);
    let l = report("scenes/skirt-l.ron", None, &[]);
    let f = |r: &serde_json::Value, a: &str, b: &str| r[a][b].as_f64().expect("number");
    for r in [&m, &l] {
        assert_sound(r);
    }
    // (p99 indentation 0.15 vs 0.06 mm, max 0.32 vs 0.23 mm, p95 pressure 0.11 vs 0.05 kPa
    // when written; L's maximum is one vertex where its hem touches down at the back)
    assert!(
        f(&m, "skin", "p99_indentation_m") > 1.5 * f(&l, "skin", "p99_indentation_m"),
        "{m}\n{l}"
    );
    assert!(f(&m, "skin", "max_indentation_m") > f(&l, "skin", "max_indentation_m"));
    assert!(
        f(&m, "contact", "p95_pressure_kpa") > 1.5 * f(&l, "contact", "p95_pressure_kpa"),
        "{m}\n{l}"
    );
    assert!(f(&m, "contact", "mean_pressure_kpa") > f(&l, "contact", "mean_pressure_kpa"));
    assert!(
        f(&m, "garment", "mean_strain") > 1.5 * f(&l, "garment", "mean_strain"),
        "{m}\n{l}"
    );
}

/// Fig. 7 on the MakeHuman figure: MakeHuman's skirt helper in M and L (compare_rigid
/// scenes, so the rigid-body baseline runs too). M presses harder, is stretched more, sinks
/// deeper below the unloaded skin than L; on the rigid body neither sinks; no penetration and
/// the tissue keeps its volume.
#[test]
fn human_skirt_m_squeezes_more_than_l() {
    let m = report("scenes/human-skirt-m.ron", None, &[]);
    let l = report("scenes/human-skirt-l.ron", None, &[]);
    let f = |r: &serde_json::Value, a: &str, b: &str| r[a][b].as_f64().expect("number");
    for r in [&m, &l] {
        assert_sound(r);
        assert!(f(r, "rigid_baseline", "max_sink_m") < 1e-6, "{r}");
        assert!(
            r["tets"].as_u64().expect("tets") >= 11_000,
            "paper range 11k-41k"
        );
        let files = r["files"].as_array().expect("files");
        for want in [
            "garment.png",
            "garment_rigid.png",
            "garment_sink.png",
            "displacement.png",
        ] {
            assert!(files.iter().any(|f| f == want), "{want} missing: {files:?}");
        }
    }
    // When written: p95 pressure 0.77 vs 0.12 kPa, mean strain 3.1 vs 0.41 %, sink below the
    // unloaded skin 1.18 vs 0.30 mm, indentation 2.46 vs 1.30 mm (p99 0.20 vs 0.03 mm).
    assert!(
        f(&m, "contact", "p95_pressure_kpa") > 2.0 * f(&l, "contact", "p95_pressure_kpa"),
        "{m}\n{l}"
    );
    assert!(f(&m, "contact", "mean_pressure_kpa") > 2.0 * f(&l, "contact", "mean_pressure_kpa"));
    assert!(f(&m, "garment", "mean_strain") > 2.0 * f(&l, "garment", "mean_strain"));
    assert!(f(&m, "garment", "max_sink_m") > 2.0 * f(&l, "garment", "max_sink_m"));
    assert!(f(&m, "skin", "max_indentation_m") > 1.3 * f(&l, "skin", "max_indentation_m"));
    assert!(f(&m, "skin", "p99_indentation_m") > 2.0 * f(&l, "skin", "p99_indentation_m"));
}

/// Paper Fig. 5a/6a: on the rigid body the same garment cannot move the skin.
#[test]
fn rigid_baseline_does_not_deform() {
    let r = report("scenes/bracelet.ron", Some(40), &["--no-skin"]);
    assert_eq!(r["skin"]["max_indentation_m"].as_f64(), Some(0.0));
    assert_eq!(r["rigid_skin"].as_bool(), Some(true));
    assert!(
        r["contact"]["contacts_last_step"]
            .as_u64()
            .expect("contacts")
            > 0
    );
}

/// The bra cut from the female figure's skin (SkinShell, issue 6): with soft tissue it lifts
/// the breasts (the mean upward displacement of their skin from rest is positive; 0.11 mm in
/// the full 90 steps), while on the rigid body (compare_rigid) the same bra cannot move them;
/// it presses like a bra (kPa), starts and stays out of the skin, and the tissue keeps its
/// volume.
#[test]
fn human_bra_lifts_the_breasts() {
    let r = report("scenes/human-bra.ron", None, &[]);
    let f = |a: &str, b: &str| r[a][b].as_f64().expect("number");
    let lift = r["skin"]["probe_mean_displacement_m"][1]
        .as_f64()
        .expect("probe");
    // 0.11 mm when written (0.31 mm before the exchange stopped over-correcting shared
    // subdivision points, which also pushed the cups into the tissue)
    assert!(lift > 5e-5, "lift {lift} m: {r}");
    assert!(r["skin"]["probe_vertices"].as_u64().expect("probe") > 100);
    let rigid = &r["rigid_baseline"]["probe_mean_displacement_m"];
    for k in 0..3 {
        assert_eq!(rigid[k].as_f64(), Some(0.0), "{r}");
    }
    assert!(
        r["rigid_baseline"]["contacts_last_step"]
            .as_u64()
            .expect("n")
            > 0
    );
    assert_sound(&r);
    // kPa-level pressing: 0.49-0.55 kPa across solver changes that agree to rounding (the
    // contact trajectory, and so this percentile, is sensitive to them); no pressing at all
    // (a broken exchange) gives 0
    let p95 = f("contact", "p95_pressure_kpa");
    assert!(p95 > 0.3 && p95 < 20.0, "{r}");
    assert_paper_tets(&r);
    assert_rigid_comparison_pictures(&r);
}

/// Fig. 6 on the MakeHuman male figure: the tights helper shell, cut waist to knees and made
/// 12 % smaller intrinsically, put on from the shell as shipped (nothing starts inside the
/// skin), still holds the hips and thighs at the end, compresses the soft tissue (the rigid
/// run's garment does not sink), without penetration and keeping the tissue volume.
#[test]
fn human_tights_compress_the_buttocks() {
    let r = report("scenes/human-tights.ron", None, &[]);
    let f = |a: &str, b: &str| r[a][b].as_f64().expect("number");
    assert_paper_tets(&r);
    let fit = &r["garment"]["shell_fit"];
    assert!(fit["max_push_m"].as_f64().expect("push") < 0.005, "{fit}");
    assert!(
        r["contact"]["contacts_last_step"]
            .as_u64()
            .expect("contacts")
            > 500,
        "{r}"
    );
    assert!(
        r["rigid_baseline"]["contacts_last_step"]
            .as_u64()
            .expect("contacts")
            > 500,
        "{r}"
    );
    assert_sound(&r);
    // The rigid body is not squeezed; the soft one is, and the garment sinks into it.
    assert!(f("rigid_baseline", "max_sink_m") < 1e-5, "{r}");
    assert!(f("skin", "max_indentation_m") > 3e-4, "{r}");
    assert!(f("garment", "max_sink_m") > 10.0 * f("rigid_baseline", "max_sink_m"));
    // Tight: stretched on average, with pressure on the buttocks.
    assert!(f("garment", "mean_strain") > 0.02, "{r}");
    assert!(f("contact", "p95_pressure_kpa") > 0.1, "{r}");
    assert_rigid_comparison_pictures(&r);
}

/// The paper's bra scene (Table 1, Fig. 5) on the procedural torso: the chest band with cups,
/// started on the body and held by its strap points, stays on the chest (contacts at the end;
/// on this straight tube without them it rode off the lower end), presses the breast bulges
/// in (−z, toward the body) where the rigid run cannot move them, without penetration and
/// keeping the tissue volume.
#[test]
fn bra_stays_on_and_presses_the_breasts() {
    let r = report("scenes/bra.ron", None, &[]);
    let f = |a: &str, b: &str| r[a][b].as_f64().expect("number");
    let tets = r["tets"].as_u64().expect("tets");
    assert!((11_000..=13_000).contains(&tets), "paper 11,148: {tets}");
    let fit = &r["garment"]["shell_fit"];
    assert!(
        fit["pushed_along_rays"].as_u64().expect("rays") > 100,
        "{fit}"
    );
    let contacts = r["contact"]["contacts_last_step"].as_u64().expect("n");
    assert!(contacts > 500, "{r}");
    assert_sound(&r);
    // sewn: the cups stay on the band (1.2 mm when written)
    assert!(f("garment", "max_seam_gap_m") < 0.004, "{r}");
    // −0.069 mm (inward) and +0.051 mm (up) when written
    let probe = &r["skin"]["probe_mean_displacement_m"];
    let inward = probe[2].as_f64().expect("probe");
    assert!(inward < -2e-5, "bulges pressed in by {inward} m: {r}");
    assert!(probe[1].as_f64().expect("probe") > 0.0, "and lifted: {r}");
    let rigid = &r["rigid_baseline"]["probe_mean_displacement_m"];
    for k in 0..3 {
        assert_eq!(rigid[k].as_f64(), Some(0.0), "{r}");
    }
    let p95 = f("contact", "p95_pressure_kpa");
    assert!(p95 > 0.1 && p95 < 20.0, "{r}");
}

/// The paper's trousers scene (Fig. 6) on the MakeHuman female figure: the procedural
/// Trousers pattern, started on the body from the inside out, stays sewn, holds the hips and
/// thighs, squeezes the buttocks (the rigid run's garment does not sink), without
/// penetration and keeping the tissue volume within 1 %.
#[test]
fn trousers_squeeze_the_hips_and_buttocks() {
    let r = report("scenes/trousers.ron", None, &[]);
    let f = |a: &str, b: &str| r[a][b].as_f64().expect("number");
    assert_paper_tets(&r);
    let fit = &r["garment"]["shell_fit"];
    assert!(
        fit["pushed_along_rays"].as_u64().expect("rays") > 500,
        "{fit}"
    );
    assert!(fit["max_push_m"].as_f64().expect("push") < 0.1, "{fit}");
    for key in ["contact", "rigid_baseline"] {
        let n = r[key]["contacts_last_step"].as_u64().expect("contacts");
        assert!(n > 1000, "{key}: {r}");
    }
    // volume −0.89 % when written: the 8-12 % tight jersey squeezes 3.5 mm deep
    assert_sound(&r);
    // sewn (2.2 mm when written, under 14 % mean strain)
    assert!(f("garment", "max_seam_gap_m") < 0.004, "{r}");
    assert!(f("rigid_baseline", "max_sink_m") < 1e-5, "{r}");
    assert!(f("skin", "max_indentation_m") > 1e-3, "{r}");
    assert!(f("garment", "max_sink_m") > 10.0 * f("rigid_baseline", "max_sink_m"));
    assert!(f("garment", "mean_strain") > 0.05, "{r}");
    assert!(f("contact", "p95_pressure_kpa") > 0.5, "{r}");
}
