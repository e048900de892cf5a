//! The figure's pose: where the fixed vertices go, the rest shape the tissue springs back
//! to, and the support that keeps a figure in gravity in the shape it was measured in.
//!
//! A skeleton-driven figure hands the body, before each step, the skinned positions of every
//! vertex at the end of the step ([`SkinBody::set_pose`]). Then:
//! - the fixed vertices (the skeleton layer and the borders of the simulated regions) move
//!   there kinematically, with the velocity that takes them there in one step;
//! - vertices in no simulated tet are placed there (the body outside its regions follows the
//!   skeleton exactly);
//! - every edge spring takes its rest length, and every finite-element tet its rest shape,
//!   from the posed shape, so a bent elbow is the tissue's rest shape and is not fought back
//!   to straight (the tets keep the rest volumes of the bind pose: tissue volume does not
//!   change with the pose);
//! - the global damping acts on the velocity relative to the pose's, so a swinging limb is
//!   not held back by it.
//!
//! Gravity support: the shipped surfaces are the shape of a body standing in gravity, so the
//! rest shape is the loaded shape. With [`crate::TissueMaterial::gravity`] and
//! [`crate::TissueMaterial::gravity_support`] on, each free vertex carries the internal force
//! that holds it up in the bind pose, `−m·g`, turned with the vertex's skinning rotation. A
//! still figure is then in equilibrium in its measured shape, and a moving one sags where the
//! motion turns the tissue against that support. This is the first-order equivalent of
//! solving for a prestressed rest state whose equilibrium under gravity is the given surface:
//! the elastic forces of such a state at the given shape are `−m·g`, and elastic forces turn
//! with the material under rigid motion.

use super::SkinBody;
use crate::error::SkinError;
use glam::{DQuat, DVec3};

/// Gravitational acceleration, m/s², along −Y.
pub const GRAVITY: DVec3 = DVec3::new(0.0, -9.81, 0.0);

/// The pose state kept between steps.
#[derive(Debug, Default)]
pub(super) struct PoseState {
    /// Where every vertex of the skinned rest mesh is at the end of the next step.
    pub target: Vec<DVec3>,
    /// Where it was at the end of the last step (the bind shape before the first pose).
    pub previous: Vec<DVec3>,
    /// Each vertex's skinning rotation (turns its gravity support).
    pub rotation: Vec<DQuat>,
    /// Whether `target` is new (set since the last step).
    pub pending: bool,
    /// Vertices in no tet of the simulation (placed, not simulated).
    pub loose: Vec<u32>,
}

impl SkinBody {
    /// Sets the pose for the next step: `positions` (one per vertex of [`crate::TissueMesh`],
    /// the skinned rest mesh at the end of the step) and `rotations` (each vertex's skinning
    /// rotation, or empty for none). See the module docs for what moves and what springs back.
    pub fn set_pose(&mut self, positions: &[DVec3], rotations: &[DQuat]) -> Result<(), SkinError> {
        let n = self.x.len();
        if positions.len() != n {
            return Err(SkinError::KinematicLength {
                expected: n,
                got: positions.len(),
            });
        }
        if !rotations.is_empty() && rotations.len() != n {
            return Err(SkinError::KinematicLength {
                expected: n,
                got: rotations.len(),
            });
        }
        if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
            return Err(SkinError::NonFinitePose { vertex: i });
        }
        if self.pose.is_none() {
            let mut is_dof = vec![false; n];
            for &g in &self.dofs {
                is_dof[g as usize] = true;
            }
            self.pose = Some(PoseState {
                loose: (0..n as u32).filter(|&i| !is_dof[i as usize]).collect(),
                ..PoseState::default()
            });
        }
        let pose = self.pose.as_mut().expect("set above");
        if pose.target.is_empty() {
            pose.previous.clone_from(&self.mesh.positions);
        } else {
            std::mem::swap(&mut pose.previous, &mut pose.target);
        }
        pose.target.clear();
        pose.target.extend_from_slice(positions);
        pose.rotation.clear();
        pose.rotation.extend_from_slice(rotations);
        pose.pending = true;
        self.assembly.set_rest_shape(positions);
        Ok(())
    }

    /// The rest shape the tissue springs back to: the last pose, or the bind shape.
    pub fn rest_shape(&self) -> &[DVec3] {
        match &self.pose {
            Some(p) if !p.target.is_empty() => &p.target,
            _ => &self.mesh.positions,
        }
    }

    /// The gravity support `−m·R·g` of every free vertex into the external forces.
    pub(super) fn add_gravity_support(&mut self) {
        if !(self.material.gravity && self.material.gravity_support) {
            return;
        }
        let rot = self
            .pose
            .as_ref()
            .map(|p| p.rotation.as_slice())
            .unwrap_or(&[]);
        for &g in &self.dofs {
            let i = g as usize;
            if self.inv_mass[i] > 0.0 {
                let up = -self.mass[i] * GRAVITY;
                self.external_force[i] += if rot.is_empty() { up } else { rot[i] * up };
            }
        }
    }

    /// The global (mass-proportional) damping acts on the velocity relative to the pose's:
    /// `−c·m·(v − v_pose)`, so a limb swung by the skeleton is not held back by it. The
    /// implicit part `−c·m·v` is in the assembly; this adds `c·m·v_pose` to the external
    /// forces of the free vertices (nothing for a still figure).
    pub(super) fn add_pose_frame_damping(&mut self, h: f64) {
        let c = self.material.global_damping;
        let Some(p) = self.pose.as_ref() else {
            return;
        };
        if !p.pending || c == 0.0 {
            return;
        }
        for &g in &self.dofs {
            let i = g as usize;
            if self.inv_mass[i] > 0.0 {
                let v_pose = (p.target[i] - p.previous[i]) / h;
                self.external_force[i] += c * self.mass[i] * v_pose;
            }
        }
    }

    /// The velocity a fixed vertex needs this step of `h` s, if a pose is pending.
    pub(super) fn pose_velocity(&self, vertex: usize, h: f64) -> Option<DVec3> {
        match &self.pose {
            Some(p) if p.pending => Some((p.target[vertex] - self.x[vertex]) / h),
            _ => None,
        }
    }

    /// The velocity with which the pose carries `vertex` over this step of `h` s (zero for a
    /// still figure): the frame in which external stiffnesses (a garment held on the skin)
    /// act.
    pub(super) fn pose_frame_velocity(&self, vertex: usize, h: f64) -> DVec3 {
        match &self.pose {
            Some(p) if p.pending => (p.target[vertex] - p.previous[vertex]) / h,
            _ => DVec3::ZERO,
        }
    }

    /// After the integration: fixed and loose vertices exactly at the pose.
    pub(super) fn finish_pose(&mut self, h: f64) {
        let Some(p) = self.pose.as_mut() else {
            return;
        };
        if !p.pending {
            return;
        }
        p.pending = false;
        for (l, &g) in self.dofs.iter().enumerate() {
            if self.constrained[l] {
                self.x[g as usize] = p.target[g as usize];
            }
        }
        for &g in &p.loose {
            let i = g as usize;
            self.v[i] = (p.target[i] - self.x[i]) / h;
            self.x[i] = p.target[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layers::{TetLayerBuilder, TubeParams};
    use crate::material::TissueMaterial;

    fn tube(material: TissueMaterial) -> SkinBody {
        let targets = TubeParams {
            segments_around: 24,
            segments_along: 12,
            ..TubeParams::default()
        }
        .targets()
        .expect("tube");
        let mesh = TetLayerBuilder::new(targets).build().expect("mesh");
        SkinBody::new(mesh, material).expect("body")
    }

    fn max_drift(body: &SkinBody, reference: &[DVec3]) -> f64 {
        body.x
            .iter()
            .zip(reference)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f64::max)
    }

    /// With gravity and its support a still body keeps its shape for 2 s; without the support
    /// the same body sags by millimetres (so the support is what holds it).
    #[test]
    fn a_still_body_in_gravity_keeps_its_measured_shape() {
        let gravity = TissueMaterial {
            gravity: true,
            ..TissueMaterial::default()
        };
        let mut held = tube(gravity.clone());
        let rest = held.x.clone();
        for _ in 0..120 {
            held.step(1.0 / 60.0).expect("step");
        }
        let drift = max_drift(&held, &rest);
        assert!(drift < 1e-5, "supported drift {drift} m");
        let mut sagging = tube(TissueMaterial {
            gravity_support: false,
            ..gravity
        });
        for _ in 0..120 {
            sagging.step(1.0 / 60.0).expect("step");
        }
        let sag = max_drift(&sagging, &rest);
        assert!(sag > 5e-4, "unsupported sag {sag} m");
    }

    /// A pose that turns the whole body rigidly carries it along: fixed vertices land on the
    /// pose exactly, the free tissue follows within a fraction of a millimetre once the motion
    /// stops, and no tet leaves its volume range; with the edge springs and with the finite
    /// element.
    #[test]
    fn a_rigidly_turning_pose_carries_the_tissue() {
        for elasticity in [
            crate::Elasticity::Springs,
            crate::Elasticity::FINITE_ELEMENT,
        ] {
            // without gravity: a turned support no longer balances it (the test below)
            rigid_turn(TissueMaterial {
                elasticity,
                gravity: false,
                ..TissueMaterial::default()
            });
        }
    }

    fn rigid_turn(material: TissueMaterial) {
        let mut body = tube(material);
        let bind = body.mesh.positions.clone();
        let centre = bind.iter().copied().sum::<DVec3>() / bind.len() as f64;
        let steps = 60;
        let mut posed = bind.clone();
        let mut rot = vec![DQuat::IDENTITY; bind.len()];
        for s in 1..=steps + 60 {
            let a = (s.min(steps) as f64 / steps as f64) * 60f64.to_radians();
            let q = DQuat::from_rotation_z(a);
            for (p, b) in posed.iter_mut().zip(&bind) {
                *p = centre + q * (*b - centre);
            }
            rot.fill(q);
            body.set_pose(&posed, &rot).expect("pose");
            body.step(1.0 / 60.0).expect("step");
            let fixed_err = (0..bind.len())
                .filter(|&i| body.mesh.fixed[i])
                .map(|i| body.x[i].distance(posed[i]))
                .fold(0.0, f64::max);
            assert!(
                fixed_err < 1e-12,
                "step {s}: fixed vertex off its pose by {fixed_err}"
            );
        }
        let follow = max_drift(&body, &posed);
        assert!(
            follow < 3e-4,
            "free tissue {follow} m off the turned rest shape"
        );
        let ratios = body.tet_volume_ratios();
        let (lo, hi) = ratios
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &r| (l.min(r), h.max(r)));
        assert!(
            lo > 0.97 - 1e-3 && hi < 1.03 + 1e-3,
            "tet ratios [{lo}, {hi}]"
        );
    }

    /// The rest shape follows the pose: a pose that stretches the body along its axis by 5 %
    /// (as a bending joint stretches its outer side) is where the tissue settles, instead of
    /// being pulled back to the bind shape; with the edge springs and with the finite element.
    #[test]
    fn the_posed_shape_is_the_rest_shape() {
        for elasticity in [
            crate::Elasticity::Springs,
            crate::Elasticity::FINITE_ELEMENT,
        ] {
            posed_rest(TissueMaterial {
                elasticity,
                ..TissueMaterial::default()
            });
        }
    }

    fn posed_rest(material: TissueMaterial) {
        let mut body = tube(material);
        let bind = body.mesh.positions.clone();
        let posed: Vec<DVec3> = bind
            .iter()
            .map(|p| DVec3::new(p.x, p.y * 1.05, p.z))
            .collect();
        for _ in 0..90 {
            body.set_pose(&posed, &[]).expect("pose");
            body.step(1.0 / 60.0).expect("step");
        }
        assert_eq!(body.rest_shape(), posed.as_slice());
        let off = max_drift(&body, &posed);
        let stretch = max_drift(&body, &bind);
        assert!(
            off < 0.2 * stretch,
            "settled {off} m from the pose, {stretch} m from bind"
        );
    }

    /// A pose that shears the body (keeping its volume, so that no volume term pulls) is where
    /// the tissue settles, within 1 % of the shear: the edge springs' rest lengths and the
    /// finite-element tets' rest shapes follow the pose (with the bind shape's the elements
    /// hold the tissue 5 mm off a 3 cm shear).
    #[test]
    fn a_sheared_pose_is_the_rest_shape() {
        for elasticity in [
            crate::Elasticity::Springs,
            crate::Elasticity::FINITE_ELEMENT,
        ] {
            let mut body = tube(TissueMaterial {
                elasticity,
                ..TissueMaterial::default()
            });
            let bind = body.mesh.positions.clone();
            let posed: Vec<DVec3> = bind
                .iter()
                .map(|p| DVec3::new(p.x + 0.2 * (p.y - 0.15), p.y, p.z))
                .collect();
            for _ in 0..90 {
                body.set_pose(&posed, &[]).expect("pose");
                body.step(1.0 / 60.0).expect("step");
            }
            let off = max_drift(&body, &posed);
            let shear = max_drift(&body, &bind);
            assert!(
                off < 0.01 * shear,
                "{elasticity:?}: settled {off} m from the pose, {shear} m from bind"
            );
        }
    }

    /// A freed skeleton-layer vertex moves under gravity; fixing it again holds it; a vertex in
    /// no simulated tet cannot be freed.
    #[test]
    fn set_fixed_frees_and_holds() {
        let mut body = tube(TissueMaterial {
            gravity: true,
            gravity_support: false,
            ..TissueMaterial::default()
        });
        let v = (0..body.x.len())
            .find(|&i| body.mesh.fixed[i])
            .expect("a fixed vertex");
        assert_eq!(body.inv_mass()[v], 0.0);
        body.set_fixed(v, false).expect("free");
        assert!(body.inv_mass()[v] > 0.0);
        let x0 = body.x[v];
        for _ in 0..10 {
            body.step(1.0 / 60.0).expect("step");
        }
        assert!(body.x[v].y < x0.y, "the freed vertex did not move down");
        body.set_fixed(v, true).expect("fix");
        let x1 = body.x[v];
        body.step(1.0 / 60.0).expect("step");
        assert_eq!(body.x[v], x1);
        assert!(matches!(
            body.set_fixed(body.x.len() + 3, false),
            Err(SkinError::NotSimulated { .. })
        ));
    }

    #[test]
    fn bad_poses_are_refused() {
        let mut body = tube(TissueMaterial::default());
        let n = body.x.len();
        assert!(matches!(
            body.set_pose(&vec![DVec3::ZERO; n - 1], &[]),
            Err(SkinError::KinematicLength { .. })
        ));
        let mut p = body.x.clone();
        p[7] = DVec3::NAN;
        let e = body.set_pose(&p, &[]).expect_err("nan").to_string();
        assert!(e.contains("vertex 7"), "{e}");
    }
}
