//! Whether a surface read from a file is closed and wound outward.
//!
//! The layer builder reads "inward" from the skin's vertex normals, so a skin whose triangles
//! are all wound the wrong way (clockwise seen from outside) would grow its tissue layers
//! outside the body, and the garment would sit deep inside them. [`check_orientation`] refuses
//! such a surface before tets are built:
//!
//! * every edge must be shared by exactly two triangles (a closed, manifold surface), else
//!   [`SkinError::OpenSurface`];
//! * neighbouring triangles must run along their shared edge in opposite directions (one
//!   consistent winding), else [`SkinError::MixedOrientation`] with the count of triangles
//!   wound against the majority of their connected piece;
//! * each connected piece must enclose a positive signed volume `Σ a·(b×c)/6` (outward
//!   normals), else [`SkinError::InsideOut`].
//!
//! Procedural targets (tubes, slabs) are open by design and are not checked.

use crate::error::SkinError;
use snug_numerics::mesh::TriMesh;
use std::collections::HashMap;
use std::path::Path;

/// Checks that `mesh` (read from `path`, which labels the errors) is a closed surface wound
/// outward; see the [module docs](self).
///
/// # Errors
/// [`SkinError::OpenSurface`], [`SkinError::MixedOrientation`] or [`SkinError::InsideOut`];
/// [`SkinError::TopologyMismatch`] for a triangle naming a vertex the mesh does not have.
///
/// # Example
/// ```
/// use skin_sim::orientation::check_orientation;
/// use snug_numerics::mesh::TriMesh;
/// use glam::DVec3;
/// let mut tet = TriMesh {
///     positions: vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z],
///     triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
/// };
/// assert!(check_orientation(&tet, "tet.obj".as_ref()).is_ok());
/// for t in &mut tet.triangles {
///     t.swap(1, 2);
/// }
/// assert!(check_orientation(&tet, "tet.obj".as_ref()).is_err());
/// ```
pub fn check_orientation(mesh: &TriMesh, path: &Path) -> Result<(), SkinError> {
    let nv = mesh.positions.len();
    let tris = &mesh.triangles;
    if let Some(t) = tris
        .iter()
        .position(|t| t.iter().any(|&i| i as usize >= nv))
    {
        return Err(SkinError::TopologyMismatch {
            path: path.to_path_buf(),
            detail: format!("triangle {t} references a vertex ≥ {nv}"),
        });
    }
    // per undirected edge, the triangles on it and whether each runs along it low → high
    let mut edges: HashMap<(u32, u32), Vec<(u32, bool)>> = HashMap::with_capacity(3 * tris.len());
    for (t, tri) in tris.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            edges
                .entry((a.min(b), a.max(b)))
                .or_default()
                .push((t as u32, a < b));
        }
    }
    let boundary = edges.values().filter(|v| v.len() == 1).count();
    let non_manifold = edges.values().filter(|v| v.len() > 2).count();
    if boundary > 0 || non_manifold > 0 {
        let mut first: Vec<(u32, u32)> = edges
            .iter()
            .filter(|(_, v)| v.len() != 2)
            .map(|(e, _)| *e)
            .collect();
        first.sort_unstable();
        return Err(SkinError::OpenSurface {
            path: path.to_path_buf(),
            boundary,
            non_manifold,
            edge: first[0],
        });
    }
    // flood each connected piece, giving every triangle its winding relative to the piece's
    // first triangle: across an edge both run the same way exactly when one is flipped
    let mut neighbours: Vec<Vec<(u32, bool)>> = vec![Vec::with_capacity(3); tris.len()];
    for v in edges.values() {
        let [(t, d), (u, e)] = [v[0], v[1]];
        neighbours[t as usize].push((u, d == e));
        neighbours[u as usize].push((t, d == e));
    }
    let mut flipped: Vec<Option<bool>> = vec![None; tris.len()];
    let (mut wrong, mut first_wrong) = (0usize, None::<usize>);
    for seed in 0..tris.len() {
        if flipped[seed].is_some() {
            continue;
        }
        let mut piece = vec![seed];
        flipped[seed] = Some(false);
        let mut stack = vec![seed];
        while let Some(t) = stack.pop() {
            let ft = flipped[t].unwrap_or(false);
            for &(u, same) in &neighbours[t] {
                let u = u as usize;
                if flipped[u].is_none() {
                    flipped[u] = Some(ft ^ same);
                    piece.push(u);
                    stack.push(u);
                }
            }
        }
        let is_flipped = |t: &usize| flipped[*t] == Some(true);
        let n_flipped = piece.iter().filter(|t| is_flipped(t)).count();
        // the minority of the piece is wound against the rest
        let minority = n_flipped <= piece.len() - n_flipped;
        let against: Vec<usize> = piece
            .iter()
            .copied()
            .filter(|t| is_flipped(t) == minority)
            .collect();
        // a flood that met a neighbour wound the same way across an edge (a non-orientable
        // piece, or a piece seeded in its minority) still counts through the minority
        let conflict = piece.iter().any(|&t| {
            neighbours[t]
                .iter()
                .any(|&(u, same)| flipped[t] != flipped[u as usize].map(|f| f ^ same))
        });
        if !against.is_empty() || conflict {
            wrong += against.len().max(1);
            let f = against.iter().copied().min().unwrap_or(seed);
            first_wrong = Some(first_wrong.map_or(f, |w| w.min(f)));
            continue;
        }
        let volume: f64 = piece
            .iter()
            .map(|&t| {
                let [a, b, c] = tris[t].map(|i| mesh.positions[i as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum();
        if volume.is_nan() || volume <= 0.0 {
            return Err(SkinError::InsideOut {
                path: path.to_path_buf(),
                volume,
                triangles: piece.len(),
            });
        }
    }
    if let Some(first) = first_wrong {
        return Err(SkinError::MixedOrientation {
            path: path.to_path_buf(),
            wrong,
            triangles: tris.len(),
            first,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    /// An axis-aligned cube of side 1, 12 outward triangles.
    fn cube() -> TriMesh {
        let positions = (0..8)
            .map(|i| DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
            .collect();
        let quads = [
            [0, 2, 3, 1], // z = 0, normal −z
            [4, 5, 7, 6], // z = 1
            [0, 1, 5, 4], // y = 0
            [2, 6, 7, 3], // y = 1
            [0, 4, 6, 2], // x = 0
            [1, 3, 7, 5], // x = 1
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        TriMesh {
            positions,
            triangles,
        }
    }

    fn reversed(mut m: TriMesh) -> TriMesh {
        for t in &mut m.triangles {
            t.swap(1, 2);
        }
        m
    }

    #[test]
    fn outward_cube_passes() {
        assert!(check_orientation(&cube(), Path::new("cube.obj")).is_ok());
    }

    #[test]
    fn reversed_cube_is_inside_out() {
        let Err(e) = check_orientation(&reversed(cube()), Path::new("cube.obj")) else {
            panic!("accepted")
        };
        match &e {
            SkinError::InsideOut {
                volume, triangles, ..
            } => {
                assert!((volume + 1.0).abs() < 1e-12, "{volume}");
                assert_eq!(*triangles, 12);
            }
            _ => panic!("{e}"),
        }
        assert!(e.to_string().contains("cube.obj"), "{e}");
    }

    #[test]
    fn two_flipped_triangles_are_counted() {
        let mut m = cube();
        m.triangles[3].swap(1, 2);
        m.triangles[7].swap(1, 2);
        let Err(e) = check_orientation(&m, Path::new("cube.obj")) else {
            panic!("accepted")
        };
        match e {
            SkinError::MixedOrientation {
                wrong,
                triangles,
                first,
                ..
            } => assert_eq!((wrong, triangles, first), (2, 12, 3)),
            _ => panic!("{e}"),
        }
    }

    #[test]
    fn a_missing_triangle_opens_the_surface() {
        let mut m = cube();
        m.triangles.remove(5);
        let Err(e) = check_orientation(&m, Path::new("cube.obj")) else {
            panic!("accepted")
        };
        match e {
            SkinError::OpenSurface {
                boundary,
                non_manifold,
                ..
            } => assert_eq!((boundary, non_manifold), (3, 0)),
            _ => panic!("{e}"),
        }
    }
}
