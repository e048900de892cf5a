//! [`ClothBuilder`]: the inputs of a [`Cloth`], checked and turned into its precomputed data.

use super::Cloth;
use super::fit_in::{self, Morph, MorphShapes};
use super::linear::LinearForces;
use super::rest;
use super::topology::{self, GatherLists};
use crate::error::{ClothError, bad};
use crate::fabric::Fabric;
use crate::garments::Garment;
use crate::params::{Attachment, ClothParams, Motion};
use glam::{DMat3, DVec3};
use snug_numerics::implicit::ImplicitSystem;
use std::sync::Arc;

/// Builds a [`Cloth`] from a [`Garment`], a [`Fabric`] and [`ClothParams`].
///
/// ```
/// use cloth_sim::{ClothBuilder, ClothParams, Fabric, garments};
/// let square = garments::rectangle(0.3, 0.3, 0.05, Default::default())?;
/// let mut cloth = ClothBuilder::new(square, Fabric::preset("cotton")?)
///     .params(ClothParams::default())
///     .pin_suggested()
///     .build()?;
/// cloth.step(1.0 / 60.0)?;
/// # Ok::<(), cloth_sim::ClothError>(())
/// ```
#[derive(Clone, Debug)]
pub struct ClothBuilder {
    garment: Garment,
    fabric: Fabric,
    params: ClothParams,
    attachments: Vec<Attachment>,
    initial: Option<Vec<DVec3>>,
    rest_shapes: Option<Vec<[DVec3; 3]>>,
    rest_from: Option<Vec<[DVec3; 3]>>,
}

impl ClothBuilder {
    /// A builder with default parameters and no pins.
    #[must_use]
    pub fn new(garment: Garment, fabric: Fabric) -> Self {
        Self {
            garment,
            fabric,
            params: ClothParams::default(),
            attachments: Vec::new(),
            initial: None,
            rest_shapes: None,
            rest_from: None,
        }
    }

    /// A fit-in that reshapes instead of scaling: during `params.fit_in` (required) each
    /// triangle's rest shape goes linearly, corner by corner, from these three 3D corners
    /// (flattened, then turned and moved onto the rest shape) to its rest shape: the pattern,
    /// [`ClothBuilder::rest_shapes`] or its geometry (the fit-in's progress
    /// `min(t / duration, 1)`; its `initial_scale` still scales on top, 1 for a pure reshape).
    /// With `from` the start geometry, a garment whose parts are shortened by different
    /// amounts, or a pattern garment started on a body, starts unstrained and tightens
    /// smoothly, its warp and weft ending along the pattern's.
    #[must_use]
    pub fn fit_in_from(mut self, from: Vec<[DVec3; 3]>) -> Self {
        self.rest_from = Some(from);
        self
    }

    /// Gives every triangle its own rest shape: three 3D corners (in the triangle's vertex
    /// order), flattened into their own plane like an OBJ garment's triangles, instead of the
    /// rest shape from the pattern or the garment's positions. The rest shapes need not fit
    /// together (e.g. a shell whose parts are shortened by different amounts).
    #[must_use]
    pub fn rest_shapes(mut self, corners: Vec<[DVec3; 3]>) -> Self {
        self.rest_shapes = Some(corners);
        self
    }

    /// Starts the cloth at these positions (one per garment vertex) instead of the garment's
    /// positions scaled by the fit-in start; the rest shape still comes from the garment. For a
    /// garment whose rest shape is not a scaled copy of a collision-free start (e.g. a shell
    /// offset from the body whose rest shape is smaller in some directions than in others).
    /// Pins and handles start here too.
    #[must_use]
    pub fn initial_positions(mut self, x: Vec<DVec3>) -> Self {
        self.initial = Some(x);
        self
    }

    /// Sets the parameters.
    #[must_use]
    pub fn params(mut self, params: ClothParams) -> Self {
        self.params = params;
        self
    }

    /// Pins vertices where they start.
    #[must_use]
    pub fn pin(mut self, vertices: impl IntoIterator<Item = u32>) -> Self {
        self.attachments.push(Attachment {
            vertices: vertices.into_iter().collect(),
            motion: Motion::Fixed,
        });
        self
    }

    /// Pins the garment's suggested pins.
    #[must_use]
    pub fn pin_suggested(self) -> Self {
        let p = self.garment.suggested_pins.clone();
        self.pin(p)
    }

    /// Drives vertices along a prescribed motion (a handle). A vertex listed in several
    /// attachments follows the last.
    #[must_use]
    pub fn attach(mut self, attachment: Attachment) -> Self {
        self.attachments.push(attachment);
        self
    }

    /// Validates everything and precomputes rest data, the sparsity pattern and slots.
    pub fn build(self) -> Result<Cloth, ClothError> {
        Cloth::build(self)
    }
}

impl Cloth {
    /// Shorthand for `ClothBuilder::new(garment, fabric).params(params).build()` (no pins).
    pub fn from_garment(
        garment: Garment,
        fabric: Fabric,
        params: ClothParams,
    ) -> Result<Self, ClothError> {
        ClothBuilder::new(garment, fabric).params(params).build()
    }

    /// Validates `b` and precomputes rest data, the sparsity pattern and slots.
    fn build(b: ClothBuilder) -> Result<Self, ClothError> {
        let ClothBuilder {
            garment: g,
            fabric,
            params,
            attachments,
            initial,
            rest_shapes,
            rest_from,
        } = b;
        fabric.validate()?;
        params.validate()?;
        let n = g.positions.len();
        if g.triangles.is_empty() {
            return Err(ClothError::Empty);
        }
        if let Some(i) = g.positions.iter().position(|p| !p.is_finite()) {
            return Err(ClothError::NonFinitePosition { vertex: i });
        }
        let check = |what: String, i: u32| -> Result<(), ClothError> {
            if (i as usize) < n {
                Ok(())
            } else {
                Err(ClothError::BadIndex {
                    what,
                    vertex: i.into(),
                    n,
                })
            }
        };
        for (k, t) in g.triangles.iter().enumerate() {
            for &i in t {
                check(format!("triangle {k}"), i)?;
            }
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                return Err(ClothError::DegenerateTriangle {
                    index: k,
                    area: 0.0,
                });
            }
        }
        for (k, s) in g.seams.iter().enumerate() {
            for &i in s {
                check(format!("seam {k}"), i)?;
            }
        }
        for (k, a) in attachments.iter().enumerate() {
            for &i in &a.vertices {
                check(format!("attachment {k}"), i)?;
            }
            a.motion.validate(&format!("attachment {k}.motion"))?;
        }
        if let Some(p) = &g.pattern {
            if p.len() != n {
                return Err(ClothError::BadPatternCoordinate {
                    vertex: p.len().min(n),
                    reason: format!("{} pattern coordinates for {n} vertices", p.len()),
                });
            }
            if let Some(i) = p.iter().position(|q| !q.is_finite()) {
                return Err(ClothError::BadPatternCoordinate {
                    vertex: i,
                    reason: "not finite".into(),
                });
            }
        }
        if let Some(r) = &rest_shapes {
            if r.len() != g.triangles.len() {
                return Err(bad(
                    "rest_shapes",
                    format!(
                        "{} rest shapes for {} triangles",
                        r.len(),
                        g.triangles.len()
                    ),
                ));
            }
            if let Some(k) = r.iter().position(|c| !c.iter().all(|p| p.is_finite())) {
                return Err(bad("rest_shapes", format!("triangle {k} is not finite")));
            }
        }
        if let Some(r) = &rest_from {
            if r.len() != g.triangles.len() {
                return Err(bad(
                    "fit_in_from",
                    format!("{} shapes for {} triangles", r.len(), g.triangles.len()),
                ));
            }
            if let Some(k) = r.iter().position(|c| !c.iter().all(|p| p.is_finite())) {
                return Err(bad("fit_in_from", format!("triangle {k} is not finite")));
            }
            if params.fit_in.is_none() {
                return Err(bad(
                    "fit_in_from",
                    "needs params.fit_in (its duration is the reshaping time)",
                ));
            }
        }
        let (rest, rest_uv) = rest::rest_shapes(&g, rest_shapes.as_deref())?;
        let morph =
            rest_from.map(|from| MorphShapes::new(from, rest_shapes.as_deref(), &g, &rest_uv));
        let hinges = topology::hinges(&g.triangles, &rest_uv);
        // Masses and lumped areas at true size.
        let sf2 = params.size_factor * params.size_factor;
        let mut mass = vec![0.0; n];
        let mut varea = vec![0.0; n];
        for (t, r) in g.triangles.iter().zip(&rest) {
            for &i in t {
                varea[i as usize] += r.area * sf2 / 3.0;
            }
        }
        for i in 0..n {
            if varea[i] <= 0.0 {
                return Err(ClothError::IsolatedVertex { vertex: i });
            }
            mass[i] = fabric.density * varea[i];
        }
        let pattern = Arc::new(topology::sparsity(n, &g.triangles, &g.seams));
        let LinearForces {
            bend_l,
            wings,
            seam_l,
            drag_l,
        } = LinearForces::new(&pattern, &hinges, fabric.bending, &g.seams, &varea)?;
        let GatherLists {
            slot_ptr,
            slot_src,
            vert_ptr,
            vert_src,
        } = GatherLists::new(&pattern, n, &g.triangles)?;
        let x = fit_in::start_positions(&g, &params, initial)?;
        let mut driver = vec![u32::MAX; n];
        for (k, a) in attachments.iter().enumerate() {
            for &i in &a.vertices {
                driver[i as usize] = k as u32;
            }
        }
        let constrained: Vec<bool> = driver.iter().map(|&d| d != u32::MAX).collect();
        let ntri = g.triangles.len();
        let mut cloth = Self {
            anchor: x.clone(),
            v: vec![DVec3::ZERO; n],
            x,
            mass,
            triangles: g.triangles,
            fabric,
            params,
            time: 0.0,
            rest,
            rest_uv,
            hinges,
            seams: g.seams,
            attachments,
            driver,
            constrained,
            system: ImplicitSystem::new(pattern.clone()),
            pattern,
            bend_l,
            wings,
            seam_l,
            drag_l,
            tri_rhs: vec![[DVec3::ZERO; 3]; ntri],
            tri_blocks: vec![[DMat3::ZERO; 9]; ntri],
            slot_ptr,
            slot_src,
            vert_ptr,
            vert_src,
            dv: vec![DVec3::ZERO; n],
            cholesky: None,
            contacts: Vec::new(),
            contact_forces: Vec::new(),
            morph: None,
        };
        if let Some(shapes) = morph {
            cloth.morph = Some(Morph {
                shapes,
                applied: f64::NAN,
            });
            cloth.apply_morph(0.0)?;
        }
        Ok(cloth)
    }
}
