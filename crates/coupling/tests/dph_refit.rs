//! Regression: refitting the DPH to unchanged positions must not change any query answer
//! (found on an elliptic torso, where a stale inner box after refit made the band cloth collide
//! with the skin from the first coupled step).

use coupling::{Dph, PrismBand};
use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use skin_sim::layers::TubeParams;

#[test]
fn refit_to_same_positions_changes_nothing() {
    let t = TubeParams {
        skin_semi_axes: [0.14, 0.10],
        length: 0.3,
        segments_around: 64,
        segments_along: 24,
        ..TubeParams::default()
    }
    .targets()
    .expect("tube");
    let (x, tris) = (t.skin.positions, t.skin.triangles);
    let band = PrismBand::new(0.01, 0.02).expect("band");
    let fresh = Dph::build(&x, &tris, band).expect("build");
    let mut refit = Dph::build(&x, &tris, band).expect("build");
    refit.refit(&x).expect("refit");
    refit.validate().expect("valid after refit");
    let mut rng = Pcg64::seed_from_u64(7);
    let mut rnd = || rng.random_range(0.0..1.0);
    for _ in 0..20_000 {
        let th = rnd() * std::f64::consts::TAU;
        let s = 0.9 + 0.4 * rnd();
        let p = DVec3::new(0.14 * s * th.cos(), 0.3 * rnd(), 0.10 * s * th.sin());
        assert_eq!(fresh.query(p), refit.query(p), "at {p}");
    }
}

#[test]
fn refit_on_tissue_skin_changes_nothing() {
    use skin_sim::{SkinBody, TetLayerBuilder, TissueMaterial};
    let t = TubeParams {
        skin_semi_axes: [0.14, 0.10],
        length: 0.3,
        segments_around: 64,
        segments_along: 24,
        ..TubeParams::default()
    }
    .targets()
    .expect("tube");
    let mesh = TetLayerBuilder::new(t)
        .region(skin_sim::Region::Box {
            min: [-1.0, 0.07, -1.0],
            max: [1.0, 0.23, 1.0],
        })
        .build()
        .expect("mesh");
    let body = SkinBody::new(mesh, TissueMaterial::default()).expect("body");
    let x: Vec<DVec3> = body
        .skin_vertex_ids()
        .iter()
        .map(|&i| body.x[i as usize])
        .collect();
    let tris = body.skin_triangles().to_vec();
    let band = PrismBand::new(0.01, 0.02).expect("band");
    let fresh = Dph::build(&x, &tris, band).expect("build");
    let mut refit = Dph::build(&x, &tris, band).expect("build");
    refit.refit(&x).expect("refit");
    let mut n_diff = 0;
    let mut pts = Vec::new();
    for k in 0..20_000 {
        let th = k as f64 * 0.000_314_159 * 20.0;
        let s = 1.05 + 0.3 * ((k * 7919) % 1000) as f64 / 1000.0;
        let p = DVec3::new(
            0.14 * s * th.cos(),
            0.15 + 0.05 * (th * 3.0).sin(),
            0.10 * s * th.sin(),
        );
        pts.push(p);
        if fresh.query(p) != refit.query(p) {
            n_diff += 1;
        }
    }
    assert_eq!(n_diff, 0);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    fresh.query_batch(&pts, &mut a);
    refit.query_batch(&pts, &mut b);
    let hits = a.iter().filter(|h| h.is_some()).count();
    let close = a
        .iter()
        .flatten()
        .filter(|h| h.signed_distance < 0.001)
        .count();
    println!("hits {hits}, close {close}");
    assert_eq!(a, b);
}
