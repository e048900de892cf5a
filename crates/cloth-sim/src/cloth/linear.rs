//! The linear forces as scalar matrices on the sparsity pattern: bending (its wing couplings
//! lumped, [`WingCouplings`]), seams and air drag.

use super::topology::{prefix, slot};
use crate::error::ClothError;
use crate::forces::Hinge;
use glam::DVec3;
use snug_numerics::sparse::BlockPattern;

/// The linear forces' matrices, one scalar (× I) per slot of the sparsity pattern.
#[derive(Debug)]
pub(super) struct LinearForces {
    /// The bending Hessian at scale 1, wing couplings lumped.
    pub(super) bend_l: Vec<f64>,
    /// The bending couplings left out of `bend_l`'s pattern.
    pub(super) wings: WingCouplings,
    /// The unit seam Laplacian.
    pub(super) seam_l: Vec<f64>,
    /// Minus the lumped vertex area on the diagonal (drag).
    pub(super) drag_l: Vec<f64>,
}

impl LinearForces {
    /// The matrices of `hinges` (bending stiffness `bending`, N·m), `seams` and the lumped
    /// vertex areas `varea` on `pattern`.
    pub(super) fn new(
        pattern: &BlockPattern,
        hinges: &[Hinge],
        bending: f64,
        seams: &[[u32; 2]],
        varea: &[f64],
    ) -> Result<Self, ClothError> {
        let nnz = pattern.nnz();
        let n = varea.len();
        let mut bend_l = vec![0.0; nnz];
        let mut wing_pairs = Vec::new();
        for h in hinges {
            for a in 0..4 {
                for b in 0..4 {
                    let (i, j) = (h.vertices[a], h.vertices[b]);
                    let l = -bending * h.inv_area * h.weights[a] * h.weights[b];
                    match pattern.slot(i, j) {
                        Some(s) => bend_l[s] += l,
                        None => {
                            bend_l[slot(pattern, i, i)?] -= l.abs();
                            wing_pairs.push((i, j, l));
                        }
                    }
                }
            }
        }
        let wings = WingCouplings::new(n, wing_pairs);
        let mut seam_l = vec![0.0; nnz];
        for &[a, b] in seams {
            if a == b {
                continue;
            }
            seam_l[slot(pattern, a, a)?] -= 1.0;
            seam_l[slot(pattern, b, b)?] -= 1.0;
            seam_l[slot(pattern, a, b)?] += 1.0;
            seam_l[slot(pattern, b, a)?] += 1.0;
        }
        let mut drag_l = vec![0.0; nnz];
        for i in 0..n {
            drag_l[pattern.diag_slot(i)] = -varea[i];
        }
        Ok(Self {
            bend_l,
            wings,
            seam_l,
            drag_l,
        })
    }
}

/// The bending couplings between two vertices that share no triangle edge or seam: the wing
/// vertices of a hinge (`x₂`, `x₃`). Keeping them in the system's sparsity pattern would make
/// its stencil two rings wide and the cloth's Cholesky factor 2–3 times as costly, so the
/// implicit matrix lumps each onto the diagonal instead: an off-diagonal `l·I` (`l` from
/// `bend_l`'s terms) is dropped and `|l|·I` subtracted from the vertex's diagonal. The
/// difference to the exact bending Hessian, `|l|(E_pp + E_qq) ± l(E_pq + E_qp)` per pair, is
/// positive semidefinite, so the matrix stays an over-estimate of the stiffness (stable, like
/// the definite membrane Jacobian). The forces stay exact: the right-hand side adds back
/// `(L − L̃)·x` (and the same for the bending damping), so the static equilibria and the force
/// the coupling sees do not change; only the implicit step damps these modes slightly more.
#[derive(Debug, Default)]
pub(super) struct WingCouplings {
    /// CSR over vertices: `partner[ptr[p]..ptr[p + 1]]` with coefficients `l`.
    ptr: Vec<u32>,
    /// The partners, vertex by vertex.
    pub(super) partner: Vec<u32>,
    /// Their coefficients.
    l: Vec<f64>,
}

impl WingCouplings {
    /// From `(p, q, l)` entries (both orders present; repeats summed per entry).
    pub(super) fn new(n: usize, mut pairs: Vec<(u32, u32, f64)>) -> Self {
        pairs.sort_unstable_by_key(|&(p, q, _)| (p, q));
        let mut count = vec![0u32; n + 1];
        for &(p, _, _) in &pairs {
            count[p as usize + 1] += 1;
        }
        Self {
            ptr: prefix(&mut count),
            partner: pairs.iter().map(|e| e.1).collect(),
            l: pairs.iter().map(|e| e.2).collect(),
        }
    }

    /// `((L − L̃)·(x + bd·v))_p` at scale 1: the exact minus the lumped bending matrix applied
    /// to the positions and, scaled by the relative bending damping `bd`, the velocities.
    pub(super) fn force(&self, p: usize, x: &[DVec3], v: &[DVec3], bd: f64) -> DVec3 {
        let (a, b) = (self.ptr[p] as usize, self.ptr[p + 1] as usize);
        let mut f = DVec3::ZERO;
        for (&q, &l) in self.partner[a..b].iter().zip(&self.l[a..b]) {
            let q = q as usize;
            f += l.abs() * (x[p] + bd * v[p]) + l * (x[q] + bd * v[q]);
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use crate::cloth::Cloth;
    use crate::forces;
    use crate::garments::{self, Placement};
    use crate::{ClothParams, Fabric};
    use glam::DVec3;

    /// The assembled linear bending matrix reproduces the per-hinge forces.
    #[test]
    fn assembled_bending_matches_elements() {
        let g = garments::rectangle(0.1, 0.1, 0.02, Placement::default()).expect("rect");
        let fabric = Fabric::preset("denim").expect("denim");
        let mut cloth =
            Cloth::from_garment(g, fabric.clone(), ClothParams::default()).expect("build");
        for (i, p) in cloth.x.iter_mut().enumerate() {
            p.z += 0.003 * ((i * 7 % 5) as f64 - 2.0);
        }
        let mut f_el = vec![DVec3::ZERO; cloth.x.len()];
        let z = [DVec3::ZERO; 4];
        for h in &cloth.hinges {
            let xs = h.vertices.map(|i| cloth.x[i as usize]);
            let e = forces::bending(h, fabric.bending, 0.0, 1.0, &xs, &z);
            for c in 0..4 {
                f_el[h.vertices[c] as usize] += e.force[c];
            }
        }
        for i in 0..cloth.x.len() {
            let (a, b) = cloth.pattern.row_range(i);
            let f: DVec3 = (a..b)
                .map(|s| cloth.bend_l[s] * cloth.x[cloth.pattern.col(s) as usize])
                .sum::<DVec3>()
                + cloth.wings.force(i, &cloth.x, &cloth.v, 0.0);
            assert!(
                (f - f_el[i]).length() <= 1e-12 + 1e-9 * f_el[i].length(),
                "{i}: {f} {}",
                f_el[i]
            );
        }
    }
}
