//! Timing of the DPH bench scene without criterion: the minimum and median over many
//! repetitions of refit + `query_batch` (20k points), refit alone and serial queries. The
//! minimum is robust to the preemption of a loaded machine.
//!
//! `cargo run --release -p coupling --example dph_time [reps]`

#![allow(missing_docs)]

use coupling::dph::{Dph, PrismBand};
use glam::DVec3;
use std::hint::black_box;
use std::time::Instant;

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

fn stats(mut t: Vec<f64>) -> (f64, f64) {
    t.sort_by(f64::total_cmp);
    (t[0], t[t.len() / 2])
}

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let (positions, triangles) = capsule();
    let band = PrismBand::new(0.005, 0.005).expect("band");
    let mut dph = Dph::build(&positions, &triangles, band).expect("build");
    let points = band_points(&positions, &triangles, band, POINTS);
    let mut out = Vec::with_capacity(POINTS);
    let (mut both, mut refit, mut serial) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..reps {
        let t0 = Instant::now();
        dph.refit(black_box(&positions)).expect("refit");
        dph.query_batch(black_box(&points), &mut out);
        black_box(&out);
        let t1 = Instant::now();
        dph.refit(black_box(&positions)).expect("refit");
        let t2 = Instant::now();
        for p in &points {
            black_box(dph.query(*p));
        }
        let t3 = Instant::now();
        both.push((t1 - t0).as_secs_f64() * 1e3);
        refit.push((t2 - t1).as_secs_f64() * 1e3);
        serial.push((t3 - t2).as_secs_f64() * 1e3);
    }
    let misses = out.iter().filter(|o| o.is_none()).count();
    for (name, t) in [
        ("refit + query_batch 20k", both),
        ("refit", refit),
        ("query serial 20k", serial),
    ] {
        let (min, med) = stats(t);
        println!("{name:>24}: min {min:.3} ms, median {med:.3} ms");
    }
    println!(
        "{} triangles, {} nodes, {misses} points without a hit",
        triangles.len(),
        dph.node_count()
    );
}
