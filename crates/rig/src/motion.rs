//! Keyframed motions: per-bone rotation curves over a cycle, interpolated smoothly, looped or
//! not, with a ramp from the rest pose.

use crate::error::RigError;
use crate::pose::Pose;
use crate::skeleton::Skeleton;
use glam::{DQuat, DVec3};

/// A keyframed motion as a scene file states it. Key times are phases: fractions of
/// `duration` (0 ≤ phase < 1 when looped, 0 ≤ phase ≤ 1 otherwise), so one set of keys plays
/// at any cadence.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize))]
pub struct Keyframes {
    /// Length of one cycle (looped) or of the whole motion, s.
    pub duration: f64,
    /// Whether the motion repeats (default `true`).
    #[cfg_attr(feature = "serde", serde(default = "default_looped"))]
    pub looped: bool,
    /// Time over which the figure blends from its rest pose into the motion, s (default 0.5).
    #[cfg_attr(feature = "serde", serde(default = "default_ramp"))]
    pub ramp: f64,
    /// Rotation curves, one per bone (bones without a track stay at rest).
    pub tracks: Vec<Track>,
    /// The root's translation over the cycle (e.g. the trunk's vertical bounce), m; empty:
    /// none.
    #[cfg_attr(feature = "serde", serde(default))]
    pub root: Vec<RootKey>,
}

#[cfg(feature = "serde")]
fn default_looped() -> bool {
    true
}

#[cfg(feature = "serde")]
fn default_ramp() -> f64 {
    0.5
}

/// One bone's rotation curve.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize))]
pub struct Track {
    /// The bone's name in the rig.
    pub bone: String,
    /// How the keys' angles are read (default [`Angles::Euler`]).
    #[cfg_attr(feature = "serde", serde(default))]
    pub angles: Angles,
    /// `(phase, [x, y, z] degrees)`, keys in increasing phase; see [`Angles`].
    pub keys: Vec<(f64, [f64; 3])>,
}

/// How a track's key angles are read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize))]
pub enum Angles {
    /// `[x, y, z]`: the rotation `Rz(z)·Ry(y)·Rx(x)` about the bone's head in its parent's
    /// frame (world axes in the rest pose: +X the figure's left, +Y up, +Z forward).
    #[default]
    Euler,
    /// `[flexion, 0, 0]`: the anatomical angle between the parent bone and this bone (0 =
    /// straight), turned about the hinge axis of the rest pose (the normal of the plane of
    /// the two bones); the rest pose's own angle is subtracted, so a key of 120 bends an
    /// elbow to 120° whatever the rig's rest angle.
    Hinge,
}

/// One key of the root translation: `(phase, [x, y, z] m)`.
pub type RootKey = (f64, [f64; 3]);

/// A motion bound to a skeleton: keyframe tracks resolved to bone indices, or sampled poses
/// (a BVH file's frames), checked.
#[derive(Clone, Debug)]
pub struct Motion {
    duration: f64,
    looped: bool,
    ramp: f64,
    bones: usize,
    tracks: Vec<BoundTrack>,
    root: Vec<(f64, DVec3)>,
    /// Poses at equal time steps over `duration` (empty for keyframed motions).
    frames: Vec<Pose>,
}

/// A track resolved against a skeleton (angles in radians).
#[derive(Clone, Debug)]
struct BoundTrack {
    bone: usize,
    angles: TrackAngles,
    keys: Vec<(f64, DVec3)>,
}

#[derive(Clone, Copy, Debug)]
enum TrackAngles {
    Euler,
    Hinge { axis: DVec3, rest: f64 },
}

/// Largest joint angle accepted in a key, degrees.
const MAX_DEGREES: f64 = 360.0;

fn check_keys(
    track: &str,
    keys: &[(f64, DVec3)],
    looped: bool,
    max_abs: f64,
    unit: &str,
) -> Result<(), RigError> {
    if keys.is_empty() {
        return Err(RigError::Key {
            track: track.into(),
            key: 0,
            problem: "the track has no keys".into(),
        });
    }
    let mut last = f64::NEG_INFINITY;
    for (k, &(p, v)) in keys.iter().enumerate() {
        let bad = |problem: String| RigError::Key {
            track: track.into(),
            key: k,
            problem,
        };
        let upper_ok = if looped { p < 1.0 } else { p <= 1.0 };
        if !(p.is_finite() && p >= 0.0 && upper_ok) {
            return Err(bad(format!(
                "phase {p} is outside [0, 1{} (a fraction of the duration{})",
                if looped { ")" } else { "]" },
                if looped {
                    "; phase 1 of a looped motion is phase 0 again"
                } else {
                    ""
                }
            )));
        }
        if p <= last {
            return Err(bad(format!(
                "phase {p} is not after the previous key's {last}: keys must be in increasing phase"
            )));
        }
        last = p;
        if !(v.is_finite() && v.abs().max_element() <= max_abs) {
            return Err(bad(format!(
                "value {:?} is not finite or beyond ±{max_abs} {unit}",
                v.to_array()
            )));
        }
    }
    Ok(())
}

impl Keyframes {
    /// Checks the motion and resolves its bone names against `skeleton`. Errors name the track
    /// and key: unknown bone (with the rig's names), two tracks for one bone, keys out of
    /// order or outside the cycle, non-finite or absurd angles, a non-positive duration.
    pub fn bind(&self, skeleton: &Skeleton) -> Result<Motion, RigError> {
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return Err(RigError::Parameter {
                field: "duration",
                value: self.duration,
                expected: "a positive duration in s",
            });
        }
        if !(self.ramp.is_finite() && self.ramp >= 0.0) {
            return Err(RigError::Parameter {
                field: "ramp",
                value: self.ramp,
                expected: "a ramp time ≥ 0 s",
            });
        }
        let mut tracks = Vec::with_capacity(self.tracks.len());
        let mut seen = vec![false; skeleton.len()];
        for t in &self.tracks {
            let bone = skeleton.require(&t.bone, &format!("motion track `{}`", t.bone))?;
            if seen[bone] {
                return Err(RigError::Key {
                    track: t.bone.clone(),
                    key: 0,
                    problem: "a second track for this bone; merge them".into(),
                });
            }
            seen[bone] = true;
            let keys: Vec<(f64, DVec3)> = t
                .keys
                .iter()
                .map(|&(p, d)| (p, DVec3::from_array(d)))
                .collect();
            check_keys(&t.bone, &keys, self.looped, MAX_DEGREES, "degrees")?;
            let radians = keys
                .iter()
                .map(|&(p, d)| (p, d * (std::f64::consts::PI / 180.0)))
                .collect();
            let angles = match t.angles {
                Angles::Euler => TrackAngles::Euler,
                Angles::Hinge => {
                    let (axis, rest) = skeleton.hinge(bone).ok_or_else(|| RigError::Key {
                        track: t.bone.clone(),
                        key: 0,
                        problem: "Hinge angles need a bone that is bent against its parent in the \
                                  rest pose (this one is straight or the root); give Euler angles"
                            .into(),
                    })?;
                    TrackAngles::Hinge { axis, rest }
                }
            };
            tracks.push(BoundTrack {
                bone,
                angles,
                keys: radians,
            });
        }
        let root: Vec<(f64, DVec3)> = self
            .root
            .iter()
            .map(|&(p, d)| (p, DVec3::from_array(d)))
            .collect();
        if !root.is_empty() {
            check_keys("root", &root, self.looped, 10.0, "m")?;
        }
        Ok(Motion {
            duration: self.duration,
            looped: self.looped,
            ramp: self.ramp,
            bones: skeleton.len(),
            tracks,
            root,
            frames: Vec::new(),
        })
    }
}

/// Uniform Catmull–Rom interpolation of keyed values at `phase`; periodic when `looped`,
/// held at the end keys otherwise.
fn catmull_rom(keys: &[(f64, DVec3)], phase: f64, looped: bool) -> DVec3 {
    let n = keys.len();
    if n == 1 {
        return keys[0].1;
    }
    // the key interval [k, k+1) that holds the phase, with wrapped phases when looped
    let at = |i: isize| -> (f64, DVec3) {
        if looped {
            let m = n as isize;
            let wraps = i.div_euclid(m);
            let (p, v) = keys[i.rem_euclid(m) as usize];
            (p + wraps as f64, v)
        } else {
            keys[i.clamp(0, n as isize - 1) as usize]
        }
    };
    let (first, last) = (keys[0].0, keys[n - 1].0);
    let (k, phase) = if looped {
        let mut p = phase.rem_euclid(1.0);
        if p < first {
            p += 1.0;
        }
        let k = keys.iter().rposition(|&(kp, _)| kp <= p).unwrap_or(0);
        (k as isize, p)
    } else if phase <= first {
        return keys[0].1;
    } else if phase >= last {
        return keys[n - 1].1;
    } else {
        let k = keys.iter().rposition(|&(kp, _)| kp <= phase).unwrap_or(0);
        (k as isize, phase)
    };
    let (p0, v0) = at(k - 1);
    let (p1, v1) = at(k);
    let (p2, v2) = at(k + 1);
    let (p3, v3) = at(k + 2);
    // non-uniform key spacing: tangents from the neighbouring secants (cardinal spline with
    // the keys' own spacing), Hermite form on [p1, p2]
    let h = p2 - p1;
    let s = ((phase - p1) / h).clamp(0.0, 1.0);
    let m1 = if (p2 - p0) > 0.0 {
        (v2 - v0) * (h / (p2 - p0))
    } else {
        v2 - v1
    };
    let m2 = if (p3 - p1) > 0.0 {
        (v3 - v1) * (h / (p3 - p1))
    } else {
        v2 - v1
    };
    let (s2, s3) = (s * s, s * s * s);
    v1 * (2.0 * s3 - 3.0 * s2 + 1.0)
        + m1 * (s3 - 2.0 * s2 + s)
        + v2 * (-2.0 * s3 + 3.0 * s2)
        + m2 * (s3 - s2)
}

/// `Rz(z)·Ry(y)·Rx(x)` from radians.
pub fn rotation_zyx(radians: DVec3) -> DQuat {
    DQuat::from_rotation_z(radians.z)
        * DQuat::from_rotation_y(radians.y)
        * DQuat::from_rotation_x(radians.x)
}

impl Motion {
    /// A motion from poses sampled every `frame_time` s (at least two; a looped motion's
    /// last frame is followed by its first). Poses are interpolated linearly (rotations by
    /// slerp).
    pub fn from_frames(
        frame_time: f64,
        frames: Vec<Pose>,
        looped: bool,
        ramp: f64,
    ) -> Result<Self, RigError> {
        if !(frame_time.is_finite() && frame_time > 0.0) {
            return Err(RigError::Parameter {
                field: "frame_time",
                value: frame_time,
                expected: "a positive frame time in s",
            });
        }
        if !(ramp.is_finite() && ramp >= 0.0) {
            return Err(RigError::Parameter {
                field: "ramp",
                value: ramp,
                expected: "a ramp time ≥ 0 s",
            });
        }
        if frames.len() < 2 {
            return Err(RigError::Parameter {
                field: "frames",
                value: frames.len() as f64,
                expected: "at least two frames",
            });
        }
        let bones = frames[0].rotations.len();
        let intervals = if looped {
            frames.len()
        } else {
            frames.len() - 1
        };
        Ok(Motion {
            duration: frame_time * intervals as f64,
            looped,
            ramp,
            bones,
            tracks: Vec::new(),
            root: Vec::new(),
            frames,
        })
    }

    /// The pose of a sampled motion at `phase` (fraction of the duration).
    fn sample_frames(&self, phase: f64) -> Pose {
        let n = self.frames.len();
        let intervals = if self.looped { n } else { n - 1 };
        let p = if self.looped {
            phase.rem_euclid(1.0)
        } else {
            phase.clamp(0.0, 1.0)
        };
        let x = p * intervals as f64;
        let k = (x.floor() as usize).min(intervals - 1);
        let s = x - k as f64;
        let (a, b) = (&self.frames[k], &self.frames[(k + 1) % n]);
        Pose {
            root_translation: a.root_translation.lerp(b.root_translation, s),
            rotations: a
                .rotations
                .iter()
                .zip(&b.rotations)
                .map(|(qa, qb)| qa.slerp(*qb, s))
                .collect(),
        }
    }

    /// The pose at time `t` s (t ≥ 0), blended from rest over the ramp (a smoothstep).
    pub fn sample(&self, t: f64) -> Pose {
        let phase = t / self.duration;
        let mut pose = if self.frames.is_empty() {
            Pose::rest(self.bones)
        } else {
            self.sample_frames(phase)
        };
        for tr in &self.tracks {
            let a = catmull_rom(&tr.keys, phase, self.looped);
            pose.rotations[tr.bone] = match tr.angles {
                TrackAngles::Euler => rotation_zyx(a),
                TrackAngles::Hinge { axis, rest } => DQuat::from_axis_angle(axis, a.x - rest),
            };
        }
        if !self.root.is_empty() {
            pose.root_translation = catmull_rom(&self.root, phase, self.looped);
        }
        let s = if self.ramp > 0.0 {
            let u = (t / self.ramp).clamp(0.0, 1.0);
            u * u * (3.0 - 2.0 * u)
        } else {
            1.0
        };
        if s < 1.0 {
            pose.blend_from_rest(s)
        } else {
            pose
        }
    }

    /// Length of one cycle (or of the whole motion), s.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Whether the motion repeats.
    pub fn looped(&self) -> bool {
        self.looped
    }

    /// The ramp time, s.
    pub fn ramp(&self) -> f64 {
        self.ramp
    }

    /// The bones this motion moves.
    pub fn moved_bones(&self) -> impl Iterator<Item = usize> + '_ {
        self.tracks.iter().map(|t| t.bone)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::BoneSpec;

    fn skeleton() -> Skeleton {
        let b = |name: &str, parent: Option<&str>| BoneSpec {
            name: name.into(),
            parent: parent.map(Into::into),
            head: DVec3::ZERO,
            tail: DVec3::Y,
            roll: 0.0,
        };
        Skeleton::new(vec![b("root", None), b("knee", Some("root"))]).expect("skeleton")
    }

    fn knee(keys: Vec<(f64, [f64; 3])>, looped: bool) -> Keyframes {
        Keyframes {
            duration: 2.0,
            looped,
            ramp: 0.0,
            tracks: vec![Track {
                bone: "knee".into(),
                angles: Angles::Euler,
                keys,
            }],
            root: vec![],
        }
    }

    fn knee_degrees(m: &Motion, t: f64) -> f64 {
        let q = m.sample(t).rotations[1];
        let (axis, angle) = q.to_axis_angle();
        (angle * axis.x.signum()).to_degrees()
    }

    #[test]
    fn keys_are_hit_and_curves_are_smooth_and_periodic() {
        let m = knee(
            vec![
                (0.0, [0.0; 3]),
                (0.25, [60.0, 0.0, 0.0]),
                (0.6, [10.0, 0.0, 0.0]),
            ],
            true,
        )
        .bind(&skeleton())
        .expect("bind");
        assert!(knee_degrees(&m, 0.0).abs() < 1e-9);
        assert!((knee_degrees(&m, 0.5) - 60.0).abs() < 1e-9);
        assert!((knee_degrees(&m, 1.2) - 10.0).abs() < 1e-9);
        // periodic: t and t + duration agree
        for t in [0.13, 0.77, 1.91] {
            assert!((knee_degrees(&m, t) - knee_degrees(&m, t + 2.0)).abs() < 1e-9);
        }
        // C¹ across a key and across the wrap: one-sided slopes agree
        for t in [0.5, 1.2, 0.0 + 2.0] {
            let e = 1e-5;
            let left = (knee_degrees(&m, t) - knee_degrees(&m, t - e)) / e;
            let right = (knee_degrees(&m, t + e) - knee_degrees(&m, t)) / e;
            assert!(
                (left - right).abs() < 0.01 * (1.0 + left.abs()),
                "{t}: {left} {right}"
            );
        }
    }

    #[test]
    fn one_shot_motions_hold_their_last_pose_and_ramp_from_rest() {
        let mut k = knee(vec![(0.0, [0.0; 3]), (1.0, [90.0, 0.0, 0.0])], false);
        k.ramp = 0.4;
        let m = k.bind(&skeleton()).expect("bind");
        assert!((knee_degrees(&m, 2.0) - 90.0).abs() < 1e-9);
        assert!((knee_degrees(&m, 5.0) - 90.0).abs() < 1e-9);
        assert_eq!(m.sample(0.0), Pose::rest(2));
    }

    #[test]
    fn hinge_angles_are_anatomical() {
        // an elbow bent 30° at rest; a Hinge key of 90 makes the forearm perpendicular to
        // the upper arm, about the rest plane's normal
        let b = |name: &str, parent: Option<&str>, head: DVec3, tail: DVec3| BoneSpec {
            name: name.into(),
            parent: parent.map(Into::into),
            head,
            tail,
            roll: 0.0,
        };
        let bent = DVec3::new(30f64.to_radians().cos(), 30f64.to_radians().sin(), 0.0);
        let s = Skeleton::new(vec![
            b("upper", None, DVec3::ZERO, DVec3::X),
            b("lower", Some("upper"), DVec3::X, DVec3::X + bent),
        ])
        .expect("skeleton");
        let (axis, rest) = s.hinge(1).expect("bent");
        assert!((rest - 30f64.to_radians()).abs() < 1e-12 && axis.distance(DVec3::Z) < 1e-12);
        let m = Keyframes {
            duration: 1.0,
            looped: false,
            ramp: 0.0,
            tracks: vec![Track {
                bone: "lower".into(),
                angles: Angles::Hinge,
                keys: vec![(0.0, [90.0, 0.0, 0.0])],
            }],
            root: vec![],
        }
        .bind(&s)
        .expect("bind");
        let pose = m.sample(0.3);
        let forearm = pose.rotations[1] * bent;
        assert!(forearm.distance(DVec3::Y) < 1e-12, "{forearm}");
        // a straight joint has no hinge
        let straight = Skeleton::new(vec![
            b("upper", None, DVec3::ZERO, DVec3::X),
            b("lower", Some("upper"), DVec3::X, 2.0 * DVec3::X),
        ])
        .expect("skeleton");
        let k = Keyframes {
            duration: 1.0,
            looped: false,
            ramp: 0.0,
            tracks: vec![Track {
                bone: "lower".into(),
                angles: Angles::Hinge,
                keys: vec![(0.0, [90.0, 0.0, 0.0])],
            }],
            root: vec![],
        };
        assert!(
            k.bind(&straight)
                .expect_err("straight")
                .to_string()
                .contains("Euler")
        );
    }

    #[test]
    fn bad_motions_name_the_track_and_key() {
        let s = skeleton();
        let unknown = Keyframes {
            tracks: vec![Track {
                bone: "elbow".into(),
                angles: Angles::Euler,
                keys: vec![(0.0, [0.0; 3])],
            }],
            ..knee(vec![], true)
        };
        let e = unknown.bind(&s).expect_err("unknown bone").to_string();
        assert!(e.contains("`elbow`") && e.contains("root, knee"), "{e}");
        let order = knee(vec![(0.5, [0.0; 3]), (0.2, [1.0, 0.0, 0.0])], true);
        let e = order.bind(&s).expect_err("order").to_string();
        assert!(e.contains("key 1") && e.contains("increasing"), "{e}");
        let wrap = knee(vec![(0.0, [0.0; 3]), (1.0, [1.0, 0.0, 0.0])], true);
        assert!(
            wrap.bind(&s)
                .expect_err("phase 1")
                .to_string()
                .contains("phase 0 again")
        );
        let huge = knee(vec![(0.0, [1e4, 0.0, 0.0])], true);
        assert!(
            huge.bind(&s)
                .expect_err("angle")
                .to_string()
                .contains("360")
        );
        let mut neg = knee(vec![(0.0, [0.0; 3])], true);
        neg.duration = 0.0;
        assert!(
            neg.bind(&s)
                .expect_err("duration")
                .to_string()
                .contains("duration")
        );
    }
}
