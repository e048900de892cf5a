//! The shipped MakeHuman rigs load, cover their figures and pose sensibly.

use glam::DVec3;
use snug_rig::{Angles, Keyframes, Pose, Rig, SkinningMethod, Track, skin_points};
use std::path::PathBuf;

fn asset(figure: &str, file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../../assets/makehuman/{figure}/{file}"))
}

/// Vertex positions of an OBJ (the `v` lines), enough for these checks.
fn obj_positions(path: &PathBuf) -> Vec<DVec3> {
    let text = std::fs::read_to_string(path).expect("skin.obj");
    text.lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| {
            let c: Vec<f64> = l
                .split_whitespace()
                .map(|t| t.parse().expect("number"))
                .collect();
            DVec3::new(c[0], c[1], c[2])
        })
        .collect()
}

#[test]
fn both_rigs_load_and_cover_their_skin() {
    for figure in ["female", "male"] {
        let rig = Rig::from_json_file(&asset(figure, "rig.json")).expect("rig");
        assert_eq!(rig.skeleton.len(), 53, "{figure}");
        let skin = obj_positions(&asset(figure, "skin.obj"));
        rig.weights
            .check_vertex_count(skin.len())
            .expect("one weight list per vertex");
        for name in [
            "pelvis",
            "spine_03",
            "upperarm_l",
            "lowerarm_r",
            "thigh_l",
            "calf_r",
        ] {
            assert!(rig.skeleton.bone(name).is_some(), "{figure}: {name}");
        }
        // the elbows are bent in the A-pose (a hinge exists), about 30–50°
        let (_, rest) = rig
            .skeleton
            .hinge(rig.skeleton.bone("lowerarm_l").expect("bone"))
            .expect("hinge");
        assert!(
            (25.0..55.0).contains(&rest.to_degrees()),
            "{figure}: {}",
            rest.to_degrees()
        );
        // the rest pose leaves the skin where it is
        let mut t = Vec::new();
        rig.skeleton.skinning_transforms(&Pose::rest(53), &mut t);
        let mut out = vec![DVec3::ZERO; skin.len()];
        skin_points(
            SkinningMethod::DualQuaternion,
            &rig.weights,
            &t,
            &skin,
            &mut out,
        );
        let worst = skin
            .iter()
            .zip(&out)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f64::max);
        assert!(worst < 1e-12, "{figure}: {worst}");
    }
}

#[test]
fn a_bent_elbow_moves_the_hand_and_not_the_trunk() {
    let rig = Rig::from_json_file(&asset("female", "rig.json")).expect("rig");
    let s = &rig.skeleton;
    let motion = Keyframes {
        duration: 1.0,
        looped: false,
        ramp: 0.0,
        tracks: vec![Track {
            bone: "lowerarm_l".into(),
            angles: Angles::Hinge,
            keys: vec![(0.0, [120.0, 0.0, 0.0])],
        }],
        root: vec![],
    }
    .bind(s)
    .expect("bind");
    let pose = motion.sample(0.0);
    let mut t = Vec::new();
    s.skinning_transforms(&pose, &mut t);
    let (upper, lower) = (
        s.bone("upperarm_l").expect("u"),
        s.bone("lowerarm_l").expect("l"),
    );
    let u = s.direction(upper);
    let wrist = t[lower].apply(s.tails()[lower]);
    let l = (wrist - s.heads()[lower]).normalize();
    let flexion = u.angle_between(l).to_degrees();
    assert!((flexion - 120.0).abs() < 1e-6, "flexion {flexion}");
    // flexion brings the hand forward and up, toward the shoulder
    assert!(
        wrist.y > s.tails()[lower].y
            && wrist.distance(s.heads()[upper]) < s.tails()[lower].distance(s.heads()[upper])
    );
    let pelvis = s.bone("pelvis").expect("pelvis");
    assert_eq!(t[pelvis].apply(DVec3::ONE), DVec3::ONE);
}
