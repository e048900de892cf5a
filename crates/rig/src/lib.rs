//! # snug-rig
//!
//! Skeletons, poses, skinning and motions: what makes snug's figures move.
//!
//! A [`Rig`] (read from a `rig.json`: bones with head, tail, roll and parent, and up to four
//! skinning weights per skin vertex) is posed by a [`Pose`] (a rotation per bone about its
//! head, in its parent's frame, world-aligned at rest as in BVH, plus a root translation).
//! [`Skeleton::skinning_transforms`] turns a pose into one rigid transform per bone and
//! [`skin_points`] moves mesh vertices with them, by linear blend or dual-quaternion skinning.
//! A [`Keyframes`] motion (per-bone rotation curves over a cycle) bound to a skeleton gives a
//! [`Motion`] that [`Motion::sample`]s a pose at any time.
//!
//! What it is not: no physics (the tissue engine, `skin-sim`, takes the skinned layers as its
//! kinematic inner layer and its rest shape; the scene runner wires the two), no inverse
//! kinematics, no retargeting between skeletons of different proportions.
//!
//! ```
//! use glam::{DQuat, DVec3};
//! use snug_rig::{BoneSpec, Pose, Skeleton, SkinWeights, SkinningMethod, skin_points};
//!
//! let bone = BoneSpec::new;
//! let skeleton = Skeleton::new(vec![
//!     bone("upperarm", None, [0.0, 0.0, 0.0], [0.3, 0.0, 0.0]),
//!     bone("lowerarm", Some("upperarm"), [0.3, 0.0, 0.0], [0.55, 0.0, 0.0]),
//! ])?;
//! let weights = SkinWeights::from_pairs(&[vec![(1.0, 1.0)]], skeleton.len())?;
//! let mut pose = Pose::rest(skeleton.len());
//! pose.rotations[1] = DQuat::from_rotation_z(90f64.to_radians()); // bend the elbow
//! let mut transforms = Vec::new();
//! skeleton.skinning_transforms(&pose, &mut transforms);
//! let mut wrist = [DVec3::ZERO];
//! skin_points(SkinningMethod::DualQuaternion, &weights, &transforms, &[DVec3::new(0.55, 0.0, 0.0)], &mut wrist);
//! assert!(wrist[0].distance(DVec3::new(0.3, 0.25, 0.0)) < 1e-12);
//! # Ok::<(), snug_rig::RigError>(())
//! ```

pub mod bvh;
pub mod error;
pub mod motion;
pub mod pose;
pub mod skeleton;
pub mod skinning;
pub mod weights;

pub use bvh::{Bvh, BvhMapping};
pub use error::RigError;
pub use motion::{Angles, Keyframes, Motion, Track, rotation_zyx};
pub use pose::{Pose, RigidTransform};
pub use skeleton::{BoneSpec, Rig, Skeleton};
pub use skinning::{SkinningMethod, skin_points, skin_rotations};
pub use weights::SkinWeights;
