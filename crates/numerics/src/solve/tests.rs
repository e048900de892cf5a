//! Tests of the solvers and preconditioners, and the test systems other modules share.

use super::*;
use crate::sparse::BlockPattern;
use glam::{DMat3, DVec3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use std::sync::Arc;

/// A random SPD block matrix on a chain pattern.
fn spd(n: usize) -> BlockMatrix {
    spd_with(n, 1)
}

/// A 3,000-row SPD strip (large enough for the bisected halves to run in parallel), its
/// right-hand side and every 11th row constrained.
#[cfg(feature = "parallel")]
fn strip_system() -> (usize, BlockMatrix, Vec<DVec3>, Vec<bool>) {
    let n = 3000;
    let b = (0..n)
        .map(|i| DVec3::new((i % 13) as f64, 1.0, -0.5))
        .collect();
    let c = (0..n).map(|i| i % 11 == 0).collect();
    (n, spd_with(n, 40), b, c)
}

/// The bisected SSOR gives bit-identical results on one and two rayon threads (the
/// system is large enough for its halves to run in parallel), and about as many iterations
/// as plain SSOR.
#[cfg(feature = "parallel")]
#[test]
fn bisected_ssor_is_thread_count_independent() {
    let (n, a, b, c) = strip_system();
    let settings = CgSettings {
        tolerance: 1e-8,
        max_iterations: 1000,
        absolute_tolerance: 0.0,
    };
    let run = |threads: usize, pre: Preconditioner| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            let mut x = vec![DVec3::ZERO; n];
            let mut ws = CgWorkspace::default();
            let info = solve_pcg_with(&a, &b, &c, &mut x, &settings, pre, &mut ws).expect("pcg");
            (x, info.iterations)
        })
    };
    let pre = Preconditioner::BlockSsorBisected(1.0);
    let (x1, it1) = run(1, pre);
    let (x2, i2) = run(2, pre);
    assert_eq!(it1, i2);
    assert!(
        x1.iter()
            .zip(&x2)
            .all(|(p, q)| p.to_array() == q.to_array())
    );
    let (_, plain) = run(2, Preconditioner::BlockSsor(1.0));
    // exact SSOR in the separator ordering: 24 iterations here, as many as plain SSOR in
    // the natural one (dropping the coupling between the halves instead took 34)
    assert!(
        it1 <= plain + plain / 10 + 1,
        "bisected {it1} vs plain {plain}"
    );
}

/// The bisected solve's hand-offs between its two threads, many times over on two
/// threads: every run gives the one-thread run's bits and a small true residual (a
/// hand-off read before it is written would show in either).
#[cfg(feature = "parallel")]
#[test]
fn bisected_ssor_hand_offs_hold_over_many_runs() {
    let (n, a, b, c) = strip_system();
    let settings = CgSettings {
        tolerance: 1e-10,
        max_iterations: 1000,
        absolute_tolerance: 0.0,
    };
    let pre = Preconditioner::BlockSsorBisected(1.4);
    let solve = |threads: usize, runs: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            (0..runs)
                .map(|_| {
                    let mut x = vec![DVec3::ZERO; n];
                    let mut ws = CgWorkspace::default();
                    solve_pcg_with(&a, &b, &c, &mut x, &settings, pre, &mut ws).expect("pcg");
                    x
                })
                .collect::<Vec<_>>()
        })
    };
    let one = solve(1, 1).pop().expect("run");
    let bn = b.iter().map(|v| v.length_squared()).sum::<f64>().sqrt();
    assert!(residual(&a, &b, &one, &c) <= 1e-8 * bn);
    for x in solve(2, 30) {
        assert!(
            x.iter()
                .zip(&one)
                .all(|(p, q)| p.to_array() == q.to_array())
        );
    }
}

/// A matrix graph of two separate chains: the bisection may find no separator, and the
/// bisected solve still solves the system (against the exact answer).
#[test]
fn bisected_ssor_solves_a_disconnected_system() {
    let n = 2400;
    let pairs: Vec<(u32, u32)> = (0..n as u32 - 1)
        .filter(|&i| i + 1 != n as u32 / 2)
        .map(|i| (i, i + 1))
        .collect();
    let p = Arc::new(BlockPattern::symmetric(n, pairs.iter().copied()));
    let mut a = BlockMatrix::zeros(p.clone());
    for &(i, j) in &pairs {
        let k = DMat3::from_diagonal(DVec3::new(3.0, 2.0, 1.0));
        a.add(p.diag_slot(i as usize), k);
        a.add(p.diag_slot(j as usize), k);
        a.add(p.slot(i, j).expect("off"), -k);
        a.add(p.slot(j, i).expect("off"), -k);
    }
    for i in 0..n {
        a.add(p.diag_slot(i), DMat3::IDENTITY * 0.1);
    }
    let b: Vec<DVec3> = (0..n)
        .map(|i| DVec3::new(1.0, (i % 7) as f64, -1.0))
        .collect();
    let c = vec![false; n];
    let settings = CgSettings {
        tolerance: 1e-10,
        max_iterations: 5000,
        absolute_tolerance: 0.0,
    };
    let mut x = vec![DVec3::ZERO; n];
    let mut ws = CgWorkspace::default();
    solve_pcg_with(
        &a,
        &b,
        &c,
        &mut x,
        &settings,
        Preconditioner::BlockSsorBisected(1.4),
        &mut ws,
    )
    .expect("pcg");
    let bn = b.iter().map(|v| v.length_squared()).sum::<f64>().sqrt();
    assert!(residual(&a, &b, &x, &c) <= 1e-8 * bn);
}

/// A seeded generator of uniform numbers in `[−0.5, 0.5)` (PCG) for the tests.
pub(crate) fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut rng = Pcg64::seed_from_u64(seed);
    move || rng.random_range(-0.5..0.5)
}

/// A random SPD block matrix coupling `i` to `i + 1` and `i + stride` (a strip of width
/// `stride`; large enough `n` exercises the parallel vector kernels).
pub(crate) fn spd_with(n: usize, stride: usize) -> BlockMatrix {
    let edges: Vec<(u32, u32)> = (0..n)
        .flat_map(|i| [(i, i + 1), (i, i + stride)])
        .filter(|&(i, j)| j < n && i != j)
        .map(|(i, j)| (i as u32, j as u32))
        .collect();
    let p = Arc::new(BlockPattern::symmetric(n, edges.iter().copied()));
    let mut a = BlockMatrix::zeros(p.clone());
    let mut rnd = uniform(12345);
    // A = Σ_edges Bᵀ B style: add k·[I −I; −I I] with random symmetric PSD k, plus diag.
    for &(ii, jj) in &edges {
        let g = DMat3::from_cols_array(&std::array::from_fn(|_| rnd()));
        let k = 30.0 * g * g.transpose();
        a.add(p.slot(ii, ii).expect("diag"), k);
        a.add(p.slot(jj, jj).expect("diag"), k);
        a.add(p.slot(ii, jj).expect("off"), -k);
        a.add(p.slot(jj, ii).expect("off"), -k);
    }
    for i in 0..n {
        a.add(p.diag_slot(i), DMat3::IDENTITY * (0.5 + rnd().abs()));
    }
    a
}

fn residual(a: &BlockMatrix, b: &[DVec3], x: &[DVec3], c: &[bool]) -> f64 {
    let mut y = vec![DVec3::ZERO; x.len()];
    a.mul_vec(x, &mut y);
    (0..x.len())
        .filter(|&i| !c[i])
        .map(|i| (y[i] - b[i]).length_squared())
        .sum::<f64>()
        .sqrt()
}

#[test]
fn pcg_and_cholesky_agree_with_constraints() {
    for (n, stride) in [(40, 1), (300, 7), (3000, 40)] {
        agree(n, stride);
    }
}

fn agree(n: usize, stride: usize) {
    let a = spd_with(n, stride);
    let b: Vec<DVec3> = (0..n).map(|i| DVec3::new(i as f64, 1.0, -0.5)).collect();
    let c: Vec<bool> = (0..n).map(|i| i % 7 == 0).collect();
    let z: Vec<DVec3> = (0..n)
        .map(|i| if c[i] { DVec3::splat(0.3) } else { DVec3::ZERO })
        .collect();
    let settings = CgSettings {
        tolerance: 1e-12,
        max_iterations: 1000,
        absolute_tolerance: 0.0,
    };
    let mut x2 = z.clone();
    let mut ch = CholeskySolver::new(a.pattern.clone(), &c).expect("sym");
    ch.solve(&a, &b, &mut x2).expect("llt");
    let bn = b.iter().map(|v| v.length_squared()).sum::<f64>().sqrt();
    assert!(residual(&a, &b, &x2, &c) < 1e-10 * bn);
    for pre in [
        Preconditioner::BlockJacobi,
        Preconditioner::BlockSsor(1.0),
        Preconditioner::BlockSsor(1.4),
        Preconditioner::BlockSsorBisected(1.0),
        Preconditioner::BlockSsorBisected(1.4),
    ] {
        // from zero and from a warm start
        for warm in [0.0, 0.1] {
            let mut x1: Vec<DVec3> = (0..n)
                .map(|i| if c[i] { z[i] } else { warm * DVec3::ONE })
                .collect();
            let mut ws = CgWorkspace::default();
            let info = solve_pcg_with(&a, &b, &c, &mut x1, &settings, pre, &mut ws).expect("pcg");
            let res = residual(&a, &b, &x1, &c);
            assert!(res < 1e-10 * bn, "{pre:?} {info:?} {res}");
            for i in 0..n {
                assert!((x1[i] - x2[i]).length() < 1e-7 * (1.0 + x2[i].length()));
                if c[i] {
                    assert_eq!(x1[i], z[i]);
                    assert_eq!(x2[i], z[i]);
                }
            }
        }
    }
}

#[test]
fn absolute_tolerance_stops_near_equilibrium_with_a_small_error() {
    // A right-hand side 1e-6 of the usual size (a body near equilibrium): the relative
    // test alone iterates to an error of ~1e-12 m/s; the floor of 1e-6 m/s stops early
    // with an RMS error (diagonal-weighted, vs Cholesky) of the floor's order.
    let (n, stride) = (3000, 40);
    let a = spd_with(n, stride);
    let b: Vec<DVec3> = (0..n)
        .map(|i| 1e-6 * DVec3::new((i % 13) as f64, 1.0, -0.5))
        .collect();
    let c: Vec<bool> = (0..n).map(|i| i % 7 == 0).collect();
    let mut exact = vec![DVec3::ZERO; n];
    let mut ch = CholeskySolver::new(a.pattern.clone(), &c).expect("sym");
    ch.solve(&a, &b, &mut exact).expect("llt");
    let atol = 1e-6;
    let p = &*a.pattern;
    let rms_error = |x: &[DVec3]| {
        let (mut e2, mut m) = (0.0, 0.0);
        for i in (0..n).filter(|&i| !c[i]) {
            let d = a.blocks[p.diag_slot(i)];
            let e = x[i] - exact[i];
            e2 += e.dot(d * e);
            m += (d.x_axis.x + d.y_axis.y + d.z_axis.z) / 3.0;
        }
        (e2 / m).sqrt()
    };
    for pre in [Preconditioner::BlockJacobi, Preconditioner::BlockSsor(1.4)] {
        let mut its = [0; 2];
        for (k, abs) in [0.0, atol].into_iter().enumerate() {
            let settings = CgSettings {
                tolerance: 1e-10,
                max_iterations: 2000,
                absolute_tolerance: abs,
            };
            let mut x = vec![DVec3::ZERO; n];
            let info = solve_pcg_with(
                &a,
                &b,
                &c,
                &mut x,
                &settings,
                pre,
                &mut CgWorkspace::default(),
            )
            .expect("pcg");
            its[k] = info.iterations;
            let err = rms_error(&x);
            if abs > 0.0 {
                assert!(
                    err < 10.0 * atol && err > 1e-3 * atol,
                    "{pre:?}: error {err}"
                );
            } else {
                assert!(err < 1e-3 * atol, "{pre:?}: error {err}");
            }
        }
        assert!(its[1] < its[0] / 2, "{pre:?}: iterations {its:?}");
    }
}

#[test]
fn cholesky_rejects_indefinite() {
    let n = 5;
    let mut a = spd(n);
    a.add(a.pattern.diag_slot(2), DMat3::IDENTITY * -1e3);
    let c = vec![false; n];
    let mut ch = CholeskySolver::new(a.pattern.clone(), &c).expect("sym");
    let mut x = vec![DVec3::ZERO; n];
    let b = vec![DVec3::ONE; n];
    assert!(matches!(
        ch.solve(&a, &b, &mut x),
        Err(SolveError::NotPositiveDefinite { .. })
    ));
}
