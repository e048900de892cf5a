//! An arm squeezed by an external radial force band: prints the total tissue volume change,
//! the per-tet volume-ratio range and the outward bulge beside the band.
//!
//! `cargo run --release -p skin-sim --example squeeze`

use glam::DVec3;
use skin_sim::layers::TubeParams;
use skin_sim::{SkinBody, TetLayerBuilder, TissueMaterial};

fn main() -> Result<(), skin_sim::SkinError> {
    let targets = TubeParams::default().targets()?; // 32 × 40: the paper's 15,360-tet arm
    let mesh = TetLayerBuilder::new(targets).build()?;
    let mut body = SkinBody::new(mesh, TissueMaterial::default())?;
    let ids = body.skin_vertex_ids();
    let v0 = body.total_volume();
    // N per skin vertex, inward: 0.5 N on about 58 mm² is about 9 kPa, a firm cuff (the skin
    // bench's load; 3 N would be about 50 kPa and crush the tissue onto the bone)
    let (band_y, half_width, load) = (0.15, 0.015, 0.5);
    let mut last = skin_sim::constraint::ProjectionStats::default();
    for _ in 0..180 {
        for &i in &ids {
            let p = body.x[i as usize];
            if (p.y - band_y).abs() < half_width {
                body.external_force[i as usize] =
                    -load * DVec3::new(p.x, 0.0, p.z).normalize_or_zero();
            }
        }
        last = body.step(1.0 / 60.0)?.projection;
    }
    let ratios = body.tet_volume_ratios();
    let (lo, hi) = ratios
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(l, h), r| (l.min(*r), h.max(*r)));
    let radial = |i: u32| {
        let p = body.x[i as usize];
        let r = body.mesh.positions[i as usize];
        DVec3::new(p.x, 0.0, p.z).length() - DVec3::new(r.x, 0.0, r.z).length()
    };
    let mut squeeze = 0.0f64;
    let mut bulge = 0.0f64;
    for &i in &ids {
        let y = body.mesh.positions[i as usize].y;
        let d = radial(i);
        if (y - band_y).abs() < half_width {
            squeeze = squeeze.min(d);
        } else if (y - band_y).abs() < 4.0 * half_width {
            bulge = bulge.max(d);
        }
    }
    println!("tets: {}", body.mesh.tets.len());
    println!(
        "total tissue volume change: {:+.4} %",
        100.0 * (body.total_volume() - v0) / v0
    );
    println!("per-tet volume ratio range: [{lo:.4}, {hi:.4}]");
    println!("radial squeeze under the band: {:.3} mm", 1e3 * squeeze);
    println!("outward bulge beside the band: {:.3} mm", 1e3 * bulge);
    // under the band every tet around a vertex is compressed at once and the per-tet
    // constraints lock (docs/model.md, "Convergence"): some stay outside their range
    println!(
        "geometric constraint, last step: {} sweeps{}, {} tets left outside their ±3 % range",
        last.sweeps,
        if last.stalled { " (stalled)" } else { "" },
        last.remaining
    );
    Ok(())
}
