//! A warm start for a sequence of related solves: the best combination of the last two
//! solutions.
//!
//! An implicit integrator solves one system per step, and consecutive solutions are alike, so
//! CG usually starts from the last one. That guess can be worse than zero: a body held in a
//! contact settles into a small period-two wobble (`Δv` alternates in sign from step to
//! step), and the last `Δv` then points the wrong way. [`SubspaceWarmStart`] instead takes
//! the Galerkin projection onto the span `W` of the last two solutions (their free rows):
//! `x₀ = x_c + W·c` with `(WᵀA W)·c = Wᵀ(b − A·x_c)`, where `x_c` holds the prescribed rows.
//! It is the `A`-norm-closest point of that span to the solution, so it is never farther
//! than zero, the last solution or its negative. It costs one fused pass over the matrix
//! (three products) and a few dot products.
//!
//! Deterministic: the products are row-parallel with a fixed order within each row, and the
//! dot products run serially.

use crate::par::prelude::*;
use crate::sparse::{BlockMatrix, BlockPattern};
use glam::DMat3;
use glam::DVec3;

/// The last two solutions and scratch space (see the module docs).
#[derive(Debug, Default, Clone)]
pub struct SubspaceWarmStart {
    /// The last and the one before, free rows only (zero on constrained rows).
    prev: [Vec<DVec3>; 2],
    /// How many of `prev` hold a solution (0–2).
    count: usize,
    /// Per row: `(A·x_c, A·w₁, A·w₂)`.
    products: Vec<[DVec3; 3]>,
}

/// Rows per rayon task in the fused product.
const ROWS_PER_TASK: usize = 256;

/// Row `i` of `(A·x_c, A·w₁, A·w₂)` for `v = [x_c, w₁, w₂]`, the first only with `XC` and
/// the third only with `TWO` (zero otherwise); each sum in slot order.
#[inline(always)]
fn row_products<const XC: bool, const TWO: bool>(
    p: &BlockPattern,
    blocks: &[DMat3],
    v: [&[DVec3]; 3],
    i: usize,
) -> [DVec3; 3] {
    let (lo, hi) = p.row_range(i);
    let mut y = [DVec3::ZERO; 3];
    for (m, &j) in blocks[lo..hi].iter().zip(&p.cols()[lo..hi]) {
        let j = j as usize;
        if XC {
            y[0] += *m * v[0][j];
        }
        y[1] += *m * v[1][j];
        if TWO {
            y[2] += *m * v[2][j];
        }
    }
    y
}

impl SubspaceWarmStart {
    /// Forgets the recorded solutions. Not needed after a change of constraints (rows
    /// constrained now are masked out of the history) or of size (a history of another size is
    /// dropped).
    pub fn clear(&mut self) {
        self.count = 0;
    }

    /// Overwrites the free rows of `dv` with the warm start for `A·dv = b`; constrained rows of
    /// `dv` must hold their prescribed values and are kept. With no recorded solution the
    /// free rows are set to zero. Returns the number of recorded solutions used.
    ///
    /// The three products `A·x_c`, `A·w₁`, `A·w₂` share one pass over the matrix (the
    /// first is skipped when every prescribed row is zero).
    ///
    /// # Panics
    /// If the lengths of `b`, `constrained` and `dv` differ from `A`'s row count.
    #[cfg(test)]
    pub fn apply(
        &mut self,
        a: &BlockMatrix,
        b: &[DVec3],
        constrained: &[bool],
        dv: &mut [DVec3],
    ) -> usize {
        self.apply_with_product(a, b, constrained, dv, None)
    }

    /// [`SubspaceWarmStart::apply`], also writing `A·dv` (all rows) into `product` when
    /// solutions were used (the CG then skips its first product); returns the same count.
    ///
    /// # Panics
    /// As [`SubspaceWarmStart::apply`].
    pub fn apply_with_product(
        &mut self,
        a: &BlockMatrix,
        b: &[DVec3],
        constrained: &[bool],
        dv: &mut [DVec3],
        product: Option<&mut Vec<DVec3>>,
    ) -> usize {
        let n = dv.len();
        assert!(
            b.len() == n && constrained.len() == n && a.pattern.n() == n,
            "dimension mismatch"
        );
        for i in 0..n {
            if !constrained[i] {
                dv[i] = DVec3::ZERO;
            }
        }
        // a history of another size (pattern changed) is dropped; rows constrained now but
        // free when recorded are zeroed (the start must keep their prescribed values, and
        // the product must be A·dv for exactly that dv)
        if self.prev[..self.count.min(2)].iter().any(|p| p.len() != n) {
            self.count = 0;
        }
        let k = self.count.min(2);
        if k == 0 {
            return 0;
        }
        for p in &mut self.prev[..k] {
            for (x, &c) in p.iter_mut().zip(constrained) {
                if c {
                    *x = DVec3::ZERO;
                }
            }
        }
        let with_xc = (0..n).any(|i| constrained[i] && dv[i] != DVec3::ZERO);
        let (p, blocks) = (&*a.pattern, &a.blocks);
        let (w1, w2) = (&self.prev[0], &self.prev[1]);
        let xc = &*dv;
        self.products.resize(n, [DVec3::ZERO; 3]);
        // one loop per combination of products, with no test per block
        let products = self
            .products
            .par_iter_mut()
            .enumerate()
            .with_min_len(ROWS_PER_TASK);
        let v = [xc, w1, w2];
        match (with_xc, k == 2) {
            (false, false) => {
                products.for_each(|(i, out)| *out = row_products::<false, false>(p, blocks, v, i))
            }
            (false, true) => {
                products.for_each(|(i, out)| *out = row_products::<false, true>(p, blocks, v, i))
            }
            (true, false) => {
                products.for_each(|(i, out)| *out = row_products::<true, false>(p, blocks, v, i))
            }
            (true, true) => {
                products.for_each(|(i, out)| *out = row_products::<true, true>(p, blocks, v, i))
            }
        }
        // Galerkin system (WᵀA W)·c = Wᵀ(b − A·x_c), serial sums in row order.
        let mut g = [[0.0; 2]; 2];
        let mut r = [0.0; 2];
        for i in 0..n {
            if constrained[i] {
                continue;
            }
            let [ac, a1, a2] = self.products[i];
            let rc = b[i] - ac;
            g[0][0] += w1[i].dot(a1);
            r[0] += w1[i].dot(rc);
            if k == 2 {
                g[0][1] += w1[i].dot(a2);
                g[1][0] += w2[i].dot(a1);
                g[1][1] += w2[i].dot(a2);
                r[1] += w2[i].dot(rc);
            }
        }
        // Drop the older direction if the two are (nearly) parallel in the A-norm.
        let det = g[0][0] * g[1][1] - g[0][1] * g[1][0];
        let c = if k == 2 && g[0][0] > 0.0 && g[1][1] > 0.0 && det > 1e-10 * g[0][0] * g[1][1] {
            [
                (r[0] * g[1][1] - g[0][1] * r[1]) / det,
                (g[0][0] * r[1] - g[1][0] * r[0]) / det,
            ]
        } else if g[0][0] > 0.0 {
            [r[0] / g[0][0], 0.0]
        } else if k == 2 && g[1][1] > 0.0 {
            [0.0, r[1] / g[1][1]]
        } else {
            [0.0, 0.0]
        };
        if !(c[0].is_finite() && c[1].is_finite()) {
            return 0;
        }
        for i in 0..n {
            if !constrained[i] {
                dv[i] = if k == 2 {
                    c[0] * w1[i] + c[1] * w2[i]
                } else {
                    c[0] * w1[i]
                };
            }
        }
        if let Some(out) = product {
            out.clear();
            out.extend(
                self.products
                    .iter()
                    .map(|[ac, a1, a2]| *ac + c[0] * *a1 + c[1] * *a2),
            );
        }
        k
    }

    /// Records a solution (its free rows) for the next [`SubspaceWarmStart::apply`].
    pub fn record(&mut self, dv: &[DVec3], constrained: &[bool]) {
        self.prev.swap(0, 1);
        let p = &mut self.prev[0];
        p.clear();
        p.extend(
            dv.iter()
                .zip(constrained)
                .map(|(x, &c)| if c { DVec3::ZERO } else { *x }),
        );
        if p.iter().any(|x| !x.is_finite()) {
            self.count = 0;
            return;
        }
        self.count = (self.count + 1).min(2);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::tests::{spd_with, uniform};

    /// `Σ aᵢ·bᵢ` over the free rows, in row order.
    fn dot(a: &[DVec3], b: &[DVec3], constrained: &[bool]) -> f64 {
        let mut s = 0.0;
        for i in 0..a.len() {
            if !constrained[i] {
                s += a[i].dot(b[i]);
            }
        }
        s
    }

    fn vector(n: usize, seed: u64) -> Vec<DVec3> {
        let mut rnd = uniform(seed);
        (0..n).map(|_| DVec3::new(rnd(), rnd(), rnd())).collect()
    }

    fn times(a: &BlockMatrix, x: &[DVec3]) -> Vec<DVec3> {
        let mut y = vec![DVec3::ZERO; x.len()];
        a.mul_vec(x, &mut y);
        y
    }

    /// A solution in the span of the last two (with its own prescribed rows) comes back
    /// exactly; the prescribed rows are kept.
    #[test]
    fn recovers_a_solution_in_the_span() {
        let n = 300;
        let a = spd_with(n, 12);
        let c: Vec<bool> = (0..n).map(|i| i % 17 == 0).collect();
        let (x1, x2) = (vector(n, 1), vector(n, 2));
        let x: Vec<DVec3> = x1
            .iter()
            .zip(&x2)
            .map(|(p, q)| 0.3 * *p - 2.0 * *q)
            .collect();
        let b = times(&a, &x);
        let mut ws = SubspaceWarmStart::default();
        ws.record(&x2, &c);
        ws.record(&x1, &c);
        let mut dv: Vec<DVec3> = (0..n)
            .map(|i| if c[i] { x[i] } else { DVec3::splat(9.0) })
            .collect();
        assert_eq!(ws.apply(&a, &b, &c, &mut dv), 2);
        for i in 0..n {
            assert!(
                (dv[i] - x[i]).length() < 1e-10,
                "row {i}: {} vs {}",
                dv[i],
                x[i]
            );
        }
    }

    /// For any right-hand side the start's residual is orthogonal to both recorded directions
    /// (the Galerkin condition, which makes it the A-norm-closest point of their span), and
    /// its error energy is no larger than that of zero, the last solution or its negative.
    #[test]
    fn start_is_the_best_point_of_the_span() {
        let n = 400;
        let a = spd_with(n, 15);
        let c: Vec<bool> = (0..n).map(|i| i % 13 == 0).collect();
        let (w1, w2) = (vector(n, 3), vector(n, 4));
        let b = vector(n, 5);
        let prescribed = vector(n, 6);
        let mut ws = SubspaceWarmStart::default();
        ws.record(&w2, &c);
        ws.record(&w1, &c);
        let mut x0: Vec<DVec3> = (0..n)
            .map(|i| if c[i] { prescribed[i] } else { DVec3::ZERO })
            .collect();
        // b − A·x_c on the free rows, with x_c the prescribed rows alone
        let ac = times(&a, &x0);
        let rc: Vec<DVec3> = (0..n).map(|i| b[i] - ac[i]).collect();
        ws.apply(&a, &b, &c, &mut x0);
        let free = |x: &[DVec3]| -> Vec<DVec3> {
            (0..n)
                .map(|i| if c[i] { DVec3::ZERO } else { x[i] })
                .collect()
        };
        let norm = |v: &[DVec3]| dot(v, v, &c).sqrt();
        let xf = free(&x0);
        let ax = times(&a, &xf);
        let r: Vec<DVec3> = (0..n).map(|i| rc[i] - ax[i]).collect();
        for w in [&w1, &w2] {
            let g = dot(w, &r, &c).abs();
            assert!(g <= 1e-10 * norm(w) * norm(&b), "not Galerkin: {g:e}");
        }
        // ½·xᵀA_ff·x − xᵀ(b − A·x_c) over the free rows: the solution minimises it.
        let energy = |xf: &[DVec3]| 0.5 * dot(xf, &times(&a, xf), &c) - dot(xf, &rc, &c);
        let e0 = energy(&xf);
        let minus: Vec<DVec3> = w1.iter().map(|w| -*w).collect();
        for other in [vec![DVec3::ZERO; n], free(&w1), free(&minus), free(&w2)] {
            assert!(e0 <= energy(&other), "{e0} > {}", energy(&other));
        }
    }

    /// With one recorded solution the start is its best multiple: a solution that flipped
    /// sign (a period-two wobble) comes back exactly.
    #[test]
    fn one_solution_gives_its_best_multiple() {
        let n = 200;
        let a = spd_with(n, 9);
        let c: Vec<bool> = (0..n).map(|i| i % 7 == 0).collect();
        let w: Vec<DVec3> = vector(n, 9)
            .into_iter()
            .enumerate()
            .map(|(i, x)| if c[i] { DVec3::ZERO } else { x })
            .collect();
        let x: Vec<DVec3> = w.iter().map(|x| -1.5 * *x).collect();
        let b = times(&a, &x);
        let mut ws = SubspaceWarmStart::default();
        ws.record(&w, &c);
        let mut dv = vec![DVec3::ZERO; n];
        assert_eq!(ws.apply(&a, &b, &c, &mut dv), 1);
        for i in 0..n {
            assert!((dv[i] - x[i]).length() < 1e-12, "row {i}");
        }
    }

    /// Rows that were free when the history was recorded and are constrained now keep their
    /// prescribed values, and the product handed over is `A·dv` for the start as returned;
    /// a history of another size is dropped.
    #[test]
    fn history_follows_a_changed_mask() {
        let n = 300;
        let a = spd_with(n, 12);
        let c_then = vec![false; n];
        let c_now: Vec<bool> = (0..n).map(|i| i % 5 == 0).collect();
        let b = vector(n, 11);
        let mut ws = SubspaceWarmStart::default();
        ws.record(&vector(n, 12), &c_then);
        ws.record(&vector(n, 13), &c_then);
        let prescribed = vector(n, 14);
        let mut dv: Vec<DVec3> = (0..n)
            .map(|i| if c_now[i] { prescribed[i] } else { DVec3::ZERO })
            .collect();
        let mut product = Vec::new();
        assert_eq!(
            ws.apply_with_product(&a, &b, &c_now, &mut dv, Some(&mut product)),
            2
        );
        let exact = times(&a, &dv);
        for i in 0..n {
            if c_now[i] {
                assert_eq!(dv[i], prescribed[i], "row {i} lost its prescribed value");
            }
            assert!((product[i] - exact[i]).length() <= 1e-12 * (1.0 + exact[i].length()));
        }
        let mut small = vec![DVec3::ZERO; n - 1];
        let a_small = spd_with(n - 1, 12);
        assert_eq!(
            ws.apply(&a_small, &b[..n - 1], &c_now[..n - 1], &mut small),
            0
        );
    }

    /// Without a recorded solution the free rows start at zero; a non-finite solution is not
    /// recorded (the history restarts).
    #[test]
    fn empty_or_broken_history_starts_at_zero() {
        let n = 50;
        let a = spd_with(n, 5);
        let c: Vec<bool> = (0..n).map(|i| i == 0).collect();
        let b = vector(n, 7);
        let mut ws = SubspaceWarmStart::default();
        let mut dv = vec![DVec3::ONE; n];
        assert_eq!(ws.apply(&a, &b, &c, &mut dv), 0);
        assert_eq!(dv[0], DVec3::ONE);
        assert!(dv[1..].iter().all(|x| *x == DVec3::ZERO));
        let mut bad = vector(n, 8);
        bad[3].y = f64::NAN;
        ws.record(&bad, &c);
        let mut dv = vec![DVec3::ONE; n];
        assert_eq!(ws.apply(&a, &b, &c, &mut dv), 0);
        assert!(dv[1..].iter().all(|x| *x == DVec3::ZERO));
    }
}
