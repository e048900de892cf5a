//! The cloth thread: steps the [`Cloth`] (with the last exchange's contact holds and the
//! pins' targets), then runs the exchange against the DPH the skin thread handed over and
//! the quasi-static contact reactions, and decides which pressing vertices the next cloth
//! solve holds.

use super::{ClothCmd, ClothReply, in_pool};
use crate::StateExtremes;
use crate::dph::{Dph, SurfaceHit};
use crate::exchange::{
    ClothSide, ContactParams, ExchangeScratch, SkinSurface, exchange, max_penetration_after,
};
use crate::reaction::{ClothForces, contact_reactions};
use cloth_sim::{Cloth, ContactHold};
use crossbeam_channel::{Receiver, Sender};
use glam::DVec3;
use snug_numerics::mesh::vertex_normals_into;
use std::time::Instant;

pub(super) fn cloth_worker(
    mut cloth: Cloth,
    params: ContactParams,
    rx: Receiver<ClothCmd>,
    tx: Sender<ClothReply>,
) {
    let mut scratch = ExchangeScratch::default();
    let inv_mass: Vec<f64> = (0..cloth.x.len())
        .map(|i| {
            if cloth.is_pinned(i) || cloth.mass[i] <= 0.0 {
                0.0
            } else {
                1.0 / cloth.mass[i]
            }
        })
        .collect();
    let triangles = cloth.triangles.clone();
    let mut cloth_k = vec![0.0; cloth.x.len()];
    let mut cloth_load = vec![0.0; cloth.x.len()];
    let mut holds: Vec<ContactHold> = Vec::new();
    // Static friction: per cloth vertex, the skin point its contact sticks to in the next
    // cloth step (if it sticks); and the holds of the step just taken, for the Coulomb test on
    // their forces.
    let mut sticks: Vec<Option<Anchor>> = vec![None; cloth.x.len()];
    let mut sticks_next: Vec<Option<Anchor>> = vec![None; cloth.x.len()];
    let mut held: Vec<ContactHold> = Vec::new();
    // Per-exchange buffers, kept so the cloth thread does not allocate per step.
    let mut force = Vec::with_capacity(cloth.x.len());
    let mut cloth_normals = Vec::with_capacity(cloth.x.len());
    let mut strains = Vec::with_capacity(triangles.len());
    while let Ok(cmd) = rx.recv() {
        match cmd {
            ClothCmd::Targets(targets) => {
                if let Err(e) = cloth.set_attachment_targets(&targets) {
                    // reported at the next step, whose reply is awaited
                    let _ = tx.send(ClothReply::Failed(e.into()));
                    return;
                }
            }
            ClothCmd::Step(dt) => {
                let t0 = Instant::now();
                held.clear();
                held.extend_from_slice(&holds);
                cloth.set_contact_constraints(holds.drain(..));
                // `Cloth::step` runs in the pool itself (see `in_pool`).
                match cloth.step(dt) {
                    Ok(stats) => {
                        let _ = tx.send(ClothReply::Stepped(t0.elapsed().as_secs_f64(), stats));
                    }
                    Err(e) => {
                        let _ = tx.send(ClothReply::Failed(e.into()));
                        return;
                    }
                }
            }
            ClothCmd::Exchange(dph, mut surface, dt) => {
                let t0 = Instant::now();
                // The garment is put on frictionless: during its fit-in phase it must be free
                // to slide into place as it shrinks (a real garment is pulled on and smoothed);
                // Coulomb friction applies from the end of the fit-in on.
                let fitting = !params.fit_in_friction
                    && cloth
                        .params()
                        .fit_in
                        .is_some_and(|f| cloth.time() < f.duration);
                let step_params = ContactParams {
                    friction: if fitting { 0.0 } else { params.friction },
                    ..params
                };
                let (stats, penetration, extremes) = in_pool(|| {
                    let stats = exchange(
                        &dph,
                        &mut surface,
                        ClothSide {
                            x: &mut cloth.x,
                            v: &mut cloth.v,
                            inv_mass: &inv_mass,
                            triangles: &triangles,
                            load: &cloth_load,
                            dt,
                        },
                        &step_params,
                        &mut scratch,
                    );
                    let mut stats = stats;
                    let g = cloth.gravity_now();
                    cloth.internal_forces_into(&mut force);
                    for (f, m) in force.iter_mut().zip(&cloth.mass) {
                        *f += *m * g;
                    }
                    vertex_normals_into(&cloth.x, &triangles, &mut cloth_normals);
                    cloth.triangle_strains_into(&mut strains);
                    cloth_normal_stiffness(&cloth, &triangles, &strains, &mut cloth_k);
                    contact_reactions(
                        &mut stats,
                        ClothForces {
                            force: &force,
                            normals: &cloth_normals,
                            normal_stiffness: &cloth_k,
                            inv_mass: &inv_mass,
                        },
                        &dph,
                        &mut surface,
                        &mut cloth_load,
                    );
                    let penetration = max_penetration_after(&dph, &cloth.x, &mut scratch);
                    let mut extremes = StateExtremes::of_motion(&cloth.x, &cloth.v);
                    extremes.add_strains(&cloth.x, &triangles, &strains);
                    extremes.add_penetration(&cloth.x, &scratch.vertex_hits);
                    if params.static_friction {
                        sticking_contacts(
                            &StickInputs {
                                stopped: &stats.sticking,
                                hits: &scratch.vertex_hits,
                                held: &held,
                                hold_forces: cloth.contact_forces(),
                                normals: &cloth_normals,
                                load: &cloth_load,
                                friction: step_params.friction,
                            },
                            &sticks,
                            &mut sticks_next,
                        );
                        std::mem::swap(&mut sticks, &mut sticks_next);
                    }
                    if params.contact_constraints {
                        hold_pressing_vertices(
                            HoldInputs {
                                hits: &scratch.vertex_hits,
                                force: &force,
                                inv_mass: &inv_mass,
                                cloth_x: &cloth.x,
                                cloth_v: &cloth.v,
                                sticks: &sticks,
                                thickness: params.thickness,
                                dt,
                            },
                            &dph,
                            &surface,
                            &mut holds,
                        );
                    }
                    (stats, penetration, extremes)
                });
                let _ = tx.send(ClothReply::Exchanged {
                    dph,
                    surface,
                    stats: Box::new(stats),
                    penetration,
                    seconds: t0.elapsed().as_secs_f64(),
                    extremes: Box::new(extremes),
                });
            }
            ClothCmd::Snapshot => {
                let _ = tx.send(ClothReply::Snapshot(cloth.x.clone()));
            }
            ClothCmd::Finish => {
                let _ = tx.send(ClothReply::Finished(Box::new(cloth)));
                return;
            }
        }
    }
}

/// What [`hold_pressing_vertices`] reads.
struct HoldInputs<'a> {
    /// Per cloth vertex: its DPH hit after the exchange.
    hits: &'a [Option<SurfaceHit>],
    /// Internal + gravity force per cloth vertex at the corrected positions, N.
    force: &'a [DVec3],
    inv_mass: &'a [f64],
    /// Cloth positions after the exchange.
    cloth_x: &'a [DVec3],
    /// Cloth velocities after the exchange.
    cloth_v: &'a [DVec3],
    /// Per cloth vertex: the skin point its contact sticks to in the next step, if it sticks
    /// ([`sticking_contacts`]).
    sticks: &'a [Option<Anchor>],
    thickness: f64,
    dt: f64,
}

/// Contact holds for the next cloth step (beyond the paper; docs/model.md, "Contact
/// constraints in the cloth solve"): every cloth vertex within twice the cloth thickness of
/// the skin whose internal + gravity force presses into it is held, in the next implicit
/// solve, to the normal velocity that ends the step at 0.99 × the thickness above the skin
/// point (moving with the skin's current normal velocity there), free in the tangent plane.
/// Without this the implicit step of a stiff tight garment jumps to its unconstrained
/// equilibrium, centimetres inside the body, and only the position correction brings it back;
/// the band then tunnels, or its vertices, corrected along different facet normals, chatter.
/// The factor 2 is hysteresis: a held vertex ends at the offset, so it stays held while it
/// keeps pressing. A sticking contact (`inp.sticks`, static friction) is held in all three
/// directions: tangentially to the velocity that brings it back over the skin point it stuck
/// to, moving with that point (docs/model.md, "Contact"). The skin's velocity is the one the
/// skin thread handed over, a step old; aiming at the anchor each step keeps the error of that
/// lag (`a·h²` for a skin accelerating at `a`) from adding up over the steps.
fn hold_pressing_vertices(
    inp: HoldInputs<'_>,
    dph: &Dph,
    skin: &SkinSurface,
    out: &mut Vec<ContactHold>,
) {
    out.clear();
    let tris = dph.triangles();
    for (i, hit) in inp.hits.iter().enumerate().take(inp.force.len()) {
        let Some(h) = hit else { continue };
        if inp.inv_mass[i] <= 0.0 || h.signed_distance > 2.0 * inp.thickness {
            continue;
        }
        let n = h.normal;
        if inp.force[i].dot(n) >= 0.0 {
            continue;
        }
        let at = |tri: u32, w: [f64; 3], x: &[DVec3]| -> DVec3 {
            let t = tris[tri as usize];
            (0..3)
                .map(|k| w[k] * x.get(t[k] as usize).copied().unwrap_or_default())
                .sum()
        };
        // the skin point's velocity at the end of the coming step (see `SkinSurface::dv_ahead`)
        let v_end = |tri: u32, w: [f64; 3]| at(tri, w, &skin.v) + at(tri, w, &skin.dv_ahead);
        let vs = v_end(h.triangle, h.barycentric);
        // Aim just inside the contact distance, so the held vertex is a contact at the next
        // exchange (friction and the reaction see it); the correction that follows is 1 % of
        // the thickness.
        let normal_speed = vs.dot(n) + (0.99 * inp.thickness - h.signed_distance) / inp.dt;
        let anchor = inp.sticks.get(i).copied().flatten();
        let sticking = anchor.is_some();
        let along = match anchor {
            Some(a) => {
                v_end(a.triangle, a.barycentric)
                    + (at(a.triangle, a.barycentric, dph.positions()) - inp.cloth_x[i]) / inp.dt
            }
            None => inp.cloth_v[i],
        };
        out.push(ContactHold {
            vertex: i as u32,
            normal: n,
            velocity: along + (normal_speed - along.dot(n)) * n,
            sticking,
        });
    }
}

/// Static friction (docs/model.md, "Contact"): which contacts are held sticking in the next
/// cloth step. A contact held sticking in the step just taken stays sticking while the force
/// that hold exerted is inside Coulomb's cone, `|f_t| ≤ μ·max(f_n, r)` (`f_n`: the hold force's
/// normal part, `r`: the quasi-static normal load `load`), and is released to slide with the
/// exchange's kinetic friction outside it; any other contact sticks if this exchange's Coulomb
/// friction stopped it (`stopped`). The cone decides for a held contact even where the exchange
/// did not see it (the skin moved during the step, so a vertex held at the contact offset can
/// end it up to the holds' 2 × thickness away). The force is split against the cloth's own normal (`normals`,
/// oriented like the skin's), as `r` is: a tight garment's normal load is normal to the cloth,
/// and measured against a skin facet that tilts under the cloth it would leak into `f_t`.
fn sticking_contacts(
    inp: &StickInputs<'_>,
    previous: &[Option<Anchor>],
    sticks: &mut [Option<Anchor>],
) {
    let StickInputs {
        stopped,
        hits,
        held,
        hold_forces,
        normals,
        load,
        friction,
    } = *inp;
    // a contact that keeps sticking keeps its anchor; a new one sticks where it is now
    let anchor = |i: usize| {
        previous.get(i).copied().flatten().or_else(|| {
            hits.get(i).copied().flatten().map(|h| Anchor {
                triangle: h.triangle,
                barycentric: h.barycentric,
            })
        })
    };
    sticks.fill(None);
    for &i in stopped {
        let i = i as usize;
        if i < sticks.len() {
            sticks[i] = anchor(i);
        }
    }
    // `hold_forces` lists the accepted holds in the order they were set (pinned vertices and
    // invalid entries dropped), so match them by vertex.
    let mut k = 0;
    for &(v, f) in hold_forces {
        while k < held.len() && held[k].vertex != v {
            k += 1;
        }
        let Some(h) = held.get(k) else { break };
        if !h.sticking {
            continue;
        }
        let i = v as usize;
        let skin_n = h.normal.normalize_or_zero();
        let n = match normals.get(i).and_then(|c| c.try_normalize()) {
            Some(c) if c.dot(skin_n) < 0.0 => -c,
            Some(c) => c,
            None => skin_n,
        };
        let f_n = f.dot(n);
        let f_t = (f - f_n * n).length();
        let normal = f_n.max(load.get(i).copied().unwrap_or(0.0));
        if i < sticks.len() {
            sticks[i] = if f_t <= friction * normal {
                anchor(i)
            } else {
                None
            };
        }
    }
}

/// What [`sticking_contacts`] reads.
#[derive(Clone, Copy)]
struct StickInputs<'a> {
    /// The cloth vertices whose slip this exchange's friction stopped.
    stopped: &'a [u32],
    /// Per cloth vertex: its DPH hit in this exchange (a new anchor).
    hits: &'a [Option<SurfaceHit>],
    /// The holds of the cloth step just taken, in increasing vertex order.
    held: &'a [ContactHold],
    /// The force each of those holds exerted (`Cloth::contact_forces`).
    hold_forces: &'a [(u32, DVec3)],
    /// The cloth's vertex normals.
    normals: &'a [DVec3],
    /// The quasi-static normal load per cloth vertex, N.
    load: &'a [f64],
    /// Coulomb's μ.
    friction: f64,
}

/// The skin point a sticking contact is held over: a triangle of the DPH's surface and the
/// barycentric weights of the point.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Anchor {
    triangle: u32,
    barycentric: [f64; 3],
}

/// The garment's normal stiffness at each vertex, `K = 4·T` (a node of a membrane under
/// tension `T` per unit width, pushed out of plane, is pulled back by `4·T·δ` on a square
/// grid), with `T = k·max(ε, 1 %)` from the largest warp/weft strain of its triangles.
fn cloth_normal_stiffness(
    cloth: &Cloth,
    triangles: &[[u32; 3]],
    strains: &[[f64; 3]],
    out: &mut [f64],
) {
    let f = cloth.fabric();
    out.fill(0.0);
    for (t, s) in triangles.iter().zip(strains) {
        let tension = (f.stretch_warp * s[0].max(0.01)).max(f.stretch_weft * s[1].max(0.01));
        for &i in t {
            let k = &mut out[i as usize];
            *k = k.max(4.0 * tension);
        }
    }
}
