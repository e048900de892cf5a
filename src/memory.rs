//! A scene's peak memory, estimated before its body is built, and the machine's memory.
//!
//! The estimate counts what the tissue mesh will hold once refined and what the coupling and
//! the garment add, from the unrefined surfaces alone (refinement, which multiplies the
//! region's triangles by 4 a level, is not run):
//!
//! `bytes = BASE + PER_TET · tets + PER_TISSUE_VERTEX · vertices (3 layers)
//!        + PER_SKIN_TRIANGLE · skin triangles (with a garment) + PER_CLOTH_VERTEX · cloth vertices`
//!
//! The constants are fitted to the peak resident memory of eight shipped and enlarged scenes
//! (67 MB to 271 MB, runs of a few steps; every one within 6 MB of the formula); over their
//! full length the shipped scenes peak at 0.68 to 1.23 times the estimate. A garment is counted as
//! [`GARMENT_VERTICES`] vertices, as many as the largest shipped garment, because it is sized
//! on the built body. [`check_fits`] refuses a scene whose estimate exceeds the memory
//! available (Linux: `MemAvailable` of `/proc/meminfo`; elsewhere the check is skipped).

use crate::scene::Scene;
use anyhow::{Result, bail};
use glam::DVec3;

/// The runner itself (code, threads, the shipped assets' parsing buffers), bytes.
pub const BASE: f64 = 46e6;
/// Per tet: its rest data, its blocks of the tissue system and its solver's scratch, bytes.
pub const PER_TET: f64 = 650.0;
/// Per tissue-mesh vertex (every layer), bytes.
pub const PER_TISSUE_VERTEX: f64 = 750.0;
/// Per skin triangle of a body under a garment (the DPH and the contact exchange), bytes.
pub const PER_SKIN_TRIANGLE: f64 = 600.0;
/// Per garment vertex (the cloth system, its factorisation, the frames kept for the
/// animation), bytes.
pub const PER_CLOTH_VERTEX: f64 = 12.5e3;
/// The garment vertices the estimate counts for a scene with a garment.
pub const GARMENT_VERTICES: usize = 3000;

/// What the estimate counted, and the bytes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MemoryEstimate {
    /// Levels of refinement (`body.refine`).
    pub refine: u32,
    /// Tets after refinement (6 per active skin triangle).
    pub tets: f64,
    /// Tissue-mesh vertices after refinement, all three layers.
    pub tissue_vertices: f64,
    /// Skin triangles after refinement.
    pub skin_triangles: f64,
    /// Garment vertices counted ([`GARMENT_VERTICES`] or 0).
    pub cloth_vertices: f64,
    /// The estimated peak resident memory, bytes.
    pub bytes: f64,
}

impl MemoryEstimate {
    /// The estimate in MB (10⁶ bytes).
    #[must_use]
    pub fn mb(&self) -> f64 {
        self.bytes / 1e6
    }
}

/// Estimates the peak memory of a run of `scene` from its unrefined body surfaces (read and
/// checked as when building) without building it.
///
/// # Errors
/// The body's surfaces, rig or region cannot be read (as [`crate::body::build_figure`]).
pub fn estimate(scene: &Scene) -> Result<MemoryEstimate> {
    let (targets, _, region) = crate::body::surfaces(scene)?;
    let skin = &targets.skin;
    let active = skin
        .triangles
        .iter()
        .filter(|t| {
            let c = t.iter().map(|&i| skin.positions[i as usize]).sum::<DVec3>() / 3.0;
            region.contains(c, t)
        })
        .count() as f64;
    Ok(count(
        skin.positions.len() as f64,
        skin.triangles.len() as f64,
        active,
        scene.body.refine,
        scene.garment.is_some(),
    ))
}

/// The estimate for a skin of `vertices` and `triangles`, `active` of them in the region,
/// refined `refine` levels: each level splits an active triangle in 4 and adds a midpoint on
/// each of its edges (about 3/2 per triangle).
fn count(vertices: f64, triangles: f64, active: f64, refine: u32, garment: bool) -> MemoryEstimate {
    let (mut v, mut t, mut a) = (vertices, triangles, active);
    for _ in 0..refine {
        v += 1.5 * a;
        t += 3.0 * a;
        a *= 4.0;
    }
    let tets = 6.0 * a;
    let tissue_vertices = 3.0 * v;
    let skin_triangles = if garment { t } else { 0.0 };
    let cloth_vertices = if garment {
        GARMENT_VERTICES as f64
    } else {
        0.0
    };
    MemoryEstimate {
        refine,
        tets,
        tissue_vertices,
        skin_triangles,
        cloth_vertices,
        bytes: BASE
            + PER_TET * tets
            + PER_TISSUE_VERTEX * tissue_vertices
            + PER_SKIN_TRIANGLE * skin_triangles
            + PER_CLOTH_VERTEX * cloth_vertices,
    }
}

/// The memory available to a new allocation, bytes (`MemAvailable` of `/proc/meminfo`), or
/// `None` where it cannot be read (other systems).
#[must_use]
pub fn available_bytes() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    kib_field(&text, "MemAvailable:").map(|k| k * 1024.0)
}

/// The peak resident memory of this process so far, MB (`VmHWM` of `/proc/self/status`), or
/// `None` where it cannot be read.
#[must_use]
pub fn peak_resident_mb() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    kib_field(&text, "VmHWM:").map(|k| k * 1024.0 / 1e6)
}

/// The value of a `NAME:   N kB` line.
fn kib_field(text: &str, name: &str) -> Option<f64> {
    let line = text.lines().find(|l| l.starts_with(name))?;
    line[name.len()..]
        .split_whitespace()
        .next()?
        .parse::<f64>()
        .ok()
}

/// Refuses `e` when it exceeds `available` bytes (`None`: not known, nothing refused).
///
/// # Errors
/// The estimate is larger than the available memory.
pub fn check_fits_in(e: &MemoryEstimate, available: Option<f64>) -> Result<()> {
    let Some(avail) = available else {
        return Ok(());
    };
    if e.bytes > avail {
        bail!(
            "the scene needs an estimated {:.0} MB of memory ({:.3e} tets and {:.3e} \
             tissue vertices after {} levels of `body.refine`), more than the {:.0} MB available; \
             lower `body.refine`, shrink `body.region` or use a coarser body",
            e.mb(),
            e.tets,
            e.tissue_vertices,
            e.refine,
            avail / 1e6
        );
    }
    Ok(())
}

/// [`check_fits_in`] against this machine's [`available_bytes`].
///
/// # Errors
/// The estimate is larger than the available memory.
pub fn check_fits(e: &MemoryEstimate) -> Result<()> {
    check_fits_in(e, available_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refinement_multiplies_the_region_by_four_a_level() {
        let e0 = count(1000.0, 2000.0, 500.0, 0, false);
        assert_eq!((e0.tets, e0.tissue_vertices), (3000.0, 3000.0));
        let e2 = count(1000.0, 2000.0, 500.0, 2, true);
        assert_eq!(e2.tets, 6.0 * 500.0 * 16.0);
        assert_eq!(
            e2.tissue_vertices,
            3.0 * (1000.0 + 1.5 * 500.0 + 1.5 * 2000.0)
        );
        assert_eq!(e2.skin_triangles, 2000.0 + 1500.0 + 6000.0);
        assert!(e2.bytes > e0.bytes + PER_CLOTH_VERTEX * GARMENT_VERTICES as f64);
    }

    #[test]
    fn an_estimate_above_the_available_memory_is_refused() {
        let e = count(1e6, 2e6, 2e6, 3, true);
        assert!(check_fits_in(&e, None).is_ok());
        assert!(check_fits_in(&e, Some(2.0 * e.bytes)).is_ok());
        let m = check_fits_in(&e, Some(1e9))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(m.contains("more than the 1000 MB available"), "{m}");
    }

    #[test]
    fn reads_kib_fields() {
        let t = "MemTotal:       24683744 kB\nMemAvailable:   23647400 kB\n";
        assert_eq!(kib_field(t, "MemAvailable:"), Some(23_647_400.0));
        assert_eq!(kib_field(t, "VmHWM:"), None);
    }
}
