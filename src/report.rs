//! The `report.json` schema: what one run measured, as typed structs (serialised with serde).

use crate::fit::BandFit;
use crate::shell::ShellFit;
use glam::DVec3;
use serde::Serialize;

/// `report.json`.
#[derive(Clone, Debug, Serialize, Default)]
pub struct Report {
    /// The scene's name.
    pub scene: String,
    /// Coupled steps run (fewer than asked if interrupted).
    pub steps: usize,
    /// Time step, s.
    pub dt: f64,
    /// Tetrahedra of the tissue mesh.
    pub tets: usize,
    /// Vertices of the skin surface.
    pub skin_vertices: usize,
    /// Vertices of the garment.
    pub cloth_vertices: usize,
    /// Wall-clock time of the step loop, s.
    pub wall_seconds: f64,
    /// Coupled steps per second of wall-clock time (the FPS of Table 1).
    pub steps_per_second: f64,
    /// Seconds spent in the paper's three phases, summed over the steps.
    pub phase_seconds: Phases,
    /// The phases' parts (skin forces + integrator, cloth step, DPH refit, exchange).
    pub phase_detail_seconds: PhaseDetail,
    /// Per coupled step of a moving figure: penetration, contacts, pressure, volume (empty
    /// for a still figure).
    pub series: Vec<StepSample>,
    /// Tissue volume at the end.
    pub volume: VolumeReport,
    /// Contact between garment and skin.
    pub contact: ContactReport,
    /// The garment's stretch, seams and fit (none for a bare figure).
    pub garment: Option<GarmentReport>,
    /// The skin's displacement and the skin solver's effort.
    pub skin: SkinReport,
    /// The scene's landmarks followed relative to their bones (e.g. the nipples relative to
    /// the thorax), with their amplitude per stride of a looped motion.
    pub landmarks: Vec<crate::landmarks::LandmarkReport>,
    /// The body was rigid (`--no-skin`).
    pub rigid_skin: bool,
    /// The run was stopped early; the figures hold the state at `steps`.
    pub interrupted: bool,
    /// How the run ended: `"complete"`, `"interrupted"` (as `interrupted`) or
    /// `"failed: <reason>"` (then the report holds only `scene`, `dt` and this).
    pub status: RunStatus,
    /// The peak memory estimated before the body was built, MB ([`crate::memory`]).
    pub estimated_memory_mb: f64,
    /// The process's peak resident memory after the last step, before the outputs are
    /// written, MB (`VmHWM`; none where it cannot be read).
    pub peak_memory_mb: Option<f64>,
    /// What the layer repair of the tissue mesh changed.
    pub repair: Option<skin_sim::layers::RepairReport>,
    /// The same garment on the rigid body (`compare_rigid` scenes).
    pub rigid_baseline: Option<RigidBaseline>,
    /// Final garment positions (not serialised).
    #[serde(skip)]
    pub final_cloth_x: Vec<DVec3>,
}

impl Report {
    /// Writes the report as pretty JSON to `path` ([`crate::output_dir::write_atomic`]).
    ///
    /// # Errors
    /// The file cannot be written.
    pub fn write_json(&self, path: &std::path::Path) -> anyhow::Result<()> {
        crate::output_dir::write_atomic(path, |w| serde_json::to_writer_pretty(w, self))
    }

    /// The report of a run of `scene` that failed with `error`: the scene's name and time step
    /// and the status, every figure zero.
    #[must_use]
    pub fn failed(scene: &crate::Scene, error: &anyhow::Error) -> Self {
        Self {
            scene: scene.name.clone(),
            dt: scene.dt,
            status: RunStatus::Failed(format!("{error:#}").replace('\n', " ")),
            ..Self::default()
        }
    }
}

/// How a run ended (`report.json`'s `status`: `"complete"`, `"interrupted"`, `"failed: …"`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum RunStatus {
    /// Every step ran and every output was written.
    #[default]
    Complete,
    /// A signal (Ctrl-C, SIGTERM) or the caller's stop flag ended the run early; the outputs
    /// hold the state at the last step run.
    Interrupted,
    /// The run stopped with this error; the frames written before it are kept.
    Failed(String),
}

impl Serialize for RunStatus {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Complete => s.serialize_str("complete"),
            Self::Interrupted => s.serialize_str("interrupted"),
            Self::Failed(reason) => s.serialize_str(&format!("failed: {reason}")),
        }
    }
}

/// The garment on the rigid body beside the soft-tissue run (paper Fig. 5a/6a vs 5b/6b).
#[derive(Clone, Debug, Serialize, Default)]
pub struct RigidBaseline {
    /// Contacts at the last step.
    pub contacts_last_step: usize,
    /// 95th percentile of the loaded triangles' pressure, kPa.
    pub p95_pressure_kpa: f64,
    /// Mean pressure of the loaded triangles, kPa.
    pub mean_pressure_kpa: f64,
    /// Largest stretch of a garment triangle.
    pub max_strain: f64,
    /// Area-weighted mean stretch of the garment (as `garment.mean_strain`).
    pub mean_strain: f64,
    /// Largest and mean depth of the garment's vertices below the unloaded skin, m (≈ 0 on
    /// the rigid body; compare `garment.max_sink_m`).
    pub max_sink_m: f64,
    /// Mean depth of the garment's vertices below the unloaded skin, m.
    pub mean_sink_m: f64,
    /// Mean displacement of the skin in the scene's `probe` region, m (zero: the rigid body
    /// cannot move; compare `skin.probe_mean_displacement_m`).
    pub probe_mean_displacement_m: Option<[f64; 3]>,
}

/// Seconds of the paper's Table 1 phases, summed over the steps.
#[derive(Clone, Debug, Serialize, Default)]
pub struct Phases {
    /// Forces and implicit integration (skin and cloth), s.
    pub forces_integrator: f64,
    /// The skin's geometric volume constraint, s.
    pub geometric_constraints: f64,
    /// DPH refit and the impulse/friction exchange, s.
    pub collision: f64,
}

/// Parts of [`Phases`]: `forces_integrator` is the skin's global volume, assembly, solve
/// (and its integration) plus the cloth step; `collision` is the refit plus the exchange. The
/// skin and the cloth step at the same time on their own threads.
#[derive(Clone, Debug, Serialize, Default)]
pub struct PhaseDetail {
    /// The skin's global volume term, s.
    pub skin_global_volume: f64,
    /// The skin's force and Hessian assembly, s.
    pub skin_assembly: f64,
    /// The skin's linear solve, s.
    pub skin_solve: f64,
    /// The cloth step, s.
    pub cloth_step: f64,
    /// Of `cloth_step`: force kernels and assembly.
    pub cloth_assembly: f64,
    /// Of `cloth_step`: the linear solve.
    pub cloth_solve: f64,
    /// Refitting the DPH to the moved skin, s.
    pub dph_refit: f64,
    /// The impulse and friction exchange, s.
    pub exchange: f64,
    /// Posing and skinning the figure before each step (moving figures), s.
    pub skinning: f64,
}

/// The tissue volume at the end of the run.
#[derive(Clone, Debug, Serialize, Default)]
pub struct VolumeReport {
    /// Relative change of the total tissue volume from rest.
    pub total_change_rel: f64,
    /// Smallest tet volume over its rest volume.
    pub tet_ratio_min: f64,
    /// Largest tet volume over its rest volume.
    pub tet_ratio_max: f64,
}

/// Garment-skin contact: penetration, contacts, pressure.
#[derive(Clone, Debug, Serialize, Default)]
pub struct ContactReport {
    /// Deepest garment point inside the cloth thickness at the last step, m.
    pub max_penetration_m: f64,
    /// Deepest such point after any step, m.
    pub max_penetration_any_step_m: f64,
    /// Contacts at the last step.
    pub contacts_last_step: usize,
    /// Largest skin triangle pressure, averaged over the last steps, kPa.
    pub max_pressure_kpa: f64,
    /// Centroid of the skin triangle with the peak pressure, m.
    pub max_pressure_at_m: Option<[f64; 3]>,
    /// 95th percentile of the loaded triangles' pressure, kPa (robust to single-triangle
    /// peaks).
    pub p95_pressure_kpa: f64,
    /// Mean pressure of the loaded triangles, kPa.
    pub mean_pressure_kpa: f64,
    /// The cloth thickness the contact keeps, m.
    pub cloth_thickness_m: f64,
}

/// The garment at the end: stretch, seams, sinking, fit.
#[derive(Clone, Debug, Serialize, Default)]
pub struct GarmentReport {
    /// Largest stretch of a garment triangle.
    pub max_strain: f64,
    /// Largest gap across a sewn seam, m.
    pub max_seam_gap_m: f64,
    /// Area-weighted mean over the garment of each triangle's larger warp/weft stretch
    /// (compression counted as 0).
    pub mean_strain: f64,
    /// Largest and mean depth of the garment's vertices below the unloaded skin, m
    /// (`compare_rigid` scenes).
    pub max_sink_m: Option<f64>,
    /// Mean depth of the garment's vertices below the unloaded skin, m.
    pub mean_sink_m: Option<f64>,
    /// Centroid of the most stretched garment triangle, m.
    pub max_strain_at_m: Option<[f64; 3]>,
    /// How a fitted band was sized from the body (fitted bands only).
    pub band_fit: Option<BandFit>,
    /// How a fitted OBJ shell was put on (`FittedObj` only).
    pub shell_fit: Option<ShellFit>,
    /// How far the garment moved over the body from the end of its fit-in to the end of the
    /// run (`None` if the run ended before the fit-in did).
    pub slip: Option<crate::slip::Slip>,
}

/// The skin at the end, and the skin solver's effort over the run.
#[derive(Clone, Debug, Serialize, Default)]
pub struct SkinReport {
    /// Largest inward displacement of a skin vertex from rest, along its rest normal, m.
    pub max_indentation_m: f64,
    /// The 99th percentile of the skin surface vertices' inward displacement, m: the value
    /// with ⌈N/100⌉ of the N vertices at or above it (so the maximum when N ≤ 100; 0 if fewer
    /// moved in). A garment's indentation without the single-vertex outliers that decide
    /// `max_indentation_m` (a fold touching down, one vertex of a crease).
    pub p99_indentation_m: f64,
    /// Largest outward displacement of a skin vertex from rest, along its rest normal, m.
    pub max_bulge_m: f64,
    /// Mean displacement from rest of the skin vertices inside the scene's `probe` region, m
    /// (e.g. the breasts under a bra: its y component is the lift).
    pub probe_mean_displacement_m: Option<[f64; 3]>,
    /// Skin vertices inside the probe region.
    pub probe_vertices: usize,
    /// Mean CG iterations of the skin solve per coupled step (0 with `solver: Cholesky`).
    pub mean_solver_iterations: f64,
    /// Mean sweeps of the geometric volume constraint per step.
    pub mean_constraint_sweeps: f64,
    /// Steps whose constraint sweeps stopped because they stalled (the tets around some
    /// vertices could not all be brought inside their range: docs/model.md, "Convergence").
    pub constraint_stalled_steps: usize,
    /// Tets outside their volume range after the last step's constraint.
    pub tets_outside_range_last_step: usize,
    /// The most tets left outside their range after any step.
    pub tets_outside_range_max: usize,
    /// The farthest any tet was left outside its range after any step, as a fraction of its
    /// rest volume.
    pub worst_outside_rel_any_step: f64,
}

/// One coupled step of a moving figure.
#[derive(Clone, Debug, Serialize, Default, PartialEq)]
pub struct StepSample {
    /// The step (1-based).
    pub step: usize,
    /// Simulated time at its end, s.
    pub t: f64,
    /// Deepest cloth point below the skin after the exchange, m.
    pub max_penetration_m: f64,
    /// Contacts.
    pub contacts: usize,
    /// Largest contact pressure on a skin triangle, kPa.
    pub max_pressure_kpa: f64,
    /// Tissue volume change from the start, relative.
    pub volume_change_rel: f64,
    /// Tets left outside their volume range after the geometric constraint.
    pub tets_outside_range: usize,
    /// How far the tet farthest outside its range is from it after the constraint, as a
    /// fraction of its rest volume.
    pub worst_outside_rel: f64,
}
