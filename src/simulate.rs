//! The coupled step loop: steps the skin and the cloth through the coupling, gathers the
//! run's metrics into a [`Report`], and hands the final state to the outputs.

use crate::anchors::SkinAnchors;
use crate::body::{build_figure, skin_surface};
use crate::garment::build_cloth_fitted;
use crate::landmarks::LandmarkTracker;
use crate::motion::FigureMotion;
use crate::output_dir::write_atomic;
use crate::outputs::{Frames, OutputSet, RigidComparison, Snapshot, write_snapshot};
use crate::report::{
    GarmentReport, Report, RigidBaseline, RunStatus, SkinReport, StepSample, VolumeReport,
};
use crate::scene::Scene;
use crate::stats::percentile;
use anyhow::{Context, Result, bail};
use coupling::{ContactParams, CoupledStepper, PrismBand};
use glam::DVec3;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Options of one run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Override the scene's step count.
    pub steps: Option<usize>,
    /// Rigid body (no soft tissue).
    pub no_skin: bool,
    /// No progress bar.
    pub quiet: bool,
    /// Skip pictures and animation (for table1 timing runs).
    pub no_pictures: bool,
}

/// Runs a scene: builds the body and the garment, steps them coupled for the scene's steps
/// (or `opts.steps`), and returns the [`Report`]; with `out`, also writes `report.json`, the
/// OBJ frames, `tissue.vtu`, the PNG maps and `animation.glb` there. Setting `stop` ends the
/// run early with the state so far (`Report::interrupted`).
///
/// The folder `out` is first cleared of an earlier run's outputs
/// ([`crate::output_dir::prepare`]); a run that fails writes a `report.json` whose status
/// says so ([`Report::failed`]) and keeps the frames written before the failure.
///
/// # Errors
/// A scene whose estimated memory exceeds the memory available ([`crate::memory`]), whose
/// body or garment cannot be built, a step that fails, a state that leaves the blow-up
/// bounds ([`crate::guard`]), or an output that cannot be written.
pub fn run(
    scene: &Scene,
    out: Option<&Path>,
    opts: &RunOptions,
    stop: Arc<AtomicBool>,
) -> Result<Report> {
    if let Some(o) = out {
        crate::output_dir::prepare(o)?;
    }
    let ran = if scene.garment.is_none() {
        crate::bare::run_bare(scene, out, opts, stop)
    } else {
        run_coupled(scene, out, opts, stop)
    };
    if let (Err(e), Some(o)) = (&ran, out) {
        // the run's own error is the one to report; the failed report is written if it can be
        let _ = Report::failed(scene, e).write_json(&o.join("report.json"));
    }
    ran
}

/// [`run`] of a scene with a garment.
fn run_coupled(
    scene: &Scene,
    out: Option<&Path>,
    opts: &RunOptions,
    stop: Arc<AtomicBool>,
) -> Result<Report> {
    let memory = crate::memory::estimate(scene)?;
    crate::memory::check_fits(&memory)?;
    let (body, mut figure) = build_figure(scene)?;
    let (cloth, band_fit, shell_fit) = build_cloth_fitted(scene, &body)?;
    let fabric = scene.fabric()?;
    let thickness = scene.thickness(&fabric);
    let params = ContactParams {
        friction: scene.coupling.friction,
        thickness,
        subdivision: scene.coupling.subdivision,
        fit_in_friction: scene.coupling.fit_in_friction,
        contact_constraints: scene.coupling.contact_constraints,
        static_friction: scene.coupling.static_friction,
    };
    let band = PrismBand::new(
        scene.coupling.band_outside.max(thickness),
        scene.coupling.band_inside,
    )
    .context("in `coupling`")?;
    let steps = opts.steps.unwrap_or(scene.steps);
    let tets = body.mesh.tets.len();
    let ids = body.skin_vertex_ids();
    let skin_bind: Vec<DVec3> = ids
        .iter()
        .map(|&i| body.mesh.positions[i as usize])
        .collect();
    let skin_tris = body.skin_triangles().to_vec();
    let cloth_tris = cloth.triangles.clone();
    let cloth_n = cloth.x.len();
    let repair = body.mesh.repair.clone();
    let v0 = body.total_volume();
    // a moving figure carries the garment's pins on the skin under them
    let anchors = match &figure {
        Some(_) => SkinAnchors::new(&cloth, &skin_bind, &skin_tris).context("in `garment`")?,
        None => SkinAnchors::default(),
    };
    // the garment's slip over the body is measured from the end of its fit-in
    let slip_from = cloth
        .params()
        .fit_in
        .map_or(0, |f| (f.duration / scene.dt).ceil() as usize);
    let mut stepper = CoupledStepper::new(body, cloth, params, band, opts.no_skin)?;
    let mut slip_start: Option<(f64, Vec<Option<DVec3>>)> = None;
    let mut map_slip = |stepper: &mut CoupledStepper, k: usize| -> Result<()> {
        let (sx, cx) = stepper.snapshot()?;
        let skin_now: Vec<DVec3> = ids.iter().map(|&i| sx[i as usize]).collect();
        let points = crate::slip::body_points(&cx, &skin_now, &skin_bind, &skin_tris)?;
        slip_start = Some((k as f64 * scene.dt, points));
        Ok(())
    };
    if slip_from == 0 {
        map_slip(&mut stepper, 0)?;
    }
    let mut landmarks = match &figure {
        Some(f) => LandmarkTracker::new(&scene.landmarks, &skin_bind, &ids, &|n| f.bone_index(n))?,
        None => LandmarkTracker::new(&[], &skin_bind, &ids, &|n| bail!("no rig for bone `{n}`"))?,
    };
    if !landmarks.is_empty() {
        stepper.watch(landmarks.tissue_vertices())?;
    }
    let bar = progress_bar(opts.quiet, steps, &scene.name);
    let mut report = Report {
        scene: scene.name.clone(),
        dt: scene.dt,
        tets,
        skin_vertices: ids.len(),
        cloth_vertices: cloth_n,
        rigid_skin: opts.no_skin,
        estimated_memory_mb: memory.mb(),
        repair: Some(repair),
        ..Report::default()
    };
    let mut frames = Frames::default();
    let picture_steps = scene.picture_steps(steps);
    let pressure_window = (steps / 10).clamp(1, 30);
    let mut pressure_acc = vec![0.0; skin_tris.len()];
    let mut pressure_n = 0usize;
    let t0 = Instant::now();
    let mut done = 0;
    let mut last = coupling::CoupledStepStats::default();
    let write_frame = |k: usize, stepper: &mut CoupledStepper, frames: &mut Frames| -> Result<()> {
        let (sx, cx) = stepper.snapshot()?;
        let s: Vec<DVec3> = ids.iter().map(|&i| sx[i as usize]).collect();
        if let Some(o) = out {
            write_atomic(&o.join(format!("frames/skin_{k:05}.obj")), |w| {
                snug_output::write_obj_to(w, &s, &skin_tris, None)
            })?;
            write_atomic(&o.join(format!("frames/garment_{k:05}.obj")), |w| {
                snug_output::write_obj_to(w, &cx, &cloth_tris, None)
            })?;
        }
        frames.skin.push(s);
        frames.cloth.push(cx);
        frames.times.push(k as f64 * scene.dt);
        Ok(())
    };
    if scene.output_every > 0 {
        write_frame(0, &mut stepper, &mut frames)?;
    }
    let mut counters = SkinCounters::default();
    for k in 1..=steps {
        if stop.load(Ordering::Relaxed) {
            report.interrupted = true;
            report.status = RunStatus::Interrupted;
            break;
        }
        let t_end = k as f64 * scene.dt;
        if let Some(f) = figure.as_mut() {
            let t_pose = Instant::now();
            let (x, r) = f.pose_at(t_end);
            if !anchors.is_empty() {
                stepper
                    .set_attachment_targets(anchors.targets(&|k| x[ids[k as usize] as usize]))?;
            }
            stepper.set_pose(x.to_vec(), r.to_vec())?;
            report.phase_detail_seconds.skinning += t_pose.elapsed().as_secs_f64();
        }
        let st = stepper
            .step(scene.dt)
            .with_context(|| format!("at step {k} (t = {t_end:.3} s)"))?;
        let at = crate::guard::StepAt { step: k, t: t_end };
        crate::guard::check_extremes("garment", &st.cloth_extremes, thickness, at)?;
        if !opts.no_skin {
            crate::guard::check_extremes("tissue", &st.skin_extremes, 0.0, at)?;
            crate::guard::check_volume(st.skin_volume, v0, at)?;
        }
        if k == slip_from {
            map_slip(&mut stepper, k)?;
        }
        if let (Some(o), Some(&(_, t))) = (
            out.filter(|_| !opts.no_pictures),
            picture_steps.iter().find(|p| p.0 == k),
        ) {
            let (sx, cx) = stepper.snapshot()?;
            let skin_now: Vec<DVec3> = ids.iter().map(|&i| sx[i as usize]).collect();
            let skin_rest: Vec<DVec3> = match figure.as_mut() {
                Some(f) => {
                    let posed = f.positions_at(t_end);
                    ids.iter().map(|&i| posed[i as usize]).collect()
                }
                None => skin_bind.clone(),
            };
            let snap = Snapshot {
                t,
                disp: normal_displacement(&skin_now, &skin_rest, &skin_tris),
                skin_now,
                cloth: Some((cx, st.pressure.clone())),
            };
            write_snapshot(o, scene, &[], &skin_tris, &cloth_tris, &snap)?;
        }
        if let Some(f) = &figure {
            landmarks.record(t_end, &st.watched, &|b| f.bone_transform(b));
            report.series.push(StepSample {
                step: k,
                t: t_end,
                max_penetration_m: st.max_penetration,
                contacts: st.contacts,
                max_pressure_kpa: st.pressure.iter().copied().fold(0.0, f64::max) / 1e3,
                volume_change_rel: (st.skin_volume - v0) / v0,
                tets_outside_range: st.skin_constraint.remaining,
                worst_outside_rel: st.skin_constraint.worst_outside,
            });
        }
        report.phase_seconds.forces_integrator += st.forces_integrator_seconds;
        report.phase_seconds.geometric_constraints += st.geometric_constraint_seconds;
        report.phase_seconds.collision += st.collision_seconds;
        let d = &mut report.phase_detail_seconds;
        d.skin_global_volume += st.skin_global_volume_seconds;
        d.skin_assembly += st.skin_assembly_seconds;
        d.skin_solve += st.skin_solve_seconds;
        d.cloth_step += st.cloth_seconds;
        d.cloth_assembly += st.cloth_assembly_seconds;
        d.cloth_solve += st.cloth_solve_seconds;
        d.dph_refit += st.refit_seconds;
        d.exchange += st.exchange_seconds;
        counters.add(st.skin_solver_iterations, &st.skin_constraint);
        report.contact.max_penetration_any_step_m = report
            .contact
            .max_penetration_any_step_m
            .max(st.max_penetration);
        if k + pressure_window > steps {
            for (a, p) in pressure_acc.iter_mut().zip(&st.pressure) {
                *a += p;
            }
            pressure_n += 1;
        }
        done = k;
        if scene.output_every > 0 && k % scene.output_every == 0 && k != steps {
            write_frame(k, &mut stepper, &mut frames)?;
        }
        last = st;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    // the last state, unless the loop already wrote it (a run stopped right after a frame)
    let written = frames.times.last() == Some(&(done as f64 * scene.dt));
    if (scene.output_every > 0 || out.is_some()) && !written {
        write_frame(done, &mut stepper, &mut frames)?;
    }
    let (skin, cloth) = stepper.finish()?;
    report.landmarks = landmarks.finish(figure.as_ref().and_then(FigureMotion::cycles));
    report.steps = done;
    report.wall_seconds = wall;
    report.steps_per_second = if wall > 0.0 { done as f64 / wall } else { 0.0 };
    report.volume = volume_report(&skin, v0);
    let pressure: Vec<f64> = pressure_acc
        .iter()
        .map(|p| p / pressure_n.max(1) as f64)
        .collect();
    report.contact.max_penetration_m = last.max_penetration;
    report.contact.contacts_last_step = last.contacts;
    report.contact.max_pressure_kpa = pressure.iter().copied().fold(0.0, f64::max) / 1e3;
    if let Some((t, _)) = pressure
        .iter()
        .enumerate()
        .filter(|(_, p)| **p > 0.0)
        .max_by(|a, b| a.1.total_cmp(b.1))
    {
        let now = skin_surface(&skin, &skin.x);
        let c = skin_tris[t].iter().map(|&i| now[i as usize]).sum::<DVec3>() / 3.0;
        report.contact.max_pressure_at_m = Some(c.to_array());
    }
    let loaded: Vec<f64> = pressure.iter().copied().filter(|&p| p > 0.0).collect();
    report.contact.p95_pressure_kpa = percentile(&loaded, 0.95) / 1e3;
    report.contact.mean_pressure_kpa = if loaded.is_empty() {
        0.0
    } else {
        loaded.iter().sum::<f64>() / loaded.len() as f64 / 1e3
    };
    report.contact.cloth_thickness_m = thickness;
    let mut garment = GarmentReport {
        max_strain: cloth.max_strain(),
        mean_strain: {
            let st = cloth.triangle_strains();
            let x = &cloth.x;
            let (mut sum, mut area) = (0.0, 0.0);
            for (t, s) in cloth.triangles.iter().zip(&st) {
                let [a, b, c] = t.map(|i| x[i as usize]);
                let ar = 0.5 * (b - a).cross(c - a).length();
                sum += ar * s[0].max(s[1]).max(0.0);
                area += ar;
            }
            if area > 0.0 { sum / area } else { 0.0 }
        },
        max_strain_at_m: {
            let st = cloth.triangle_strains();
            (0..st.len())
                .max_by(|&a, &b| st[a][0].max(st[a][1]).total_cmp(&st[b][0].max(st[b][1])))
                .map(|t| {
                    let c = cloth.triangles[t]
                        .iter()
                        .map(|&i| cloth.x[i as usize])
                        .sum::<DVec3>()
                        / 3.0;
                    c.to_array()
                })
        },
        max_seam_gap_m: cloth.max_seam_gap(),
        band_fit,
        shell_fit,
        max_sink_m: None,
        mean_sink_m: None,
        slip: None,
    };
    // displacements are measured from the rest shape of the final pose
    let skin_rest: Vec<DVec3> = match figure.as_mut() {
        Some(f) => {
            let posed = f.positions_at(done as f64 * scene.dt);
            ids.iter().map(|&i| posed[i as usize]).collect()
        }
        None => skin_bind.clone(),
    };
    let skin_now = skin_surface(&skin, &skin.x);
    if let Some((t, start)) = &slip_start {
        let end = crate::slip::body_points(&cloth.x, &skin_now, &skin_bind, &skin_tris)?;
        garment.slip = crate::slip::slip(*t, start, &end);
    }
    let disp = normal_displacement(&skin_now, &skin_rest, &skin_tris);
    report.skin = skin_report(scene, &skin_now, &skin_rest, &skin_bind, &disp, &counters);
    if report.volume.total_change_rel.is_nan() {
        bail!("the tissue volume became NaN: the simulation blew up; lower dt or the stiffnesses");
    }
    report.final_cloth_x = cloth.x.clone();
    let rigid_x = if scene.compare_rigid
        && !opts.no_skin
        && !opts.no_pictures
        && !report.interrupted
        && out.is_some()
    {
        if !opts.quiet {
            use std::io::Write as _;
            // a closed stdout (`snug run … | head`) is not an error
            let _ = writeln!(
                std::io::stdout(),
                "{}: the same garment on the rigid body (compare_rigid)",
                scene.name
            );
        }
        let r = run(
            scene,
            None,
            &RunOptions {
                steps: opts.steps,
                no_skin: true,
                quiet: true,
                no_pictures: true,
            },
            stop.clone(),
        )
        .context("the rigid-body comparison run (compare_rigid)")?;
        if r.interrupted {
            report.interrupted = true;
            report.status = RunStatus::Interrupted;
        }
        let sink_soft = garment_sink(&cloth.x, &skin_rest, &skin_tris, thickness)?;
        let sink_rigid = garment_sink(&r.final_cloth_x, &skin_rest, &skin_tris, thickness)?;
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        garment.max_sink_m = Some(max(&sink_soft));
        garment.mean_sink_m = Some(mean(&sink_soft));
        report.rigid_baseline = Some(RigidBaseline {
            contacts_last_step: r.contact.contacts_last_step,
            p95_pressure_kpa: r.contact.p95_pressure_kpa,
            mean_pressure_kpa: r.contact.mean_pressure_kpa,
            max_strain: r.garment.as_ref().map_or(0.0, |g| g.max_strain),
            mean_strain: r.garment.as_ref().map_or(0.0, |g| g.mean_strain),
            max_sink_m: max(&sink_rigid),
            mean_sink_m: mean(&sink_rigid),
            probe_mean_displacement_m: r.skin.probe_mean_displacement_m,
        });
        Some((r.final_cloth_x, sink_soft))
    } else {
        None
    };
    report.garment = Some(garment);
    report.peak_memory_mb = crate::memory::peak_resident_mb();
    if let Some(o) = out {
        OutputSet {
            scene,
            report: &report,
            skin: &skin,
            cloth: Some(&cloth),
            skin_now: &skin_now,
            skin_tris: &skin_tris,
            disp: &disp,
            pressure: &pressure,
            frames: &frames,
            no_skin: opts.no_skin,
            no_pictures: opts.no_pictures,
            rigid: rigid_x.as_ref().map(|(x, sink)| RigidComparison {
                cloth_x: x,
                sink,
                skin_rest: &skin_rest,
            }),
        }
        .write(o)?;
        if !opts.no_pictures {
            let surfaces = crate::page::Surfaces {
                skin: &skin_now,
                skin_tris: &skin_tris,
                disp: &disp,
                contact: Some((&cloth, &pressure)),
            };
            crate::page::write_page(o, scene, &report, &surfaces)?;
        }
    }
    Ok(report)
}

/// The run's progress bar (hidden when `quiet`).
pub(crate) fn progress_bar(quiet: bool, steps: usize, name: &str) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new(steps as u64);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:40}] {pos}/{len} steps, {per_sec}, eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b.set_message(name.to_string());
    b
}

/// The tissue's volume figures: whole volume against `v0`, m³, and the tets' volume ratios.
pub(crate) fn volume_report(skin: &skin_sim::SkinBody, v0: f64) -> VolumeReport {
    let ratios = skin.tet_volume_ratios();
    VolumeReport {
        total_change_rel: (skin.total_volume() - v0) / v0,
        tet_ratio_min: ratios.iter().copied().fold(f64::INFINITY, f64::min),
        tet_ratio_max: ratios.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    }
}

/// The skin solver's effort over a run.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct SkinCounters {
    solver_iterations: usize,
    steps: usize,
    constraint_sweeps: usize,
    stalled_steps: usize,
    outside_last: usize,
    outside_max: usize,
    worst_outside: f64,
}

impl SkinCounters {
    /// Adds one step's linear-solver iterations and geometric-constraint statistics.
    pub(crate) fn add(&mut self, iterations: usize, c: &skin_sim::constraint::ProjectionStats) {
        self.solver_iterations += iterations;
        self.steps += 1;
        self.constraint_sweeps += c.sweeps;
        self.stalled_steps += usize::from(c.stalled);
        self.outside_last = c.remaining;
        self.outside_max = self.outside_max.max(c.remaining);
        self.worst_outside = self.worst_outside.max(c.worst_outside);
    }
}

/// Per skin vertex, its displacement from `skin_rest` along the rest vertex normal, m.
pub(crate) fn normal_displacement(
    skin_now: &[DVec3],
    skin_rest: &[DVec3],
    skin_tris: &[[u32; 3]],
) -> Vec<f64> {
    let rest_normals = snug_numerics::mesh::vertex_normals(skin_rest, skin_tris);
    (0..skin_now.len())
        .map(|i| (skin_now[i] - skin_rest[i]).dot(rest_normals[i]))
        .collect()
}

/// The report's skin figures: indentation and bulge (`disp`, from
/// [`normal_displacement`]), the probe's mean displacement from `skin_rest` over the probe
/// region (selected on the bind skin `skin_bind`), and the solver's effort.
pub(crate) fn skin_report(
    scene: &Scene,
    skin_now: &[DVec3],
    skin_rest: &[DVec3],
    skin_bind: &[DVec3],
    disp: &[f64],
    counters: &SkinCounters,
) -> SkinReport {
    let (probe_mean, probe_n) = match &scene.probe {
        Some(region) => {
            let region = region.prepared();
            let inside: Vec<usize> = (0..skin_now.len())
                .filter(|&i| region.contains(skin_bind[i], &[i as u32; 3]))
                .collect();
            let sum: DVec3 = inside.iter().map(|&i| skin_now[i] - skin_rest[i]).sum();
            (
                (!inside.is_empty()).then(|| (sum / inside.len() as f64).to_array()),
                inside.len(),
            )
        }
        None => (None, 0),
    };
    let per_step = |n: usize| n as f64 / counters.steps.max(1) as f64;
    SkinReport {
        max_indentation_m: disp.iter().copied().fold(0.0, |m: f64, d| m.max(-d)),
        p99_indentation_m: {
            let mut inward: Vec<f64> = disp.iter().map(|d| (-d).max(0.0)).collect();
            inward.sort_by(f64::total_cmp);
            // the value with 1 % of the vertices at or above it
            let k = inward.len() - inward.len().div_ceil(100).min(inward.len());
            inward.get(k).copied().unwrap_or(0.0)
        },
        max_bulge_m: disp.iter().copied().fold(0.0, f64::max),
        probe_mean_displacement_m: probe_mean,
        probe_vertices: probe_n,
        mean_solver_iterations: per_step(counters.solver_iterations),
        mean_constraint_sweeps: per_step(counters.constraint_sweeps),
        constraint_stalled_steps: counters.stalled_steps,
        tets_outside_range_last_step: counters.outside_last,
        tets_outside_range_max: counters.outside_max,
        worst_outside_rel_any_step: counters.worst_outside,
    }
}

/// Per garment vertex, how far it sits below the unloaded skin: `max(0, thickness − d)` with
/// `d` its signed distance to the rest skin surface (a DPH over `skin_rest`, 5 cm inside).
/// On the rigid body this is 0 wherever contact holds; on soft tissue it is how deep the
/// garment sank into the body (paper Fig. 5/6: the garment with and without soft tissue).
fn garment_sink(
    x: &[DVec3],
    skin_rest: &[DVec3],
    skin_tris: &[[u32; 3]],
    thickness: f64,
) -> Result<Vec<f64>> {
    let band = PrismBand::new(0.02_f64.max(thickness), 0.05)?;
    let dph = coupling::Dph::build(skin_rest, skin_tris, band)?;
    let mut hits = Vec::new();
    dph.query_batch(x, &mut hits);
    Ok(hits
        .iter()
        .map(|h| h.map_or(0.0, |h| (thickness - h.signed_distance).max(0.0)))
        .collect())
}
