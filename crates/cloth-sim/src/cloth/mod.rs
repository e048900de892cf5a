//! The simulator: [`Cloth`], its state and what it holds between steps.
//!
//! One file per concern: [`builder`] validates the input and precomputes everything,
//! [`rest`] flattens the rest shapes, [`fit_in`] holds the start state and the reshaping
//! fit-in, [`topology`] the hinges, sparsity pattern and gather lists, [`linear`] the linear
//! forces' matrices, [`step`] the implicit step, [`contact`] the contact holds and
//! [`diagnostics`] what can be read off the state (strains, energies, forces).

mod builder;
mod contact;
mod diagnostics;
mod fit_in;
mod linear;
mod rest;
mod step;
mod topology;

pub use builder::ClothBuilder;
pub use contact::ContactHold;

use crate::error::ClothError;
use crate::fabric::Fabric;
use crate::forces::{Hinge, TriangleRest};
use crate::garments::seam_gap;
use crate::params::{Attachment, ClothParams};
use fit_in::Morph;
use glam::{DMat3, DVec2, DVec3};
use linear::WingCouplings;
use snug_numerics::implicit::{DirectionConstraint, ImplicitSystem};
use snug_numerics::solve::CholeskySolver;
use snug_numerics::sparse::BlockPattern;
use std::sync::Arc;

/// A simulated garment. Positions `x` and velocities `v` are public: a coupling layer may
/// write them between steps (velocity changes, position corrections), except for vertices
/// where [`Cloth::is_pinned`] is true.
#[derive(Debug)]
pub struct Cloth {
    /// Positions, m.
    pub x: Vec<DVec3>,
    /// Velocities, m/s.
    pub v: Vec<DVec3>,
    /// Lumped vertex masses, kg (density × true-size rest area / 3 per triangle).
    pub mass: Vec<f64>,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
    fabric: Fabric,
    params: ClothParams,
    time: f64,
    rest: Vec<TriangleRest>,
    rest_uv: Vec<[DVec2; 3]>,
    hinges: Vec<Hinge>,
    seams: Vec<[u32; 2]>,
    attachments: Vec<Attachment>,
    /// Per vertex: index into `attachments`, or `u32::MAX`.
    driver: Vec<u32>,
    anchor: Vec<DVec3>,
    constrained: Vec<bool>,
    pattern: Arc<BlockPattern>,
    system: ImplicitSystem,
    /// Per slot: the bending Hessian at scale 1 (scalar × I), wing couplings lumped.
    bend_l: Vec<f64>,
    /// The bending couplings left out of `bend_l`'s pattern.
    wings: WingCouplings,
    /// Per slot: the unit seam Laplacian (scalar × I).
    seam_l: Vec<f64>,
    /// Per slot: minus the lumped vertex area on the diagonal (drag).
    drag_l: Vec<f64>,
    /// Per triangle: right-hand-side contribution of its three vertices.
    tri_rhs: Vec<[DVec3; 3]>,
    /// Per triangle: its nine `−(h²K + hD)` blocks, row-major.
    tri_blocks: Vec<[DMat3; 9]>,
    /// CSR: slot → sources in `tri_blocks` (flattened).
    slot_ptr: Vec<u32>,
    slot_src: Vec<u32>,
    /// CSR: vertex → sources in `tri_rhs` (flattened).
    vert_ptr: Vec<u32>,
    vert_src: Vec<u32>,
    dv: Vec<DVec3>,
    /// The sparse Cholesky, mixed precision, ordered by AMD or nested dissection (used when
    /// `params.solver` is `Cholesky`).
    cholesky: Option<CholeskySolver>,
    /// Contact holds for the next step only (see [`Cloth::set_contact_constraints`]).
    contacts: Vec<DirectionConstraint>,
    /// Forces of the last step's holds.
    contact_forces: Vec<(u32, DVec3)>,
    /// A reshaping fit-in: per triangle the corners it starts from and goes to, and the
    /// progress last applied to `rest`.
    morph: Option<Morph>,
}

impl Cloth {
    /// Simulation time, s.
    #[must_use]
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The gravity acting now, m/s²: [`ClothParams::gravity`], or zero during the fit-in
    /// phase unless [`ClothParams::fit_in_gravity`].
    #[must_use]
    pub fn gravity_now(&self) -> DVec3 {
        let fitting = self.params.fit_in.is_some_and(|f| self.time < f.duration);
        if fitting && !self.params.fit_in_gravity {
            DVec3::ZERO
        } else {
            self.params.gravity
        }
    }

    /// The fabric's thickness, m.
    #[must_use]
    pub fn thickness(&self) -> f64 {
        self.fabric.thickness
    }

    /// The fabric.
    #[must_use]
    pub fn fabric(&self) -> &Fabric {
        &self.fabric
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &ClothParams {
        &self.params
    }

    /// Number of vertices.
    #[must_use]
    pub fn vertex_count(&self) -> usize {
        self.x.len()
    }

    /// True if vertex `i` is pinned or handle-driven (a coupling layer must not move it);
    /// false for free vertices and out-of-range indices.
    #[must_use]
    pub fn is_pinned(&self, i: usize) -> bool {
        self.constrained.get(i).copied().unwrap_or(false)
    }

    /// The attachment that holds vertex `i` (a pin: [`crate::Motion::Fixed`]; a handle:
    /// another motion), or none for a free vertex or an index out of range.
    #[must_use]
    pub fn attachment_of(&self, i: usize) -> Option<&Attachment> {
        let d = *self.driver.get(i)?;
        self.attachments.get(d as usize)
    }

    /// The seam vertex pairs.
    #[must_use]
    pub fn seams(&self) -> &[[u32; 2]] {
        &self.seams
    }

    /// Largest distance between the two vertices of a seam, m.
    #[must_use]
    pub fn max_seam_gap(&self) -> f64 {
        seam_gap(&self.seams, &self.x)
    }

    /// Rest scale now (size factor × fit-in ramp).
    #[must_use]
    pub fn rest_scale(&self) -> f64 {
        self.params.rest_scale(self.time)
    }

    /// Current rest length of the mesh edge `(a, b)`, m; `None` if no triangle has that edge.
    #[must_use]
    pub fn rest_edge_length(&self, a: u32, b: u32) -> Option<f64> {
        let s = self.rest_scale();
        self.triangles
            .iter()
            .zip(&self.rest_uv)
            .find_map(|(t, uv)| {
                let ia = t.iter().position(|&q| q == a)?;
                let ib = t.iter().position(|&q| q == b)?;
                Some(uv[ia].distance(uv[ib]) * s)
            })
    }

    /// Replaces (or adds) an attachment at run time: its vertices follow `motion` from their
    /// current positions, with offsets measured from `motion.offset(now)`.
    pub fn attach(&mut self, attachment: Attachment) -> Result<(), ClothError> {
        let n = self.x.len();
        let k = self.attachments.len();
        for &i in &attachment.vertices {
            if i as usize >= n {
                return Err(ClothError::BadIndex {
                    what: format!("attachment {k}"),
                    vertex: i.into(),
                    n,
                });
            }
        }
        attachment
            .motion
            .validate(&format!("attachment {k}.motion"))?;
        let off = attachment.motion.offset(self.time);
        for &i in &attachment.vertices {
            self.driver[i as usize] = k as u32;
            self.constrained[i as usize] = true;
            self.anchor[i as usize] = self.x[i as usize] - off;
        }
        self.attachments.push(attachment);
        Ok(())
    }

    /// Moves held vertices: each `(vertex, p)` is brought to `p` (plus its attachment's
    /// motion offset from now on, zero for a pin) by the next step. A pin on a moving body
    /// (a strap end on a shoulder) is carried this way, step by step.
    ///
    /// # Errors
    /// [`ClothError::BadIndex`] for a vertex out of range or not held by an attachment, with
    /// nothing moved.
    pub fn set_attachment_targets(&mut self, targets: &[(u32, DVec3)]) -> Result<(), ClothError> {
        let n = self.x.len();
        for &(i, p) in targets {
            let held = (i as usize) < n && self.driver[i as usize] != u32::MAX;
            if !held || !p.is_finite() {
                return Err(ClothError::BadIndex {
                    what: "attachment target (a held vertex with a finite target)".into(),
                    vertex: i.into(),
                    n,
                });
            }
        }
        for &(i, p) in targets {
            let d = self.driver[i as usize] as usize;
            self.anchor[i as usize] = p - self.attachments[d].motion.offset(self.time);
        }
        Ok(())
    }

    /// Frees vertex `i` (no-op if it is not constrained or out of range).
    pub fn release(&mut self, i: usize) {
        if i < self.x.len() {
            self.driver[i] = u32::MAX;
            self.constrained[i] = false;
        }
    }
}
