//! A 10 cm cotton patch dropped from 2 cm onto a soft-tissue slab, cloth and skin each on
//! their own thread: prints contacts, the deepest penetration and the indentation.
//!
//! `cargo run --release -p coupling --example drop`

use cloth_sim::{ClothBuilder, ClothParams, Fabric, Placement, garments};
use coupling::{ContactParams, CoupledStepper, PrismBand};
use glam::{DMat3, DVec3};
use skin_sim::{SkinBody, TetLayerBuilder, TissueMaterial};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // a 30 cm slab: skin at y = 0, muscle 1 cm and skeleton 3 cm below, border anchored
    let targets = skin_sim::layers::slab(0.3, 14, 0.01, 0.03)?;
    let skin = SkinBody::new(
        TetLayerBuilder::new(targets).build()?,
        TissueMaterial::default(),
    )?;
    let rest: Vec<f64> = skin
        .skin_vertex_ids()
        .iter()
        .map(|&i| skin.x[i as usize].y)
        .collect();

    // the patch: a vertical panel laid flat 2 cm above the slab
    let mut g = garments::rectangle(
        0.1,
        0.1,
        0.01,
        Placement {
            centre: DVec3::ZERO,
            axis: DVec3::Z,
        },
    )?;
    let lay = DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2);
    for p in &mut g.positions {
        *p = lay * *p + DVec3::Y * 0.02;
    }
    let cloth = ClothBuilder::new(g, Fabric::preset("cotton")?)
        .params(ClothParams::default())
        .build()?;

    let contact = ContactParams {
        friction: 0.5,
        thickness: 0.001,
        subdivision: 1,
        fit_in_friction: false,
        contact_constraints: true,
        static_friction: true,
    };
    let mut stepper =
        CoupledStepper::new(skin, cloth, contact, PrismBand::new(0.01, 0.02)?, false)?;
    let mut worst = 0.0f64;
    for k in 1..=90 {
        let s = stepper.step(1.0 / 60.0)?;
        worst = worst.max(s.max_penetration);
        if k % 15 == 0 {
            println!(
                "t = {:.2} s: {} contacts, normal force {:.4} N",
                k as f64 / 60.0,
                s.contacts,
                s.normal_force
            );
        }
    }
    let (skin, _cloth) = stepper.finish()?;
    let indent = skin
        .skin_vertex_ids()
        .iter()
        .zip(&rest)
        .map(|(&i, r)| r - skin.x[i as usize].y)
        .fold(0.0, f64::max);
    println!("deepest penetration over the run: {:.3} mm", 1e3 * worst);
    println!("indentation under the patch: {:.4} mm", 1e3 * indent);
    Ok(())
}
