//! The soft-tissue body of a scene: building it, and reading its skin surface.

use crate::scene::{BodyShape, Scene, SolverSpec};
use anyhow::{Context, Result};
use glam::DVec3;
use skin_sim::layers::MorphTargets;
use skin_sim::{SkinBody, TetLayerBuilder};
use snug_numerics::implicit::LinearSolver;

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
