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
use rayon::prelude::*;
use std::hint::black_box;

const RADIUS: f64 = 0.04;
const LENGTH: f64 = 0.30;
const AROUND: usize = 32;
const ALONG: usize = 30;
const CAP_BANDS: usize = 5;
const POINTS: usize = 20_000;

/// Capsule along z: cylinder `0 ≤ z ≤ LENGTH` with hemispherical caps, outward CCW.
fn capsule() -> (Vec<DVec3>, Vec<[u32; 3]>) {
    // Ring profile (z, ρ) from the bottom cap to the top cap, poles excluded.
    let mut rings = Vec::new();
    for i in 1..CAP_BANDS {
        let phi = std::f64::consts::FRAC_PI_2 * (1.0 - i as f64 / CAP_BANDS as f64);
        rings.push((-RADIUS * phi.sin(), RADIUS * phi.cos()));
    }
    for j in 0..=ALONG {
        rings.push((LENGTH * j as f64 / ALONG as f64, RADIUS));
    }
    for i in (1..CAP_BANDS).rev() {
        let phi = std::f64::consts::FRAC_PI_2 * (1.0 - i as f64 / CAP_BANDS as f64);
        rings.push((LENGTH + RADIUS * phi.sin(), RADIUS * phi.cos()));
    }
    let mut p = Vec::new();
    for &(z, rho) in &rings {
        for i in 0..AROUND {
            let th = std::f64::consts::TAU * i as f64 / AROUND as f64;
            p.push(DVec3::new(rho * th.cos(), rho * th.sin(), z));
        }
    }
    let bottom = p.len() as u32;
    p.push(DVec3::new(0.0, 0.0, -RADIUS));
    let top = p.len() as u32;
    p.push(DVec3::new(0.0, 0.0, LENGTH + RADIUS));
    let id = |r: usize, i: usize| (r * AROUND + i % AROUND) as u32;
    let mut t = Vec::new();
    for r in 0..rings.len() - 1 {
        for i in 0..AROUND {
            let (a, b, c, d) = (id(r, i), id(r, i + 1), id(r + 1, i + 1), id(r + 1, i));
            t.push([a, b, c]);
            t.push([a, c, d]);
        }
    }
    let last = rings.len() - 1;
    for i in 0..AROUND {
        t.push([bottom, id(0, i + 1), id(0, i)]);
        t.push([top, id(last, i), id(last, i + 1)]);
    }
    (p, t)
}

/// splitmix64 in [0, 1).
fn next_unit(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

fn band_points(p: &[DVec3], t: &[[u32; 3]], band: PrismBand, n: usize) -> Vec<DVec3> {
    let mut s = 42u64;
    (0..n)
        .map(|_| {
            let tri = t[((next_unit(&mut s) * t.len() as f64) as usize).min(t.len() - 1)];
            let [a, b, c] = tri.map(|v| p[v as usize]);
            let (mut u, mut v) = (next_unit(&mut s), next_unit(&mut s));
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            let n = (b - a).cross(c - a).normalize();
            let h = -band.d_in + (band.d_in + band.d_out) * next_unit(&mut s);
            a + u * (b - a) + v * (c - a) + h * n
        })
        .collect()
}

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
    g.bench_function("dph refit + query_batch 20k", |b| {
        b.iter(|| {
            dph.refit(black_box(&positions)).expect("refit");
            dph.query_batch(black_box(&points), &mut out);
            black_box(&out);
        });
    });
    g.bench_function("dph refit only", |b| {
        b.iter(|| dph.refit(black_box(&positions)).expect("refit"));
    });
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
