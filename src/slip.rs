//! Garment slip: how far a garment moved over the body between the end of its fit-in and the
//! end of the run, measured on the body, not in space, so that a garment carried by a moving
//! figure does not count as slipping.
//!
//! Each garment vertex within reach of the skin is mapped to the closest point of the skin
//! surface at that moment (its triangle and barycentric weights), and that point is carried to
//! the body's rest (bind) pose: `p = Σ w_k · x_rest[k]`. A vertex's slip is the distance
//! between its rest-pose points at the two moments; the report gives their mean and largest,
//! and the length of their mean vector (the garment's net displacement over the body, e.g. a
//! bracelet sliding towards the wrist). Vertices away from the skin at either moment (a hem, a
//! flap) are left out.

use anyhow::Result;
use coupling::{Dph, PrismBand};
use glam::DVec3;
use serde::Serialize;

/// How far from the skin a garment vertex may be to count, m (either side).
const REACH: f64 = 0.02;

/// The garment's slip over the body (module docs).
#[derive(Clone, Debug, Serialize, Default, PartialEq)]
pub struct Slip {
    /// When the first mapping was taken (the end of the fit-in), s.
    pub from_t_s: f64,
    /// Garment vertices near the skin at both moments.
    pub vertices: usize,
    /// Mean slip of those vertices, m.
    pub mean_m: f64,
    /// Largest slip of a vertex, m.
    pub max_m: f64,
    /// Length of the mean slip vector (net displacement over the body), m.
    pub net_m: f64,
    /// The mean slip vector in the body's rest pose, m.
    pub net_vector_m: [f64; 3],
}

/// Each garment vertex's closest skin point carried to the rest pose (`None` for a vertex
/// farther than 2 cm from the skin).
pub fn body_points(
    cloth_x: &[DVec3],
    skin_now: &[DVec3],
    skin_rest: &[DVec3],
    skin_tris: &[[u32; 3]],
) -> Result<Vec<Option<DVec3>>> {
    let dph = Dph::build(skin_now, skin_tris, PrismBand::new(REACH, REACH)?)?;
    let mut hits = Vec::new();
    dph.query_batch(cloth_x, &mut hits);
    Ok(hits
        .iter()
        .map(|h| {
            h.map(|h| {
                let t = skin_tris[h.triangle as usize];
                (0..3)
                    .map(|k| h.barycentric[k] * skin_rest[t[k] as usize])
                    .sum()
            })
        })
        .collect())
}

/// The slip between two mappings of the same garment ([`body_points`]); `None` if no vertex
/// was near the skin both times.
#[must_use]
pub fn slip(from_t_s: f64, start: &[Option<DVec3>], end: &[Option<DVec3>]) -> Option<Slip> {
    let moved: Vec<DVec3> = start
        .iter()
        .zip(end)
        .filter_map(|(a, b)| Some((*b)? - (*a)?))
        .collect();
    if moved.is_empty() {
        return None;
    }
    let n = moved.len() as f64;
    let net = moved.iter().copied().sum::<DVec3>() / n;
    Some(Slip {
        from_t_s,
        vertices: moved.len(),
        mean_m: moved.iter().map(|d| d.length()).sum::<f64>() / n,
        max_m: moved.iter().map(|d| d.length()).fold(0.0, f64::max),
        net_m: net.length(),
        net_vector_m: net.to_array(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat skin of two triangles, unit square in y = 0.
    fn square(scale: f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        (
            vec![
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(scale, 0.0, 0.0),
                DVec3::new(scale, 0.0, scale),
                DVec3::new(0.0, 0.0, scale),
            ],
            vec![[0, 2, 1], [0, 3, 2]],
        )
    }

    /// A garment carried with the body (the skin moved and stretched, the garment with it)
    /// does not slip; one that moved over the skin slips by what it moved, in rest-pose
    /// units; a vertex off the skin is left out.
    #[test]
    fn slip_is_measured_over_the_body_not_in_space() {
        let (rest, tris) = square(0.1);
        let cloth = [DVec3::new(0.02, 0.001, 0.03), DVec3::new(0.05, 0.5, 0.05)];
        let start = body_points(&cloth, &rest, &rest, &tris).expect("start");
        assert!(start[1].is_none(), "a vertex 0.5 m off the skin counts");
        // the body moves 1 m up and stretches ×2 in x; the garment is carried with it
        let now: Vec<DVec3> = rest
            .iter()
            .map(|p| DVec3::new(2.0 * p.x, p.y + 1.0, p.z))
            .collect();
        let carried = [DVec3::new(0.04, 1.001, 0.03), cloth[1]];
        let end = body_points(&carried, &now, &rest, &tris).expect("end");
        let s = slip(0.5, &start, &end).expect("slip");
        assert_eq!(s.vertices, 1);
        assert!(s.max_m < 1e-12, "carried garment slipped {s:?}");
        // now it also slid 2 cm along z over the (unstretched in z) skin
        let slid = [DVec3::new(0.04, 1.001, 0.05), cloth[1]];
        let end = body_points(&slid, &now, &rest, &tris).expect("end");
        let s = slip(0.5, &start, &end).expect("slip");
        assert!((s.net_m - 0.02).abs() < 1e-12 && (s.net_vector_m[2] - 0.02).abs() < 1e-12);
        assert!((s.mean_m - 0.02).abs() < 1e-12);
        assert!(slip(0.0, &[None], &[Some(DVec3::ZERO)]).is_none());
    }
}
