//! Running a scene: build the engines, step them coupled, write what people open.

use crate::scene::{BodyShape, CameraSpec, GarmentShape, Scene, SolverSpec, select};
use anyhow::{Context, Result, bail};
use cloth_sim::{Attachment, Cloth, ClothBuilder, Garment, garments};
use coupling::{ContactParams, CoupledStepper, PrismBand};
use glam::DVec3;
use serde::Serialize;
use skin_sim::layers::MorphTargets;
use skin_sim::{SkinBody, TetLayerBuilder};
use snug_numerics::implicit::LinearSolver;
use snug_output::{
    ColourMap, Colouring, GlbAnimation, GlbMesh, Legend, MeshLayer, RenderScene, View, VtuWriter,
};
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

/// `report.json`.
#[derive(Clone, Debug, Serialize, Default)]
pub struct Report {
    pub scene: String,
    pub steps: usize,
    pub dt: f64,
    pub tets: usize,
    pub skin_vertices: usize,
    pub cloth_vertices: usize,
    pub wall_seconds: f64,
    pub steps_per_second: f64,
    pub phase_seconds: Phases,
    /// The phases' parts (skin forces + integrator, cloth step, DPH refit, exchange).
    pub phase_detail_seconds: PhaseDetail,
    pub volume: VolumeReport,
    pub contact: ContactReport,
    pub garment: GarmentReport,
    pub skin: SkinReport,
    pub rigid_skin: bool,
    pub interrupted: bool,
    pub repair: Option<skin_sim::layers::RepairReport>,
    /// The same garment on the rigid body (`compare_rigid` scenes).
    pub rigid_baseline: Option<RigidBaseline>,
    /// Final garment positions (not serialised).
    #[serde(skip)]
    pub final_cloth_x: Vec<DVec3>,
}

/// The garment on the rigid body beside the soft-tissue run (paper Fig. 5a/6a vs 5b/6b).
#[derive(Clone, Debug, Serialize, Default)]
pub struct RigidBaseline {
    pub contacts_last_step: usize,
    pub p95_pressure_kpa: f64,
    pub mean_pressure_kpa: f64,
    pub max_strain: f64,
    pub mean_strain: f64,
    /// Largest and mean depth of the garment's vertices below the unloaded skin, m (≈ 0 on
    /// the rigid body; compare `garment.max_sink_m`).
    pub max_sink_m: f64,
    pub mean_sink_m: f64,
    /// Mean displacement of the skin in the scene's `probe` region, m (zero: the rigid body
    /// cannot move; compare `skin.probe_mean_displacement_m`).
    pub probe_mean_displacement_m: Option<[f64; 3]>,
}

#[derive(Clone, Debug, Serialize, Default)]
pub struct Phases {
    pub forces_integrator: f64,
    pub geometric_constraints: f64,
    pub collision: f64,
}

/// Parts of [`Phases`]: `forces_integrator` is the skin's global volume, assembly, solve
/// (and its integration) plus the cloth step; `collision` is the refit plus the exchange. The
/// skin and the cloth step at the same time on their own threads.
#[derive(Clone, Debug, Serialize, Default)]
pub struct PhaseDetail {
    pub skin_global_volume: f64,
    pub skin_assembly: f64,
    pub skin_solve: f64,
    pub cloth_step: f64,
    /// Of `cloth_step`: force kernels and assembly.
    pub cloth_assembly: f64,
    /// Of `cloth_step`: the linear solve.
    pub cloth_solve: f64,
    pub dph_refit: f64,
    pub exchange: f64,
}

#[derive(Clone, Debug, Serialize, Default)]
pub struct VolumeReport {
    pub total_change_rel: f64,
    pub tet_ratio_min: f64,
    pub tet_ratio_max: f64,
}

#[derive(Clone, Debug, Serialize, Default)]
pub struct ContactReport {
    pub max_penetration_m: f64,
    pub max_penetration_any_step_m: f64,
    pub contacts_last_step: usize,
    pub max_pressure_kpa: f64,
    /// Centroid of the skin triangle with the peak pressure, m.
    pub max_pressure_at_m: Option<[f64; 3]>,
    /// 95th percentile of the loaded triangles' pressure, kPa (robust to single-triangle
    /// peaks).
    pub p95_pressure_kpa: f64,
    pub mean_pressure_kpa: f64,
    pub cloth_thickness_m: f64,
}

#[derive(Clone, Debug, Serialize, Default)]
pub struct GarmentReport {
    pub max_strain: f64,
    pub max_seam_gap_m: f64,
    /// Area-weighted mean over the garment of each triangle's larger warp/weft stretch
    /// (compression counted as 0).
    pub mean_strain: f64,
    /// Largest and mean depth of the garment's vertices below the unloaded skin, m
    /// (`compare_rigid` scenes).
    pub max_sink_m: Option<f64>,
    pub mean_sink_m: Option<f64>,
    /// Centroid of the most stretched garment triangle, m.
    pub max_strain_at_m: Option<[f64; 3]>,
    /// How a fitted band was sized from the body (fitted bands only).
    pub band_fit: Option<BandFit>,
    /// How a fitted OBJ shell was put on (`FittedObj` only).
    pub shell_fit: Option<crate::shell::ShellFit>,
}

#[derive(Clone, Debug, Serialize, Default)]
pub struct SkinReport {
    pub max_indentation_m: f64,
    /// The 99th percentile of the skin surface vertices' inward displacement, m: the value
    /// with ⌈N/100⌉ of the N vertices at or above it (so the maximum when N ≤ 100; 0 if fewer
    /// moved in). A garment's indentation without the single-vertex outliers that decide
    /// `max_indentation_m` (a fold touching down, one vertex of a crease).
    pub p99_indentation_m: f64,
    pub max_bulge_m: f64,
    /// Mean displacement from rest of the skin vertices inside the scene's `probe` region, m
    /// (e.g. the breasts under a bra: its y component is the lift).
    pub probe_mean_displacement_m: Option<[f64; 3]>,
    /// Skin vertices inside the probe region.
    pub probe_vertices: usize,
    /// Mean CG iterations of the skin solve per coupled step (0 with `solver: Cholesky`).
    pub mean_solver_iterations: f64,
    /// Mean sweeps of the geometric volume constraint per step.
    pub mean_constraint_sweeps: f64,
    /// Steps whose constraint sweeps stopped because they stalled (the tets around some
    /// vertices could not all be brought inside their range: docs/model.md, "Convergence").
    pub constraint_stalled_steps: usize,
    /// Tets outside their volume range after the last step's constraint.
    pub tets_outside_range_last_step: usize,
}

/// Renders `layers` from `view`, with an optional colour legend and a title, into a PNG.
fn save_picture(
    view: &View,
    layers: Vec<MeshLayer<'_>>,
    legend: Option<Legend<'_>>,
    title: &str,
    path: impl AsRef<Path>,
) -> Result<()> {
    let mut rs = RenderScene::new();
    for layer in layers {
        rs.add_mesh(layer);
    }
    let mut image = rs.render(view)?;
    if let Some(legend) = legend {
        image = image.with_legend(legend);
    }
    image.with_title(title).save_png(path)?;
    Ok(())
}

/// The `q`-quantile of `values` (nearest rank, `q` in [0, 1]); 0 for none.
/// `x` with two significant digits (at least the units digit): 0.77, 3.4, 19, 266.
fn two_digits(x: f64) -> String {
    let a = x.abs();
    if a >= 10.0 || a == 0.0 || !a.is_finite() {
        format!("{x:.0}")
    } else if a >= 1.0 {
        format!("{x:.1}")
    } else {
        let decimals = (1.0 - a.log10().floor()) as usize;
        format!("{x:.decimals$}")
    }
}

fn percentile(values: &[f64], q: f64) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted
        .get((sorted.len() as f64 * q) as usize)
        .or(sorted.last())
        .copied()
        .unwrap_or(0.0)
}

/// Builds the soft-tissue body of a scene.
pub fn build_body(scene: &Scene) -> Result<SkinBody> {
    let targets = match &scene.body.shape {
        BodyShape::Tube(p) => p.targets().context("in `body.shape`")?,
        BodyShape::MorphTargets {
            skeleton,
            muscle,
            skin,
        } => MorphTargets::from_obj(skeleton, muscle, skin).context("in `body.shape`")?,
    };
    let mut targets = targets;
    let mut region = scene.body.region.clone();
    for _ in 0..scene.body.refine {
        let (finer, added) = targets.refine(&region);
        region = region.with_midpoints(&added);
        targets = finer;
    }
    let mesh = TetLayerBuilder::new(targets)
        .proportions(scene.body.proportions)
        .repair(scene.body.repair)
        .region(region)
        .build()
        .context("building the tissue layers")?;
    let mut body =
        SkinBody::new(mesh, scene.body.material.clone()).context("in `body.material`")?;
    body.set_linear_solver(match scene.body.solver {
        SolverSpec::Cg => LinearSolver::Cg(skin_sim::DEFAULT_CG),
        SolverSpec::Cholesky => LinearSolver::Cholesky,
    });
    Ok(body)
}

/// How a [`GarmentShape::FittedBand`] was sized from the body.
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
        snug_numerics::section::plane_section(skin, triangles, origin, axis)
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

/// The rest skin surface of `body` (positions of its skin vertices) and its triangles.
fn rest_skin(body: &SkinBody) -> (Vec<DVec3>, &[[u32; 3]]) {
    (
        skin_surface(body, &body.mesh.positions),
        body.skin_triangles(),
    )
}

/// A [`GarmentShape::FittedObj`] shell: read, subdivided, pushed outside the rest skin; sets
/// the fit-in (from the shell as shipped to `(1 − tightness) × size_factor`) unless given.
fn fitted_obj(
    scene: &Scene,
    body: &SkinBody,
    params: &mut cloth_sim::ClothParams,
    path: &Path,
    tightness: f64,
    subdivide: u32,
    fit_in_duration: f64,
) -> Result<(Garment, crate::shell::ShellFit)> {
    let mut g = Garment::from_obj(path).context("in `garment.shape`")?;
    g.placement = scene.garment.placement;
    let mut g = crate::shell::subdivide(g, subdivide)?;
    let (skin, tris) = rest_skin(body);
    let clearance = 1.5 * scene.thickness(&scene.fabric()?);
    let mut fit = crate::shell::push_outside(&mut g, &skin, tris, clearance, "garment.shape")?;
    let target = (1.0 - tightness) * params.size_factor;
    // rest_scale(t) = size_factor × ramp(t): the ramp starts at 1/target so that the rest
    // scale (and the initial positions' scale) is 1 at t = 0: the shell as shipped.
    params.size_factor = target;
    if params.fit_in.is_none() {
        params.fit_in = Some(cloth_sim::FitIn {
            initial_scale: 1.0 / target,
            duration: fit_in_duration,
        });
    }
    fit.rest_scale = target;
    Ok((g, fit))
}

/// Builds the garment of a scene around `body` (a fitted band is measured on its rest skin),
/// with how a fitted band was sized and how a [`GarmentShape::FittedObj`] shell was put on.
pub fn build_cloth_fitted(
    scene: &Scene,
    body: &SkinBody,
) -> Result<(Cloth, Option<BandFit>, Option<crate::shell::ShellFit>)> {
    let g = &scene.garment;
    let mut shell_fit = None;
    let res = g.resolution;
    let pl = g.placement;
    let mut params = g.params;
    let mut fit = None;
    // A skin shell's rest shapes and pins (it starts at its garment positions).
    let mut shell: Option<(Vec<[DVec3; 3]>, Vec<u32>)> = None;
    let garment: Garment = match &g.shape {
        GarmentShape::SkinShell {
            parts,
            clearance,
            pin,
        } => {
            let skin = skin_surface(body, &body.mesh.positions);
            let s = crate::skin_garment::build(
                parts,
                *clearance,
                0.5 * res,
                pin.as_ref(),
                &skin,
                body.skin_triangles(),
                pl.axis,
            )
            .context("in `garment.shape`")?;
            // Put on by reshaping: each triangle's rest shape goes from its start shape to its
            // true shape over the fit-in (the fit-in's scale, 1 by default, on top).
            if params.fit_in.is_none() {
                params.fit_in = Some(cloth_sim::FitIn {
                    initial_scale: 1.0 / params.size_factor,
                    duration: 0.5,
                });
            }
            shell = Some((s.rest, s.pins));
            Ok(Garment {
                placement: pl,
                ..s.garment
            })
        }
        GarmentShape::FittedBand {
            width,
            tightness,
            clearance,
        } => {
            let skin = skin_surface(body, &body.mesh.positions);
            let m = measure_girth(&skin, body.skin_triangles(), pl, *width)?;
            let girth = m.girth;
            let circumference = girth * (1.0 - tightness);
            let radius = m.max_radius + clearance;
            let start = std::f64::consts::TAU * radius / (circumference * params.size_factor);
            if params.fit_in.is_none() {
                params.fit_in = Some(cloth_sim::FitIn {
                    initial_scale: start.max(1.0),
                    duration: 0.5,
                });
            }
            fit = Some(BandFit {
                body_girth_m: girth,
                rest_circumference_m: circumference * params.size_factor,
                generated_radius_m: radius,
                centre: m.centre.to_array(),
                fit_in_initial_scale: params.fit_in.map_or(1.0, |f| f.initial_scale),
            });
            let centred = cloth_sim::Placement {
                centre: m.centre,
                axis: pl.axis,
            };
            garments::band(circumference, *width, res, radius, centred)
        }
        GarmentShape::Band {
            circumference,
            width,
            radius,
        } => garments::band(*circumference, *width, res, *radius, pl),
        GarmentShape::FittedTube {
            length,
            tightness,
            ease,
            clearance,
        } => {
            let skin = skin_surface(body, &body.mesh.positions);
            let tris = body.skin_triangles();
            let (axis, _, _) = pl.frame().context("in `garment.placement`")?;
            let top = measure_girth(&skin, tris, pl, 0.0)?;
            // Sections every 5 mm down the length: the widest girth and where it is.
            let section_at = |d: f64| {
                measure_girth(
                    &skin,
                    tris,
                    cloth_sim::Placement {
                        centre: top.centre - axis * d,
                        axis: pl.axis,
                    },
                    0.0,
                )
                .ok()
            };
            let steps = (length / 0.005).ceil().max(1.0) as usize;
            let (mut widest, mut widest_at) = (top.girth, 0.0);
            for k in 1..=steps {
                let d = length * k as f64 / steps as f64;
                if let Some(m) = section_at(d) {
                    if m.girth > widest {
                        widest = m.girth;
                        widest_at = d;
                    }
                }
            }
            let c_top = top.girth * (1.0 - tightness);
            let c_wide = widest * (1.0 + ease);
            let c_bottom = if widest_at > 0.0 {
                c_top + (c_wide - c_top) * length / widest_at
            } else {
                c_top.max(c_wide)
            };
            let size = garments::TubeSize {
                top_circumference: c_top,
                bottom_circumference: c_bottom,
                length: *length,
            };
            // Start every ring just outside the skin at its own height: ring k (depth d_k,
            // rest circumference C_k) is placed at radius r_k = r_max(d_k) + clearance. The
            // fit-in starts the rest shape at s = max_k 2π·r_k / C_k (so no ring starts
            // stretched) and scales the initial geometry about the top centre by s, so the
            // generated positions are pre-divided by s.
            let ring_radius = |d: f64| {
                section_at(d).map(|m| {
                    m.max_radius + (m.centre - (top.centre - axis * d)).length() + clearance
                })
            };
            let mut start: f64 = 1.0;
            for k in 0..=steps {
                let d = length * k as f64 / steps as f64;
                let c = c_top + (c_bottom - c_top) * d / length;
                if let Some(r) = ring_radius(d) {
                    start = start.max(std::f64::consts::TAU * r / (c * params.size_factor));
                }
            }
            if params.fit_in.is_none() {
                params.fit_in = Some(cloth_sim::FitIn {
                    initial_scale: start,
                    duration: 0.5,
                });
            }
            let s0 = params.rest_scale(0.0);
            fit = Some(BandFit {
                body_girth_m: top.girth,
                rest_circumference_m: c_top * params.size_factor,
                generated_radius_m: c_top / std::f64::consts::TAU,
                centre: top.centre.to_array(),
                fit_in_initial_scale: params.fit_in.map_or(1.0, |f| f.initial_scale),
            });
            let placed = cloth_sim::Placement {
                centre: top.centre,
                axis: pl.axis,
            };
            garments::tube(size, res, placed).map(|mut g| {
                for p in &mut g.positions {
                    let rel = *p - top.centre;
                    let d = -rel.dot(axis);
                    let radial = (rel + axis * d).normalize_or_zero();
                    let c = c_top + (c_bottom - c_top) * (d / length).clamp(0.0, 1.0);
                    let r = ring_radius(d)
                        .unwrap_or(c / std::f64::consts::TAU)
                        .max(c * params.size_factor * s0 / std::f64::consts::TAU);
                    *p = top.centre + (-axis * d + radial * r) / s0;
                }
                g
            })
        }
        GarmentShape::Tube(s) => garments::tube(*s, res, pl),
        GarmentShape::Trousers(s) => garments::trousers(*s, res, pl),
        GarmentShape::Bra(s) => garments::bra(*s, res, pl),
        // An OBJ garment keeps its geometry; the placement centre is where size_factor and
        // fit-in scale it about (e.g. the waist centre of a skirt).
        GarmentShape::Obj(p) => Garment::from_obj(p).map(|mut g| {
            g.placement = pl;
            g
        }),
        GarmentShape::FittedObj {
            path,
            tightness,
            subdivide,
            fit_in_duration,
        } => {
            let (garment, fit) = fitted_obj(
                scene,
                body,
                &mut params,
                path,
                *tightness,
                *subdivide,
                *fit_in_duration,
            )?;
            shell_fit = Some(fit);
            Ok(garment)
        }
    }
    .context("in `garment.shape`")?;
    let mut garment = crate::shell::clip_range(garment, g.clip_below, g.clip_above)?;
    let mut start_on_body = None;
    if let Some(clearance) = g.start_on_body {
        let (skin, tris) = rest_skin(body);
        let fit =
            crate::shell::start_on_body(&mut garment, &skin, tris, clearance, params.size_factor)?;
        // Reshaped from where it starts (no triangle strained) to its pattern × size_factor:
        // the rest scale starts at 1 / size_factor so that the start shape is exact.
        params.fit_in = Some(cloth_sim::FitIn {
            initial_scale: 1.0 / params.size_factor,
            duration: params.fit_in.map_or(0.5, |f| f.duration),
        });
        start_on_body = Some(garment.positions.clone());
        shell_fit = Some(fit);
    }
    let fabric = scene.fabric()?;
    let mut b = ClothBuilder::new(garment.clone(), fabric).params(params);
    if let Some(start) = start_on_body {
        let from: Vec<[DVec3; 3]> = garment
            .triangles
            .iter()
            .map(|t| t.map(|i| start[i as usize]))
            .collect();
        b = b.fit_in_from(from).initial_positions(start);
    }
    if let Some((rest, pins)) = shell {
        let start = garment.positions.clone();
        let from: Vec<[DVec3; 3]> = garment
            .triangles
            .iter()
            .map(|t| t.map(|i| start[i as usize]))
            .collect();
        b = b
            .rest_shapes(rest)
            .fit_in_from(from)
            .initial_positions(start);
        if !pins.is_empty() {
            b = b.pin(pins);
        }
    }
    if g.pin_suggested {
        b = b.pin_suggested();
    }
    for (k, h) in g.handles.iter().enumerate() {
        let v = select(&h.select, &garment.positions, pl.axis);
        if v.is_empty() {
            bail!("`garment.handles[{k}]` selects no vertices");
        }
        b = b.attach(Attachment {
            vertices: v,
            motion: h.motion.clone(),
        });
    }
    Ok((b.build().context("building the garment")?, fit, shell_fit))
}

fn skin_surface(body: &SkinBody, x: &[DVec3]) -> Vec<DVec3> {
    body.skin_vertex_ids()
        .iter()
        .map(|&i| x[i as usize])
        .collect()
}

/// Runs a scene; writes into `out` when given.
pub fn run(
    scene: &Scene,
    out: Option<&Path>,
    opts: &RunOptions,
    stop: Arc<AtomicBool>,
) -> Result<Report> {
    let body = build_body(scene)?;
    let (cloth, band_fit, shell_fit) = build_cloth_fitted(scene, &body)?;
    let fabric = scene.fabric()?;
    let thickness = scene.thickness(&fabric);
    let params = ContactParams {
        friction: scene.coupling.friction,
        thickness,
        subdivision: scene.coupling.subdivision,
        fit_in_friction: scene.coupling.fit_in_friction,
        contact_constraints: scene.coupling.contact_constraints,
    };
    let band = PrismBand::new(
        scene.coupling.band_outside.max(thickness),
        scene.coupling.band_inside,
    )
    .context("in `coupling`")?;
    let steps = opts.steps.unwrap_or(scene.steps);
    let tets = body.mesh.tets.len();
    let ids = body.skin_vertex_ids();
    let skin_rest: Vec<DVec3> = ids
        .iter()
        .map(|&i| body.mesh.positions[i as usize])
        .collect();
    let skin_tris = body.skin_triangles().to_vec();
    let rest_normals = snug_numerics::mesh::vertex_normals(&skin_rest, &skin_tris);
    let cloth_tris = cloth.triangles.clone();
    let cloth_n = cloth.x.len();
    let repair = body.mesh.repair.clone();
    let v0 = body.total_volume();
    let mut stepper = CoupledStepper::new(body, cloth, params, band, opts.no_skin)?;
    if let Some(o) = out {
        std::fs::create_dir_all(o.join("frames"))
            .with_context(|| format!("cannot create {}", o.display()))?;
    }
    let bar = if opts.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(steps as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {pos}/{len} steps, {per_sec}, eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.set_message(scene.name.clone());
        b
    };
    let mut report = Report {
        scene: scene.name.clone(),
        dt: scene.dt,
        tets,
        skin_vertices: ids.len(),
        cloth_vertices: cloth_n,
        rigid_skin: opts.no_skin,
        repair: Some(repair),
        ..Report::default()
    };
    let mut frames_skin: Vec<Vec<DVec3>> = Vec::new();
    let mut frames_cloth: Vec<Vec<DVec3>> = Vec::new();
    let mut times: Vec<f64> = Vec::new();
    let pressure_window = (steps / 10).clamp(1, 30);
    let mut pressure_acc = vec![0.0; skin_tris.len()];
    let mut pressure_n = 0usize;
    let t0 = Instant::now();
    let mut done = 0;
    let mut last = coupling::CoupledStepStats::default();
    let write_frame = |k: usize,
                       stepper: &mut CoupledStepper,
                       frames_skin: &mut Vec<Vec<DVec3>>,
                       frames_cloth: &mut Vec<Vec<DVec3>>,
                       times: &mut Vec<f64>|
     -> Result<()> {
        let (sx, cx) = stepper.snapshot()?;
        let s: Vec<DVec3> = ids.iter().map(|&i| sx[i as usize]).collect();
        if let Some(o) = out {
            snug_output::write_obj(
                o.join(format!("frames/skin_{k:05}.obj")),
                &s,
                &skin_tris,
                None,
            )?;
            snug_output::write_obj(
                o.join(format!("frames/garment_{k:05}.obj")),
                &cx,
                &cloth_tris,
                None,
            )?;
        }
        frames_skin.push(s);
        frames_cloth.push(cx);
        times.push(k as f64 * scene.dt);
        Ok(())
    };
    if scene.output_every > 0 {
        write_frame(
            0,
            &mut stepper,
            &mut frames_skin,
            &mut frames_cloth,
            &mut times,
        )?;
    }
    let (mut solver_iterations, mut solver_steps) = (0usize, 0usize);
    let (mut constraint_sweeps, mut stalled_steps, mut outside_last) = (0usize, 0usize, 0usize);
    for k in 1..=steps {
        if stop.load(Ordering::Relaxed) {
            report.interrupted = true;
            break;
        }
        let st = stepper
            .step(scene.dt)
            .with_context(|| format!("at step {k} (t = {:.3} s)", k as f64 * scene.dt))?;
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
        solver_iterations += st.skin_solver_iterations;
        solver_steps += 1;
        constraint_sweeps += st.skin_constraint.sweeps;
        stalled_steps += usize::from(st.skin_constraint.stalled);
        outside_last = st.skin_constraint.remaining;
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
            write_frame(
                k,
                &mut stepper,
                &mut frames_skin,
                &mut frames_cloth,
                &mut times,
            )?;
        }
        last = st;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    if scene.output_every > 0 || out.is_some() {
        write_frame(
            done,
            &mut stepper,
            &mut frames_skin,
            &mut frames_cloth,
            &mut times,
        )?;
    }
    let (skin, cloth) = stepper.finish()?;
    report.steps = done;
    report.wall_seconds = wall;
    report.steps_per_second = if wall > 0.0 { done as f64 / wall } else { 0.0 };
    let ratios = skin.tet_volume_ratios();
    report.volume = VolumeReport {
        total_change_rel: (skin.total_volume() - v0) / v0,
        tet_ratio_min: ratios.iter().copied().fold(f64::INFINITY, f64::min),
        tet_ratio_max: ratios.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    };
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
    report.garment = GarmentReport {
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
    };
    let skin_now = skin_surface(&skin, &skin.x);
    let disp: Vec<f64> = (0..skin_now.len())
        .map(|i| (skin_now[i] - skin_rest[i]).dot(rest_normals[i]))
        .collect();
    let (probe_mean, probe_n) = match &scene.probe {
        Some(region) => {
            let region = region.prepared();
            let inside: Vec<usize> = (0..skin_now.len())
                .filter(|&i| region.contains(skin_rest[i], &[i as u32; 3]))
                .collect();
            let sum: DVec3 = inside.iter().map(|&i| skin_now[i] - skin_rest[i]).sum();
            (
                (!inside.is_empty()).then(|| (sum / inside.len() as f64).to_array()),
                inside.len(),
            )
        }
        None => (None, 0),
    };
    report.skin = SkinReport {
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
        mean_solver_iterations: solver_iterations as f64 / solver_steps.max(1) as f64,
        mean_constraint_sweeps: constraint_sweeps as f64 / solver_steps.max(1) as f64,
        constraint_stalled_steps: stalled_steps,
        tets_outside_range_last_step: outside_last,
    };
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
            say!(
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
        let sink_soft = garment_sink(&cloth.x, &skin_rest, &skin_tris, thickness)?;
        let sink_rigid = garment_sink(&r.final_cloth_x, &skin_rest, &skin_tris, thickness)?;
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        report.garment.max_sink_m = Some(max(&sink_soft));
        report.garment.mean_sink_m = Some(mean(&sink_soft));
        report.rigid_baseline = Some(RigidBaseline {
            contacts_last_step: r.contact.contacts_last_step,
            p95_pressure_kpa: r.contact.p95_pressure_kpa,
            mean_pressure_kpa: r.contact.mean_pressure_kpa,
            max_strain: r.garment.max_strain,
            mean_strain: r.garment.mean_strain,
            max_sink_m: max(&sink_rigid),
            mean_sink_m: mean(&sink_rigid),
            probe_mean_displacement_m: r.skin.probe_mean_displacement_m,
        });
        Some((r.final_cloth_x, sink_soft))
    } else {
        None
    };
    if let Some(o) = out {
        write_outputs(
            o,
            scene,
            &report,
            &skin,
            &cloth,
            &skin_now,
            &skin_tris,
            &disp,
            &pressure,
            &frames_skin,
            &frames_cloth,
            &times,
            opts,
            rigid_x
                .as_ref()
                .map(|(x, sink)| (x.as_slice(), sink.as_slice(), skin_rest.as_slice())),
        )?;
    }
    Ok(report)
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

fn write_outputs(
    o: &Path,
    scene: &Scene,
    report: &Report,
    skin: &SkinBody,
    cloth: &Cloth,
    skin_now: &[DVec3],
    skin_tris: &[[u32; 3]],
    disp: &[f64],
    pressure: &[f64],
    frames_skin: &[Vec<DVec3>],
    frames_cloth: &[Vec<DVec3>],
    times: &[f64],
    opts: &RunOptions,
    rigid: Option<(&[DVec3], &[f64], &[DVec3])>,
) -> Result<()> {
    let json = serde_json::to_string_pretty(report)?;
    std::fs::write(o.join("report.json"), json)
        .with_context(|| format!("cannot write {}", o.join("report.json").display()))?;
    // tissue VTU: per-tet volume ratio, per-vertex displacement
    let ratios = skin.tet_volume_ratios();
    let dispv: Vec<DVec3> = skin
        .x
        .iter()
        .zip(&skin.mesh.positions)
        .map(|(a, b)| *a - *b)
        .collect();
    VtuWriter::new(&skin.x, &skin.mesh.tets)
        .cell_scalar("volume_ratio", &ratios)
        .cell_scalar(
            "layer",
            &skin
                .mesh
                .tet_layer
                .iter()
                .map(|&l| l as f64)
                .collect::<Vec<_>>(),
        )
        .point_vector("displacement", &dispv)
        .write(o.join("tissue.vtu"))?;
    if opts.no_pictures {
        return Ok(());
    }
    // tissue cut coloured by layer (paper Fig. 1b)
    crate::slice::write_slice(
        &o.join("tissue_slice.png"),
        &format!("{}: tissue layers (horizontal cut)", scene.name),
        &skin.x,
        &skin.mesh.tets,
        &skin.mesh.tet_layer,
    )?;
    let skin_colour = [0.93, 0.76, 0.65];
    let cloth_colour = [0.25, 0.42, 0.80];
    // zoom to the garment's neighbourhood
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for p in &cloth.x {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let pad = (hi - lo).max_element() * 0.35 + 0.02;
    let zoom = Some((lo - DVec3::splat(pad), hi + DVec3::splat(pad)));
    let view = match scene.camera {
        CameraSpec::Front => View::front(),
        CameraSpec::Side => View::side(),
        CameraSpec::Back => View::back(),
        CameraSpec::Along { direction, up } => View::along(direction, up),
    }
    .size(800, 800)
    .zoom_to(zoom)
    .supersample(2);
    let title = |what: &str| {
        format!(
            "{}: {}{}",
            scene.name,
            what,
            if opts.no_skin { " (rigid body)" } else { "" }
        )
    };
    // 1. garment on body
    save_picture(
        &view,
        vec![
            MeshLayer::new(skin_now, skin_tris, Colouring::Uniform(skin_colour)),
            MeshLayer::new(&cloth.x, &cloth.triangles, Colouring::Uniform(cloth_colour)),
        ],
        None,
        &title("garment on body"),
        o.join("garment.png"),
    )?;
    // 2. displacement map (skin only)
    let r = disp.iter().fold(1e-4f64, |m, d| m.max(d.abs()));
    save_picture(
        &view,
        vec![MeshLayer::new(
            skin_now,
            skin_tris,
            Colouring::VertexScalar {
                values: disp,
                map: ColourMap::Diverging,
                range: (-r, r),
            },
        )],
        Some(Legend {
            map: ColourMap::Diverging,
            range: (-r, r),
            unit: "mm",
            scale: 1000.0,
        }),
        &title("skin displacement"),
        o.join("displacement.png"),
    )?;
    // 3. pressure map
    let pk: Vec<f64> = pressure.iter().map(|p| p / 1e3).collect();
    // Colour scale up to the 99th percentile of the loaded triangles, so one hot triangle does
    // not wash out the map; the title gives the peak.
    let peak = pk.iter().fold(0.0f64, |m, p| m.max(*p));
    let loaded: Vec<f64> = pk.iter().copied().filter(|&p| p > 0.0).collect();
    let pmax = percentile(&loaded, 0.99).max(1e-3);
    save_picture(
        &view,
        vec![MeshLayer::new(
            skin_now,
            skin_tris,
            Colouring::TriangleScalar {
                values: &pk,
                map: ColourMap::Viridis,
                range: (0.0, pmax),
            },
        )],
        Some(Legend {
            map: ColourMap::Viridis,
            range: (0.0, pmax),
            unit: "kPa",
            scale: 1.0,
        }),
        &title(&format!("contact pressure, peak {} kPa", two_digits(peak))),
        o.join("pressure.png"),
    )?;
    // 4. garment strain map
    let strain: Vec<f64> = cloth
        .triangle_strains()
        .iter()
        .map(|s| s[0].abs().max(s[1].abs()).max(s[2].abs()))
        .collect();
    // Colour scale up to the 99th percentile (as the pressure map), the title gives the peak:
    // one crumpled triangle (the bra's cup edge under a nipple: 266 %) washed the map out.
    let speak = strain.iter().fold(0.0f64, |m, s| m.max(*s));
    let smax = percentile(&strain, 0.99).max(1e-4);
    save_picture(
        &view,
        vec![
            MeshLayer::new(skin_now, skin_tris, Colouring::Uniform(skin_colour)),
            MeshLayer::new(
                &cloth.x,
                &cloth.triangles,
                Colouring::TriangleScalar {
                    values: &strain,
                    map: ColourMap::Viridis,
                    range: (0.0, smax),
                },
            ),
        ],
        Some(Legend {
            map: ColourMap::Viridis,
            range: (0.0, smax * 100.0),
            unit: "% strain",
            scale: 1.0,
        }),
        &title(&format!(
            "garment strain, peak {} %",
            two_digits(100.0 * speak)
        )),
        o.join("strain.png"),
    )?;
    // 5. with and without soft tissue (compare_rigid): the garment on the rigid body, and the
    //    soft-tissue garment coloured by how deep it sank below the unloaded skin
    if let Some((rigid_x, sink, skin_rest)) = rigid {
        snug_output::write_obj(o.join("garment_rigid.obj"), rigid_x, &cloth.triangles, None)?;
        save_picture(
            &view,
            vec![
                MeshLayer::new(skin_rest, skin_tris, Colouring::Uniform(skin_colour)),
                MeshLayer::new(rigid_x, &cloth.triangles, Colouring::Uniform(cloth_colour)),
            ],
            None,
            &format!("{}: garment on the rigid body", scene.name),
            o.join("garment_rigid.png"),
        )?;
        let top = sink.iter().fold(1e-4f64, |m, s| m.max(*s));
        save_picture(
            &view,
            vec![
                MeshLayer::new(skin_now, skin_tris, Colouring::Uniform(skin_colour)),
                MeshLayer::new(
                    &cloth.x,
                    &cloth.triangles,
                    Colouring::VertexScalar {
                        values: sink,
                        map: ColourMap::Viridis,
                        range: (0.0, top),
                    },
                ),
            ],
            Some(Legend {
                map: ColourMap::Viridis,
                range: (0.0, top),
                unit: "mm",
                scale: 1000.0,
            }),
            &format!("{}: garment depth below the unloaded skin", scene.name),
            o.join("garment_sink.png"),
        )?;
    }
    // 6. animation
    GlbAnimation::new(times)
        .mesh(GlbMesh {
            name: "skin",
            triangles: skin_tris,
            frames: frames_skin,
            colour: Some([0.85, 0.55, 0.42, 1.0]),
        })
        .mesh(GlbMesh {
            name: "garment 0",
            triangles: &cloth.triangles,
            frames: frames_cloth,
            colour: Some([0.05, 0.15, 0.6, 1.0]),
        })
        .max_frames(60)
        .write(o.join("animation.glb"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_digits_keeps_two_significant_digits() {
        assert_eq!(two_digits(0.7731), "0.77");
        assert_eq!(two_digits(0.0512), "0.051");
        assert_eq!(two_digits(3.449), "3.4");
        assert_eq!(two_digits(18.9), "19");
        assert_eq!(two_digits(266.2), "266");
        assert_eq!(two_digits(0.0), "0");
    }

    #[test]
    fn percentile_is_the_nearest_rank() {
        let v: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        assert_eq!(percentile(&v, 0.95), 96.0);
        assert_eq!(percentile(&v, 0.99), 100.0);
        assert_eq!(percentile(&v, 1.0), 100.0);
        assert_eq!(percentile(&[], 0.95), 0.0);
    }
}
