//! Integration tests of the tissue engine: builder invariants, rest state, conservation,
//! eq. 5 against the summed tet volume, and the squeeze with and without the geometric
//! constraint.

use glam::DVec3;
use skin_sim::layers::{MorphTargets, RepairSettings, TubeParams};
use skin_sim::{Region, SkinBody, TetLayerBuilder, TissueMaterial};
use std::collections::HashMap;

fn arm(around: usize, along: usize) -> MorphTargets {
    TubeParams {
        segments_around: around,
        segments_along: along,
        ..TubeParams::default()
    }
    .targets()
    .expect("valid tube")
}

#[test]
fn builder_counts_conforming_positive() {
    let t = arm(32, 40);
    let (nv, nt) = (t.skin.positions.len(), t.skin.triangles.len());
    let mesh = TetLayerBuilder::new(t).build().expect("build");
    assert_eq!(mesh.positions.len(), 3 * nv);
    assert_eq!(mesh.tets.len(), 6 * nt);
    assert_eq!(mesh.tets.len(), 15_360, "the paper's bracelet arm");
    let mut faces: HashMap<[u32; 3], usize> = HashMap::new();
    for tet in &mesh.tets {
        let v = skin_sim::forces::tet_volume(&tet.map(|i| mesh.positions[i as usize]));
        assert!(v > 0.0, "positive tets");
        for f in [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]] {
            let mut k = f.map(|i| tet[i]);
            k.sort_unstable();
            *faces.entry(k).or_default() += 1;
        }
    }
    assert!(
        faces.values().all(|&c| c <= 2),
        "no face shared by more than two tets"
    );
    // interior faces: shared by exactly two; boundary faces lie on the skin, the skeleton
    // layer or the two end rings
    let nv32 = nv as u32;
    let ring = |i: u32| (i % nv32) < 32 || (i % nv32) >= nv32 - 32;
    for (f, &c) in &faces {
        if c == 1 {
            let layer = |i: u32| i / nv32;
            let on_shell = f.iter().all(|&i| layer(i) == 0) || f.iter().all(|&i| layer(i) == 2);
            let on_end = f.iter().all(|&i| ring(i));
            assert!(
                on_shell || on_end,
                "face {f:?} is on the boundary but should be interior"
            );
        }
    }
}

#[test]
fn degenerate_triangle_is_named() {
    let mut t = arm(8, 3);
    let tri = t.skin.triangles[5];
    let p = t.skin.positions[tri[0] as usize];
    t.skin.positions[tri[1] as usize] = p;
    t.muscle.positions[tri[1] as usize] = p;
    let err = TetLayerBuilder::new(t)
        .build()
        .expect_err("must fail")
        .to_string();
    assert!(err.contains("degenerate"), "{err}");
}

/// A tube too fine to build is refused before anything is allocated, with the field named
/// (building it would ask for a 96 GB allocation).
#[test]
fn oversized_tube_is_refused() {
    for (around, along) in [(100_000_000, 40), (usize::MAX / 2, 3), (1500, 300)] {
        let err = TubeParams {
            segments_around: around,
            segments_along: along,
            ..TubeParams::default()
        }
        .targets()
        .expect_err("must fail")
        .to_string();
        assert!(
            err.contains("segments") && err.contains("5,000,000"),
            "{err}"
        );
    }
    assert_eq!(
        TubeParams::MAX_TETS,
        5_000_000,
        "the error message quotes the cap"
    );
    // just under the cap (1,000 × 416 quads = 4,992,000 tets) the targets still build
    let ok = TubeParams {
        segments_around: 1000,
        segments_along: 416,
        ..TubeParams::default()
    };
    assert!(ok.targets().is_ok());
}

#[test]
fn mismatched_topology_is_named() {
    let mut t = arm(8, 3);
    t.muscle.triangles.swap(0, 1);
    let err = TetLayerBuilder::new(t)
        .build()
        .expect_err("must fail")
        .to_string();
    assert!(err.contains("triangle 0"), "{err}");
}

#[test]
fn region_limits_tets_and_fixes_the_rest() {
    let t = arm(32, 40);
    let mesh = TetLayerBuilder::new(t)
        .region(Region::Box {
            min: [-1.0, 0.10, -1.0],
            max: [1.0, 0.20, 1.0],
        })
        .build()
        .expect("build");
    assert!(mesh.tets.len() < 15_360 / 2 && !mesh.tets.is_empty());
    let body = SkinBody::new(mesh, TissueMaterial::default()).expect("body");
    assert!(body.free_vertex_count() > 0);
    for (i, p) in body.mesh.positions.iter().enumerate() {
        if p.y < 0.09 || p.y > 0.21 {
            assert!(
                body.inv_mass()[i] == 0.0,
                "vertex outside the region must be fixed"
            );
        }
    }
}

#[test]
fn rest_state_stays_at_rest() {
    let mesh = TetLayerBuilder::new(arm(16, 10)).build().expect("build");
    let mut body = SkinBody::new(mesh, TissueMaterial::default()).expect("body");
    let x0 = body.x.clone();
    for _ in 0..100 {
        body.step(1.0 / 60.0).expect("step");
    }
    let drift = body
        .x
        .iter()
        .zip(&x0)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(drift < 1e-12, "rest state moved by {drift}");
}

#[test]
fn eq5_volume_equals_summed_tets() {
    let mesh = TetLayerBuilder::new(arm(16, 10)).build().expect("build");
    let mut body = SkinBody::new(mesh, TissueMaterial::default()).expect("body");
    assert!(
        (body.total_volume() - body.summed_tet_volume()).abs()
            < 1e-12 * body.total_volume().abs().max(1.0)
    );
    // also after a deformation
    for (i, x) in body.x.iter_mut().enumerate() {
        *x += 0.002 * DVec3::new((i as f64).sin(), (i as f64 * 0.7).cos(), 0.3);
    }
    let (a, b) = (body.total_volume(), body.summed_tet_volume());
    assert!((a - b).abs() < 1e-12, "{a} vs {b}");
}

/// A free body (nothing fixed, no damping, uniform weights): internal forces conserve linear
/// and angular momentum.
#[test]
fn free_body_conserves_momentum() {
    let t = arm(12, 6);
    let mut mesh = TetLayerBuilder::new(t).build().expect("build");
    mesh.fixed.fill(false);
    let mat = TissueMaterial {
        edge_damping: 0.0,
        volume_damping: 0.0,
        global_damping: 0.0,
        global_volume_modulus_kpa: 0.0,
        disable_volume_constraint: true,
        ..TissueMaterial::default()
    };
    let mut body = SkinBody::new(mesh, mat).expect("body");
    body.set_solver(skin_sim::SkinSolverParams {
        linear: snug_numerics::implicit::LinearSolver::Cholesky,
        ..Default::default()
    });
    // deform and spin
    for (i, x) in body.x.iter_mut().enumerate() {
        *x += 0.003
            * DVec3::new(
                (i as f64 * 1.3).sin(),
                (i as f64 * 0.7).cos(),
                (i as f64).sin(),
            );
    }
    for i in 0..body.x.len() {
        body.v[i] = DVec3::new(0.1, -0.2, 0.05) + DVec3::Y.cross(body.x[i]) * 0.5;
    }
    let mom = |b: &SkinBody| -> (DVec3, DVec3) {
        let mut p = DVec3::ZERO;
        let mut l = DVec3::ZERO;
        for i in 0..b.x.len() {
            p += b.mass()[i] * b.v[i];
            l += b.mass()[i] * b.x[i].cross(b.v[i]);
        }
        (p, l)
    };
    let (p0, l0) = mom(&body);
    for _ in 0..20 {
        body.step(1.0 / 120.0).expect("step");
    }
    let (p1, l1) = mom(&body);
    assert!(
        (p1 - p0).length() < 1e-9 * p0.length().max(1e-9),
        "linear momentum {p0} -> {p1}"
    );
    // implicit Euler conserves linear momentum exactly; angular momentum up to O(h) per step
    // for the rotating body, so compare with a loose bound that still catches a torque bug.
    assert!(
        (l1 - l0).length() < 2e-2 * l0.length(),
        "angular momentum {l0} -> {l1}"
    );
}

/// Squeezing the arm with a radial band: volume change < 1 % with the constraint, more
/// without, no inverted tet.
#[test]
fn squeeze_preserves_volume_with_constraint() {
    let run = |constraint: bool| -> (f64, f64) {
        let mesh = TetLayerBuilder::new(arm(24, 24)).build().expect("build");
        let mat = TissueMaterial {
            disable_volume_constraint: !constraint,
            volume_range: skin_sim::VolumeRange {
                compression: 0.005,
                expansion: 0.005,
            },
            ..TissueMaterial::default()
        };
        let mut body = SkinBody::new(mesh, mat).expect("body");
        let ids = body.skin_vertex_ids();
        let v0 = body.total_volume();
        for _ in 0..120 {
            for &i in &ids {
                let p = body.x[i as usize];
                if (p.y - 0.15).abs() < 0.025 {
                    let radial = DVec3::new(p.x, 0.0, p.z).normalize_or_zero();
                    body.external_force[i as usize] = -2.0 * radial;
                }
            }
            body.step(1.0 / 60.0).expect("step");
        }
        let dv = (body.total_volume() - v0).abs() / v0;
        let min_ratio = body
            .tet_volume_ratios()
            .into_iter()
            .fold(f64::INFINITY, f64::min);
        (dv, min_ratio)
    };
    let (with, min_with) = run(true);
    let (without, _) = run(false);
    assert!(with < 0.01, "volume change with constraint {with}");
    assert!(min_with > 0.0, "inverted tet");
    assert!(
        without > 1.5 * with,
        "constraint should matter: {without} vs {with}"
    );
}

#[test]
fn makehuman_female_builds_with_repairs() {
    let dir = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/makehuman/female/"
    );
    let p = |f: &str| std::path::PathBuf::from(dir).join(f);
    let t =
        MorphTargets::from_obj(&p("layer1.obj"), &p("layer2.obj"), &p("skin.obj")).expect("read");
    let nt = t.skin.triangles.len();
    let mesh = TetLayerBuilder::new(t)
        .repair(RepairSettings::default())
        .build()
        .expect("build");
    let r = &mesh.repair;
    assert_eq!(mesh.tets.len(), 6 * (nt - r.dropped_prisms));
    assert!(
        r.dropped_prisms * 200 < nt,
        "at most 0.5 % slivers dropped: {r:?}"
    );
    assert!(r.changed_anything());
    assert!(r.clamped_muscle > 0 && r.max_muscle_outside > 0.01, "{r:?}");
    for tet in &mesh.tets {
        assert!(skin_sim::forces::tet_volume(&tet.map(|i| mesh.positions[i as usize])) > 0.0);
    }
    println!("{r:?}");
}

/// Stiff tissue at dt = 1/30 s: no blow-up over 10,000 steps while a load is switched on and
/// off every second.
#[test]
fn stiff_tissue_is_stable_at_30_hz_for_10000_steps() {
    let mesh = TetLayerBuilder::new(arm(10, 4)).build().expect("build");
    let mat = TissueMaterial {
        inner: skin_sim::LayerMaterial {
            youngs_modulus_kpa: 500.0,
            volume_modulus_kpa: 2000.0,
            density: 1050.0,
        },
        outer: skin_sim::LayerMaterial {
            youngs_modulus_kpa: 200.0,
            volume_modulus_kpa: 2000.0,
            density: 1050.0,
        },
        global_volume_modulus_kpa: 500.0,
        ..TissueMaterial::default()
    };
    let mut body = SkinBody::new(mesh, mat).expect("body");
    let ids = body.skin_vertex_ids();
    let mut worst: f64 = 0.0;
    for step in 0..10_000 {
        if (step / 30) % 2 == 0 {
            for &i in &ids {
                let p = body.x[i as usize];
                body.external_force[i as usize] =
                    -5.0 * DVec3::new(p.x, 0.0, p.z).normalize_or_zero();
            }
        }
        body.step(1.0 / 30.0).expect("no blow-up");
        if step % 100 == 0 {
            let d = body
                .x
                .iter()
                .zip(&body.mesh.positions)
                .map(|(a, b)| a.distance(*b))
                .fold(0.0, f64::max);
            worst = worst.max(d);
        }
    }
    assert!(worst < 0.02, "displacements stay bounded: {worst} m");
    assert!(
        body.tet_volume_ratios().iter().all(|&r| r > 0.0),
        "no inverted tet"
    );
}

#[test]
fn slab_builds_with_anchored_border_and_rejects_bad_depths() {
    let t = skin_sim::layers::slab(0.2, 4, 0.01, 0.03).expect("slab");
    assert_eq!(t.skin.positions.len(), 25);
    assert_eq!(
        t.anchored
            .iter()
            .collect::<std::collections::HashSet<_>>()
            .len(),
        16
    );
    let mesh = TetLayerBuilder::new(t).build().expect("mesh");
    assert_eq!(mesh.tets.len(), 6 * 32);
    let body = SkinBody::new(mesh, TissueMaterial::default()).expect("body");
    assert!((body.total_volume() - 0.2 * 0.2 * 0.03).abs() < 1e-12);
    assert_eq!(
        body.free_vertex_count(),
        2 * 9,
        "the 3 × 3 interior of layers 2 and 3"
    );
    assert!(skin_sim::layers::slab(0.2, 4, 0.03, 0.01).is_err());
}
