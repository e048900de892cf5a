//! The garment of a scene: the procedural patterns, OBJ garments and shells, skin shells,
//! fitted bands and tubes sized from the body, and how each is put on (fit-in, start on the
//! body, pins and handles).

use crate::body::{rest_skin, skin_surface};
use crate::fit::{BandFit, measure_girth};
use crate::scene::{GarmentShape, Scene, select};
use crate::shell::ShellFit;
use anyhow::{Context, Result, bail};
use cloth_sim::{Attachment, Cloth, ClothBuilder, Garment, garments};
use glam::DVec3;
use skin_sim::SkinBody;
use std::path::Path;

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
) -> Result<(Garment, ShellFit)> {
    let mesh = crate::input::read_mesh(path).context("in `garment.shape`")?;
    let mut g = Garment::from_mesh(path.display().to_string(), mesh);
    g.placement = scene.garment()?.placement;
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
) -> Result<(Cloth, Option<BandFit>, Option<ShellFit>)> {
    let g = scene.garment()?;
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
        GarmentShape::Obj(p) => {
            let mesh = crate::input::read_mesh(p).context("in `garment.shape`")?;
            let mut g = Garment::from_mesh(p.display().to_string(), mesh);
            g.placement = pl;
            Ok(g)
        }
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
