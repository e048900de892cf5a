//! The quasi-static contact reaction (beyond the paper; [`crate::exchange`] module docs,
//! step 4): the compressive normal part of each contacting cloth vertex's internal + gravity
//! force, handed to the skin as an external force with the garment's normal stiffness as an
//! implicit block, after the impulse exchange of the same step.

use crate::dph::Dph;
use crate::exchange::{ExchangeStats, SkinSurface};
use glam::{DMat3, DVec3};

/// The cloth's state [`contact_reactions`] reads, per cloth vertex.
#[derive(Clone, Copy, Debug)]
pub struct ClothForces<'a> {
    /// Internal + gravity force at the corrected positions, N.
    pub force: &'a [DVec3],
    /// The cloth's own vertex normals.
    pub normals: &'a [DVec3],
    /// Normal stiffness of the garment at the vertex, N/m.
    pub normal_stiffness: &'a [f64],
    /// Inverse masses (0 for pinned or handle vertices).
    pub inv_mass: &'a [f64],
}

/// The quasi-static contact reaction ([`crate::exchange`] module docs, step 4): for every cloth vertex in contact,
/// the out-of-plane part `r = −f·n_c` of `force` (its internal + gravity force at the corrected
/// positions), with `n_c` the cloth's own vertex normal — measuring it against the skin's
/// normal instead leaks the cloth's large in-plane tension into the load wherever the soft skin
/// dimples, a runaway — is applied along the skin's smooth normal `n̄` (vertex normals
/// interpolated with the contact's barycentrics), summed per skin triangle, signed, so a vertex
/// pulled off the skin offsets its neighbours' push. Each triangle's net compressive load goes to its vertices
/// as external forces (split by the contacts' barycentric weights, clipped at zero).
pub fn contact_reactions(
    stats: &mut ExchangeStats,
    cloth: ClothForces<'_>,
    dph: &Dph,
    skin: &mut SkinSurface,
    cloth_load: &mut [f64],
) {
    let ClothForces {
        force,
        normals: cloth_normals,
        normal_stiffness: cloth_stiffness,
        inv_mass,
    } = cloth;
    cloth_load.fill(0.0);
    let tris = dph.triangles();
    if stats.vertex_contacts.is_empty() {
        return;
    }
    skin.stiffness.clear();
    skin.stiffness.resize(skin.v.len(), DMat3::ZERO);
    // per contact: its triangle and the reaction's barycentric split (summed per triangle
    // below, in contact order)
    let mut split: Vec<(u32, [DVec3; 3])> = Vec::with_capacity(stats.vertex_contacts.len());
    for (i, hit) in &stats.vertex_contacts {
        let i = *i as usize;
        if inv_mass[i] <= 0.0 {
            continue;
        }
        let t = hit.triangle as usize;
        let tri = tris[t];
        let n = (0..3)
            .map(|k| hit.barycentric[k] * dph.vertex_normal(tri[k]))
            .sum::<DVec3>()
            .normalize_or(hit.normal);
        // the out-of-plane part of the cloth force, measured against the cloth's own normal
        // (oriented like the skin's): in-plane tension never leaks into the load, even where
        // the skin surface tilts under it
        let nc = cloth_normals[i];
        let nc = if nc.dot(n) < 0.0 { -nc } else { nc };
        let r = -force[i].dot(if nc == DVec3::ZERO { n } else { nc });
        stats.triangle_force[t] += r;
        cloth_load[i] = r.max(0.0);
        let nn = DMat3::from_cols(n * n.x, n * n.y, n * n.z);
        for k in 0..3 {
            skin.stiffness[tri[k] as usize] -= (hit.barycentric[k] * cloth_stiffness[i]) * nn;
        }
        split.push((
            t as u32,
            std::array::from_fn(|k| hit.barycentric[k] * r * n),
        ));
    }
    // stable: a triangle's contacts keep their order, so its sums are the ones a dense
    // per-triangle accumulation in contact order gives
    split.sort_by_key(|&(t, _)| t);
    for f in &mut stats.triangle_force {
        if *f <= 0.0 {
            *f = 0.0;
        }
    }
    for run in split.chunk_by(|a, b| a.0 == b.0) {
        let t = run[0].0 as usize;
        if stats.triangle_force[t] <= 0.0 {
            continue;
        }
        let mut sum = [DVec3::ZERO; 3];
        for (_, part) in run {
            for k in 0..3 {
                sum[k] += part[k];
            }
        }
        for k in 0..3 {
            skin.force[tris[t][k] as usize] -= sum[k];
        }
    }
}
