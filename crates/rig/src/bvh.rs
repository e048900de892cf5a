//! BVH motion capture files: the hierarchy and frames parsed, and retargeted onto a rig by a
//! map of joint names to bone names.
//!
//! A BVH joint's rotation is given in its parent's frame, which in the file's rest pose (the
//! offsets, usually a T-pose) is aligned with the world, as snug-rig's poses are. Retargeting
//! turns each mapped bone so that it points where its BVH joint points: its world rotation is
//! the joint's world rotation times the rest-pose turn from the rig's bone direction to the
//! BVH bone direction; unmapped bones follow their parents. The root translation is the BVH
//! root's motion from its first frame, scaled to metres.

use crate::error::RigError;
use crate::motion::Motion;
use crate::pose::Pose;
use crate::skeleton::Skeleton;
use glam::{DQuat, DVec3};
use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The largest BVH file read, bytes.
pub const MAX_BVH_BYTES: u64 = 256 << 20;

/// One channel of a BVH joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Channel {
    Position(usize),
    Rotation(usize),
}

/// A BVH joint.
#[derive(Clone, Debug)]
struct Joint {
    name: String,
    parent: Option<usize>,
    channels: Vec<Channel>,
    /// First channel's column in a frame.
    column: usize,
    /// Offsets of the joint's children (joints and end sites), for its rest direction.
    child_offsets: Vec<(Option<usize>, DVec3)>,
}

/// A parsed BVH file.
#[derive(Clone, Debug)]
pub struct Bvh {
    joints: Vec<Joint>,
    frame_time: f64,
    frames: Vec<Vec<f64>>,
}

/// How a BVH file is put on a rig.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize))]
pub struct BvhMapping {
    /// BVH joint name → rig bone name. Every name must exist on its side.
    pub names: HashMap<String, String>,
    /// Metres per BVH length unit (default 0.01: centimetres).
    #[cfg_attr(feature = "serde", serde(default = "default_scale"))]
    pub scale: f64,
    /// Drop the root's horizontal travel (a treadmill; default `true`).
    #[cfg_attr(feature = "serde", serde(default = "default_true"))]
    pub in_place: bool,
    /// Play the frames in a loop (default `true`).
    #[cfg_attr(feature = "serde", serde(default = "default_true"))]
    pub looped: bool,
    /// Ramp from the rig's rest pose into the motion, s (default 0.5).
    #[cfg_attr(feature = "serde", serde(default = "default_ramp"))]
    pub ramp: f64,
}

#[cfg(feature = "serde")]
fn default_scale() -> f64 {
    0.01
}
#[cfg(feature = "serde")]
fn default_true() -> bool {
    true
}
#[cfg(feature = "serde")]
fn default_ramp() -> f64 {
    0.5
}

struct Lines<'a> {
    path: &'a Path,
    tokens: Vec<(usize, &'a str)>,
    at: usize,
}

impl<'a> Lines<'a> {
    fn new(path: &'a Path, text: &'a str) -> Self {
        let tokens = text
            .lines()
            .enumerate()
            .flat_map(|(i, l)| l.split_whitespace().map(move |t| (i + 1, t)))
            .collect();
        Lines {
            path,
            tokens,
            at: 0,
        }
    }

    fn line(&self) -> usize {
        self.tokens
            .get(self.at.min(self.tokens.len().saturating_sub(1)))
            .map_or(0, |t| t.0)
    }

    fn err(&self, problem: impl Into<String>) -> RigError {
        RigError::Bvh {
            path: self.path.to_path_buf(),
            line: self.line(),
            problem: problem.into(),
        }
    }

    /// An error at the token just read.
    fn err_last(&self, problem: impl Into<String>) -> RigError {
        RigError::Bvh {
            path: self.path.to_path_buf(),
            line: self
                .tokens
                .get(self.at.saturating_sub(1))
                .map_or(0, |t| t.0),
            problem: problem.into(),
        }
    }

    fn next(&mut self, what: &str) -> Result<&'a str, RigError> {
        match self.tokens.get(self.at) {
            Some(&(_, t)) => {
                self.at += 1;
                Ok(t)
            }
            None => Err(self.err(format!("the file ends where {what} should be"))),
        }
    }

    fn expect(&mut self, word: &str) -> Result<(), RigError> {
        let t = self.next(word)?;
        if t.eq_ignore_ascii_case(word) {
            Ok(())
        } else {
            self.at -= 1;
            Err(self.err(format!("expected `{word}`, found `{t}`")))
        }
    }

    fn number(&mut self, what: &str) -> Result<f64, RigError> {
        let t = self.next(what)?;
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => {
                self.at -= 1;
                Err(self.err(format!("{what}: `{t}` is not a finite number")))
            }
        }
    }

    fn peek(&self) -> Option<&'a str> {
        self.tokens.get(self.at).map(|t| t.1)
    }
}

impl Bvh {
    /// Reads and parses a BVH file. Errors give the file and line: a missing `HIERARCHY` or
    /// `MOTION` section, a malformed joint, a channel name or count that is wrong, a frame
    /// time that is not positive, a frame count that disagrees with the data.
    pub fn from_file(path: &Path) -> Result<Self, RigError> {
        let file = std::fs::File::open(path).map_err(|source| RigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut text = String::new();
        file.take(MAX_BVH_BYTES + 1)
            .read_to_string(&mut text)
            .map_err(|source| RigError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        if text.len() as u64 > MAX_BVH_BYTES {
            return Err(RigError::TooLarge {
                path: path.to_path_buf(),
                kind: "BVH motion file",
                limit_mb: MAX_BVH_BYTES >> 20,
            });
        }
        Self::parse(path, &text)
    }

    /// Parses BVH text; `path` only names the source in errors.
    pub fn parse(path: &Path, text: &str) -> Result<Self, RigError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut l = Lines::new(path, text);
        l.expect("HIERARCHY")?;
        l.expect("ROOT")?;
        let mut joints: Vec<Joint> = Vec::new();
        let mut columns = 0usize;
        Self::joint(&mut l, None, &mut joints, &mut columns)?;
        l.expect("MOTION")?;
        l.expect("Frames:")?;
        let count = l.number("the frame count")?;
        if count.fract() != 0.0 || count < 1.0 {
            return Err(l.err_last(format!(
                "frame count {count} is not a positive whole number"
            )));
        }
        l.expect("Frame")?;
        l.expect("Time:")?;
        let frame_time = l.number("the frame time")?;
        if frame_time <= 0.0 {
            return Err(l.err_last(format!("frame time {frame_time} s is not positive")));
        }
        let mut frames = Vec::with_capacity(count as usize);
        for f in 0..count as usize {
            let mut row = Vec::with_capacity(columns);
            for c in 0..columns {
                if l.peek().is_none() {
                    return Err(l.err(format!(
                        "the file ends in frame {} of {count} (value {} of {columns})",
                        f + 1,
                        c + 1
                    )));
                }
                row.push(l.number("a channel value")?);
            }
            frames.push(row);
        }
        if l.peek().is_some() {
            return Err(l.err(format!(
                "more values than {count} frames of {columns} channels; check `Frames:` and the channel counts"
            )));
        }
        Ok(Bvh {
            joints,
            frame_time,
            frames,
        })
    }

    fn joint(
        l: &mut Lines<'_>,
        parent: Option<usize>,
        joints: &mut Vec<Joint>,
        columns: &mut usize,
    ) -> Result<usize, RigError> {
        let name = l.next("a joint name")?.to_string();
        if joints.iter().any(|j| j.name == name) {
            return Err(l.err(format!("a second joint named `{name}`")));
        }
        l.expect("{")?;
        l.expect("OFFSET")?;
        let offset = DVec3::new(
            l.number("OFFSET x")?,
            l.number("OFFSET y")?,
            l.number("OFFSET z")?,
        );
        l.expect("CHANNELS")?;
        let n = l.number("the channel count")?;
        if !(n.fract() == 0.0 && (0.0..=6.0).contains(&n)) {
            return Err(l.err_last(format!("joint `{name}`: channel count {n} is not 0–6")));
        }
        let mut channels = Vec::with_capacity(n as usize);
        for _ in 0..n as usize {
            let c = l.next("a channel name")?;
            let ch = match c.to_ascii_lowercase().as_str() {
                "xposition" => Channel::Position(0),
                "yposition" => Channel::Position(1),
                "zposition" => Channel::Position(2),
                "xrotation" => Channel::Rotation(0),
                "yrotation" => Channel::Rotation(1),
                "zrotation" => Channel::Rotation(2),
                _ => {
                    l.at -= 1;
                    return Err(l.err(format!(
                        "joint `{name}`: `{c}` is not a channel (Xposition … Zrotation); the channel count may be wrong"
                    )));
                }
            };
            channels.push(ch);
        }
        let index = joints.len();
        joints.push(Joint {
            name: name.clone(),
            parent,
            channels,
            column: *columns,
            child_offsets: Vec::new(),
        });
        *columns += n as usize;
        if let Some(p) = parent {
            joints[p].child_offsets.push((Some(index), offset));
        }
        loop {
            match l.next("`JOINT`, `End Site` or `}`")? {
                "}" => return Ok(index),
                t if t.eq_ignore_ascii_case("JOINT") => {
                    Self::joint(l, Some(index), joints, columns)?;
                }
                t if t.eq_ignore_ascii_case("End") => {
                    l.expect("Site")?;
                    l.expect("{")?;
                    l.expect("OFFSET")?;
                    let end = DVec3::new(
                        l.number("OFFSET x")?,
                        l.number("OFFSET y")?,
                        l.number("OFFSET z")?,
                    );
                    l.expect("}")?;
                    joints[index].child_offsets.push((None, end));
                }
                t => {
                    l.at -= 1;
                    return Err(l.err(format!(
                        "joint `{name}`: expected `JOINT`, `End Site` or `}}`, found `{t}`"
                    )));
                }
            }
        }
    }

    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// Seconds per frame.
    pub fn frame_time(&self) -> f64 {
        self.frame_time
    }

    /// Joint names in file order.
    pub fn joint_names(&self) -> impl Iterator<Item = &str> {
        self.joints.iter().map(|j| j.name.as_str())
    }

    /// Each joint's world rotation and the root position in frame `f`.
    fn world(&self, f: usize) -> (Vec<DQuat>, DVec3) {
        let row = &self.frames[f];
        let mut world = Vec::with_capacity(self.joints.len());
        let mut root = DVec3::ZERO;
        for j in &self.joints {
            let mut local = DQuat::IDENTITY;
            for (k, ch) in j.channels.iter().enumerate() {
                let v = row[j.column + k];
                match *ch {
                    Channel::Position(a) if j.parent.is_none() => root[a] = v,
                    Channel::Position(_) => {}
                    Channel::Rotation(a) => {
                        let r = v.to_radians();
                        local *= match a {
                            0 => DQuat::from_rotation_x(r),
                            1 => DQuat::from_rotation_y(r),
                            _ => DQuat::from_rotation_z(r),
                        };
                    }
                }
            }
            world.push(match j.parent {
                None => local,
                Some(p) => world[p] * local,
            });
        }
        (world, root)
    }

    /// Retargets the frames onto `skeleton` (see the module docs) and makes a [`Motion`].
    /// Errors name the map entry: a BVH joint or a rig bone that does not exist, two joints
    /// on one bone.
    pub fn retarget(&self, skeleton: &Skeleton, map: &BvhMapping) -> Result<Motion, RigError> {
        let source = |name: &str| PathBuf::from(format!("BVH name map entry `{name}`"));
        if !(map.scale.is_finite() && map.scale > 0.0) {
            return Err(RigError::Parameter {
                field: "scale",
                value: map.scale,
                expected: "metres per BVH unit, > 0 (0.01 for centimetres)",
            });
        }
        let mut bone_joint: Vec<Option<usize>> = vec![None; skeleton.len()];
        let mut entries: Vec<(&String, &String)> = map.names.iter().collect();
        entries.sort();
        for (joint, bone) in entries {
            let Some(j) = self.joints.iter().position(|x| &x.name == joint) else {
                let names: Vec<&str> = self.joint_names().collect();
                return Err(RigError::Bvh {
                    path: source(joint),
                    line: 0,
                    problem: format!(
                        "the BVH file has no joint `{joint}` (joints: {})",
                        names.join(", ")
                    ),
                });
            };
            let b = skeleton.require(bone, &format!("BVH name map entry `{joint}`"))?;
            if bone_joint[b].is_some() {
                return Err(RigError::Bvh {
                    path: source(joint),
                    line: 0,
                    problem: format!("a second BVH joint mapped onto bone `{bone}`"),
                });
            }
            bone_joint[b] = Some(j);
        }
        // rest-pose turn from each mapped bone's direction to its joint's direction
        let align: Vec<DQuat> = (0..skeleton.len())
            .map(|b| {
                let Some(j) = bone_joint[b] else {
                    return DQuat::IDENTITY;
                };
                let joint = &self.joints[j];
                // the mapped child joint's offset if there is one, else the first child's
                let mapped_child = joint
                    .child_offsets
                    .iter()
                    .find(|(c, _)| c.is_some_and(|c| bone_joint.contains(&Some(c))));
                let dir = mapped_child
                    .or(joint.child_offsets.first())
                    .map(|&(_, o)| o)
                    .unwrap_or(DVec3::ZERO);
                if skeleton.parents()[b].is_none() || dir.length() < 1e-9 {
                    DQuat::IDENTITY
                } else {
                    DQuat::from_rotation_arc(skeleton.direction(b), dir.normalize())
                }
            })
            .collect();
        let (_, root0) = self.world(0);
        let mut poses = Vec::with_capacity(self.frames.len());
        for f in 0..self.frames.len() {
            let (world, root) = self.world(f);
            let mut rig_world: Vec<DQuat> = Vec::with_capacity(skeleton.len());
            let mut rotations = Vec::with_capacity(skeleton.len());
            for b in 0..skeleton.len() {
                let parent_world = skeleton.parents()[b].map_or(DQuat::IDENTITY, |p| rig_world[p]);
                let w = match bone_joint[b] {
                    Some(j) => (world[j] * align[b]).normalize(),
                    None => parent_world,
                };
                rotations.push((parent_world.inverse() * w).normalize());
                rig_world.push(w);
            }
            let mut d = (root - root0) * map.scale;
            if map.in_place {
                d.x = 0.0;
                d.z = 0.0;
            }
            poses.push(Pose {
                root_translation: d,
                rotations,
            });
        }
        Motion::from_frames(self.frame_time, poses, map.looped, map.ramp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::BoneSpec;

    const TWO_JOINTS: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Arm
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 30 0 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 90 0 0 0 0 0 0 0
0 95 0 0 0 0 90 0 0
";

    fn rig() -> Skeleton {
        // the rig's arm hangs down at rest; the BVH's arm is horizontal (a T-pose)
        let b = BoneSpec::new;
        Skeleton::new(vec![
            b("pelvis", None, [0.0, 0.9, 0.0], [0.0, 1.0, 0.0]),
            b("upperarm", Some("pelvis"), [0.0, 1.0, 0.0], [0.0, 0.7, 0.0]),
        ])
        .expect("rig")
    }

    fn map() -> BvhMapping {
        BvhMapping {
            names: [("Hips", "pelvis"), ("Arm", "upperarm")]
                .into_iter()
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .collect(),
            scale: 0.01,
            in_place: true,
            looped: false,
            ramp: 0.0,
        }
    }

    #[test]
    fn frames_are_retargeted_onto_the_rig() {
        let bvh = Bvh::parse(Path::new("t.bvh"), TWO_JOINTS).expect("parse");
        assert_eq!(bvh.frame_count(), 2);
        let motion = bvh.retarget(&rig(), &map()).expect("retarget");
        assert!((motion.duration() - 0.5).abs() < 1e-12);
        let s = rig();
        let mut t = Vec::new();
        // frame 0: the BVH's T-pose: the rig's arm points along +X
        s.skinning_transforms(&motion.sample(0.0), &mut t);
        let hand = t[1].apply(s.tails()[1]);
        assert!(hand.distance(DVec3::new(0.3, 1.0, 0.0)) < 1e-9, "{hand}");
        // frame 1: the arm turned 90° about Z (up), the root 5 cm higher
        s.skinning_transforms(&motion.sample(0.5), &mut t);
        let hand = t[1].apply(s.tails()[1]);
        assert!(hand.distance(DVec3::new(0.0, 1.35, 0.0)) < 1e-9, "{hand}");
    }

    #[test]
    fn bad_files_name_the_line() {
        let cases = [
            (
                TWO_JOINTS.replace("Frame Time: 0.5", "Frame Time: 0"),
                "bvh:18:",
                "not positive",
            ),
            (
                TWO_JOINTS.replace("CHANNELS 3", "CHANNELS 4"),
                "bvh:10:",
                "not a channel",
            ),
            (
                TWO_JOINTS.replace("0 95 0 0 0 0 90 0 0", "0 95 0 0 0 0 90 0"),
                "bvh:20:",
                "ends in frame 2",
            ),
            (
                TWO_JOINTS.replace("Frames: 2", "Frames: 1"),
                "bvh:20:",
                "more values",
            ),
            (
                TWO_JOINTS.replace("MOTION", "MOTON"),
                "bvh:16:",
                "expected `MOTION`",
            ),
        ];
        for (text, line, want) in cases {
            let e = Bvh::parse(Path::new("t.bvh"), &text)
                .expect_err(want)
                .to_string();
            assert!(e.contains(line) && e.contains(want), "{e}");
        }
        let bvh = Bvh::parse(Path::new("t.bvh"), TWO_JOINTS).expect("parse");
        let mut m = map();
        m.names.insert("Leg".into(), "thigh".into());
        let e = bvh
            .retarget(&rig(), &m)
            .expect_err("missing joint")
            .to_string();
        assert!(
            e.contains("no joint `Leg`") && e.contains("Hips, Arm"),
            "{e}"
        );
        let mut m = map();
        m.names.insert("Arm".into(), "forearm".into());
        let e = bvh
            .retarget(&rig(), &m)
            .expect_err("missing bone")
            .to_string();
        assert!(e.contains("`forearm`"), "{e}");
    }
}
