//! A 4-wide BVH collapsed from the binary one, for the GPU's 4-wide kernel (`trace_wide`).
//!
//! Each inner node of the binary tree absorbs the larger-area inner children of its children
//! until it has four children (the greedy collapse of Wald, Benthin & Boulos, *Getting rid of
//! packets*, RT 2008, and of Ylitie, Karras & Laine, *Efficient incoherent ray traversal on
//! GPUs through compressed wide BVHs*, HPG 2017, without their SAH-optimal assignment). Leaves
//! are the binary tree's leaves, unchanged, so the leaf order of the primitives — and the GPU's
//! leaf-ordered triangle buffer — is the same as the binary tree's.
//!
//! Layout: the node array is made of [`BvhNode`]s, so the GPU uploads, chunks and reads it
//! like the binary array. Node 0 is the root (its box and a reference); every inner node's
//! children are four consecutive nodes ("slots") starting at its `left_or_first`, each holding
//! that child's box and reference: `count > 0` a leaf of primitives
//! `left_or_first .. + count`, `count == 0` an inner node whose slots start at
//! `left_or_first`. An unused slot has `count == 0` and `left_or_first == EMPTY_SLOT` (its box
//! is empty, but a slab test would not reject an inverted box for every ray, so the kernels
//! test the flag). A wide node is 4 × 32 = 128 bytes, read in one go.

use crate::{Aabb, Bvh, BvhNode};

/// Children per wide node.
pub const WIDTH: usize = 4;

/// `left_or_first` of an unused slot.
pub const EMPTY_SLOT: u32 = u32::MAX;

/// A 4-wide BVH in the layout above.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WideBvh {
    /// The root, then groups of [`WIDTH`] slots.
    pub nodes: Vec<BvhNode>,
    /// The binary tree's primitive permutation (leaf order), unchanged.
    pub prim_indices: Vec<u32>,
}

impl WideBvh {
    /// Collapses `bvh` (a valid binary tree) into a 4-wide one over the same leaves.
    pub fn from_binary(bvh: &Bvh) -> Self {
        let Some(root) = bvh.nodes.first() else {
            return Self::default();
        };
        let mut nodes = vec![*root];
        if !root.is_leaf() {
            // Slots of the wide node collapsed from binary node `b` go at `nodes[at..at + 4]`.
            nodes[0].left_or_first = 1;
            let mut todo = vec![(0usize, 1usize)];
            nodes.resize(1 + WIDTH, empty_slot());
            while let Some((b, at)) = todo.pop() {
                for (k, c) in collapse(bvh, b).into_iter().enumerate() {
                    let Some(c) = c else { continue };
                    let mut slot = bvh.nodes[c];
                    if !slot.is_leaf() {
                        let group = nodes.len();
                        nodes.resize(group + WIDTH, empty_slot());
                        slot.left_or_first = group as u32;
                        todo.push((c, group));
                    }
                    nodes[at + k] = slot;
                }
            }
        }
        Self {
            nodes,
            prim_indices: bvh.prim_indices.clone(),
        }
    }

    /// Bytes of the node array plus the primitive index array.
    pub fn bytes(&self) -> usize {
        self.nodes.len() * size_of::<BvhNode>() + self.prim_indices.len() * 4
    }

    /// Bounds of the whole tree (the root's box), or the empty box.
    pub fn bounds(&self) -> Aabb {
        self.nodes.first().map_or(Aabb::EMPTY, BvhNode::aabb)
    }

    /// The used slots of the wide node whose slots start at `first`.
    pub fn children(&self, first: u32) -> impl Iterator<Item = (usize, &BvhNode)> {
        let first = first as usize;
        self.nodes[first..first + WIDTH]
            .iter()
            .enumerate()
            .filter(|(_, n)| !is_empty_slot(n))
            .map(move |(k, n)| (first + k, n))
    }
}

/// True for an unused slot.
pub fn is_empty_slot(n: &BvhNode) -> bool {
    n.count == 0 && n.left_or_first == EMPTY_SLOT
}

fn empty_slot() -> BvhNode {
    BvhNode {
        min: [f32::INFINITY; 3],
        left_or_first: EMPTY_SLOT,
        max: [f32::NEG_INFINITY; 3],
        count: 0,
    }
}

/// The up to four binary nodes that become the children of the wide node for inner binary
/// node `b`: its two children, then repeatedly the inner one of largest surface area replaced
/// by its two children (ties: the first in order). Children keep their left-to-right order.
fn collapse(bvh: &Bvh, b: usize) -> [Option<usize>; WIDTH] {
    let mut kids: Vec<usize> = {
        let f = bvh.nodes[b].left_or_first as usize;
        vec![f, f + 1]
    };
    while kids.len() < WIDTH {
        let widest = kids
            .iter()
            .enumerate()
            .filter(|(_, c)| !bvh.nodes[**c].is_leaf())
            .map(|(k, c)| (k, bvh.nodes[*c].aabb().half_area()))
            .fold(None::<(usize, f32)>, |best, (k, a)| match best {
                Some((_, ba)) if ba >= a => best,
                _ => Some((k, a)),
            });
        let Some((k, _)) = widest else { break };
        let f = bvh.nodes[kids[k]].left_or_first as usize;
        kids.splice(k..=k, [f, f + 1]);
    }
    let mut out = [None; WIDTH];
    for (o, c) in out.iter_mut().zip(kids) {
        *o = Some(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;
    use crate::{BuildConfig, build_triangles};

    fn soup(n: usize) -> Vec<[Vec3; 3]> {
        raypack_testkit::soup(n, 0.03, &mut raypack_testkit::Rng::new(12345))
    }

    /// Every leaf of the binary tree appears exactly once, each slot's box contains its
    /// subtree, and the root box is the binary root's.
    #[test]
    fn collapse_keeps_every_leaf_and_bounds_its_subtrees() {
        for n in [1, 2, 3, 7, 100, 5000] {
            let tris = soup(n);
            let bvh = build_triangles(&tris, &BuildConfig::balanced());
            let wide = WideBvh::from_binary(&bvh);
            assert_eq!(wide.bounds(), bvh.bounds());
            assert_eq!(wide.prim_indices, bvh.prim_indices);
            let mut leaves: Vec<(u32, u32)> = bvh
                .nodes
                .iter()
                .filter(|n| n.is_leaf())
                .map(|n| (n.left_or_first, n.count))
                .collect();
            let mut seen = Vec::new();
            let mut stack = vec![0usize];
            let mut inner = 0;
            while let Some(i) = stack.pop() {
                let n = wide.nodes[i];
                if n.is_leaf() {
                    seen.push((n.left_or_first, n.count));
                    let b = n.aabb();
                    for k in n.left_or_first..n.left_or_first + n.count {
                        for v in tris[wide.prim_indices[k as usize] as usize] {
                            assert!(b.contains_point(v), "n={n:?}: leaf box misses a vertex");
                        }
                    }
                    continue;
                }
                inner += 1;
                let kids: Vec<_> = wide.children(n.left_or_first).collect();
                assert!(
                    kids.len() >= 2,
                    "an inner wide node has at least two children"
                );
                for (k, c) in kids {
                    assert!(n.aabb().contains(&c.aabb()), "child box outside its parent");
                    stack.push(k);
                }
            }
            leaves.sort_unstable();
            seen.sort_unstable();
            assert_eq!(leaves, seen, "n={n}: leaves differ");
            assert_eq!(wide.nodes.len(), 1 + WIDTH * inner);
            if n >= 100 {
                // A collapse that absorbed no grandchildren would give 2 children per node;
                // the greedy one fills most nodes (measured 2.9–3.3 here).
                let used = wide
                    .nodes
                    .iter()
                    .skip(1)
                    .filter(|x| !is_empty_slot(x))
                    .count();
                let fill = used as f64 / inner as f64;
                assert!(fill >= 2.8, "n={n}: {fill:.2} children per wide node");
            }
        }
    }

    #[test]
    fn empty_and_single_leaf_trees() {
        assert!(WideBvh::from_binary(&Bvh::default()).nodes.is_empty());
        let bvh = build_triangles(&soup(1), &BuildConfig::balanced());
        let wide = WideBvh::from_binary(&bvh);
        assert_eq!(wide.nodes.len(), 1);
        assert!(wide.nodes[0].is_leaf());
    }
}
