//! Laplace's law: a band of known tension T per unit width on a stiff cylinder of radius r
//! presses with mean pressure T/r.

use cloth_sim::{ClothBuilder, ClothParams, Damping, Fabric, Placement, garments};
use coupling::{ContactParams, CoupledStepper, PrismBand};
use glam::DVec3;
use skin_sim::layers::TubeParams;
use skin_sim::{SkinBody, TetLayerBuilder, TissueMaterial};

#[test]
fn band_pressure_follows_laplace() {
    let r = 0.04;
    let targets = TubeParams {
        skin_semi_axes: [r, r],
        length: 0.2,
        segments_around: 48,
        segments_along: 20,
        ..TubeParams::default()
    }
    .targets()
    .expect("tube");
    let body = SkinBody::new(
        TetLayerBuilder::new(targets).build().expect("mesh"),
        TissueMaterial::default(),
    )
    .expect("body");
    let k = 400.0; // N/m, both directions
    let fabric = Fabric {
        name: "test".into(),
        stretch_warp: k,
        stretch_weft: k,
        shear: 20.0,
        bending: 1e-7,
        density: 0.15,
        thickness: 5e-4,
    };
    let thickness = 1e-3;
    let width = 0.03;
    let circ = 0.9 * 2.0 * std::f64::consts::PI * r;
    let placement = Placement {
        centre: DVec3::new(0.0, 0.1, 0.0),
        axis: DVec3::Y,
    };
    let g = garments::band(circ, width, 0.004, 0.048, placement).expect("band");
    let params = ClothParams {
        gravity: DVec3::ZERO,
        damping: Damping::default(),
        solver: snug_numerics::implicit::LinearSolver::Cholesky,
        fit_in: Some(cloth_sim::FitIn {
            initial_scale: 1.25,
            duration: 0.3,
        }),
        ..ClothParams::default()
    };
    let cloth = ClothBuilder::new(g, fabric)
        .params(params)
        .build()
        .expect("cloth");
    let contact = ContactParams {
        friction: 0.0,
        thickness,
        subdivision: 0,
        fit_in_friction: false,
        contact_constraints: true,
        static_friction: true,
    };
    let mut st = CoupledStepper::new(
        body,
        cloth,
        contact,
        PrismBand::new(0.01, 0.02).expect("band"),
        true,
    )
    .expect("stepper");
    let mut force = 0.0;
    let n = 120;
    for i in 0..n {
        let s = st.step(1.0 / 60.0).expect("step");
        if i >= n - 20 {
            force += s.normal_force / 20.0;
        }
    }
    let (_, cloth) = st.finish().expect("finish");
    // measured circumference of the band's middle → tension
    let strain =
        cloth.triangle_strains().iter().map(|s| s[1]).sum::<f64>() / cloth.triangles.len() as f64;
    let tension = k * strain;
    let f = cloth.internal_forces();
    let radial: f64 = cloth
        .x
        .iter()
        .zip(&f)
        .map(|(x, f)| -f.dot(DVec3::new(x.x, 0.0, x.z).normalize()))
        .sum();
    println!(
        "sum radial internal {radial:.3} N vs 2πTw {:.3} N",
        2.0 * std::f64::consts::PI * tension * width
    );
    let mean_p = force / (2.0 * std::f64::consts::PI * r * width);
    let laplace = tension / r;
    println!("strain {strain:.4}, T {tension:.2} N/m, mean p {mean_p:.1} Pa, T/r {laplace:.1} Pa");
    assert!(
        (mean_p - laplace).abs() < 0.1 * laplace,
        "mean pressure {mean_p} vs T/r {laplace}"
    );
}
