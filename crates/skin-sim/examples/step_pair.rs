//! Steps two identical bodies of the skin bench (`benches/common/skin_arm.rs`) alternately in
//! one process, each with its own CG preconditioner, and prints per-phase min / median / mean
//! for each. Each step of one body runs right after a step of the other, so both see the same
//! machine: on a VM whose speed drifts within seconds this compares two settings far more
//! closely than two runs one after the other.
//!
//! `cargo run --release -p skin-sim --example step_pair -- [arm|torso] [STEPS] [A] [B]`, where
//! `A` and `B` are `bisected` (the default preconditioner), `serial` (plain block SSOR) or
//! `jacobi`, each optionally followed by `:ω` (for
//! example `bisected:1.3`). Defaults: arm, 300 steps, `serial` against `bisected`. The first
//! 50 steps of each body (the squeeze settling in) are not counted.

#[path = "../../../benches/common/skin_arm.rs"]
mod skin_arm;
use skin_arm::{body, cases, squeeze};
use snug_numerics::solve::Preconditioner;

/// Steps of each body left out of the statistics.
const SETTLE: usize = 50;

fn preconditioner(spec: &str) -> Result<Preconditioner, String> {
    let (name, omega) = match spec.split_once(':') {
        Some((n, w)) => (
            n,
            w.parse::<f64>()
                .map_err(|_| format!("`{w}` in `{spec}` is not a relaxation factor"))?,
        ),
        None => (spec, skin_sim::SSOR_OMEGA),
    };
    match name {
        "bisected" => Ok(Preconditioner::BlockSsorBisected(omega)),
        "serial" => Ok(Preconditioner::BlockSsor(omega)),
        "jacobi" => Ok(Preconditioner::BlockJacobi),
        _ => Err(format!(
            "unknown preconditioner `{name}`: use bisected, serial or jacobi"
        )),
    }
}

/// (min, median, mean) of `v`, which it sorts.
fn summary(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let n = v.len().max(1);
    let mean = v.iter().sum::<f64>() / n as f64;
    (
        v.first().copied().unwrap_or(0.0),
        v.get(v.len() / 2).copied().unwrap_or(0.0),
        mean,
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = usize::from(args.get(1).map(String::as_str) == Some("torso"));
    let steps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(300);
    let specs = [
        args.get(3).map_or("serial", String::as_str),
        args.get(4).map_or("bisected", String::as_str),
    ];
    let pre = match specs.map(preconditioner) {
        [Ok(a), Ok(b)] => [a, b],
        [Err(e), _] | [_, Err(e)] => {
            eprintln!("step_pair: {e}");
            std::process::exit(2);
        }
    };
    let (name, params, y) = cases()[which].clone();
    let mut bodies = [body(params.clone()), body(params)];
    for (b, p) in bodies.iter_mut().zip(pre) {
        b.set_solver(skin_sim::SkinSolverParams {
            preconditioner: p,
            ..Default::default()
        });
    }
    let ids = bodies[0].skin_vertex_ids();
    // per body: solve, assembly, constraint, step wall (ms); CG iterations
    let mut times: [[Vec<f64>; 4]; 2] = Default::default();
    let mut iterations = [0usize; 2];
    for k in 0..steps + SETTLE {
        for (v, b) in bodies.iter_mut().enumerate() {
            squeeze(b, &ids, y);
            let start = std::time::Instant::now();
            let s = b.step(1.0 / 60.0).expect("step");
            let wall = start.elapsed().as_secs_f64();
            if k < SETTLE {
                continue;
            }
            iterations[v] += s.solver_iterations;
            let t = [
                s.solve_seconds,
                s.assembly_seconds,
                s.geometric_constraint_seconds,
                wall,
            ];
            for (series, t) in times[v].iter_mut().zip(t) {
                series.push(t * 1e3);
            }
        }
    }
    println!(
        "{name}, {} tets, {steps} steps each after {SETTLE}, alternated; ms min / median / mean:",
        bodies[0].mesh.tets.len()
    );
    for v in 0..2 {
        let cells: Vec<String> = times[v]
            .iter_mut()
            .zip(["solve", "assembly", "constraint", "step"])
            .map(|(series, label)| {
                let (lo, mid, mean) = summary(series);
                format!("{label} {lo:.3} / {mid:.3} / {mean:.3}")
            })
            .collect();
        println!(
            "  {:<16} CG {:.2} | {}",
            specs[v],
            iterations[v] as f64 / steps.max(1) as f64,
            cells.join(" | ")
        );
    }
}
