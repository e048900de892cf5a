//! Garments on their own: sewing, sizes, fit-in, fabric behaviour and the generators.

use cloth_sim::garments::{self, BraSize, Placement, TrousersSize, TubeSize};
use cloth_sim::{Cloth, ClothBuilder, ClothParams, Damping, Fabric, FitIn};
use glam::DVec3;
use std::f64::consts::{PI, TAU};

fn ring_length(c: &Cloth, ring: &[u32]) -> f64 {
    ring.windows(2)
        .map(|w| c.x[w[0] as usize].distance(c.x[w[1] as usize]))
        .sum()
}

fn rest_ring_length(c: &Cloth, ring: &[u32]) -> f64 {
    ring.windows(2)
        .map(|w| c.rest_edge_length(w[0], w[1]).expect("edge"))
        .sum()
}

#[test]
fn sewn_tube_closes_its_seam() {
    let size = TubeSize {
        top_circumference: 0.7,
        bottom_circumference: 0.9,
        length: 0.4,
    };
    let mut g = garments::tube(size, 0.03, Placement::default()).expect("tube");
    // Open the tube: place the panel over 90 % of the circle so the seam gapes by centimetres.
    let pattern = g.pattern.clone().expect("pattern");
    for (p, uv) in g.positions.iter_mut().zip(&pattern) {
        let c = size.bottom_circumference
            + (size.top_circumference - size.bottom_circumference) * uv.y / size.length;
        let th = -PI / 2.0 + TAU * 0.9 * (uv.x / c + 0.5);
        let r = c / TAU;
        *p = DVec3::new(r * th.cos(), p.y, r * th.sin());
    }
    let gap0 = g.max_seam_gap(&g.positions);
    assert!(gap0 > 0.05, "{gap0}");
    let params = ClothParams {
        gravity: DVec3::ZERO,
        air_drag: 1.0,
        ..Default::default()
    };
    let mut c =
        Cloth::from_garment(g, Fabric::preset("jersey").expect("jersey"), params).expect("build");
    for _ in 0..120 {
        c.step(1.0 / 60.0).expect("step");
    }
    assert!(
        c.max_seam_gap() < 1e-3,
        "seam gap {} m after sewing (was {gap0})",
        c.max_seam_gap()
    );
}

fn band_cloth(size_factor: f64, fit_in: Option<FitIn>) -> (Cloth, Vec<u32>) {
    let circ = 0.6;
    let g = garments::band(circ, 0.04, 0.01, circ / TAU, Placement::default()).expect("band");
    let nu = 60; // 0.6 m / 0.01 m
    let ring: Vec<u32> = (0..=nu).collect();
    let params = ClothParams {
        gravity: DVec3::ZERO,
        size_factor,
        fit_in,
        air_drag: 1.0,
        ..Default::default()
    };
    let c = Cloth::from_garment(g, Fabric::preset("power-net").expect("power-net"), params)
        .expect("build");
    (c, ring)
}

#[test]
fn size_factor_scales_rest_circumference() {
    let (mut m, ring) = band_cloth(1.0, None);
    let (mut l, _) = band_cloth(1.08, None);
    let (cm, cl) = (rest_ring_length(&m, &ring), rest_ring_length(&l, &ring));
    assert!((cm - 0.6).abs() < 1e-9, "{cm}");
    assert!((cl / cm - 1.08).abs() < 1e-12, "{cl} / {cm}");
    // Simulated, unconstrained: the actual circumference follows.
    for _ in 0..30 {
        m.step(1.0 / 60.0).expect("step");
        l.step(1.0 / 60.0).expect("step");
    }
    let ratio = ring_length(&l, &ring) / ring_length(&m, &ring);
    assert!((ratio - 1.08).abs() < 1e-3, "{ratio}");
}

#[test]
fn fit_in_shrinks_to_true_size() {
    let fit = FitIn {
        initial_scale: 1.3,
        duration: 0.5,
    };
    let (mut c, ring) = band_cloth(1.0, Some(fit));
    let c0 = ring_length(&c, &ring);
    assert!((c0 / 0.6 - 1.3).abs() < 0.01, "starts large: {c0}");
    for _ in 0..60 {
        c.step(1.0 / 60.0).expect("step");
    }
    assert!((c.rest_scale() - 1.0).abs() < 1e-12);
    let c1 = ring_length(&c, &ring);
    assert!((c1 / 0.6 - 1.0).abs() < 0.01, "ends at true size: {c1}");
}

fn hang(fabric: Fabric) -> f64 {
    let g = garments::rectangle(0.5, 0.5, 0.025, Placement::default()).expect("rect");
    let params = ClothParams {
        air_drag: 2.0,
        ..Default::default()
    };
    let mut c = ClothBuilder::new(g, fabric)
        .params(params)
        .pin_suggested()
        .build()
        .expect("build");
    for _ in 0..240 {
        c.step(1.0 / 60.0).expect("step");
    }
    c.max_strain()
}

#[test]
fn cotton_barely_stretches_power_net_more() {
    let cotton = Fabric::preset("cotton").expect("cotton");
    let s_cotton = hang(cotton.clone());
    assert!(s_cotton < 0.05, "cotton strain {s_cotton}");
    // Same load: power-net with cotton's areal density.
    let net = Fabric {
        density: cotton.density,
        ..Fabric::preset("power-net").expect("net")
    };
    let s_net = hang(net);
    assert!(s_net > s_cotton, "power-net {s_net} vs cotton {s_cotton}");
}

#[test]
fn trousers_and_bra_simulate() {
    let pl = Placement {
        centre: DVec3::new(0.0, 1.0, 0.0),
        axis: DVec3::Y,
    };
    let t = garments::trousers(
        TrousersSize {
            waist: 0.8,
            hip: 1.0,
            thigh: 0.6,
            hem: 0.4,
            rise: 0.25,
            inseam: 0.75,
            leg_spacing: None,
            leg_splay_deg: 0.0,
        },
        0.04,
        pl,
    )
    .expect("trousers");
    let b = garments::bra(
        BraSize {
            underbust: 0.75,
            band_width: 0.05,
            cup_width: 0.15,
            cup_height: 0.12,
        },
        0.015,
        pl,
    )
    .expect("bra");
    for (g, fabric) in [(t, "denim"), (b, "power-net")] {
        // Both generators start sewn (the trousers' yoke hem lies on the legs' outer arcs and
        // the inner arcs meet between the legs); the seams must stay closed.
        let gap0 = g.max_seam_gap(&g.positions);
        assert!(gap0 < 1e-9, "{fabric}: starts open by {gap0} m");
        let params = ClothParams {
            air_drag: 1.0,
            damping: Damping::default(),
            ..Default::default()
        };
        let mut c = ClothBuilder::new(g, Fabric::preset(fabric).expect("fabric"))
            .params(params)
            .pin_suggested()
            .build()
            .expect("build");
        for _ in 0..90 {
            c.step(1.0 / 60.0).expect("step");
        }
        assert!(
            c.max_seam_gap() < 1e-3,
            "{fabric}: gap {} m after 90 steps",
            c.max_seam_gap()
        );
    }
}
