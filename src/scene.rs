//! The RON scene format (every field, unit and default: docs/scene-format.md).

use anyhow::{Context, Result, bail};
use cloth_sim::garments::{BraSize, TrousersSize, TubeSize};
use cloth_sim::{ClothParams, Fabric, Motion, Placement};
use glam::DVec3;
use serde::Deserialize;
use skin_sim::layers::{RepairSettings, TubeParams};
use skin_sim::{LayerProportions, Region, TissueMaterial};
use std::path::{Path, PathBuf};

/// A whole scene.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Name used in titles and the report.
    pub name: String,
    /// The soft-tissue body.
    pub body: Body,
    /// The garment, written `garment: (..)` (default none: the body alone, e.g. a bare run;
    /// needs a `motion`).
    #[serde(default, deserialize_with = "present")]
    pub garment: Option<GarmentSpec>,
    /// Contact parameters.
    #[serde(default)]
    pub coupling: CouplingSpec,
    /// Time step, s (default 1/60).
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// Number of coupled steps (default 240).
    #[serde(default = "default_steps")]
    pub steps: usize,
    /// Write an OBJ frame every this many steps (default 30; 0 = only the final state).
    #[serde(default = "default_every")]
    pub output_every: usize,
    /// Camera for the pictures.
    #[serde(default)]
    pub camera: CameraSpec,
    /// Also run the garment on the rigid body (the paper's Fig. 5a/6a baseline) and write the
    /// with/without soft tissue pictures and `report.rigid_baseline` (default false; doubles
    /// the garment's cost). Ignored by `--no-skin` runs and `table1`.
    #[serde(default)]
    pub compare_rigid: bool,
    /// A region of the skin (by rest position; `Sphere`, `Box`, `Vertices` or `Union`) whose
    /// mean displacement the report gives as `skin.probe_mean_displacement_m` (default none).
    #[serde(default)]
    pub probe: Option<Region>,
    /// The figure's motion (default none: the figure stands still). Needs `body.rig`.
    #[serde(default)]
    pub motion: Option<MotionSpec>,
    /// Simulated times, s, at which to also write pictures of the state (the step ending
    /// nearest each): `garment_tT.png` and `pressure_tT.png` with a garment, and
    /// `displacement_tT.png` (default none: the final state's pictures only).
    #[serde(default)]
    pub pictures_at: Vec<f64>,
    /// Skin landmarks followed relative to a bone through the motion (e.g. the nipples
    /// relative to the thorax; `report.landmarks`; default none). Needs a `motion`.
    #[serde(default)]
    pub landmarks: Vec<crate::landmarks::LandmarkSpec>,
}

/// A field that is `Some` when it is written (as `field: value`, without `Some(..)`).
fn present<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    T::deserialize(d).map(Some)
}

fn default_bone_margin() -> f64 {
    0.02
}

/// A simulation region: skin-sim's regions, or bones of the rig.
#[derive(Clone, Debug, Deserialize, Default, PartialEq)]
pub enum RegionSpec {
    /// Every triangle.
    #[default]
    All,
    /// Triangles whose skin centroid lies in the sphere.
    Sphere {
        /// Centre in m.
        centre: [f64; 3],
        /// Radius in m.
        radius: f64,
    },
    /// Triangles whose skin centroid lies in the box.
    Box {
        /// Lower corner in m.
        min: [f64; 3],
        /// Upper corner in m.
        max: [f64; 3],
    },
    /// Triangles all of whose vertices are listed.
    Vertices(Vec<u32>),
    /// The skin whose dominant skinning bone is one of these (with `bone_margin`).
    Bones(Vec<String>),
    /// Union of regions.
    Union(Vec<RegionSpec>),
}

impl RegionSpec {
    /// Whether the region names bones anywhere.
    pub fn names_bones(&self) -> bool {
        match self {
            RegionSpec::Bones(_) => true,
            RegionSpec::Union(r) => r.iter().any(RegionSpec::names_bones),
            _ => false,
        }
    }

    /// The skin-sim region, with `Bones` resolved by `bones` (names → vertex list).
    pub fn resolve(&self, bones: &mut dyn FnMut(&[String]) -> Result<Vec<u32>>) -> Result<Region> {
        Ok(match self {
            RegionSpec::All => Region::All,
            RegionSpec::Sphere { centre, radius } => Region::Sphere {
                centre: *centre,
                radius: *radius,
            },
            RegionSpec::Box { min, max } => Region::Box {
                min: *min,
                max: *max,
            },
            RegionSpec::Vertices(v) => Region::Vertices(v.clone()),
            RegionSpec::Bones(names) => Region::Vertices(bones(names)?),
            RegionSpec::Union(r) => Region::Union(
                r.iter()
                    .map(|x| x.resolve(bones))
                    .collect::<Result<Vec<_>>>()?,
            ),
        })
    }
}

/// The figure's motion.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionSpec {
    /// Where the motion comes from.
    pub source: MotionSource,
    /// How the skin follows the bones (default `DualQuaternion`).
    #[serde(default)]
    pub skinning: snug_rig::SkinningMethod,
    /// Simulated time at which the motion (and its ramp from the rest pose) begins, s
    /// (default 0.5: after the garment's fit-in).
    #[serde(default = "default_motion_start")]
    pub start: f64,
}

fn default_motion_start() -> f64 {
    0.5
}

/// Where a motion comes from.
#[derive(Clone, Debug, Deserialize)]
pub enum MotionSource {
    /// A keyframe file (RON `Keyframes(...)`, e.g. `scenes/motions/walk.ron`), relative to the
    /// scene file.
    File(PathBuf),
    /// Keyframes written in the scene.
    Keyframes(snug_rig::Keyframes),
    /// A BVH motion-capture file (relative to the scene file) and its joint → bone map.
    Bvh {
        /// The BVH file.
        file: PathBuf,
        /// Joint names to bone names, scale, looping, ramp.
        map: snug_rig::BvhMapping,
    },
}

fn default_dt() -> f64 {
    1.0 / 60.0
}
fn default_steps() -> usize {
    240
}
fn default_every() -> usize {
    30
}

/// Body geometry and material.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    /// Where the three layers come from.
    pub shape: BodyShape,
    /// Layer proportions f2, f3.
    #[serde(default)]
    pub proportions: LayerProportions,
    /// Non-nesting repair.
    #[serde(default)]
    pub repair: RepairSettings,
    /// Active simulation region: a region of skin-sim (`All`, `Sphere`, `Box`, `Vertices`,
    /// `Union`) or `Bones([...])`, the skin whose dominant skinning bone is one of the named
    /// bones, grown by `bone_margin` (needs `rig`).
    #[serde(default)]
    pub region: RegionSpec,
    /// How far a `Bones` region reaches past the vertices its bones rule, m, along the skin
    /// (default 0.02).
    #[serde(default = "default_bone_margin")]
    pub bone_margin: f64,
    /// The figure's rig (`rig.json`: skeleton and skinning weights, path relative to the scene
    /// file); needed by `motion` and by `Bones` regions.
    #[serde(default)]
    pub rig: Option<PathBuf>,
    /// Levels of red–green refinement of the surface triangles in `region` before the layers
    /// are built (0–3, default 0): each level splits them into four, so a coarse scanned
    /// body gets finer tissue where the garment sits.
    #[serde(default)]
    pub refine: u32,
    /// Tissue material.
    #[serde(default)]
    pub material: TissueMaterial,
    /// Linear solver of the skin.
    #[serde(default)]
    pub solver: SolverSpec,
}

/// Body shapes.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum BodyShape {
    /// A procedural tube (limb, torso, hips).
    Tube(TubeParams),
    /// Three morph-target OBJs of one topology (paths relative to the scene file).
    MorphTargets {
        /// Target 1 (skeleton level).
        skeleton: PathBuf,
        /// Target 2 (muscle/subcutis boundary).
        muscle: PathBuf,
        /// Target 3 (skin).
        skin: PathBuf,
    },
}

/// Which linear solver.
#[derive(Clone, Copy, Debug, Deserialize, Default, PartialEq)]
pub enum SolverSpec {
    /// Preconditioned CG (default).
    #[default]
    Cg,
    /// faer sparse Cholesky.
    Cholesky,
}

/// The garment.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GarmentSpec {
    /// Its shape.
    pub shape: GarmentShape,
    /// Where it sits (centre, axis).
    #[serde(default)]
    pub placement: Placement,
    /// Fabric: a preset name or explicit values.
    pub fabric: FabricSpec,
    /// Mesh resolution (edge length), m (default 0.01).
    #[serde(default = "default_resolution")]
    pub resolution: f64,
    /// Cloth parameters (size factor, fit-in, damping, …).
    #[serde(default)]
    pub params: ClothParams,
    /// Handles: vertex sets moved kinematically.
    #[serde(default)]
    pub handles: Vec<HandleSpec>,
    /// Pin the generator's suggested vertices (default false).
    #[serde(default)]
    pub pin_suggested: bool,
    /// Keep only the part of the garment above this height along the placement axis, m,
    /// measured from the placement centre (e.g. cut a long skirt shell to a mini skirt).
    /// Default: keep everything.
    #[serde(default)]
    pub clip_below: Option<f64>,
    /// Keep only the part of the garment below this height along the placement axis, m,
    /// measured from the placement centre (e.g. cut a bodysuit shell at the waist). Default:
    /// keep everything. With `clip_below`, the garment between the two.
    #[serde(default)]
    pub clip_above: Option<f64>,
    /// `Some(clearance)`, m: start a procedural garment (Band, Tube, Trousers, Bra) on the
    /// body instead of scaled up around it. It is generated at its size on its placement; each
    /// vertex inside the skin moves out along the ray from its ring centre (a leg's axis for a
    /// trouser leg) to `clearance` outside, any left inside or nearer goes out along the skin
    /// normal, and the fit-in starts from the rest scale at which no edge is stretched and
    /// shrinks to the garment's size (counted in `report.garment.shell_fit`). Pins and
    /// handles start where the vertices were moved to (a bra's straps on the shoulders).
    #[serde(default)]
    pub start_on_body: Option<f64>,
}

fn default_ease() -> f64 {
    0.02
}

fn default_clearance() -> f64 {
    0.005
}

fn default_resolution() -> f64 {
    0.01
}

/// Procedural garments or an OBJ.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum GarmentShape {
    /// A closed band (bracelet, belt).
    Band {
        /// Rest circumference, m.
        circumference: f64,
        /// Width, m.
        width: f64,
        /// Radius it is generated at, m (outside the body).
        radius: f64,
    },
    /// A closed band sized from the body where it sits: the skin's girth in the plane through
    /// `placement.centre` perpendicular to `placement.axis` is measured, and the band's rest
    /// circumference is `(1 − tightness)` times it. It is generated as a circle just outside
    /// the body (the widest point of the skin across the band's width plus `clearance`).
    FittedBand {
        /// Width along the axis, m.
        width: f64,
        /// How much shorter than the girth the band's rest circumference is, in [0, 0.5)
        /// (0.1 = 10 % shorter: a tight bracelet).
        tightness: f64,
        /// Gap between the generated circle and the widest point of the skin, m (default
        /// 0.005).
        #[serde(default = "default_clearance")]
        clearance: f64,
    },
    /// A skirt (truncated cone) sized from the body below `placement.centre`: its top edge is
    /// `(1 − tightness)` times the skin's girth in the centre plane, and its circumference
    /// grows linearly so that at the body's widest section within `length` (the hips) it is
    /// `(1 + ease)` times that girth. Put on from outside the body (an automatic fit-in when
    /// `params.fit_in` is not given).
    FittedTube {
        /// Length along the axis (down from the centre), m.
        length: f64,
        /// How much shorter than the girth the top edge is, in [0, 0.5).
        tightness: f64,
        /// How much longer than the widest girth the garment is there, in [−0.5, 1) (default
        /// 0.02; negative presses the widest part, e.g. a bandeau over the bust).
        #[serde(default = "default_ease")]
        ease: f64,
        /// Gap between the generated cone and the widest point of the skin, m (default 0.005).
        #[serde(default = "default_clearance")]
        clearance: f64,
    },
    /// A tube/skirt.
    Tube(TubeSize),
    /// Trousers.
    Trousers(TrousersSize),
    /// A bra.
    Bra(BraSize),
    /// An OBJ garment (rest shape from its geometry), path relative to the scene file.
    Obj(PathBuf),
    /// A garment cut from the body's own skin (a bra's band, cups and straps): the skin
    /// triangles of each part, moved out along the skin normals by `clearance`, with rest
    /// shapes shorter than the skin by the part's `around`/`along` fractions (see
    /// src/skin_garment.rs and docs/scene-format.md).
    SkinShell {
        /// The parts; a skin triangle in several parts belongs to the last.
        parts: Vec<crate::skin_garment::ShellPart>,
        /// Gap between the skin and the generated shell, m (default 0.005).
        #[serde(default = "default_clearance")]
        clearance: f64,
        /// Shell vertices over this skin region are pinned where they start (e.g. strap ends
        /// on the fixed shoulders; default none).
        #[serde(default)]
        pin: Option<Region>,
    },
    /// An OBJ shell that fits the body as shipped (e.g. MakeHuman's tights helper, a few mm
    /// off the skin), made tight intrinsically: the rest metric of every triangle is its own
    /// geometry times `(1 − tightness)` (times `params.size_factor`), not the shell scaled
    /// about a point. It is put on from the shell as shipped: the fit-in ramps the rest scale
    /// from 1 down to that over `fit_in_duration` (unless `params.fit_in` is given), and any
    /// vertex inside the skin or closer than 1.5 × the contact thickness is first pushed out
    /// along the skin normal (counted in `report.garment.shell_fit`).
    FittedObj {
        /// The OBJ, relative to the scene file.
        path: PathBuf,
        /// How much smaller than the shell the rest metric is, in [0, 0.5).
        tightness: f64,
        /// Midpoint subdivision levels of the shell's triangles, 0–2 (default 0).
        #[serde(default)]
        subdivide: u32,
        /// Fit-in duration, s (default 0.5).
        #[serde(default = "default_fit_in_duration")]
        fit_in_duration: f64,
    },
}

fn default_fit_in_duration() -> f64 {
    0.5
}

/// A fabric preset or explicit values.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum FabricSpec {
    /// One of the named presets (cotton, denim, jersey, power-net).
    Preset(String),
    /// Explicit values.
    Custom(Fabric),
}

/// A handle: which vertices, how they move.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandleSpec {
    /// Vertex selection.
    pub select: Selection,
    /// Motion.
    pub motion: Motion,
}

/// Garment vertex selections.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Selection {
    /// The lowest vertices along the placement axis (within 1 mm).
    BottomEdge,
    /// The highest vertices along the placement axis (within 1 mm).
    TopEdge,
    /// Explicit indices.
    Vertices(Vec<u32>),
}

/// The highest `coupling.subdivision` level a scene may ask for (52 contact points per cloth
/// triangle).
pub const MAX_CONTACT_SUBDIVISION: u32 = 8;

/// Contact parameters.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CouplingSpec {
    /// Coulomb friction μ (default 0.4).
    pub friction: f64,
    /// Cloth thickness used for contact, m (default: the fabric's thickness, at least 1 mm).
    pub cloth_thickness: Option<f64>,
    /// Subdivision level of cloth triangles (default 1).
    pub subdivision: u32,
    /// DPH band outside the skin, m (default 0.01).
    pub band_outside: f64,
    /// DPH band inside the skin, m (default 0.02).
    pub band_inside: f64,
    /// Friction also during the garment's fit-in (default false: put on frictionless).
    pub fit_in_friction: bool,
    /// Hold garment vertices pressing on the skin to their normal velocity in the next cloth
    /// solve (default true; see docs/model.md). Off reproduces the paper's exchange alone.
    pub contact_constraints: bool,
    /// Static friction in the cloth solve: a contact friction stopped is held to the skin point
    /// while its force stays inside Coulomb's cone (default true; needs `contact_constraints`).
    pub static_friction: bool,
}

impl Default for CouplingSpec {
    fn default() -> Self {
        Self {
            friction: 0.4,
            cloth_thickness: None,
            subdivision: 1,
            band_outside: 0.01,
            band_inside: 0.02,
            fit_in_friction: false,
            contact_constraints: true,
            static_friction: true,
        }
    }
}

/// Picture camera.
#[derive(Clone, Copy, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub enum CameraSpec {
    /// Looking along −Z (the figure's front).
    #[default]
    Front,
    /// Looking along +X.
    Side,
    /// Looking along +Z (the figure's back).
    Back,
    /// Looking along `direction` with `up` pointing up in the picture.
    Along {
        /// View direction (from the camera into the scene).
        direction: DVec3,
        /// Up in the picture.
        up: DVec3,
    },
}

impl Scene {
    /// The steps (1-based, at most `steps`) ending nearest the `pictures_at` times, with those
    /// times, in step order without repeats.
    #[must_use]
    pub fn picture_steps(&self, steps: usize) -> Vec<(usize, f64)> {
        let mut out: Vec<(usize, f64)> = self
            .pictures_at
            .iter()
            .map(|t| {
                let k = ((t / self.dt).round() as usize).clamp(1, steps.max(1));
                (k, k as f64 * self.dt)
            })
            .collect();
        out.sort_by_key(|p| p.0);
        out.dedup_by_key(|p| p.0);
        out
    }

    /// Reads and parses a scene; errors name the file, line and column.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::input::read_text(path, crate::input::InputKind::Scene)?;
        Self::parse(&text, path)
    }

    /// Parses scene text (`path` for messages and relative paths); a byte-order mark at its
    /// start is skipped.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let opts = ron::Options::default();
        let mut scene: Scene = opts.from_str(text).map_err(|e| {
            anyhow::anyhow!(
                "{}:{}:{}: {} (see docs/scene-format.md for every field)",
                path.display(),
                e.span.start.line,
                e.span.start.col,
                crate::input::clip(&e.code.to_string())
            )
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        if let BodyShape::MorphTargets {
            skeleton,
            muscle,
            skin,
        } = &mut scene.body.shape
        {
            for p in [skeleton, muscle, skin] {
                if p.is_relative() {
                    *p = base.join(&*p);
                }
            }
        }
        if let Some(p) = scene.body.rig.as_mut() {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        }
        if let Some(m) = scene.motion.as_mut() {
            if let MotionSource::File(p) | MotionSource::Bvh { file: p, .. } = &mut m.source {
                if p.is_relative() {
                    *p = base.join(&*p);
                }
            }
        }
        if let Some(GarmentSpec {
            shape: GarmentShape::Obj(p) | GarmentShape::FittedObj { path: p, .. },
            ..
        }) = scene.garment.as_mut()
        {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        }
        scene
            .validate()
            .with_context(|| format!("in scene {}", path.display()))?;
        Ok(scene)
    }

    /// Range checks that the engines do not do themselves.
    pub fn validate(&self) -> Result<()> {
        if !(self.dt > 0.0 && self.dt <= 0.1) {
            bail!(
                "field `dt` = {}: use a time step in (0, 0.1] s (the paper's scenes use 1/60)",
                self.dt
            );
        }
        if self.steps == 0 || self.steps > 1_000_000 {
            bail!("field `steps` = {}: use 1 to 1,000,000 steps", self.steps);
        }
        if (self.motion.is_some() || self.body.region.names_bones()) && self.body.rig.is_none() {
            bail!(
                "field `body.rig` is missing: a `motion` or a `Bones` region needs the figure's \
                 rig (e.g. rig: \"../assets/makehuman/female/rig.json\")"
            );
        }
        if self.garment.is_none() && self.motion.is_none() {
            bail!(
                "the scene has no `garment` and no `motion`: nothing would happen; add a \
                 garment, or a motion for a bare figure"
            );
        }
        let end = self.steps as f64 * self.dt;
        if let Some(t) = self
            .pictures_at
            .iter()
            .find(|t| !(**t > 0.0 && **t <= end + 1e-9))
        {
            bail!(
                "field `pictures_at` has {t} s: give times in (0, {end:.3}] s (steps × dt), each \
                 at most once"
            );
        }
        if self.pictures_at.len() > 100 {
            bail!(
                "field `pictures_at` has {} times: at most 100",
                self.pictures_at.len()
            );
        }
        if !self.landmarks.is_empty() && self.motion.is_none() {
            bail!(
                "field `landmarks` needs a `motion`: a landmark is followed relative to its \
                 bone while the figure moves"
            );
        }
        if !(self.body.bone_margin >= 0.0 && self.body.bone_margin < 0.5) {
            bail!(
                "field `body.bone_margin` = {}: use 0 to 0.5 m",
                self.body.bone_margin
            );
        }
        if let Some(m) = &self.motion {
            if !(m.start >= 0.0 && m.start.is_finite()) {
                bail!("field `motion.start` = {}: use a time ≥ 0 s", m.start);
            }
        }
        let c = &self.coupling;
        if !(c.friction >= 0.0 && c.friction < 10.0) {
            bail!(
                "field `coupling.friction` = {}: μ must be in [0, 10)",
                c.friction
            );
        }
        if c.subdivision > MAX_CONTACT_SUBDIVISION {
            bail!(
                "field `coupling.subdivision` = {}: use 0 to {MAX_CONTACT_SUBDIVISION} (level s \
                 tests (s + 2)(s + 3)/2 − 3 points per cloth triangle; the scenes use 1)",
                c.subdivision
            );
        }
        if !(c.band_outside > 0.0
            && c.band_inside > 0.0
            && c.band_outside < 0.2
            && c.band_inside < 0.2)
        {
            bail!("fields `coupling.band_outside`/`band_inside` must be in (0, 0.2) m");
        }
        if let CameraSpec::Along { direction, up } = self.camera {
            if !(direction.is_finite() && up.is_finite())
                || direction.cross(up).length() < 1e-9 * direction.length() * up.length()
                || direction.length() == 0.0
            {
                bail!(
                    "field `camera`: Along(direction: {direction:?}, up: {up:?}) needs two \
                     finite, non-zero, non-parallel vectors"
                );
            }
        }
        if self.body.refine > 3 {
            bail!(
                "field `body.refine` = {}: use 0 to 3 levels (each multiplies the region's tets \
                 by about 4)",
                self.body.refine
            );
        }
        self.body
            .material
            .validate()
            .context("in `body.material`")?;
        match &self.garment {
            Some(g) => g.validate(),
            None => Ok(()),
        }
    }

    /// The garment, or an error for a scene without one.
    pub fn garment(&self) -> Result<&GarmentSpec> {
        self.garment.as_ref().context("the scene has no `garment`")
    }

    /// The fabric.
    pub fn fabric(&self) -> Result<Fabric> {
        let f = match &self.garment()?.fabric {
            FabricSpec::Preset(n) => Fabric::preset(n).context("in `garment.fabric`")?,
            FabricSpec::Custom(f) => f.clone(),
        };
        f.validate().context("in `garment.fabric`")?;
        Ok(f)
    }

    /// Contact thickness.
    pub fn thickness(&self, fabric: &Fabric) -> f64 {
        self.coupling
            .cloth_thickness
            .unwrap_or(fabric.thickness.max(0.001))
    }
}

impl GarmentSpec {
    /// Range checks of the garment's fields.
    fn validate(&self) -> Result<()> {
        if !(self.resolution > 1e-4 && self.resolution < 1.0) {
            bail!(
                "field `garment.resolution` = {}: use an edge length in (0.0001, 1) m",
                self.resolution
            );
        }
        if let GarmentShape::FittedBand {
            width,
            tightness,
            clearance,
        } = self.shape
        {
            if !(width > 0.0 && width < 2.0) {
                bail!("field `garment.shape.width` = {width}: use a band width in (0, 2) m");
            }
            if !(0.0..0.5).contains(&tightness) {
                bail!(
                    "field `garment.shape.tightness` = {tightness}: use a fraction in [0, 0.5) \
                     (0.1 = rest circumference 10 % shorter than the body's girth)"
                );
            }
            if !(0.0..0.5).contains(&clearance) {
                bail!("field `garment.shape.clearance` = {clearance}: use a gap in [0, 0.5) m");
            }
        }
        if let Some(c) = self.start_on_body {
            if !matches!(
                self.shape,
                GarmentShape::Band { .. }
                    | GarmentShape::Tube(_)
                    | GarmentShape::Trousers(_)
                    | GarmentShape::Bra(_)
            ) {
                bail!(
                    "field `garment.start_on_body` applies to the procedural Band, Tube, \
                     Trousers and Bra; the fitted shapes and OBJ shells are put on by their own \
                     rule: remove the field"
                );
            }
            if !(c > 0.0 && c < 0.05) {
                bail!(
                    "field `garment.start_on_body` = Some({c}): use a clearance in (0, 0.05) m \
                     (a few mm)"
                );
            }
        }
        if let GarmentShape::FittedTube {
            length,
            tightness,
            ease,
            clearance,
        } = self.shape
        {
            if !(length > 0.0 && length < 3.0) {
                bail!("field `garment.shape.length` = {length}: use a skirt length in (0, 3) m");
            }
            if !(0.0..0.5).contains(&tightness) {
                bail!("field `garment.shape.tightness` = {tightness}: use a fraction in [0, 0.5)");
            }
            if !(-0.5..1.0).contains(&ease) {
                bail!(
                    "field `garment.shape.ease` = {ease}: use a fraction in [-0.5, 1) (negative: \
                     tighter than the widest girth, e.g. a bandeau over the bust)"
                );
            }
            if !(0.0..0.5).contains(&clearance) {
                bail!("field `garment.shape.clearance` = {clearance}: use a gap in [0, 0.5) m");
            }
        }
        if let GarmentShape::SkinShell {
            parts, clearance, ..
        } = &self.shape
        {
            crate::skin_garment::validate(parts, *clearance)?;
            if self.clip_below.is_some() {
                bail!(
                    "field `garment.clip_below` does not apply to a SkinShell: shape it with \
                     the parts' regions instead"
                );
            }
        }
        if let GarmentShape::FittedObj {
            tightness,
            subdivide,
            fit_in_duration,
            ..
        } = self.shape
        {
            if !(0.0..0.5).contains(&tightness) {
                bail!(
                    "field `garment.shape.tightness` = {tightness}: use a fraction in [0, 0.5) \
                     (0.07 = rest metric 7 % smaller than the shell)"
                );
            }
            if subdivide > 2 {
                bail!(
                    "field `garment.shape.subdivide` = {subdivide}: use 0 to 2 levels (each \
                     multiplies the shell's triangles by 4)"
                );
            }
            if !(fit_in_duration > 0.0 && fit_in_duration < 100.0) {
                bail!("field `garment.shape.fit_in_duration` = {fit_in_duration}: use (0, 100) s");
            }
        }
        Ok(())
    }
}

/// Picks garment vertices.
pub fn select(sel: &Selection, x: &[DVec3], axis: DVec3) -> Vec<u32> {
    match sel {
        Selection::Vertices(v) => v.clone(),
        Selection::BottomEdge | Selection::TopEdge => {
            let a = axis.normalize_or_zero();
            let h: Vec<f64> = x.iter().map(|p| p.dot(a)).collect();
            let (lo, hi) = h
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, u), &v| {
                    (l.min(v), u.max(v))
                });
            let want_low = matches!(sel, Selection::BottomEdge);
            (0..x.len() as u32)
                .filter(|&i| {
                    let v = h[i as usize];
                    if want_low {
                        v < lo + 1e-3
                    } else {
                        v > hi - 1e-3
                    }
                })
                .collect()
        }
    }
}
