//! The blow-up checks a run makes after every step: a state that is not finite or is far
//! outside anything a garment on a body does stops the run with an error saying what blew up,
//! where and when (the run then writes its failed report and keeps the frames so far).
//!
//! The bounds are an order of magnitude beyond the shipped scenes (garment strains below
//! 60 %, speeds below 6 m/s, penetrations below the cloth thickness, tissue volume within
//! 1 %), so they trip only on a broken state: a starved solver, a time step far too large, a
//! stiffness far too high. `docs/limits.md` lists them.

use anyhow::{Result, bail};
use coupling::{Extreme, StateExtremes};

/// The largest garment strain (warp or weft, 3 = 300 % elongation) a run accepts.
pub const MAX_STRAIN: f64 = 3.0;
/// The largest speed of a cloth or tissue vertex a run accepts, m/s.
pub const MAX_SPEED_M_S: f64 = 50.0;
/// The deepest cloth vertex below the skin a run accepts, in cloth thicknesses.
pub const MAX_PENETRATION_THICKNESSES: f64 = 10.0;
/// The largest change of the tissue's whole volume a run accepts, relative to its rest volume.
pub const MAX_VOLUME_CHANGE: f64 = 0.2;

/// When and on what a check runs.
#[derive(Clone, Copy, Debug)]
pub struct StepAt {
    /// The step number (1 = the first step).
    pub step: usize,
    /// The time at its end, s.
    pub t: f64,
}

const ADVICE: &str = "lower dt or the stiffnesses, or give the solver more iterations";

fn place(what: &str, e: &Extreme) -> String {
    let [x, y, z] = e.at.to_array();
    format!("{what} {} at ({x:.4}, {y:.4}, {z:.4}) m", e.index)
}

/// Checks one engine's extremes after a step; `engine` names it (`garment`, `tissue`) and
/// `thickness` is the cloth thickness, m (for the penetration bound; unused for the tissue).
///
/// # Errors
/// A non-finite vertex, a speed above [`MAX_SPEED_M_S`], a strain above [`MAX_STRAIN`] or a
/// penetration deeper than [`MAX_PENETRATION_THICKNESSES`] × `thickness`.
pub fn check_extremes(engine: &str, e: &StateExtremes, thickness: f64, at: StepAt) -> Result<()> {
    let StepAt { step, t } = at;
    let when = format!("at step {step} (t = {t:.3} s)");
    if let Some((i, p)) = e.non_finite {
        bail!(
            "the {engine} blew up {when}: {engine} vertex {i} has a non-finite position or \
             velocity (position {p:?}); {ADVICE}"
        );
    }
    if e.speed.value > MAX_SPEED_M_S {
        bail!(
            "the {engine} blew up {when}: {} moves at {:.3e} m/s, above the bound of \
             {MAX_SPEED_M_S} m/s; {ADVICE}",
            place(&format!("{engine} vertex"), &e.speed),
            e.speed.value
        );
    }
    if e.strain.value > MAX_STRAIN {
        bail!(
            "the {engine} blew up {when}: its strain is {:.3e} % at {}, above the bound of \
             {:.0} %; {ADVICE}",
            100.0 * e.strain.value,
            place("triangle", &e.strain),
            100.0 * MAX_STRAIN
        );
    }
    let deepest = MAX_PENETRATION_THICKNESSES * thickness;
    if thickness > 0.0 && e.penetration.value > deepest {
        bail!(
            "the {engine} blew up {when}: {} is {:.1} mm below the skin, deeper than the \
             bound of {MAX_PENETRATION_THICKNESSES} cloth thicknesses ({:.1} mm); {ADVICE}",
            place(&format!("{engine} vertex"), &e.penetration),
            1e3 * e.penetration.value,
            1e3 * deepest
        );
    }
    Ok(())
}

/// Checks the tissue's whole volume `volume` against its rest volume `v0`, m³.
///
/// # Errors
/// A non-finite volume, or one changed by more than [`MAX_VOLUME_CHANGE`].
pub fn check_volume(volume: f64, v0: f64, at: StepAt) -> Result<()> {
    let change = (volume - v0) / v0;
    if change.is_nan() || change.abs() > MAX_VOLUME_CHANGE {
        bail!(
            "the tissue blew up at step {} (t = {:.3} s): its volume changed by {:+.3e} % \
             ({volume:.4e} m³ against {v0:.4e} m³ at rest), beyond the bound of ±{:.0} %; \
             {ADVICE}",
            at.step,
            at.t,
            100.0 * change,
            100.0 * MAX_VOLUME_CHANGE
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    const AT: StepAt = StepAt { step: 7, t: 0.07 };

    #[test]
    fn each_bound_trips_with_what_where_and_when() {
        let ok = StateExtremes {
            speed: Extreme {
                value: 5.0,
                index: 0,
                at: DVec3::ZERO,
            },
            strain: Extreme {
                value: 0.6,
                index: 0,
                at: DVec3::ZERO,
            },
            penetration: Extreme {
                value: 0.001,
                index: 0,
                at: DVec3::ZERO,
            },
            non_finite: None,
        };
        assert!(check_extremes("garment", &ok, 0.001, AT).is_ok());
        let far = Extreme {
            value: 1e9,
            index: 42,
            at: DVec3::new(0.5, 1.0, -0.25),
        };
        for (e, says) in [
            (
                StateExtremes {
                    non_finite: Some((3, DVec3::NAN)),
                    ..ok
                },
                "vertex 3 has a non-finite",
            ),
            (
                StateExtremes { speed: far, ..ok },
                "garment vertex 42 at (0.5000, 1.0000, -0.2500) m moves",
            ),
            (
                StateExtremes { strain: far, ..ok },
                "strain is 1.000e11 % at triangle 42",
            ),
            (
                StateExtremes {
                    penetration: Extreme {
                        value: 0.011,
                        ..far
                    },
                    ..ok
                },
                "11.0 mm below",
            ),
        ] {
            let m = check_extremes("garment", &e, 0.001, AT)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(
                m.contains(says) && m.contains("at step 7 (t = 0.070 s)"),
                "{m}"
            );
        }
        assert!(check_volume(1.1, 1.0, AT).is_ok());
        let m = check_volume(0.7, 1.0, AT)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(m.contains("-3.000e1 %") && m.contains("step 7"), "{m}");
        assert!(check_volume(f64::NAN, 1.0, AT).is_err());
    }
}
