//! Structural validation of a [`Bvh`]: bounds, primitive references, indices, cycles, depth
//! and sibling layout. Every test calls [`Bvh::validate`] after every build.

use crate::{Aabb, Bvh, BvhNode};

/// The deepest tree (in levels; a lone root leaf is depth 1) the builders produce and
/// [`Bvh::validate`] accepts. Ordered traversal pushes at most one node per level, so a
/// traversal stack of `MAX_DEPTH` entries always suffices; the CPU reference and the GPU
/// kernels use [`TRAVERSE_STACK_SIZE`] entries.
pub const MAX_DEPTH: u32 = 64;

/// Entries of the per-ray traversal stack (CPU reference and GPU kernels): `2 · MAX_DEPTH`.
pub const TRAVERSE_STACK_SIZE: usize = 2 * MAX_DEPTH as usize;

/// Errors of the BVH crate: a tree that is not well formed.
#[non_exhaustive]
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BvhError {
    /// The tree has no nodes but there are primitives, or nodes but no primitives.
    #[error("tree has {nodes} nodes for {prims} primitives")]
    EmptyMismatch { nodes: usize, prims: usize },
    /// `prim_indices` does not have one entry per primitive.
    #[error("prim_indices has {indices} entries but there are {prims} primitives")]
    PrimCountMismatch { indices: usize, prims: usize },
    /// An inner node's children lie outside the node array or at the root.
    #[error("node {node}: children {first} and {first}+1 out of range (nodes: {len})")]
    ChildOutOfRange { node: usize, first: u32, len: usize },
    /// A leaf's primitive range runs past `prim_indices`.
    #[error("leaf {node}: primitives {first}..{first}+{count} out of range ({len} indices)")]
    LeafRangeOutOfRange {
        node: usize,
        first: u32,
        count: u32,
        len: usize,
    },
    /// An entry of `prim_indices` is not a primitive index.
    #[error("prim_indices[{slot}] = {prim} is not below the primitive count {prims}")]
    PrimIndexOutOfRange {
        slot: usize,
        prim: u32,
        prims: usize,
    },
    /// Two leaves (or one leaf twice) reference the same primitive.
    #[error("primitive {prim} is referenced more than once")]
    PrimReferencedTwice { prim: u32 },
    /// A primitive is referenced by no leaf.
    #[error("primitive {prim} is referenced by no leaf")]
    PrimNotReferenced { prim: u32 },
    /// A node is reached twice from the root (a cycle or a shared child).
    #[error("node {node} is reached twice (cycle or shared subtree)")]
    NodeReachedTwice { node: usize },
    /// A node cannot be reached from the root.
    #[error("node {node} is not reachable from the root")]
    UnreachableNode { node: usize },
    /// A node's box does not contain a child's box.
    #[error("node {node}'s box does not contain its child {child}'s box")]
    ChildNotContained { node: usize, child: usize },
    /// A leaf's box does not contain one of its primitives' boxes.
    #[error("leaf {node}'s box does not contain primitive {prim}'s box")]
    PrimNotContained { node: usize, prim: u32 },
    /// A node's box has a NaN coordinate.
    #[error("node {node}'s box has a NaN coordinate")]
    NanBounds { node: usize },
    /// The tree is deeper than the traversal stack allows.
    #[error("tree depth exceeds MAX_DEPTH = {max} (node {node} is at depth {depth})")]
    TooDeep { node: usize, depth: u32, max: u32 },
    /// f32 cannot represent the scene at any power-of-two scale (`robust::scale_for_precision`).
    #[error("scene cannot be rescaled for f32 precision: {reason}")]
    Unrepresentable { reason: String },
}

/// Counts of a validated tree.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BvhStats {
    pub nodes: usize,
    pub inner: usize,
    pub leaves: usize,
    pub prims: usize,
    /// Levels of the deepest leaf (a lone root leaf is 1).
    pub depth: u32,
    pub max_leaf_size: u32,
    /// SAH cost with `C_trav = C_isect = 1` ([`Bvh::sah_cost_default`]).
    pub sah_cost: f32,
    /// [`Bvh::bytes`].
    pub bytes: usize,
}

impl Bvh {
    /// Checks that the tree is well formed for primitives with boxes `prim_boxes` (original
    /// order): every node's box contains its children's or its primitives' boxes (primitive
    /// boxes that are empty or not finite are exempt: the builders treat those primitives as
    /// points, see [`mod@crate::build`]); every primitive is referenced
    /// exactly once; every index is in range; every node is reached exactly once from the root
    /// (no cycles, no sharing, none unreachable); children are adjacent siblings after their
    /// parent; no node box is NaN; depth ≤ [`MAX_DEPTH`]. Terminates on any input.
    pub fn validate(&self, prim_boxes: &[Aabb]) -> Result<BvhStats, BvhError> {
        let nodes = &self.nodes;
        let nprims = prim_boxes.len();
        if nodes.is_empty() || nprims == 0 {
            if nodes.is_empty() && nprims == 0 && self.prim_indices.is_empty() {
                return Ok(BvhStats::default());
            }
            return Err(BvhError::EmptyMismatch {
                nodes: nodes.len(),
                prims: nprims,
            });
        }
        if self.prim_indices.len() != nprims {
            return Err(BvhError::PrimCountMismatch {
                indices: self.prim_indices.len(),
                prims: nprims,
            });
        }
        let mut seen_prim = vec![false; nprims];
        let mut seen_node = vec![false; nodes.len()];
        let mut stats = BvhStats {
            nodes: nodes.len(),
            prims: nprims,
            ..Default::default()
        };
        // Explicit stack of (node, depth): every node is pushed at most once, so this ends.
        let mut stack: Vec<(usize, u32)> = vec![(0, 1)];
        seen_node[0] = true;
        while let Some((i, depth)) = stack.pop() {
            let node: &BvhNode = &nodes[i];
            if depth > MAX_DEPTH {
                return Err(BvhError::TooDeep {
                    node: i,
                    depth,
                    max: MAX_DEPTH,
                });
            }
            stats.depth = stats.depth.max(depth);
            let b = node.aabb();
            if b.min.is_nan() || b.max.is_nan() {
                return Err(BvhError::NanBounds { node: i });
            }
            if node.is_leaf() {
                stats.leaves += 1;
                stats.max_leaf_size = stats.max_leaf_size.max(node.count);
                let (first, count) = (node.left_or_first, node.count);
                let end = u64::from(first) + u64::from(count);
                if end > self.prim_indices.len() as u64 {
                    return Err(BvhError::LeafRangeOutOfRange {
                        node: i,
                        first,
                        count,
                        len: self.prim_indices.len(),
                    });
                }
                for slot in first as usize..end as usize {
                    let prim = self.prim_indices[slot];
                    let Some(seen) = seen_prim.get_mut(prim as usize) else {
                        return Err(BvhError::PrimIndexOutOfRange {
                            slot,
                            prim,
                            prims: nprims,
                        });
                    };
                    if *seen {
                        return Err(BvhError::PrimReferencedTwice { prim });
                    }
                    *seen = true;
                    let pb = &prim_boxes[prim as usize];
                    // Non-finite boxes are not contained: the builders replace them by points.
                    let finite = pb.min.is_finite() && pb.max.is_finite();
                    if finite && !b.contains(pb) {
                        return Err(BvhError::PrimNotContained { node: i, prim });
                    }
                }
            } else {
                stats.inner += 1;
                let first = node.left_or_first;
                let c = first as usize;
                // Siblings: children at first and first + 1, never the root.
                if c == 0 || c.checked_add(1).is_none_or(|r| r >= nodes.len()) {
                    return Err(BvhError::ChildOutOfRange {
                        node: i,
                        first,
                        len: nodes.len(),
                    });
                }
                for child in [c, c + 1] {
                    if seen_node[child] {
                        return Err(BvhError::NodeReachedTwice { node: child });
                    }
                    seen_node[child] = true;
                    if !b.contains(&nodes[child].aabb()) {
                        return Err(BvhError::ChildNotContained { node: i, child });
                    }
                    stack.push((child, depth + 1));
                }
            }
        }
        if let Some(node) = seen_node.iter().position(|&s| !s) {
            return Err(BvhError::UnreachableNode { node });
        }
        if let Some(prim) = seen_prim.iter().position(|&s| !s) {
            return Err(BvhError::PrimNotReferenced { prim: prim as u32 });
        }
        stats.sah_cost = self.sah_cost_default();
        stats.bytes = self.bytes();
        Ok(stats)
    }
}
