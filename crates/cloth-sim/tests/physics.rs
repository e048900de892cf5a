//! Whole-cloth physics invariants: rest, momentum, sag convergence, stability, determinism,
//! handles and error reporting.

use cloth_sim::garments::{self, Placement};
use cloth_sim::{
    Attachment, Cloth, ClothBuilder, ClothError, ClothParams, Damping, Fabric, LinearSolver, Motion,
};
use glam::DVec3;
use rand::{RngExt, SeedableRng};

fn square(size: f64, res: f64) -> cloth_sim::Garment {
    garments::rectangle(size, size, res, Placement::default()).expect("rectangle")
}

fn cotton() -> Fabric {
    Fabric::preset("cotton").expect("cotton")
}

fn momentum(c: &Cloth) -> DVec3 {
    c.v.iter().zip(&c.mass).map(|(v, m)| *m * *v).sum()
}

#[test]
fn rest_state_stays_at_rest() {
    let params = ClothParams {
        gravity: DVec3::ZERO,
        ..Default::default()
    };
    let mut c = Cloth::from_garment(square(0.3, 0.03), cotton(), params).expect("build");
    let x0 = c.x.clone();
    for _ in 0..50 {
        c.step(1.0 / 60.0).expect("step");
    }
    let d =
        c.x.iter()
            .zip(&x0)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f64::max);
    assert!(d < 1e-12, "rest state drifted by {d} m");
    assert!(c.internal_forces().iter().all(|f| f.length() < 1e-9));
}

#[test]
fn free_cloth_conserves_momentum() {
    let params = ClothParams {
        gravity: DVec3::ZERO,
        damping: Damping::NONE,
        solver: LinearSolver::Cholesky,
        ..Default::default()
    };
    let mut c = Cloth::from_garment(square(0.2, 0.04), cotton(), params).expect("build");
    // Deform and give random velocities.
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let mut rnd = || rng.random::<f64>() - 0.5;
    for i in 0..c.x.len() {
        c.x[i] += 0.004 * DVec3::new(rnd(), rnd(), rnd());
        c.v[i] = 0.5 * DVec3::new(rnd(), rnd(), rnd());
    }
    // Internal forces: zero sum and zero torque (with and without damping contributions).
    let f = c.internal_forces();
    let fmax = f.iter().map(|f| f.length()).fold(0.0, f64::max);
    let sum: DVec3 = f.iter().sum();
    let torque: DVec3 = c.x.iter().zip(&f).map(|(x, f)| x.cross(*f)).sum();
    assert!(sum.length() < 1e-10 * fmax, "net force {sum} (max {fmax})");
    assert!(torque.length() < 1e-10 * fmax, "net torque {torque}");
    let p0 = momentum(&c);
    for _ in 0..40 {
        c.step(1.0 / 60.0).expect("step");
    }
    let p1 = momentum(&c);
    let scale: f64 = c.v.iter().zip(&c.mass).map(|(v, m)| m * v.length()).sum();
    assert!(
        (p1 - p0).length() < 1e-9 * scale.max(1e-12),
        "momentum {p0} → {p1}"
    );
}

/// Sag (drop of the lowest vertex below the pins) after settling.
fn settled_sag(dt: f64, fabric: &Fabric) -> (f64, Cloth) {
    let params = ClothParams {
        air_drag: 2.0,
        ..Default::default()
    };
    let mut c = ClothBuilder::new(square(0.3, 0.03), fabric.clone())
        .params(params)
        .pin_suggested()
        .build()
        .expect("build");
    let top = c.x.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
    let steps = (6.0 / dt).round() as usize;
    for _ in 0..steps {
        c.step(dt).expect("step");
    }
    let low = c.x.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    (top - low, c)
}

#[test]
fn pinned_sag_converges_with_dt() {
    let f = cotton();
    let (s30, _) = settled_sag(1.0 / 30.0, &f);
    let (s60, _) = settled_sag(1.0 / 60.0, &f);
    let (s120, c) = settled_sag(1.0 / 120.0, &f);
    let e30 = (s30 - s120).abs();
    let e60 = (s60 - s120).abs();
    assert!(
        c.kinetic_energy() < 1e-8,
        "not settled: KE {}",
        c.kinetic_energy()
    );
    assert!(e60 <= e30 + 1e-5, "sag {s30} {s60} {s120}");
    assert!(e30 < 0.01 * s120, "sag {s30} {s60} {s120}");
    assert!(
        s120 > 0.3,
        "a square pinned at two corners hangs below its height: {s120}"
    );
}

#[test]
fn stable_at_30hz_with_stiff_stretch() {
    let stiff = Fabric {
        stretch_warp: 1e5,
        stretch_weft: 1e5,
        ..Fabric::preset("denim").expect("denim")
    };
    let mut c = ClothBuilder::new(square(0.2, 0.04), stiff)
        .pin_suggested()
        .build()
        .expect("build");
    for _ in 0..5000 {
        c.step(1.0 / 30.0).expect("no blow-up");
    }
    assert!(c.max_strain() < 0.01, "strain {}", c.max_strain());
}

#[cfg(feature = "parallel")]
#[test]
fn bit_identical_with_one_or_two_threads() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            let mut c = ClothBuilder::new(square(0.5, 0.01), cotton())
                .pin_suggested()
                .build()
                .expect("build");
            for _ in 0..5 {
                c.step(1.0 / 60.0).expect("step");
            }
            c.x
        })
    };
    let a = run(1);
    let b = run(2);
    assert!(
        a.iter()
            .zip(&b)
            .all(|(p, q)| p.to_array().map(f64::to_bits) == q.to_array().map(f64::to_bits))
    );
}

#[test]
fn handle_follows_its_path() {
    let g = square(0.2, 0.04);
    let pins = g.suggested_pins.clone();
    let vel = DVec3::new(0.0, 0.1, 0.05);
    let mut c = ClothBuilder::new(g, cotton())
        .attach(Attachment {
            vertices: pins.clone(),
            motion: Motion::Linear {
                velocity: vel,
                start: 0.1,
                end: 0.5,
            },
        })
        .build()
        .expect("build");
    let x0: Vec<DVec3> = pins.iter().map(|&i| c.x[i as usize]).collect();
    for _ in 0..60 {
        c.step(1.0 / 60.0).expect("step");
    }
    for (k, &i) in pins.iter().enumerate() {
        assert!(c.is_pinned(i as usize));
        let expect = x0[k] + vel * 0.4;
        assert!(
            c.x[i as usize].distance(expect) < 1e-9,
            "{} vs {expect}",
            c.x[i as usize]
        );
    }
    assert!(!c.is_pinned(5) && !c.is_pinned(1_000_000));
    // Keyframes.
    let g = square(0.2, 0.04);
    let pins = g.suggested_pins.clone();
    let key = Motion::Keyframes(vec![
        (0.0, DVec3::ZERO),
        (0.5, DVec3::X * 0.1),
        (1.0, DVec3::ZERO),
    ]);
    let mut c = ClothBuilder::new(g, cotton())
        .attach(Attachment {
            vertices: pins.clone(),
            motion: key,
        })
        .build()
        .expect("build");
    let x0 = c.x[pins[0] as usize];
    for _ in 0..30 {
        c.step(1.0 / 60.0).expect("step");
    }
    assert!(c.x[pins[0] as usize].distance(x0 + DVec3::X * 0.1) < 1e-9);
}

#[test]
fn nan_is_reported_with_its_vertex() {
    let mut c =
        Cloth::from_garment(square(0.2, 0.04), cotton(), ClothParams::default()).expect("build");
    c.x[7].y = f64::NAN;
    match c.step(1.0 / 60.0) {
        Err(ClothError::Blowup { vertex, .. }) => assert_eq!(vertex, 7),
        other => panic!("expected a blow-up error, got {other:?}"),
    }
    assert!(c.step(0.0).is_err() && c.step(f64::NAN).is_err());
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let mut g = square(0.1, 0.05);
    g.triangles.push([0, 1, 99]);
    let e = Cloth::from_garment(g, cotton(), ClothParams::default()).expect_err("bad index");
    assert!(e.to_string().contains("triangle"), "{e}");
    // Degenerate triangle names its index.
    let mut g = square(0.1, 0.05);
    let t = g.triangles.len();
    if let Some(p) = g.pattern.as_mut() {
        let q = p[0];
        p.push(q);
        p.push(q + glam::DVec2::X * 0.01);
    }
    let n = g.positions.len() as u32;
    g.positions.push(DVec3::ZERO);
    g.positions.push(DVec3::X * 0.01);
    g.triangles.push([0, n, n + 1]);
    match Cloth::from_garment(g, cotton(), ClothParams::default()) {
        Err(ClothError::DegenerateTriangle { index, .. }) => assert_eq!(index, t),
        other => panic!("{other:?}"),
    }
    // Bad pattern coordinate.
    let mut g = square(0.1, 0.05);
    if let Some(p) = g.pattern.as_mut() {
        p[2].x = f64::INFINITY;
    }
    match Cloth::from_garment(g, cotton(), ClothParams::default()) {
        Err(ClothError::BadPatternCoordinate { vertex, .. }) => assert_eq!(vertex, 2),
        other => panic!("{other:?}"),
    }
    // Bad parameter names the field.
    let p = ClothParams {
        size_factor: -1.0,
        ..Default::default()
    };
    let e = Cloth::from_garment(square(0.1, 0.05), cotton(), p).expect_err("bad");
    assert!(e.to_string().contains("params.size_factor"), "{e}");
    let p = ClothParams {
        solver: LinearSolver::Cg(cloth_sim::CgSettings {
            tolerance: 0.0,
            max_iterations: 10,
            absolute_tolerance: 0.0,
        }),
        ..Default::default()
    };
    let e = Cloth::from_garment(square(0.1, 0.05), cotton(), p).expect_err("bad");
    assert!(e.to_string().contains("params.solver.tolerance"), "{e}");
    let mut f = cotton();
    f.shear = 0.0;
    let e = Cloth::from_garment(square(0.1, 0.05), f, ClothParams::default()).expect_err("bad");
    assert!(e.to_string().contains("fabric.shear"), "{e}");
}

#[cfg(feature = "serde")]
#[test]
fn params_and_fabric_deserialise() {
    let p: ClothParams = ron::from_str(
        "(gravity: (0.0, -9.81, 0.0), size_factor: 1.1, fit_in: Some((initial_scale: 1.3, duration: 0.5)), solver: Cholesky)",
    )
    .expect("ron");
    assert_eq!(p.size_factor, 1.1);
    assert_eq!(p.solver, LinearSolver::Cholesky);
    assert_eq!(p.air_drag, ClothParams::default().air_drag);
    let p: ClothParams =
        ron::from_str("(solver: Cg((tolerance: 1e-5, max_iterations: 50)))").expect("ron");
    assert!(matches!(p.solver, LinearSolver::Cg(s) if s.max_iterations == 50));
    assert!(ron::from_str::<ClothParams>("(size_factr: 1.0)").is_err());
    let f: Fabric = ron::from_str(
        "(name: \"x\", stretch_warp: 1000, stretch_weft: 800, shear: 20, bending: 1e-5, density: 0.2, thickness: 5e-4)",
    )
    .expect("fabric");
    f.validate().expect("valid");
    assert!(ron::from_str::<Fabric>("(name: \"x\")").is_err());
}

#[test]
fn obj_garment_without_pattern_rests() {
    let dir = std::env::temp_dir().join(format!("cloth-sim-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("patch.obj");
    let mut s = String::new();
    let n = 6;
    for j in 0..=n {
        for i in 0..=n {
            let (u, v) = (i as f64 * 0.02, j as f64 * 0.02);
            // A curved (cylindrical) patch.
            s += &format!(
                "v {} {} {}\n",
                0.2 * (u / 0.2).sin(),
                v,
                0.2 * (1.0 - (u / 0.2).cos())
            );
        }
    }
    for j in 0..n {
        for i in 0..n {
            let a = j * (n + 1) + i + 1;
            s += &format!("f {} {} {} {}\n", a, a + 1, a + n + 2, a + n + 1);
        }
    }
    std::fs::write(&path, s).expect("write");
    let g = cloth_sim::Garment::from_obj(&path).expect("obj");
    let params = ClothParams {
        gravity: DVec3::ZERO,
        ..Default::default()
    };
    let mut c = Cloth::from_garment(g, cotton(), params).expect("build");
    // The rest shape is the OBJ geometry: zero membrane strain before any step.
    assert!(
        c.triangle_strains()
            .iter()
            .flatten()
            .all(|s| s.abs() < 1e-12)
    );
    // (The flat-rest bending model slowly unrolls the curved patch.)
    c.step(1.0 / 60.0).expect("step");
    assert!(c.max_strain() < 0.01);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Prints CG iteration counts of a 2k-vertex skirt (diagnostic; `--ignored --nocapture`).
#[test]
#[ignore]
fn report_cg_iterations() {
    let size = garments::TubeSize {
        top_circumference: 0.9,
        bottom_circumference: 1.1,
        length: 0.5,
    };
    let g = garments::tube(size, 0.0165, Placement::default()).expect("tube");
    let mut c = ClothBuilder::new(g, cotton())
        .pin_suggested()
        .build()
        .expect("build");
    for k in 0..20 {
        let s = c.step(1.0 / 60.0).expect("step");
        println!(
            "step {k}: {} iterations, residual {:.1e}",
            s.iterations, s.relative_residual
        );
    }
}

/// Contact holds (what the coupling passes for vertices resting on a body): a cloth held along
/// +Y at every vertex with zero end velocity does not fall, keeps its in-plane freedom, and
/// the holds' forces carry exactly its weight.
#[test]
fn contact_holds_carry_the_weight_and_keep_the_tangent_plane_free() {
    use cloth_sim::ContactHold;
    // The rectangle spans (−Y, Z) about its placement; lay it flat in (X, Z).
    let mut g = square(0.2, 0.02);
    for p in &mut g.positions {
        *p = DVec3::new(-p.y, 0.0, p.z);
    }
    let params = ClothParams {
        gravity: DVec3::new(0.0, -9.81, 0.0),
        ..Default::default()
    };
    let mut c = Cloth::from_garment(g, cotton(), params).expect("build");
    let n = c.x.len() as u32;
    // A sideways velocity the plane holds must leave alone.
    for v in &mut c.v {
        *v = DVec3::new(0.1, 0.0, 0.0);
    }
    let hold = (0..n).map(|i| ContactHold {
        vertex: i,
        normal: DVec3::Y,
        velocity: DVec3::ZERO,
        sticking: false,
    });
    c.set_contact_constraints(hold);
    c.step(1.0 / 60.0).expect("step");
    assert!(c.v.iter().all(|v| v.y.abs() < 1e-12), "held vertices fell");
    assert!(
        c.v.iter().all(|v| (v.x - 0.1).abs() < 1e-9),
        "the tangent plane must stay free"
    );
    let weight: f64 = c.mass.iter().sum::<f64>() * 9.81;
    let carried: DVec3 = c.contact_forces().iter().map(|(_, f)| *f).sum();
    assert_eq!(c.contact_forces().len(), n as usize);
    assert!(
        (carried.y - weight).abs() < 1e-9 * weight && carried.x.abs() < 1e-9 * weight,
        "holds carry {carried:?}, weight {weight}"
    );
    // Holds last one step only.
    c.step(1.0 / 60.0).expect("step");
    assert!(c.contact_forces().is_empty());
    assert!(c.v.iter().any(|v| v.y < -0.1));
}

/// Sticking contact holds (static friction): a cloth on a 30° slope held at every vertex in
/// all three directions ends the step at the velocity it is held to, and the holds' forces carry
/// its whole weight (and the push to that velocity), the downhill part included, which a normal-only hold leaves to slide.
#[test]
fn sticking_holds_carry_the_whole_weight() {
    use cloth_sim::ContactHold;
    let mut g = square(0.2, 0.02);
    for p in &mut g.positions {
        *p = DVec3::new(-p.y, 0.0, p.z);
    }
    let theta = 30f64.to_radians();
    let gravity = 9.81 * DVec3::new(theta.sin(), -theta.cos(), 0.0);
    let params = ClothParams {
        gravity,
        ..Default::default()
    };
    for sticking in [true, false] {
        let mut c = Cloth::from_garment(g.clone(), cotton(), params).expect("build");
        let n = c.x.len() as u32;
        let skin_v = DVec3::new(0.0, 0.0, 0.05);
        c.set_contact_constraints((0..n).map(|i| ContactHold {
            vertex: i,
            normal: DVec3::Y,
            velocity: skin_v,
            sticking,
        }));
        c.step(1.0 / 60.0).expect("step");
        let mass: f64 = c.mass.iter().sum();
        let weight = mass * gravity;
        let carried: DVec3 = c.contact_forces().iter().map(|(_, f)| *f).sum();
        if sticking {
            assert!(
                c.v.iter().all(|v| (*v - skin_v).length() < 1e-12),
                "a sticking vertex moved against its hold"
            );
            // the weight, and the force that brings the cloth to the held velocity in one step
            let expect = -weight + mass * skin_v * 60.0;
            assert!(
                (carried - expect).length() < 1e-9 * weight.length(),
                "holds carry {carried:?}, expected {expect:?}"
            );
        } else {
            let slide = 9.81 * theta.sin() / 60.0;
            assert!(c.v.iter().all(|v| (v.x - slide).abs() < 1e-3 * slide));
            assert!(
                (carried.y + weight.y).abs() < 1e-9 * weight.length()
                    && carried.x.abs() < 1e-9 * weight.length(),
                "holds carry {carried:?}, weight {weight:?}"
            );
        }
    }
}

/// A garment is put on weightless: during its fit-in phase gravity does not act (unless
/// `fit_in_gravity`), and from its end it does.
#[test]
fn gravity_acts_from_the_end_of_the_fit_in() {
    for fit_in_gravity in [false, true] {
        let params = ClothParams {
            fit_in: Some(cloth_sim::FitIn {
                initial_scale: 1.0,
                duration: 0.5,
            }),
            fit_in_gravity,
            ..Default::default()
        };
        let mut c = Cloth::from_garment(square(0.2, 0.05), cotton(), params).expect("build");
        let fall = |c: &Cloth| c.v.iter().map(|v| v.y).sum::<f64>() / c.v.len() as f64;
        for _ in 0..15 {
            c.step(1.0 / 60.0).expect("step");
        }
        let during = fall(&c);
        for _ in 0..30 {
            c.step(1.0 / 60.0).expect("step");
        }
        let after = fall(&c);
        if fit_in_gravity {
            assert!(during < -2.0, "falls during the fit-in: {during} m/s");
        } else {
            assert!(
                during.abs() < 1e-9,
                "weightless fit-in moved at {during} m/s"
            );
            assert!(after < -1.0, "no fall after the fit-in: {after} m/s");
        }
    }
}
