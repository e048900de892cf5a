//! Element kernels: Baraff–Witkin stretch and shear, quadratic bending, zero-length seam springs.
//!
//! Every kernel returns energy, force, position Jacobian `∂f/∂x` and velocity Jacobian `∂f/∂v`
//! of one element, so each is checked against finite differences in isolation.
//!
//! # Stretch and shear (Baraff & Witkin 1998, §4.2)
//! A triangle's pattern coordinates `(u, v)` define the deformation map `w(u, v)` with
//! `[w_u w_v] = [Δx₁ Δx₂]·[Δu₁ Δu₂; Δv₁ Δv₂]⁻¹`, so `w_u = Σ αᵢ xᵢ`, `w_v = Σ βᵢ xᵢ` with
//! constant coefficients (`Σαᵢ = Σβᵢ = 0`). With rest area `a` the energies are, in physical units
//! (stiffness `k` in N/m, i.e. force per unit width per unit strain):
//!
//! ```text
//! E_weft  = ½·k_weft ·a·(|w_u| − 1)²     (pattern u axis = weft)
//! E_warp  = ½·k_warp ·a·(|w_v| − 1)²     (pattern v axis = warp)
//! E_shear = ½·k_shear·a·(w_u·w_v)²
//! ```
//!
//! Damping per condition `C` is Baraff–Witkin's `f = −k_d·a·Ċ·∂C/∂x` with `Ċ = Σ ∂C/∂xⱼ·vⱼ`;
//! its exact velocity Jacobian is `−k_d·a·∂C/∂xᵢ ⊗ ∂C/∂xⱼ`. Its position derivative is dropped,
//! as in Baraff–Witkin.
//!
//! **Definiteness.** The exact Hessian `k·a·(gᵢgⱼᵀ + C·∂²C/∂xᵢ∂xⱼ)` is indefinite when a
//! triangle is compressed (stretch `C < 0`) and for shear whenever `C ≠ 0`. With
//! [`Jacobian::Definite`] (what the simulator uses) the curvature term is kept for stretch only
//! when `C > 0`, where it is `k·a·C/|w|·(ααᵀ ⊗ (I − ŵŵᵀ))`, positive semi-definite; it is
//! dropped for shear (Gauss–Newton). The remaining `−k·a·g gᵀ` is negative semi-definite, so the
//! implicit matrix `M − h·D − h²·K` stays SPD. [`Jacobian::Exact`] keeps every term (for tests).
//!
//! # Bending: quadratic model (Bergou et al. 2006; Wardetzky et al. 2007)
//! For an interior edge `(x₀, x₁)` with opposite vertices `x₂` (first triangle) and `x₃`,
//! `K = (c₀₃+c₀₄, c₀₁+c₀₂, −c₀₁−c₀₃, −c₀₂−c₀₄)` from cotangents of the rest angles, and
//! `E = ½·c·|Σ Kᵢ xᵢ|²` with `c = B / (A₁ + A₂)` (`B` in N·m). The energy is exactly quadratic,
//! so the Hessian `−c·KᵢKⱼ·I` is constant and negative semi-definite: no clamping needed, and the
//! simulator assembles it once as a scalar matrix. The rest shape is flat (sewing-pattern panels);
//! for an isometric bend `|ΣKᵢxᵢ| ≈ |e|·θ`. The normalisation `1/(A₁+A₂)` (Bergou uses
//! `3/(A₁+A₂)`) makes a cylinder of radius `R` bent about a grid axis of the quad-split grids of
//! [`crate::garments`] carry exactly `½·B·area/R²` (checked by a test); Bergou's factor would
//! overestimate such grids three-fold. On other meshes the edge-based energy is accurate to a
//! mesh-dependent factor of order one (e.g. ½ on an equilateral mesh).
//!
//! # Seams
//! A zero-length spring `E = ½·k·|x_a − x_b|²`, linear, Hessian constant.

use glam::{DMat3, DVec2, DVec3};

/// Which position Jacobian a kernel returns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Jacobian {
    /// The exact derivative of the force (may be indefinite).
    Exact,
    /// The exact derivative with indefinite parts removed (see the module docs).
    Definite,
}

/// Per-triangle rest data of the stretch/shear model (pattern scale 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleRest {
    /// `∂w_u/∂xᵢ` (weft direction), summing to zero.
    pub alpha: [f64; 3],
    /// `∂w_v/∂xᵢ` (warp direction), summing to zero.
    pub beta: [f64; 3],
    /// Rest area in m².
    pub area: f64,
}

impl TriangleRest {
    /// Rest data from the pattern coordinates of the triangle's three corners; `None` if the
    /// triangle's pattern area is zero or not finite.
    #[must_use]
    pub fn new(uv: [DVec2; 3]) -> Option<Self> {
        let d1 = uv[1] - uv[0];
        let d2 = uv[2] - uv[0];
        let det = d1.x * d2.y - d2.x * d1.y;
        if !det.is_finite() || det == 0.0 {
            return None;
        }
        let a1 = d2.y / det;
        let a2 = -d1.y / det;
        let b1 = -d2.x / det;
        let b2 = d1.x / det;
        let r = Self {
            alpha: [-(a1 + a2), a1, a2],
            beta: [-(b1 + b2), b1, b2],
            area: 0.5 * det.abs(),
        };
        let finite = r.alpha.iter().chain(&r.beta).all(|c| c.is_finite());
        finite.then_some(r)
    }

    /// `(w_u, w_v)` of positions `x`, for pattern scale `s`.
    #[inline]
    #[must_use]
    pub fn deformation(&self, x: &[DVec3; 3], s: f64) -> (DVec3, DVec3) {
        let inv = 1.0 / s;
        let wu = (self.alpha[0] * x[0] + self.alpha[1] * x[1] + self.alpha[2] * x[2]) * inv;
        let wv = (self.beta[0] * x[0] + self.beta[1] * x[1] + self.beta[2] * x[2]) * inv;
        (wu, wv)
    }

    /// `[warp, weft, shear]` strain: `|w_v| − 1`, `|w_u| − 1`, `w_u·w_v`.
    #[must_use]
    pub fn strain(&self, x: &[DVec3; 3], s: f64) -> [f64; 3] {
        let (wu, wv) = self.deformation(x, s);
        [wv.length() - 1.0, wu.length() - 1.0, wu.dot(wv)]
    }
}

/// Membrane stiffness and damping of the stretch/shear model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Membrane {
    /// Weft (pattern u) stretch stiffness, N/m.
    pub k_weft: f64,
    /// Warp (pattern v) stretch stiffness, N/m.
    pub k_warp: f64,
    /// Shear stiffness, N/m.
    pub k_shear: f64,
    /// Weft stretch damping coefficient, N·s/m (force per unit width per unit strain rate).
    pub d_weft: f64,
    /// Warp stretch damping coefficient, N·s/m.
    pub d_warp: f64,
    /// Shear damping coefficient, N·s/m.
    pub d_shear: f64,
}

/// Energy, force and Jacobians of an element with `N` vertices.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ElementEval<const N: usize> {
    /// Elastic energy, J.
    pub energy: f64,
    /// Elastic plus damping force on each vertex, N.
    pub force: [DVec3; N],
    /// `∂fᵢ/∂xⱼ` (elastic part), `dfdx[i][j]`.
    pub dfdx: [[DMat3; N]; N],
    /// `∂fᵢ/∂vⱼ` (damping), `dfdv[i][j]`.
    pub dfdv: [[DMat3; N]; N],
}

impl<const N: usize> ElementEval<N> {
    /// All zero.
    pub const ZERO: Self = Self {
        energy: 0.0,
        force: [DVec3::ZERO; N],
        dfdx: [[DMat3::ZERO; N]; N],
        dfdv: [[DMat3::ZERO; N]; N],
    };
}

#[inline]
fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// One scalar condition of a triangle: its stiffness, damping, value and gradient.
#[derive(Clone, Copy)]
struct Condition {
    /// Stiffness `k` (× area), N/m.
    k: f64,
    /// Damping `kd` (× area), N·s/m.
    kd: f64,
    /// The value `C`.
    c: f64,
    /// Its gradient `∂C/∂xᵢ`.
    g: [DVec3; 3],
}

/// Adds one scalar condition (and, if given, its Hessian term `curvature(i, j)`) at velocities
/// `v` to `out`.
#[inline]
fn add_condition(
    out: &mut ElementEval<3>,
    cond: Condition,
    v: &[DVec3; 3],
    curvature: Option<impl Fn(usize, usize) -> DMat3>,
) {
    let Condition { k, kd, c, g } = cond;
    out.energy += 0.5 * k * c * c;
    let cdot = g[0].dot(v[0]) + g[1].dot(v[1]) + g[2].dot(v[2]);
    let s = k * c + kd * cdot;
    for i in 0..3 {
        out.force[i] -= s * g[i];
        for j in 0..3 {
            let gg = outer(g[i], g[j]);
            let mut kij = -k * gg;
            if let Some(curvature) = &curvature {
                kij -= k * c * curvature(i, j);
            }
            out.dfdx[i][j] += kij;
            out.dfdv[i][j] -= kd * gg;
        }
    }
}

/// A triangle's rest data at pattern scale `s` and its deformation `w_u`, `w_v` at `x`: what
/// [`membrane`], [`membrane_force`] and [`membrane_step`] all start from.
struct Scaled {
    area: f64,
    al: [f64; 3],
    be: [f64; 3],
    wu: DVec3,
    wv: DVec3,
}

impl Scaled {
    #[inline]
    fn new(rest: &TriangleRest, s: f64, x: &[DVec3; 3]) -> Self {
        let inv = 1.0 / s;
        let al = rest.alpha.map(|a| a * inv);
        let be = rest.beta.map(|b| b * inv);
        Self {
            area: rest.area * s * s,
            al,
            be,
            wu: al[0] * x[0] + al[1] * x[1] + al[2] * x[2],
            wv: be[0] * x[0] + be[1] * x[1] + be[2] * x[2],
        }
    }
}

/// The shear condition's gradient `∂(w_u·w_v)/∂xᵢ = αᵢ·w_v + βᵢ·w_u`.
#[inline]
fn shear_gradient(al: &[f64; 3], be: &[f64; 3], wu: DVec3, wv: DVec3) -> [DVec3; 3] {
    [0, 1, 2].map(|i| al[i] * wv + be[i] * wu)
}

/// Stretch (warp and weft) and shear of one triangle at pattern scale `s`.
#[must_use]
pub fn membrane(
    rest: &TriangleRest,
    m: &Membrane,
    s: f64,
    x: &[DVec3; 3],
    v: &[DVec3; 3],
    jac: Jacobian,
) -> ElementEval<3> {
    let mut out = ElementEval::<3>::ZERO;
    let Scaled {
        area,
        al,
        be,
        wu,
        wv,
    } = Scaled::new(rest, s, x);
    for (w, co, k, kd) in [(wu, &al, m.k_weft, m.d_weft), (wv, &be, m.k_warp, m.d_warp)] {
        let len = w.length();
        if len <= 1e-300 {
            continue;
        }
        let n = w / len;
        let c = len - 1.0;
        let g = [co[0] * n, co[1] * n, co[2] * n];
        let p = (DMat3::IDENTITY - outer(n, n)) * (1.0 / len);
        let keep = match jac {
            Jacobian::Exact => true,
            Jacobian::Definite => c > 0.0,
        };
        let cond = Condition {
            k: k * area,
            kd: kd * area,
            c,
            g,
        };
        add_condition(
            &mut out,
            cond,
            v,
            keep.then_some(|i, j| p * (co[i] * co[j])),
        );
    }
    let c = wu.dot(wv);
    let g = shear_gradient(&al, &be, wu, wv);
    let cond = Condition {
        k: m.k_shear * area,
        kd: m.d_shear * area,
        c,
        g,
    };
    add_condition(
        &mut out,
        cond,
        v,
        (jac == Jacobian::Exact)
            .then_some(|i, j| DMat3::from_diagonal(DVec3::splat(al[i] * be[j] + be[i] * al[j]))),
    );
    out
}

/// The forces of [`membrane`] alone (stretch, shear and their damping), without the
/// Jacobians: what a reader of the cloth's internal forces needs, at a sixth of the work.
#[must_use]
pub fn membrane_force(
    rest: &TriangleRest,
    m: &Membrane,
    s: f64,
    x: &[DVec3; 3],
    v: &[DVec3; 3],
) -> [DVec3; 3] {
    let Scaled {
        area,
        al,
        be,
        wu,
        wv,
    } = Scaled::new(rest, s, x);
    let mut f = [DVec3::ZERO; 3];
    for (w, co, k, kd) in [(wu, &al, m.k_weft, m.d_weft), (wv, &be, m.k_warp, m.d_warp)] {
        let len = w.length();
        if len <= 1e-300 {
            continue;
        }
        let n = w / len;
        let wdot = co[0] * v[0] + co[1] * v[1] + co[2] * v[2];
        let sf = area * (k * (len - 1.0) + kd * n.dot(wdot));
        for i in 0..3 {
            f[i] -= (co[i] * sf) * n;
        }
    }
    let g = shear_gradient(&al, &be, wu, wv);
    let cdot = g[0].dot(v[0]) + g[1].dot(v[1]) + g[2].dot(v[2]);
    let sf = area * (m.k_shear * wu.dot(wv) + m.d_shear * cdot);
    for i in 0..3 {
        f[i] -= sf * g[i];
    }
    f
}

/// One triangle's membrane contribution to an implicit-Euler step of size `h`, with the
/// [`Jacobian::Definite`] position Jacobian: the right-hand side `h·fᵢ + h²·Σⱼ Kᵢⱼ·vⱼ` of each
/// corner and the nine blocks `−(h²·Kᵢⱼ + h·Dᵢⱼ)`, row-major (`blocks[3i + j]`).
///
/// The same quantities as assembling [`membrane`]'s output, computed from the structure of the
/// Jacobians (a stretch condition's blocks are `αᵢαⱼ` times one symmetric 3×3 matrix, the
/// shear's are `gᵢgⱼᵀ`, and `blocks[3j + i] = blocks[3i + j]ᵀ`) instead of per block; equal
/// up to rounding (checked by a test).
#[must_use]
pub fn membrane_step(
    rest: &TriangleRest,
    m: &Membrane,
    s: f64,
    x: &[DVec3; 3],
    v: &[DVec3; 3],
    h: f64,
) -> ([DVec3; 3], [DMat3; 9]) {
    let Scaled {
        area,
        al,
        be,
        wu,
        wv,
    } = Scaled::new(rest, s, x);
    let h2 = h * h;
    let mut rhs = [DVec3::ZERO; 3];
    // Per stretch condition: blocks αᵢαⱼ·S, rhs h·fᵢ + h²·αᵢ·(K·ẇ).
    let mut stretch = [DMat3::ZERO; 2];
    for (q, (w, co, k, kd)) in [(wu, &al, m.k_weft, m.d_weft), (wv, &be, m.k_warp, m.d_warp)]
        .into_iter()
        .enumerate()
    {
        let len = w.length();
        if len <= 1e-300 {
            continue;
        }
        let n = w / len;
        let c = len - 1.0;
        let (k, kd) = (k * area, kd * area);
        let wdot = co[0] * v[0] + co[1] * v[1] + co[2] * v[2];
        let cdot = n.dot(wdot);
        let nn = outer(n, n);
        // −K / (αᵢαⱼ): k·n nᵀ, plus the curvature k·c·(I − n nᵀ)/|w| under tension.
        let mut kn = k * nn;
        if c > 0.0 {
            kn += (DMat3::IDENTITY - nn) * (k * c / len);
        }
        let kw = kn * wdot;
        let sf = k * c + kd * cdot;
        for i in 0..3 {
            rhs[i] -= co[i] * (h * sf * n + h2 * kw);
        }
        stretch[q] = h2 * kn + (h * kd) * nn;
    }
    // Shear (Gauss–Newton): gᵢ = αᵢ·w_v + βᵢ·w_u, blocks (h²k + h·k_d)·gᵢgⱼᵀ.
    let c = wu.dot(wv);
    let g = shear_gradient(&al, &be, wu, wv);
    let (k, kd) = (m.k_shear * area, m.d_shear * area);
    let cdot = g[0].dot(v[0]) + g[1].dot(v[1]) + g[2].dot(v[2]);
    let sf = h * (k * c + kd * cdot) + h2 * k * cdot;
    for i in 0..3 {
        rhs[i] -= sf * g[i];
    }
    let ks = h2 * k + h * kd;
    let mut blocks = [DMat3::ZERO; 9];
    for i in 0..3 {
        for j in i..3 {
            let b = (al[i] * al[j]) * stretch[0]
                + (be[i] * be[j]) * stretch[1]
                + outer(ks * g[i], g[j]);
            blocks[3 * i + j] = b;
            blocks[3 * j + i] = b.transpose();
        }
    }
    (rhs, blocks)
}

/// Rest data of one bending hinge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hinge {
    /// `[x₀, x₁, x₂, x₃]`: the edge, then the opposite vertex of each triangle.
    pub vertices: [u32; 4],
    /// The cotangent weights `K` (sum to zero).
    pub weights: [f64; 4],
    /// `1 / (A₁ + A₂)` at pattern scale 1, 1/m².
    pub inv_area: f64,
}

/// Cotangent of the corner at `p` of triangle `(p, q, r)`.
fn cot(p: DVec2, q: DVec2, r: DVec2) -> f64 {
    let a = q - p;
    let b = r - p;
    a.dot(b) / a.perp_dot(b).abs()
}

impl Hinge {
    /// A hinge from the rest corners of its two triangles: `t1 = (x₀, x₁, x₂)` and
    /// `t2 = (x₀, x₁, x₃)`, each given in its own pattern (2D) frame. `None` if degenerate.
    #[must_use]
    pub fn new(vertices: [u32; 4], t1: [DVec2; 3], t2: [DVec2; 3]) -> Option<Self> {
        let c01 = cot(t1[0], t1[1], t1[2]);
        let c03 = cot(t1[1], t1[2], t1[0]);
        let c02 = cot(t2[0], t2[1], t2[2]);
        let c04 = cot(t2[1], t2[2], t2[0]);
        let a1 = 0.5 * (t1[1] - t1[0]).perp_dot(t1[2] - t1[0]).abs();
        let a2 = 0.5 * (t2[1] - t2[0]).perp_dot(t2[2] - t2[0]).abs();
        let h = Self {
            vertices,
            weights: [c03 + c04, c01 + c02, -c01 - c03, -c02 - c04],
            inv_area: 1.0 / (a1 + a2),
        };
        (h.weights.iter().all(|w| w.is_finite()) && h.inv_area.is_finite()).then_some(h)
    }
}

/// Quadratic bending of one hinge: bending stiffness `b` (N·m), damping `bd` (N·m·s), pattern
/// scale `s`.
#[must_use]
pub fn bending(
    h: &Hinge,
    b: f64,
    bd: f64,
    s: f64,
    x: &[DVec3; 4],
    v: &[DVec3; 4],
) -> ElementEval<4> {
    let mut out = ElementEval::<4>::ZERO;
    let c = h.inv_area / (s * s);
    let k = &h.weights;
    let w: DVec3 = (0..4).map(|i| k[i] * x[i]).sum();
    let wd: DVec3 = (0..4).map(|i| k[i] * v[i]).sum();
    out.energy = 0.5 * b * c * w.length_squared();
    for i in 0..4 {
        out.force[i] = -c * k[i] * (b * w + bd * wd);
        for j in 0..4 {
            let kk = c * k[i] * k[j];
            out.dfdx[i][j] = DMat3::from_diagonal(DVec3::splat(-b * kk));
            out.dfdv[i][j] = DMat3::from_diagonal(DVec3::splat(-bd * kk));
        }
    }
    out
}

/// A zero-length spring of stiffness `k` (N/m) and damping `kd` (N·s/m) between two vertices.
#[must_use]
pub fn seam_spring(k: f64, kd: f64, x: &[DVec3; 2], v: &[DVec3; 2]) -> ElementEval<2> {
    let d = x[0] - x[1];
    let dv = v[0] - v[1];
    let f = -k * d - kd * dv;
    let id = DMat3::IDENTITY;
    ElementEval {
        energy: 0.5 * k * d.length_squared(),
        force: [f, -f],
        dfdx: [[-k * id, k * id], [k * id, -k * id]],
        dfdv: [[-kd * id, kd * id], [kd * id, -kd * id]],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn rel_err(a: f64, b: f64, scale: f64) -> f64 {
        (a - b).abs() / scale.max(1e-300)
    }

    fn mat_entry(m: &DMat3, r: usize, c: usize) -> f64 {
        m.col(c)[r]
    }

    /// Central-difference checks of energy→force (at v = 0), force→∂f/∂x (at v = 0) and
    /// force→∂f/∂v for an element evaluator. Errors are relative to the largest entry.
    fn check_fd<const N: usize>(
        eval: impl Fn(&[DVec3; N], &[DVec3; N]) -> ElementEval<N>,
        x: [DVec3; N],
        v: [DVec3; N],
        h: f64,
        tol: f64,
    ) {
        let zero = [DVec3::ZERO; N];
        let e0 = eval(&x, &zero);
        let fscale = e0
            .force
            .iter()
            .map(|f| f.abs().max_element())
            .fold(0.0, f64::max);
        let kscale = e0
            .dfdx
            .iter()
            .flatten()
            .map(|m| m.abs().to_cols_array().iter().cloned().fold(0.0, f64::max))
            .fold(0.0, f64::max);
        let lscale = x
            .iter()
            .map(|p| p.abs().max_element())
            .fold(0.0, f64::max)
            .max(1e-3);
        let hx = h * lscale;
        for j in 0..N {
            for c in 0..3 {
                let mut xp = x;
                let mut xm = x;
                xp[j][c] += hx;
                xm[j][c] -= hx;
                let ep = eval(&xp, &zero);
                let em = eval(&xm, &zero);
                let fd_f = -(ep.energy - em.energy) / (2.0 * hx);
                let err = rel_err(fd_f, e0.force[j][c], fscale);
                assert!(
                    err < tol,
                    "force[{j}][{c}]: fd {fd_f} vs {} (rel {err:e})",
                    e0.force[j][c]
                );
                for i in 0..N {
                    for r in 0..3 {
                        let fd_k = (ep.force[i][r] - em.force[i][r]) / (2.0 * hx);
                        let an = mat_entry(&e0.dfdx[i][j], r, c);
                        let err = rel_err(fd_k, an, kscale);
                        assert!(
                            err < tol,
                            "dfdx[{i}][{j}]({r},{c}): fd {fd_k} vs {an} (rel {err:e})"
                        );
                    }
                }
            }
        }
        // Velocity Jacobian: the force is affine in v.
        let ev = eval(&x, &v);
        let dscale = ev
            .dfdv
            .iter()
            .flatten()
            .map(|m| m.abs().to_cols_array().iter().cloned().fold(0.0, f64::max))
            .fold(0.0, f64::max)
            .max(1e-300);
        let hv = 1e-3;
        for j in 0..N {
            for c in 0..3 {
                let mut vp = v;
                let mut vm = v;
                vp[j][c] += hv;
                vm[j][c] -= hv;
                let fp = eval(&x, &vp);
                let fm = eval(&x, &vm);
                for i in 0..N {
                    for r in 0..3 {
                        let fd = (fp.force[i][r] - fm.force[i][r]) / (2.0 * hv);
                        let an = mat_entry(&ev.dfdv[i][j], r, c);
                        let err = rel_err(fd, an, dscale);
                        assert!(
                            err < tol,
                            "dfdv[{i}][{j}]({r},{c}): fd {fd} vs {an} (rel {err:e})"
                        );
                    }
                }
            }
        }
    }

    fn mem() -> Membrane {
        Membrane {
            k_weft: 900.0,
            k_warp: 1300.0,
            k_shear: 70.0,
            d_weft: 2.0,
            d_warp: 3.0,
            d_shear: 0.3,
        }
    }

    fn vel3() -> [DVec3; 3] {
        [
            DVec3::new(0.1, -0.2, 0.3),
            DVec3::new(-0.4, 0.05, 0.2),
            DVec3::new(0.0, 0.3, -0.1),
        ]
    }

    /// The tests' rest triangle (2 cm, slightly sheared).
    fn test_rest() -> TriangleRest {
        let uv = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.02, 0.0),
            DVec2::new(0.004, 0.018),
        ];
        TriangleRest::new(uv).expect("valid")
    }

    /// Stretched, compressed, sheared and tilted corners of [`test_rest`]'s triangle, with
    /// two pattern scales.
    fn test_states() -> Vec<([DVec3; 3], f64)> {
        let base = [
            DVec3::new(0.1, 0.2, 0.0),
            DVec3::new(0.12, 0.2, 0.0),
            DVec3::new(0.104, 0.218, 0.0),
        ];
        [(1.03, 0.0, 1.0), (0.97, 0.004, 1.0), (1.01, -0.003, 1.2)]
            .into_iter()
            .map(|(stretch, tilt, s)| {
                let mut x = base.map(|p| (p - base[0]) * stretch + base[0]);
                x[1].z += tilt;
                x[2].x += 0.002;
                (x, s)
            })
            .collect()
    }

    fn max_abs(m: &DMat3) -> f64 {
        m.to_cols_array().iter().fold(0.0, |a, x| a.max(x.abs()))
    }

    #[test]
    fn membrane_step_matches_assembled_membrane() {
        let rest = test_rest();
        let h = 1.0 / 60.0;
        for (x, s) in test_states() {
            let v = vel3();
            let e = membrane(&rest, &mem(), s, &x, &v, Jacobian::Definite);
            let (rhs, blocks) = membrane_step(&rest, &mem(), s, &x, &v, h);
            let mut scale = 0.0f64;
            for i in 0..3 {
                for j in 0..3 {
                    let b = -(h * h) * e.dfdx[i][j] - h * e.dfdv[i][j];
                    scale = scale.max(max_abs(&b));
                }
            }
            for i in 0..3 {
                let mut r = h * e.force[i];
                for j in 0..3 {
                    r += (h * h) * (e.dfdx[i][j] * v[j]);
                    let b = -(h * h) * e.dfdx[i][j] - h * e.dfdv[i][j];
                    let d = max_abs(&(b - blocks[3 * i + j]));
                    assert!(d <= 1e-12 * scale, "block {i}{j}: {d:e} of {scale:e}");
                }
                let d = (r - rhs[i]).length();
                assert!(d <= 1e-12 * r.length().max(1e-300), "rhs {i}: {d:e}");
            }
        }
    }

    #[test]
    fn membrane_force_matches_membrane() {
        let rest = test_rest();
        for (x, s) in test_states() {
            let v = vel3();
            let e = membrane(&rest, &mem(), s, &x, &v, Jacobian::Exact);
            let f = membrane_force(&rest, &mem(), s, &x, &v);
            for i in 0..3 {
                let d = (f[i] - e.force[i]).length();
                assert!(d <= 1e-12 * e.force[i].length(), "corner {i}: {d:e}");
            }
        }
    }

    #[test]
    fn membrane_fd_stretched_and_compressed() {
        let rest = test_rest();
        // Stretched, sheared and rotated out of plane.
        let x = [
            DVec3::new(0.1, 0.2, 0.0),
            DVec3::new(0.123, 0.203, 0.004),
            DVec3::new(0.103, 0.221, -0.003),
        ];
        let m = mem();
        check_fd(
            |x, v| membrane(&rest, &m, 1.0, x, v, Jacobian::Exact),
            x,
            vel3(),
            1e-5,
            1e-6,
        );
        check_fd(
            |x, v| membrane(&rest, &m, 1.3, x, v, Jacobian::Exact),
            x,
            vel3(),
            1e-5,
            1e-6,
        );
        // Compressed.
        let xc = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.015, 0.001, 0.0),
            DVec3::new(0.003, 0.012, 0.002),
        ];
        check_fd(
            |x, v| membrane(&rest, &m, 1.0, x, v, Jacobian::Exact),
            xc,
            vel3(),
            1e-5,
            1e-6,
        );
    }

    #[test]
    fn membrane_fd_near_degenerate() {
        // A sliver: 1 cm base, 10 µm height (aspect ratio 1000).
        let uv = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.01, 0.0),
            DVec2::new(0.005, 1e-5),
        ];
        let rest = TriangleRest::new(uv).expect("valid");
        let x = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.0102, 0.0001, 0.0),
            DVec3::new(0.0051, 0.0000105, 0.000002),
        ];
        check_fd(
            |x, v| membrane(&rest, &mem(), 1.0, x, v, Jacobian::Exact),
            x,
            vel3(),
            1e-7,
            1e-6,
        );
    }

    #[test]
    fn definite_jacobian_is_nsd_and_exact_in_tension() {
        let uv = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.02, 0.0),
            DVec2::new(0.0, 0.02),
        ];
        let rest = TriangleRest::new(uv).expect("valid");
        let m = Membrane {
            k_shear: 0.0,
            d_shear: 0.0,
            ..mem()
        };
        let zero = [DVec3::ZERO; 3];
        // Pure tension, no shear: definite == exact.
        let xt = [
            DVec3::ZERO,
            DVec3::new(0.021, 0.0, 0.0),
            DVec3::new(0.0, 0.022, 0.0),
        ];
        let a = membrane(&rest, &m, 1.0, &xt, &zero, Jacobian::Exact);
        let b = membrane(&rest, &m, 1.0, &xt, &zero, Jacobian::Definite);
        assert_eq!(a.dfdx, b.dfdx);
        // Compressed and sheared: the definite Jacobian is negative semi-definite.
        let xc = [
            DVec3::ZERO,
            DVec3::new(0.015, 0.002, 0.001),
            DVec3::new(0.004, 0.013, 0.0),
        ];
        let d = membrane(&rest, &mem(), 1.0, &xc, &zero, Jacobian::Definite);
        // Check random quadratic forms zᵀKz ≤ 0.
        let mut rng = rand_pcg::Pcg64::seed_from_u64(12345);
        let mut rnd = || rng.random::<f64>() - 0.5;
        for _ in 0..200 {
            let z: [DVec3; 3] = std::array::from_fn(|_| DVec3::new(rnd(), rnd(), rnd()));
            let mut q = 0.0;
            for i in 0..3 {
                for j in 0..3 {
                    q += z[i].dot(d.dfdx[i][j] * z[j]);
                }
            }
            assert!(q <= 1e-9, "zᵀKz = {q}");
        }
    }

    #[test]
    fn bending_fd_and_flat_rest() {
        let t1 = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.02, 0.0),
            DVec2::new(0.008, 0.017),
        ];
        let t2 = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.02, 0.0),
            DVec2::new(0.011, -0.015),
        ];
        let h = Hinge::new([0, 1, 2, 3], t1, t2).expect("valid");
        assert!(h.weights.iter().sum::<f64>().abs() < 1e-12);
        // Flat rest embedded in 3D (rotated): zero energy and force.
        let rot = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 0.5).normalize(), 0.7);
        let flat: [DVec3; 4] =
            [t1[0], t1[1], t1[2], t2[2]].map(|p| rot * DVec3::new(p.x, p.y, 0.0) + DVec3::ONE);
        let zero = [DVec3::ZERO; 4];
        let e = bending(&h, 1e-5, 1e-6, 1.0, &flat, &zero);
        assert!(e.energy < 1e-20, "{}", e.energy);
        let mut bent = flat;
        bent[3] += rot * DVec3::new(0.0, 0.0, 0.004);
        let v = [DVec3::X, DVec3::Y, -DVec3::Z, DVec3::new(0.2, 0.1, 0.0)];
        check_fd(
            |x, v| bending(&h, 1e-5, 1e-6, 1.0, x, v),
            bent,
            v,
            1e-4,
            1e-6,
        );
        // Near-degenerate hinge (thin triangles).
        let t1 = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.02, 0.0),
            DVec2::new(0.01, 2e-5),
        ];
        let t2 = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.02, 0.0),
            DVec2::new(0.01, -3e-5),
        ];
        let h = Hinge::new([0, 1, 2, 3], t1, t2).expect("valid");
        let x = [t1[0], t1[1], t1[2], t2[2]].map(|p| DVec3::new(p.x, p.y, 0.0));
        let mut x = x;
        x[2].z = 1e-6;
        check_fd(|x, v| bending(&h, 1e-5, 1e-6, 1.0, x, v), x, v, 1e-4, 1e-6);
    }

    #[test]
    fn seam_fd() {
        let x = [DVec3::new(0.1, 0.2, 0.3), DVec3::new(0.12, 0.19, 0.31)];
        let v = [DVec3::X, DVec3::new(0.0, -0.3, 0.2)];
        check_fd(|x, v| seam_spring(500.0, 0.5, x, v), x, v, 1e-5, 1e-6);
    }

    #[test]
    fn internal_forces_conserve_momentum() {
        let rest = test_rest();
        let x = [
            DVec3::new(0.1, 0.2, 0.0),
            DVec3::new(0.125, 0.203, 0.004),
            DVec3::new(0.103, 0.225, -0.003),
        ];
        let e = membrane(&rest, &mem(), 1.0, &x, &vel3(), Jacobian::Exact);
        let f: DVec3 = e.force.iter().sum();
        let tau: DVec3 = (0..3).map(|i| x[i].cross(e.force[i])).sum();
        let scale = e.force[0].length();
        assert!(f.length() < 1e-12 * scale.max(1.0), "{f}");
        // Damping is not rotation-free for arbitrary v; torque check uses v = 0.
        let e0 = membrane(&rest, &mem(), 1.0, &x, &[DVec3::ZERO; 3], Jacobian::Exact);
        let tau0: DVec3 = (0..3).map(|i| x[i].cross(e0.force[i])).sum();
        assert!(tau0.length() < 1e-12 * scale, "{tau0} {tau}");
    }
}
