//! The implicit step: per-triangle kernels, the deterministic gather into the system, the
//! constrained rows and the linear solve.

use super::Cloth;
use crate::error::{ClothError, bad};
use crate::forces;
#[cfg(feature = "parallel")]
use crate::par::ParallelIterator;
use crate::par::{IndexedParallelIterator, in_pool, min_len, par_iter, par_iter_mut};
use crate::params::ClothStepStats;
use glam::{DMat3, DVec3};
use snug_numerics::gather::gather3;
use snug_numerics::implicit::LinearSolver;
use snug_numerics::solve::{
    CholeskyOptions, CholeskyOrdering, CholeskyPrecision, CholeskySolver, SolveError,
};
use std::time::Instant;

/// Elements per rayon task in the per-triangle kernel.
const TRI_CHUNK: usize = 512;
/// Slots / rows per rayon task in the gather passes.
const GATHER_CHUNK: usize = 2048;

impl Cloth {
    /// Solves the assembled system with a mixed-precision [`CholeskySolver`] ordered by AMD or
    /// nested dissection at the current positions (analysed on first use and whenever
    /// the constrained set changes).
    fn solve_cholesky(&mut self) -> Result<snug_numerics::solve::SolveInfo, SolveError> {
        let pattern = self.system.pattern();
        let fresh = match &self.cholesky {
            Some(c) => !c.matches(pattern, &self.constrained),
            None => true,
        };
        if fresh {
            self.cholesky = Some(CholeskySolver::with_options(
                pattern.clone(),
                &self.constrained,
                CholeskyOptions {
                    ordering: CholeskyOrdering::AmdOrDissection { positions: &self.x },
                    precision: CholeskyPrecision::Mixed,
                },
            )?);
        }
        match self.cholesky.as_mut() {
            Some(c) => c.solve(&self.system.matrix, &self.system.rhs, &mut self.dv),
            None => Err(SolveError::NonFinite),
        }
    }

    /// Advances by one implicit-Euler step of `dt` seconds (Baraff–Witkin 1998).
    ///
    /// Does not allocate after the first step. On error the state is left unchanged. The step
    /// runs on one of rayon's worker threads (one entry into the pool per step; with the
    /// `parallel` feature), so that its parallel kernels and solve fork and join inside the pool.
    pub fn step(&mut self, dt: f64) -> Result<ClothStepStats, ClothError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(bad(
                "dt",
                format!("time step must be positive and finite, got {dt}"),
            ));
        }
        in_pool(|| self.step_in_pool(dt))
    }

    /// [`Cloth::step`] on a worker thread.
    fn step_in_pool(&mut self, dt: f64) -> Result<ClothStepStats, ClothError> {
        if let Some(i) =
            (0..self.x.len()).find(|&i| !(self.x[i].is_finite() && self.v[i].is_finite()))
        {
            return Err(ClothError::Blowup {
                vertex: i,
                time: self.time,
            });
        }
        let h = dt;
        let t1 = self.time + h;
        self.apply_morph(t1)?;
        let s = self.params.rest_scale(t1);
        let mem = self.membrane();
        let t_assembly = Instant::now();
        // 1. Per-triangle kernels, in parallel, into per-element buffers.
        {
            let (x, v) = (&self.x, &self.v);
            let kernel = |((rhs, blocks), (rest, t)): ((&mut _, &mut _), (&_, &[u32; 3]))| {
                let xs = gather3(x, t);
                let vs = gather3(v, t);
                (*rhs, *blocks) = forces::membrane_step(rest, &mem, s, &xs, &vs, h);
            };
            let chunk = min_len(self.triangles.len(), TRI_CHUNK);
            par_iter_mut!(self.tri_rhs)
                .zip(par_iter_mut!(self.tri_blocks))
                .zip(par_iter!(self.rest).zip(par_iter!(self.triangles)))
                .with_min_len(chunk)
                .for_each(kernel);
        }
        // 2. Deterministic gather into the system (each output summed by one task in a fixed
        //    order), plus the linear forces (bending, seams, drag) and gravity.
        self.system.begin(h, &self.mass);
        let inv_s2 = 1.0 / (s * s);
        let ks = self.params.seam_stiffness_for(&self.fabric);
        let kd_s = ks * self.params.damping.seam;
        let bd = self.params.damping.bend;
        let air = self.params.air_drag;
        let lin = |slot: usize, bend_l: &[f64], seam_l: &[f64], drag_l: &[f64]| {
            let b = bend_l[slot] * inv_s2;
            let k = b + ks * seam_l[slot];
            let d = bd * b + kd_s * seam_l[slot] + air * drag_l[slot];
            (k, d)
        };
        {
            let tb = self.tri_blocks.as_flattened();
            let (sp, ss) = (&self.slot_ptr, &self.slot_src);
            let (bl, sl, dl) = (&self.bend_l, &self.seam_l, &self.drag_l);
            let gather = |(slot, b): (usize, &mut DMat3)| {
                let mut acc = *b;
                for &src in &ss[sp[slot] as usize..sp[slot + 1] as usize] {
                    acc += tb[src as usize];
                }
                let (k, d) = lin(slot, bl, sl, dl);
                let c = -(h * h * k + h * d);
                acc.x_axis.x += c;
                acc.y_axis.y += c;
                acc.z_axis.z += c;
                *b = acc;
            };
            let blocks = &mut self.system.matrix.blocks;
            let chunk = min_len(blocks.len(), GATHER_CHUNK);
            par_iter_mut!(*blocks)
                .enumerate()
                .with_min_len(chunk)
                .for_each(gather);
        }
        {
            let tr = self.tri_rhs.as_flattened();
            let (vp, vs) = (&self.vert_ptr, &self.vert_src);
            let (bl, sl, dl) = (&self.bend_l, &self.seam_l, &self.drag_l);
            let (x, v, m) = (&self.x, &self.v, &self.mass);
            let pat = &*self.pattern;
            let wings = &self.wings;
            let g = self.gravity_now();
            let row = |(i, r): (usize, &mut DVec3)| {
                let mut acc = DVec3::ZERO;
                for &src in &vs[vp[i] as usize..vp[i + 1] as usize] {
                    acc += tr[src as usize];
                }
                let mut f = m[i] * g;
                let (a, b) = pat.row_range(i);
                for slot in a..b {
                    let j = pat.col(slot) as usize;
                    let (k, d) = lin(slot, bl, sl, dl);
                    f += k * (x[j] + h * v[j]) + d * v[j];
                }
                // The exact bending force: what lumping took out of `bend_l`.
                f += inv_s2 * wings.force(i, x, v, bd);
                *r = acc + h * f;
            };
            let rhs = &mut self.system.rhs;
            let chunk = min_len(rhs.len(), GATHER_CHUNK);
            par_iter_mut!(*rhs)
                .enumerate()
                .with_min_len(chunk)
                .for_each(row);
        }
        // 3. Constrained rows: Δv = (p(t+h) − x)/h − v. Free rows keep the last Δv (warm start).
        for i in 0..self.x.len() {
            let d = self.driver[i];
            if d != u32::MAX {
                let p = self.anchor[i] + self.attachments[d as usize].motion.offset(t1);
                self.dv[i] = (p - self.x[i]) / h - self.v[i];
            } else if !self.dv[i].is_finite() {
                self.dv[i] = DVec3::ZERO;
            }
        }
        let time = self.time;
        self.system.apply_direction_constraints(&self.contacts);
        self.contacts.clear();
        let t_solve = Instant::now();
        let info = if self.params.solver == LinearSolver::Cholesky {
            self.solve_cholesky()
        } else {
            self.system
                .solve(&self.params.solver, &self.constrained, &mut self.dv)
        };
        let info = info.map_err(|source| match source {
            SolveError::NonFinite => ClothError::Blowup {
                vertex: self
                    .system
                    .rhs
                    .iter()
                    .position(|r| !r.is_finite())
                    .unwrap_or(0),
                time,
            },
            source => ClothError::Solver { time, source },
        })?;
        let t_done = Instant::now();
        self.system.finish_direction_constraints(&mut self.dv);
        self.contact_forces.clear();
        self.system
            .constraint_forces(&self.dv, &mut self.contact_forces);
        // 4. Check, then commit.
        for i in 0..self.x.len() {
            let v1 = self.v[i] + self.dv[i];
            if !(v1.is_finite() && (self.x[i] + h * v1).is_finite()) {
                self.dv.fill(DVec3::ZERO);
                return Err(ClothError::Blowup { vertex: i, time });
            }
        }
        for i in 0..self.x.len() {
            self.v[i] += self.dv[i];
            self.x[i] += h * self.v[i];
        }
        self.time = t1;
        Ok(ClothStepStats {
            iterations: info.iterations,
            relative_residual: info.relative_residual,
            rest_scale: s,
            assembly_seconds: (t_solve - t_assembly).as_secs_f64(),
            solve_seconds: (t_done - t_solve).as_secs_f64(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::garments::{self, Placement};
    use crate::{ClothBuilder, ClothParams, Fabric};

    /// A step fills in its assembly and solve times (a smoke test of the fields, for both
    /// solvers: each positive; their sum lies within the step's wall time by construction).
    #[test]
    fn step_reports_its_phase_times() {
        let g = garments::band(0.5, 0.05, 0.0125, 0.08, Placement::default()).expect("band");
        let fabric = Fabric::preset("cotton").expect("cotton");
        for solver in [
            LinearSolver::Cholesky,
            LinearSolver::Cg(snug_numerics::solve::CgSettings::default()),
        ] {
            let params = ClothParams {
                solver,
                ..ClothParams::default()
            };
            let mut cloth = Cloth::from_garment(g.clone(), fabric.clone(), params).expect("build");
            let t = Instant::now();
            let s = cloth.step(1.0 / 60.0).expect("step");
            let wall = t.elapsed().as_secs_f64();
            assert!(s.assembly_seconds > 0.0 && s.solve_seconds > 0.0, "{s:?}");
            assert!(
                s.assembly_seconds + s.solve_seconds <= wall,
                "{s:?} vs {wall}"
            );
        }
    }

    /// A pin whose target moves is at the target after the next step (its neighbours follow
    /// by the cloth's forces), and a target for a vertex that is not held is refused.
    #[test]
    fn a_moved_pin_target_is_reached_in_one_step() {
        let g = garments::rectangle(0.1, 0.1, 0.02, Placement::default()).expect("rect");
        let fabric = Fabric::preset("cotton").expect("cotton");
        let mut cloth = crate::ClothBuilder::new(g, fabric)
            .pin([0])
            .build()
            .expect("build");
        let free = (1..cloth.x.len() as u32)
            .find(|&i| !cloth.is_pinned(i as usize))
            .expect("a free vertex");
        let target = cloth.x[0] + DVec3::new(0.0, 0.01, 0.002);
        cloth
            .set_attachment_targets(&[(0, target)])
            .expect("a pinned vertex");
        cloth.step(1.0 / 60.0).expect("step");
        assert!(
            cloth.x[0].distance(target) < 1e-12,
            "{} vs {target}",
            cloth.x[0]
        );
        let before = cloth.x.clone();
        assert!(matches!(
            cloth.set_attachment_targets(&[(free, DVec3::ZERO)]),
            Err(crate::ClothError::BadIndex { .. })
        ));
        assert!(cloth.set_attachment_targets(&[(0, DVec3::NAN)]).is_err());
        assert_eq!(cloth.x, before, "nothing moved by a refused call");
    }

    /// The implicit step pushes with the exact bending force although its matrix lumps the
    /// wing couplings: over a tiny step from rest, `Δv = h·f/m` with `f` the per-element
    /// forces, on a sheet bent out of plane. Without the lumped part added back to the
    /// right-hand side, Δv is off by 5·10⁻⁴ of its largest value.
    #[test]
    fn step_applies_the_exact_bending_force() {
        let g = garments::rectangle(0.1, 0.1, 0.02, Placement::default()).expect("rect");
        let fabric = Fabric::preset("denim").expect("denim");
        let params = ClothParams {
            gravity: DVec3::ZERO,
            ..ClothParams::default()
        };
        let mut cloth = Cloth::from_garment(g, fabric, params).expect("build");
        assert!(
            !cloth.wings.partner.is_empty(),
            "the sheet has wing couplings"
        );
        for (i, p) in cloth.x.iter_mut().enumerate() {
            p.z += 0.003 * ((i * 7 % 5) as f64 - 2.0);
        }
        let mut f = Vec::new();
        cloth.internal_forces_into(&mut f);
        // Tiny enough that h·D and h²·K are negligible beside M (denim's damping is stiff).
        let h = 1e-12;
        cloth.step(h).expect("step");
        let mut worst: f64 = 0.0;
        let scale = f
            .iter()
            .zip(&cloth.mass)
            .map(|(f, m)| (h * *f / *m).length())
            .fold(0.0, f64::max);
        for i in 0..cloth.x.len() {
            let expect = h * f[i] / cloth.mass[i];
            worst = worst.max((cloth.v[i] - expect).length() / scale);
        }
        assert!(worst < 1e-5, "Δv off by {worst} of its largest value");
    }

    /// The cloth's Cholesky (mixed precision and its f64 fallback) solves the assembled system
    /// like `snug_numerics`' Cholesky, with pins, a seam and a stiff fabric; its analysis picks
    /// the ordering with fewer flops.
    #[test]
    fn cloth_cholesky_matches_numerics_cholesky() {
        let size = garments::TubeSize {
            top_circumference: 0.5,
            bottom_circumference: 0.6,
            length: 0.25,
        };
        let g = garments::tube(size, 0.02, Placement::default()).expect("tube");
        let fabric = Fabric::preset("denim").expect("denim");
        let mut cloth = ClothBuilder::new(g, fabric)
            .pin_suggested()
            .build()
            .expect("build");
        for _ in 0..5 {
            cloth.step(1.0 / 60.0).expect("step");
        }
        let (a, b) = (&cloth.system.matrix, &cloth.system.rhs);
        let c = &cloth.constrained;
        let n = cloth.x.len();
        let start: Vec<DVec3> = (0..n)
            .map(|i| {
                if c[i] {
                    DVec3::new(0.01, -0.02, 0.005)
                } else {
                    DVec3::ZERO
                }
            })
            .collect();
        let mut reference = start.clone();
        CholeskySolver::new(a.pattern.clone(), c)
            .expect("analysis")
            .solve(a, b, &mut reference)
            .expect("solve");
        let mut ours = CholeskySolver::with_options(
            a.pattern.clone(),
            c,
            CholeskyOptions {
                ordering: CholeskyOrdering::AmdOrDissection {
                    positions: &cloth.x,
                },
                precision: CholeskyPrecision::Mixed,
            },
        )
        .expect("analysis");
        let scale = reference.iter().map(|v| v.length()).fold(0.0, f64::max);
        let mut mixed = start.clone();
        let info = ours
            .solve_mixed(a, b, &mut mixed)
            .expect("solve")
            .expect("converged");
        assert!(
            info.iterations > 0 && info.relative_residual <= 1e-10,
            "{info:?}"
        );
        let mut direct = start.clone();
        ours.solve_direct(a, b, &mut direct).expect("solve");
        for i in 0..n {
            assert!((mixed[i] - reference[i]).length() <= 1e-8 * scale, "{i}");
            assert!((direct[i] - reference[i]).length() <= 1e-10 * scale, "{i}");
            if c[i] {
                assert_eq!(mixed[i], start[i]);
                assert_eq!(direct[i], start[i]);
            }
        }
        assert!(ours.factor_len() > 0);
    }
}
