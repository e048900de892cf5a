//! Times `Cloth::step` on the skirt of `benches/cloth_step.rs`, for profiling (e.g. under
//! `perf record`): `cargo run --release -p cloth-sim --example step_profile -- [RESOLUTION]
//! [cg|cholesky] [STEPS]` (defaults: 0.0165 m ≈ 2,176 vertices, Cholesky, 200 steps; 0.0074 m
//! gives the 10,350-vertex skirt).
//!
//! Prints the step's mean, median and first times, and the minimum and median of its two
//! parts from `ClothStepStats`: the force kernels with the assembly of the implicit system,
//! and the linear solve. The first part is a floor of any implicit step of this model,
//! whatever solves the system.

#[path = "../benches/common/bench_skirt.rs"]
mod bench_skirt;
use bench_skirt::bench_skirt;
use cloth_sim::{CgSettings, LinearSolver};
use std::time::Instant;

fn min_median(mut t: Vec<f64>) -> (f64, f64) {
    t.sort_by(f64::total_cmp);
    (t[0], t[t.len() / 2])
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let res: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(0.0165);
    let solver = match args.get(2).map(String::as_str) {
        Some("cg") => LinearSolver::Cg(CgSettings {
            tolerance: 1e-4,
            max_iterations: 200,
            absolute_tolerance: 0.0,
        }),
        _ => LinearSolver::Cholesky,
    };
    let steps: usize = args
        .get(3)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200)
        .max(1);
    let mut c = bench_skirt(res, solver);
    let mut times = Vec::with_capacity(steps);
    let (mut assembly, mut solve) = (Vec::with_capacity(steps), Vec::with_capacity(steps));
    let mut its = 0;
    for _ in 0..steps {
        let t = Instant::now();
        let s = c.step(1.0 / 60.0).expect("step");
        times.push(t.elapsed().as_secs_f64() * 1e3);
        assembly.push(s.assembly_seconds * 1e3);
        solve.push(s.solve_seconds * 1e3);
        its += s.iterations;
    }
    let n = times.len() as f64;
    let mean = times.iter().sum::<f64>() / n;
    let first = times[0];
    let (_, median) = min_median(times);
    println!(
        "{} vertices: mean {mean:.3} ms, median {median:.3} ms, first {first:.3} ms, mean it {:.1}, KE {:.3e}, max strain {:.3e}",
        c.vertex_count(),
        its as f64 / n,
        c.kinetic_energy(),
        c.max_strain()
    );
    for (name, t) in [("forces + assembly", assembly), ("solve", solve)] {
        let (lo, med) = min_median(t);
        println!("  {name:>17}: min {lo:.3} ms, median {med:.3} ms");
    }
}
