//! Skinning: posed positions of mesh vertices from their rest positions, their weights and the
//! bones' rigid transforms, by linear blend or dual-quaternion blend.

use crate::pose::RigidTransform;
use crate::weights::SkinWeights;
use glam::{DQuat, DVec3};

/// How the bones' transforms are blended at a vertex.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize, serde::Serialize))]
pub enum SkinningMethod {
    /// Linear blend skinning: the weighted mean of the transformed points. Loses volume at
    /// strongly bent joints (the "candy wrapper" and elbow collapse).
    Linear,
    /// Dual-quaternion skinning (Kavan et al. 2008): blends the rigid transforms themselves,
    /// so a vertex between two bones turns with them instead of cutting the corner.
    #[default]
    DualQuaternion,
}

/// A unit dual quaternion: real part (rotation) and dual part (translation).
#[derive(Clone, Copy, Debug)]
struct DualQuat {
    real: DQuat,
    dual: DQuat,
}

impl DualQuat {
    fn from_rigid(t: &RigidTransform) -> Self {
        let tq = DQuat::from_xyzw(t.translation.x, t.translation.y, t.translation.z, 0.0);
        DualQuat {
            real: t.rotation,
            dual: (tq * t.rotation) * 0.5,
        }
    }
}

/// Skins `rest` into `out` (same length). Point `i` uses the weights of vertex
/// `i % weights.len()`: a layered mesh that stacks copies of one surface's vertices (the
/// tissue's three layers) shares the surface's weights.
pub fn skin_points(
    method: SkinningMethod,
    weights: &SkinWeights,
    transforms: &[RigidTransform],
    rest: &[DVec3],
    out: &mut [DVec3],
) {
    assert_eq!(
        rest.len(),
        out.len(),
        "skin_points: rest and out differ in length"
    );
    let nv = weights.len();
    match method {
        SkinningMethod::Linear => {
            for (i, (x, o)) in rest.iter().zip(out.iter_mut()).enumerate() {
                let (b, w) = (weights.bones(i % nv), weights.weights(i % nv));
                let mut acc = DVec3::ZERO;
                for k in 0..4 {
                    if w[k] > 0.0 {
                        acc += w[k] * transforms[b[k] as usize].apply(*x);
                    }
                }
                *o = acc;
            }
        }
        SkinningMethod::DualQuaternion => {
            let dq: Vec<DualQuat> = transforms.iter().map(DualQuat::from_rigid).collect();
            for (i, (x, o)) in rest.iter().zip(out.iter_mut()).enumerate() {
                let (b, w) = (weights.bones(i % nv), weights.weights(i % nv));
                let first = dq[b[0] as usize];
                let (mut real, mut dual) = (first.real * w[0], first.dual * w[0]);
                for k in 1..4 {
                    if w[k] > 0.0 {
                        let d = dq[b[k] as usize];
                        // the shorter way round: quaternions q and −q are one rotation
                        let s = if d.real.dot(first.real) < 0.0 {
                            -w[k]
                        } else {
                            w[k]
                        };
                        real += d.real * s;
                        dual += d.dual * s;
                    }
                }
                let n = real.length();
                let (real, dual) = (real * (1.0 / n), dual * (1.0 / n));
                // translation: the vector part of 2·dual·conj(real)
                let t = (dual * real.conjugate()) * 2.0;
                *o = real * *x + DVec3::new(t.x, t.y, t.z);
            }
        }
    }
}

/// Each point's skinning rotation: the weighted blend of its bones' rotations (the shorter
/// way round, normalised), as dual-quaternion skinning turns it. Point `i` uses the weights of
/// vertex `i % weights.len()`, as in [`skin_points`].
pub fn skin_rotations(weights: &SkinWeights, transforms: &[RigidTransform], out: &mut [DQuat]) {
    let nv = weights.len();
    for (i, o) in out.iter_mut().enumerate() {
        let (b, w) = (weights.bones(i % nv), weights.weights(i % nv));
        let first = transforms[b[0] as usize].rotation;
        let mut q = first * w[0];
        for k in 1..4 {
            if w[k] > 0.0 {
                let r = transforms[b[k] as usize].rotation;
                q += r * if r.dot(first) < 0.0 { -w[k] } else { w[k] };
            }
        }
        *o = q.normalize();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;
    use crate::skeleton::{BoneSpec, Skeleton};

    fn two_bones() -> (Skeleton, SkinWeights) {
        let b = BoneSpec::new;
        let s = Skeleton::new(vec![
            b("upper", None, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
            b("lower", Some("upper"), [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]),
        ])
        .expect("skeleton");
        let w = SkinWeights::from_pairs(
            &[
                vec![(0.0, 1.0)],
                vec![(0.0, 0.5), (1.0, 0.5)],
                vec![(1.0, 1.0)],
            ],
            2,
        )
        .expect("weights");
        (s, w)
    }

    #[test]
    fn rigid_vertices_follow_their_bone_exactly_in_both_methods() {
        let (s, w) = two_bones();
        let mut pose = Pose::rest(2);
        pose.rotations[0] = DQuat::from_rotation_y(0.3);
        pose.rotations[1] = DQuat::from_rotation_z(1.2);
        pose.root_translation = DVec3::new(0.1, -0.2, 0.3);
        let mut t = Vec::new();
        s.skinning_transforms(&pose, &mut t);
        let rest = [
            DVec3::new(0.5, 0.1, 0.0),
            DVec3::new(1.0, 0.1, 0.0),
            DVec3::new(1.5, 0.1, 0.0),
        ];
        for m in [SkinningMethod::Linear, SkinningMethod::DualQuaternion] {
            let mut out = [DVec3::ZERO; 3];
            skin_points(m, &w, &t, &rest, &mut out);
            assert!(out[0].distance(t[0].apply(rest[0])) < 1e-12, "{m:?}");
            assert!(out[2].distance(t[1].apply(rest[2])) < 1e-12, "{m:?}");
        }
    }

    #[test]
    fn dual_quaternions_keep_the_bent_joint_round_where_lbs_collapses() {
        // a point on the joint's outer side, half on each bone, at a 150° bend: LBS pulls it
        // toward the joint centre (the mean of two rotated points), DQS keeps its distance
        let (s, w) = two_bones();
        let mut pose = Pose::rest(2);
        pose.rotations[1] = DQuat::from_rotation_z(150f64.to_radians());
        let mut t = Vec::new();
        s.skinning_transforms(&pose, &mut t);
        let rest = [DVec3::ZERO, DVec3::new(1.0, -0.1, 0.0), DVec3::ZERO];
        let joint = DVec3::new(1.0, 0.0, 0.0);
        let mut lbs = [DVec3::ZERO; 3];
        let mut dqs = [DVec3::ZERO; 3];
        skin_points(SkinningMethod::Linear, &w, &t, &rest, &mut lbs);
        skin_points(SkinningMethod::DualQuaternion, &w, &t, &rest, &mut dqs);
        let r_lbs = lbs[1].distance(joint);
        let r_dqs = dqs[1].distance(joint);
        assert!((r_dqs - 0.1).abs() < 1e-12, "DQS radius {r_dqs}");
        assert!(r_lbs < 0.03, "LBS radius {r_lbs}: cos(75°)·0.1 expected");
    }

    #[test]
    fn rotations_are_the_bones_where_one_bone_rules() {
        let (s, w) = two_bones();
        let mut pose = Pose::rest(2);
        pose.rotations[1] = DQuat::from_rotation_z(0.8);
        let mut t = Vec::new();
        s.skinning_transforms(&pose, &mut t);
        let mut r = [DQuat::IDENTITY; 3];
        skin_rotations(&w, &t, &mut r);
        assert!(r[0].angle_between(DQuat::IDENTITY) < 1e-12);
        assert!((r[1].angle_between(DQuat::IDENTITY) - 0.4).abs() < 1e-12);
        assert!(r[2].angle_between(t[1].rotation) < 1e-12);
    }

    #[test]
    fn layered_points_share_the_surface_weights() {
        let (s, w) = two_bones();
        let mut pose = Pose::rest(2);
        pose.rotations[1] = DQuat::from_rotation_z(0.7);
        let mut t = Vec::new();
        s.skinning_transforms(&pose, &mut t);
        let one = [
            DVec3::new(0.2, 0.0, 0.0),
            DVec3::new(1.0, 0.05, 0.0),
            DVec3::new(1.8, 0.0, 0.0),
        ];
        let stacked: Vec<DVec3> = one.iter().chain(one.iter()).copied().collect();
        let mut out = vec![DVec3::ZERO; 6];
        skin_points(SkinningMethod::DualQuaternion, &w, &t, &stacked, &mut out);
        for i in 0..3 {
            assert_eq!(out[i], out[i + 3]);
        }
    }
}
