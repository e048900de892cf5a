//! One implicit cloth step at dt = 1/60 s for a ~2,000- and a ~10,000-vertex skirt (cotton,
//! pinned at four waist points), with warm-started CG and with sparse Cholesky.

#[path = "common/bench_skirt.rs"]
mod bench_skirt;
use bench_skirt::bench_skirt;
use cloth_sim::{CgSettings, Cloth, LinearSolver};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn skirt(resolution: f64, solver: LinearSolver) -> Cloth {
    let mut c = bench_skirt(resolution, solver);
    for _ in 0..10 {
        c.step(1.0 / 60.0).expect("warm-up");
    }
    c
}

fn bench(c: &mut Criterion) {
    let cg = LinearSolver::Cg(CgSettings {
        tolerance: 1e-4,
        max_iterations: 200,
        absolute_tolerance: 0.0,
    });
    for (label, res) in [("2k", 0.0165), ("10k", 0.0074)] {
        for (sname, solver) in [("cg", cg), ("cholesky", LinearSolver::Cholesky)] {
            let mut cloth = skirt(res, solver);
            let name = format!("step_{label}_{}v_{sname}", cloth.vertex_count());
            c.bench_function(&name, |b| {
                b.iter(|| black_box(cloth.step(1.0 / 60.0).expect("step")));
            });
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).warm_up_time(std::time::Duration::from_secs(1))
        .measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
