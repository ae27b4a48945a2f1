//! The SAH-optimal collapse of a binary tree into eight-wide nodes (Ylitie, Karras & Laine
//! 2017, §3.1): bottom up, `cost[n][i]` is the least SAH cost of the subtree of `n` as a
//! forest of at most `i` children of one wide node; top down, the choices behind the root's
//! cost give every node its children.
//!
//! - A child is a leaf of at most [`CW_MAX_LEAF`] triangles (cost `c_prim · A(n) · tris`) or
//!   an inner node (cost `c_node · A(n)` plus the best split of its eight slots between its
//!   two halves).
//! - `cost[n][i]` is the better of `cost[n][i − 1]` and splitting `i` slots between the halves;
//!   `cost[n][1]` is the better of a leaf and an inner node.
//! - The halves of a binary leaf of more than one triangle are its leaf-order halves, as in
//!   the greedy collapse, so every leaf of the binary tree stays whole or is cut in order.

use super::CW_MAX_LEAF;
use crate::{Aabb, Bvh};

/// Node test cost against a triangle test (`c_node = 1`).
const C_NODE: f64 = 1.0;
/// A triangle test's cost relative to a node's eight box tests (benches/NOTES.md measures it).
const C_PRIM: f64 = 0.3;
/// Children of a wide node.
const WIDTH: usize = super::CW_WIDTH;

/// One subtree of the binary tree (or of a binary leaf's triangles), in preorder.
#[derive(Clone, Copy, Debug)]
pub(super) struct Part {
    /// Its triangles: `count` from `first` in the binary tree's leaf order.
    pub first: u32,
    pub count: u32,
    pub bounds: Aabb,
    /// Its two halves (indices into [`Plan::parts`]); `None` for one triangle.
    kids: Option<[u32; 2]>,
}

/// What a wide node's slot holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Child {
    /// A leaf of the part's triangles.
    Leaf(u32),
    /// An inner node over the part.
    Inner(u32),
}

impl Child {
    /// The part the slot holds.
    pub fn part(self) -> u32 {
        match self {
            Self::Leaf(p) | Self::Inner(p) => p,
        }
    }
}

/// The collapse's decisions for every part.
pub(super) struct Plan {
    pub parts: Vec<Part>,
    /// `choice[p][i − 1]` for `i` slots: for `i = 1`, 0 a leaf and 1 an inner node; for
    /// `i > 1`, 0 the same as `i − 1` slots, else the slots `k` the first half takes.
    choice: Vec<[u8; WIDTH]>,
    /// The slots the first half takes when the part is an inner node (all eight shared).
    inner_split: Vec<u8>,
    /// The collapsed tree's cost (with the root an inner node), for the tests.
    #[cfg_attr(not(test), expect(dead_code))]
    root_cost: f64,
}

impl Plan {
    /// The plan for `bvh` (a valid binary tree) over the original-order `prim_boxes`.
    pub fn new(bvh: &Bvh, prim_boxes: &[Aabb]) -> Self {
        let parts = parts(bvh, prim_boxes);
        let n = parts.len();
        let mut cost = vec![[0f64; WIDTH]; n];
        let mut choice = vec![[0u8; WIDTH]; n];
        let mut inner_split = vec![0u8; n];
        // Preorder: every part's halves come after it.
        for p in (0..n).rev() {
            let part = parts[p];
            let area = area(&part.bounds);
            let leaf = if part.count <= CW_MAX_LEAF {
                C_PRIM * area * f64::from(part.count)
            } else {
                f64::INFINITY
            };
            let Some([l, r]) = part.kids else {
                cost[p] = [leaf; WIDTH];
                continue;
            };
            let (l, r) = (l as usize, r as usize);
            // The best split of `slots` between the halves: (cost, slots of the first half).
            let split = |slots: usize| {
                (2..slots)
                    .map(|k| (cost[l][k - 1] + cost[r][slots - k - 1], k as u8))
                    .fold((cost[l][0] + cost[r][slots - 2], 1u8), |b, c| {
                        if c.0 < b.0 { c } else { b }
                    })
            };
            let (shared, k8) = split(WIDTH);
            inner_split[p] = k8;
            let inner = C_NODE * area + shared;
            let mut row = [0f64; WIDTH];
            let mut pick = [0u8; WIDTH];
            (row[0], pick[0]) = if leaf <= inner { (leaf, 0) } else { (inner, 1) };
            for i in 2..=WIDTH {
                let (c, k) = split(i);
                (row[i - 1], pick[i - 1]) = if c < row[i - 2] {
                    (c, k)
                } else {
                    (row[i - 2], 0)
                };
            }
            cost[p] = row;
            choice[p] = pick;
        }
        let root_cost = match parts.first().and_then(|r| r.kids) {
            Some([l, r]) => {
                let k = usize::from(inner_split[0]);
                C_NODE * area(&parts[0].bounds)
                    + cost[l as usize][k - 1]
                    + cost[r as usize][WIDTH - k - 1]
            }
            None => C_NODE * area(&parts[0].bounds) + cost[0][0],
        };
        Self {
            parts,
            choice,
            inner_split,
            root_cost,
        }
    }

    /// The children of the wide node made of part `p` (the root is part 0).
    pub fn children(&self, p: u32) -> Vec<Child> {
        let mut out = Vec::with_capacity(WIDTH);
        match self.parts[p as usize].kids {
            Some([l, r]) => {
                let k = usize::from(self.inner_split[p as usize]);
                self.expand(l, k, &mut out);
                self.expand(r, WIDTH - k, &mut out);
            }
            None => out.push(Child::Leaf(p)),
        }
        out
    }

    /// The children part `p` contributes with at most `slots` slots.
    fn expand(&self, p: u32, slots: usize, out: &mut Vec<Child>) {
        let Some([l, r]) = self.parts[p as usize].kids else {
            out.push(Child::Leaf(p));
            return;
        };
        let c = self.choice[p as usize][slots - 1];
        if slots == 1 {
            out.push(if c == 0 {
                Child::Leaf(p)
            } else {
                Child::Inner(p)
            });
        } else if c == 0 {
            self.expand(p, slots - 1, out);
        } else {
            let k = usize::from(c);
            self.expand(l, k, out);
            self.expand(r, slots - k, out);
        }
    }
}

/// Half the surface area in f64 (no overflow at 1e30), zero for an empty box.
fn area(b: &Aabb) -> f64 {
    if b.is_empty() {
        return 0.0;
    }
    let e = b.extent().as_dvec3();
    e.x * e.y + e.y * e.z + e.z * e.x
}

/// The parts of `bvh` in preorder: binary nodes, then the leaf-order halves of binary leaves
/// of more than one triangle.
fn parts(bvh: &Bvh, prim_boxes: &[Aabb]) -> Vec<Part> {
    let range_box = |first: u32, count: u32| {
        (first..first + count)
            .map(|k| prim_boxes[bvh.prim_indices[k as usize] as usize])
            .filter(|b| b.min.is_finite() && b.max.is_finite())
            .fold(Aabb::EMPTY, Aabb::union)
    };
    // A part under construction: a binary node, or a range of a binary leaf's triangles.
    enum Todo {
        Node(u32),
        Range(u32, u32),
    }
    let mut out: Vec<Part> = Vec::with_capacity(2 * bvh.nodes.len());
    // (what, the parent's index and which half it is)
    let mut stack = vec![(Todo::Node(0), None::<(usize, usize)>)];
    while let Some((todo, parent)) = stack.pop() {
        let at = out.len();
        let (first, count, bounds, halves) = match todo {
            Todo::Node(i) => {
                let n = &bvh.nodes[i as usize];
                if n.is_leaf() {
                    let (f, c) = (n.left_or_first, n.count);
                    let h =
                        (c > 1).then(|| [Todo::Range(f, c / 2), Todo::Range(f + c / 2, c - c / 2)]);
                    (f, c, range_box(f, c), h)
                } else {
                    let f = n.left_or_first;
                    (0, 0, n.aabb(), Some([Todo::Node(f), Todo::Node(f + 1)]))
                }
            }
            Todo::Range(f, c) => {
                let h = (c > 1).then(|| [Todo::Range(f, c / 2), Todo::Range(f + c / 2, c - c / 2)]);
                (f, c, range_box(f, c), h)
            }
        };
        out.push(Part {
            first,
            count,
            bounds,
            kids: None,
        });
        if let Some((p, side)) = parent {
            let kids = out[p].kids.get_or_insert([0, 0]);
            kids[side] = at as u32;
        }
        if let Some([a, b]) = halves {
            // The first half is popped first, so it comes right after its parent.
            stack.push((b, Some((at, 1))));
            stack.push((a, Some((at, 0))));
        }
    }
    // Inner binary nodes learn their ranges from their halves (which follow them).
    for p in (0..out.len()).rev() {
        if let Some([l, r]) = out[p].kids {
            let (l, r) = (out[l as usize], out[r as usize]);
            if out[p].count == 0 {
                out[p].first = l.first.min(r.first);
                out[p].count = l.count + r.count;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;
    use crate::build::{BuildConfig, build_triangles};

    fn soup(n: usize) -> Vec<[Vec3; 3]> {
        let mut z = 0x9E37_79B9_7F4A_7C15u64;
        let mut f = || {
            z = z.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (z >> 40) as f32 / (1u64 << 24) as f32
        };
        (0..n)
            .map(|_| {
                let c = Vec3::new(f(), f(), f()) * 20.0;
                [0; 3].map(|_| c + Vec3::new(f(), f(), f()))
            })
            .collect()
    }

    /// The cost of the tree the plan's children describe, summed node by node.
    fn cost_of(plan: &Plan, p: u32, leaves: &mut Vec<(u32, u32)>) -> f64 {
        let kids = plan.children(p);
        assert!((1..=WIDTH).contains(&kids.len()), "{} children", kids.len());
        let mut c = C_NODE * area(&plan.parts[p as usize].bounds);
        for k in kids {
            c += match k {
                Child::Leaf(q) => {
                    let part = plan.parts[q as usize];
                    assert!(part.count <= CW_MAX_LEAF);
                    leaves.push((part.first, part.count));
                    C_PRIM * area(&part.bounds) * f64::from(part.count)
                }
                Child::Inner(q) => cost_of(plan, q, leaves),
            };
        }
        c
    }

    /// The cost of the plainest collapse: every part of more than three triangles an inner
    /// node of its two halves.
    fn binary_cost(plan: &Plan, p: u32) -> f64 {
        let part = plan.parts[p as usize];
        let halves = part.kids.unwrap_or_default();
        let mut c = C_NODE * area(&part.bounds);
        for h in halves {
            let q = plan.parts[h as usize];
            c += if q.count <= CW_MAX_LEAF {
                C_PRIM * area(&q.bounds) * f64::from(q.count)
            } else {
                binary_cost(plan, h)
            };
        }
        c
    }

    #[test]
    fn the_plan_is_the_cheapest_and_covers_every_triangle_once() {
        for n in [1, 2, 5, 40, 3000] {
            let tris = soup(n);
            for cfg in [BuildConfig::fast(), BuildConfig::balanced()] {
                let bvh = build_triangles(&tris, &cfg);
                let boxes: Vec<Aabb> = tris.iter().map(|t| Aabb::from_points(t)).collect();
                let plan = Plan::new(&bvh, &boxes);
                let mut leaves = Vec::new();
                let rebuilt = cost_of(&plan, 0, &mut leaves);
                let rel = (rebuilt - plan.root_cost).abs() / plan.root_cost.max(1e-30);
                assert!(
                    rel < 1e-9,
                    "n={n}: {rebuilt} rebuilt, {} planned",
                    plan.root_cost
                );
                leaves.sort_unstable();
                let mut next = 0;
                for (first, count) in leaves {
                    assert_eq!(first, next, "n={n}: leaves overlap or leave a gap");
                    next += count;
                }
                assert_eq!(next as usize, n, "n={n}: every triangle in one leaf");
                if n > CW_MAX_LEAF as usize {
                    let plain = binary_cost(&plan, 0);
                    assert!(
                        plan.root_cost <= plain * (1.0 + 1e-12),
                        "n={n}: {} > {plain}",
                        plan.root_cost
                    );
                }
            }
        }
    }
}
