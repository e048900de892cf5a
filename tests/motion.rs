//! Moving figures: a skeleton drives the tissue, gravity is on, the garment rides the motion.

use glam::DVec3;
use snug::RunOptions;
use snug::scene::Scene;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn scene(name: &str) -> Scene {
    Scene::load(&root().join("scenes").join(name)).unwrap_or_else(|e| panic!("{name}: {e:#}"))
}

/// A scene from text, as if it were a file in scenes/ (for relative paths).
fn parse(text: &str) -> anyhow::Result<Scene> {
    Scene::parse(text, &root().join("scenes/test.ron"))
}

/// The arm-raise bracelet through the start of the motion and the raise: the penetration
/// bound after every step, tissue volume within 1 %, the body really moved, and the same
/// numbers on a second run (determinism).
#[test]
fn the_arm_raise_bracelet_rides_the_motion() {
    let s = scene("human-arm-raise-bracelet.ron");
    let opts = RunOptions {
        steps: Some(100),
        no_skin: false,
        quiet: true,
        no_pictures: true,
    };
    let r = snug::run(&s, None, &opts, Arc::new(AtomicBool::new(false))).expect("run");
    assert_eq!(r.series.len(), 100);
    let bound = 0.1 * r.contact.cloth_thickness_m;
    for st in &r.series {
        assert!(
            st.max_penetration_m <= bound,
            "step {}: penetration {} m > {bound} m",
            st.step,
            st.max_penetration_m
        );
        assert!(
            st.volume_change_rel.abs() < 0.01,
            "step {}: volume {}",
            st.step,
            st.volume_change_rel
        );
    }
    // in contact from the end of the fit-in (0.5 s) on
    assert!(
        r.series
            .iter()
            .filter(|s| s.t > 0.5)
            .all(|s| s.contacts > 50),
        "the band lost the arm"
    );
    // the forearm rose: the garment's centre is well above where it was fitted
    let centre = r.final_cloth_x.iter().copied().sum::<DVec3>() / r.final_cloth_x.len() as f64;
    assert!(
        centre.y > 0.214 + 0.1,
        "bracelet centre {centre} did not rise with the arm"
    );
    let again = snug::run(&s, None, &opts, Arc::new(AtomicBool::new(false))).expect("run");
    assert_eq!(r.series, again.series, "two runs differ");
    assert_eq!(r.final_cloth_x, again.final_cloth_x, "two runs differ");
}

/// A still figure in gravity keeps its measured shape: the forearm's tissue drifts less than
/// 0.5 mm in 2 s of simulated time, a small fraction of the sag without the gravity support.
#[test]
fn a_still_figure_in_gravity_keeps_its_shape() {
    let mut s = scene("human-arm-raise-bracelet.ron");
    s.motion = None;
    let mut drift = Vec::new();
    for support in [true, false] {
        s.body.material.gravity = true;
        s.body.material.gravity_support = support;
        let mut body = snug::body::build_body(&s).expect("body");
        let rest = body.x.clone();
        for _ in 0..120 {
            body.step(1.0 / 60.0).expect("step");
        }
        drift.push(
            body.x
                .iter()
                .zip(&rest)
                .map(|(a, b)| a.distance(*b))
                .fold(0.0, f64::max),
        );
    }
    assert!(drift[0] < 5e-4, "supported figure drifted {} m", drift[0]);
    assert!(
        drift[0] < 0.1 * drift[1],
        "support {} m vs sag {} m",
        drift[0],
        drift[1]
    );
}

/// An elbow bent to 120°: dual-quaternion skinning inverts fewer tets of the skinned rest
/// shape than linear blend skinning (the measurement behind the default, docs/motions.md).
/// The simulated tissue, driven to 75° and held there, keeps every tet positive (not yet
/// inside its volume range, and beyond about 85° the crease crushes: docs/motions.md,
/// "Limits").
#[test]
fn a_bent_elbow_keeps_its_tissue() {
    let text = |method: &str| {
        format!(
            r#"Scene(
    name: "elbow",
    body: (
        shape: MorphTargets(
            skeleton: "../assets/makehuman/female/layer1.obj",
            muscle: "../assets/makehuman/female/layer2.obj",
            skin: "../assets/makehuman/female/skin.obj",
        ),
        rig: Some("../assets/makehuman/female/rig.json"),
        repair: (min_outer_thickness: 0.004, min_inner_thickness: 0.004, max_depth: 0.04),
        region: Bones(["upperarm_l", "lowerarm_l"]),
    ),
    garment: (shape: FittedBand(width: 0.03, tightness: 0.1), fabric: Preset("power-net"),
              placement: (centre: (0.379, 0.214, 0.100), axis: (0.489, -0.582, 0.654))),
    motion: Some((
        skinning: {method},
        start: 0.0,
        source: Keyframes(Keyframes(duration: 1.0, looped: false, ramp: 0.0, tracks: [
            Track(bone: "lowerarm_l", angles: Hinge, keys: [(0.0, (38.8, 0.0, 0.0)), (1.0, (120.0, 0.0, 0.0))]),
        ])),
    )),
)"#
        )
    };
    let mut inverted = Vec::new();
    for method in ["DualQuaternion", "Linear"] {
        let s = parse(&text(method)).expect("scene");
        let (mut body, fm) =
            snug::body::build_figure(&s).unwrap_or_else(|e| panic!("{method}: {e:#}"));
        let mut fm = fm.expect("motion");
        inverted.push(fm.worst_inverted_rest_tets());
        if method == "DualQuaternion" {
            // 75° of flexion at t = (75 − 38.8) / 81.2 s, then held
            let t75 = (75.0 - 38.8) / 81.2;
            for k in 1..=60 {
                let (x, r) = fm.pose_at((k as f64 / 60.0).min(t75));
                body.set_pose(x, r).expect("pose");
                body.step(1.0 / 60.0)
                    .unwrap_or_else(|e| panic!("step {k}: {e}"));
            }
            let ratios = body.tet_volume_ratios();
            let lo = ratios.iter().copied().fold(f64::INFINITY, f64::min);
            assert!(lo > 0.0, "a tet of the bent elbow inverted: {lo}");
        }
    }
    assert!(
        inverted[0] < inverted[1],
        "DQS inverts {} rest tets, LBS {}",
        inverted[0],
        inverted[1]
    );
}

/// Bad motion input gets errors that name the file and field.
#[test]
fn bad_motions_are_refused_with_clear_errors() {
    let base =
        std::fs::read_to_string(root().join("scenes/human-arm-raise-bracelet.ron")).expect("scene");
    let no_rig = base.replace("rig: Some(\"../assets/makehuman/female/rig.json\"),", "");
    let e = format!("{:#}", parse(&no_rig).expect_err("no rig"));
    assert!(e.contains("body.rig"), "{e}");
    let inline = |tracks: &str| {
        base.replace(
            "source: File(\"motions/arm-raise.ron\")",
            &format!("source: Keyframes(Keyframes(duration: 1.0, tracks: [{tracks}]))"),
        )
    };
    let cases = [
        (
            inline(r#"Track(bone: "elbow_l", keys: [(0.0, (1.0, 0.0, 0.0))])"#),
            "`elbow_l`",
        ),
        (
            inline(
                r#"Track(bone: "lowerarm_l", keys: [(0.5, (1.0, 0.0, 0.0)), (0.2, (2.0, 0.0, 0.0))])"#,
            ),
            "increasing phase",
        ),
        (
            base.replace("motions/arm-raise.ron", "motions/nope.ron"),
            "nope.ron",
        ),
        (
            base.replace(
                "source: File(\"motions/arm-raise.ron\")",
                "source: Bvh(file: \"motions/nope.bvh\", map: (names: {}))",
            ),
            "nope.bvh",
        ),
    ];
    for (text, want) in cases {
        let s = parse(&text).expect("parses; the motion is bound at build");
        let e = format!("{:#}", snug::body::build_figure(&s).expect_err(want));
        assert!(e.contains(want), "wanted `{want}` in: {e}");
    }
}

/// A figure without a garment runs the skin engine alone: the landmarks are followed through
/// whole strides, the tissue keeps its volume, and the outputs are the body's alone.
#[test]
fn a_bare_run_follows_its_landmarks() {
    let s = scene("human-run-bare.ron");
    let out = std::env::temp_dir().join(format!("snug-bare-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    // start + ramp + two strides
    let opts = RunOptions {
        steps: Some(140),
        no_skin: false,
        quiet: true,
        no_pictures: false,
    };
    let r = snug::run(&s, Some(&out), &opts, Arc::new(AtomicBool::new(false))).expect("run");
    assert!(r.garment.is_none() && r.cloth_vertices == 0);
    assert_eq!(r.series.len(), 140);
    for st in &r.series {
        assert!(
            st.volume_change_rel.abs() < 0.01,
            "step {}: {st:?}",
            st.step
        );
        assert_eq!(st.contacts, 0);
    }
    assert_eq!(r.landmarks.len(), 2);
    for l in &r.landmarks {
        assert_eq!(l.series_m.len(), 140, "{}", l.name);
        assert_eq!(l.strides.len(), 2, "{}: {:?}", l.name, l.strides);
        let m = l.mean.expect("a mean over the strides");
        assert!(m.resultant_m > 0.0 && m.resultant_m.is_finite(), "{m:?}");
        assert!(
            m.resultant_m
                >= m.vertical_m
                    .max(m.medio_lateral_m)
                    .max(m.antero_posterior_m)
        );
    }
    // the two nipples mirror each other: the same vertical bounce
    let (a, b) = (
        r.landmarks[0].mean.expect("mean"),
        r.landmarks[1].mean.expect("mean"),
    );
    assert!((a.vertical_m - b.vertical_m).abs() < 0.1 * a.vertical_m.max(1e-4));
    for f in [
        "report.json",
        "animation.glb",
        "displacement.png",
        "tissue.vtu",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    for f in ["garment.png", "pressure.png", "strain.png"] {
        assert!(!out.join(f).exists(), "{f} written for a bare figure");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_bare_scenes_and_landmarks_are_refused() {
    let base = std::fs::read_to_string(root().join("scenes/human-run-bare.ron")).expect("scene");
    let still = base.replace(
        "motion: Some((source: File(\"motions/run.ron\"), start: 0.2)),",
        "",
    );
    assert_ne!(still, base);
    let e = format!("{:#}", parse(&still).expect_err("no garment, no motion"));
    assert!(e.contains("no `garment` and no `motion`"), "{e}");
    let late = base.replace("pictures_at: [1.5, 2.0]", "pictures_at: [1.5, 9.0]");
    assert_ne!(late, base);
    let e = format!("{:#}", parse(&late).expect_err("a picture after the end"));
    assert!(e.contains("pictures_at") && e.contains("9 s"), "{e}");
    let far = base.replace("(0.102, 0.352, 0.160)", "(0.102, 0.352, 0.5)");
    let e = format!(
        "{:#}",
        snug::run(
            &parse(&far).expect("parses"),
            None,
            &RunOptions {
                steps: Some(1),
                quiet: true,
                no_pictures: true,
                ..RunOptions::default()
            },
            Arc::new(AtomicBool::new(false))
        )
        .expect_err("landmark off the skin")
    );
    assert!(e.contains("landmarks[0].near"), "{e}");
    let bone = base.replace(
        "bone: \"spine_03\"),\n        (name: \"nipple_r\"",
        "bone: \"ribcage\"),\n        (name: \"nipple_r\"",
    );
    assert_ne!(bone, base);
    let e = format!(
        "{:#}",
        snug::run(
            &parse(&bone).expect("parses"),
            None,
            &RunOptions {
                steps: Some(1),
                quiet: true,
                no_pictures: true,
                ..RunOptions::default()
            },
            Arc::new(AtomicBool::new(false))
        )
        .expect_err("no such bone")
    );
    assert!(
        e.contains("landmarks[0].bone") && e.contains("ribcage"),
        "{e}"
    );
}

/// A garment vertex pinned on a moving figure is carried by the skin under it: a bracelet
/// vertex held by a `Fixed` handle rises with the raised arm and keeps its place on the
/// forearm, where a pin held in space would stay behind.
#[test]
fn a_pin_rides_the_moving_arm() {
    let base =
        std::fs::read_to_string(root().join("scenes/human-arm-raise-bracelet.ron")).expect("scene");
    let pinned = base.replace(
        "        params: (solver: Cholesky),",
        "        params: (solver: Cholesky),\n        handles: [(select: Vertices([0]), motion: Fixed)],",
    );
    assert_ne!(pinned, base);
    let s = parse(&pinned).expect("scene");
    let (body, figure) = snug::body::build_figure(&s).expect("figure");
    assert!(figure.is_some());
    let (cloth, ..) = snug::garment::build_cloth_fitted(&s, &body).expect("garment");
    let start = cloth.x[0];
    let opts = RunOptions {
        steps: Some(150),
        no_skin: false,
        quiet: true,
        no_pictures: true,
    };
    let r = snug::run(&s, None, &opts, Arc::new(AtomicBool::new(false))).expect("run");
    let end = r.final_cloth_x[0];
    // at t = 2.5 s the forearm is overhead: the pin went up with it
    assert!(end.y > start.y + 0.2, "pin {start} -> {end}");
    // and it stayed on the forearm: within a few centimetres of the band's other vertices
    let centre = r.final_cloth_x.iter().copied().sum::<DVec3>() / r.final_cloth_x.len() as f64;
    assert!(
        end.distance(centre) < 0.06,
        "pin {end} left the band at {centre}"
    );
}
