//! Fabrics in physical units, with named presets (sources in `docs/fabrics.md`).

use crate::error::{ClothError, positive};

/// A fabric's mechanical constants, all in SI units.
///
/// Stiffnesses are *membrane* quantities (per unit width), the way fabric testers report them:
/// a strip of width `w` stretched by strain `ε` carries the force `k·w·ε`. Warp is the pattern's
/// v axis (the grain line, vertical on the pattern sheet), weft its u axis.
///
/// Deserialises from e.g. RON
/// `(name: "my-twill", stretch_warp: 8000, stretch_weft: 5000, shear: 60, bending: 2e-5,
/// density: 0.25, thickness: 5e-4)`; unknown fields are rejected. Call [`Fabric::validate`]
/// on values read from a file (the builder does).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Fabric {
    /// Free-form name (used in messages).
    pub name: String,
    /// Warp (pattern v) stretch stiffness, N/m.
    pub stretch_warp: f64,
    /// Weft (pattern u) stretch stiffness, N/m.
    pub stretch_weft: f64,
    /// In-plane shear stiffness, N/m (per radian of shear angle).
    pub shear: f64,
    /// Bending rigidity, N·m (moment per unit width per unit curvature); isotropic.
    pub bending: f64,
    /// Areal density, kg/m².
    pub density: f64,
    /// Thickness, m (used by collision handling as the cloth's half-gap).
    pub thickness: f64,
}

/// Names accepted by [`Fabric::preset`].
pub const PRESETS: [&str; 4] = ["cotton", "denim", "jersey", "power-net"];

impl Fabric {
    /// A named preset: `"cotton"` (plain-woven shirting), `"denim"` (3/1 twill),
    /// `"jersey"` (single-jersey cotton knit) or `"power-net"` (nylon/elastane warp-knit net used
    /// in bras and shapewear). Names are case-insensitive; `_` and `-` are interchangeable.
    pub fn preset(name: &str) -> Result<Self, ClothError> {
        let key = name.trim().to_ascii_lowercase().replace('_', "-");
        let f = |stretch_warp, stretch_weft, shear, bending, density, thickness| Fabric {
            name: key.clone(),
            stretch_warp,
            stretch_weft,
            shear,
            bending,
            density,
            thickness,
        };
        // Values and derivations: docs/fabrics.md.
        match key.as_str() {
            "cotton" => Ok(f(9_800.0, 7_000.0, 40.0, 8.0e-6, 0.12, 3.0e-4)),
            "denim" => Ok(f(8_900.0, 8_900.0, 124.0, 1.7e-5, 0.40, 1.0e-3)),
            "jersey" => Ok(f(1_600.0, 700.0, 20.0, 3.0e-6, 0.16, 6.0e-4)),
            "power-net" | "powernet" => Ok(f(450.0, 250.0, 10.0, 2.0e-6, 0.17, 5.0e-4)),
            _ => Err(ClothError::UnknownFabric {
                name: name.to_string(),
                known: PRESETS.join(", "),
            }),
        }
    }

    /// Checks every constant is positive and finite; the error names the field.
    pub fn validate(&self) -> Result<(), ClothError> {
        positive("fabric.stretch_warp", self.stretch_warp)?;
        positive("fabric.stretch_weft", self.stretch_weft)?;
        positive("fabric.shear", self.shear)?;
        positive("fabric.bending", self.bending)?;
        positive("fabric.density", self.density)?;
        positive("fabric.thickness", self.thickness)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_valid_and_unknown_lists_names() {
        for n in PRESETS {
            Fabric::preset(n)
                .expect("preset")
                .validate()
                .expect("valid");
        }
        assert!(Fabric::preset("Power_Net").is_ok());
        let e = Fabric::preset("silk").expect_err("unknown").to_string();
        for n in PRESETS {
            assert!(e.contains(n), "{e}");
        }
    }

    #[test]
    fn validation_names_field() {
        let mut f = Fabric::preset("cotton").expect("preset");
        f.density = -1.0;
        assert!(
            f.validate()
                .expect_err("bad")
                .to_string()
                .contains("fabric.density")
        );
        f.density = 0.1;
        f.bending = f64::NAN;
        assert!(
            f.validate()
                .expect_err("bad")
                .to_string()
                .contains("fabric.bending")
        );
    }
}
