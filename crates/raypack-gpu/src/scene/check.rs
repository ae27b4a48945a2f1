//! The structure check every upload runs before the kernels may trust a tree: indices in
//! range, no cycles or shared nodes, and the depth and stack the traversal needs.

use raypack_bvh::wide::is_empty_slot;
use raypack_bvh::{Bvh, BvhNode};

use crate::{GpuError, Result};

/// Levels of the deepest leaf (a lone root leaf is 1) and the most stack entries an ordered
/// traversal can push on the way down (an inner node pushes all of its children but the
/// nearest), checking every index on the way: an error for out-of-range children or leaf
/// ranges, for cycles or shared nodes, and for a referenced empty slot. `width` is 2 for a
/// binary `Bvh` (children at `left_or_first` and `+ 1`), `wide::WIDTH` for a `WideBvh`'s node
/// array (four slots, unused ones marked by `EMPTY_SLOT`).
pub(super) fn checked_tree(
    nodes: &[BvhNode],
    width: usize,
    tri_count: usize,
) -> Result<(u32, u32)> {
    if nodes.is_empty() {
        return Ok((0, 0));
    }
    let mut visited = vec![false; nodes.len()];
    let mut stack = vec![(0usize, 1u32, 0u32)];
    let (mut depth, mut need) = (0, 0);
    while let Some((i, d, pushed)) = stack.pop() {
        if std::mem::replace(&mut visited[i], true) {
            return Err(GpuError::CorruptBvh {
                reason: format!("node {i} is reached twice"),
            });
        }
        depth = depth.max(d);
        need = need.max(pushed);
        let n = &nodes[i];
        let first = n.left_or_first as usize;
        if n.is_leaf() {
            if first + n.count as usize > tri_count {
                return Err(GpuError::CorruptBvh {
                    reason: format!(
                        "leaf {i}: triangles {first}..{} out of range ({tri_count})",
                        first + n.count as usize
                    ),
                });
            }
            continue;
        }
        if width > 2 && is_empty_slot(n) {
            return Err(GpuError::CorruptBvh {
                reason: format!("node {i}: an empty slot is referenced"),
            });
        }
        if first == 0 || first + width > nodes.len() {
            return Err(GpuError::CorruptBvh {
                reason: format!("node {i}: children {first}..{} out of range", first + width),
            });
        }
        // No allocation per node: this walk runs over every node of every upload.
        let used = |k: &usize| width == 2 || !is_empty_slot(&nodes[*k]);
        let children = (first..first + width).filter(used).count() as u32;
        if children == 0 {
            return Err(GpuError::CorruptBvh {
                reason: format!("node {i}: an inner node without children"),
            });
        }
        let below = pushed + children - 1;
        // Reversed, so the first child is walked first (the order only affects messages).
        for k in (first..first + width).rev().filter(used) {
            stack.push((k, d + 1, below));
        }
    }
    Ok((depth, need))
}

/// Levels of the deepest leaf of a binary tree, checked as [`checked_tree`] does.
pub(super) fn checked_depth(bvh: &Bvh, tri_count: usize) -> Result<u32> {
    checked_tree(&bvh.nodes, 2, tri_count).map(|(depth, _)| depth)
}
