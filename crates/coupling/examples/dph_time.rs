//! Timing of the DPH bench scene without criterion: the minimum and median over many
//! repetitions of refit + `query_batch` (20k points), refit alone and serial queries. The
//! minimum is robust to the preemption of a loaded machine.
//!
//! Two more lines measure the floor of the per-point work with this design: with every
//! point's answer triangle already known (points ordered by it), `Dph::closest_from` (the
//! exact closest point, the one-ring refinement and the sign: what a query still does once it
//! has found its prism) and the exact closest point alone, both on the rayon pool like
//! `query_batch`. Whatever locates the prisms comes on top of these and of the refit.
//!
//! `cargo run --release -p coupling --example dph_time [reps]`

#![allow(missing_docs)]

use coupling::dph::{Dph, PrismBand};
use glam::DVec3;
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
    let known = known_answers(&dph, &points);
    let corners: Vec<[DVec3; 3]> = triangles
        .iter()
        .map(|t| t.map(|i| positions[i as usize]))
        .collect();
    let mut floor_out = vec![None; known.len()];
    let mut closest_out = vec![DVec3::ZERO; known.len()];
    let (mut both, mut refit, mut serial) = (Vec::new(), Vec::new(), Vec::new());
    let (mut floor, mut closest) = (Vec::new(), Vec::new());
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
        floor_closest_from(&dph, &known, &mut floor_out);
        black_box(&floor_out);
        let t4 = Instant::now();
        floor_closest_point(&corners, &known, &mut closest_out);
        black_box(&closest_out);
        let t5 = Instant::now();
        both.push((t1 - t0).as_secs_f64() * 1e3);
        refit.push((t2 - t1).as_secs_f64() * 1e3);
        serial.push((t3 - t2).as_secs_f64() * 1e3);
        floor.push((t4 - t3).as_secs_f64() * 1e3);
        closest.push((t5 - t4).as_secs_f64() * 1e3);
    }
    let misses = out.iter().filter(|o| o.is_none()).count();
    for (name, t) in [
        ("refit + query_batch 20k", both),
        ("refit", refit),
        ("query serial 20k", serial),
        ("floor: closest_from known", floor),
        ("floor: closest point only", closest),
    ] {
        let (min, med) = stats(t);
        println!("{name:>26}: min {min:.3} ms, median {med:.3} ms");
    }
    println!(
        "{} triangles, {} nodes, {misses} points without a hit; the floor lines run {} points \
         on {} threads",
        triangles.len(),
        dph.node_count(),
        known.len(),
        snug_numerics::par::current_num_threads()
    );
}
