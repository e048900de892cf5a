//! One skin step (forces + implicit solve + geometric constraint) at dt = 1/60 on the paper's
//! bracelet arm (15,360 tets) and on a 40,722-tet torso-sized tube, squeezed by a band of
//! inward forces (0.5 N per skin vertex) as a bracelet would. Each case is also run with the
//! serial block-SSOR preconditioner (`*_ssor_serial`; the default is its bisected, two-thread
//! form) and with the sparse-Cholesky solver (`*_cholesky`) for comparison.
//!
//! `cargo bench --bench skin_step -- --warm-up-time 1 --measurement-time 3`

#[path = "common/skin_arm.rs"]
mod skin_arm;

use criterion::{Criterion, criterion_group, criterion_main};
use skin_arm::{body, cases, squeeze};
use skin_sim::SkinSolverParams;
use snug_numerics::implicit::LinearSolver;
use snug_numerics::solve::Preconditioner;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    for (name, params, y) in cases() {
        for tag in ["", "_ssor_serial", "_cholesky"] {
            let mut b = body(params.clone());
            match tag {
                "_cholesky" => b.set_solver(SkinSolverParams {
                    linear: LinearSolver::Cholesky,
                    ..SkinSolverParams::default()
                }),
                "_ssor_serial" => b.set_solver(SkinSolverParams {
                    preconditioner: Preconditioner::BlockSsor(skin_sim::SSOR_OMEGA),
                    ..SkinSolverParams::default()
                }),
                _ => {}
            }
            let ids = b.skin_vertex_ids();
            let label = format!("skin_step/{name}_{}{tag}", b.mesh.tets.len());
            let (mut fi, mut gc, mut it, mut n) = (0.0, 0.0, 0usize, 0usize);
            c.bench_function(&label, |bench| {
                bench.iter(|| {
                    squeeze(&mut b, &ids, y);
                    let s = b.step(1.0 / 60.0).expect("step");
                    fi += s.forces_integrator_seconds;
                    gc += s.geometric_constraint_seconds;
                    it += s.solver_iterations;
                    n += 1;
                    black_box(s)
                })
            });
            if n == 0 {
                continue; // filtered out
            }
            let n = n as f64;
            println!(
                "{label}: forces+integrator {:.2} ms, geometric constraint {:.2} ms, \
                 {:.0} CG iterations (means over {n} steps)",
                1e3 * fi / n,
                1e3 * gc / n,
                it as f64 / n
            );
        }
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
