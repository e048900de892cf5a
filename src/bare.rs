//! A figure without a garment: the skin engine alone follows the motion (a bare run, the
//! baseline a sports bra is measured against), with the report and outputs of a coupled run
//! less the contact and the garment.

use crate::body::{build_figure, skin_surface};
use crate::landmarks::LandmarkTracker;
use crate::output_dir::write_atomic;
use crate::outputs::{Frames, OutputSet, Snapshot, free_skin_vertices, write_snapshot};
use crate::report::{Report, RunStatus, StepSample};
use crate::scene::Scene;
use crate::simulate::{
    RunOptions, SkinCounters, normal_displacement, progress_bar, skin_report, volume_report,
};
use anyhow::{Context, Result, bail};
use glam::DVec3;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// A coordinate this far from the origin, m, means the tissue blew up.
const BLOW_UP_M: f64 = 1e3;

/// Runs a scene without a garment (see [`crate::run`], which calls it for such scenes): the
/// figure's motion drives the tissue, and the report gives its volume, its displacement from
/// the skinned pose, the per-step series and the landmarks.
///
/// # Errors
/// A scene without a motion, a `--no-skin` run (a rigid bare figure has nothing to
/// simulate), a body that cannot be built, a step that fails or blows up, an output that
/// cannot be written.
pub fn run_bare(
    scene: &Scene,
    out: Option<&Path>,
    opts: &RunOptions,
    stop: Arc<AtomicBool>,
) -> Result<Report> {
    if opts.no_skin {
        bail!("`--no-skin` needs a garment: a rigid figure without one has nothing to simulate");
    }
    let memory = crate::memory::estimate(scene)?;
    crate::memory::check_fits(&memory)?;
    let (mut body, figure) = build_figure(scene)?;
    let Some(mut figure) = figure else {
        bail!("a scene without a `garment` needs a `motion` (and `body.rig`)");
    };
    let steps = opts.steps.unwrap_or(scene.steps);
    let ids = body.skin_vertex_ids();
    let skin_bind = skin_surface(&body, &body.mesh.positions);
    let skin_tris = body.skin_triangles().to_vec();
    let v0 = body.total_volume();
    let mut landmarks = LandmarkTracker::new(&scene.landmarks, &skin_bind, &ids, &|n| {
        figure.bone_index(n)
    })?;
    let watched = landmarks.tissue_vertices();
    if let Some(o) = out {
        crate::output_dir::prepare(o)?;
    }
    let bar = progress_bar(opts.quiet, steps, &scene.name);
    let mut report = Report {
        scene: scene.name.clone(),
        dt: scene.dt,
        tets: body.mesh.tets.len(),
        skin_vertices: ids.len(),
        estimated_memory_mb: memory.mb(),
        repair: Some(body.mesh.repair.clone()),
        ..Report::default()
    };
    let mut frames = Frames::default();
    let picture_steps = scene.picture_steps(steps);
    let free = free_skin_vertices(&body);
    let write_frame = |k: usize, x: &[DVec3], frames: &mut Frames| -> Result<()> {
        let s: Vec<DVec3> = ids.iter().map(|&i| x[i as usize]).collect();
        if let Some(o) = out {
            write_atomic(&o.join(format!("frames/skin_{k:05}.obj")), |w| {
                snug_output::write_obj_to(w, &s, &skin_tris, None)
            })?;
        }
        frames.skin.push(s);
        frames.times.push(k as f64 * scene.dt);
        Ok(())
    };
    if scene.output_every > 0 {
        write_frame(0, &body.x, &mut frames)?;
    }
    let mut counters = SkinCounters::default();
    let t0 = Instant::now();
    let mut done = 0;
    for k in 1..=steps {
        if stop.load(Ordering::Relaxed) {
            report.interrupted = true;
            report.status = RunStatus::Interrupted;
            break;
        }
        let t_end = k as f64 * scene.dt;
        let t_pose = Instant::now();
        let (x, r) = figure.pose_at(t_end);
        body.set_pose(x, r)
            .with_context(|| format!("posing the figure at step {k} (t = {t_end:.3} s)"))?;
        report.phase_detail_seconds.skinning += t_pose.elapsed().as_secs_f64();
        let st = body
            .step(scene.dt)
            .with_context(|| format!("at step {k} (t = {t_end:.3} s)"))?;
        let at = crate::guard::StepAt { step: k, t: t_end };
        let extremes = coupling::StateExtremes::of_motion(&body.x, &body.v);
        crate::guard::check_extremes("tissue", &extremes, 0.0, at)?;
        crate::guard::check_volume(st.volume, v0, at)?;
        let far = body
            .x
            .iter()
            .map(|p| p.abs().max_element())
            .fold(0.0, f64::max);
        if far.is_nan() || far >= BLOW_UP_M || !st.volume.is_finite() {
            bail!(
                "the tissue blew up at step {k} (t = {t_end:.3} s; a coordinate reached \
                 {far:.3e} m): lower dt, or stiffen or thicken the tissue (`body.material`, \
                 `body.repair`)"
            );
        }
        if let (Some(o), Some(&(_, t))) = (
            out.filter(|_| !opts.no_pictures),
            picture_steps.iter().find(|p| p.0 == k),
        ) {
            let skin_now = skin_surface(&body, &body.x);
            let posed = figure.positions_at(t_end);
            let skin_rest: Vec<DVec3> = ids.iter().map(|&i| posed[i as usize]).collect();
            let snap = Snapshot {
                t,
                disp: normal_displacement(&skin_now, &skin_rest, &skin_tris),
                skin_now,
                cloth: None,
            };
            write_snapshot(o, scene, &free, &skin_tris, &[], &snap)?;
        }
        let at: Vec<DVec3> = watched.iter().map(|&i| body.x[i as usize]).collect();
        landmarks.record(t_end, &at, &|b| figure.bone_transform(b));
        report.series.push(StepSample {
            step: k,
            t: t_end,
            volume_change_rel: (st.volume - v0) / v0,
            tets_outside_range: st.projection.remaining,
            worst_outside_rel: st.projection.worst_outside,
            ..StepSample::default()
        });
        report.phase_seconds.forces_integrator += st.forces_integrator_seconds;
        report.phase_seconds.geometric_constraints += st.geometric_constraint_seconds;
        let d = &mut report.phase_detail_seconds;
        d.skin_global_volume += st.global_volume_seconds;
        d.skin_assembly += st.assembly_seconds;
        d.skin_solve += st.solve_seconds;
        counters.add(st.solver_iterations, &st.projection);
        done = k;
        if scene.output_every > 0 && k % scene.output_every == 0 && k != steps {
            write_frame(k, &body.x, &mut frames)?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    // the last state, unless the loop already wrote it (a run stopped right after a frame)
    let written = frames.times.last() == Some(&(done as f64 * scene.dt));
    if (scene.output_every > 0 || out.is_some()) && !written {
        write_frame(done, &body.x, &mut frames)?;
    }
    report.steps = done;
    report.wall_seconds = wall;
    report.steps_per_second = if wall > 0.0 { done as f64 / wall } else { 0.0 };
    report.volume = volume_report(&body, v0);
    report.landmarks = landmarks.finish(figure.cycles());
    // displacements are measured from the rest shape of the final pose
    let posed = figure.positions_at(done as f64 * scene.dt);
    let skin_rest: Vec<DVec3> = ids.iter().map(|&i| posed[i as usize]).collect();
    let skin_now = skin_surface(&body, &body.x);
    let disp = normal_displacement(&skin_now, &skin_rest, &skin_tris);
    report.skin = skin_report(scene, &skin_now, &skin_rest, &skin_bind, &disp, &counters);
    report.peak_memory_mb = crate::memory::peak_resident_mb();
    if let Some(o) = out {
        OutputSet {
            scene,
            report: &report,
            skin: &body,
            cloth: None,
            skin_now: &skin_now,
            skin_tris: &skin_tris,
            disp: &disp,
            pressure: &vec![0.0; skin_tris.len()],
            frames: &frames,
            no_skin: false,
            no_pictures: opts.no_pictures,
            rigid: None,
        }
        .write(o)?;
        if !opts.no_pictures {
            let surfaces = crate::page::Surfaces {
                skin: &skin_now,
                skin_tris: &skin_tris,
                disp: &disp,
                contact: None,
            };
            crate::page::write_page(o, scene, &report, &surfaces)?;
        }
    }
    Ok(report)
}
