//! Block SSOR in the natural row order, applied by Eisenstat's trick (serial sweeps).

use super::FreeSlots;
use super::jacobi::jacobi_setup;
use crate::solve::pcg::CgWorkspace;
use crate::solve::{CgSystem, SolveError, SolveInfo};
use crate::sparse::BlockMatrix;
use glam::{DMat3, DVec3};

/// `(D + L)·y = r` over the free rows (zero on constrained rows); `L` the strictly lower free
/// blocks, `D⁻¹` given as `pinv`.
fn lower_solve(
    a: &BlockMatrix,
    fs: &FreeSlots,
    constrained: &[bool],
    pinv: &[DMat3],
    r: &[DVec3],
    y: &mut [DVec3],
) {
    let (cols, blocks) = (a.pattern.cols(), &a.blocks[..]);
    for i in 0..y.len() {
        if constrained[i] {
            y[i] = DVec3::ZERO;
            continue;
        }
        let mut acc = r[i];
        for &k in &fs.slots[fs.ptr[i] as usize..fs.diag[i] as usize] {
            let k = k as usize;
            acc -= blocks[k] * y[cols[k] as usize];
        }
        y[i] = pinv[i] * acc;
    }
}

/// `(D + U)·y = r` over the free rows (zero on constrained rows), `U = Lᵀ`.
fn upper_solve(
    a: &BlockMatrix,
    fs: &FreeSlots,
    constrained: &[bool],
    pinv: &[DMat3],
    r: &[DVec3],
    y: &mut [DVec3],
) {
    let (cols, blocks) = (a.pattern.cols(), &a.blocks[..]);
    for i in (0..y.len()).rev() {
        if constrained[i] {
            y[i] = DVec3::ZERO;
            continue;
        }
        let mut acc = r[i];
        for &k in &fs.slots[fs.diag[i] as usize + 1..fs.ptr[i + 1] as usize] {
            let k = k as usize;
            acc -= blocks[k] * y[cols[k] as usize];
        }
        y[i] = pinv[i] * acc;
    }
}

/// PCG with the block SSOR preconditioner `P = (D̃ + L)·D̃⁻¹·(D̃ + U)`, `D̃ = D/ω` (a scalar
/// factor, irrelevant to CG, dropped), run with Eisenstat's trick (1981): CG on
/// `Â = (D̃ + L)⁻¹·A·(D̃ + U)⁻¹` preconditioned by `D̃`, whose product
/// `Â·p = t + (D̃ + L)⁻¹·(p − (2 − ω)·D̃·t)`, `t = (D̃ + U)⁻¹·p`, costs one forward and one
/// backward sweep and no separate product with `A`. The iterates are those of SSOR-PCG on the
/// correction `A_ff·e = S(b − A·dv)` from `e = 0` (the same stopping test,
/// `rᵀP⁻¹r ≤ tol²·(Sb)ᵀP⁻¹(Sb)`). Serial, hence independent of the thread count.
pub(crate) fn solve_pcg_ssor(
    sys: CgSystem<'_>,
    dv: &mut [DVec3],
    omega: f64,
    ws: &mut CgWorkspace,
    known: bool,
) -> Result<SolveInfo, SolveError> {
    let CgSystem {
        a,
        b,
        constrained,
        settings,
    } = sys;
    let n = a.pattern.n();
    for v in [
        &mut ws.r, &mut ws.c, &mut ws.q, &mut ws.s, &mut ws.t, &mut ws.z,
    ] {
        v.resize(n, DVec3::ZERO);
    }
    ws.pinv.resize(n, DMat3::ZERO);
    ws.free.update(&a.pattern, constrained);
    jacobi_setup(a, &mut ws.pinv);
    // D̃⁻¹ = ω·D⁻¹
    for pi in &mut ws.pinv {
        *pi = omega * *pi;
    }
    let p = &*a.pattern;
    let (cols, blocks) = (p.cols(), &a.blocks[..]);
    let d = |i: usize| blocks[p.diag_slot(i)] * (1.0 / omega);
    let w2 = 2.0 - omega;
    let (fs, pinv) = (&ws.free, &ws.pinv);
    // δ0 = (Sb)ᵀ P⁻¹ (Sb) = b̂ᵀ D̃ b̂, b̂ = (D̃ + L)⁻¹ Sb
    lower_solve(a, fs, constrained, pinv, b, &mut ws.r);
    let delta0: f64 = (0..n).map(|i| ws.r[i].dot(d(i) * ws.r[i])).sum();
    if !delta0.is_finite() {
        return Err(SolveError::NonFinite);
    }
    if delta0 == 0.0 {
        return Ok(SolveInfo::default());
    }
    // r̂ = (D̃ + L)⁻¹ S(b − A·dv), ĉ = D̃ r̂, x̂ = 0
    CgWorkspace::initial_residual_product(&mut ws.initial_product, known, a, dv, &mut ws.q);
    for i in 0..n {
        ws.t[i] = if constrained[i] {
            DVec3::ZERO
        } else {
            b[i] - ws.q[i]
        };
    }
    lower_solve(a, fs, constrained, pinv, &ws.t, &mut ws.r);
    let (r, c, u, x, t, z) = (
        &mut ws.r, &mut ws.c, &mut ws.q, &mut ws.s, &mut ws.t, &mut ws.z,
    );
    for i in 0..n {
        c[i] = d(i) * r[i];
        x[i] = DVec3::ZERO;
    }
    let mut delta: f64 = (0..n).map(|i| r[i].dot(c[i])).sum();
    let stop = settings.threshold(a, constrained, delta0);
    let mut it = 0;
    while delta > stop && it < settings.max_iterations {
        // t = (D̃ + U)⁻¹ ĉ; u = (D̃ + L)⁻¹ (ĉ − (2 − ω) D̃ t); q̂ = t + u
        upper_solve(a, fs, constrained, pinv, c, t);
        let mut cq = 0.0;
        for i in 0..n {
            if constrained[i] {
                u[i] = DVec3::ZERO;
                continue;
            }
            let mut acc = c[i] - w2 * (d(i) * t[i]);
            for &k in &fs.slots[fs.ptr[i] as usize..fs.diag[i] as usize] {
                let k = k as usize;
                acc -= blocks[k] * u[cols[k] as usize];
            }
            u[i] = pinv[i] * acc;
            cq += c[i].dot(t[i] + u[i]);
        }
        if cq <= 0.0 || !cq.is_finite() {
            if !cq.is_finite() {
                return Err(SolveError::NonFinite);
            }
            break;
        }
        let alpha = delta / cq;
        let old = delta;
        delta = 0.0;
        for i in 0..n {
            x[i] += alpha * c[i];
            r[i] -= alpha * (t[i] + u[i]);
            z[i] = d(i) * r[i];
            delta += r[i].dot(z[i]);
        }
        let beta = delta / old;
        for i in 0..n {
            c[i] = z[i] + beta * c[i];
        }
        it += 1;
    }
    if !delta.is_finite() {
        return Err(SolveError::NonFinite);
    }
    // e = (D̃ + U)⁻¹ x̂
    upper_solve(a, fs, constrained, pinv, x, t);
    for i in 0..n {
        if !constrained[i] {
            dv[i] += t[i];
        }
    }
    Ok(SolveInfo {
        iterations: it,
        relative_residual: (delta / delta0).max(0.0).sqrt(),
        refinements: 0,
    })
}
