//! Rest shapes: each triangle's flat rest frame, from the sewing pattern, from given 3D
//! corners or from the garment's own geometry.

use crate::error::ClothError;
use crate::forces::TriangleRest;
use crate::garments::Garment;
use glam::{DVec2, DVec3};
use snug_numerics::gather::gather3;

/// Rest frame of a 3D triangle flattened into its own plane: weft (u) along the projection of
/// `X` (or `Z` when the triangle faces `X`), warp (v) perpendicular in the plane.
pub(super) fn flatten(p: [DVec3; 3]) -> [DVec2; 3] {
    let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
    let refv = if n.x.abs() < 0.9 { DVec3::X } else { DVec3::Z };
    let u = (refv - n * n.dot(refv)).normalize_or_zero();
    let v = n.cross(u);
    p.map(|q| DVec2::new((q - p[0]).dot(u), (q - p[0]).dot(v)))
}

/// Per triangle of `g`, its rest data and flat rest corners: from `given` 3D corners
/// (flattened), else from the garment's pattern, else from its geometry (flattened). Error on
/// a degenerate (near zero-area) rest triangle.
pub(super) fn rest_shapes(
    g: &Garment,
    given: Option<&[[DVec3; 3]]>,
) -> Result<(Vec<TriangleRest>, Vec<[DVec2; 3]>), ClothError> {
    let mut rest = Vec::with_capacity(g.triangles.len());
    let mut rest_uv = Vec::with_capacity(g.triangles.len());
    for (k, t) in g.triangles.iter().enumerate() {
        let uv = match (given, &g.pattern) {
            (Some(r), _) => flatten(r[k]),
            (None, Some(p)) => gather3(p, t),
            (None, None) => flatten(gather3(&g.positions, t)),
        };
        let longest = (0..3)
            .map(|e| uv[e].distance_squared(uv[(e + 1) % 3]))
            .fold(0.0, f64::max);
        let area = 0.5 * (uv[1] - uv[0]).perp_dot(uv[2] - uv[0]).abs();
        let r = TriangleRest::new(uv).filter(|_| area > 1e-10 * longest && area > 0.0);
        match r {
            Some(r) => rest.push(r),
            None => return Err(ClothError::DegenerateTriangle { index: k, area }),
        }
        rest_uv.push(uv);
    }
    Ok((rest, rest_uv))
}
