//! [`CoupledStepper`]: cloth and skin each on their own thread, synchronised only at collision.
//!
//! One coupled step, as messages over crossbeam channels (no locks inside a step):
//!
//! ```text
//! coordinator ──Step──▶ skin thread:  skin.step(dt); refit DPH ──▶ (DPH, surface velocities)
//!             ──Step──▶ cloth thread: cloth.step(dt)            ──▶ done
//!             ──Exchange(DPH, surface)──▶ cloth thread: queries + impulses + correction
//!                                          ──▶ (DPH, new surface velocities, stats)
//!             ──Apply(DPH, velocities)──▶ skin thread (applied before its next step)
//! ```
//!
//! The DPH and the surface snapshot move between threads by value (a pointer move), never
//! shared. The exchange runs in a fixed order, so runs are deterministic whatever the number
//! of rayon threads.
//!
//! Files: this one (the coordinator, its messages and statistics), `error.rs` (what can fail),
//! `skin_worker.rs` and `cloth_worker.rs` (the two engine threads).

mod cloth_worker;
mod error;
mod skin_worker;

pub use error::CouplingError;

use crate::dph::{Dph, PrismBand};
use crate::exchange::{ContactParams, SkinSurface};
use cloth_sim::Cloth;
use crossbeam_channel::{Receiver, Sender, unbounded};
use glam::{DMat3, DQuat, DVec3};
use skin_sim::SkinBody;
use snug_numerics::gather::gather3;
use std::thread::JoinHandle;

/// Per-step figures of a coupled step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CoupledStepStats {
    /// Seconds in skin forces + integrator plus the cloth step.
    pub forces_integrator_seconds: f64,
    /// Seconds in the skin's geometric volume constraint.
    pub geometric_constraint_seconds: f64,
    /// Seconds in DPH refit, queries, impulses and corrections.
    pub collision_seconds: f64,
    /// Contacts in this step.
    pub contacts: usize,
    /// Deepest cloth point below the skin after the exchange, m.
    pub max_penetration: f64,
    /// Deepest cloth point below the skin before the position correction, m.
    pub max_depth_before: f64,
    /// Contact pressure per skin triangle this step, Pa: the load lumped to the skin vertices,
    /// divided by their lumped areas, averaged over the triangle's vertices.
    pub pressure: Vec<f64>,
    /// Total normal contact force on the skin this step, N: per skin triangle the larger of
    /// impulses / dt and the quasi-static reaction.
    pub normal_force: f64,
    /// Skin whole-object volume, m³.
    pub skin_volume: f64,
    /// CG iterations of this step's skin solve (0 for Cholesky).
    pub skin_solver_iterations: usize,
    /// What this step's geometric volume constraint did (sweeps, stall, tets left outside).
    pub skin_constraint: skin_sim::constraint::ProjectionStats,
    /// Of `forces_integrator_seconds`: the skin's whole-object volume force.
    pub skin_global_volume_seconds: f64,
    /// Of `forces_integrator_seconds`: the skin's system assembly.
    pub skin_assembly_seconds: f64,
    /// Of `forces_integrator_seconds`: the skin's linear solve.
    pub skin_solve_seconds: f64,
    /// Of `forces_integrator_seconds`: the cloth step (on its own thread, beside the skin's).
    pub cloth_seconds: f64,
    /// Of `cloth_seconds`: the cloth's force kernels and system assembly.
    pub cloth_assembly_seconds: f64,
    /// Of `cloth_seconds`: the cloth's linear solve.
    pub cloth_solve_seconds: f64,
    /// Of `collision_seconds`: the DPH refit (skin thread, after its step).
    pub refit_seconds: f64,
    /// Of `collision_seconds`: the exchange (cloth thread, after both steps).
    pub exchange_seconds: f64,
    /// Positions after this step of the tissue vertices given to [`CoupledStepper::watch`],
    /// in that order, m.
    pub watched: Vec<DVec3>,
    /// The cloth's extremes after the exchange (speed, strain, penetration, non-finite).
    pub cloth_extremes: crate::StateExtremes,
    /// The tissue's extremes after its step (speed, non-finite).
    pub skin_extremes: crate::StateExtremes,
}

enum SkinCmd {
    Step(f64),
    /// The skeleton's pose at the end of the next step: every tissue vertex's skinned
    /// position and rotation (see [`SkinBody::set_pose`]).
    Pose(Vec<DVec3>, Vec<DQuat>),
    Watch(Vec<u32>),
    Apply(Box<Dph>, Vec<DVec3>, Vec<DVec3>, Vec<DMat3>),
    Snapshot,
    Finish,
}

enum SkinReply {
    Stepped {
        dph: Box<Dph>,
        surface: SkinSurface,
        stats: Box<skin_sim::SkinStepStats>,
        refit_seconds: f64,
        volume: f64,
        watched: Vec<DVec3>,
        extremes: Box<crate::StateExtremes>,
    },
    Snapshot(Vec<DVec3>),
    Finished(Box<SkinBody>),
    Failed(CouplingError),
}

enum ClothCmd {
    Step(f64),
    Targets(Vec<(u32, DVec3)>),
    Exchange(Box<Dph>, SkinSurface, f64),
    Snapshot,
    Finish,
}

enum ClothReply {
    /// The cloth step's wall time (s) and its statistics.
    Stepped(f64, cloth_sim::ClothStepStats),
    Exchanged {
        dph: Box<Dph>,
        surface: SkinSurface,
        stats: Box<crate::exchange::ExchangeStats>,
        penetration: f64,
        seconds: f64,
        extremes: Box<crate::StateExtremes>,
    },
    Snapshot(Vec<DVec3>),
    Finished(Box<Cloth>),
    Failed(CouplingError),
}

/// Drives a [`SkinBody`] and any number of garments merged into one [`Cloth`] on two threads.
pub struct CoupledStepper {
    skin_tx: Sender<SkinCmd>,
    skin_rx: Receiver<SkinReply>,
    cloth_tx: Sender<ClothCmd>,
    cloth_rx: Receiver<ClothReply>,
    threads: Vec<JoinHandle<()>>,
    /// Skin surface triangles and each surface vertex's lumped area (a third of its
    /// triangles' rest areas), for nodal pressure.
    skin_triangles: Vec<[u32; 3]>,
    vertex_area: Vec<f64>,
    vertex_load: Vec<f64>,
    steps: u64,
}

fn surface_areas(x: &[DVec3], tris: &[[u32; 3]]) -> Vec<f64> {
    tris.iter()
        .map(|t| {
            let [a, b, c] = gather3(x, t);
            0.5 * (b - a).cross(c - a).length()
        })
        .collect()
}

impl CoupledStepper {
    /// Starts the two engine threads. `rigid_skin` keeps the skin fixed (the paper's Fig. 5a/6a
    /// baseline: the garment on a rigid body).
    pub fn new(
        skin: SkinBody,
        cloth: Cloth,
        params: ContactParams,
        band: PrismBand,
        rigid_skin: bool,
    ) -> Result<Self, CouplingError> {
        for (field, value, ok, expected) in [
            (
                "ContactParams::friction",
                params.friction,
                params.friction >= 0.0 && params.friction < 10.0,
                "in [0, 10)",
            ),
            (
                "ContactParams::thickness",
                params.thickness,
                params.thickness > 0.0 && params.thickness < 0.05,
                "in (0, 0.05) m",
            ),
        ] {
            if !ok || !value.is_finite() {
                return Err(CouplingError::Parameter {
                    field,
                    value,
                    expected,
                });
            }
        }
        if band.d_out < params.thickness {
            return Err(CouplingError::Parameter {
                field: "PrismBand::d_out",
                value: band.d_out,
                expected: "at least the cloth thickness",
            });
        }
        let ids = skin.skin_vertex_ids();
        let surf_x: Vec<DVec3> = ids.iter().map(|&i| skin.x[i as usize]).collect();
        let dph = Box::new(Dph::build(&surf_x, skin.skin_triangles(), band)?);
        let triangle_area = surface_areas(&surf_x, skin.skin_triangles());
        let skin_triangles = skin.skin_triangles().to_vec();
        let mut vertex_area = vec![0.0; surf_x.len()];
        for (t, a) in skin_triangles.iter().zip(&triangle_area) {
            for &i in t {
                vertex_area[i as usize] += a / 3.0;
            }
        }
        let mut hits = Vec::new();
        dph.query_batch(&cloth.x, &mut hits);
        let inside: Vec<(usize, f64)> = hits
            .iter()
            .enumerate()
            .filter_map(|(i, h)| h.map(|h| (i, -h.signed_distance)))
            .filter(|(_, d)| *d > 0.0)
            .collect();
        if let Some(&(deepest_vertex, depth)) = inside.iter().max_by(|a, b| a.1.total_cmp(&b.1)) {
            return Err(CouplingError::StartsInPenetration {
                vertices: inside.len(),
                deepest_mm: 1e3 * depth,
                deepest_vertex,
                deepest_at: cloth.x[deepest_vertex].to_array(),
            });
        }
        let (skin_tx, skin_cmd_rx) = unbounded::<SkinCmd>();
        let (skin_reply_tx, skin_rx) = unbounded::<SkinReply>();
        let (cloth_tx, cloth_cmd_rx) = unbounded::<ClothCmd>();
        let (cloth_reply_tx, cloth_rx) = unbounded::<ClothReply>();
        let area_for_skin = triangle_area.clone();
        let skin_thread = std::thread::Builder::new()
            .name("snug-skin".into())
            .spawn(move || {
                skin_worker::skin_worker(
                    skin,
                    ids,
                    dph,
                    area_for_skin,
                    rigid_skin,
                    skin_cmd_rx,
                    skin_reply_tx,
                )
            })
            .map_err(|_| CouplingError::Thread("skin"))?;
        let cloth_thread = std::thread::Builder::new()
            .name("snug-cloth".into())
            .spawn(move || cloth_worker::cloth_worker(cloth, params, cloth_cmd_rx, cloth_reply_tx))
            .map_err(|_| CouplingError::Thread("cloth"))?;
        Ok(Self {
            skin_tx,
            skin_rx,
            cloth_tx,
            cloth_rx,
            threads: vec![skin_thread, cloth_thread],
            vertex_load: vec![0.0; vertex_area.len()],
            skin_triangles,
            vertex_area,
            steps: 0,
        })
    }

    /// Sets the skeleton's pose for the next step: `positions` and `rotations` hold every
    /// tissue vertex's skinned position and skinning rotation at the end of the step (see
    /// [`SkinBody::set_pose`]). On a rigid skin the whole surface is moved there, with the
    /// velocity that takes it there in one step.
    pub fn set_pose(
        &mut self,
        positions: Vec<DVec3>,
        rotations: Vec<DQuat>,
    ) -> Result<(), CouplingError> {
        self.skin_tx
            .send(SkinCmd::Pose(positions, rotations))
            .map_err(|_| CouplingError::Thread("skin"))
    }

    /// Moves held cloth vertices (pins) to these positions by the end of the next step, e.g.
    /// strap ends carried by the shoulders of a moving figure (see
    /// [`cloth_sim::Cloth::set_attachment_targets`]); a vertex that is not held is an error
    /// of the next step.
    pub fn set_attachment_targets(
        &mut self,
        targets: Vec<(u32, DVec3)>,
    ) -> Result<(), CouplingError> {
        self.cloth_tx
            .send(ClothCmd::Targets(targets))
            .map_err(|_| CouplingError::Thread("cloth"))
    }

    /// Reports the positions of these tissue vertices after every step
    /// ([`CoupledStepStats::watched`]), e.g. landmarks followed through a motion; replaces
    /// the vertices watched before. An index past the tissue's vertices is an error of the
    /// next step.
    pub fn watch(&mut self, vertices: Vec<u32>) -> Result<(), CouplingError> {
        self.skin_tx
            .send(SkinCmd::Watch(vertices))
            .map_err(|_| CouplingError::Thread("skin"))
    }

    /// One coupled step of `dt` seconds.
    pub fn step(&mut self, dt: f64) -> Result<CoupledStepStats, CouplingError> {
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(CouplingError::Parameter {
                field: "dt",
                value: dt,
                expected: "a positive time step in s",
            });
        }
        self.skin_tx
            .send(SkinCmd::Step(dt))
            .map_err(|_| CouplingError::Thread("skin"))?;
        self.cloth_tx
            .send(ClothCmd::Step(dt))
            .map_err(|_| CouplingError::Thread("cloth"))?;
        let mut out = CoupledStepStats::default();
        let (dph, surface) = match self
            .skin_rx
            .recv()
            .map_err(|_| CouplingError::Thread("skin"))?
        {
            SkinReply::Stepped {
                dph,
                surface,
                stats,
                refit_seconds,
                volume,
                watched,
                extremes,
            } => {
                out.watched = watched;
                out.skin_extremes = *extremes;
                out.forces_integrator_seconds += stats.forces_integrator_seconds;
                out.geometric_constraint_seconds += stats.geometric_constraint_seconds;
                out.skin_solver_iterations = stats.solver_iterations;
                out.skin_constraint = stats.projection;
                out.skin_global_volume_seconds = stats.global_volume_seconds;
                out.skin_assembly_seconds = stats.assembly_seconds;
                out.skin_solve_seconds = stats.solve_seconds;
                out.collision_seconds += refit_seconds;
                out.refit_seconds = refit_seconds;
                out.skin_volume = volume;
                (dph, surface)
            }
            SkinReply::Failed(e) => return Err(e),
            _ => return Err(CouplingError::Thread("skin")),
        };
        match self
            .cloth_rx
            .recv()
            .map_err(|_| CouplingError::Thread("cloth"))?
        {
            ClothReply::Stepped(s, stats) => {
                out.forces_integrator_seconds += s;
                out.cloth_seconds = s;
                out.cloth_assembly_seconds = stats.assembly_seconds;
                out.cloth_solve_seconds = stats.solve_seconds;
            }
            ClothReply::Failed(e) => return Err(e),
            _ => return Err(CouplingError::Thread("cloth")),
        }
        self.cloth_tx
            .send(ClothCmd::Exchange(dph, surface, dt))
            .map_err(|_| CouplingError::Thread("cloth"))?;
        match self
            .cloth_rx
            .recv()
            .map_err(|_| CouplingError::Thread("cloth"))?
        {
            ClothReply::Exchanged {
                dph,
                surface,
                stats,
                penetration,
                seconds,
                extremes,
            } => {
                out.cloth_extremes = *extremes;
                out.collision_seconds += seconds;
                out.exchange_seconds = seconds;
                out.contacts = stats.contacts;
                out.max_penetration = penetration;
                out.max_depth_before = stats.max_depth_before;
                // Per triangle, the larger of the impulsive load (J/dt) and the quasi-static
                // reaction: for a resting garment both are its weight, so their sum would count
                // it twice; an impact is all impulse, a squeeze all reaction.
                let load: Vec<f64> = stats
                    .triangle_impulse
                    .iter()
                    .zip(&stats.triangle_force)
                    .map(|(j, f)| (j / dt).max(*f))
                    .collect();
                out.normal_force = load.iter().sum();
                // Nodal pressure: each triangle's load is lumped to its vertices and divided
                // by their lumped areas, then averaged back to the triangles. The total force
                // is unchanged; a cloth vertex whose load lands on one small skin triangle no
                // longer shows as a spike of load / (that triangle's area).
                self.vertex_load.fill(0.0);
                for (t, l) in self.skin_triangles.iter().zip(&load) {
                    for &i in t {
                        self.vertex_load[i as usize] += l / 3.0;
                    }
                }
                let nodal = |i: u32| {
                    let a = self.vertex_area[i as usize];
                    if a > 0.0 {
                        self.vertex_load[i as usize] / a
                    } else {
                        0.0
                    }
                };
                out.pressure = self
                    .skin_triangles
                    .iter()
                    .map(|t| t.iter().map(|&i| nodal(i)).sum::<f64>() / 3.0)
                    .collect();
                self.skin_tx
                    .send(SkinCmd::Apply(
                        dph,
                        surface.v,
                        surface.force,
                        surface.stiffness,
                    ))
                    .map_err(|_| CouplingError::Thread("skin"))?;
            }
            ClothReply::Failed(e) => return Err(e),
            _ => return Err(CouplingError::Thread("cloth")),
        }
        self.steps += 1;
        Ok(out)
    }

    /// Current skin body positions and cloth positions.
    pub fn snapshot(&mut self) -> Result<(Vec<DVec3>, Vec<DVec3>), CouplingError> {
        self.skin_tx
            .send(SkinCmd::Snapshot)
            .map_err(|_| CouplingError::Thread("skin"))?;
        self.cloth_tx
            .send(ClothCmd::Snapshot)
            .map_err(|_| CouplingError::Thread("cloth"))?;
        let s = match self.skin_rx.recv() {
            Ok(SkinReply::Snapshot(x)) => x,
            _ => return Err(CouplingError::Thread("skin")),
        };
        let c = match self.cloth_rx.recv() {
            Ok(ClothReply::Snapshot(x)) => x,
            _ => return Err(CouplingError::Thread("cloth")),
        };
        Ok((s, c))
    }

    /// Stops the threads and hands back the two engines.
    pub fn finish(mut self) -> Result<(SkinBody, Cloth), CouplingError> {
        self.skin_tx
            .send(SkinCmd::Finish)
            .map_err(|_| CouplingError::Thread("skin"))?;
        self.cloth_tx
            .send(ClothCmd::Finish)
            .map_err(|_| CouplingError::Thread("cloth"))?;
        let skin = match self.skin_rx.recv() {
            Ok(SkinReply::Finished(b)) => *b,
            _ => return Err(CouplingError::Thread("skin")),
        };
        let cloth = match self.cloth_rx.recv() {
            Ok(ClothReply::Finished(c)) => *c,
            _ => return Err(CouplingError::Thread("cloth")),
        };
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        Ok((skin, cloth))
    }
}

/// Runs `f` on a thread of rayon's pool, the calling engine thread waiting for it (the
/// engines' steps do this themselves; the refit and the exchange go through here).
///
/// The skin and cloth threads each drive a step while the other does too. Run on the engine
/// threads themselves, their parallel work would share two cores among four busy threads,
/// and each fork–join of the skin's CG (two halves per iteration) would wait whenever the
/// OS gave one of its halves' cores to the cloth. In the pool, the two engines' work shares
/// the pool's threads: while one thread runs the cloth step, a join on the other runs both
/// of its halves itself. Results do not depend on which thread runs what (both engines are
/// thread-count independent).
fn in_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    snug_numerics::par::in_pool(f)
}
