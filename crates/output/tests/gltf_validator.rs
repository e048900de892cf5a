//! Every GLB layout the runner writes passes the Khronos glTF validator.
//!
//! Needs Node.js and the pinned validator package: `npm ci --prefix tools/gltf-validator`
//! (`.ci/run` does this before `cargo test --workspace`).

use std::f64::consts::TAU;
use std::path::{Path, PathBuf};
use std::process::Command;

use glam::DVec3;
use snug_output::{GlbAnimation, GlbMesh};

/// The workspace's `tools/gltf-validator` folder.
fn validator_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/gltf-validator")
}

/// Runs the validator on `glb`; returns whether it reported no errors, and its report.
fn validate(glb: &[u8], name: &str) -> (bool, String) {
    let dir = validator_dir();
    assert!(
        dir.join("node_modules/gltf-validator").is_dir(),
        "the glTF validator is not installed: run `npm ci --prefix tools/gltf-validator` \
         from the workspace root (needs Node.js and npm)"
    );
    let file = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::write(&file, glb).expect("write the GLB under CARGO_TARGET_TMPDIR");
    let out = Command::new("node")
        .arg(dir.join("validate.cjs"))
        .arg(&file)
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot run `node` ({e}): install Node.js, then run \
                 `npm ci --prefix tools/gltf-validator`"
            )
        });
    let report = String::from_utf8_lossy(&out.stdout).into_owned();
    match out.status.code() {
        Some(0) => (true, report),
        Some(1) => (false, report),
        _ => panic!(
            "the validator did not run on {}: {}",
            file.display(),
            String::from_utf8_lossy(&out.stderr)
        ),
    }
}

/// A closed octahedron (outward triangles).
fn octahedron() -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let p = vec![
        DVec3::X,
        -DVec3::X,
        DVec3::Y,
        -DVec3::Y,
        DVec3::Z,
        -DVec3::Z,
    ];
    let t = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    (p, t)
}

/// `n` frames of the octahedron breathing and moving, scaled to `size` metres.
fn frames(n: usize, size: f64, shift: DVec3) -> Vec<Vec<DVec3>> {
    let (rest, _) = octahedron();
    (0..n)
        .map(|k| {
            let s = size * (1.0 + 0.2 * (TAU * k as f64 / n as f64).sin());
            rest.iter().map(|p| *p * s + shift * k as f64).collect()
        })
        .collect()
}

/// Two coloured meshes over 80 frames, at most 60 kept: the runner's `animation.glb` layout.
fn runner_like(morph_normals: bool) -> Vec<u8> {
    let (_, tris) = octahedron();
    let times: Vec<f64> = (0..80).map(|k| 0.5 + k as f64 / 60.0).collect();
    let body = frames(80, 0.3, DVec3::ZERO);
    let garment = frames(80, 0.35, DVec3::new(0.0, 0.001, 0.0));
    GlbAnimation::new(&times)
        .mesh(GlbMesh {
            name: "skin",
            triangles: &tris,
            frames: &body,
            colour: Some([0.85, 0.55, 0.42, 1.0]),
        })
        .mesh(GlbMesh {
            name: "garment 0",
            triangles: &tris,
            frames: &garment,
            colour: Some([0.05, 0.15, 0.6, 1.0]),
        })
        .max_frames(60)
        .morph_normals(morph_normals)
        .to_bytes()
        .expect("valid input")
}

#[test]
fn runner_layout_passes_the_validator() {
    let (ok, report) = validate(&runner_like(false), "runner_like.glb");
    assert!(ok, "validator errors:\n{report}");
    let (ok, report) = validate(&runner_like(true), "runner_like_normals.glb");
    assert!(ok, "validator errors (morph normals):\n{report}");
}

#[test]
fn single_frame_without_colour_passes_the_validator() {
    let (_, tris) = octahedron();
    let one = frames(1, 1.0, DVec3::ZERO);
    let glb = GlbAnimation::new(&[0.0])
        .mesh(GlbMesh {
            name: "still",
            triangles: &tris,
            frames: &one,
            colour: None,
        })
        .to_bytes()
        .expect("valid input");
    let (ok, report) = validate(&glb, "single_frame.glb");
    assert!(ok, "validator errors:\n{report}");
}

#[test]
fn vertex_colours_pass_the_validator() {
    let (_, tris) = octahedron();
    let times: Vec<f64> = (0..5).map(|k| k as f64 / 60.0).collect();
    let body = frames(5, 0.3, DVec3::ZERO);
    let colours: Vec<[f32; 3]> = (0..6)
        .map(|i| [i as f32 / 5.0, 0.5, 1.0 - i as f32 / 5.0])
        .collect();
    for (glb, name) in [
        (
            GlbAnimation::new(&times).mesh_with_colours(
                GlbMesh {
                    name: "skin",
                    triangles: &tris,
                    frames: &body,
                    colour: None,
                },
                &colours,
            ),
            "coloured.glb",
        ),
        (
            GlbAnimation::new(&times[..1]).mesh_with_colours(
                GlbMesh {
                    name: "skin",
                    triangles: &tris,
                    frames: &body[..1],
                    colour: Some([1.0, 1.0, 1.0, 1.0]),
                },
                &colours,
            ),
            "coloured_still.glb",
        ),
    ] {
        let (ok, report) = validate(&glb.to_bytes().expect("valid input"), name);
        assert!(ok, "validator errors ({name}):\n{report}");
    }
}

/// The check can fail: a GLB with one field broken is rejected.
#[test]
fn corrupted_glb_fails_the_validator() {
    let mut glb = runner_like(false);
    let field = b"\"componentType\":5126";
    let at = glb
        .windows(field.len())
        .position(|w| w == field)
        .expect("the JSON chunk has a float accessor");
    // 5126 (FLOAT) -> 5127, not a glTF component type; same length, so the chunk stays framed.
    glb[at + field.len() - 1] = b'7';
    let (ok, report) = validate(&glb, "corrupted.glb");
    assert!(!ok, "the validator accepted a broken GLB:\n{report}");
    assert!(report.contains("VALUE_NOT_IN_LIST"), "{report}");
}
