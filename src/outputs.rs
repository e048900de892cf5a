//! What a run writes: `report.json`, `tissue.vtu`, the PNG maps (garment, displacement,
//! pressure, strain, tissue slice, rigid-body comparison) and `animation.glb`.

use crate::output_dir::write_atomic;
use crate::report::Report;
use crate::scene::{CameraSpec, Scene};
use crate::stats::percentile;
use anyhow::Result;
use cloth_sim::Cloth;
use glam::DVec3;
use skin_sim::SkinBody;
use snug_output::{
    ColourMap, Colouring, GlbAnimation, GlbMesh, Legend, MeshLayer, RenderScene, View, VtuWriter,
};
use std::path::Path;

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
    let image = image.with_title(title);
    write_atomic(path.as_ref(), |w| image.write_png(w))
}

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

const SKIN_COLOUR: [f32; 3] = [0.93, 0.76, 0.65];
const CLOTH_COLOUR: [f32; 3] = [0.25, 0.42, 0.80];

/// The garment (uniform colour) on the skin.
fn garment_picture(
    view: &View,
    skin: (&[DVec3], &[[u32; 3]]),
    cloth: (&[DVec3], &[[u32; 3]]),
    title: &str,
    path: impl AsRef<Path>,
) -> Result<()> {
    save_picture(
        view,
        vec![
            MeshLayer::new(skin.0, skin.1, Colouring::Uniform(SKIN_COLOUR)),
            MeshLayer::new(cloth.0, cloth.1, Colouring::Uniform(CLOTH_COLOUR)),
        ],
        None,
        title,
        path,
    )
}

/// The skin coloured by its displacement along the rest normal (`disp`, m), symmetric range.
fn displacement_picture(
    view: &View,
    skin: (&[DVec3], &[[u32; 3]]),
    disp: &[f64],
    title: &str,
    path: impl AsRef<Path>,
) -> Result<()> {
    let r = disp.iter().fold(1e-4f64, |m, d| m.max(d.abs()));
    save_picture(
        view,
        vec![MeshLayer::new(
            skin.0,
            skin.1,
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
        title,
        path,
    )
}

/// The skin coloured by the contact pressure per triangle (`pressure`, Pa); `title` gets the
/// peak in kPa. The colour scale goes up to the 99th percentile of the loaded triangles, so
/// one hot triangle does not wash out the map.
fn pressure_picture(
    view: &View,
    skin: (&[DVec3], &[[u32; 3]]),
    pressure: &[f64],
    title: &dyn Fn(&str) -> String,
    path: impl AsRef<Path>,
) -> Result<()> {
    let pk: Vec<f64> = pressure.iter().map(|p| p / 1e3).collect();
    let peak = pk.iter().fold(0.0f64, |m, p| m.max(*p));
    let loaded: Vec<f64> = pk.iter().copied().filter(|&p| p > 0.0).collect();
    let pmax = percentile(&loaded, 0.99).max(1e-3);
    save_picture(
        view,
        vec![MeshLayer::new(
            skin.0,
            skin.1,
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
        &title(&two_digits(peak)),
        path,
    )
}

/// The skin vertices (skin-surface indices) whose tissue vertex is simulated.
pub(crate) fn free_skin_vertices(skin: &SkinBody) -> Vec<usize> {
    skin.skin_vertex_ids()
        .iter()
        .enumerate()
        .filter(|(_, i)| skin.inv_mass()[**i as usize] > 0.0)
        .map(|(k, _)| k)
        .collect()
}

/// What the pictures frame: the garment, or the simulated skin vertices `free` of a bare
/// figure (all of the skin if none is).
fn focus_points(free: &[usize], skin_now: &[DVec3], cloth_x: Option<&[DVec3]>) -> Vec<DVec3> {
    match cloth_x {
        Some(x) => x.to_vec(),
        None if free.is_empty() => skin_now.to_vec(),
        None => free.iter().map(|&k| skin_now[k]).collect(),
    }
}

/// The scene's camera zoomed to the neighbourhood of `focus`.
fn view_for(scene: &Scene, focus: &[DVec3]) -> View {
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for p in focus {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let pad = (hi - lo).max_element() * 0.35 + 0.02;
    let zoom = Some((lo - DVec3::splat(pad), hi + DVec3::splat(pad)));
    match scene.camera {
        CameraSpec::Front => View::front(),
        CameraSpec::Side => View::side(),
        CameraSpec::Back => View::back(),
        CameraSpec::Along { direction, up } => View::along(direction, up),
    }
    .size(800, 800)
    .zoom_to(zoom)
    .supersample(2)
}

/// The state at one of the scene's `pictures_at` times.
#[derive(Clone, Debug)]
pub(crate) struct Snapshot {
    /// Simulated time, s.
    pub t: f64,
    /// The skin surface.
    pub skin_now: Vec<DVec3>,
    /// Per skin vertex, its displacement from the skinned pose along the rest normal, m.
    pub disp: Vec<f64>,
    /// The garment, with the contact pressure per skin triangle in this step (Pa); none for
    /// a bare figure.
    pub cloth: Option<(Vec<DVec3>, Vec<f64>)>,
}

/// Writes `garment_tT.png`, `pressure_tT.png` (with a garment) and `displacement_tT.png`
/// for a snapshot (`T` its time in s, two decimals).
/// Without a garment the pictures frame the skin vertices `free` (those simulated).
pub(crate) fn write_snapshot(
    o: &Path,
    scene: &Scene,
    free: &[usize],
    skin_tris: &[[u32; 3]],
    cloth_tris: &[[u32; 3]],
    snap: &Snapshot,
) -> Result<()> {
    let view = view_for(
        scene,
        &focus_points(
            free,
            &snap.skin_now,
            snap.cloth.as_ref().map(|c| c.0.as_slice()),
        ),
    );
    let (t, name) = (snap.t, &scene.name);
    let skin = (snap.skin_now.as_slice(), skin_tris);
    if let Some((cx, pressure)) = &snap.cloth {
        garment_picture(
            &view,
            skin,
            (cx, cloth_tris),
            &format!("{name}: garment on body, t = {t:.2} s"),
            o.join(format!("garment_t{t:.2}.png")),
        )?;
        pressure_picture(
            &view,
            skin,
            pressure,
            &|peak| format!("{name}: contact pressure, t = {t:.2} s, peak {peak} kPa"),
            o.join(format!("pressure_t{t:.2}.png")),
        )?;
    }
    displacement_picture(
        &view,
        skin,
        &snap.disp,
        &format!("{name}: skin displacement, t = {t:.2} s"),
        o.join(format!("displacement_t{t:.2}.png")),
    )
}

/// The frames a run kept for the animation: skin and garment positions at `times`, s.
#[derive(Clone, Debug, Default)]
pub(crate) struct Frames {
    /// Skin surface positions per frame.
    pub skin: Vec<Vec<DVec3>>,
    /// Garment positions per frame.
    pub cloth: Vec<Vec<DVec3>>,
    /// Time of each frame, s.
    pub times: Vec<f64>,
}

/// The same garment on the rigid body (`compare_rigid` scenes), beside the soft-tissue run.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RigidComparison<'a> {
    /// Final garment positions of the rigid-body run.
    pub cloth_x: &'a [DVec3],
    /// Per garment vertex of the soft-tissue run, its depth below the unloaded skin, m.
    pub sink: &'a [f64],
    /// The rest (unloaded) skin surface.
    pub skin_rest: &'a [DVec3],
}

/// Everything one run writes into its output directory.
#[derive(Clone, Copy)]
pub(crate) struct OutputSet<'a> {
    /// The scene that ran (name, camera).
    pub scene: &'a Scene,
    /// The run's report (`report.json`).
    pub report: &'a Report,
    /// The tissue at the end.
    pub skin: &'a SkinBody,
    /// The garment at the end (none for a bare figure).
    pub cloth: Option<&'a Cloth>,
    /// The skin surface at the end.
    pub skin_now: &'a [DVec3],
    /// The skin surface triangles.
    pub skin_tris: &'a [[u32; 3]],
    /// Per skin vertex, its displacement from rest along the rest normal, m.
    pub disp: &'a [f64],
    /// Per skin triangle, the contact pressure averaged over the last steps, Pa.
    pub pressure: &'a [f64],
    /// The animation frames.
    pub frames: &'a Frames,
    /// Rigid-body run (titles) and whether to write pictures and the animation.
    pub no_skin: bool,
    /// Write only `report.json` and `tissue.vtu`.
    pub no_pictures: bool,
    /// The rigid-body comparison, when the scene asks for it.
    pub rigid: Option<RigidComparison<'a>>,
}

impl OutputSet<'_> {
    /// Writes the set into the directory `o` (which exists).
    pub(crate) fn write(&self, o: &Path) -> Result<()> {
        let &OutputSet {
            scene,
            report,
            skin,
            cloth,
            skin_now,
            skin_tris,
            disp,
            pressure,
            frames,
            no_skin,
            no_pictures,
            rigid,
        } = self;
        report.write_json(&o.join("report.json"))?;
        // tissue VTU: per-tet volume ratio, per-vertex displacement
        let ratios = skin.tet_volume_ratios();
        let dispv: Vec<DVec3> = skin
            .x
            .iter()
            .zip(&skin.mesh.positions)
            .map(|(a, b)| *a - *b)
            .collect();
        write_atomic(&o.join("tissue.vtu"), |w| {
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
                .write_to(&mut *w)
        })?;
        if no_pictures {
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
        let view = view_for(
            scene,
            &focus_points(
                &free_skin_vertices(skin),
                skin_now,
                cloth.map(|c| c.x.as_slice()),
            ),
        );
        let title = |what: &str| {
            format!(
                "{}: {}{}",
                scene.name,
                what,
                if no_skin { " (rigid body)" } else { "" }
            )
        };
        let skin_mesh = (skin_now, skin_tris);
        // 1. garment on body
        if let Some(cloth) = cloth {
            garment_picture(
                &view,
                skin_mesh,
                (&cloth.x, &cloth.triangles),
                &title("garment on body"),
                o.join("garment.png"),
            )?;
        }
        // 2. displacement map (skin only)
        displacement_picture(
            &view,
            skin_mesh,
            disp,
            &title("skin displacement"),
            o.join("displacement.png"),
        )?;
        let Some(cloth) = cloth else {
            // a bare figure: no contact, no garment; the animation is the body alone
            let glb = GlbAnimation::new(&frames.times)
                .mesh(GlbMesh {
                    name: "skin",
                    triangles: skin_tris,
                    frames: &frames.skin,
                    colour: Some([0.85, 0.55, 0.42, 1.0]),
                })
                .max_frames(60);
            write_atomic(&o.join("animation.glb"), |w| glb.write_to(w))?;
            return Ok(());
        };
        // 3. pressure map
        pressure_picture(
            &view,
            skin_mesh,
            pressure,
            &|peak| title(&format!("contact pressure, peak {peak} kPa")),
            o.join("pressure.png"),
        )?;
        // 4. garment strain map
        let strain: Vec<f64> = cloth
            .triangle_strains()
            .iter()
            .map(|s| s[0].abs().max(s[1].abs()).max(s[2].abs()))
            .collect();
        // Colour scale up to the 99th percentile (as the pressure map), the title gives the peak:
        // one crumpled triangle (a cup edge under a nipple) must not wash the map out.
        let speak = strain.iter().fold(0.0f64, |m, s| m.max(*s));
        let smax = percentile(&strain, 0.99).max(1e-4);
        save_picture(
            &view,
            vec![
                MeshLayer::new(skin_now, skin_tris, Colouring::Uniform(SKIN_COLOUR)),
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
        if let Some(RigidComparison {
            cloth_x: rigid_x,
            sink,
            skin_rest,
        }) = rigid
        {
            write_atomic(&o.join("garment_rigid.obj"), |w| {
                snug_output::write_obj_to(w, rigid_x, &cloth.triangles, None)
            })?;
            save_picture(
                &view,
                vec![
                    MeshLayer::new(skin_rest, skin_tris, Colouring::Uniform(SKIN_COLOUR)),
                    MeshLayer::new(rigid_x, &cloth.triangles, Colouring::Uniform(CLOTH_COLOUR)),
                ],
                None,
                &format!("{}: garment on the rigid body", scene.name),
                o.join("garment_rigid.png"),
            )?;
            let top = sink.iter().fold(1e-4f64, |m, s| m.max(*s));
            save_picture(
                &view,
                vec![
                    MeshLayer::new(skin_now, skin_tris, Colouring::Uniform(SKIN_COLOUR)),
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
        let glb = GlbAnimation::new(&frames.times)
            .mesh(GlbMesh {
                name: "skin",
                triangles: skin_tris,
                frames: &frames.skin,
                colour: Some([0.85, 0.55, 0.42, 1.0]),
            })
            .mesh(GlbMesh {
                name: "garment 0",
                triangles: &cloth.triangles,
                frames: &frames.cloth,
                colour: Some([0.05, 0.15, 0.6, 1.0]),
            })
            .max_frames(60);
        write_atomic(&o.join("animation.glb"), |w| glb.write_to(w))
    }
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
}
