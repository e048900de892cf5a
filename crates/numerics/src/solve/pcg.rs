//! Preconditioned conjugate gradient with Baraff–Witkin filtering, and the fixed-chunk vector
//! kernels its passes share.

use super::{CgSettings, CgSystem, Preconditioner, SolveError, SolveInfo};
use crate::par::prelude::*;
use crate::precond::FreeSlots;
use crate::precond::jacobi::{jacobi_apply, jacobi_setup};
use crate::precond::ssor::solve_pcg_ssor;
use crate::sparse::BlockMatrix;
use glam::{DMat3, DVec3};

/// Scratch vectors of [`solve_pcg`], reused across steps so a step does not allocate.
#[derive(Clone, Debug, Default)]
pub struct CgWorkspace {
    pub(crate) r: Vec<DVec3>,
    pub(crate) c: Vec<DVec3>,
    pub(crate) q: Vec<DVec3>,
    pub(crate) s: Vec<DVec3>,
    pub(crate) pinv: Vec<DMat3>,
    pub(crate) partial: Vec<f64>,
    pub(crate) free: FreeSlots,
    pub(crate) t: Vec<DVec3>,
    pub(crate) z: Vec<DVec3>,
    pub(crate) bisected: crate::precond::ssor_bisected::BisectedWorkspace,
    /// `A·dv` of the next solve's starting `dv`, if the caller knows it
    /// ([`CgWorkspace::set_initial_product`]); used once.
    pub(crate) initial_product: Vec<DVec3>,
    pub(crate) initial_product_set: bool,
}

impl CgWorkspace {
    /// Hands the next solve `A·dv` for its starting `dv` (all rows), so it skips that
    /// product; `fill` writes it. Used by the next solve only, and only if its length fits.
    pub fn set_initial_product(&mut self, fill: impl FnOnce(&mut Vec<DVec3>) -> bool) {
        self.initial_product_set = fill(&mut self.initial_product);
    }

    /// `q = A·dv`: the product handed over by [`CgWorkspace::set_initial_product`] if `known`
    /// (the flag, taken once at the top of [`solve_pcg_with`]), else computed.
    pub(crate) fn initial_residual_product(
        initial: &mut Vec<DVec3>,
        known: bool,
        a: &BlockMatrix,
        dv: &[DVec3],
        q: &mut Vec<DVec3>,
    ) {
        if known && initial.len() == q.len() {
            std::mem::swap(initial, q);
        } else {
            a.mul_vec(dv, q);
        }
    }
}

/// Rows per parallel chunk of the vector kernels; the chunking is fixed, so every reduction is
/// summed in the same order whatever the rayon thread count.
pub(crate) const CHUNK: usize = 512;
/// Below this many rows the vector kernels run serially.
pub(crate) const PAR_MIN: usize = 4 * CHUNK;

/// `Σ_chunks f(lo, hi)` over a fixed chunking (deterministic), in parallel when large.
pub(crate) fn chunked_sum(
    n: usize,
    partial: &mut Vec<f64>,
    f: impl Fn(usize, usize) -> f64 + Sync,
) -> f64 {
    let chunks = n.div_ceil(CHUNK);
    if n < PAR_MIN {
        return (0..chunks)
            .map(|c| f(c * CHUNK, ((c + 1) * CHUNK).min(n)))
            .sum();
    }
    partial.resize(chunks, 0.0);
    partial
        .par_iter_mut()
        .enumerate()
        .for_each(|(c, p)| *p = f(c * CHUNK, ((c + 1) * CHUNK).min(n)));
    partial.iter().sum()
}

/// Runs `f(first_row, rows)` over fixed chunks of `y` (in parallel when large) and returns the
/// sum of the chunk results in chunk order (deterministic, like [`chunked_sum`]).
pub(crate) fn chunked_rows(
    y: &mut [DVec3],
    partial: &mut [f64],
    f: impl Fn(usize, &mut [DVec3]) -> f64 + Sync,
) -> f64 {
    if y.len() >= PAR_MIN {
        y.par_chunks_mut(CHUNK)
            .zip(partial.par_iter_mut())
            .enumerate()
            .for_each(|(c, (ys, p))| *p = f(c * CHUNK, ys));
    } else {
        for (c, (ys, p)) in y.chunks_mut(CHUNK).zip(partial.iter_mut()).enumerate() {
            *p = f(c * CHUNK, ys);
        }
    }
    partial[..y.len().div_ceil(CHUNK)].iter().sum()
}

/// Runs `f(row, &mut y[row])` for every row, in fixed parallel chunks when large.
pub(crate) fn for_rows(y: &mut [DVec3], f: impl Fn(usize, &mut DVec3) + Sync) {
    if y.len() >= PAR_MIN {
        y.par_chunks_mut(CHUNK).enumerate().for_each(|(c, ys)| {
            for (o, yi) in ys.iter_mut().enumerate() {
                f(c * CHUNK + o, yi);
            }
        });
    } else {
        for (i, yi) in y.iter_mut().enumerate() {
            f(i, yi);
        }
    }
}

/// [`solve_pcg_with`] with the block-Jacobi preconditioner.
pub fn solve_pcg(
    a: &BlockMatrix,
    b: &[DVec3],
    constrained: &[bool],
    dv: &mut [DVec3],
    settings: &CgSettings,
    ws: &mut CgWorkspace,
) -> Result<SolveInfo, SolveError> {
    solve_pcg_with(
        a,
        b,
        constrained,
        dv,
        settings,
        Preconditioner::BlockJacobi,
        ws,
    )
}

/// Preconditioned CG with Baraff–Witkin filtering (1998, §5.3).
///
/// On entry `dv` holds the prescribed values on constrained rows (and a warm start elsewhere);
/// on exit it holds the solution. `constrained[i]` marks rows whose `dv` is prescribed. The
/// iteration stops when `‖r‖²_{P⁻¹} ≤ tol²·‖Sb‖²_{P⁻¹}` (`S` the filter). Reductions use a
/// fixed chunking, so the result is bit-identical whatever the rayon thread count. Each
/// iteration runs three row passes (product and `cᵀq`; updates, preconditioner and `rᵀs`;
/// the new direction), each over the same fixed chunks; block symmetric Gauss–Seidel adds
/// its serial sweeps.
pub fn solve_pcg_with(
    a: &BlockMatrix,
    b: &[DVec3],
    constrained: &[bool],
    dv: &mut [DVec3],
    settings: &CgSettings,
    preconditioner: Preconditioner,
    ws: &mut CgWorkspace,
) -> Result<SolveInfo, SolveError> {
    // a product handed over for this solve is used by it or by nobody (early returns too)
    let known = std::mem::take(&mut ws.initial_product_set);
    let n = a.pattern.n();
    if constrained.len() != n {
        return Err(SolveError::MaskLength {
            expected: n,
            got: constrained.len(),
        });
    }
    let sys = CgSystem {
        a,
        b,
        constrained,
        settings,
    };
    let relax = |omega: f64| {
        if omega > 0.0 && omega < 2.0 {
            omega
        } else {
            1.0
        }
    };
    match preconditioner {
        Preconditioner::BlockSsor(omega) => {
            return solve_pcg_ssor(sys, dv, relax(omega), ws, known);
        }
        Preconditioner::BlockSsorBisected(omega) => {
            return crate::precond::ssor_bisected::solve(
                sys,
                dv,
                relax(omega),
                &mut ws.bisected,
                known.then_some(&mut ws.initial_product),
            );
        }
        Preconditioner::BlockJacobi => {}
    }
    for v in [&mut ws.r, &mut ws.c, &mut ws.q, &mut ws.s] {
        v.resize(n, DVec3::ZERO);
    }
    ws.pinv.resize(n, DMat3::ZERO);
    ws.partial.resize(n.div_ceil(CHUNK), 0.0);
    ws.free.update(&a.pattern, constrained);
    jacobi_setup(a, &mut ws.pinv);
    // δ0 = (Sb)ᵀ P⁻¹ (Sb)
    jacobi_apply(constrained, &ws.pinv, b, &mut ws.s);
    let delta0 = {
        let s = &ws.s;
        chunked_sum(n, &mut ws.partial, |lo, hi| {
            (lo..hi).map(|i| b[i].dot(s[i])).sum()
        })
    };
    if !delta0.is_finite() {
        return Err(SolveError::NonFinite);
    }
    if delta0 == 0.0 {
        return Ok(SolveInfo::default());
    }
    // r = S(b − A·dv), c = P⁻¹ r
    CgWorkspace::initial_residual_product(&mut ws.initial_product, known, a, dv, &mut ws.q);
    {
        let q = &ws.q;
        for_rows(&mut ws.r, |i, ri| {
            *ri = if constrained[i] {
                DVec3::ZERO
            } else {
                b[i] - q[i]
            };
        });
    }
    jacobi_apply(constrained, &ws.pinv, &ws.r, &mut ws.c);
    let mut delta = {
        let (r, c) = (&ws.r, &ws.c);
        chunked_sum(n, &mut ws.partial, |lo, hi| {
            (lo..hi).map(|i| r[i].dot(c[i])).sum()
        })
    };
    let stop = settings.threshold(a, constrained, delta0);
    let (cols, blocks) = (a.pattern.cols(), &a.blocks[..]);
    let (fptr, fslots) = (&ws.free.ptr, &ws.free.slots);
    let pinv = &ws.pinv;
    let mut it = 0;
    while delta > stop && it < settings.max_iterations {
        // q = S·A·c and cᵀq
        let cq = {
            let c = &ws.c;
            chunked_rows(&mut ws.q, &mut ws.partial, |lo, qs| {
                for (o, qi) in qs.iter_mut().enumerate() {
                    let i = lo + o;
                    *qi = if constrained[i] {
                        DVec3::ZERO
                    } else {
                        let mut acc = DVec3::ZERO;
                        for &k in &fslots[fptr[i] as usize..fptr[i + 1] as usize] {
                            let k = k as usize;
                            acc += blocks[k] * c[cols[k] as usize];
                        }
                        acc
                    };
                }
                qs.iter()
                    .enumerate()
                    .map(|(o, qi)| c[lo + o].dot(*qi))
                    .sum()
            })
        };
        if cq <= 0.0 || !cq.is_finite() {
            if !cq.is_finite() {
                return Err(SolveError::NonFinite);
            }
            break;
        }
        let alpha = delta / cq;
        // dv += α c, r −= α q, s = P⁻¹ r and rᵀs
        let old = delta;
        delta = {
            let (c, q) = (&ws.c, &ws.q);
            let (r, s) = (&mut ws.r, &mut ws.s);
            let pass = |lo: usize, dvs: &mut [DVec3], rs: &mut [DVec3], ss: &mut [DVec3]| {
                for (o, x) in dvs.iter_mut().enumerate() {
                    *x += alpha * c[lo + o];
                }
                for (o, ri) in rs.iter_mut().enumerate() {
                    *ri -= alpha * q[lo + o];
                }
                for (o, si) in ss.iter_mut().enumerate() {
                    let i = lo + o;
                    *si = if constrained[i] {
                        DVec3::ZERO
                    } else {
                        pinv[i] * rs[o]
                    };
                }
                rs.iter().zip(ss.iter()).map(|(ri, si)| ri.dot(*si)).sum()
            };
            if n >= PAR_MIN {
                dv.par_chunks_mut(CHUNK)
                    .zip(r.par_chunks_mut(CHUNK).zip(s.par_chunks_mut(CHUNK)))
                    .zip(ws.partial.par_iter_mut())
                    .enumerate()
                    .for_each(|(ch, ((d, (r, s)), p))| *p = pass(ch * CHUNK, d, r, s));
            } else {
                for (ch, ((d, (r, s)), p)) in dv
                    .chunks_mut(CHUNK)
                    .zip(r.chunks_mut(CHUNK).zip(s.chunks_mut(CHUNK)))
                    .zip(ws.partial.iter_mut())
                    .enumerate()
                {
                    *p = pass(ch * CHUNK, d, r, s);
                }
            }
            ws.partial.iter().sum()
        };
        let beta = delta / old;
        {
            let s = &ws.s;
            for_rows(&mut ws.c, |i, c| *c = s[i] + beta * *c);
        }
        it += 1;
    }
    if !delta.is_finite() {
        return Err(SolveError::NonFinite);
    }
    Ok(SolveInfo {
        iterations: it,
        relative_residual: (delta / delta0).max(0.0).sqrt(),
        refinements: 0,
    })
}
