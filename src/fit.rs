//! Measuring the body where a garment sits: plane sections of the skin (girth, centre,
//! widest radius), and how a fitted band or tube was sized from them.

use anyhow::{Context, Result, bail};
use glam::DVec3;
use serde::Serialize;

/// How a fitted band or tube ([`GarmentShape::FittedBand`], `FittedTube`) was sized from the
/// body.
///
/// [`GarmentShape::FittedBand`]: crate::scene::GarmentShape::FittedBand
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct BandFit {
    /// The skin's girth in the placement plane, m.
    pub body_girth_m: f64,
    /// The band's rest circumference, m.
    pub rest_circumference_m: f64,
    /// Radius the band was generated at, m.
    pub generated_radius_m: f64,
    /// Centre it was generated around (the section's centroid), m.
    pub centre: [f64; 3],
    /// Fit-in start scale applied when the scene gave none.
    pub fit_in_initial_scale: f64,
}

/// The skin where a band sits, measured by plane sections.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Girth {
    /// Length of the section curve around the placement line in the centre plane, m.
    pub girth: f64,
    /// Centroid of that curve (the limb's centre there), m.
    pub centre: DVec3,
    /// Largest distance of the skin from the line through `centre` across the band's width, m.
    pub max_radius: f64,
}

/// Measures the skin where a band sits: the section curve around the placement line in the
/// plane through `placement.centre` perpendicular to its axis (the innermost one that winds
/// around the line), its centroid, and the widest point across the band's width.
pub fn measure_girth(
    skin: &[DVec3],
    triangles: &[[u32; 3]],
    placement: cloth_sim::Placement,
    width: f64,
) -> Result<Girth> {
    let (axis, _, _) = placement.frame().context("in `garment.placement`")?;
    let around = |origin: DVec3| {
        crate::section::plane_section(skin, triangles, origin, axis)
            .into_iter()
            .filter(|c| c.winding_about(origin, axis) != 0)
            .min_by(|a, b| {
                a.radii_about(origin, axis)
                    .0
                    .total_cmp(&b.radii_about(origin, axis).0)
            })
    };
    let Some(curve) = around(placement.centre) else {
        bail!(
            "`garment.placement`: the plane through centre {:?} perpendicular to axis {:?} cuts \
             no closed curve of the skin around the centre; put the centre inside the limb or \
             torso the band goes around, with the axis along it",
            placement.centre,
            placement.axis
        );
    };
    let centre = curve.centroid();
    let mut max_radius = curve.radii_about(centre, axis).1;
    for k in [-2.0, -1.0, 1.0, 2.0] {
        if let Some(c) = around(centre + axis * (0.25 * k * width)) {
            max_radius = max_radius.max(c.radii_about(centre, axis).1);
        }
    }
    Ok(Girth {
        girth: curve.length(),
        centre,
        max_radius,
    })
}
