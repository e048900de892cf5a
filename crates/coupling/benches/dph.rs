//! DPH benchmark on the "bracelet arm": a capsule skin (radius 4 cm, cylinder 30 cm,
//! ~2,500 triangles), band ±5 mm, 20,000 seeded query points inside the band.
//! Compares refit + `query_batch` with brute force and parry3d-f64's `TriMesh` projection.

#![allow(missing_docs)]

use coupling::dph::{Dph, PrismBand, brute_force_closest, closest_point_on_triangle};
use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;
use parry3d_f64::math::Vector as PVec;
use parry3d_f64::query::{PointQuery, PointQueryWithLocation};
use parry3d_f64::shape::TriMesh as ParryTriMesh;
use snug_numerics::par::prelude::*;
use std::hint::black_box;

#[path = "common/dph_scene.rs"]
mod dph_scene;
use dph_scene::*;

fn pv(p: DVec3) -> PVec {
    PVec::new(p.x, p.y, p.z)
}

fn bench(c: &mut Criterion) {
    let (positions, triangles) = capsule();
    let band = PrismBand::new(0.005, 0.005).expect("band");
    let mut dph = Dph::build(&positions, &triangles, band).expect("build");
    assert_eq!(dph.boundary_edge_count(), 0, "capsule must be closed");
    dph.validate().expect("valid");
    let points = band_points(&positions, &triangles, band, POINTS);
    let parry = ParryTriMesh::new(
        positions.iter().map(|&p| pv(p)).collect(),
        triangles.clone(),
    )
    .expect("parry trimesh");

    // Setup check: DPH and parry agree on the closest distance, and DPH with brute force.
    // Where the two pick different triangles, the distances to both must tie (a shared
    // edge or vertex is closest).
    let mut out = Vec::with_capacity(POINTS);
    dph.query_batch(&points, &mut out);
    let mut other_triangle = 0;
    for (i, (p, hit)) in points.iter().zip(&out).enumerate() {
        let hit = hit.expect("every sample is inside the band");
        let (proj, (tri, _)) = parry.project_local_point_and_get_location(pv(*p), false);
        let d_parry = (proj.point - pv(*p)).length();
        assert!(
            (hit.signed_distance.abs() - d_parry).abs() < 1e-9,
            "point {i}: dph {} vs parry {d_parry}",
            hit.signed_distance
        );
        if tri != hit.triangle {
            other_triangle += 1;
            let [a, b, c] = triangles[tri as usize].map(|v| positions[v as usize]);
            let d = (closest_point_on_triangle(*p, a, b, c).point - *p).length();
            assert!(
                (d - d_parry).abs() < 1e-9,
                "point {i}: parry's triangle is not a tie"
            );
        }
        if i % 20 == 0 {
            let bf = brute_force_closest(&positions, &triangles, *p).expect("bf");
            assert!((bf.signed_distance - hit.signed_distance).abs() < 1e-9);
        }
    }
    println!(
        "bracelet arm: {} triangles, {} nodes, {} query points; DPH and parry agree on every \
         distance (1e-9) and pick the same triangle except at {other_triangle} exact ties",
        triangles.len(),
        dph.node_count(),
        points.len()
    );

    let mut g = c.benchmark_group("dph bracelet arm");
    // Every vertex moves between two refits (dph_scene::refit_frames).
    let frames = refit_frames(&positions);
    let mut k = 0;
    g.bench_function("dph refit + query_batch 20k", |b| {
        b.iter(|| {
            k ^= 1;
            dph.refit(black_box(&frames[k])).expect("refit");
            dph.query_batch(black_box(&points), &mut out);
            black_box(&out);
        });
    });
    g.bench_function("dph refit only", |b| {
        b.iter(|| {
            k ^= 1;
            dph.refit(black_box(&frames[k])).expect("refit")
        });
    });
    dph.refit(&positions).expect("refit");
    g.bench_function("dph query serial 20k", |b| {
        b.iter(|| {
            for p in &points {
                black_box(dph.query(*p));
            }
        });
    });
    let mut sorted = points.clone();
    let lo = dph.bounds().min;
    let key = |p: &DVec3| {
        let q = ((*p - lo) / 0.004).as_uvec3();
        (q.z, q.y, q.x)
    };
    sorted.sort_by_key(key);
    g.bench_function(
        "dph query serial 20k, points presorted in 4 mm cells",
        |b| {
            b.iter(|| {
                for p in &sorted {
                    black_box(dph.query(*p));
                }
            });
        },
    );
    // The floor of this design: the per-point work left once every point's answer triangle
    // is known (points ordered by it): `closest_from` (exact closest point, one-ring, sign,
    // the hit written out), and the exact closest point alone. Locating the prisms and the
    // refit come on top.
    let known = known_answers(&dph, &points);
    let mut floor_out = vec![None; known.len()];
    g.bench_function("floor: closest_from the known triangle 20k (rayon)", |b| {
        b.iter(|| {
            floor_closest_from(&dph, &known, &mut floor_out);
            black_box(&floor_out);
        });
    });
    let corners: Vec<[DVec3; 3]> = triangles
        .iter()
        .map(|t| t.map(|i| positions[i as usize]))
        .collect();
    let mut closest_out = vec![DVec3::ZERO; known.len()];
    g.bench_function("floor: exact closest point only 20k (rayon)", |b| {
        b.iter(|| {
            floor_closest_point(&corners, &known, &mut closest_out);
            black_box(&closest_out);
        });
    });
    let subset = &points[..1000];
    g.bench_function("brute force 1k (rayon)", |b| {
        b.iter(|| {
            let r: Vec<_> = subset
                .par_iter()
                .map(|&p| brute_force_closest(&positions, &triangles, p))
                .collect();
            black_box(r);
        });
    });
    let ppoints: Vec<PVec> = points.iter().map(|&p| pv(p)).collect();
    let mut pout = vec![PVec::ZERO; POINTS];
    g.bench_function("parry3d-f64 project_local_point 20k (rayon)", |b| {
        b.iter(|| {
            pout.par_iter_mut()
                .zip(ppoints.par_iter())
                .with_min_len(512)
                .for_each(|(o, &p)| *o = parry.project_local_point(p, false).point);
            black_box(&pout);
        });
    });
    g.bench_function("parry3d-f64 project_local_point 20k serial", |b| {
        b.iter(|| {
            for &p in &ppoints {
                black_box(parry.project_local_point(p, false));
            }
        });
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
