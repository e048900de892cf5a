//! The skin bench's bodies and load, shared by `benches/skin_step.rs` and
//! `crates/skin-sim/examples/step_phases.rs`.

use glam::DVec3;
use skin_sim::layers::TubeParams;
use skin_sim::{SkinBody, TetLayerBuilder, TissueMaterial};

/// The two bench cases: the paper's bracelet arm (15,360 tets) and a 40,722-tet torso-sized
/// tube, with the height of their squeeze band.
pub fn cases() -> [(&'static str, TubeParams, f64); 2] {
    [
        ("bracelet_arm", TubeParams::default(), 0.15),
        (
            "torso",
            TubeParams {
                skin_semi_axes: [0.15, 0.11],
                length: 0.5,
                ..TubeParams::default()
            }
            .with_tet_target(40_722),
            0.25,
        ),
    ]
}

/// A body of the default tissue on the tube `params`.
pub fn body(params: TubeParams) -> SkinBody {
    let mesh = TetLayerBuilder::new(params.targets().expect("tube"))
        .build()
        .expect("mesh");
    SkinBody::new(mesh, TissueMaterial::default()).expect("body")
}

/// Pushes the skin vertices within 2 cm of height `y` towards the tube's axis (0.5 N each).
pub fn squeeze(body: &mut SkinBody, ids: &[u32], y: f64) {
    for &i in ids {
        let p = body.x[i as usize];
        if (p.y - y).abs() < 0.02 {
            body.external_force[i as usize] = -0.5 * DVec3::new(p.x, 0.0, p.z).normalize_or_zero();
        }
    }
}
