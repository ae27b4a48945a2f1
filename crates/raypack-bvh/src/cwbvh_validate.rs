//! [`CwBvh::validate`]: every triangle in exactly one leaf, every node reached once, every index
//! in range, and every decoded (quantised) box containing the exact box of what lies below it.

use super::{CW_MAX_LEAF, CW_WIDTH, CwBvh};
use crate::Aabb;
use crate::validate::MAX_DEPTH;

/// What makes a [`CwBvh`] malformed.
#[non_exhaustive]
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CwBvhError {
    #[error("prim_indices has {indices} entries but there are {prims} primitives")]
    PrimCountMismatch { indices: usize, prims: usize },
    #[error("{nodes} nodes for {prims} primitives")]
    EmptyMismatch { nodes: usize, prims: usize },
    #[error("node {node} slot {slot}: child {child} out of range ({len} nodes)")]
    ChildOutOfRange {
        node: usize,
        slot: usize,
        child: u32,
        len: usize,
    },
    #[error("node {node} is reached twice")]
    NodeReachedTwice { node: usize },
    #[error("node {node} is not reachable from the root")]
    UnreachableNode { node: usize },
    #[error("node {node} slot {slot}: leaf triangles {first}..{end} out of range or over 24")]
    LeafOutOfRange {
        node: usize,
        slot: usize,
        first: u32,
        end: u32,
    },
    #[error("node {node}: imask {imask:#010b} disagrees with the slots' meta bytes")]
    MaskMismatch { node: usize, imask: u8 },
    #[error("triangle slot {slot} is in more than one leaf")]
    TriangleTwice { slot: usize },
    #[error("triangle slot {slot} is in no leaf")]
    TriangleMissing { slot: usize },
    #[error("primitive {prim} appears twice in prim_indices or is out of range")]
    BadPermutation { prim: u32 },
    #[error("node {node} slot {slot}: the quantised box {decoded:?} misses the exact {exact:?}")]
    NotConservative {
        node: usize,
        slot: usize,
        decoded: Aabb,
        exact: Aabb,
    },
    #[error("depth {depth} exceeds {max}")]
    TooDeep { depth: u32, max: u32 },
}

/// Counts of a validated tree.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CwBvhStats {
    pub nodes: usize,
    pub leaves: usize,
    /// Used slots per node.
    pub children_per_node: f64,
    /// Triangles per leaf.
    pub tris_per_leaf: f64,
    /// Levels of the deepest node (the root is 1).
    pub depth: u32,
    /// [`CwBvh::bytes`].
    pub bytes: usize,
}

impl CwBvh {
    /// Checks the tree for primitives with boxes `prim_boxes` (original order; empty or not
    /// finite boxes are exempt from containment, as in [`crate::Bvh::validate`]). Terminates on
    /// any input.
    pub fn validate(&self, prim_boxes: &[Aabb]) -> Result<CwBvhStats, CwBvhError> {
        let (nodes, n_prims) = (&self.nodes, prim_boxes.len());
        if self.prim_indices.len() != n_prims {
            return Err(CwBvhError::PrimCountMismatch {
                indices: self.prim_indices.len(),
                prims: n_prims,
            });
        }
        if nodes.is_empty() != (n_prims == 0) {
            return Err(CwBvhError::EmptyMismatch {
                nodes: nodes.len(),
                prims: n_prims,
            });
        }
        if nodes.is_empty() {
            return Ok(CwBvhStats::default());
        }
        let mut seen_prim = vec![false; n_prims];
        for &p in &self.prim_indices {
            match seen_prim.get_mut(p as usize) {
                Some(s) if !*s => *s = true,
                _ => return Err(CwBvhError::BadPermutation { prim: p }),
            }
        }
        // Walk from the root: indices, masks, leaf ranges; record the order for the boxes.
        let mut order = Vec::with_capacity(nodes.len());
        let mut depth_of = vec![0u32; nodes.len()];
        let mut seen_node = vec![false; nodes.len()];
        let mut seen_tri = vec![false; n_prims];
        let mut stats = CwBvhStats {
            nodes: nodes.len(),
            bytes: self.bytes(),
            ..Default::default()
        };
        let (mut used, mut leaf_tris) = (0usize, 0usize);
        seen_node[0] = true;
        depth_of[0] = 1;
        let mut todo = vec![0usize];
        while let Some(i) = todo.pop() {
            order.push(i);
            let n = &nodes[i];
            stats.depth = stats.depth.max(depth_of[i]);
            if depth_of[i] > MAX_DEPTH {
                return Err(CwBvhError::TooDeep {
                    depth: depth_of[i],
                    max: MAX_DEPTH,
                });
            }
            let mut imask = 0u8;
            for s in 0..CW_WIDTH {
                if n.meta[s] == 0 {
                    continue;
                }
                used += 1;
                if n.is_inner(s) {
                    imask |= 1 << s;
                    if n.meta[s] != (1 << 5) | (24 + s as u8) {
                        return Err(CwBvhError::MaskMismatch {
                            node: i,
                            imask: n.imask,
                        });
                    }
                    continue;
                }
                let (off, count) = n.leaf(s);
                let first = n.tri_base.saturating_add(off);
                let end = first.saturating_add(count);
                let unary = u32::from(n.meta[s] >> 5);
                if count > CW_MAX_LEAF
                    || unary != (1 << count) - 1
                    || off + count > 24
                    || end as usize > n_prims
                {
                    return Err(CwBvhError::LeafOutOfRange {
                        node: i,
                        slot: s,
                        first,
                        end,
                    });
                }
                stats.leaves += 1;
                leaf_tris += count as usize;
                for k in first..end {
                    if std::mem::replace(&mut seen_tri[k as usize], true) {
                        return Err(CwBvhError::TriangleTwice { slot: k as usize });
                    }
                }
            }
            if imask != n.imask {
                return Err(CwBvhError::MaskMismatch {
                    node: i,
                    imask: n.imask,
                });
            }
            for s in (0..CW_WIDTH).filter(|&s| n.is_inner(s)) {
                let c = n.child_index(s);
                let ci = c as usize;
                if ci >= nodes.len() || ci == 0 {
                    return Err(CwBvhError::ChildOutOfRange {
                        node: i,
                        slot: s,
                        child: c,
                        len: nodes.len(),
                    });
                }
                if std::mem::replace(&mut seen_node[ci], true) {
                    return Err(CwBvhError::NodeReachedTwice { node: ci });
                }
                depth_of[ci] = depth_of[i] + 1;
                todo.push(ci);
            }
        }
        if let Some(node) = seen_node.iter().position(|s| !s) {
            return Err(CwBvhError::UnreachableNode { node });
        }
        if let Some(slot) = seen_tri.iter().position(|s| !s) {
            return Err(CwBvhError::TriangleMissing { slot });
        }
        // Exact boxes bottom-up (children come after their parents in `order`), each checked
        // against the decoded box its parent stores.
        let mut exact = vec![Aabb::EMPTY; nodes.len()];
        for &i in order.iter().rev() {
            let n = &nodes[i];
            let mut b = Aabb::EMPTY;
            for s in (0..CW_WIDTH).filter(|&s| n.meta[s] != 0) {
                let e = if n.is_inner(s) {
                    exact[n.child_index(s) as usize]
                } else {
                    let (off, count) = n.leaf(s);
                    let first = n.tri_base + off;
                    (first..first + count)
                        .map(|k| prim_boxes[self.prim_indices[k as usize] as usize])
                        .filter(|b| b.min.is_finite() && b.max.is_finite())
                        .fold(Aabb::EMPTY, Aabb::union)
                };
                let decoded = n.child_box(s);
                if !decoded.contains(&e) {
                    return Err(CwBvhError::NotConservative {
                        node: i,
                        slot: s,
                        decoded,
                        exact: e,
                    });
                }
                b = b.union(e);
            }
            exact[i] = b;
        }
        if !self.bounds.contains(&exact[0]) {
            return Err(CwBvhError::NotConservative {
                node: 0,
                slot: CW_WIDTH,
                decoded: self.bounds,
                exact: exact[0],
            });
        }
        stats.children_per_node = used as f64 / nodes.len() as f64;
        stats.tris_per_leaf = leaf_tris as f64 / stats.leaves.max(1) as f64;
        Ok(stats)
    }
}
