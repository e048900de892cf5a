//! Poses and forward kinematics: a rotation per bone and a root translation give each bone's
//! rigid skinning transform.

use crate::skeleton::Skeleton;
use glam::{DQuat, DVec3};

/// A rigid transform `x ↦ rotation·x + translation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidTransform {
    /// Unit rotation.
    pub rotation: DQuat,
    /// Translation, m.
    pub translation: DVec3,
}

impl RigidTransform {
    /// The identity.
    pub const IDENTITY: Self = RigidTransform {
        rotation: DQuat::IDENTITY,
        translation: DVec3::ZERO,
    };

    /// Applies the transform to a point.
    pub fn apply(&self, x: DVec3) -> DVec3 {
        self.rotation * x + self.translation
    }
}

/// A pose: each bone's rotation about its head in its parent's frame (world-aligned in the
/// rest pose, as in BVH), and a translation of the root.
#[derive(Clone, Debug, PartialEq)]
pub struct Pose {
    /// Translation of the whole figure, m.
    pub root_translation: DVec3,
    /// One unit rotation per bone, in skeleton order.
    pub rotations: Vec<DQuat>,
}

impl Pose {
    /// The rest pose of a skeleton of `bones` bones (every rotation the identity).
    pub fn rest(bones: usize) -> Self {
        Pose {
            root_translation: DVec3::ZERO,
            rotations: vec![DQuat::IDENTITY; bones],
        }
    }

    /// The pose `s` of the way from rest to `self` (`s` in [0, 1]): rotations slerped from the
    /// identity, the root translation scaled.
    pub fn blend_from_rest(&self, s: f64) -> Pose {
        Pose {
            root_translation: self.root_translation * s,
            rotations: self
                .rotations
                .iter()
                .map(|q| DQuat::IDENTITY.slerp(*q, s))
                .collect(),
        }
    }
}

impl Skeleton {
    /// Each bone's skinning transform for `pose`: the map from rest-pose positions to posed
    /// positions of a point that moves rigidly with the bone. The rest pose gives identities.
    pub fn skinning_transforms(&self, pose: &Pose, out: &mut Vec<RigidTransform>) {
        let heads = self.heads();
        let n = self.len();
        debug_assert_eq!(pose.rotations.len(), n);
        // world rotation and world head position of each bone
        let mut world_rot = Vec::with_capacity(n);
        let mut world_head = Vec::with_capacity(n);
        out.clear();
        for b in 0..n {
            let r = pose.rotations[b].normalize();
            let (q, p) = match self.parents()[b] {
                None => (r, heads[b] + pose.root_translation),
                Some(pb) => {
                    let qp: DQuat = world_rot[pb];
                    let pp: DVec3 = world_head[pb];
                    (qp * r, pp + qp * (heads[b] - heads[pb]))
                }
            };
            world_rot.push(q);
            world_head.push(p);
            out.push(RigidTransform {
                rotation: q,
                translation: p - q * heads[b],
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::BoneSpec;

    fn arm() -> Skeleton {
        let b = BoneSpec::new;
        Skeleton::new(vec![
            b("root", None, [0.0, 0.0, 0.0], [0.0, 0.1, 0.0]),
            b("upper", Some("root"), [0.0, 0.0, 0.0], [0.3, 0.0, 0.0]),
            b("lower", Some("upper"), [0.3, 0.0, 0.0], [0.6, 0.0, 0.0]),
        ])
        .expect("arm")
    }

    #[test]
    fn rest_pose_is_identity_and_chains_compose() {
        let s = arm();
        let mut t = Vec::new();
        s.skinning_transforms(&Pose::rest(3), &mut t);
        assert!(t.iter().all(|t| *t == RigidTransform::IDENTITY));
        // bend the elbow 90° about +Z: the wrist (0.6, 0, 0) goes to (0.3, 0.3, 0)
        let mut pose = Pose::rest(3);
        pose.rotations[2] = DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2);
        s.skinning_transforms(&pose, &mut t);
        let wrist = t[2].apply(DVec3::new(0.6, 0.0, 0.0));
        assert!(wrist.distance(DVec3::new(0.3, 0.3, 0.0)) < 1e-12, "{wrist}");
        // the elbow itself does not move; the upper arm is untouched
        assert!(
            t[2].apply(DVec3::new(0.3, 0.0, 0.0))
                .distance(DVec3::new(0.3, 0.0, 0.0))
                < 1e-12
        );
        assert_eq!(t[1], RigidTransform::IDENTITY);
        // a shoulder rotation carries the forearm along (parent composition)
        pose.rotations[1] = DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2);
        pose.root_translation = DVec3::new(0.0, 0.0, 1.0);
        s.skinning_transforms(&pose, &mut t);
        let wrist = t[2].apply(DVec3::new(0.6, 0.0, 0.0));
        assert!(
            wrist.distance(DVec3::new(-0.3, 0.3, 1.0)) < 1e-12,
            "{wrist}"
        );
    }

    #[test]
    fn blend_from_rest_ends_at_the_pose() {
        let mut pose = Pose::rest(2);
        pose.rotations[1] = DQuat::from_rotation_x(1.0);
        pose.root_translation = DVec3::Y;
        assert_eq!(pose.blend_from_rest(0.0), Pose::rest(2));
        let end = pose.blend_from_rest(1.0);
        assert!(end.rotations[1].angle_between(pose.rotations[1]) < 1e-12);
        let half = pose.blend_from_rest(0.5);
        assert!((half.rotations[1].angle_between(DQuat::IDENTITY) - 0.5).abs() < 1e-12);
    }
}
