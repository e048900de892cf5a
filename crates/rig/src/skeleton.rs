//! The skeleton: bones with a head (the joint they turn about), a tail and a parent, and the
//! rig file that carries a skeleton and its skinning weights (`rig.json`).

use crate::error::RigError;
use crate::weights::SkinWeights;
use glam::DVec3;
use std::collections::HashMap;
use std::io::Read;
use std::path::Path;

/// The largest rig file read, bytes (a 53-bone rig for a 13,380-vertex figure is 0.3 MB).
pub const MAX_RIG_BYTES: u64 = 64 << 20;

/// Bones in parent-before-child order. Bone `i`'s rest frame is aligned with the world axes
/// and sits at its head; a pose rotates each bone about its head in its parent's frame.
#[derive(Clone, Debug)]
pub struct Skeleton {
    names: Vec<String>,
    parents: Vec<Option<usize>>,
    heads: Vec<DVec3>,
    tails: Vec<DVec3>,
    rolls: Vec<f64>,
    index: HashMap<String, usize>,
}

/// One bone as the builder takes it.
#[derive(Clone, Debug, PartialEq)]
pub struct BoneSpec {
    /// Unique name.
    pub name: String,
    /// Parent bone's name; `None` for the root (exactly one bone).
    pub parent: Option<String>,
    /// The joint the bone turns about, m.
    pub head: DVec3,
    /// The bone's far end, m.
    pub tail: DVec3,
    /// Blender's roll about head→tail, rad (kept for export; poses here use world-aligned
    /// rest frames, as BVH does).
    pub roll: f64,
}

impl BoneSpec {
    /// A bone from its name, parent's name, head and tail (m), with no roll.
    pub fn new(name: &str, parent: Option<&str>, head: [f64; 3], tail: [f64; 3]) -> Self {
        BoneSpec {
            name: name.into(),
            parent: parent.map(Into::into),
            head: DVec3::from_array(head),
            tail: DVec3::from_array(tail),
            roll: 0.0,
        }
    }
}

impl Skeleton {
    /// Builds a skeleton from bones listed parents first. Errors name the bone: duplicate
    /// names, a parent listed after its child or missing, no or several roots, non-finite
    /// coordinates, a zero-length bone.
    pub fn new(bones: Vec<BoneSpec>) -> Result<Self, RigError> {
        if bones.is_empty() {
            return Err(RigError::Bone {
                index: 0,
                name: String::new(),
                problem: "the rig has no bones".into(),
            });
        }
        let mut s = Skeleton {
            names: Vec::with_capacity(bones.len()),
            parents: Vec::with_capacity(bones.len()),
            heads: Vec::with_capacity(bones.len()),
            tails: Vec::with_capacity(bones.len()),
            rolls: Vec::with_capacity(bones.len()),
            index: HashMap::with_capacity(bones.len()),
        };
        for (i, b) in bones.into_iter().enumerate() {
            let bad = |problem: String| RigError::Bone {
                index: i,
                name: b.name.clone(),
                problem,
            };
            if b.name.is_empty() {
                return Err(bad("the bone has no name".into()));
            }
            if s.index.contains_key(&b.name) {
                return Err(bad(
                    "a second bone has this name; names must be unique".into()
                ));
            }
            if !(b.head.is_finite() && b.tail.is_finite() && b.roll.is_finite()) {
                return Err(bad(format!(
                    "non-finite head {:?}, tail {:?} or roll {}",
                    b.head, b.tail, b.roll
                )));
            }
            if b.head.distance(b.tail) < 1e-6 {
                return Err(bad("head and tail coincide (a zero-length bone)".into()));
            }
            let parent = match &b.parent {
                None if i == 0 => None,
                None => {
                    return Err(bad(
                        "a second root (no parent); only the first bone may be the root".into(),
                    ));
                }
                Some(p) => match s.index.get(p) {
                    Some(&pi) => Some(pi),
                    None => {
                        return Err(bad(format!(
                            "parent `{p}` is not listed before it; list parents before children"
                        )));
                    }
                },
            };
            if i == 0 && parent.is_some() {
                return Err(bad("the first bone must be the root (no parent)".into()));
            }
            s.index.insert(b.name.clone(), i);
            s.names.push(b.name);
            s.parents.push(parent);
            s.heads.push(b.head);
            s.tails.push(b.tail);
            s.rolls.push(b.roll);
        }
        Ok(s)
    }

    /// Number of bones.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Whether there are no bones (never true for a built skeleton).
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// The bone called `name`.
    pub fn bone(&self, name: &str) -> Option<usize> {
        self.index.get(name).copied()
    }

    /// The bone called `name`, or an error naming `context` and listing bone names.
    pub fn require(&self, name: &str, context: &str) -> Result<usize, RigError> {
        self.bone(name).ok_or_else(|| RigError::UnknownBone {
            context: context.to_string(),
            name: name.to_string(),
            known: self.known_names(),
        })
    }

    /// Bone names, comma separated (for error messages).
    pub fn known_names(&self) -> String {
        self.names.join(", ")
    }

    /// Bone names in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Parent of each bone.
    pub fn parents(&self) -> &[Option<usize>] {
        &self.parents
    }

    /// Heads (joints), m.
    pub fn heads(&self) -> &[DVec3] {
        &self.heads
    }

    /// Tails, m.
    pub fn tails(&self) -> &[DVec3] {
        &self.tails
    }

    /// Blender rolls, rad.
    pub fn rolls(&self) -> &[f64] {
        &self.rolls
    }

    /// The unit direction head → tail of a bone in the rest pose.
    pub fn direction(&self, bone: usize) -> DVec3 {
        (self.tails[bone] - self.heads[bone]).normalize()
    }

    /// A bone's hinge against its parent in the rest pose: the axis normal to the plane of the
    /// two bones (turning about it by a positive angle bends the joint further) and the rest
    /// angle between them, rad. `None` for the root and for bones within 2° of straight.
    pub fn hinge(&self, bone: usize) -> Option<(DVec3, f64)> {
        let parent = self.parents[bone]?;
        let (u, l) = (self.direction(parent), self.direction(bone));
        let n = u.cross(l);
        let angle = n.length().atan2(u.dot(l));
        (angle > 2f64.to_radians()).then(|| (n.normalize(), angle))
    }

    /// Whether `bone` is `ancestor` or lies below it.
    pub fn descends_from(&self, mut bone: usize, ancestor: usize) -> bool {
        loop {
            if bone == ancestor {
                return true;
            }
            match self.parents[bone] {
                Some(p) => bone = p,
                None => return false,
            }
        }
    }
}

/// A skeleton and the skinning weights of one figure, as `rig.json` holds them.
#[derive(Clone, Debug)]
pub struct Rig {
    /// The bones.
    pub skeleton: Skeleton,
    /// Up to four weights per vertex of the figure's skin surface.
    pub weights: SkinWeights,
}

#[derive(serde::Deserialize)]
struct RigFile {
    bones: Vec<BoneFile>,
    weights: Vec<Vec<(f64, f64)>>,
}

#[derive(serde::Deserialize)]
struct BoneFile {
    name: String,
    parent: Option<String>,
    head: [f64; 3],
    tail: [f64; 3],
    roll: f64,
}

impl Rig {
    /// Reads a rig file (`rig.json`: `bones` with name, parent, head, tail, roll; `weights`,
    /// one list of `[bone, weight]` pairs per vertex). Errors name the file and the bone or
    /// vertex at fault.
    pub fn from_json_file(path: &Path) -> Result<Self, RigError> {
        let file = std::fs::File::open(path).map_err(|source| RigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut text = String::new();
        file.take(MAX_RIG_BYTES + 1)
            .read_to_string(&mut text)
            .map_err(|source| RigError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        if text.len() as u64 > MAX_RIG_BYTES {
            return Err(RigError::TooLarge {
                path: path.to_path_buf(),
                kind: "rig file",
                limit_mb: MAX_RIG_BYTES >> 20,
            });
        }
        Self::from_json_str(&text).map_err(|e| match e {
            RigError::Parse { message, .. } => RigError::Parse {
                path: path.to_path_buf(),
                message,
            },
            other => other,
        })
    }

    /// Parses a rig from JSON text (see [`Rig::from_json_file`]).
    pub fn from_json_str(text: &str) -> Result<Self, RigError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let file: RigFile = serde_json::from_str(text).map_err(|e| RigError::Parse {
            path: "<rig>".into(),
            message: e.to_string(),
        })?;
        let bones = file
            .bones
            .into_iter()
            .map(|b| BoneSpec {
                name: b.name,
                parent: b.parent,
                head: DVec3::from_array(b.head),
                tail: DVec3::from_array(b.tail),
                roll: b.roll,
            })
            .collect();
        let skeleton = Skeleton::new(bones)?;
        let weights = SkinWeights::from_pairs(&file.weights, skeleton.len())?;
        Ok(Rig { skeleton, weights })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bone(name: &str, parent: Option<&str>, head: [f64; 3], tail: [f64; 3]) -> BoneSpec {
        BoneSpec::new(name, parent, head, tail)
    }

    #[test]
    fn parents_must_come_first_and_names_be_unique() {
        let ok = Skeleton::new(vec![
            bone("root", None, [0.0; 3], [0.0, 1.0, 0.0]),
            bone("a", Some("root"), [0.0, 1.0, 0.0], [0.0, 2.0, 0.0]),
        ])
        .expect("valid");
        assert_eq!(ok.bone("a"), Some(1));
        assert!(ok.descends_from(1, 0) && !ok.descends_from(0, 1));
        let late = Skeleton::new(vec![
            bone("root", None, [0.0; 3], [0.0, 1.0, 0.0]),
            bone("a", Some("b"), [0.0; 3], [0.0, 1.0, 0.0]),
            bone("b", Some("root"), [0.0; 3], [0.0, 1.0, 0.0]),
        ]);
        let msg = late.expect_err("late parent").to_string();
        assert!(msg.contains("`a`") && msg.contains("parent `b`"), "{msg}");
        let dup = Skeleton::new(vec![
            bone("root", None, [0.0; 3], [0.0, 1.0, 0.0]),
            bone("root", Some("root"), [0.0; 3], [0.0, 1.0, 0.0]),
        ]);
        assert!(dup.expect_err("dup").to_string().contains("unique"));
        let zero = Skeleton::new(vec![bone("root", None, [0.0; 3], [0.0; 3])]);
        assert!(zero.expect_err("zero").to_string().contains("zero-length"));
        let two_roots = Skeleton::new(vec![
            bone("root", None, [0.0; 3], [0.0, 1.0, 0.0]),
            bone("r2", None, [0.0; 3], [0.0, 1.0, 0.0]),
        ]);
        assert!(
            two_roots
                .expect_err("roots")
                .to_string()
                .contains("second root")
        );
    }

    #[test]
    fn malformed_json_names_the_problem() {
        let e = Rig::from_json_str("{\"bones\": [}").expect_err("bad json");
        assert!(e.to_string().contains("line 1"), "{e}");
        let e = Rig::from_json_str(
            r#"{"bones":[{"name":"r","parent":null,"head":[0,0,0],"tail":[0,1,0],"roll":0}],
                "weights":[[[0,0.5],[3,0.5]]]}"#,
        )
        .expect_err("bone 3 out of range");
        assert!(e.to_string().contains("vertex 0"), "{e}");
    }
}
