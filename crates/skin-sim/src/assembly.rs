//! Parallel, deterministic assembly of the skin's implicit-Euler system.
//!
//! Two passes, both data-parallel with rayon and neither with shared writes:
//!
//! 1. **Element kernels** ([`Assembly::eval`]): every edge and every tet evaluates its force and
//!    Jacobian into its own slot of a per-element buffer (edges: `f`, `K`, `D`; tets: the four
//!    forces, the volume gradients `∇V_a` and the Gauss–Newton scale `s`, so that
//!    `K_ab = s·∇V_a ∇V_bᵀ` and `D_ab = ζ·K_ab` are rebuilt on the fly instead of stored).
//! 2. **Gather** ([`Assembly::gather`]): each matrix slot sums its contributions in a fixed,
//!    precomputed order (a CSR list per slot built once in [`Assembly::new`]); each row then
//!    sums its forces (another CSR list per row) and its `h²·K_ij·v_j` terms. Only one slot of
//!    each pair `(i, j)`, `(j, i)` of free rows is summed: every contribution to `(j, i)` is the
//!    exact transpose of one to `(i, j)`, so the other is its transpose, bit for bit. Rows of
//!    constrained vertices (prescribed `Δv`, read by no solver) get only their mass block.
//!
//! Every sum runs in the same order whatever the number of threads, so a step is bit-identical
//! with 1 or N rayon threads. Nothing is allocated after [`Assembly::new`].

use crate::forces::{edge_kernel, outer, tet_volume_force_gradient};
use glam::{DMat3, DVec3};
use rayon::prelude::*;
use snug_numerics::implicit::ImplicitSystem;
use snug_numerics::sparse::BlockPattern;

/// Element buffers below this length are evaluated serially.
const PAR_MIN: usize = 1024;
/// Minimum items per rayon task.
const MIN_LEN: usize = 256;

/// One edge spring of the tissue: vertices (global ids), rest length, stiffness.
#[derive(Clone, Copy, Debug)]
pub(crate) struct EdgeSpring {
    pub v: [u32; 2],
    pub rest: f64,
    pub k: f64,
}

/// One tet's rest data: vertices (global ids), rest volume, stiffness `k = K·V₀` (0: inactive).
#[derive(Clone, Copy, Debug)]
pub(crate) struct TetSpring {
    pub v: [u32; 4],
    pub rest: f64,
    pub k: f64,
}

#[derive(Clone, Copy, Debug, Default)]
struct EdgeOut {
    f: DVec3,
    k: DMat3,
    d: DMat3,
}

/// What the matrix gather needs of a tet (kept apart from its forces, which only the
/// right-hand side reads, so the slot pass streams less memory).
#[derive(Clone, Copy, Debug, Default)]
struct TetJac {
    g: [DVec3; 4],
    /// Gauss–Newton scale `−k/V₀²` (0 for an inactive tet).
    s: f64,
}

/// How the gather fills a matrix slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SlotKind {
    /// Summed from its element contributions.
    Primary,
    /// Block `(i, j)` of two free rows with `i > j`: the transpose of primary slot `(j, i)`
    /// (every contribution is symmetric in that sense, so this is exact, bit for bit).
    Mirror(u32),
    /// A constrained row: its `Δv` is prescribed and no solver reads the row, so only the
    /// mass term is written (diagonal) and the rest is zero.
    Constrained,
}

/// Per-step inputs of [`Assembly::gather`] that are not element data.
pub(crate) struct RowInputs<'a> {
    /// local → global vertex
    pub dofs: &'a [u32],
    pub mass: &'a [f64],
    pub v: &'a [DVec3],
    /// external + whole-object forces, global-indexed
    pub external: &'a [DVec3],
    pub grad: &'a [DVec3],
    pub gravity: DVec3,
    pub global_damping: f64,
    pub volume_damping: f64,
}

/// Precomputed gather lists and per-element buffers (see the module docs).
#[derive(Debug)]
pub(crate) struct Assembly {
    edges: Vec<EdgeSpring>,
    tets: Vec<TetSpring>,
    edge_out: Vec<EdgeOut>,
    tet_jac: Vec<TetJac>,
    tet_f: Vec<[DVec3; 4]>,
    /// Row (local vertex) of each matrix slot.
    slot_row: Vec<u32>,
    slot_kind: Vec<SlotKind>,
    /// Edge contributions of each primary slot: `2e + off` for edge `e` (off = 1: the `−K`
    /// off-diagonal block).
    edge_ptr: Vec<u32>,
    edge_src: Vec<u32>,
    /// Tet contributions of each primary slot: `16t + 4a + b` for block `(a, b)` of tet `t`.
    tet_ptr: Vec<u32>,
    tet_src: Vec<u32>,
    /// Force contributions of each row: `2e + second` (second: the `−f` end) or `2E + 4t + a`.
    row_ptr: Vec<u32>,
    row_src: Vec<u32>,
    /// Whether a row is constrained (its right-hand side is not needed).
    row_constrained: Vec<bool>,
    /// `(mirror slot, primary slot)` pairs.
    mirrors: Vec<(u32, u32)>,
    /// `K_ijᵀ·v_i` of each primary slot with a mirror (the mirror's `K_ji·v_i`).
    kv_mirror: Vec<DVec3>,
    /// `K_ij·v_j` of each slot (summed into the right-hand side per row).
    kv: Vec<DVec3>,
}

/// Exclusive prefix sums of per-bucket `(bucket, code)` pairs, sorted stably by bucket.
fn bucket(n: usize, mut pairs: Vec<(u32, u32)>) -> (Vec<u32>, Vec<u32>) {
    pairs.sort_by_key(|p| p.0);
    let mut ptr = vec![0u32; n + 1];
    for &(b, _) in &pairs {
        ptr[b as usize + 1] += 1;
    }
    for i in 0..n {
        ptr[i + 1] += ptr[i];
    }
    (ptr, pairs.into_iter().map(|p| p.1).collect())
}

impl Assembly {
    /// Builds the gather lists. `local[g]` is the local index of global vertex `g`
    /// (`u32::MAX` if it is not a DOF); `constrained[l]` marks local rows whose `Δv` is
    /// prescribed.
    pub(crate) fn new(
        pattern: &BlockPattern,
        local: &[u32],
        constrained: &[bool],
        edges: Vec<EdgeSpring>,
        tets: Vec<TetSpring>,
    ) -> Self {
        let none = u32::MAX;
        let ne = edges.len() as u32;
        let nnz = pattern.nnz();
        let mut slot_row = vec![0u32; nnz];
        for i in 0..pattern.n() {
            let (a, b) = pattern.row_range(i);
            slot_row[a..b].fill(i as u32);
        }
        let slot_kind: Vec<SlotKind> = (0..nnz)
            .map(|s| {
                let (r, c) = (slot_row[s], pattern.col(s));
                if constrained[r as usize] {
                    SlotKind::Constrained
                } else if constrained[c as usize] || r <= c {
                    SlotKind::Primary
                } else {
                    match pattern.slot(c, r) {
                        Some(m) => SlotKind::Mirror(m as u32),
                        None => SlotKind::Primary,
                    }
                }
            })
            .collect();
        let slot = |a: u32, b: u32| -> Option<u32> {
            let (la, lb) = (local[a as usize], local[b as usize]);
            if la == none || lb == none {
                return None;
            }
            pattern
                .slot(la, lb)
                .filter(|&s| slot_kind[s] == SlotKind::Primary)
                .map(|s| s as u32)
        };
        let mut edge_pairs = Vec::with_capacity(edges.len() * 4);
        let mut tet_pairs = Vec::with_capacity(tets.len() * 16);
        let mut row_pairs = Vec::with_capacity(edges.len() * 2 + tets.len() * 4);
        for (e, ed) in edges.iter().enumerate() {
            let e = e as u32;
            let [i, j] = ed.v;
            for (a, b, off) in [(i, i, 0), (j, j, 0), (i, j, 1), (j, i, 1)] {
                if let Some(s) = slot(a, b) {
                    edge_pairs.push((s, 2 * e + off));
                }
            }
            for (end, g) in [(0, i), (1, j)] {
                if local[g as usize] != none {
                    row_pairs.push((local[g as usize], 2 * e + end));
                }
            }
        }
        for (t, tet) in tets.iter().enumerate() {
            let base = 16 * t as u32;
            for a in 0..4 {
                for b in 0..4 {
                    if let Some(s) = slot(tet.v[a], tet.v[b]) {
                        tet_pairs.push((s, base + 4 * a as u32 + b as u32));
                    }
                }
                let la = local[tet.v[a] as usize];
                if la != none {
                    row_pairs.push((la, 2 * ne + 4 * t as u32 + a as u32));
                }
            }
        }
        let (edge_ptr, edge_src) = bucket(nnz, edge_pairs);
        let (tet_ptr, tet_src) = bucket(nnz, tet_pairs);
        let (row_ptr, row_src) = bucket(pattern.n(), row_pairs);
        let mirrors = slot_kind
            .iter()
            .enumerate()
            .filter_map(|(s, k)| match k {
                SlotKind::Mirror(m) => Some((s as u32, *m)),
                _ => None,
            })
            .collect();
        Self {
            edge_out: vec![EdgeOut::default(); edges.len()],
            tet_jac: vec![TetJac::default(); tets.len()],
            tet_f: vec![[DVec3::ZERO; 4]; tets.len()],
            edges,
            tets,
            slot_row,
            slot_kind,
            edge_ptr,
            edge_src,
            tet_ptr,
            tet_src,
            row_ptr,
            row_src,
            row_constrained: constrained.to_vec(),
            mirrors,
            kv_mirror: vec![DVec3::ZERO; nnz],
            kv: vec![DVec3::ZERO; nnz],
        }
    }

    /// Pass 1: element forces and Jacobians at `(x, v)`.
    pub(crate) fn eval(
        &mut self,
        x: &[DVec3],
        v: &[DVec3],
        edge_damping: f64,
        volume_damping: f64,
    ) {
        let edge = |ed: &EdgeSpring, o: &mut EdgeOut| {
            let (i, j) = (ed.v[0] as usize, ed.v[1] as usize);
            let kd = edge_damping * ed.k;
            (o.f, o.k, o.d) = edge_kernel(x[i], x[j], v[i], v[j], ed.rest, ed.k, kd);
        };
        let tet = |t: &TetSpring, (jac, f): (&mut TetJac, &mut [DVec3; 4])| {
            if t.k == 0.0 {
                *jac = TetJac::default();
                *f = [DVec3::ZERO; 4];
                return;
            }
            let p = t.v.map(|i| x[i as usize]);
            let vel = t.v.map(|i| v[i as usize]);
            (*f, jac.g) = tet_volume_force_gradient(&p, &vel, t.rest, t.k, volume_damping * t.k);
            jac.s = -t.k / (t.rest * t.rest);
        };
        if self.edges.len() >= PAR_MIN {
            self.edges
                .par_iter()
                .zip(self.edge_out.par_iter_mut())
                .with_min_len(MIN_LEN)
                .for_each(|(e, o)| edge(e, o));
            self.tets
                .par_iter()
                .zip(self.tet_jac.par_iter_mut().zip(self.tet_f.par_iter_mut()))
                .with_min_len(MIN_LEN)
                .for_each(|(t, o)| tet(t, o));
        } else {
            self.edges
                .iter()
                .zip(self.edge_out.iter_mut())
                .for_each(|(e, o)| edge(e, o));
            self.tets
                .iter()
                .zip(self.tet_jac.iter_mut().zip(self.tet_f.iter_mut()))
                .for_each(|(t, o)| tet(t, o));
        }
    }

    /// Pass 2: `A = M − h·D − h²·K` and `b = h·(f + h·K·v)` into `sys` (which it overwrites;
    /// constrained rows get only their mass block and a zero right-hand side).
    pub(crate) fn gather(&mut self, sys: &mut ImplicitSystem, h: f64, inp: &RowInputs<'_>) {
        let (eo, tj, tf) = (&self.edge_out, &self.tet_jac, &self.tet_f);
        let (ep, es, tp, ts) = (&self.edge_ptr, &self.edge_src, &self.tet_ptr, &self.tet_src);
        let (sr, kinds) = (&self.slot_row, &self.slot_kind);
        let pattern = sys.pattern().clone();
        let cols = pattern.cols();
        let h2 = h * h;
        let zv = inp.volume_damping;
        let mass_block = |row: usize| {
            let m = inp.mass[row];
            DMat3::from_diagonal(DVec3::splat(m + h * inp.global_damping * m))
        };
        // primary slots: sum the contributions (edges, then tets, in code order); constrained
        // rows: mass block only; mirrors: below
        let primary = |s: usize, (block, (kv, kvm)): (&mut DMat3, (&mut DVec3, &mut DVec3))| {
            let row = sr[s] as usize;
            let col = cols[s] as usize;
            match kinds[s] {
                SlotKind::Primary => {}
                SlotKind::Mirror(_) => return,
                SlotKind::Constrained => {
                    *block = if col == row {
                        mass_block(row)
                    } else {
                        DMat3::ZERO
                    };
                    *kv = DVec3::ZERO;
                    return;
                }
            }
            let mut k = DMat3::ZERO;
            let mut d = DMat3::ZERO;
            let mut kt = DMat3::ZERO;
            for &code in &es[ep[s] as usize..ep[s + 1] as usize] {
                let o = &eo[(code >> 1) as usize];
                if code & 1 == 0 {
                    k += o.k;
                    d += o.d;
                } else {
                    k -= o.k;
                    d -= o.d;
                }
            }
            for &c in &ts[tp[s] as usize..tp[s + 1] as usize] {
                let o = &tj[(c >> 4) as usize];
                kt += o.s * outer(o.g[((c >> 2) & 3) as usize], o.g[(c & 3) as usize]);
            }
            let k = k + kt;
            let d = d + zv * kt;
            let mut a = -h2 * k - h * d;
            if row == col {
                a += mass_block(row);
            }
            *block = a;
            *kv = k * inp.v[inp.dofs[col] as usize];
            *kvm = k.transpose() * inp.v[inp.dofs[row] as usize];
        };
        let (blocks, kv, kvm) = (&mut sys.matrix.blocks, &mut self.kv, &mut self.kv_mirror);
        if blocks.len() >= PAR_MIN {
            blocks
                .par_iter_mut()
                .zip(kv.par_iter_mut().zip(kvm.par_iter_mut()))
                .enumerate()
                .with_min_len(MIN_LEN)
                .for_each(|(s, o)| primary(s, o));
        } else {
            blocks
                .iter_mut()
                .zip(kv.iter_mut().zip(kvm.iter_mut()))
                .enumerate()
                .for_each(|(s, o)| primary(s, o));
        }
        // mirrors: the transpose of their primary slot (a serial copy)
        for &(s, m) in &self.mirrors {
            blocks[s as usize] = blocks[m as usize].transpose();
            kv[s as usize] = kvm[m as usize];
        }
        let ne2 = 2 * self.edges.len() as u32;
        let (rp, rs, kvs, rc) = (
            &self.row_ptr,
            &self.row_src,
            &self.kv,
            &self.row_constrained,
        );
        let row_fn = |l: usize, r: &mut DVec3| {
            if rc[l] {
                *r = DVec3::ZERO;
                return;
            }
            let g = inp.dofs[l] as usize;
            let m = inp.mass[l];
            let mut f =
                m * inp.gravity - inp.global_damping * m * inp.v[g] + inp.external[g] + inp.grad[g];
            for &code in &rs[rp[l] as usize..rp[l + 1] as usize] {
                if code < ne2 {
                    let o = &eo[(code >> 1) as usize];
                    if code & 1 == 0 {
                        f += o.f;
                    } else {
                        f -= o.f;
                    }
                } else {
                    let c = code - ne2;
                    f += tf[(c >> 2) as usize][(c & 3) as usize];
                }
            }
            let (a, b) = pattern.row_range(l);
            let mut kv = DVec3::ZERO;
            for x in &kvs[a..b] {
                kv += *x;
            }
            *r = h * f + h2 * kv;
        };
        if sys.rhs.len() >= PAR_MIN {
            sys.rhs
                .par_iter_mut()
                .enumerate()
                .with_min_len(MIN_LEN)
                .for_each(|(l, r)| row_fn(l, r));
        } else {
            for (l, r) in sys.rhs.iter_mut().enumerate() {
                row_fn(l, r);
            }
        }
    }
}
