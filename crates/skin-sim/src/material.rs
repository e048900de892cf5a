//! Tissue material parameters (plain data, serde, documented defaults).

use crate::error::SkinError;

/// Per-tet-layer elastic parameters. Layer 0 lies between the skeleton and the muscle/subcutis
/// surface, layer 1 between that surface and the skin.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct LayerMaterial {
    /// Young's modulus of the edge springs in kPa (default `10`; [`TissueMaterial`]'s default
    /// layers set muscle `20` and fat/dermis `5`).
    /// Spring constant per edge: `k_e = E · Σ_{tets ∋ e} V_t / (2 l_e²)` (docs/model.md).
    pub youngs_modulus_kpa: f64,
    /// Bulk-like modulus of the per-tet volume force in kPa (default `50`):
    /// `k_t = K · V₀` so that `E_t = ½ K V₀ ((V − V₀)/V₀)²`.
    pub volume_modulus_kpa: f64,
    /// Density in kg/m³ (default `1050`, soft tissue).
    pub density: f64,
}

impl Default for LayerMaterial {
    fn default() -> Self {
        Self {
            youngs_modulus_kpa: 10.0,
            volume_modulus_kpa: 50.0,
            density: 1050.0,
        }
    }
}

/// Compressibility range of the geometric constraint: each tet's volume stays in
/// `[(1 − c)·V₀, (1 + e)·V₀]`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct VolumeRange {
    /// Allowed compression `c` in `[0, 1)` (default `0.03`).
    pub compression: f64,
    /// Allowed expansion `e` in `[0, ∞)` (default `0.03`).
    pub expansion: f64,
}

impl Default for VolumeRange {
    fn default() -> Self {
        Self {
            compression: 0.03,
            expansion: 0.03,
        }
    }
}

/// How the geometric volume constraint moves the tets back into their range (docs/model.md,
/// "Geometric volume constraint").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum VolumeProjection {
    /// All the active tets at once: Gauss–Newton on their constraints with a conjugate-gradient
    /// solve of `(J W Jᵀ + εD) λ = −C`, until no tet is more than 0.1 % of `V₀` outside its
    /// range ([`crate::joint_projection`]); where those iterations stall, the Gauss–Seidel
    /// sweeps run after them. It holds the range under a squeeze where the sweeps lock, but a
    /// body at rest with tets on their bounds does not come to rest under it (docs/model.md).
    Joint,
    /// The paper's per-tet projection, Gauss–Seidel over the tets, up to
    /// [`TissueMaterial::constraint_sweeps`] sweeps with the stall rule
    /// ([`crate::constraint`], [`crate::partition`]). It locks under strong load: where every
    /// tet around a vertex is outside its range the sweeps stall with tets left outside. The
    /// default.
    #[default]
    GaussSeidel,
}

/// Which elastic force resists shape change in the tets (docs/model.md, "Finite-element
/// option").
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Elasticity {
    /// The paper's edge springs, `k_e = E·Σ_{tets ∋ e} V_t/(2 l_e²)`, with the per-tet volume
    /// force `k_t = K·V₀` (eqs. 2–4). On a slab their shear modulus is a fifth to a third of
    /// `E/(2(1 + ν))` depending on the tets' shape, and the per-tet volume force locks where
    /// the border is held. The default.
    #[default]
    Springs,
    /// A corotated linear element per tet, `W = μ V₀ ‖F − R‖²` (`F` the deformation
    /// gradient, `R` its rotation, `μ = E/(2(1 + ν))`; [`crate::fem`]), in place of the edge
    /// springs, with Rayleigh damping
    /// `∂f/∂v = ζ·∂f/∂x` (`ζ` = [`TissueMaterial::edge_damping`]); with `nodal_volume` the
    /// per-tet volume force is replaced by a force on each vertex's share of the volume
    /// (Bonet & Burton 1998), which does not lock.
    FiniteElement {
        /// Poisson's ratio `ν` in `(0, 0.5)` that turns `E` into the shear modulus
        /// `μ = E/(2(1 + ν))` (default `0.45`).
        #[cfg_attr(feature = "serde", serde(default = "default_poisson_ratio"))]
        poisson_ratio: f64,
        /// Replace the per-tet volume force `½ K V₀ ((V − V₀)/V₀)²` by the nodal one,
        /// `½ K V_v0 ((V_v − V_v0)/V_v0)²` over the vertices, `V_v` a quarter of the volume of
        /// the vertex's tets (default `true`).
        #[cfg_attr(feature = "serde", serde(default = "default_true"))]
        nodal_volume: bool,
    },
}

/// [`Elasticity::FiniteElement`]'s default Poisson's ratio.
pub const DEFAULT_POISSON_RATIO: f64 = 0.45;

#[cfg(feature = "serde")]
fn default_poisson_ratio() -> f64 {
    DEFAULT_POISSON_RATIO
}

#[cfg(feature = "serde")]
fn default_true() -> bool {
    true
}

impl Elasticity {
    /// [`Elasticity::FiniteElement`] with its defaults (`ν` = 0.45, nodal volume).
    pub const FINITE_ELEMENT: Self = Self::FiniteElement {
        poisson_ratio: DEFAULT_POISSON_RATIO,
        nodal_volume: true,
    };

    /// The shear modulus `μ` (same unit as `youngs_modulus`) the finite element gives a layer
    /// of Young's modulus `youngs_modulus`, or `None` with the edge springs.
    #[must_use]
    pub fn shear_modulus(&self, youngs_modulus: f64) -> Option<f64> {
        match *self {
            Self::Springs => None,
            Self::FiniteElement { poisson_ratio, .. } => {
                Some(youngs_modulus / (2.0 * (1.0 + poisson_ratio)))
            }
        }
    }

    /// Whether the nodal volume force replaces the per-tet one.
    #[must_use]
    pub fn nodal_volume(&self) -> bool {
        matches!(
            self,
            Self::FiniteElement {
                nodal_volume: true,
                ..
            }
        )
    }
}

/// All material and solver parameters of a tissue body.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct TissueMaterial {
    /// Inner tet layer (skeleton → muscle/subcutis boundary). Default: E = 20 kPa.
    pub inner: LayerMaterial,
    /// Outer tet layer (→ skin). Default: E = 5 kPa.
    pub outer: LayerMaterial,
    /// The elastic model of the tets (default [`Elasticity::Springs`], the paper's).
    pub elasticity: Elasticity,
    /// Edge-spring constraint damping as a fraction of stiffness, `k_d = ζ·k_s` in s
    /// (default `0.01`); with [`Elasticity::FiniteElement`] the element's Rayleigh damping
    /// `ζ`.
    pub edge_damping: f64,
    /// Tet-volume constraint damping `k_d = ζ·k_s` in s (default `0.01`).
    pub volume_damping: f64,
    /// Stiffness of the whole-object volume force (eq. 5) in kPa, `k_g = K_g·V₀`
    /// (default `20`; `0` disables it).
    pub global_volume_modulus_kpa: f64,
    /// Radius in metres of the region around the deformation in which the whole-object
    /// volume force acts (Hong et al. 2006 weights; default `0.06`).
    pub bulge_radius: f64,
    /// Displacement in metres above which a surface vertex counts as deformed and seeds the
    /// bulge region (default `0.0005`).
    pub bulge_threshold: f64,
    /// Mass-proportional global damping in 1/s (default `2.0`).
    pub global_damping: f64,
    /// Gravity on (default `true`; `g` = 9.81 m/s² along −Y).
    pub gravity: bool,
    /// With gravity on, hold each free vertex up with the internal force it has in the
    /// measured shape, `−m·g` turned with the pose (default `true`: the rest shape is the
    /// shape of a body standing in gravity, so a still figure keeps it; see
    /// [`crate::body`]'s pose docs).
    pub gravity_support: bool,
    /// Geometric volume constraint range (paper §4).
    pub volume_range: VolumeRange,
    /// Turn the geometric constraint off (default `false`).
    pub disable_volume_constraint: bool,
    /// How the geometric constraint projects (default [`VolumeProjection::Joint`]).
    pub volume_projection: VolumeProjection,
    /// Most Gauss–Seidel sweeps of the geometric constraint per step with
    /// [`VolumeProjection::GaussSeidel`] (default `16`); the sweeps stop earlier when no tet is
    /// outside its range or when they stall ([`crate::constraint::STALL_RATIO`]).
    pub constraint_sweeps: usize,
}

impl Default for TissueMaterial {
    fn default() -> Self {
        Self {
            inner: LayerMaterial {
                youngs_modulus_kpa: 20.0,
                ..LayerMaterial::default()
            },
            outer: LayerMaterial {
                youngs_modulus_kpa: 5.0,
                ..LayerMaterial::default()
            },
            elasticity: Elasticity::Springs,
            edge_damping: 0.01,
            volume_damping: 0.01,
            global_volume_modulus_kpa: 20.0,
            bulge_radius: 0.06,
            bulge_threshold: 0.0005,
            global_damping: 2.0,
            gravity: true,
            gravity_support: true,
            volume_range: VolumeRange::default(),
            disable_volume_constraint: false,
            volume_projection: VolumeProjection::default(),
            constraint_sweeps: 16,
        }
    }
}

fn check(
    field: &'static str,
    value: f64,
    ok: bool,
    expected: &'static str,
) -> Result<(), SkinError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(SkinError::Parameter {
            field,
            value,
            expected,
        })
    }
}

impl TissueMaterial {
    /// Checks every field's range; the error names the field.
    pub fn validate(&self) -> Result<(), SkinError> {
        for (pre, l) in [("inner", &self.inner), ("outer", &self.outer)] {
            let _ = pre;
            check(
                "youngs_modulus_kpa",
                l.youngs_modulus_kpa,
                l.youngs_modulus_kpa > 0.0 && l.youngs_modulus_kpa < 1e6,
                "a positive modulus in kPa below 1e6 (soft tissue is 1–100 kPa)",
            )?;
            check(
                "volume_modulus_kpa",
                l.volume_modulus_kpa,
                l.volume_modulus_kpa >= 0.0 && l.volume_modulus_kpa < 1e7,
                "a non-negative modulus in kPa below 1e7",
            )?;
            check(
                "density",
                l.density,
                l.density > 0.0 && l.density < 1e5,
                "a positive density in kg/m³ (tissue ≈ 1000–1100)",
            )?;
        }
        if let Elasticity::FiniteElement { poisson_ratio, .. } = self.elasticity {
            check(
                "elasticity.poisson_ratio",
                poisson_ratio,
                poisson_ratio > 0.0 && poisson_ratio < 0.5,
                "Poisson's ratio in (0, 0.5)",
            )?;
        }
        check(
            "edge_damping",
            self.edge_damping,
            self.edge_damping >= 0.0 && self.edge_damping < 10.0,
            "a non-negative fraction in s, below 10",
        )?;
        check(
            "volume_damping",
            self.volume_damping,
            self.volume_damping >= 0.0 && self.volume_damping < 10.0,
            "a non-negative fraction in s, below 10",
        )?;
        check(
            "global_volume_modulus_kpa",
            self.global_volume_modulus_kpa,
            self.global_volume_modulus_kpa >= 0.0,
            "non-negative kPa",
        )?;
        check(
            "bulge_radius",
            self.bulge_radius,
            self.bulge_radius > 0.0,
            "a positive radius in m",
        )?;
        check(
            "bulge_threshold",
            self.bulge_threshold,
            self.bulge_threshold > 0.0,
            "a positive displacement in m",
        )?;
        check(
            "global_damping",
            self.global_damping,
            self.global_damping >= 0.0,
            "non-negative 1/s",
        )?;
        let r = self.volume_range;
        check(
            "volume_range.compression",
            r.compression,
            (0.0..1.0).contains(&r.compression),
            "c in [0, 1): the lower bound (1 − c)·V₀ must stay positive",
        )?;
        check(
            "volume_range.expansion",
            r.expansion,
            r.expansion >= 0.0,
            "e ≥ 0",
        )?;
        if self.constraint_sweeps == 0 && !self.disable_volume_constraint {
            return Err(SkinError::Parameter {
                field: "constraint_sweeps",
                value: 0.0,
                expected: "at least 1 sweep (or set disable_volume_constraint)",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_valid_and_bad_values_named() {
        TissueMaterial::default().validate().expect("defaults");
        let mut m = TissueMaterial::default();
        m.volume_range.compression = 1.0;
        let e = m.validate().expect_err("must fail").to_string();
        assert!(e.contains("volume_range.compression"), "{e}");
        let mut m = TissueMaterial::default();
        m.outer.youngs_modulus_kpa = -3.0;
        assert!(
            m.validate()
                .expect_err("must fail")
                .to_string()
                .contains("youngs_modulus_kpa")
        );
        let mut m = TissueMaterial::default();
        m.inner.density = f64::NAN;
        assert!(m.validate().is_err());
        for nu in [0.0, 0.5, -0.1, f64::NAN] {
            let m = TissueMaterial {
                elasticity: Elasticity::FiniteElement {
                    poisson_ratio: nu,
                    nodal_volume: true,
                },
                ..TissueMaterial::default()
            };
            let e = m.validate().expect_err("must fail").to_string();
            assert!(e.contains("elasticity.poisson_ratio"), "{e}");
        }
        let m = TissueMaterial {
            elasticity: Elasticity::FINITE_ELEMENT,
            ..TissueMaterial::default()
        };
        m.validate().expect("finite-element defaults");
        assert!(m.elasticity.nodal_volume());
        assert!((m.elasticity.shear_modulus(2.9).expect("FE") - 1.0).abs() < 1e-12);
    }
}
