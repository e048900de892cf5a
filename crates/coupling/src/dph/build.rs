//! Top-down construction: input checks, edge adjacency, median split along the longest axis.

use super::{Aabb, Dph, DphError, Edge, FLIP, LEAF, Leaf, NONE, Node, Packet, PrismBand, WIDTH};
use glam::DVec3;
use snug_numerics::gather::gather3;
use snug_numerics::par::prelude::*;

/// Relative area threshold below which a triangle counts as degenerate:
/// `|(b − a) × (c − a)| ≤ DEGENERATE_REL · (longest edge)²`.
const DEGENERATE_REL: f64 = 1e-12;

/// Checks that every position is finite, every index is in range and no triangle is
/// degenerate. Read-only, so a failed refit leaves the DPH untouched.
pub(super) fn check_surface(positions: &[DVec3], triangles: &[[u32; 3]]) -> Result<(), DphError> {
    if positions.len() + triangles.len() < PAR_CHECK_MIN {
        if let Some(vertex) = positions.iter().position(|p| !p.is_finite()) {
            return Err(DphError::NonFinitePosition { vertex });
        }
        return triangles
            .iter()
            .enumerate()
            .try_for_each(|(t, tri)| check_triangle(positions, t, *tri));
    }
    if let Some(vertex) = positions
        .par_iter()
        .with_min_len(4096)
        .position_first(|p| !p.is_finite())
    {
        return Err(DphError::NonFinitePosition { vertex });
    }
    let first = triangles
        .par_iter()
        .enumerate()
        .with_min_len(2048)
        .filter_map(|(t, tri)| check_triangle(positions, t, *tri).err())
        .find_first(|_| true);
    first.map_or(Ok(()), Err)
}

/// Below this many positions plus triangles the input check runs serially.
const PAR_CHECK_MIN: usize = 16_384;

pub(super) fn check_triangle(positions: &[DVec3], t: usize, tri: [u32; 3]) -> Result<(), DphError> {
    for v in tri {
        if v as usize >= positions.len() {
            return Err(DphError::IndexOutOfRange {
                triangle: t,
                vertex: v,
                len: positions.len(),
            });
        }
    }
    if tri[0] == tri[1] || tri[1] == tri[2] || tri[2] == tri[0] {
        return Err(DphError::DegenerateTriangle { triangle: t });
    }
    let [a, b, c] = gather3(positions, &tri);
    let longest2 = (b - a)
        .length_squared()
        .max((c - b).length_squared())
        .max((a - c).length_squared());
    let cross = (b - a).cross(c - a).length();
    // Written so that NaN also counts as degenerate.
    if cross.partial_cmp(&(DEGENERATE_REL * longest2)) != Some(std::cmp::Ordering::Greater) {
        return Err(DphError::DegenerateTriangle { triangle: t });
    }
    Ok(())
}

/// Edge adjacency: for every triangle edge `k` (vertex `k` to `k + 1`) the triangle across
/// it, or [`NONE`] for boundary and non-manifold edges (more than two triangles on one
/// edge); the undirected edges (each once: its first triangle's direction and, for a
/// manifold edge, both triangles); and for every triangle edge its edge index, with
/// [`FLIP`] set when the triangle runs the other way.
pub(super) fn edge_table(triangles: &[[u32; 3]]) -> (Vec<[u32; 3]>, Vec<Edge>, Vec<[u32; 3]>) {
    // (lo, hi, triangle, edge) sorted by the undirected edge.
    let mut edges: Vec<(u32, u32, u32, u8)> = Vec::with_capacity(triangles.len() * 3);
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            edges.push((a.min(b), a.max(b), t as u32, k as u8));
        }
    }
    edges.sort_unstable();
    let mut neighbors = vec![[NONE; 3]; triangles.len()];
    let mut list = Vec::with_capacity(triangles.len() * 3 / 2 + 1);
    let mut tri_edges = vec![[NONE; 3]; triangles.len()];
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j].0 == edges[i].0 && edges[j].1 == edges[i].1 {
            j += 1;
        }
        let (t0, k0) = (edges[i].2 as usize, edges[i].3 as usize);
        let (a, b) = (triangles[t0][k0], triangles[t0][(k0 + 1) % 3]);
        let index = list.len() as u32;
        let mut faces = [edges[i].2, NONE];
        if j - i == 2 {
            let (e0, e1) = (edges[i], edges[i + 1]);
            neighbors[e0.2 as usize][e0.3 as usize] = e1.2;
            neighbors[e1.2 as usize][e1.3 as usize] = e0.2;
            faces[1] = e1.2;
        }
        for e in &edges[i..j] {
            let flip = if triangles[e.2 as usize][e.3 as usize] == a {
                0
            } else {
                FLIP
            };
            tri_edges[e.2 as usize][e.3 as usize] = index | flip;
        }
        list.push(Edge { a, b, faces });
        i = j;
    }
    (neighbors, list, tri_edges)
}

/// Vertex → incident triangles in CSR form `(start, list)`.
fn vertex_fans(n_vertices: usize, triangles: &[[u32; 3]]) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; n_vertices + 1];
    for tri in triangles {
        for &v in tri {
            start[v as usize + 1] += 1;
        }
    }
    for i in 0..n_vertices {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut list = vec![0u32; triangles.len() * 3];
    for (t, tri) in triangles.iter().enumerate() {
        for &v in tri {
            list[fill[v as usize] as usize] = t as u32;
            fill[v as usize] += 1;
        }
    }
    (start, list)
}

impl Dph {
    /// Builds the hierarchy over a triangle surface (closed or open).
    ///
    /// `positions` are indexed by the triangles' (surface-local) vertex indices; triangles
    /// are counter-clockwise seen from outside. The split is a median split on triangle
    /// centroids along the longest side of the node's enclosing box.
    ///
    /// # Errors
    /// [`DphError::InvalidBand`], [`DphError::EmptyMesh`], [`DphError::IndexOutOfRange`],
    /// [`DphError::NonFinitePosition`], [`DphError::DegenerateTriangle`] or
    /// [`DphError::TooManyTriangles`].
    pub fn build(
        positions: &[DVec3],
        triangles: &[[u32; 3]],
        band: PrismBand,
    ) -> Result<Self, DphError> {
        band.validate()?;
        if triangles.is_empty() {
            return Err(DphError::EmptyMesh);
        }
        if triangles.len() > i32::MAX as usize {
            return Err(DphError::TooManyTriangles(triangles.len()));
        }
        check_surface(positions, triangles)?;

        let boxes: Vec<Aabb> = triangles
            .iter()
            .map(|tri| {
                tri.iter()
                    .fold(Aabb::EMPTY, |b, &v| b.grow(positions[v as usize]))
            })
            .collect();
        let centroids: Vec<DVec3> = triangles
            .iter()
            .map(|tri| tri.iter().map(|&v| positions[v as usize]).sum::<DVec3>() / 3.0)
            .collect();
        let mut order: Vec<u32> = (0..triangles.len() as u32).collect();
        let mut nodes = Vec::with_capacity(triangles.len() / 2 + 1);
        let mut leaves = Vec::with_capacity(triangles.len());
        let root = build_node(&mut nodes, &mut leaves, &mut order, &boxes, &centroids);
        let mut packet_count = 0;
        for node in &mut nodes {
            for k in 0..WIDTH {
                if node.child[k] != NONE && node.child[k] & LEAF != 0 {
                    node.leaf_mask |= 1 << k;
                }
            }
            if node.leaf_mask != 0 {
                node.packet = packet_count;
                packet_count += 1;
            }
        }

        let all = boxes.iter().fold(Aabb::EMPTY, |a, b| a.union(*b));
        let scale = (all.max - all.min).length() + band.d_out + band.d_in;
        let (fan_start, fan) = vertex_fans(positions.len(), triangles);
        let (neighbors, edges, tri_edges) = edge_table(triangles);
        let mut dph = Self {
            band,
            triangles: triangles.to_vec(),
            neighbors,
            edge_dir: vec![DVec3::ZERO; edges.len()],
            edge_half: vec![DVec3::ZERO; edges.len()],
            edges,
            tri_edges,
            positions: positions.to_vec(),
            nodes,
            packets: vec![Packet::EMPTY; packet_count as usize],
            packet_origin: DVec3::ZERO,
            packet_limits: [0.0; 3],
            root,
            root_box: Aabb::EMPTY,
            leaves,
            face_normals: vec![DVec3::ZERO; triangles.len()],
            leaf_boxes: vec![Aabb::EMPTY; triangles.len()],
            fan_start,
            fan,
            tol: 1e-10 * scale,
            tri_leaf: Vec::new(),
            leaf_node: Vec::new(),
            node_parent: Vec::new(),
            marks: super::refit::RefitMarks::default(),
        };
        dph.link_parents();
        dph.update_geometry(true);
        Ok(dph)
    }

    /// Fills `tri_leaf`, `leaf_node` and `node_parent` (for refitting only what moved).
    fn link_parents(&mut self) {
        self.tri_leaf = vec![NONE; self.triangles.len()];
        for (li, leaf) in self.leaves.iter().enumerate() {
            self.tri_leaf[leaf.triangle as usize] = li as u32;
        }
        self.leaf_node = vec![NONE; self.leaves.len()];
        self.node_parent = vec![NONE; self.nodes.len()];
        for (i, node) in self.nodes.iter().enumerate() {
            for &c in &node.child {
                if c == NONE {
                    continue;
                }
                if c & LEAF != 0 {
                    self.leaf_node[(c & !LEAF) as usize] = i as u32;
                } else {
                    self.node_parent[c as usize] = i as u32;
                }
            }
        }
    }
}

/// Appends the subtree over `order` in depth-first order (parent before children) and
/// returns its reference (inner node index or `LEAF | leaf index`). A node over at most
/// [`WIDTH`] triangles holds them all as leaf slots (a *bottom* node, whose slots are tested
/// together through its [`Packet`]); a larger node takes two levels of median splits, so it
/// has up to four children. The splits keep subtree sizes multiples of [`WIDTH`], so
/// bottom nodes are full except for at most one per split.
fn build_node(
    nodes: &mut Vec<Node>,
    leaves: &mut Vec<Leaf>,
    order: &mut [u32],
    boxes: &[Aabb],
    centroids: &[DVec3],
) -> u32 {
    if let [triangle] = *order {
        let leaf = leaves.len() as u32;
        leaves.push(Leaf {
            triangle,
            ..Leaf::default()
        });
        return LEAF | leaf;
    }
    let index = nodes.len();
    nodes.push(Node::EMPTY);
    if order.len() <= WIDTH {
        for (k, &triangle) in order.iter().enumerate() {
            nodes[index].child[k] = LEAF | leaves.len() as u32;
            leaves.push(Leaf {
                triangle,
                ..Leaf::default()
            });
        }
        return index as u32;
    }
    let (left, right) = median_split(order, boxes, centroids);
    let mut groups: [&mut [u32]; 4] = [&mut [], &mut [], &mut [], &mut []];
    let mut count = 0;
    for half in [left, right] {
        if half.len() > WIDTH {
            let (a, b) = median_split(half, boxes, centroids);
            groups[count] = a;
            groups[count + 1] = b;
            count += 2;
        } else {
            groups[count] = half;
            count += 1;
        }
    }
    for (k, group) in groups.into_iter().take(count).enumerate() {
        let c = build_node(nodes, leaves, group, boxes, centroids);
        nodes[index].child[k] = c;
    }
    index as u32
}

/// Split of `order` (more than [`WIDTH`] triangles) on centroids along the longest side of
/// the triangles' enclosing box, at the multiple of [`WIDTH`] nearest to the median (so
/// both sides are non-empty).
fn median_split<'a>(
    order: &'a mut [u32],
    boxes: &[Aabb],
    centroids: &[DVec3],
) -> (&'a mut [u32], &'a mut [u32]) {
    let bounds = order
        .iter()
        .fold(Aabb::EMPTY, |b, &t| b.union(boxes[t as usize]));
    let extent = bounds.max - bounds.min;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    let mid = (order.len() + WIDTH) / (2 * WIDTH) * WIDTH;
    order.select_nth_unstable_by(mid, |&a, &b| {
        centroids[a as usize][axis]
            .total_cmp(&centroids[b as usize][axis])
            .then(a.cmp(&b))
    });
    order.split_at_mut(mid)
}
