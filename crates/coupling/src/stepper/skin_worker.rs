//! The skin thread: steps the [`SkinBody`] (or moves a rigid skin to its pose), refits the
//! DPH to the new surface and hands it to the coordinator with the surface velocities; applies
//! the exchange's velocities, forces and stiffnesses before its next step.

use super::{CouplingError, SkinCmd, SkinReply, in_pool};
use crate::dph::{Dph, DphError};
use crate::exchange::SkinSurface;
use crossbeam_channel::{Receiver, Sender};
use glam::DVec3;
use skin_sim::SkinBody;
use std::time::Instant;

pub(super) fn skin_worker(
    mut body: SkinBody,
    ids: Vec<u32>,
    dph: Box<Dph>,
    area: Vec<f64>,
    rigid: bool,
    rx: Receiver<SkinCmd>,
    tx: Sender<SkinReply>,
) {
    let mut dph = Some(dph);
    let mut steps_done: u64 = 0;
    let mut watch: Vec<u32> = Vec::new();
    // a rigid skin's pending pose and its surface velocities
    let mut rigid_pose: Option<Vec<DVec3>> = None;
    let mut rigid_v: Vec<DVec3> = vec![DVec3::ZERO; ids.len()];
    let mut surf_x: Vec<DVec3> = ids.iter().map(|&i| body.x[i as usize]).collect();
    // the surface's last three pose targets (newest last), for the holds' look-ahead
    let mut poses: Vec<Vec<DVec3>> = Vec::with_capacity(3);
    let mut dv_ahead: Vec<DVec3> = Vec::new();
    let inv_mass: Vec<f64> = ids
        .iter()
        .map(|&i| {
            if rigid {
                0.0
            } else {
                body.inv_mass()[i as usize]
            }
        })
        .collect();
    while let Ok(cmd) = rx.recv() {
        match cmd {
            SkinCmd::Step(dt) => {
                // `SkinBody::step` runs in the pool itself (see `in_pool`).
                let moved = rigid_pose.is_some();
                let stats = if rigid {
                    if let Some(p) = rigid_pose.take() {
                        for (k, &i) in ids.iter().enumerate() {
                            rigid_v[k] = (p[i as usize] - body.x[i as usize]) / dt;
                        }
                        body.x = p;
                    } else {
                        rigid_v.fill(DVec3::ZERO);
                    }
                    Ok(skin_sim::SkinStepStats::default())
                } else {
                    body.step(dt)
                };
                let stats = match stats {
                    Ok(s) => s,
                    Err(e) => {
                        let _ = tx.send(SkinReply::Failed(e.into()));
                        return;
                    }
                };
                let t0 = Instant::now();
                for (k, &i) in ids.iter().enumerate() {
                    surf_x[k] = body.x[i as usize];
                }
                let Some(mut d) = dph.take() else {
                    let _ = tx.send(SkinReply::Failed(CouplingError::Thread("skin")));
                    return;
                };
                if !rigid || moved {
                    if let Err(e) = in_pool(|| d.refit(&surf_x)) {
                        let e = match e {
                            DphError::DegenerateTriangle { triangle } => {
                                let t = body.skin_triangles()[triangle];
                                let c = t.iter().map(|&i| surf_x[i as usize]).sum::<DVec3>() / 3.0;
                                let far = surf_x
                                    .iter()
                                    .map(|p| p.abs().max_element())
                                    .fold(0.0, f64::max);
                                if far.is_nan() || far >= 1e3 {
                                    let _ = tx.send(SkinReply::Failed(CouplingError::SkinBlewUp {
                                        step: steps_done + 1,
                                        max_coordinate: far,
                                    }));
                                    return;
                                }
                                CouplingError::SkinFolded {
                                    triangle: triangle as u32,
                                    at: c.to_array(),
                                    step: steps_done + 1,
                                }
                            }
                            e => e.into(),
                        };
                        let _ = tx.send(SkinReply::Failed(e));
                        return;
                    }
                }
                steps_done += 1;
                let v: Vec<DVec3> = if rigid {
                    rigid_v.clone()
                } else {
                    ids.iter().map(|&i| body.v[i as usize]).collect()
                };
                // the pose's velocity change over the last step, expected again over the next
                // (second difference of the last three targets)
                if poses.len() == 3 {
                    dv_ahead.resize(ids.len(), DVec3::ZERO);
                    for (k, d) in dv_ahead.iter_mut().enumerate() {
                        *d = (poses[2][k] - 2.0 * poses[1][k] + poses[0][k]) / dt;
                    }
                }
                let refit_seconds = t0.elapsed().as_secs_f64();
                let volume = if rigid {
                    body.total_volume()
                } else {
                    stats.volume
                };
                let Some(watched) = watch
                    .iter()
                    .map(|&i| body.x.get(i as usize).copied())
                    .collect::<Option<Vec<DVec3>>>()
                else {
                    let _ = tx.send(SkinReply::Failed(CouplingError::Parameter {
                        field: "CoupledStepper::watch",
                        value: watch.iter().copied().max().unwrap_or(0) as f64,
                        expected: "tissue vertex indices below the vertex count",
                    }));
                    return;
                };
                let extremes = crate::StateExtremes::of_motion(&body.x, &body.v);
                let _ = tx.send(SkinReply::Stepped {
                    extremes: Box::new(extremes),
                    watched,
                    dph: d,
                    surface: SkinSurface {
                        v,
                        inv_mass: inv_mass.clone(),
                        area: area.clone(),
                        force: Vec::new(),
                        stiffness: Vec::new(),
                        dv_ahead: dv_ahead.clone(),
                    },
                    stats: Box::new(stats),
                    refit_seconds,
                    volume,
                });
            }
            SkinCmd::Apply(d, v, f, k_blocks) => {
                dph = Some(d);
                if !rigid {
                    for (k, &i) in ids.iter().enumerate() {
                        if inv_mass[k] > 0.0 {
                            body.v[i as usize] = v[k];
                            body.external_force[i as usize] += f[k];
                            if let Some(s) = k_blocks.get(k) {
                                body.external_stiffness[i as usize] += *s;
                            }
                        }
                    }
                }
            }
            SkinCmd::Pose(positions, rotations) => {
                if positions.len() != body.x.len() {
                    let _ = tx.send(SkinReply::Failed(CouplingError::Skin(
                        skin_sim::SkinError::KinematicLength {
                            expected: body.x.len(),
                            got: positions.len(),
                        },
                    )));
                    return;
                }
                if poses.len() == 3 {
                    poses.remove(0);
                }
                poses.push(ids.iter().map(|&i| positions[i as usize]).collect());
                if rigid {
                    rigid_pose = Some(positions);
                } else if let Err(e) = body.set_pose(&positions, &rotations) {
                    let _ = tx.send(SkinReply::Failed(e.into()));
                    return;
                }
            }
            SkinCmd::Watch(v) => watch = v,
            SkinCmd::Snapshot => {
                let _ = tx.send(SkinReply::Snapshot(body.x.clone()));
            }
            SkinCmd::Finish => {
                let _ = tx.send(SkinReply::Finished(Box::new(body)));
                return;
            }
        }
    }
}
