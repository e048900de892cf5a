//! Structural and geometric consistency check of a DPH.

use super::refit::{band_box, prism_corners};
use super::{Dph, DphError, LEAF, NONE, WIDTH};
use snug_numerics::gather::gather3;

impl Dph {
    /// Checks the hierarchy: every node and leaf is reached exactly once from the root,
    /// children follow their parent, unused child slots have empty boxes, every inner box
    /// contains its children's boxes, every leaf box
    /// contains its triangle and its prism's corners (clipped to the band box, see the
    /// module docs), leaf masks and packet indices match the children, every leaf's corner positions match the stored positions, and every
    /// triangle appears in exactly one leaf.
    ///
    /// # Errors
    /// [`DphError::Invalid`] naming the first inconsistent node (or, for "triangle"
    /// reasons, the triangle).
    pub fn validate(&self) -> Result<(), DphError> {
        let bad = |node: usize, reason: &'static str| Err(DphError::Invalid { node, reason });
        let n = self.nodes.len();
        if self.triangles.is_empty() || self.leaves.len() != self.triangles.len() {
            return bad(0, "leaf count is not the triangle count");
        }
        let mut seen = vec![false; n];
        let mut leaf_seen = vec![false; self.leaves.len()];
        let mut leaf_of = vec![NONE; self.triangles.len()];
        // (child reference, the box its parent stores for it, parent node for messages)
        let mut stack = vec![(self.root, self.root_box, 0usize)];
        while let Some((c, bx, parent)) = stack.pop() {
            if c & LEAF == 0 {
                let i = c as usize;
                if i >= n {
                    return bad(parent, "child index out of range");
                }
                if i != 0 && i <= parent {
                    return bad(i, "node does not follow its parent (not depth-first)");
                }
                if std::mem::replace(&mut seen[i], true) {
                    return bad(i, "node reached twice");
                }
                let node = &self.nodes[i];
                let leaf_mask = (0..WIDTH).fold(0, |m, k| {
                    let c = node.child[k];
                    m | (u32::from(c != NONE && c & LEAF != 0) << k)
                });
                if node.leaf_mask != leaf_mask {
                    return bad(i, "leaf mask does not match the children");
                }
                if (leaf_mask != 0) != (node.packet != NONE)
                    || (node.packet != NONE && node.packet as usize >= self.packets.len())
                {
                    return bad(i, "packet index is missing or out of range");
                }
                let mut used = 0;
                for k in 0..WIDTH {
                    let child_box = node.slot_box(k);
                    if node.child[k] == NONE {
                        if child_box.min.cmple(child_box.max).any() {
                            return bad(i, "unused slot has a non-empty box");
                        }
                        continue;
                    }
                    used += 1;
                    if !bx.contains_box(&child_box) {
                        return bad(i, "box does not contain a child's box");
                    }
                    stack.push((node.child[k], child_box, i));
                }
                if used < 2 {
                    return bad(i, "inner node with fewer than two children");
                }
            } else {
                let li = (c & !LEAF) as usize;
                let Some(leaf) = self.leaves.get(li) else {
                    return bad(parent, "leaf record out of range");
                };
                if std::mem::replace(&mut leaf_seen[li], true) {
                    return bad(parent, "leaf reached twice");
                }
                let t = leaf.triangle as usize;
                let Some(tri) = self.triangles.get(t) else {
                    return bad(parent, "leaf triangle out of range");
                };
                if leaf_of[t] != NONE {
                    return bad(t, "triangle appears in more than one leaf");
                }
                leaf_of[t] = li as u32;
                if gather3(&self.positions, tri) != leaf.verts {
                    return bad(
                        parent,
                        "leaf corners differ from the positions (missing refit?)",
                    );
                }
                if !leaf.verts.iter().all(|&v| bx.contains(v)) {
                    return bad(parent, "leaf box does not contain its triangle");
                }
                let outer = band_box(leaf, self.band);
                let (corners, clamped) = prism_corners(leaf, self.band);
                let ok = if clamped {
                    bx.contains_box(&outer)
                } else {
                    corners
                        .iter()
                        .all(|c| bx.contains(c.clamp(outer.min, outer.max)))
                };
                if !ok {
                    return bad(parent, "leaf box does not contain its prism's corners");
                }
            }
        }
        if let Some(i) = seen.iter().position(|s| !s) {
            return bad(i, "node not reachable from the root");
        }
        if let Some(t) = leaf_of.iter().position(|&l| l == NONE) {
            return bad(t, "triangle is in no leaf");
        }
        Ok(())
    }
}
