//! What can be read off a cloth's state: strains, energies and internal forces.

use super::Cloth;
use crate::forces::{self, Jacobian, Membrane};
use glam::DVec3;
use snug_numerics::gather::{gather3, gather4};

impl Cloth {
    /// Per-triangle `[warp, weft, shear]` strain relative to the current rest shape:
    /// `|w_v| − 1`, `|w_u| − 1` and `w_u·w_v` (≈ the shear angle in radians for small strain).
    #[must_use]
    pub fn triangle_strains(&self) -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        self.triangle_strains_into(&mut out);
        out
    }

    /// [`Cloth::triangle_strains`] into `out` (cleared first; no allocation once `out` has the
    /// capacity).
    pub fn triangle_strains_into(&self, out: &mut Vec<[f64; 3]>) {
        let s = self.rest_scale();
        out.clear();
        out.extend(
            self.triangles
                .iter()
                .zip(&self.rest)
                .map(|(t, r)| r.strain(&gather3(&self.x, t), s)),
        );
    }

    /// The largest stretch strain (warp or weft, positive = elongation) over all triangles.
    #[must_use]
    pub fn max_strain(&self) -> f64 {
        let s = self.rest_scale();
        self.triangles
            .iter()
            .zip(&self.rest)
            .map(|(t, r)| {
                let e = r.strain(&gather3(&self.x, t), s);
                e[0].max(e[1])
            })
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Kinetic energy, J.
    #[must_use]
    pub fn kinetic_energy(&self) -> f64 {
        self.v
            .iter()
            .zip(&self.mass)
            .map(|(v, m)| 0.5 * m * v.length_squared())
            .sum()
    }

    /// The membrane stiffnesses and damping of the fabric and parameters.
    pub(super) fn membrane(&self) -> Membrane {
        let f = &self.fabric;
        let d = &self.params.damping;
        Membrane {
            k_weft: f.stretch_weft,
            k_warp: f.stretch_warp,
            k_shear: f.shear,
            d_weft: d.stretch * f.stretch_weft,
            d_warp: d.stretch * f.stretch_warp,
            d_shear: d.shear * f.shear,
        }
    }

    /// Internal (elastic, damping and seam) forces at the current state, N. Excludes gravity,
    /// drag and constraints. For diagnostics and tests; allocates (see
    /// [`Cloth::internal_forces_into`]).
    #[must_use]
    pub fn internal_forces(&self) -> Vec<DVec3> {
        let mut f = Vec::new();
        self.internal_forces_into(&mut f);
        f
    }

    /// [`Cloth::internal_forces`] into `f` (resized to one entry per vertex; no allocation once
    /// `f` has the capacity).
    pub fn internal_forces_into(&self, f: &mut Vec<DVec3>) {
        let s = self.rest_scale();
        let m = self.membrane();
        f.clear();
        f.resize(self.x.len(), DVec3::ZERO);
        for (t, r) in self.triangles.iter().zip(&self.rest) {
            let xs = gather3(&self.x, t);
            let vs = gather3(&self.v, t);
            let fe = forces::membrane_force(r, &m, s, &xs, &vs);
            for c in 0..3 {
                f[t[c] as usize] += fe[c];
            }
        }
        // Bending (linear): the lumped matrix plus what lumping took out, i.e. the exact
        // per-hinge forces (`assembled_bending_matches_elements`).
        let (inv_s2, bd) = (1.0 / (s * s), self.params.damping.bend);
        let (x, v) = (&self.x, &self.v);
        for (i, fi) in f.iter_mut().enumerate() {
            let (a, b) = self.pattern.row_range(i);
            let mut fb = self.wings.force(i, x, v, bd);
            for slot in a..b {
                let j = self.pattern.col(slot) as usize;
                fb += self.bend_l[slot] * (x[j] + bd * v[j]);
            }
            *fi += inv_s2 * fb;
        }
        self.add_seam_forces(f);
    }

    /// Adds the seam springs' forces (with damping) to `f`.
    fn add_seam_forces(&self, f: &mut [DVec3]) {
        let k = self.params.seam_stiffness_for(&self.fabric);
        for &[a, b] in &self.seams {
            let (a, b) = (a as usize, b as usize);
            let e = forces::seam_spring(
                k,
                k * self.params.damping.seam,
                &[self.x[a], self.x[b]],
                &[self.v[a], self.v[b]],
            );
            f[a] += e.force[0];
            f[b] += e.force[1];
        }
    }

    /// Elastic energy (stretch, shear, bending, seams) at the current state, J.
    #[must_use]
    pub fn elastic_energy(&self) -> f64 {
        let s = self.rest_scale();
        let m = self.membrane();
        let z3 = [DVec3::ZERO; 3];
        let z4 = [DVec3::ZERO; 4];
        let mut e = 0.0;
        for (t, r) in self.triangles.iter().zip(&self.rest) {
            let xs = gather3(&self.x, t);
            e += forces::membrane(r, &m, s, &xs, &z3, Jacobian::Exact).energy;
        }
        for h in &self.hinges {
            let xs = gather4(&self.x, &h.vertices);
            e += forces::bending(h, self.fabric.bending, 0.0, s, &xs, &z4).energy;
        }
        let k = self.params.seam_stiffness_for(&self.fabric);
        for &[a, b] in &self.seams {
            e += 0.5 * k * self.x[a as usize].distance_squared(self.x[b as usize]);
        }
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::garments::{self, Placement};
    use crate::{ClothParams, Fabric};

    /// The quadratic bending normalisation: a flat band rolled into a cylinder of radius R
    /// carries ½·B·area/R².
    #[test]
    fn bending_calibrated_on_cylinder() {
        let c = 0.5;
        let r = c / std::f64::consts::TAU;
        let g = garments::band(c, 0.05, 0.0125, r, Placement::default()).expect("band");
        let fabric = Fabric::preset("cotton").expect("cotton");
        let cloth = Cloth::from_garment(g, fabric.clone(), ClothParams::default()).expect("build");
        let z = [DVec3::ZERO; 4];
        let e: f64 = cloth
            .hinges
            .iter()
            .map(|h| {
                let xs = h.vertices.map(|i| cloth.x[i as usize]);
                forces::bending(h, fabric.bending, 0.0, 1.0, &xs, &z).energy
            })
            .sum();
        // 40 columns; the seam column is open (its edges are boundary edges, no hinge).
        let exact = 0.5 * fabric.bending * (c * 0.05) / (r * r) * 39.0 / 40.0;
        assert!(
            (e / exact - 1.0).abs() < 0.005,
            "bending energy {e} vs {exact}"
        );
    }

    /// `internal_forces_into` (force-only membrane kernel, bending through the lumped matrix
    /// plus the wing couplings) equals the per-element sum of `membrane` and `bending` (plus
    /// the same seam forces), with damping, on a perturbed moving band with a seam.
    #[test]
    fn internal_forces_match_the_elements() {
        let g = garments::band(0.3, 0.05, 0.01, 0.05, Placement::default()).expect("band");
        let fabric = Fabric::preset("denim").expect("denim");
        let mut cloth =
            Cloth::from_garment(g, fabric.clone(), ClothParams::default()).expect("build");
        for (i, (p, v)) in cloth.x.iter_mut().zip(cloth.v.iter_mut()).enumerate() {
            let w = (i * 7 % 5) as f64 - 2.0;
            *p += DVec3::new(0.001 * w, -0.002 * w, 0.003 * w);
            *v = DVec3::new(0.1 * w, 0.05, -0.2 * w);
        }
        assert!(!cloth.seams.is_empty() && !cloth.wings.partner.is_empty());
        let s = cloth.rest_scale();
        let (m, mut f_el) = (cloth.membrane(), vec![DVec3::ZERO; cloth.x.len()]);
        for (t, r) in cloth.triangles.iter().zip(&cloth.rest) {
            let e = forces::membrane(
                r,
                &m,
                s,
                &t.map(|i| cloth.x[i as usize]),
                &t.map(|i| cloth.v[i as usize]),
                Jacobian::Definite,
            );
            for c in 0..3 {
                f_el[t[c] as usize] += e.force[c];
            }
        }
        let bd = cloth.params.damping.bend * fabric.bending;
        for h in &cloth.hinges {
            let xs = h.vertices.map(|i| cloth.x[i as usize]);
            let vs = h.vertices.map(|i| cloth.v[i as usize]);
            let e = forces::bending(h, fabric.bending, bd, s, &xs, &vs);
            for c in 0..4 {
                f_el[h.vertices[c] as usize] += e.force[c];
            }
        }
        cloth.add_seam_forces(&mut f_el);
        let f = cloth.internal_forces();
        let scale = f_el.iter().map(|f| f.length()).fold(0.0, f64::max);
        for i in 0..f.len() {
            let d = (f[i] - f_el[i]).length();
            assert!(d <= 1e-12 * scale, "{i}: {} vs {}", f[i], f_el[i]);
        }
    }
}
