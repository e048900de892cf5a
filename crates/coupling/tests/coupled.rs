//! Coupled cloth–skin behaviour: friction on an incline, a patch dropped on a skin block,
//! and bit-identical results whatever the rayon thread count.

use cloth_sim::{ClothBuilder, ClothParams, Fabric, Placement, garments};
use coupling::{ContactParams, CoupledStepper, PrismBand};
use glam::{DMat3, DVec3};
use skin_sim::{SkinBody, TetLayerBuilder, TissueMaterial};
use snug_numerics::implicit::LinearSolver;

/// A square slab of tissue (skin at y = 0, 1 cm and 3 cm below it the inner targets),
/// rotated by `rot`; its border is anchored.
fn slab(rot: DMat3, size: f64, n: usize) -> SkinBody {
    let mut targets = skin_sim::layers::slab(size, n, 0.01, 0.03).expect("slab");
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

/// A 10 cm square patch lying in the slab's plane (before rotation: y = `height`).
fn patch(rot: DMat3, height: f64, gravity: DVec3) -> cloth_sim::Cloth {
    patch_with(
        rot,
        height,
        ClothParams {
            gravity,
            solver: LinearSolver::Cholesky,
            ..ClothParams::default()
        },
    )
}

fn patch_with(rot: DMat3, height: f64, params: ClothParams) -> cloth_sim::Cloth {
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
    // the panel spans (−Y, Z); lay it flat (X, Z) at `height`, then rotate with the slab
    let lay = DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2);
    for p in &mut g.positions {
        *p = rot * (lay * *p + DVec3::Y * height);
    }
    ClothBuilder::new(g, Fabric::preset("cotton").expect("cotton"))
        .params(params)
        .build()
        .expect("cloth")
}

fn contact(mu: f64) -> ContactParams {
    ContactParams {
        friction: mu,
        thickness: 0.001,
        subdivision: 1,
        fit_in_friction: false,
        contact_constraints: true,
        static_friction: true,
    }
}

fn band() -> PrismBand {
    PrismBand::new(0.01, 0.02).expect("band")
}

fn centroid(x: &[DVec3]) -> DVec3 {
    x.iter().copied().sum::<DVec3>() / x.len() as f64
}

/// Puts the patch on a slope of `theta` degrees with friction `mu` for 1 s; returns the
/// downhill velocity of the patch's centroid after the last exchange (m/s). Sticking contacts
/// end every step at rest relative to the skin (they creep by one step's displacement, see the
/// exchange docs); sliding ones accelerate at `g·(sin θ − μ cos θ)`.
fn slide(theta_deg: f64, mu: f64, rigid: bool) -> f64 {
    let rot = DMat3::from_rotation_z(-theta_deg.to_radians());
    let skin = slab(rot, 0.6, 24);
    let g = DVec3::new(0.0, -9.81, 0.0);
    let cloth = patch(rot, 0.0012, g);
    let c0 = centroid(&cloth.x);
    let mut st = CoupledStepper::new(skin, cloth, contact(mu), band(), rigid).expect("stepper");
    for _ in 0..60 {
        let s = st.step(1.0 / 60.0).expect("step");
        assert!(
            s.max_penetration <= 1e-4,
            "penetration {}",
            s.max_penetration
        );
    }
    let (_, cloth) = st.finish().expect("finish");
    let downhill = rot * DVec3::X;
    let _ = c0;
    centroid(&cloth.v).dot(downhill)
}

#[test]
fn friction_sticks_below_and_slides_above_the_coulomb_angle() {
    // μ = 0.5: tan θ* = 0.5, θ* = 26.57°; test at −1.97° and +1.93°.
    let (mu, below, above) = (0.5, 24.6, 28.5);
    // On a rigid skin surface: Coulomb's law exactly — at rest, or accelerating at
    // g·(sin θ − μ cos θ).
    let stick = slide(below, mu, true);
    let slip = slide(above, mu, true);
    let t = above.to_radians();
    let expect = 9.81 * (t.sin() - mu * t.cos()) * 1.0;
    assert!(
        stick.abs() < 1e-6,
        "μ > tan θ must stick: sliding at {stick} m/s"
    );
    assert!(
        (slip - expect).abs() < 0.1 * expect,
        "μ < tan θ: {slip} m/s, expected {expect}"
    );
    // On soft tissue the skin is dragged along, which slows the slide, but the threshold holds.
    let stick = slide(below, mu, false);
    let slip = slide(above, mu, false);
    assert!(
        stick.abs() < 0.005,
        "soft skin, μ > tan θ: sliding at {stick} m/s"
    );
    assert!(
        slip > 10.0 * stick.abs() && slip > 0.01,
        "soft skin, μ < tan θ: only {slip} m/s"
    );
}

/// A garment is put on frictionless unless `fit_in_friction` is set: on a 15° slope (well below
/// the Coulomb angle of μ = 0.5) a patch inside a long fit-in phase slides freely at
/// `g·sin θ` without it, and sticks with it.
#[test]
fn fit_in_friction_decides_whether_the_fit_in_phase_grips() {
    let theta = 15.0_f64;
    let run = |fit_in_friction: bool| {
        let rot = DMat3::from_rotation_z(-theta.to_radians());
        let skin = slab(rot, 0.6, 24);
        let cloth = patch_with(
            rot,
            0.0012,
            ClothParams {
                gravity: DVec3::new(0.0, -9.81, 0.0),
                solver: LinearSolver::Cholesky,
                fit_in: Some(cloth_sim::FitIn {
                    initial_scale: 1.0,
                    duration: 10.0,
                }),
                // the patch's weight during the fit-in is what friction holds or not
                fit_in_gravity: true,
                ..ClothParams::default()
            },
        );
        let p = ContactParams {
            fit_in_friction,
            ..contact(0.5)
        };
        let mut st = CoupledStepper::new(skin, cloth, p, band(), true).expect("stepper");
        for _ in 0..30 {
            st.step(1.0 / 60.0).expect("step");
        }
        let (_, cloth) = st.finish().expect("finish");
        centroid(&cloth.v).dot(rot * DVec3::X)
    };
    let free = run(false);
    let expect = 9.81 * theta.to_radians().sin() * 0.5;
    assert!(
        (free - expect).abs() < 0.1 * expect,
        "frictionless fit-in: {free} m/s, expected {expect}"
    );
    let grip = run(true);
    assert!(
        grip.abs() < 1e-6,
        "fit-in with friction slides at {grip} m/s"
    );
}

fn drop_run() -> (Vec<DVec3>, Vec<DVec3>, f64, f64, f64) {
    let rot = DMat3::IDENTITY;
    let skin = slab(rot, 0.3, 14);
    let cloth = patch(rot, 0.02, DVec3::new(0.0, -9.81, 0.0));
    let rest: Vec<DVec3> = skin
        .skin_vertex_ids()
        .iter()
        .map(|&i| skin.x[i as usize])
        .collect();
    let mut st = CoupledStepper::new(skin, cloth, contact(0.5), band(), false).expect("stepper");
    let mut worst = 0.0f64;
    let mut load = 0.0;
    for k in 0..90 {
        let s = st.step(1.0 / 60.0).expect("step");
        worst = worst.max(s.max_penetration);
        if k >= 60 {
            load += s.normal_force / 30.0;
        }
    }
    let (skin, cloth) = st.finish().expect("finish");
    let ids = skin.skin_vertex_ids();
    let indent = ids
        .iter()
        .zip(&rest)
        .map(|(&i, r)| r.y - skin.x[i as usize].y)
        .fold(0.0, f64::max);
    let weight = cloth.mass.iter().sum::<f64>() * 9.81;
    (skin.x, cloth.x, worst, indent, load / weight)
}

#[test]
fn dropped_patch_rests_indents_and_never_penetrates() {
    let (_, x, worst, indent, load_ratio) = drop_run();
    assert!(
        (load_ratio - 1.0).abs() < 0.1,
        "resting load / weight = {load_ratio}"
    );
    assert!(
        worst <= 1e-4,
        "worst penetration {worst} m > 0.1 × thickness"
    );
    assert!(
        indent > 1e-6,
        "the patch's weight must indent the skin: {indent}"
    );
    let c = centroid(&x);
    assert!(
        c.y > 0.0 && c.y < 0.003,
        "patch rests on the skin: centroid at {}",
        c.y
    );
}

fn fingerprint(v: &[DVec3]) -> u64 {
    // FNV-1a over the bit patterns
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for b in v.iter().flat_map(|p| p.to_array().map(f64::to_bits)) {
        h = (h ^ b).wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Helper for the thread-count test: prints the fingerprint of one drop run.
#[test]
#[ignore = "run by coupled_runs_are_bit_identical_across_thread_counts in a child process"]
fn drop_fingerprint() {
    let (s, c, _, _, _) = drop_run();
    println!(
        "FINGERPRINT {:016x} {:016x}",
        fingerprint(&s),
        fingerprint(&c)
    );
}

#[test]
fn coupled_runs_are_bit_identical_across_thread_counts() {
    // The engines' threads use rayon's global pool, whose size is fixed per process: run the
    // same scenario in child processes with 1 and 2 rayon threads (twice with 2).
    let exe = std::env::current_exe().expect("test binary");
    let run = |threads: &str| -> String {
        let o = std::process::Command::new(&exe)
            .args([
                "--exact",
                "drop_fingerprint",
                "--ignored",
                "--nocapture",
                "--test-threads",
                "1",
            ])
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .expect("child");
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        out.lines()
            .find_map(|l| {
                l.split_once("FINGERPRINT ")
                    .map(|(_, f)| f.trim().to_string())
            })
            .unwrap_or_else(|| panic!("no fingerprint from child: {out}"))
    };
    let one = run("1");
    let two = run("2");
    let again = run("2");
    assert_eq!(one, two, "1 vs 2 rayon threads");
    assert_eq!(two, again, "two runs");
}
