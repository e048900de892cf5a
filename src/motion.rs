//! The figure's motion: its rig, the skinning of the tissue layers, and the pose handed to
//! the skin engine before each step.

use crate::input::{InputKind, clip, read_text};
use crate::scene::{MotionSource, MotionSpec};
use anyhow::{Context, Result, bail};
use glam::{DQuat, DVec3};
use skin_sim::TissueMesh;
use snug_rig::{
    Bvh, Keyframes, Motion, Rig, RigError, RigidTransform, SkinWeights, SkinningMethod,
    skin_points, skin_rotations,
};
use std::collections::BinaryHeap;
use std::path::Path;

/// The largest share of tets a pose's skinned rest shape may invert.
pub const MAX_INVERTED_SHARE: f64 = 0.05;

/// Poses sampled per second of motion when a motion is checked for inverted tets.
const CHECK_SAMPLES_PER_SECOND: f64 = 30.0;

/// A rigged figure in motion: what the runner needs each step.
///
/// Only the tissue vertices the simulation reads are skinned: the skin layer (the surface the
/// garment meets and the outputs show) and every vertex of a simulated tet; the inner-layer
/// vertices outside the regions, which no tet uses, stay at their bind positions. Skinning
/// rotations (which turn the gravity support) are computed for the free vertices alone.
#[derive(Debug)]
pub struct FigureMotion {
    rig: Rig,
    motion: Motion,
    method: SkinningMethod,
    start: f64,
    transforms: Vec<RigidTransform>,
    worst_inverted: usize,
    /// The tissue vertices skinned, their bind positions and weights.
    used: Vec<usize>,
    used_rest: Vec<DVec3>,
    used_weights: SkinWeights,
    used_x: Vec<DVec3>,
    /// The free tissue vertices and their weights.
    free: Vec<usize>,
    free_weights: SkinWeights,
    free_r: Vec<DQuat>,
    /// Every tissue vertex's skinned position (bind for those not skinned) and rotation
    /// (identity for those not free).
    x: Vec<DVec3>,
    r: Vec<DQuat>,
}

/// Reads a keyframe motion file.
fn read_keyframes(path: &Path) -> Result<Keyframes> {
    let text = read_text(path, InputKind::Keyframes)?;
    ron::Options::default().from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}:{}:{}: {} (a motion file holds `Keyframes(duration: .., tracks: [..])`; see docs/motions.md)",
            path.display(),
            e.span.start.line,
            e.span.start.col,
            clip(&e.code.to_string())
        )
    })
}

impl FigureMotion {
    /// Binds a scene's motion to the figure's rig and checks that the skinning can follow it
    /// (see [`FigureMotion::worst_inverted_rest_tets`]).
    pub fn new(spec: &MotionSpec, rig: Rig, mesh: &TissueMesh) -> Result<Self> {
        let motion = match &spec.source {
            MotionSource::File(p) => read_keyframes(p)?
                .bind(&rig.skeleton)
                .with_context(|| format!("in motion file {}", p.display()))?,
            MotionSource::Keyframes(k) => k.bind(&rig.skeleton).context("in `motion.source`")?,
            MotionSource::Bvh { file, map } => {
                let text = read_text(file, InputKind::Bvh)?;
                Bvh::parse(file, &text)
                    .map_err(|e| anyhow::anyhow!("{}", clip(&e.to_string())))?
                    .retarget(&rig.skeleton, map)
                    .with_context(|| format!("mapping BVH file {} onto the rig", file.display()))?
            }
        };
        let n = mesh.positions.len();
        let nv = rig.weights.len();
        if nv == 0 || n % nv != 0 {
            bail!(
                "the rig has weights for {nv} skin vertices, but the tissue has {n} vertices \
                 (three layers of the skin's vertices)"
            );
        }
        let mut in_use = vec![false; n];
        for t in &mesh.tets {
            for &i in t {
                in_use[i as usize] = true;
            }
        }
        for i in 0..mesh.surface_vertices as u32 {
            in_use[mesh.skin_vertex(i) as usize] = true;
        }
        let used: Vec<usize> = (0..n).filter(|&i| in_use[i]).collect();
        let free: Vec<usize> = (0..n).filter(|&i| in_use[i] && !mesh.fixed[i]).collect();
        let of_skin = |v: &[usize]| v.iter().map(|&i| i % nv).collect::<Vec<_>>();
        let mut fm = FigureMotion {
            transforms: Vec::with_capacity(rig.skeleton.len()),
            used_rest: used.iter().map(|&i| mesh.positions[i]).collect(),
            used_weights: rig.weights.select(&of_skin(&used)),
            used_x: vec![DVec3::ZERO; used.len()],
            free_weights: rig.weights.select(&of_skin(&free)),
            free_r: vec![DQuat::IDENTITY; free.len()],
            x: mesh.positions.clone(),
            r: vec![DQuat::IDENTITY; n],
            used,
            free,
            rig,
            motion,
            method: spec.skinning,
            start: spec.start,
            worst_inverted: 0,
        };
        fm.check_poses(mesh)?;
        Ok(fm)
    }

    /// The skinned positions of the tissue vertices at simulated time `t` (see
    /// [`FigureMotion`] for which are skinned; the others are at their bind positions).
    pub fn positions_at(&mut self, t: f64) -> &[DVec3] {
        let pose = self.motion.sample((t - self.start).max(0.0));
        self.rig
            .skeleton
            .skinning_transforms(&pose, &mut self.transforms);
        skin_points(
            self.method,
            &self.used_weights,
            &self.transforms,
            &self.used_rest,
            &mut self.used_x,
        );
        for (&i, p) in self.used.iter().zip(&self.used_x) {
            self.x[i] = *p;
        }
        &self.x
    }

    /// The skinned positions and rotations of the tissue vertices at simulated time `t` (the
    /// rotations of the free vertices; the identity elsewhere).
    pub fn pose_at(&mut self, t: f64) -> (&[DVec3], &[DQuat]) {
        self.positions_at(t);
        skin_rotations(&self.free_weights, &self.transforms, &mut self.free_r);
        for (&i, q) in self.free.iter().zip(&self.free_r) {
            self.r[i] = *q;
        }
        (&self.x, &self.r)
    }

    /// The index of the bone named `name`, or an error naming it.
    pub fn bone_index(&self, name: &str) -> Result<usize> {
        Ok(self.rig.skeleton.require(name, "`landmarks`")?)
    }

    /// Bone `bone`'s skinning transform (bind → posed) of the pose last computed by
    /// [`FigureMotion::positions_at`] or [`FigureMotion::pose_at`].
    pub fn bone_transform(&self, bone: usize) -> RigidTransform {
        self.transforms
            .get(bone)
            .copied()
            .unwrap_or(RigidTransform::IDENTITY)
    }

    /// `(first, period)`: the cycles of a looped motion, each `period` s long, the first
    /// starting at `first` s of simulated time (after the ramp); none for a motion that plays
    /// once.
    pub fn cycles(&self) -> Option<(f64, f64)> {
        self.motion.looped().then(|| {
            (
                self.start + self.motion.ramp().max(0.0),
                self.motion.duration(),
            )
        })
    }

    /// Simulated time of the motion's end (one cycle of a looped one), s.
    pub fn end_time(&self) -> f64 {
        self.start + self.motion.ramp().max(0.0) + self.motion.duration()
    }

    /// Samples the motion and refuses it where the skinning cannot follow it: a pose that
    /// inverts a tet whose four vertices all follow the skeleton (the simulation cannot undo
    /// it), or more than [`MAX_INVERTED_SHARE`] of all tets (a joint bent far past what the
    /// weights allow). Tets with free vertices that the skinned rest shape inverts (the crease
    /// of a strongly bent elbow) are left to the simulation, whose volume constraint keeps
    /// them positive.
    fn check_poses(&mut self, mesh: &TissueMesh) -> Result<()> {
        let span = self.motion.ramp() + self.motion.duration();
        let n = ((span * CHECK_SAMPLES_PER_SECOND).ceil() as usize).clamp(2, 2000);
        self.worst_inverted = 0;
        for s in 0..=n {
            let t = self.start + span * s as f64 / n as f64;
            let x = self.positions_at(t).to_vec();
            let mut inverted = 0;
            for (k, tet) in mesh.tets.iter().enumerate() {
                let [a, b, c, d] = tet.map(|i| x[i as usize]);
                let v = (b - a).dot((c - a).cross(d - a)) / 6.0;
                if !(v.is_nan() || v <= 0.0) {
                    continue;
                }
                inverted += 1;
                let kinematic = tet.iter().all(|&i| mesh.fixed[i as usize]);
                if kinematic || inverted as f64 > MAX_INVERTED_SHARE * mesh.tets.len() as f64 {
                    let surf = mesh.tet_triangle[k];
                    let tri = mesh.surface_triangles[surf as usize];
                    let bone = self.rig.weights.dominant(tri[0] as usize);
                    bail!(
                        "the motion inverts the skinned tissue at t = {t:.2} s: {} (tet {k} under \
                         skin triangle {surf}, near bone `{}`, at {:.3?} m, volume {v:.2e} m³); \
                         bend that joint less or check the rig's weights there",
                        if kinematic {
                            "a tet that follows the skeleton entirely".to_string()
                        } else {
                            format!("more than {:.0} % of the tets", 100.0 * MAX_INVERTED_SHARE)
                        },
                        self.rig.skeleton.names()[bone],
                        a.to_array()
                    );
                }
            }
            self.worst_inverted = self.worst_inverted.max(inverted);
        }
        Ok(())
    }

    /// The most tets that one sampled pose's skinned rest shape inverts (left to the
    /// simulation; see [`FigureMotion::new`]).
    pub fn worst_inverted_rest_tets(&self) -> usize {
        self.worst_inverted
    }
}

/// The figure's rig, checked against its skin surface.
pub fn load_rig(path: &Path, skin_vertices: usize) -> Result<Rig> {
    let text = read_text(path, InputKind::Rig)?;
    let rig = Rig::from_json_str(&text).map_err(|e| match e {
        RigError::Parse { message, .. } => {
            anyhow::anyhow!("{}: not a rig file: {}", path.display(), clip(&message))
        }
        other => other.into(),
    })?;
    rig.weights
        .check_vertex_count(skin_vertices)
        .with_context(|| format!("rig {}", path.display()))?;
    Ok(rig)
}

/// The skin vertices whose dominant bone is one of `names`, grown by `margin` metres along the
/// surface's edges.
pub fn bone_vertices(
    rig: &Rig,
    names: &[String],
    margin: f64,
    positions: &[DVec3],
    triangles: &[[u32; 3]],
) -> Result<Vec<u32>> {
    let mut wanted = vec![false; rig.skeleton.len()];
    for n in names {
        wanted[rig.skeleton.require(n, "region `Bones`")?] = true;
    }
    let nv = positions.len();
    let mut adjacency: Vec<Vec<u32>> = vec![Vec::new(); nv];
    for t in triangles {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            adjacency[a as usize].push(b);
            adjacency[b as usize].push(a);
        }
    }
    // Dijkstra from every ruled vertex, out to `margin`
    #[derive(PartialEq)]
    struct Item(f64, u32);
    impl Eq for Item {}
    impl PartialOrd for Item {
        fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
            Some(self.cmp(o))
        }
    }
    impl Ord for Item {
        fn cmp(&self, o: &Self) -> std::cmp::Ordering {
            o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
        }
    }
    let mut dist = vec![f64::INFINITY; nv];
    let mut heap = BinaryHeap::new();
    for v in 0..nv {
        if wanted[rig.weights.dominant(v)] {
            dist[v] = 0.0;
            heap.push(Item(0.0, v as u32));
        }
    }
    if heap.is_empty() {
        bail!("region `Bones({names:?})`: no skin vertex is ruled by these bones");
    }
    while let Some(Item(d, v)) = heap.pop() {
        if d > dist[v as usize] {
            continue;
        }
        for &w in &adjacency[v as usize] {
            let nd = d + positions[v as usize].distance(positions[w as usize]);
            if nd <= margin && nd < dist[w as usize] {
                dist[w as usize] = nd;
                heap.push(Item(nd, w));
            }
        }
    }
    Ok((0..nv as u32)
        .filter(|&v| dist[v as usize].is_finite())
        .collect())
}

/// Extends surface weights to the vertices refinement added (`(vertex, [a, b])`, in order).
pub fn extend_weights(weights: &mut SkinWeights, midpoints: &[skin_sim::refine::Midpoint]) {
    for m in midpoints {
        debug_assert_eq!(m.vertex as usize, weights.len());
        weights.push_midpoint(m.parents[0] as usize, m.parents[1] as usize);
    }
}
