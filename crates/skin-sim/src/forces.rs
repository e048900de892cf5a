//! Stateless force kernels of the tissue model (paper §3.2, eqs. 1–5).
//!
//! Every force has the constraint form of eq. 1, `f = −k_s · C · ∂C/∂x`, i.e. it derives from
//! the energy `E = ½ k_s C²`, plus constraint damping `f = −k_d · Ċ · ∂C/∂x` (Baraff–Witkin
//! 1998 §4). Each kernel returns values only; callers scatter them. The `*_hessian` functions
//! give the exact Jacobian `∂f/∂x` (verified against finite differences in the tests); the
//! `*_hessian_spd` variants drop the indefinite part so the implicit system stays positive
//! definite:
//!
//! * edge spring (eq. 2): the transverse term `C/|x|·(I − n̂n̂ᵀ)` is dropped while the spring is
//!   compressed (`C < 0`), where it would be indefinite;
//! * tet volume (eqs. 3–4): the Gauss–Newton part `−k/V₀² ∇V ∇Vᵀ` is kept and the
//!   second-derivative term `(V − V₀)·∂²V/∂x²` (indefinite, zero mean) is dropped.

use glam::{DMat3, DVec3};
use snug_numerics::gather::gather3;

/// Outer product `a bᵀ`.
#[inline]
#[must_use]
pub fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// Cross-product matrix `[a]ₓ` with `[a]ₓ b = a × b`.
#[inline]
#[must_use]
pub fn skew(a: DVec3) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(0.0, a.z, -a.y),
        DVec3::new(-a.z, 0.0, a.x),
        DVec3::new(a.y, -a.x, 0.0),
    )
}

/// An edge spring's force on its first vertex `i` (the second gets the negative), eq. 1–2.
///
/// `C = |x_i − x_j| − l`, `f_i = −k·C·n̂ − k_d·(n̂·(v_i − v_j))·n̂`.
#[inline]
#[must_use]
pub fn edge_force(xi: DVec3, xj: DVec3, vi: DVec3, vj: DVec3, rest: f64, k: f64, kd: f64) -> DVec3 {
    let d = xi - xj;
    let len = d.length();
    if len <= f64::MIN_POSITIVE {
        return DVec3::ZERO;
    }
    let n = d / len;
    let c = len - rest;
    let cdot = n.dot(vi - vj);
    -(k * c + kd * cdot) * n
}

/// Exact `∂f_i/∂x_i` of the elastic part of [`edge_force`] (`∂f_i/∂x_j` is its negative).
#[inline]
#[must_use]
pub fn edge_hessian(xi: DVec3, xj: DVec3, rest: f64, k: f64) -> DMat3 {
    edge_hessian_clamped(xi, xj, rest, k, f64::NEG_INFINITY)
}

/// [`edge_hessian`] with the transverse term clamped at zero under compression (negative
/// semi-definite, so `M − h²K` stays SPD).
#[inline]
#[must_use]
pub fn edge_hessian_spd(xi: DVec3, xj: DVec3, rest: f64, k: f64) -> DMat3 {
    edge_hessian_clamped(xi, xj, rest, k, 0.0)
}

/// `−k·(n̂n̂ᵀ + max(C, c_min)/|x|·(I − n̂n̂ᵀ))`.
#[inline]
fn edge_hessian_clamped(xi: DVec3, xj: DVec3, rest: f64, k: f64, c_min: f64) -> DMat3 {
    let d = xi - xj;
    let len = d.length();
    if len <= f64::MIN_POSITIVE {
        return DMat3::ZERO;
    }
    let n = d / len;
    let nn = outer(n, n);
    let c = (len - rest).max(c_min);
    -k * (nn + (c / len) * (DMat3::IDENTITY - nn))
}

/// `∂f_i/∂v_i` of the damping part of [`edge_force`]: `−k_d n̂n̂ᵀ`.
#[inline]
#[must_use]
pub fn edge_damping_jacobian(xi: DVec3, xj: DVec3, kd: f64) -> DMat3 {
    let n = (xi - xj).normalize_or_zero();
    -kd * outer(n, n)
}

/// [`edge_force`], [`edge_hessian_spd`] and [`edge_damping_jacobian`] of one edge in one go
/// (the length is computed once); the same values, bit for bit.
#[inline]
#[must_use]
pub fn edge_kernel(
    xi: DVec3,
    xj: DVec3,
    vi: DVec3,
    vj: DVec3,
    rest: f64,
    k: f64,
    kd: f64,
) -> (DVec3, DMat3, DMat3) {
    let d = xi - xj;
    let len = d.length();
    let (f, kk) = if len <= f64::MIN_POSITIVE {
        (DVec3::ZERO, DMat3::ZERO)
    } else {
        let n = d / len;
        let c = len - rest;
        let cdot = n.dot(vi - vj);
        let nn = outer(n, n);
        let cc = c.max(0.0);
        (
            -(k * c + kd * cdot) * n,
            -k * (nn + (cc / len) * (DMat3::IDENTITY - nn)),
        )
    };
    // as `normalize_or_zero`
    let rcp = len.recip();
    let m = if rcp.is_finite() && rcp > 0.0 {
        d * rcp
    } else {
        DVec3::ZERO
    };
    (f, kk, -kd * outer(m, m))
}

/// Signed volume of a tet (eq. 3 without the absolute value): positive when
/// `(x1 − x0)·((x2 − x0) × (x3 − x0)) > 0`.
#[inline]
#[must_use]
pub fn tet_volume(x: &[DVec3; 4]) -> f64 {
    (x[1] - x[0]).dot((x[2] - x[0]).cross(x[3] - x[0])) * SIXTH
}

/// `1/6` (rounded), so that the volume kernels multiply instead of divide.
const SIXTH: f64 = 1.0 / 6.0;

/// Gradient `∂V/∂x_k` of [`tet_volume`] for the four vertices.
#[inline]
#[must_use]
pub fn tet_volume_gradient(x: &[DVec3; 4]) -> [DVec3; 4] {
    let (e1, e2, e3) = (x[1] - x[0], x[2] - x[0], x[3] - x[0]);
    let g1 = e2.cross(e3) * SIXTH;
    let g2 = e3.cross(e1) * SIXTH;
    let g3 = e1.cross(e2) * SIXTH;
    [-(g1 + g2 + g3), g1, g2, g3]
}

/// Second derivative `∂²V/∂x_a∂x_b` of [`tet_volume`] (a 3×3 block; zero on the diagonal).
#[must_use]
pub fn tet_volume_second(x: &[DVec3; 4], a: usize, b: usize) -> DMat3 {
    if a == b {
        return DMat3::ZERO;
    }
    // V is an alternating multilinear function of the four points, so the block is
    // ±(1/6)[x_c − x_d]ₓ, with the sign of the permutation (a, b, c, d) of (0, 1, 2, 3).
    // E.g. ∂V/∂x₁ = (x₂−x₀)×(x₃−x₀)/6 gives ∂²V/∂x₁∂x₀ = [x₃ − x₂]ₓ/6.
    let others: Vec<usize> = (0..4).filter(|&k| k != a && k != b).collect();
    let (c, d) = (others[0], others[1]);
    let perm = [a, b, c, d];
    let mut inv = 0;
    for i in 0..4 {
        for j in i + 1..4 {
            if perm[i] > perm[j] {
                inv += 1;
            }
        }
    }
    let sign = if inv % 2 == 0 { 1.0 } else { -1.0 };
    sign * skew(x[c] - x[d]) / 6.0
}

/// Tet volume force on the four vertices (eqs. 1, 3, 4): `C = (V − V₀)/V₀`,
/// `f_k = −k·C·∂C/∂x_k − k_d·Ċ·∂C/∂x_k`.
#[inline]
#[must_use]
pub fn tet_volume_force(
    x: &[DVec3; 4],
    v: &[DVec3; 4],
    rest_volume: f64,
    k: f64,
    kd: f64,
) -> [DVec3; 4] {
    let g = tet_volume_gradient(x);
    let c = (tet_volume(x) - rest_volume) / rest_volume;
    let cdot: f64 = (0..4).map(|i| g[i].dot(v[i])).sum::<f64>() / rest_volume;
    let s = -(k * c + kd * cdot) / rest_volume;
    g.map(|gi| s * gi)
}

/// [`tet_volume_force`] and [`tet_volume_gradient`] in one go (the gradient is computed
/// once); the same values, bit for bit.
#[inline]
#[must_use]
pub fn tet_volume_force_gradient(
    x: &[DVec3; 4],
    v: &[DVec3; 4],
    rest_volume: f64,
    k: f64,
    kd: f64,
) -> ([DVec3; 4], [DVec3; 4]) {
    let g = tet_volume_gradient(x);
    let c = (tet_volume(x) - rest_volume) / rest_volume;
    let cdot: f64 = (0..4).map(|i| g[i].dot(v[i])).sum::<f64>() / rest_volume;
    let s = -(k * c + kd * cdot) / rest_volume;
    (g.map(|gi| s * gi), g)
}

/// Exact `∂f_a/∂x_b` of the elastic part of [`tet_volume_force`].
#[must_use]
pub fn tet_volume_hessian(x: &[DVec3; 4], rest_volume: f64, k: f64, a: usize, b: usize) -> DMat3 {
    let g = tet_volume_gradient(x);
    let dv = tet_volume(x) - rest_volume;
    let s = k / (rest_volume * rest_volume);
    -s * (outer(g[a], g[b]) + dv * tet_volume_second(x, a, b))
}

/// Gauss–Newton (negative semi-definite) part of [`tet_volume_hessian`] for all 16 blocks,
/// row-major `[a*4 + b]`; scale by `k_d/k` for the damping Jacobian `∂f/∂v`.
#[inline]
#[must_use]
pub fn tet_volume_hessian_spd(g: &[DVec3; 4], rest_volume: f64, k: f64) -> [DMat3; 16] {
    let s = -k / (rest_volume * rest_volume);
    std::array::from_fn(|ab| s * outer(g[ab / 4], g[ab % 4]))
}

/// Volume enclosed by a closed triangle surface, eq. 5: `V = ⅓ Σ Aᵢ/3 · nᵢ·(x₁+x₂+x₃)`.
#[must_use]
pub fn enclosed_volume(x: &[DVec3], faces: &[[u32; 3]]) -> f64 {
    faces
        .iter()
        .map(|f| {
            let [a, b, c] = gather3(x, f);
            // A·n = ½ (b−a)×(c−a)
            let an = 0.5 * (b - a).cross(c - a);
            an.dot(a + b + c) / 9.0
        })
        .sum()
}

/// Gradient of [`enclosed_volume`] accumulated into `grad` (indexed like `x`):
/// `∂V/∂x_a = Σ_{faces (a,b,c)} (x_b × x_c)/6`.
pub fn enclosed_volume_gradient(x: &[DVec3], faces: &[[u32; 3]], grad: &mut [DVec3]) {
    enclosed_volume_with_gradient(x, faces, grad);
}

/// [`enclosed_volume`] and its gradient (into `grad`, indexed like `x`) in one pass over the
/// faces: `V = Σ x_a·(x_b × x_c)/6`, the same volume as [`enclosed_volume`] up to rounding.
pub fn enclosed_volume_with_gradient(x: &[DVec3], faces: &[[u32; 3]], grad: &mut [DVec3]) -> f64 {
    grad.fill(DVec3::ZERO);
    let mut v = 0.0;
    for f in faces {
        let [a, b, c] = gather3(x, f);
        let bc = b.cross(c);
        v += a.dot(bc);
        grad[f[0] as usize] += SIXTH * bc;
        grad[f[1] as usize] += SIXTH * c.cross(a);
        grad[f[2] as usize] += SIXTH * a.cross(b);
    }
    v * SIXTH
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    /// Seeded uniform numbers in `[−1, 1)` and vectors of them.
    struct Rng(Pcg64);
    impl Rng {
        fn new(seed: u64) -> Self {
            Self(Pcg64::seed_from_u64(seed))
        }
        fn f(&mut self) -> f64 {
            self.0.random_range(-1.0..1.0)
        }
        fn v(&mut self) -> DVec3 {
            DVec3::new(self.f(), self.f(), self.f())
        }
    }

    fn rel(a: DMat3, b: DMat3) -> f64 {
        let d = (a - b).to_cols_array();
        let n = a
            .to_cols_array()
            .iter()
            .chain(b.to_cols_array().iter())
            .fold(0.0f64, |m, x| m.max(x.abs()));
        d.iter().fold(0.0f64, |m, x| m.max(x.abs())) / n.max(1e-12)
    }

    /// Central-difference Jacobian of `f` w.r.t. one 3-vector.
    fn fd(mut f: impl FnMut(DVec3) -> DVec3, x: DVec3, h: f64) -> DMat3 {
        let mut cols = [DVec3::ZERO; 3];
        for (k, col) in cols.iter_mut().enumerate() {
            let mut e = DVec3::ZERO;
            e[k] = h;
            *col = (f(x + e) - f(x - e)) / (2.0 * h);
        }
        DMat3::from_cols(cols[0], cols[1], cols[2])
    }

    #[test]
    fn edge_force_is_minus_energy_gradient_and_hessian_matches_fd() {
        let mut r = Rng::new(7);
        for trial in 0..200 {
            let xi = r.v();
            // include near-degenerate (very short) edges
            let scale = if trial % 10 == 0 { 1e-4 } else { 1.0 };
            let xj = xi + scale * r.v();
            let rest = scale * (0.5 + r.f().abs());
            let (k, kd) = (3.0 + r.f(), 0.7);
            let energy = |p: DVec3| 0.5 * k * ((p - xj).length() - rest).powi(2);
            let f = edge_force(xi, xj, DVec3::ZERO, DVec3::ZERO, rest, k, 0.0);
            let h = 1e-6 * scale;
            let mut g = DVec3::ZERO;
            for a in 0..3 {
                let mut e = DVec3::ZERO;
                e[a] = h;
                g[a] = (energy(xi + e) - energy(xi - e)) / (2.0 * h);
            }
            assert!(
                (f + g).length() <= 1e-6 * f.length().max(k * scale * 1e-3),
                "gradient {f} vs {g}"
            );
            let kfd = fd(
                |p| edge_force(p, xj, DVec3::ZERO, DVec3::ZERO, rest, k, 0.0),
                xi,
                h,
            );
            assert!(rel(edge_hessian(xi, xj, rest, k), kfd) < 1e-6, "hessian");
            // ∂f_i/∂x_j = −∂f_i/∂x_i
            let kij = fd(
                |p| edge_force(xi, p, DVec3::ZERO, DVec3::ZERO, rest, k, 0.0),
                xj,
                h,
            );
            assert!(rel(-edge_hessian(xi, xj, rest, k), kij) < 1e-6);
            // damping Jacobian in v
            let (vi, vj) = (r.v(), r.v());
            let dfd = fd(|p| edge_force(xi, xj, p, vj, rest, k, kd), vi, 1e-6);
            assert!(rel(edge_damping_jacobian(xi, xj, kd), dfd) < 1e-6);
        }
    }

    #[test]
    fn fused_kernels_match_the_separate_ones_bit_for_bit() {
        let bits = |m: DMat3| m.to_cols_array().map(f64::to_bits);
        let vbits = |v: DVec3| v.to_array().map(f64::to_bits);
        let mut r = Rng::new(21);
        for trial in 0..200 {
            let xi = r.v();
            let xj = if trial == 0 { xi } else { xi + r.v() * 0.3 };
            let (vi, vj) = (r.v(), r.v());
            let rest = 0.2 + r.f().abs();
            let (k, kd) = (4.0 + r.f(), 0.03);
            let (f, kk, d) = edge_kernel(xi, xj, vi, vj, rest, k, kd);
            assert_eq!(vbits(f), vbits(edge_force(xi, xj, vi, vj, rest, k, kd)));
            assert_eq!(bits(kk), bits(edge_hessian_spd(xi, xj, rest, k)));
            assert_eq!(bits(d), bits(edge_damping_jacobian(xi, xj, kd)));
            let x = rand_tet(&mut r, 1.0);
            let v = [r.v(), r.v(), r.v(), r.v()];
            let (tf, tg) = tet_volume_force_gradient(&x, &v, 0.15, k, kd);
            let (ef, eg) = (
                tet_volume_force(&x, &v, 0.15, k, kd),
                tet_volume_gradient(&x),
            );
            for a in 0..4 {
                assert_eq!(vbits(tf[a]), vbits(ef[a]));
                assert_eq!(vbits(tg[a]), vbits(eg[a]));
            }
        }
    }

    #[test]
    fn edge_spd_clamp_is_negative_semidefinite() {
        let mut r = Rng::new(3);
        for _ in 0..100 {
            let (xi, xj) = (r.v(), r.v());
            let rest = (xi - xj).length() * (1.0 + r.f().abs());
            let h = edge_hessian_spd(xi, xj, rest, 2.0);
            for _ in 0..10 {
                let y = r.v();
                assert!(y.dot(h * y) <= 1e-12);
            }
        }
    }

    fn rand_tet(r: &mut Rng, flat: f64) -> [DVec3; 4] {
        let mut x = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
        for p in &mut x {
            *p += 0.2 * r.v();
        }
        x[3].z *= flat;
        x
    }

    #[test]
    fn tet_volume_gradient_and_hessian_match_fd() {
        let mut r = Rng::new(11);
        for trial in 0..200 {
            let flat = if trial % 5 == 0 { 1e-5 } else { 1.0 };
            let x = rand_tet(&mut r, flat);
            let rest = tet_volume(&rand_tet(&mut r, 1.0)).abs().max(1e-3);
            let k = 5.0;
            for a in 0..4 {
                let ga = tet_volume_gradient(&x)[a];
                let mut g = DVec3::ZERO;
                for c in 0..3 {
                    let (mut xp, mut xm) = (x, x);
                    xp[a][c] += 1e-6;
                    xm[a][c] -= 1e-6;
                    g[c] = (tet_volume(&xp) - tet_volume(&xm)) / 2e-6;
                }
                assert!((ga - g).length() < 1e-9, "volume gradient");
                for b in 0..4 {
                    let f = |p: DVec3| {
                        let mut y = x;
                        y[b] = p;
                        tet_volume_force(&y, &[DVec3::ZERO; 4], rest, k, 0.0)[a]
                    };
                    let kfd = fd(f, x[b], 1e-6);
                    let kan = tet_volume_hessian(&x, rest, k, a, b);
                    assert!(rel(kan, kfd) < 1e-6, "tet hessian {a}{b}: {kan} vs {kfd}");
                    // damping: ∂f_a/∂v_b = (kd/k)·GN block
                    let kd = 0.3;
                    let fv = |p: DVec3| {
                        let mut v = [DVec3::ZERO; 4];
                        v[b] = p;
                        tet_volume_force(&x, &v, rest, k, kd)[a]
                    };
                    let dfd = fd(fv, DVec3::ZERO, 1e-6);
                    let gn = tet_volume_hessian_spd(&tet_volume_gradient(&x), rest, kd)[a * 4 + b];
                    assert!(rel(gn, dfd) < 1e-6);
                }
            }
        }
    }

    #[test]
    fn tet_forces_sum_to_zero_and_no_torque() {
        let mut r = Rng::new(5);
        for _ in 0..50 {
            let x = rand_tet(&mut r, 1.0);
            let f = tet_volume_force(&x, &[DVec3::ZERO; 4], 0.1, 9.0, 0.0);
            let s: DVec3 = f.iter().copied().sum();
            let t: DVec3 = (0..4).map(|i| x[i].cross(f[i])).sum();
            assert!(s.length() < 1e-12 && t.length() < 1e-12);
        }
    }

    #[test]
    fn enclosed_volume_gradient_matches_fd() {
        // unit cube-ish octahedron
        let x = vec![
            DVec3::X,
            -DVec3::X,
            DVec3::Y,
            -DVec3::Y,
            DVec3::Z,
            -DVec3::Z,
        ];
        let faces = vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        let v = enclosed_volume(&x, &faces);
        assert!((v - 4.0 / 3.0).abs() < 1e-12, "octahedron volume {v}");
        let mut g = vec![DVec3::ZERO; 6];
        enclosed_volume_gradient(&x, &faces, &mut g);
        let mut g2 = vec![DVec3::ZERO; x.len()];
        let v2 = enclosed_volume_with_gradient(&x, &faces, &mut g2);
        assert!((v2 - v).abs() <= 1e-12 * v.abs(), "{v2} vs {v}");
        for a in 0..6 {
            for c in 0..3 {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[a][c] += 1e-6;
                xm[a][c] -= 1e-6;
                let d = (enclosed_volume(&xp, &faces) - enclosed_volume(&xm, &faces)) / 2e-6;
                assert!((d - g[a][c]).abs() < 1e-9);
            }
        }
    }
}
