//! Coulomb friction on an incline, by position: a cloth patch on a tissue slab tilted 2° below
//! its friction angle `atan μ` stays where it is (creep below 0.1 mm/s of simulated time), and
//! 2° above it slides with `g·(sin θ − μ cos θ)` (within 15 % on a rigid slab), for μ from 0.2
//! to 1.0 and step sizes from 1/60 to 1/240 s. Without static friction in the cloth solve the
//! sticking patch creeps by `g·h²·sin θ` per step.

use cloth_sim::{ClothBuilder, ClothParams, Fabric, Placement, garments};
use coupling::{ContactParams, CoupledStepper, PrismBand};
use glam::{DMat3, DVec3};
use skin_sim::{SkinBody, TetLayerBuilder, TissueMaterial};
use snug_numerics::implicit::LinearSolver;

/// A square slab of tissue (skin at y = 0 before rotation), rotated by `rot`.
fn slab(rot: DMat3) -> SkinBody {
    let mut targets = skin_sim::layers::slab(0.6, 12, 0.01, 0.03).expect("slab");
    for m in [
        &mut targets.skeleton,
        &mut targets.muscle,
        &mut targets.skin,
    ] {
        for p in &mut m.positions {
            *p = rot * *p;
        }
    }
    let mesh = TetLayerBuilder::new(targets).build().expect("slab");
    SkinBody::new(mesh, TissueMaterial::default()).expect("body")
}

/// A 10 cm cotton patch 0.2 mm above the slab (before rotation: in y = 1.2 mm), up the slope
/// from the slab's centre so that it slides across it.
fn patch(rot: DMat3) -> cloth_sim::Cloth {
    let mut g = garments::rectangle(
        0.1,
        0.1,
        0.01,
        Placement {
            centre: DVec3::ZERO,
            axis: DVec3::Z,
        },
    )
    .expect("patch");
    // the panel spans (−Y, Z); lay it flat (X, Z), then rotate with the slab
    let lay = DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2);
    for p in &mut g.positions {
        *p = rot * (lay * *p + DVec3::new(-0.15, 0.0012, 0.0));
    }
    ClothBuilder::new(g, Fabric::preset("cotton").expect("cotton"))
        .params(ClothParams {
            gravity: DVec3::new(0.0, -9.81, 0.0),
            solver: LinearSolver::Cholesky,
            ..ClothParams::default()
        })
        .build()
        .expect("cloth")
}

fn centroid(x: &[DVec3]) -> DVec3 {
    x.iter().copied().sum::<DVec3>() / x.len() as f64
}

/// What one run on a slope measures from the patch centroid's downhill position at 0.25 s
/// (after the landing), 0.5 s and 0.75 s.
#[derive(Debug)]
struct Slide {
    /// Mean velocity between 0.25 s and 0.75 s, m/s.
    creep: f64,
    /// Acceleration (second difference of the three positions), m/s².
    acceleration: f64,
}

/// How the slab and the friction are set up.
#[derive(Clone, Copy)]
struct Setup {
    rigid: bool,
    static_friction: bool,
}

const RIGID: Setup = Setup {
    rigid: true,
    static_friction: true,
};

fn slide(theta_deg: f64, mu: f64, dt: f64, setup: Setup) -> Slide {
    let rot = DMat3::from_rotation_z(-theta_deg.to_radians());
    let contact = ContactParams {
        friction: mu,
        static_friction: setup.static_friction,
        ..ContactParams::default()
    };
    let band = PrismBand::new(0.01, 0.02).expect("band");
    let mut st =
        CoupledStepper::new(slab(rot), patch(rot), contact, band, setup.rigid).expect("stepper");
    let downhill = rot * DVec3::X;
    let at = [0.25, 0.5, 0.75].map(|t: f64| (t / dt).round() as usize);
    let mut x = Vec::new();
    for k in 1..=at[2] {
        let s = st.step(dt).expect("step");
        assert!(
            s.max_penetration <= 1e-4,
            "penetration {}",
            s.max_penetration
        );
        if at.contains(&k) {
            let (_, cloth) = st.snapshot().expect("snapshot");
            x.push(centroid(&cloth).dot(downhill));
        }
    }
    st.finish().expect("finish");
    Slide {
        creep: (x[2] - x[0]) / 0.5,
        acceleration: (x[2] - 2.0 * x[1] + x[0]) / (0.25 * 0.25),
    }
}

/// Both sides of the friction angle for one μ and step size.
fn both_sides(mu: f64, dt: f64) {
    let angle = mu.atan().to_degrees();
    let stick = slide(angle - 2.0, mu, dt, RIGID);
    println!("μ = {mu}, dt = {dt:.5}: {:.1}°: {stick:?}", angle - 2.0);
    assert!(
        stick.creep.abs() < 1e-4,
        "μ = {mu}, dt = {dt}, {:.1}° (below the friction angle): creeps at {} mm/s",
        angle - 2.0,
        1e3 * stick.creep
    );
    let theta = (angle + 2.0).to_radians();
    let expect = 9.81 * (theta.sin() - mu * theta.cos());
    let slip = slide(angle + 2.0, mu, dt, RIGID);
    println!(
        "μ = {mu}, dt = {dt:.5}: {:.1}°: {slip:?}, expected {expect:.4} m/s²",
        angle + 2.0
    );
    assert!(
        (slip.acceleration - expect).abs() < 0.15 * expect,
        "μ = {mu}, dt = {dt}, {:.1}° (above the friction angle): accelerates at {} m/s², expected {expect}",
        angle + 2.0,
        slip.acceleration
    );
}

#[test]
fn static_friction_holds_below_the_friction_angle_and_slides_above_it() {
    for (mu, dt) in [
        (0.2, 1.0 / 60.0),
        (0.5, 1.0 / 60.0),
        (1.0, 1.0 / 60.0),
        (0.5, 1.0 / 120.0),
        (0.2, 1.0 / 240.0),
        (1.0, 1.0 / 240.0),
    ] {
        both_sides(mu, dt);
    }
}

/// On soft tissue the patch sticks below the angle too (the skin under it settles, the patch
/// stays with it), and slides above it; with friction on velocities alone the sticking patch
/// creeps by `g·h²·sin θ` per step, `g·h·sin θ` = 68 mm/s at 24.6° and h = 1/60 s.
#[test]
fn static_friction_holds_on_soft_tissue_and_velocity_friction_alone_creeps() {
    let (mu, dt): (f64, f64) = (0.5, 1.0 / 60.0);
    let angle = mu.atan().to_degrees();
    let soft = Setup {
        rigid: false,
        static_friction: true,
    };
    let stick = slide(angle - 2.0, mu, dt, soft);
    let slip = slide(angle + 2.0, mu, dt, soft);
    println!("soft: {stick:?} / {slip:?}");
    assert!(
        stick.creep.abs() < 1e-4,
        "soft tissue, below the friction angle: creeps at {} mm/s",
        1e3 * stick.creep
    );
    assert!(
        slip.creep > 0.05,
        "soft tissue, above the friction angle: only {} m/s",
        slip.creep
    );
    let velocity_only = Setup {
        rigid: true,
        static_friction: false,
    };
    let creep = slide(angle - 2.0, mu, dt, velocity_only);
    println!("velocity friction only: {creep:?}");
    assert!(
        creep.creep > 0.01,
        "friction on velocities alone was expected to creep; {} mm/s",
        1e3 * creep.creep
    );
}

/// A moving body: the holds aim at where the skin will be at the end of the step they act in
/// (`SkinSurface::dv_ahead`, from the pose's last three targets), not where its last velocity
/// would take it. A rigid slab lifts a patch at 20 m/s²: aiming at the last velocity, the
/// slab would run into the patch by `a·h²` = 5.6 mm every step before the exchange pushed it
/// out; with the look-ahead it stays within 0.1 mm (exact for a constant acceleration).
#[test]
fn holds_follow_an_accelerating_body() {
    let skin = slab(DMat3::IDENTITY);
    let x0 = skin.x.clone();
    let n = x0.len();
    let cloth = patch(DMat3::IDENTITY);
    let contact = ContactParams {
        friction: 0.5,
        ..ContactParams::default()
    };
    let band = PrismBand::new(0.01, 0.02).expect("band");
    let mut st = CoupledStepper::new(skin, cloth, contact, band, true).expect("stepper");
    let (a, dt) = (20.0, 1.0 / 60.0);
    let mut worst = 0.0f64;
    for k in 1..=40 {
        let t = k as f64 * dt - 0.25;
        let lift = if t > 0.0 { 0.5 * a * t * t } else { 0.0 };
        st.set_pose(
            x0.iter().map(|p| *p + DVec3::Y * lift).collect(),
            vec![glam::DQuat::IDENTITY; n],
        )
        .expect("pose");
        let s = st.step(dt).expect("step");
        if t > 3.0 * dt {
            worst = worst.max(s.max_depth_before);
        }
    }
    let (_, cloth) = st.finish().expect("finish");
    let lifted = 0.5 * a * (40.0 * dt - 0.25_f64).powi(2);
    assert!(
        (centroid(&cloth.x).y - lifted).abs() < 0.01,
        "the patch was left behind: at {} m, the slab at {lifted} m",
        centroid(&cloth.x).y
    );
    assert!(
        worst < 1e-4,
        "the accelerating slab ran {} mm into the patch before the exchange",
        1e3 * worst
    );
}
