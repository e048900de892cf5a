//! Simulation parameters, attachments and step statistics.

use crate::error::{ClothError, bad, non_negative, positive};
use glam::DVec3;
use snug_numerics::implicit::LinearSolver;
#[cfg(feature = "serde")]
use snug_numerics::solve::CgSettings;

/// Serde mirror of `CgSettings`.
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(remote = "CgSettings", deny_unknown_fields)]
struct CgSettingsDef {
    tolerance: f64,
    max_iterations: usize,
    #[serde(default)]
    absolute_tolerance: f64,
}

/// Serde mirror of [`LinearSolver`]: RON `Cg((tolerance: 1e-4, max_iterations: 200))` or
/// `Cholesky`.
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(remote = "LinearSolver")]
enum LinearSolverDef {
    Cg(#[serde(with = "CgSettingsDef")] CgSettings),
    Cholesky,
}

/// Stiffness-proportional damping time constants, s: each force's damping coefficient is its
/// stiffness times the constant (`k_d = τ·k`), applied as Baraff–Witkin condition damping.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct Damping {
    /// Stretch (warp and weft). Default `1e-3`.
    pub stretch: f64,
    /// Shear. Default `1e-3`.
    pub shear: f64,
    /// Bending. Default `1e-2`.
    pub bend: f64,
    /// Seam springs. Default `1e-3`.
    pub seam: f64,
}

impl Default for Damping {
    fn default() -> Self {
        Self {
            stretch: 1e-3,
            shear: 1e-3,
            bend: 1e-2,
            seam: 1e-3,
        }
    }
}

impl Damping {
    /// No damping at all.
    pub const NONE: Self = Self {
        stretch: 0.0,
        shear: 0.0,
        bend: 0.0,
        seam: 0.0,
    };
}

/// A fit-in phase: the rest shape starts at `initial_scale` times its true size and shrinks
/// (or grows) linearly to it over `duration` seconds, so a garment smaller than the body can be
/// put on from a larger, collision-free start.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct FitIn {
    /// Rest scale at `t = 0` relative to the true size (e.g. `1.3`). The initial positions are
    /// scaled by it too (about the placement centre).
    pub initial_scale: f64,
    /// Time to reach the true size, s.
    pub duration: f64,
}

/// Parameters of a cloth simulation. All fields have defaults; unknown fields are rejected.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct ClothParams {
    /// Gravity, m/s². Default `(0, −9.81, 0)`.
    pub gravity: DVec3,
    /// Damping time constants. Default [`Damping::default`].
    pub damping: Damping,
    /// Linear air drag `f = −c·A·v` per vertex (`A` its lumped area), N·s/m³. Default `0`.
    pub air_drag: f64,
    /// Linear solver. Default `Cholesky` (faer, supernodal; each step's own factor, f32 refined
    /// to a relative residual of 1e-10, f64 fallback). Block-Jacobi CG
    /// (`Cg(..)`, warm-started) is faster on very large garments but hits its iteration cap
    /// without converging on stiff fabrics (relative residual 2e-3–3e-2 on cotton at
    /// dt = 1/60, docs/performance.md), and unconverged warm starts let a shrinking garment
    /// tunnel through the body.
    #[cfg_attr(feature = "serde", serde(with = "LinearSolverDef"))]
    pub solver: LinearSolver,
    /// Size factor scaling the rest shape (pattern) and the initial geometry: one pattern
    /// graded to several sizes. Default `1`.
    pub size_factor: f64,
    /// Optional fit-in phase. Default `None`.
    pub fit_in: Option<FitIn>,
    /// Gravity during the fit-in phase too. Default `false`: the garment is put on weightless
    /// (as the coupling puts it on frictionless), and gravity acts from the end of the fit-in,
    /// when friction grips; a band tightening on a short limb under its own weight and without
    /// friction would slide off its end.
    pub fit_in_gravity: bool,
    /// Stiffness of each seam's zero-length spring, N/m. Default `None`: the fabric's larger
    /// stretch stiffness ([`ClothParams::seam_stiffness_for`]), so a seam is about as stiff
    /// as the fabric it joins (a fixed 1,000 N/m let a tight denim belt's seam open by
    /// 3.1 mm; 8,900 N/m keeps it at 1 mm).
    pub seam_stiffness: Option<f64>,
}

impl Default for ClothParams {
    fn default() -> Self {
        Self {
            gravity: DVec3::new(0.0, -9.81, 0.0),
            damping: Damping::default(),
            air_drag: 0.0,
            solver: LinearSolver::Cholesky,
            size_factor: 1.0,
            fit_in: None,
            fit_in_gravity: false,
            seam_stiffness: None,
        }
    }
}

impl ClothParams {
    /// The seam springs' stiffness for `fabric`, N/m: `seam_stiffness`, or the fabric's
    /// larger stretch stiffness. A seam pair spans a strip about one edge long and one edge
    /// wide, whose own stretch stiffness is about `k_stretch`, so the seam opens by about the
    /// fabric's strain times an edge length. (Ten times stiffer closed the belt's seam no
    /// better than 1 mm but made a skin triangle under it collapse on the MakeHuman waist.)
    #[must_use]
    pub fn seam_stiffness_for(&self, fabric: &crate::Fabric) -> f64 {
        self.seam_stiffness
            .unwrap_or(fabric.stretch_warp.max(fabric.stretch_weft))
    }

    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), ClothError> {
        if !self.gravity.is_finite() {
            return Err(bad("params.gravity", "must be finite"));
        }
        non_negative("params.damping.stretch", self.damping.stretch)?;
        non_negative("params.damping.shear", self.damping.shear)?;
        non_negative("params.damping.bend", self.damping.bend)?;
        non_negative("params.damping.seam", self.damping.seam)?;
        non_negative("params.air_drag", self.air_drag)?;
        positive("params.size_factor", self.size_factor)?;
        if let Some(k) = self.seam_stiffness {
            non_negative("params.seam_stiffness", k)?;
        }
        if let Some(f) = self.fit_in {
            positive("params.fit_in.initial_scale", f.initial_scale)?;
            non_negative("params.fit_in.duration", f.duration)?;
        }
        if let LinearSolver::Cg(s) = self.solver {
            positive("params.solver.tolerance", s.tolerance)?;
            if s.max_iterations == 0 {
                return Err(bad("params.solver.max_iterations", "must be at least 1"));
            }
        }
        Ok(())
    }

    /// Rest scale (relative to the pattern) at time `t`: `size_factor` times the fit-in ramp.
    #[must_use]
    pub fn rest_scale(&self, t: f64) -> f64 {
        let fit = match self.fit_in {
            Some(f) if f.duration > 0.0 => {
                let a = (t / f.duration).clamp(0.0, 1.0);
                f.initial_scale + (1.0 - f.initial_scale) * a
            }
            Some(f) if t <= 0.0 => f.initial_scale,
            _ => 1.0,
        };
        self.size_factor * fit
    }
}

/// How constrained vertices move: their position is `initial + offset(t)`.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Motion {
    /// Held where they start (a pin).
    Fixed,
    /// Moving with `velocity` (m/s) from time `start` to `end` (s), still before and after.
    Linear {
        /// Velocity while moving.
        velocity: DVec3,
        /// Start time, s.
        start: f64,
        /// End time, s.
        end: f64,
    },
    /// Piecewise-linear offsets `(time, offset)`, times increasing; held at the first offset
    /// before the first key and at the last after the last.
    Keyframes(Vec<(f64, DVec3)>),
}

impl Motion {
    /// Offset from the initial position at time `t`.
    #[must_use]
    pub fn offset(&self, t: f64) -> DVec3 {
        match self {
            Motion::Fixed => DVec3::ZERO,
            Motion::Linear {
                velocity,
                start,
                end,
            } => *velocity * (t.clamp(*start, *end) - start),
            Motion::Keyframes(k) => {
                let (Some(first), Some(last)) = (k.first(), k.last()) else {
                    return DVec3::ZERO;
                };
                if t <= first.0 {
                    return first.1;
                }
                if t >= last.0 {
                    return last.1;
                }
                for w in k.windows(2) {
                    let (a, b) = (w[0], w[1]);
                    if t <= b.0 {
                        let s = if b.0 > a.0 {
                            (t - a.0) / (b.0 - a.0)
                        } else {
                            1.0
                        };
                        return a.1.lerp(b.1, s);
                    }
                }
                last.1
            }
        }
    }

    pub(crate) fn validate(&self, field: &str) -> Result<(), ClothError> {
        match self {
            Motion::Fixed => Ok(()),
            Motion::Linear {
                velocity,
                start,
                end,
            } => {
                if !velocity.is_finite() || !start.is_finite() || !end.is_finite() || end < start {
                    return Err(bad(
                        field,
                        "linear motion needs finite velocity and start <= end",
                    ));
                }
                Ok(())
            }
            Motion::Keyframes(k) => {
                if k.is_empty() {
                    return Err(bad(field, "keyframes must not be empty"));
                }
                for (i, (t, p)) in k.iter().enumerate() {
                    if !t.is_finite() || !p.is_finite() {
                        return Err(bad(field, format!("keyframe {i} is not finite")));
                    }
                    if i > 0 && *t < k[i - 1].0 {
                        return Err(bad(field, format!("keyframe {i} goes back in time")));
                    }
                }
                Ok(())
            }
        }
    }
}

/// A set of vertices driven along a prescribed path (handle), or held (pins).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Attachment {
    /// The driven vertices.
    pub vertices: Vec<u32>,
    /// Their motion.
    pub motion: Motion,
}

/// What a step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ClothStepStats {
    /// CG iterations (0 for Cholesky).
    pub iterations: usize,
    /// Final relative residual of CG (0 for Cholesky).
    pub relative_residual: f64,
    /// Rest scale used in the step (size factor × fit-in).
    pub rest_scale: f64,
    /// Seconds in the force kernels and the assembly of the implicit system (its matrix and
    /// right-hand side), with the prescribed rows and the contact constraints set up: all
    /// from the first force kernel to the start of the solve (the rest-shape update before
    /// it is not counted).
    pub assembly_seconds: f64,
    /// Seconds in the linear solve (with the Cholesky factorisation, when that is the
    /// solver).
    pub solve_seconds: f64,
}
