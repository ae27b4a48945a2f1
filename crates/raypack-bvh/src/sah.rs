//! Surface area heuristic cost of a finished tree, the paper's *quality* measure, depth and leaf
//! statistics, and the same cost for an obvhs tree.
//!
//! The cost (Goldsmith & Salmon 1987, MacDonald & Booth 1990):
//! `Σ_inner A(n)/A(root)·C_trav + Σ_leaves A(l)/A(root)·C_isect·prims(l)`, with surface areas
//! `A` and, by default, `C_trav = C_isect = 1`. Quality (Günther et al. 2007, slide "Results")
//! = cost(exact sweep) / cost(builder) × 100 %.

use crate::{Aabb, Bvh, BvhNode};

/// The default cost constants: `C_trav = C_isect = 1`.
pub const DEFAULT_TRAVERSAL_COST: f32 = 1.0;
/// See [`DEFAULT_TRAVERSAL_COST`].
pub const DEFAULT_INTERSECTION_COST: f32 = 1.0;

/// Quality of a tree with SAH cost `cost` relative to the exact-SAH tree's `exact_cost`:
/// `exact_cost / cost × 100` (100 % = as good as the exact sweep). NaN if `cost` is not positive.
pub fn quality_pct(exact_cost: f32, cost: f32) -> f32 {
    if cost > 0.0 {
        exact_cost / cost * 100.0
    } else {
        f32::NAN
    }
}

/// Leaf statistics of a tree.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LeafStats {
    pub leaves: usize,
    pub inner: usize,
    pub min_prims: u32,
    pub max_prims: u32,
    pub mean_prims: f32,
}

/// Any binary tree node with sibling-adjacent children, for [`sah_cost_of_nodes`].
pub trait SahNode {
    fn bounds(&self) -> Aabb;
    /// Number of primitives, 0 for an inner node.
    fn prim_count(&self) -> u32;
    /// Index of the first child (the second is at `+ 1`); only read for inner nodes.
    fn first_child(&self) -> u32;
}

impl SahNode for BvhNode {
    fn bounds(&self) -> Aabb {
        self.aabb()
    }
    fn prim_count(&self) -> u32 {
        self.count
    }
    fn first_child(&self) -> u32 {
        self.left_or_first
    }
}

#[cfg(feature = "obvhs")]
impl SahNode for obvhs::bvh2::node::Bvh2Node {
    fn bounds(&self) -> Aabb {
        let b = self.aabb();
        Aabb::new(glam::Vec3::from(b.min), glam::Vec3::from(b.max))
    }
    fn prim_count(&self) -> u32 {
        self.prim_count
    }
    fn first_child(&self) -> u32 {
        self.first_index
    }
}

/// Visits every node reachable from node 0 once as `(node, depth)` (root depth 1). Children out
/// of range are skipped and at most `nodes.len()` visits are made, so a corrupt tree ends too.
fn walk<N: SahNode>(nodes: &[N], mut f: impl FnMut(&N, u32)) {
    if nodes.is_empty() {
        return;
    }
    let mut stack = vec![(0usize, 1u32)];
    let mut budget = nodes.len();
    while let Some((i, d)) = stack.pop() {
        if budget == 0 {
            log::warn!("tree walk stopped: more visits than nodes (corrupt tree?)");
            return;
        }
        budget -= 1;
        let n = &nodes[i];
        f(n, d);
        if n.prim_count() == 0 {
            let c = n.first_child() as usize;
            if c + 1 < nodes.len() {
                stack.push((c + 1, d + 1));
                stack.push((c, d + 1));
            }
        }
    }
}

/// The SAH cost of any sibling-adjacent binary tree rooted at `nodes[0]` (see the module docs).
/// Zero for an empty tree or a root of zero area.
pub fn sah_cost_of_nodes<N: SahNode>(nodes: &[N], c_trav: f32, c_isect: f32) -> f32 {
    let Some(root) = nodes.first() else {
        return 0.0;
    };
    let root_area = f64::from(root.bounds().half_area());
    if !(root_area > 0.0) {
        return 0.0;
    }
    let mut sum = 0.0f64;
    walk(nodes, |n, _| {
        let a = f64::from(n.bounds().half_area());
        let c = n.prim_count();
        sum += if c == 0 {
            a * f64::from(c_trav)
        } else {
            a * f64::from(c_isect) * f64::from(c)
        };
    });
    (sum / root_area) as f32
}

impl Bvh {
    /// SAH cost with the given constants (see the module docs).
    pub fn sah_cost(&self, c_trav: f32, c_isect: f32) -> f32 {
        sah_cost_of_nodes(&self.nodes, c_trav, c_isect)
    }

    /// SAH cost with `C_trav = C_isect = 1`, the constants of the build table.
    pub fn sah_cost_default(&self) -> f32 {
        self.sah_cost(DEFAULT_TRAVERSAL_COST, DEFAULT_INTERSECTION_COST)
    }

    /// Levels of the deepest leaf (a lone root leaf is 1; an empty tree 0).
    pub fn depth(&self) -> u32 {
        let mut depth = 0;
        walk(&self.nodes, |_, d| depth = depth.max(d));
        depth
    }

    /// Leaf counts and primitives per leaf.
    pub fn leaf_stats(&self) -> LeafStats {
        let mut s = LeafStats {
            min_prims: u32::MAX,
            ..Default::default()
        };
        let mut total = 0u64;
        walk(&self.nodes, |n, _| {
            if n.is_leaf() {
                s.leaves += 1;
                s.min_prims = s.min_prims.min(n.count);
                s.max_prims = s.max_prims.max(n.count);
                total += u64::from(n.count);
            } else {
                s.inner += 1;
            }
        });
        if s.leaves == 0 {
            s.min_prims = 0;
        } else {
            s.mean_prims = (total as f64 / s.leaves as f64) as f32;
        }
        s
    }

    /// Converts an obvhs BVH2 (same layout: root at 0, children at `first_index` and
    /// `first_index + 1`, leaves indexing `primitive_indices`) into a [`Bvh`], so its SAH cost
    /// can be computed with our formula and it can be validated and traversed by our code.
    /// Validate the result: nothing about the input tree is assumed.
    #[cfg(feature = "obvhs")]
    pub fn from_obvhs_bvh2(b: &obvhs::bvh2::Bvh2) -> Bvh {
        let nodes = b
            .nodes
            .iter()
            .map(|n| {
                let bb = SahNode::bounds(n);
                BvhNode {
                    min: bb.min.to_array(),
                    left_or_first: n.first_index,
                    max: bb.max.to_array(),
                    count: n.prim_count,
                }
            })
            .collect();
        Bvh {
            nodes,
            prim_indices: b.primitive_indices.clone(),
        }
    }
}
