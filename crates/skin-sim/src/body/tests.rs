//! Tests of the tissue engine's build, assembly and step.

use super::*;
use crate::assembly::RowInputs;
use crate::bulge::BulgeUpdate;
use crate::layers::{TetLayerBuilder, TubeParams};
use snug_numerics::sparse::BlockPattern;
use std::sync::Arc;

/// A small tube arm of the default tissue.
fn tube_body(segments_around: usize, segments_along: usize) -> (SkinBody, Vec<u32>) {
    let targets = TubeParams {
        segments_around,
        segments_along,
        ..TubeParams::default()
    }
    .targets()
    .expect("tube");
    let mesh = TetLayerBuilder::new(targets).build().expect("mesh");
    let body = SkinBody::new(mesh, TissueMaterial::default()).expect("body");
    let ids = body.skin_vertex_ids();
    (body, ids)
}

/// Pushes the skin vertices `ids` within 3 cm of height 0.15 m towards the axis (0.5 N).
fn squeeze(body: &mut SkinBody, ids: &[u32]) {
    press(body, ids, 0.03, 0.5);
}

/// Pushes the skin vertices `ids` within `half_width` of height 0.15 m towards the axis
/// with `load` newtons each.
fn press(body: &mut SkinBody, ids: &[u32], half_width: f64, load: f64) {
    for &i in ids {
        let p = body.x[i as usize];
        if (p.y - 0.15).abs() < half_width {
            body.external_force[i as usize] = -load * DVec3::new(p.x, 0.0, p.z).normalize_or_zero();
        }
    }
}

/// A load the tissue cannot carry (5 N per skin vertex on a band, about 85 kPa, ten times
/// the skin bench's squeeze) crushes it through its layers: the step that leaves a tet
/// inverted after the constraint is an error naming the tet, not a silent result. The
/// bench's load is not.
#[test]
fn a_crushing_load_is_an_error_naming_an_inverted_tet() {
    let (mut body, ids) = tube_body(32, 24);
    let mut crushed = None;
    for _ in 0..180 {
        press(&mut body, &ids, 0.015, 5.0);
        match body.step(1.0 / 60.0) {
            Ok(_) => {}
            Err(e) => {
                crushed = Some(e);
                break;
            }
        }
    }
    match crushed {
        Some(SkinError::Crushed {
            count, tet, ratio, ..
        }) => {
            assert!(count > 0 && ratio <= 0.0, "{count} {ratio}");
            assert!(body.tet_volume_ratios()[tet] <= 0.0);
        }
        other => panic!("expected a crushed tissue, got {other:?}"),
    }
    let (mut body, ids) = tube_body(32, 24);
    for _ in 0..60 {
        squeeze(&mut body, &ids);
        body.step(1.0 / 60.0)
            .expect("the bench's squeeze is carried");
    }
}

/// A few squeezed steps of a small arm on a pool of `threads` rayon threads.
#[cfg(feature = "parallel")]
fn run(threads: usize, elasticity: crate::Elasticity) -> (Vec<DVec3>, Vec<DVec3>) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    pool.install(|| {
        let (body, ids) = tube_body(32, 24);
        let material = TissueMaterial {
            elasticity,
            ..TissueMaterial::default()
        };
        let mut body = SkinBody::new(body.mesh, material).expect("body");
        for _ in 0..4 {
            squeeze(&mut body, &ids);
            body.step(1.0 / 60.0).expect("step");
        }
        (body.x, body.v)
    })
}

/// The bulge weights kept from the last step (deformed set unchanged), patched around the
/// vertices that joined or left the deformed set, and searched afresh are the same
/// numbers, over steps where the deformed set grows, stays and shrinks (the band is
/// released half way); each kind of update happens.
#[test]
fn kept_bulge_weights_equal_a_fresh_search() {
    let (mut body, ids) = tube_body(24, 16);
    let mut counts = [0usize; 3];
    for step in 0..40 {
        body.external_force.fill(DVec3::ZERO);
        if step < 20 {
            squeeze(&mut body, &ids);
        }
        // at this step's positions: the weights kept across steps, then a fresh search
        let how = body.update_bulge_weights();
        counts[how as usize] += 1;
        let kept: Vec<u64> = body.bulge_weights().iter().map(|w| w.to_bits()).collect();
        let mut fresh = body.bulge.clone();
        fresh.forget();
        assert_eq!(fresh.update(&body.seeds_now), BulgeUpdate::Searched);
        let fresh: Vec<u64> = fresh.weights().iter().map(|w| w.to_bits()).collect();
        assert_eq!(kept, fresh, "step {step} ({how:?})");
        body.step(1.0 / 60.0).expect("step");
    }
    // Kept, Patched, Searched (the first call always searches)
    assert!(
        counts[0] > 0 && counts[1] > 0 && counts[2] > 1,
        "{counts:?}"
    );
}

/// The parallel assembly equals a plain serial loop over the elements through
/// `ImplicitSystem`'s `add_*` methods: free rows' blocks and right-hand side to 1e-12 of
/// their scale, constrained rows their mass block only. On a tube with an active region,
/// moving, perturbed, under gravity, external forces and the whole-object volume force,
/// with one edge collapsed to a point, over a system poisoned with NaN.
#[test]
fn assembly_matches_a_plain_element_loop() {
    assembly_matches_a_plain_element_loop_with(crate::Elasticity::Springs);
}

/// As [`assembly_matches_a_plain_element_loop`] with the finite-element tets and the nodal
/// volumes (their reference: [`crate::fem`]'s kernels), and with the finite-element tets and
/// the per-tet volume force.
#[test]
fn finite_element_assembly_matches_a_plain_element_loop() {
    assembly_matches_a_plain_element_loop_with(crate::Elasticity::FINITE_ELEMENT);
    assembly_matches_a_plain_element_loop_with(crate::Elasticity::FiniteElement {
        poisson_ratio: 0.3,
        nodal_volume: false,
    });
}

fn assembly_matches_a_plain_element_loop_with(elasticity: crate::Elasticity) {
    use crate::fem::{
        block, corotated_kernel, deformation_gradient, nodal_volume_forces, nodal_volume_gradients,
        polar_rotation,
    };
    use crate::forces::{edge_kernel, outer, tet_volume_force_gradient};
    use crate::layers::Region;
    let targets = TubeParams {
        segments_around: 24,
        segments_along: 16,
        ..TubeParams::default()
    }
    .targets()
    .expect("tube");
    let mesh = TetLayerBuilder::new(targets)
        .region(Region::Sphere {
            centre: [0.0, 0.15, 0.04],
            radius: 0.08,
        })
        .build()
        .expect("mesh");
    let material = TissueMaterial {
        gravity: true,
        elasticity,
        ..TissueMaterial::default()
    };
    let mut body = SkinBody::new(mesh, material).expect("body");
    for (i, (x, v)) in body.x.iter_mut().zip(body.v.iter_mut()).enumerate() {
        let w = ((i * 7919) % 13) as f64 / 13.0 - 0.5;
        *x += DVec3::new(0.002 * w, -0.001 * w, 0.0015 * w);
        *v = DVec3::new(0.03 * w, 0.01, -0.02 * w);
        body.external_force[i] = DVec3::new(0.0, 0.1 * w, 0.05);
    }
    body.external_force[0] = DVec3::new(0.3, 0.0, 0.0);
    // one edge of two free ends collapsed to a point: no force and no block of its own
    let free = |g: u32| {
        body.dofs
            .iter()
            .position(|&d| d == g)
            .is_some_and(|l| !body.constrained[l])
    };
    let collapsed = body
        .mesh
        .tets
        .iter()
        .map(|t| [t[0], t[1]])
        .find(|e| free(e[0]) && free(e[1]))
        .expect("an edge of two free vertices");
    body.x[collapsed[1] as usize] = body.x[collapsed[0] as usize];
    let h = 1.0 / 60.0;
    body.global_volume_forces(h);
    // every block is written: none is left from before (the rows are not cleared first)
    let springs = elasticity == crate::Elasticity::Springs;
    assert_eq!(
        body.assembly.edges_cover(),
        springs,
        "the rows skip their clearing"
    );
    body.system
        .matrix
        .blocks
        .fill(DMat3::from_cols_array(&[f64::NAN; 9]));
    body.assemble(h);
    // the reference
    let m = &body.material;
    let pattern = body.system.pattern().clone();
    let mut sys = ImplicitSystem::new(pattern.clone());
    sys.begin(h, &body.local_mass);
    let local = {
        let mut l = vec![NONE; body.x.len()];
        for (k, &g) in body.dofs.iter().enumerate() {
            l[g as usize] = k as u32;
        }
        l
    };
    let slot = |a: usize, b: usize| pattern.slot(a as u32, b as u32).expect("slot");
    let gravity = DVec3::new(0.0, -9.81, 0.0);
    for (l, &g) in body.dofs.iter().enumerate() {
        let g = g as usize;
        let mass = body.local_mass[l];
        sys.add_dfdv(slot(l, l), -m.global_damping * mass * DMat3::IDENTITY);
        sys.add_force(
            l,
            mass * gravity - m.global_damping * mass * body.v[g]
                + body.external_force[g]
                + body.grad[g],
        );
    }
    let (edges, tets) = body.assembly.elements();
    for e in edges {
        let (i, j) = (e.v[0] as usize, e.v[1] as usize);
        let (f, k, d) = edge_kernel(
            body.x[i],
            body.x[j],
            body.v[i],
            body.v[j],
            e.rest,
            e.k,
            m.edge_damping * e.k,
        );
        for (a, b, sign) in [(i, j, 1.0), (j, i, -1.0)] {
            let (la, lb) = (local[a] as usize, local[b] as usize);
            sys.add_force(la, sign * f);
            sys.add_dfdx(la, slot(la, la), k, body.v[a]);
            sys.add_dfdx(la, slot(la, lb), -k, body.v[b]);
            sys.add_dfdv(slot(la, la), d);
            sys.add_dfdv(slot(la, lb), -d);
        }
    }
    for t in tets.iter().filter(|t| t.k != 0.0) {
        let p = t.v.map(|i| body.x[i as usize]);
        let vel = t.v.map(|i| body.v[i as usize]);
        let (f, g) = tet_volume_force_gradient(&p, &vel, t.rest, t.k, m.volume_damping * t.k);
        let s = -t.k / (t.rest * t.rest);
        for a in 0..4 {
            let la = local[t.v[a] as usize] as usize;
            sys.add_force(la, f[a]);
            for b in 0..4 {
                let lb = local[t.v[b] as usize] as usize;
                let kab = s * outer(g[a], g[b]);
                sys.add_dfdx(la, slot(la, lb), kab, vel[b]);
                sys.add_dfdv(slot(la, lb), m.volume_damping * kab);
            }
        }
    }
    let (fe_tets, nodes, all_tets) = body.assembly.finite_elements();
    for t in fe_tets {
        let p = t.v.map(|i| body.x[i as usize]);
        let vel = t.v.map(|i| body.v[i as usize]);
        let fm = deformation_gradient(&p, &t.beta);
        let rot = DMat3::from_quat(polar_rotation(
            fm,
            glam::DQuat::IDENTITY,
            crate::fem::ASSEMBLY_ROTATION_TOLERANCE,
        ));
        let (f, k) = corotated_kernel(fm, rot, &t.beta, t.mu_v0);
        for a in 0..4 {
            let la = local[t.v[a] as usize] as usize;
            sys.add_force(la, f[a]);
            for b in 0..4 {
                let lb = local[t.v[b] as usize] as usize;
                let kab = block(&k, a, b);
                // Rayleigh damping with the edge damping's fraction
                sys.add_force(la, m.edge_damping * kab * vel[b]);
                sys.add_dfdx(la, slot(la, lb), kab, vel[b]);
                sys.add_dfdv(slot(la, lb), m.edge_damping * kab);
            }
        }
    }
    if !nodes.is_empty() {
        let n = body.x.len();
        let (mut rest, mut k) = (vec![0.0; n], vec![0.0; n]);
        for nd in nodes {
            rest[nd.vertex as usize] = nd.rest;
            k[nd.vertex as usize] = nd.k;
        }
        let f = nodal_volume_forces(&body.x, &body.v, all_tets, &rest, &k, m.volume_damping);
        for (l, &g) in body.dofs.iter().enumerate() {
            sys.add_force(l, f[g as usize]);
        }
        for (v, grad) in nodal_volume_gradients(&body.x, all_tets).iter().enumerate() {
            if k[v] <= 0.0 {
                continue;
            }
            let s = -k[v] / (rest[v] * rest[v]);
            for &(a, ga) in grad {
                let la = local[a] as usize;
                for &(b, gb) in grad {
                    let lb = local[b] as usize;
                    let kab = s * outer(ga, gb);
                    sys.add_dfdx(la, slot(la, lb), kab, body.v[b]);
                    sys.add_dfdv(slot(la, lb), m.volume_damping * kab);
                }
            }
        }
    }
    // (infinite for a block with a NaN: a slot left unwritten keeps the poison)
    let max_abs = |m: &DMat3| {
        m.to_cols_array().iter().fold(0.0f64, |a, x| {
            if x.is_nan() {
                f64::INFINITY
            } else {
                a.max(x.abs())
            }
        })
    };
    let scale = sys.matrix.blocks.iter().map(max_abs).fold(0.0, f64::max);
    let rscale = sys.rhs.iter().map(|r| r.length()).fold(0.0, f64::max);
    let (mut free, mut fixed) = (0, 0);
    for l in 0..body.dofs.len() {
        let (lo, hi) = pattern.row_range(l);
        if body.constrained[l] {
            fixed += 1;
            for s in lo..hi {
                let expect = if s == pattern.diag_slot(l) {
                    let mass = body.local_mass[l];
                    DMat3::from_diagonal(DVec3::splat(mass + h * m.global_damping * mass))
                } else {
                    DMat3::ZERO
                };
                assert!(max_abs(&(body.system.matrix.blocks[s] - expect)) <= 1e-12 * scale);
            }
            assert_eq!(body.system.rhs[l], DVec3::ZERO);
            continue;
        }
        free += 1;
        // relative to the row's own largest block (rows differ in scale by layer and mass)
        let row_scale = (lo..hi)
            .map(|s| max_abs(&sys.matrix.blocks[s]))
            .fold(0.0, f64::max);
        for s in lo..hi {
            let d = max_abs(&(body.system.matrix.blocks[s] - sys.matrix.blocks[s]));
            assert!(
                d <= 1e-12 * row_scale,
                "row {l} slot {s}: {d:e} of {row_scale:e}"
            );
        }
        let d = (body.system.rhs[l] - sys.rhs[l]).length();
        assert!(d <= 1e-12 * rscale, "rhs {l}: {d:e} of {rscale:e}");
    }
    assert!(
        free > 100 && fixed > 100,
        "{free} free, {fixed} constrained rows"
    );
    // exactly symmetric between free rows, bit for bit
    for l in (0..body.dofs.len()).filter(|&l| !body.constrained[l]) {
        let (lo, hi) = pattern.row_range(l);
        for s in lo..hi {
            let c = pattern.col(s);
            if body.constrained[c as usize] {
                continue;
            }
            let t = slot(c as usize, l);
            assert_eq!(
                body.system.matrix.blocks[s]
                    .to_cols_array()
                    .map(f64::to_bits),
                body.system.matrix.blocks[t]
                    .transpose()
                    .to_cols_array()
                    .map(f64::to_bits),
                "blocks ({l}, {c}) and ({c}, {l})"
            );
        }
    }
}

/// A pattern with a slot no edge covers (here an extra pair of two free rows): the rows
/// are cleared before they are summed, so the extra slot is zero and every other block
/// is the covering assembly's, bit for bit, even over a poisoned system.
#[test]
fn assembly_clears_rows_whose_slots_edges_do_not_cover() {
    let (mut body, ids) = tube_body(16, 12);
    body.material.gravity = false;
    squeeze(&mut body, &ids);
    let h = 1.0 / 60.0;
    body.global_volume_forces(h);
    body.assemble(h);
    let pattern = body.system.pattern().clone();
    let n = pattern.n();
    let (a, b) = (0..n as u32)
        .flat_map(|a| (0..n as u32).map(move |b| (a, b)))
        .find(|&(a, b)| {
            a < b
                && !body.constrained[a as usize]
                && !body.constrained[b as usize]
                && pattern.slot(a, b).is_none()
        })
        .expect("two free rows not coupled");
    let mut pairs = vec![(a, b)];
    for r in 0..n {
        let (lo, hi) = pattern.row_range(r);
        pairs.extend((lo..hi).map(|s| (r as u32, pattern.col(s))));
    }
    let wide = Arc::new(BlockPattern::symmetric(n, pairs));
    let mut local = vec![NONE; body.x.len()];
    for (k, &g) in body.dofs.iter().enumerate() {
        local[g as usize] = k as u32;
    }
    let (edges, tets) = body.assembly.elements();
    let mut assembly = Assembly::new(
        &wide,
        &local,
        &body.constrained,
        edges.to_vec(),
        tets.to_vec(),
        (Vec::new(), Vec::new()),
    );
    assert!(!assembly.edges_cover());
    let mut sys = ImplicitSystem::new(wide.clone());
    sys.matrix
        .blocks
        .fill(DMat3::from_diagonal(DVec3::splat(f64::NAN)));
    let m = &body.material;
    assert!(!m.gravity, "the inputs below leave gravity out");
    let inputs = RowInputs {
        dofs: &body.dofs,
        mass: &body.local_mass,
        x: &body.x,
        v: &body.v,
        external: &body.external_force,
        grad: &body.grad,
        gravity: DVec3::ZERO,
        global_damping: m.global_damping,
        edge_damping: m.edge_damping,
        volume_damping: m.volume_damping,
    };
    sys.set_step_size(h);
    assembly.assemble(&mut sys, h, &inputs);
    // `+ 0` maps −0 to +0: a block one assembly wrote as −a and the other as 0 − a
    let bits = |m: DMat3| (m + DMat3::ZERO).to_cols_array().map(f64::to_bits);
    for r in 0..n {
        let (lo, hi) = wide.row_range(r);
        for s in lo..hi {
            let c = wide.col(s);
            let got = sys.matrix.blocks[s];
            match pattern.slot(r as u32, c) {
                Some(t) => assert_eq!(
                    bits(got),
                    bits(body.system.matrix.blocks[t]),
                    "row {r} column {c}"
                ),
                None => assert_eq!(got, DMat3::ZERO, "the extra slot ({r}, {c})"),
            }
        }
        assert_eq!(sys.rhs[r], body.system.rhs[r], "right-hand side {r}");
    }
}

#[cfg(feature = "parallel")]
#[test]
fn step_is_bit_identical_with_one_or_two_threads() {
    for elasticity in [
        crate::Elasticity::Springs,
        crate::Elasticity::FINITE_ELEMENT,
    ] {
        let (x1, v1) = run(1, elasticity);
        let (x2, v2) = run(2, elasticity);
        assert!(x1.len() > 2048, "large enough for the parallel paths");
        for i in 0..x1.len() {
            assert_eq!(
                x1[i].to_array().map(f64::to_bits),
                x2[i].to_array().map(f64::to_bits),
                "{elasticity:?}"
            );
            assert_eq!(
                v1[i].to_array().map(f64::to_bits),
                v2[i].to_array().map(f64::to_bits),
                "{elasticity:?}"
            );
        }
    }
}
