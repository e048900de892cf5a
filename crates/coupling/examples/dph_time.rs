//! Timing of the DPH bench scene without criterion: the minimum and median over many
//! repetitions of refit + `query_batch` (20k points), refit alone and serial queries. The
//! minimum is robust to the preemption of a loaded machine.
//!
//! `cargo run --release -p coupling --example dph_time [reps]`

#![allow(missing_docs)]

use coupling::dph::{Dph, PrismBand};
use std::hint::black_box;
use std::time::Instant;

#[path = "../benches/common/dph_scene.rs"]
mod dph_scene;
use dph_scene::*;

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
    // Every vertex moves between two refits (dph_scene::refit_frames).
    let frames = refit_frames(&positions);
    for _ in 0..reps {
        let t0 = Instant::now();
        dph.refit(black_box(&frames[1])).expect("refit");
        dph.query_batch(black_box(&points), &mut out);
        black_box(&out);
        let t1 = Instant::now();
        dph.refit(black_box(&frames[0])).expect("refit");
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
