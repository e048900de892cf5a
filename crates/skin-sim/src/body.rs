//! [`SkinBody`]: the embeddable tissue engine — state, one implicit step, the geometric
//! constraint, and what coupling needs (skin surface, velocity changes, external forces).

use crate::assembly::{Assembly, EdgeSpring, RowInputs, TetSpring};
use crate::bulge::{BulgeUpdate, BulgeWeights};
use crate::constraint::ProjectionStats;
use crate::constraint::{ProjectionLimits, TetSet};
use crate::error::SkinError;
use crate::forces::tet_volume;
use crate::layers::{TissueMesh, orient_positive};
use crate::material::TissueMaterial;
use crate::partition::{SplitWorkspace, TetPartition, project_volumes_split};
use glam::{DMat3, DVec3};
use snug_numerics::gather::gather4;

mod pose;
pub use pose::GRAVITY;
use snug_numerics::implicit::{ImplicitSystem, LinearSolver};
use snug_numerics::solve::{CgSettings, Preconditioner};
use snug_numerics::sparse::BlockPattern;
use std::sync::Arc;
use std::time::Instant;

/// What one [`SkinBody::step`] did and how long its phases took.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SkinStepStats {
    /// Seconds in force evaluation, assembly and the linear solve.
    pub forces_integrator_seconds: f64,
    /// Of `forces_integrator_seconds`: the whole-object volume force and its bulge weights.
    pub global_volume_seconds: f64,
    /// Of `forces_integrator_seconds`: assembling the implicit system.
    pub assembly_seconds: f64,
    /// Of `forces_integrator_seconds`: the linear solve (with the CG warm start).
    pub solve_seconds: f64,
    /// Seconds in the geometric volume constraint.
    pub geometric_constraint_seconds: f64,
    /// CG iterations (0 for Cholesky).
    pub solver_iterations: usize,
    /// Geometric-constraint statistics.
    pub projection: ProjectionStats,
    /// Whole-object volume (eq. 5) after the step, m³.
    pub volume: f64,
}

/// The geometric constraint runs on the two halves of [`TetPartition`] after a step in which
/// at least this many tets left their range (the skin bench's squeeze: about 2,500), else
/// serially in tet order (the coupled scenes: a few dozen).
const SPLIT_MIN_VIOLATING: usize = 256;

/// The tissue engine. Positions and velocities are public flat arrays (SoA), indexed like
/// [`TissueMesh::positions`]; coupling may write `v` (velocity changes) between steps.
#[derive(Debug)]
pub struct SkinBody {
    /// Rest mesh and topology.
    pub mesh: TissueMesh,
    /// Positions, m.
    pub x: Vec<DVec3>,
    /// Velocities, m/s.
    pub v: Vec<DVec3>,
    mass: Vec<f64>,
    inv_mass: Vec<f64>,
    /// External forces for the next step (N); cleared after each step.
    pub external_force: Vec<DVec3>,
    /// Position Jacobian `∂f_ext/∂x` of the external forces, one negative semi-definite 3×3
    /// block per vertex (e.g. a garment's normal stiffness at a contact), treated implicitly in
    /// the next step so stiff loads on soft tissue stay stable; cleared after each step.
    pub external_stiffness: Vec<DMat3>,
    material: TissueMaterial,
    solver: LinearSolver,
    /// local index → global vertex
    dofs: Vec<u32>,
    constrained: Vec<bool>,
    local_mass: Vec<f64>,
    assembly: Assembly,
    tet_rest: Vec<f64>,
    boundary: Vec<[u32; 3]>,
    rest_volume: f64,
    global_k: f64,
    /// The bulge weights over the boundary surface, kept between steps.
    bulge: BulgeWeights,
    /// This step's deformed boundary vertices, in discovery order (scratch).
    seeds_now: Vec<u32>,
    /// The vertices of `boundary`, each once, in order of first appearance.
    boundary_vertices: Vec<u32>,
    grad: Vec<DVec3>,
    system: ImplicitSystem,
    /// Δv of the last step
    dv: Vec<DVec3>,
    dx: Vec<DVec3>,
    /// The tets' two-way split for the geometric constraint on two threads.
    partition: TetPartition,
    projection: SplitWorkspace,
    inner_target: Option<Vec<DVec3>>,
    /// The skeleton's pose (see [`pose`]); `None` for a still figure.
    pose: Option<pose::PoseState>,
    time: f64,
    steps: u64,
}

const NONE: u32 = u32::MAX;

/// Relaxation of the default block-SSOR preconditioner: 1.4 took the fewest CG iterations
/// (over 1.0, 1.2, 1.6) on the bench's arm and torso (docs/performance.md).
pub const SSOR_OMEGA: f64 = 1.4;

/// The default stopping rule of the skin's PCG: a relative tolerance of 1e-4 on the
/// preconditioned residual, or an RMS velocity error of at most 3 µm/s (the absolute floor of
/// [`CgSettings::absolute_tolerance`]), at most 300 iterations. Near equilibrium the
/// right-hand side is small and the relative test alone asks for errors far below anything
/// visible. Against the exact Cholesky solve over the 13 shipped scenes, the rule keeps p95
/// pressure, volume change and p99 indentation within 3–7 % on average, but single-vertex
/// maxima only within 10 % on average and 52 % at worst (docs/performance.md). The scene
/// runner uses the same rule.
pub const DEFAULT_CG: CgSettings = CgSettings {
    tolerance: 1e-4,
    max_iterations: 300,
    absolute_tolerance: 3e-6,
};

/// How a [`SkinBody`] solves its implicit system.
#[derive(Clone, Debug, PartialEq)]
pub struct SkinSolverParams {
    /// The linear solver (default PCG with [`DEFAULT_CG`], warm-started from the previous
    /// steps' Δv; faster than Cholesky on the tissue systems: docs/performance.md).
    pub linear: LinearSolver,
    /// The PCG's preconditioner (default block SSOR on the two halves of a bisection, swept
    /// on two threads, `ω` = [`SSOR_OMEGA`]: about a quarter of block Jacobi's iterations; the
    /// serial `BlockSsor` takes fewer iterations but is slower on two cores).
    pub preconditioner: Preconditioner,
}

impl Default for SkinSolverParams {
    fn default() -> Self {
        Self {
            linear: LinearSolver::Cg(DEFAULT_CG),
            preconditioner: Preconditioner::BlockSsorBisected(SSOR_OMEGA),
        }
    }
}

impl SkinBody {
    /// Builds the engine from a mesh and material (validated).
    pub fn new(mut mesh: TissueMesh, material: TissueMaterial) -> Result<Self, SkinError> {
        material.validate()?;
        let n = mesh.positions.len();
        orient_positive(&mesh.positions, &mut mesh.tets);
        // masses and rest volumes
        let mut mass = vec![0.0; n];
        let mut tet_rest = Vec::with_capacity(mesh.tets.len());
        for (t, tet) in mesh.tets.iter().enumerate() {
            let v = tet_volume(&gather4(&mesh.positions, tet));
            if v.is_nan() || v <= 0.0 {
                return Err(SkinError::InvertedTet {
                    triangle: mesh.tet_triangle[t] as usize,
                    layer: mesh.tet_layer[t] as usize,
                    volume: v,
                });
            }
            let rho = if mesh.tet_layer[t] == 0 {
                material.inner.density
            } else {
                material.outer.density
            };
            for &i in tet {
                mass[i as usize] += rho * v / 4.0;
            }
            tet_rest.push(v);
        }
        // DOFs: vertices of active tets
        let mut local = vec![NONE; n];
        let mut dofs = Vec::new();
        for tet in &mesh.tets {
            for &i in tet {
                if local[i as usize] == NONE {
                    local[i as usize] = 0;
                }
            }
        }
        for i in 0..n {
            if local[i] != NONE {
                local[i] = dofs.len() as u32;
                dofs.push(i as u32);
            }
        }
        let constrained: Vec<bool> = dofs.iter().map(|&g| mesh.fixed[g as usize]).collect();
        let local_mass: Vec<f64> = dofs.iter().map(|&g| mass[g as usize]).collect();
        let inv_mass: Vec<f64> = (0..n)
            .map(|i| {
                if mesh.fixed[i] || mass[i] == 0.0 {
                    0.0
                } else {
                    1.0 / mass[i]
                }
            })
            .collect();
        // unique edges with Van Gelder-style stiffness
        let mut edge_list: Vec<([u32; 2], f64, u8)> = Vec::with_capacity(mesh.tets.len() * 6);
        for (t, tet) in mesh.tets.iter().enumerate() {
            for (a, b) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
                let (i, j) = (tet[a].min(tet[b]), tet[a].max(tet[b]));
                edge_list.push(([i, j], tet_rest[t], mesh.tet_layer[t]));
            }
        }
        edge_list.sort_unstable_by_key(|a| a.0);
        let mut merged: Vec<([u32; 2], f64)> = Vec::new();
        for (e, vol, layer) in edge_list {
            let modulus = 1e3
                * if layer == 0 {
                    material.inner.youngs_modulus_kpa
                } else {
                    material.outer.youngs_modulus_kpa
                };
            let ev = modulus * vol;
            match merged.last_mut() {
                Some((le, acc)) if *le == e => *acc += ev,
                _ => merged.push((e, ev)),
            }
        }
        let pairs: Vec<(u32, u32)> = merged
            .iter()
            .filter_map(|(e, _)| {
                let (a, b) = (local[e[0] as usize], local[e[1] as usize]);
                (a != NONE && b != NONE).then_some((a, b))
            })
            .collect();
        let pattern = Arc::new(BlockPattern::symmetric(dofs.len(), pairs));
        let edges: Vec<EdgeSpring> = merged
            .iter()
            .map(|(e, ev)| {
                let rest = mesh.positions[e[0] as usize].distance(mesh.positions[e[1] as usize]);
                EdgeSpring {
                    v: *e,
                    rest,
                    k: ev / (2.0 * rest * rest),
                }
            })
            .collect();
        let tet_k = [
            1e3 * material.inner.volume_modulus_kpa,
            1e3 * material.outer.volume_modulus_kpa,
        ];
        let tets: Vec<TetSpring> = mesh
            .tets
            .iter()
            .enumerate()
            .map(|(t, &v)| TetSpring {
                v,
                rest: tet_rest[t],
                k: tet_k[mesh.tet_layer[t] as usize] * tet_rest[t],
            })
            .collect();
        let assembly = Assembly::new(&pattern, &local, &constrained, edges, tets);
        // boundary faces of the active tet mesh, outward
        let mut faces: Vec<([u32; 3], [u32; 3])> = Vec::with_capacity(mesh.tets.len() * 4);
        for t in &mesh.tets {
            for f in [
                [t[1], t[2], t[3]],
                [t[0], t[3], t[2]],
                [t[0], t[1], t[3]],
                [t[0], t[2], t[1]],
            ] {
                let mut key = f;
                key.sort_unstable();
                faces.push((key, f));
            }
        }
        faces.sort_unstable_by_key(|a| a.0);
        let mut boundary = Vec::new();
        let mut k = 0;
        while k < faces.len() {
            let mut e = k + 1;
            while e < faces.len() && faces[e].0 == faces[k].0 {
                e += 1;
            }
            if e - k == 1 {
                boundary.push(faces[k].1);
            }
            k = e;
        }
        let rest_volume = crate::forces::enclosed_volume(&mesh.positions, &boundary);
        let bulge = BulgeWeights::new(&mesh.positions, &boundary, material.bulge_radius);
        let x = mesh.positions.clone();
        let boundary_vertices = {
            let mut seen = vec![false; n];
            let mut list = Vec::new();
            for &i in boundary.iter().flatten() {
                if !std::mem::replace(&mut seen[i as usize], true) {
                    list.push(i);
                }
            }
            list
        };
        let nd = dofs.len();
        let partition = TetPartition::new(&mesh.tets, &mesh.positions, &inv_mass);
        Ok(Self {
            x,
            v: vec![DVec3::ZERO; n],
            mass,
            inv_mass,
            external_force: vec![DVec3::ZERO; n],
            external_stiffness: vec![DMat3::ZERO; n],
            global_k: 1e3 * material.global_volume_modulus_kpa * rest_volume,
            material,
            solver: SkinSolverParams::default().linear,
            system: {
                let mut s = ImplicitSystem::new(pattern);
                s.set_preconditioner(SkinSolverParams::default().preconditioner);
                s
            },
            dofs,
            constrained,
            local_mass,
            assembly,
            tet_rest,
            boundary,
            rest_volume,
            bulge,
            seeds_now: Vec::new(),
            boundary_vertices,
            grad: vec![DVec3::ZERO; n],
            dv: vec![DVec3::ZERO; nd],
            dx: vec![DVec3::ZERO; n],
            partition,
            projection: SplitWorkspace::switching(SPLIT_MIN_VIOLATING),
            inner_target: None,
            pose: None,
            time: 0.0,
            steps: 0,
            mesh,
        })
    }

    /// Chooses how the implicit system is solved (see [`SkinSolverParams`] for the defaults).
    pub fn set_solver(&mut self, params: SkinSolverParams) {
        self.solver = params.linear;
        self.system.set_preconditioner(params.preconditioner);
    }

    /// How the implicit system is solved.
    #[must_use]
    pub fn solver(&self) -> SkinSolverParams {
        SkinSolverParams {
            linear: self.solver,
            preconditioner: self.system.preconditioner(),
        }
    }

    /// Lumped masses, kg, indexed like [`TissueMesh::positions`] (zero for vertices in no
    /// active tet).
    #[must_use]
    pub fn mass(&self) -> &[f64] {
        &self.mass
    }

    /// Inverse masses, 1/kg: zero for fixed vertices and vertices in no active tet.
    #[must_use]
    pub fn inv_mass(&self) -> &[f64] {
        &self.inv_mass
    }

    /// Fixes a vertex (it then moves only kinematically: by [`SkinBody::set_pose`] or not at
    /// all) or frees it again. Only vertices of the simulated tets can be freed; the skeleton
    /// layer can be freed too (it then hangs on the tissue), which the layered model does not
    /// expect and the caller takes on.
    pub fn set_fixed(&mut self, vertex: usize, fixed: bool) -> Result<(), SkinError> {
        let Some(l) = self.dofs.iter().position(|&g| g as usize == vertex) else {
            return Err(SkinError::NotSimulated {
                vertex,
                vertices: self.x.len(),
            });
        };
        if self.constrained[l] == fixed {
            return Ok(());
        }
        self.constrained[l] = fixed;
        self.mesh.fixed[vertex] = fixed;
        self.inv_mass[vertex] = if fixed || self.mass[vertex] == 0.0 {
            0.0
        } else {
            1.0 / self.mass[vertex]
        };
        if fixed {
            self.v[vertex] = DVec3::ZERO;
        }
        let (edges, tets) = self.assembly.elements();
        let (edges, tets) = (edges.to_vec(), tets.to_vec());
        self.assembly = Assembly::new(
            &self.system.pattern().clone(),
            &self.local_of(),
            &self.constrained,
            edges,
            tets,
        );
        self.partition = TetPartition::new(&self.mesh.tets, &self.mesh.positions, &self.inv_mass);
        Ok(())
    }

    /// Global vertex → local DOF index (`u32::MAX` for non-DOFs).
    fn local_of(&self) -> Vec<u32> {
        let mut local = vec![NONE; self.x.len()];
        for (l, &g) in self.dofs.iter().enumerate() {
            local[g as usize] = l as u32;
        }
        local
    }

    /// The material.
    #[must_use]
    pub fn material(&self) -> &TissueMaterial {
        &self.material
    }

    /// Simulated time in s.
    #[must_use]
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Number of simulated (non-fixed) vertices.
    #[must_use]
    pub fn free_vertex_count(&self) -> usize {
        self.constrained.iter().filter(|&&c| !c).count()
    }

    /// Whole-object volume (eq. 5) over the boundary of the active tets, m³.
    #[must_use]
    pub fn total_volume(&self) -> f64 {
        crate::forces::enclosed_volume(&self.x, &self.boundary)
    }

    /// Rest whole-object volume, m³.
    #[must_use]
    pub fn rest_volume(&self) -> f64 {
        self.rest_volume
    }

    /// Sum of the signed tet volumes, m³.
    #[must_use]
    pub fn summed_tet_volume(&self) -> f64 {
        self.mesh
            .tets
            .iter()
            .map(|t| tet_volume(&gather4(&self.x, t)))
            .sum()
    }

    /// Current / rest volume of every tet.
    #[must_use]
    pub fn tet_volume_ratios(&self) -> Vec<f64> {
        self.mesh
            .tets
            .iter()
            .zip(&self.tet_rest)
            .map(|(t, r)| tet_volume(&gather4(&self.x, t)) / r)
            .collect()
    }

    /// Boundary faces of the active tet mesh (outward), over body vertex indices.
    #[must_use]
    pub fn boundary_faces(&self) -> &[[u32; 3]] {
        &self.boundary
    }

    /// Body vertex index of every skin-surface vertex (surface-local index → body index).
    #[must_use]
    pub fn skin_vertex_ids(&self) -> Vec<u32> {
        (0..self.mesh.surface_vertices as u32)
            .map(|i| self.mesh.skin_vertex(i))
            .collect()
    }

    /// Skin surface triangles over surface-local vertex indices (same topology as the targets).
    #[must_use]
    pub fn skin_triangles(&self) -> &[[u32; 3]] {
        &self.mesh.surface_triangles
    }

    /// Current bulge-region weights `w_i` of the whole-object volume force.
    #[must_use]
    pub fn bulge_weights(&self) -> &[f64] {
        self.bulge.weights()
    }

    /// Adds `dv` to a vertex's velocity (ignored for fixed vertices).
    pub fn apply_velocity_change(&mut self, vertex: usize, dv: DVec3) {
        if self.inv_mass[vertex] > 0.0 {
            self.v[vertex] += dv;
        }
    }

    /// Sets where the skeleton layer (layer 0, `V` positions) should be at the end of the next
    /// step: it is moved there kinematically.
    pub fn set_inner_targets(&mut self, targets: Vec<DVec3>) -> Result<(), SkinError> {
        let nv = self.mesh.surface_vertices;
        if targets.len() != nv {
            return Err(SkinError::KinematicLength {
                expected: nv,
                got: targets.len(),
            });
        }
        self.inner_target = Some(targets);
        Ok(())
    }

    /// Forces and their Jacobians at the current state into the implicit system (parallel,
    /// deterministic; see [`crate::assembly`]); the whole-object volume force goes in
    /// explicitly (see docs/model.md).
    fn assemble(&mut self, h: f64) {
        let m = &self.material;
        let inputs = RowInputs {
            dofs: &self.dofs,
            mass: &self.local_mass,
            x: &self.x,
            v: &self.v,
            external: &self.external_force,
            grad: &self.grad,
            gravity: if m.gravity {
                DVec3::new(0.0, -9.81, 0.0)
            } else {
                DVec3::ZERO
            },
            global_damping: m.global_damping,
            edge_damping: m.edge_damping,
            volume_damping: m.volume_damping,
        };
        self.system.set_step_size(h);
        self.assembly.assemble(&mut self.system, h, &inputs);
        // implicit external stiffness (e.g. a garment's normal stiffness at contacts), acting
        // on the velocity relative to the pose's: a garment held on a moving limb moves with it
        for (l, &g) in self.dofs.iter().enumerate() {
            let ke = self.external_stiffness[g as usize];
            if ke != DMat3::ZERO {
                let ds = self.system.pattern().diag_slot(l);
                let v = self.v[g as usize] - self.pose_frame_velocity(g as usize, h);
                self.system.add_dfdx(l, ds, ke, v);
            }
        }
    }

    /// Weights of the whole-object volume force: 1 at deformed skin vertices, falling to 0 at
    /// geodesic (edge-path) distance `bulge_radius` (Hong et al. 2006). The distances are
    /// measured on the rest shape, so the weights depend only on which vertices are deformed:
    /// [`BulgeWeights::update`] keeps them when that set is the last step's, searches again
    /// only around the vertices that joined or left it, or, when more than a quarter of it
    /// changed, searches the whole surface (the same numbers in every case).
    fn update_bulge_weights(&mut self) -> BulgeUpdate {
        let thr = self.material.bulge_threshold;
        let seeds = &mut self.seeds_now;
        seeds.clear();
        let thr2 = thr * thr;
        let rest = match &self.pose {
            Some(p) if !p.target.is_empty() => &p.target,
            _ => &self.mesh.positions,
        };
        seeds.extend(self.boundary_vertices.iter().copied().filter(|&i| {
            let iu = i as usize;
            self.x[iu].distance_squared(rest[iu]) > thr2
        }));
        self.bulge.update(seeds)
    }

    /// Whole-object volume force (eqs. 1, 4, 5) with bulge weights into `self.grad`
    /// (as forces, zero on fixed vertices). Returns the current volume.
    ///
    /// The force is explicit, but scaled by `1/(1 + h²·λ)` with `λ = k/V₀²·Σ w_i²|∇V_i|²/m_i`,
    /// the squared frequency of the one mode it acts on: implicit Euler restricted to that
    /// mode (a scalar Sherman–Morrison step). Without it the mode is unstable at dt = 1/60 on
    /// large bodies (λ·h² ≈ 10 on a torso).
    fn global_volume_forces(&mut self, h: f64) -> f64 {
        let vol =
            crate::forces::enclosed_volume_with_gradient(&self.x, &self.boundary, &mut self.grad);
        if self.global_k == 0.0 {
            self.grad.fill(DVec3::ZERO);
            return vol;
        }
        self.update_bulge_weights();
        let kv = self.global_k / (self.rest_volume * self.rest_volume);
        let weights = self.bulge.weights();
        let lambda: f64 = (0..self.grad.len())
            .filter(|&i| self.inv_mass[i] > 0.0)
            .map(|i| weights[i] * weights[i] * self.grad[i].length_squared() * self.inv_mass[i])
            .sum::<f64>()
            * kv;
        let s = -kv * (vol - self.rest_volume) / (1.0 + h * h * lambda);
        for i in 0..self.grad.len() {
            self.grad[i] = if self.inv_mass[i] > 0.0 {
                s * weights[i] * self.grad[i]
            } else {
                DVec3::ZERO
            };
        }
        vol
    }

    /// Advances the body by `h` seconds: forces, implicit Euler, geometric volume constraint.
    ///
    /// The step runs on one of rayon's worker threads (one entry into the pool per step), so
    /// that its parallel phases (assembly, solve, the constraint's sweeps and count) fork and
    /// join inside the pool instead of each waking the workers and then the calling thread.
    pub fn step(&mut self, h: f64) -> Result<SkinStepStats, SkinError> {
        if !(h > 0.0 && h.is_finite()) {
            return Err(SkinError::Parameter {
                field: "dt",
                value: h,
                expected: "a positive time step in s",
            });
        }
        snug_numerics::par::in_pool(|| self.step_in_pool(h))
    }

    /// [`SkinBody::step`] on a worker thread.
    fn step_in_pool(&mut self, h: f64) -> Result<SkinStepStats, SkinError> {
        let t0 = Instant::now();
        let mut stats = SkinStepStats::default();
        self.add_gravity_support();
        self.add_pose_frame_damping(h);
        self.global_volume_forces(h);
        stats.global_volume_seconds = t0.elapsed().as_secs_f64();
        self.assemble(h);
        let t_solve = Instant::now();
        stats.assembly_seconds = (t_solve - t0).as_secs_f64() - stats.global_volume_seconds;
        // prescribed Δv of constrained rows
        let nv = self.mesh.surface_vertices;
        for (l, &gi) in self.dofs.iter().enumerate() {
            let gi = gi as usize;
            if self.constrained[l] {
                let target_v = match (self.pose_velocity(gi, h), &self.inner_target, gi < nv) {
                    (Some(v), _, _) => v,
                    (None, Some(t), true) => (t[gi] - self.x[gi]) / h,
                    _ => DVec3::ZERO,
                };
                self.dv[l] = target_v - self.v[gi];
            }
        }
        // free rows: CG starts from the best combination of the last two steps' Δv
        let info = self
            .system
            .solve_warm_started(&self.solver, &self.constrained, &mut self.dv)?;
        stats.solver_iterations = info.iterations;
        stats.solve_seconds = t_solve.elapsed().as_secs_f64();
        for (l, &gi) in self.dofs.iter().enumerate() {
            let gi = gi as usize;
            self.v[gi] += self.dv[l];
            self.x[gi] += h * self.v[gi];
        }
        if let Some(t) = self.inner_target.take() {
            self.x[..nv].copy_from_slice(&t);
        }
        self.finish_pose(h);
        stats.forces_integrator_seconds = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        if !self.material.disable_volume_constraint {
            self.dx.fill(DVec3::ZERO);
            let r = self.material.volume_range;
            // on two threads after a step with many tets to project (SPLIT_MIN_VIOLATING)
            stats.projection = project_volumes_split(
                &mut self.projection,
                &self.partition,
                &mut self.x,
                TetSet {
                    inv_mass: &self.inv_mass,
                    tets: &self.mesh.tets,
                    rest_volume: &self.tet_rest,
                },
                ProjectionLimits {
                    compression: r.compression,
                    expansion: r.expansion,
                    max_sweeps: self.material.constraint_sweeps,
                },
                Some(&mut self.dx),
            );
            // velocities follow the projected positions (PBD rule): v += Δx / h
            if stats.projection.violating > 0 {
                for &gi in &self.dofs {
                    let gi = gi as usize;
                    self.v[gi] += self.dx[gi] / h;
                }
            }
        }
        stats.geometric_constraint_seconds = t1.elapsed().as_secs_f64();
        self.external_force.fill(DVec3::ZERO);
        self.external_stiffness.fill(DMat3::ZERO);
        self.steps += 1;
        self.time += h;
        for &gi in &self.dofs {
            if !self.x[gi as usize].is_finite() || !self.v[gi as usize].is_finite() {
                return Err(SkinError::NonFinite {
                    vertex: gi as usize,
                    step: self.steps,
                });
            }
        }
        if stats.projection.inverted_after > 0 {
            let ratios = self.tet_volume_ratios();
            let (tet, ratio) = ratios
                .iter()
                .copied()
                .enumerate()
                .find(|&(_, r)| r <= 0.0)
                .unwrap_or((0, 0.0));
            return Err(SkinError::Crushed {
                count: stats.projection.inverted_after,
                tet,
                ratio,
                step: self.steps,
            });
        }
        stats.volume = self.total_volume();
        Ok(stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layers::{TetLayerBuilder, TubeParams};

    /// A small tube arm of the default tissue.
    fn tube_body(segments_around: usize, segments_along: usize) -> (SkinBody, Vec<u32>) {
        let targets = TubeParams {
            segments_around,
            segments_along,
            ..TubeParams::default()
        }
        .targets()
        .expect("tube");
        let mesh = TetLayerBuilder::new(targets).build().expect("mesh");
        let body = SkinBody::new(mesh, TissueMaterial::default()).expect("body");
        let ids = body.skin_vertex_ids();
        (body, ids)
    }

    /// Pushes the skin vertices `ids` within 3 cm of height 0.15 m towards the axis (0.5 N).
    fn squeeze(body: &mut SkinBody, ids: &[u32]) {
        press(body, ids, 0.03, 0.5);
    }

    /// Pushes the skin vertices `ids` within `half_width` of height 0.15 m towards the axis
    /// with `load` newtons each.
    fn press(body: &mut SkinBody, ids: &[u32], half_width: f64, load: f64) {
        for &i in ids {
            let p = body.x[i as usize];
            if (p.y - 0.15).abs() < half_width {
                body.external_force[i as usize] =
                    -load * DVec3::new(p.x, 0.0, p.z).normalize_or_zero();
            }
        }
    }

    /// A load the tissue cannot carry (5 N per skin vertex on a band, about 85 kPa, ten times
    /// the skin bench's squeeze) crushes it through its layers: the step that leaves a tet
    /// inverted after the constraint is an error naming the tet, not a silent result. The
    /// bench's load is not.
    #[test]
    fn a_crushing_load_is_an_error_naming_an_inverted_tet() {
        let (mut body, ids) = tube_body(32, 24);
        let mut crushed = None;
        for _ in 0..180 {
            press(&mut body, &ids, 0.015, 5.0);
            match body.step(1.0 / 60.0) {
                Ok(_) => {}
                Err(e) => {
                    crushed = Some(e);
                    break;
                }
            }
        }
        match crushed {
            Some(SkinError::Crushed {
                count, tet, ratio, ..
            }) => {
                assert!(count > 0 && ratio <= 0.0, "{count} {ratio}");
                assert!(body.tet_volume_ratios()[tet] <= 0.0);
            }
            other => panic!("expected a crushed tissue, got {other:?}"),
        }
        let (mut body, ids) = tube_body(32, 24);
        for _ in 0..60 {
            squeeze(&mut body, &ids);
            body.step(1.0 / 60.0)
                .expect("the bench's squeeze is carried");
        }
    }

    /// A few squeezed steps of a small arm on a pool of `threads` rayon threads.
    #[cfg(feature = "parallel")]
    fn run(threads: usize) -> (Vec<DVec3>, Vec<DVec3>) {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            let (mut body, ids) = tube_body(32, 24);
            for _ in 0..4 {
                squeeze(&mut body, &ids);
                body.step(1.0 / 60.0).expect("step");
            }
            (body.x, body.v)
        })
    }

    /// The bulge weights kept from the last step (deformed set unchanged), patched around the
    /// vertices that joined or left the deformed set, and searched afresh are the same
    /// numbers, over steps where the deformed set grows, stays and shrinks (the band is
    /// released half way); each kind of update happens.
    #[test]
    fn kept_bulge_weights_equal_a_fresh_search() {
        let (mut body, ids) = tube_body(24, 16);
        let mut counts = [0usize; 3];
        for step in 0..40 {
            body.external_force.fill(DVec3::ZERO);
            if step < 20 {
                squeeze(&mut body, &ids);
            }
            // at this step's positions: the weights kept across steps, then a fresh search
            let how = body.update_bulge_weights();
            counts[how as usize] += 1;
            let kept: Vec<u64> = body.bulge_weights().iter().map(|w| w.to_bits()).collect();
            let mut fresh = body.bulge.clone();
            fresh.forget();
            assert_eq!(fresh.update(&body.seeds_now), BulgeUpdate::Searched);
            let fresh: Vec<u64> = fresh.weights().iter().map(|w| w.to_bits()).collect();
            assert_eq!(kept, fresh, "step {step} ({how:?})");
            body.step(1.0 / 60.0).expect("step");
        }
        // Kept, Patched, Searched (the first call always searches)
        assert!(
            counts[0] > 0 && counts[1] > 0 && counts[2] > 1,
            "{counts:?}"
        );
    }

    /// The parallel assembly equals a plain serial loop over the elements through
    /// `ImplicitSystem`'s `add_*` methods: free rows' blocks and right-hand side to 1e-12 of
    /// their scale, constrained rows their mass block only. On a tube with an active region,
    /// moving, perturbed, under gravity, external forces and the whole-object volume force,
    /// with one edge collapsed to a point, over a system poisoned with NaN.
    #[test]
    fn assembly_matches_a_plain_element_loop() {
        use crate::forces::{edge_kernel, outer, tet_volume_force_gradient};
        use crate::layers::Region;
        let targets = TubeParams {
            segments_around: 24,
            segments_along: 16,
            ..TubeParams::default()
        }
        .targets()
        .expect("tube");
        let mesh = TetLayerBuilder::new(targets)
            .region(Region::Sphere {
                centre: [0.0, 0.15, 0.04],
                radius: 0.08,
            })
            .build()
            .expect("mesh");
        let material = TissueMaterial {
            gravity: true,
            ..TissueMaterial::default()
        };
        let mut body = SkinBody::new(mesh, material).expect("body");
        for (i, (x, v)) in body.x.iter_mut().zip(body.v.iter_mut()).enumerate() {
            let w = ((i * 7919) % 13) as f64 / 13.0 - 0.5;
            *x += DVec3::new(0.002 * w, -0.001 * w, 0.0015 * w);
            *v = DVec3::new(0.03 * w, 0.01, -0.02 * w);
            body.external_force[i] = DVec3::new(0.0, 0.1 * w, 0.05);
        }
        body.external_force[0] = DVec3::new(0.3, 0.0, 0.0);
        // one edge of two free ends collapsed to a point: no force and no block of its own
        let free = |g: u32| {
            body.dofs
                .iter()
                .position(|&d| d == g)
                .is_some_and(|l| !body.constrained[l])
        };
        let collapsed = {
            let (edges, _) = body.assembly.elements();
            let e = edges
                .iter()
                .find(|e| free(e.v[0]) && free(e.v[1]))
                .expect("an edge of two free vertices");
            e.v
        };
        body.x[collapsed[1] as usize] = body.x[collapsed[0] as usize];
        let h = 1.0 / 60.0;
        body.global_volume_forces(h);
        // every block is written: none is left from before (the rows are not cleared first)
        assert!(body.assembly.edges_cover(), "the rows skip their clearing");
        body.system
            .matrix
            .blocks
            .fill(DMat3::from_cols_array(&[f64::NAN; 9]));
        body.assemble(h);
        // the reference
        let m = &body.material;
        let pattern = body.system.pattern().clone();
        let mut sys = ImplicitSystem::new(pattern.clone());
        sys.begin(h, &body.local_mass);
        let local = {
            let mut l = vec![NONE; body.x.len()];
            for (k, &g) in body.dofs.iter().enumerate() {
                l[g as usize] = k as u32;
            }
            l
        };
        let slot = |a: usize, b: usize| pattern.slot(a as u32, b as u32).expect("slot");
        let gravity = DVec3::new(0.0, -9.81, 0.0);
        for (l, &g) in body.dofs.iter().enumerate() {
            let g = g as usize;
            let mass = body.local_mass[l];
            sys.add_dfdv(slot(l, l), -m.global_damping * mass * DMat3::IDENTITY);
            sys.add_force(
                l,
                mass * gravity - m.global_damping * mass * body.v[g]
                    + body.external_force[g]
                    + body.grad[g],
            );
        }
        let (edges, tets) = body.assembly.elements();
        for e in edges {
            let (i, j) = (e.v[0] as usize, e.v[1] as usize);
            let (f, k, d) = edge_kernel(
                body.x[i],
                body.x[j],
                body.v[i],
                body.v[j],
                e.rest,
                e.k,
                m.edge_damping * e.k,
            );
            for (a, b, sign) in [(i, j, 1.0), (j, i, -1.0)] {
                let (la, lb) = (local[a] as usize, local[b] as usize);
                sys.add_force(la, sign * f);
                sys.add_dfdx(la, slot(la, la), k, body.v[a]);
                sys.add_dfdx(la, slot(la, lb), -k, body.v[b]);
                sys.add_dfdv(slot(la, la), d);
                sys.add_dfdv(slot(la, lb), -d);
            }
        }
        for t in tets.iter().filter(|t| t.k != 0.0) {
            let p = t.v.map(|i| body.x[i as usize]);
            let vel = t.v.map(|i| body.v[i as usize]);
            let (f, g) = tet_volume_force_gradient(&p, &vel, t.rest, t.k, m.volume_damping * t.k);
            let s = -t.k / (t.rest * t.rest);
            for a in 0..4 {
                let la = local[t.v[a] as usize] as usize;
                sys.add_force(la, f[a]);
                for b in 0..4 {
                    let lb = local[t.v[b] as usize] as usize;
                    let kab = s * outer(g[a], g[b]);
                    sys.add_dfdx(la, slot(la, lb), kab, vel[b]);
                    sys.add_dfdv(slot(la, lb), m.volume_damping * kab);
                }
            }
        }
        // (infinite for a block with a NaN: a slot left unwritten keeps the poison)
        let max_abs = |m: &DMat3| {
            m.to_cols_array().iter().fold(0.0f64, |a, x| {
                if x.is_nan() {
                    f64::INFINITY
                } else {
                    a.max(x.abs())
                }
            })
        };
        let scale = sys.matrix.blocks.iter().map(max_abs).fold(0.0, f64::max);
        let rscale = sys.rhs.iter().map(|r| r.length()).fold(0.0, f64::max);
        let (mut free, mut fixed) = (0, 0);
        for l in 0..body.dofs.len() {
            let (lo, hi) = pattern.row_range(l);
            if body.constrained[l] {
                fixed += 1;
                for s in lo..hi {
                    let expect = if s == pattern.diag_slot(l) {
                        let mass = body.local_mass[l];
                        DMat3::from_diagonal(DVec3::splat(mass + h * m.global_damping * mass))
                    } else {
                        DMat3::ZERO
                    };
                    assert!(max_abs(&(body.system.matrix.blocks[s] - expect)) <= 1e-12 * scale);
                }
                assert_eq!(body.system.rhs[l], DVec3::ZERO);
                continue;
            }
            free += 1;
            // relative to the row's own largest block (rows differ in scale by layer and mass)
            let row_scale = (lo..hi)
                .map(|s| max_abs(&sys.matrix.blocks[s]))
                .fold(0.0, f64::max);
            for s in lo..hi {
                let d = max_abs(&(body.system.matrix.blocks[s] - sys.matrix.blocks[s]));
                assert!(
                    d <= 1e-12 * row_scale,
                    "row {l} slot {s}: {d:e} of {row_scale:e}"
                );
            }
            let d = (body.system.rhs[l] - sys.rhs[l]).length();
            assert!(d <= 1e-12 * rscale, "rhs {l}: {d:e} of {rscale:e}");
        }
        assert!(
            free > 100 && fixed > 100,
            "{free} free, {fixed} constrained rows"
        );
        // exactly symmetric between free rows, bit for bit
        for l in (0..body.dofs.len()).filter(|&l| !body.constrained[l]) {
            let (lo, hi) = pattern.row_range(l);
            for s in lo..hi {
                let c = pattern.col(s);
                if body.constrained[c as usize] {
                    continue;
                }
                let t = slot(c as usize, l);
                assert_eq!(
                    body.system.matrix.blocks[s]
                        .to_cols_array()
                        .map(f64::to_bits),
                    body.system.matrix.blocks[t]
                        .transpose()
                        .to_cols_array()
                        .map(f64::to_bits),
                    "blocks ({l}, {c}) and ({c}, {l})"
                );
            }
        }
    }

    /// A pattern with a slot no edge covers (here an extra pair of two free rows): the rows
    /// are cleared before they are summed, so the extra slot is zero and every other block
    /// is the covering assembly's, bit for bit, even over a poisoned system.
    #[test]
    fn assembly_clears_rows_whose_slots_edges_do_not_cover() {
        let (mut body, ids) = tube_body(16, 12);
        squeeze(&mut body, &ids);
        let h = 1.0 / 60.0;
        body.global_volume_forces(h);
        body.assemble(h);
        let pattern = body.system.pattern().clone();
        let n = pattern.n();
        let (a, b) = (0..n as u32)
            .flat_map(|a| (0..n as u32).map(move |b| (a, b)))
            .find(|&(a, b)| {
                a < b
                    && !body.constrained[a as usize]
                    && !body.constrained[b as usize]
                    && pattern.slot(a, b).is_none()
            })
            .expect("two free rows not coupled");
        let mut pairs = vec![(a, b)];
        for r in 0..n {
            let (lo, hi) = pattern.row_range(r);
            pairs.extend((lo..hi).map(|s| (r as u32, pattern.col(s))));
        }
        let wide = Arc::new(BlockPattern::symmetric(n, pairs));
        let mut local = vec![NONE; body.x.len()];
        for (k, &g) in body.dofs.iter().enumerate() {
            local[g as usize] = k as u32;
        }
        let (edges, tets) = body.assembly.elements();
        let mut assembly = Assembly::new(
            &wide,
            &local,
            &body.constrained,
            edges.to_vec(),
            tets.to_vec(),
        );
        assert!(!assembly.edges_cover());
        let mut sys = ImplicitSystem::new(wide.clone());
        sys.matrix
            .blocks
            .fill(DMat3::from_diagonal(DVec3::splat(f64::NAN)));
        let m = &body.material;
        assert!(!m.gravity, "the inputs below leave gravity out");
        let inputs = RowInputs {
            dofs: &body.dofs,
            mass: &body.local_mass,
            x: &body.x,
            v: &body.v,
            external: &body.external_force,
            grad: &body.grad,
            gravity: DVec3::ZERO,
            global_damping: m.global_damping,
            edge_damping: m.edge_damping,
            volume_damping: m.volume_damping,
        };
        sys.set_step_size(h);
        assembly.assemble(&mut sys, h, &inputs);
        // `+ 0` maps −0 to +0: a block one assembly wrote as −a and the other as 0 − a
        let bits = |m: DMat3| (m + DMat3::ZERO).to_cols_array().map(f64::to_bits);
        for r in 0..n {
            let (lo, hi) = wide.row_range(r);
            for s in lo..hi {
                let c = wide.col(s);
                let got = sys.matrix.blocks[s];
                match pattern.slot(r as u32, c) {
                    Some(t) => assert_eq!(
                        bits(got),
                        bits(body.system.matrix.blocks[t]),
                        "row {r} column {c}"
                    ),
                    None => assert_eq!(got, DMat3::ZERO, "the extra slot ({r}, {c})"),
                }
            }
            assert_eq!(sys.rhs[r], body.system.rhs[r], "right-hand side {r}");
        }
    }

    #[cfg(feature = "parallel")]
    #[test]
    fn step_is_bit_identical_with_one_or_two_threads() {
        let (x1, v1) = run(1);
        let (x2, v2) = run(2);
        assert!(x1.len() > 2048, "large enough for the parallel paths");
        for i in 0..x1.len() {
            assert_eq!(
                x1[i].to_array().map(f64::to_bits),
                x2[i].to_array().map(f64::to_bits)
            );
            assert_eq!(
                v1[i].to_array().map(f64::to_bits),
                v2[i].to_array().map(f64::to_bits)
            );
        }
    }
}
