//! Contact holds: per-step velocity constraints a coupling layer sets on pressing vertices.

use super::Cloth;
use glam::DVec3;
use snug_numerics::implicit::DirectionConstraint;

/// A contact hold for one cloth step (see [`Cloth::set_contact_constraints`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactHold {
    /// The cloth vertex.
    pub vertex: u32,
    /// The body's outward surface normal there.
    pub normal: DVec3,
    /// The velocity to end the step with, m/s: its normal part, or all of it if `sticking`.
    pub velocity: DVec3,
    /// A sticking contact (static friction): hold the whole velocity, not only its normal
    /// part.
    pub sticking: bool,
}

impl Cloth {
    /// Contact constraints for the next step only (Baraff & Witkin 1998 §5.3). Each
    /// [`ContactHold`] ends the step with velocity `velocity` along its normal (a sliding
    /// contact, free in the tangent plane) or, if `sticking`, with all of `velocity` (static
    /// friction holds it to the body point). A coupling layer passes the vertices pressing on a
    /// body, so the implicit solve cannot pull a tight garment through the surface it lies on
    /// in one step, nor move a sticking vertex along it; the force each hold needed is read
    /// back with [`Cloth::contact_forces`] (for a sticking hold its tangential part is the
    /// static friction force, for the coupling's Coulomb test).
    /// Pinned vertices, out-of-range indices and non-finite entries are ignored; the list is
    /// cleared by [`Cloth::step`].
    pub fn set_contact_constraints(&mut self, holds: impl IntoIterator<Item = ContactHold>) {
        self.contacts.clear();
        for h in holds {
            let k = h.vertex as usize;
            if k >= self.x.len() || self.constrained[k] || !h.velocity.is_finite() {
                continue;
            }
            let Some(n) = h.normal.try_normalize() else {
                continue;
            };
            self.contacts.push(DirectionConstraint {
                vertex: h.vertex,
                normal: (!h.sticking).then_some(n),
                dv: h.velocity - self.v[k],
            });
        }
    }

    /// The force each contact hold of the last step exerted on its vertex, N (`(vertex,
    /// force)`; empty if the step had none).
    #[must_use]
    pub fn contact_forces(&self) -> &[(u32, DVec3)] {
        &self.contact_forces
    }
}
