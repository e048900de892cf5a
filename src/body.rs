//! The soft-tissue body of a scene: building it, and reading its skin surface.

use crate::input::read_mesh;
use crate::motion::{FigureMotion, bone_vertices, extend_weights, load_rig};
use crate::scene::{BodyShape, Scene, SolverSpec};
use anyhow::{Context, Result};
use glam::DVec3;
use skin_sim::layers::MorphTargets;
use skin_sim::orientation::check_orientation;
use skin_sim::{Region, SkinBody, TetLayerBuilder};
use snug_numerics::implicit::LinearSolver;
use snug_rig::Rig;

/// Builds the soft-tissue body of a scene.
pub fn build_body(scene: &Scene) -> Result<SkinBody> {
    Ok(build_figure(scene)?.0)
}

/// Builds the soft-tissue body of a scene and, when the scene has a motion, the figure's
/// motion bound to its rig.
pub fn build_figure(scene: &Scene) -> Result<(SkinBody, Option<FigureMotion>)> {
    let (mut targets, mut rig, mut region) = surfaces(scene)?;
    for _ in 0..scene.body.refine {
        let (finer, added) = targets.refine(&region);
        region = region.with_midpoints(&added);
        if let Some(r) = rig.as_mut() {
            extend_weights(&mut r.weights, &added);
        }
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
    if scene.body.solver == SolverSpec::Cholesky {
        body.set_solver(skin_sim::SkinSolverParams {
            linear: LinearSolver::Cholesky,
            ..skin_sim::SkinSolverParams::default()
        });
    }
    let motion = match (&scene.motion, rig) {
        (Some(spec), Some(rig)) => Some(FigureMotion::new(spec, rig, &body.mesh)?),
        _ => None,
    };
    Ok((body, motion))
}

/// The rest skin surface of `body` (positions of its skin vertices) and its triangles.
pub(crate) fn rest_skin(body: &SkinBody) -> (Vec<DVec3>, &[[u32; 3]]) {
    (
        skin_surface(body, &body.mesh.positions),
        body.skin_triangles(),
    )
}

/// The positions `x` of `body`'s skin vertices, in skin-vertex order.
pub(crate) fn skin_surface(body: &SkinBody, x: &[DVec3]) -> Vec<DVec3> {
    body.skin_vertex_ids()
        .iter()
        .map(|&i| x[i as usize])
        .collect()
}

/// The body's unrefined surfaces (the morph targets, read and checked), its rig and its
/// resolved active region: what [`build_figure`] refines and builds the tets from, and what
/// [`crate::memory::estimate`] counts.
pub(crate) fn surfaces(scene: &Scene) -> Result<(MorphTargets, Option<Rig>, Region)> {
    let targets = match &scene.body.shape {
        BodyShape::Tube(p) => p.targets().context("in `body.shape`")?,
        BodyShape::MorphTargets {
            skeleton,
            muscle,
            skin,
        } => {
            let t = MorphTargets {
                skeleton: read_mesh(skeleton).context("in `body.shape`")?,
                muscle: read_mesh(muscle).context("in `body.shape`")?,
                skin: read_mesh(skin).context("in `body.shape`")?,
                anchored: Vec::new(),
            };
            // an inside-out or open file is named before the targets are compared
            for (m, p) in [
                (&t.skeleton, skeleton),
                (&t.muscle, muscle),
                (&t.skin, skin),
            ] {
                check_orientation(m, p).context("in `body.shape`")?;
            }
            t.check_topology([skeleton, muscle, skin].map(|p| p.to_path_buf()))
                .context("in `body.shape`")?;
            t
        }
    };
    let rig = match &scene.body.rig {
        Some(p) => Some(load_rig(p, targets.skin.positions.len()).context("in `body.rig`")?),
        None => None,
    };
    let region = scene
        .body
        .region
        .resolve(&mut |names| match &rig {
            Some(r) => bone_vertices(
                r,
                names,
                scene.body.bone_margin,
                &targets.skin.positions,
                &targets.skin.triangles,
            ),
            None => anyhow::bail!("a `Bones` region needs `body.rig`"),
        })
        .context("in `body.region`")?;
    Ok((targets, rig, region))
}
