//! The cloth bench garment, shared by `benches/cloth_step.rs` and `examples/step_profile.rs`:
//! a cotton skirt (tube 0.9 → 1.1 m, 0.5 m long) pinned at its suggested waist points.

use cloth_sim::garments::{self, Placement, TubeSize};
use cloth_sim::{Cloth, ClothBuilder, ClothParams, Fabric, LinearSolver};

/// The bench skirt at `resolution` (m; 0.0165 ≈ 2,176 vertices, 0.0074 ≈ 10,350), solved by
/// `solver`, not yet stepped.
pub fn bench_skirt(resolution: f64, solver: LinearSolver) -> Cloth {
    let size = TubeSize {
        top_circumference: 0.9,
        bottom_circumference: 1.1,
        length: 0.5,
    };
    let g = garments::tube(size, resolution, Placement::default()).expect("tube");
    let params = ClothParams {
        solver,
        air_drag: 1.0,
        ..Default::default()
    };
    ClothBuilder::new(g, Fabric::preset("cotton").expect("cotton"))
        .params(params)
        .pin_suggested()
        .build()
        .expect("build")
}
