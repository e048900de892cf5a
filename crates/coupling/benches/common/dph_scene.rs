//! The DPH bench scene, shared by `benches/dph.rs` and `examples/dph_time.rs`: the
//! "bracelet arm" capsule skin and seeded query points inside its band.

use coupling::dph::{Dph, PrismBand, SurfaceHit, closest_point_on_triangle};
use glam::DVec3;
use snug_numerics::par::prelude::*;

pub const RADIUS: f64 = 0.04;
pub const LENGTH: f64 = 0.30;
pub const AROUND: usize = 32;
pub const ALONG: usize = 30;
pub const CAP_BANDS: usize = 5;
pub const POINTS: usize = 20_000;

/// Capsule along z: cylinder `0 ≤ z ≤ LENGTH` with hemispherical caps, outward CCW.
pub fn capsule() -> (Vec<DVec3>, Vec<[u32; 3]>) {
    // Ring profile (z, ρ) from the bottom cap to the top cap, poles excluded.
    let mut rings = Vec::new();
    for i in 1..CAP_BANDS {
        let phi = std::f64::consts::FRAC_PI_2 * (1.0 - i as f64 / CAP_BANDS as f64);
        rings.push((-RADIUS * phi.sin(), RADIUS * phi.cos()));
    }
    for j in 0..=ALONG {
        rings.push((LENGTH * j as f64 / ALONG as f64, RADIUS));
    }
    for i in (1..CAP_BANDS).rev() {
        let phi = std::f64::consts::FRAC_PI_2 * (1.0 - i as f64 / CAP_BANDS as f64);
        rings.push((LENGTH + RADIUS * phi.sin(), RADIUS * phi.cos()));
    }
    let mut p = Vec::new();
    for &(z, rho) in &rings {
        for i in 0..AROUND {
            let th = std::f64::consts::TAU * i as f64 / AROUND as f64;
            p.push(DVec3::new(rho * th.cos(), rho * th.sin(), z));
        }
    }
    let bottom = p.len() as u32;
    p.push(DVec3::new(0.0, 0.0, -RADIUS));
    let top = p.len() as u32;
    p.push(DVec3::new(0.0, 0.0, LENGTH + RADIUS));
    let id = |r: usize, i: usize| (r * AROUND + i % AROUND) as u32;
    let mut t = Vec::new();
    for r in 0..rings.len() - 1 {
        for i in 0..AROUND {
            let (a, b, c, d) = (id(r, i), id(r, i + 1), id(r + 1, i + 1), id(r + 1, i));
            t.push([a, b, c]);
            t.push([a, c, d]);
        }
    }
    let last = rings.len() - 1;
    for i in 0..AROUND {
        t.push([bottom, id(0, i + 1), id(0, i)]);
        t.push([top, id(last, i), id(last, i + 1)]);
    }
    (p, t)
}

/// Two frames to refit to in turn: the capsule and a copy with every vertex moved radially
/// by up to ±0.1 mm (the refit skips work for vertices that did not move, so refitting to the
/// same positions over and over would measure nothing).
pub fn refit_frames(positions: &[DVec3]) -> [Vec<DVec3>; 2] {
    let moved = positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let radial = DVec3::new(p.x, p.y, 0.0).normalize_or_zero();
            *p + radial * (1e-4 * ((i % 7) as f64 - 3.0) / 3.0)
        })
        .collect();
    [positions.to_vec(), moved]
}

/// splitmix64 in [0, 1).
fn next_unit(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

pub fn band_points(p: &[DVec3], t: &[[u32; 3]], band: PrismBand, n: usize) -> Vec<DVec3> {
    let mut s = 42u64;
    (0..n)
        .map(|_| {
            let tri = t[((next_unit(&mut s) * t.len() as f64) as usize).min(t.len() - 1)];
            let [a, b, c] = tri.map(|v| p[v as usize]);
            let (mut u, mut v) = (next_unit(&mut s), next_unit(&mut s));
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            let n = (b - a).cross(c - a).normalize();
            let h = -band.d_in + (band.d_in + band.d_out) * next_unit(&mut s);
            a + u * (b - a) + v * (c - a) + h * n
        })
        .collect()
}

/// The points that have an answer, each with its answer triangle, ordered by triangle (the
/// input of the floor measurements: the work a query still does once it knows its prism).
pub fn known_answers(dph: &Dph, points: &[DVec3]) -> Vec<(DVec3, u32)> {
    let mut out = Vec::with_capacity(points.len());
    dph.query_batch(points, &mut out);
    let mut known: Vec<(DVec3, u32)> = points
        .iter()
        .zip(&out)
        .filter_map(|(&p, h)| h.map(|h| (p, h.triangle)))
        .collect();
    known.sort_by_key(|&(_, t)| t);
    known
}

/// Floor 1: `Dph::closest_from` the known triangle of every point, on the rayon pool in
/// chunks like `query_batch`.
pub fn floor_closest_from(dph: &Dph, known: &[(DVec3, u32)], out: &mut [Option<SurfaceHit>]) {
    out.par_iter_mut()
        .zip(known.par_iter())
        .with_min_len(512)
        .for_each(|(o, &(p, t))| *o = dph.closest_from(p, t));
}

/// Floor 2: the exact closest point on the known triangle alone (`corners` by triangle).
pub fn floor_closest_point(corners: &[[DVec3; 3]], known: &[(DVec3, u32)], out: &mut [DVec3]) {
    out.par_iter_mut()
        .zip(known.par_iter())
        .with_min_len(512)
        .for_each(|(o, &(p, t))| {
            let [a, b, c] = corners[t as usize];
            *o = closest_point_on_triangle(p, a, b, c).point;
        });
}
