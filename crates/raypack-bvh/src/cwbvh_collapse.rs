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
    /// Each part's row of the dynamic programme, the choices that [`Plan::children`] follows.
    rows: Vec<Row>,
    /// The collapsed tree's cost (with the root an inner node), for the tests.
    #[cfg_attr(not(test), expect(dead_code))]
    root_cost: f64,
}

impl Plan {
    /// The plan for `bvh` (a valid binary tree) over the original-order `prim_boxes`.
    pub fn new(bvh: &Bvh, prim_boxes: &[Aabb]) -> Self {
        let (parts, rows) = solve(bvh, prim_boxes);
        let root_cost = match parts.first().and_then(|r| r.kids) {
            Some([l, r]) => {
                let k = usize::from(rows[0].inner_split);
                C_NODE * area(&parts[0].bounds)
                    + rows[l as usize].cost[k - 1]
                    + rows[r as usize].cost[WIDTH - k - 1]
            }
            None => C_NODE * area(&parts[0].bounds) + rows[0].cost[0],
        };
        Self {
            parts,
            rows,
            root_cost,
        }
    }

    /// The children of the wide node made of part `p` (the root is part 0).
    pub fn children(&self, p: u32) -> Vec<Child> {
        let mut out = Vec::with_capacity(WIDTH);
        match self.parts[p as usize].kids {
            Some([l, r]) => {
                let k = usize::from(self.rows[p as usize].inner_split);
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
        let c = self.rows[p as usize].choice[slots - 1];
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

/// One part's row of the dynamic programme.
#[derive(Clone, Copy, Debug, Default)]
struct Row {
    /// `cost[i − 1]`: the least cost of the part as at most `i` children.
    cost: [f64; WIDTH],
    /// `choice[i − 1]` for `i` slots: for `i = 1`, 0 a leaf and 1 an inner node; for `i > 1`,
    /// 0 the same as `i − 1` slots, else the slots `k` the first half takes.
    choice: [u8; WIDTH],
    /// The slots the first half takes when the part is an inner node (all eight shared).
    inner_split: u8,
}

/// Subtrees of fewer parts than this are solved on one thread.
const SERIAL_PARTS: usize = 1 << 14;

/// The cost of `part` as a leaf: infinite above [`CW_MAX_LEAF`] triangles.
fn leaf_cost(part: &Part) -> f64 {
    if part.count <= CW_MAX_LEAF {
        C_PRIM * area(&part.bounds) * f64::from(part.count)
    } else {
        f64::INFINITY
    }
}

/// The row of a part without halves (one triangle).
fn row_of_leaf(part: &Part) -> Row {
    Row {
        cost: [leaf_cost(part); WIDTH],
        ..Row::default()
    }
}

/// The row of a part from the rows of its halves.
fn row(part: &Part, l: &Row, r: &Row) -> Row {
    let leaf = leaf_cost(part);
    // The best split of `slots` between the halves: (cost, slots of the first half).
    let split = |slots: usize| {
        (2..slots)
            .map(|k| (l.cost[k - 1] + r.cost[slots - k - 1], k as u8))
            .fold((l.cost[0] + r.cost[slots - 2], 1u8), |b, c| {
                if c.0 < b.0 { c } else { b }
            })
    };
    let (shared, inner_split) = split(WIDTH);
    let inner = C_NODE * area(&part.bounds) + shared;
    let mut cost = [0f64; WIDTH];
    let mut choice = [0u8; WIDTH];
    (cost[0], choice[0]) = if leaf <= inner { (leaf, 0) } else { (inner, 1) };
    for i in 2..=WIDTH {
        let (c, k) = split(i);
        (cost[i - 1], choice[i - 1]) = if c < cost[i - 2] {
            (c, k)
        } else {
            (cost[i - 2], 0)
        };
    }
    Row {
        cost,
        choice,
        inner_split,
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

/// The parts of `bvh` in preorder (binary nodes, then the leaf-order halves of binary leaves
/// of more than one triangle) and their rows, bottom up. Every subtree's parts are counted
/// first, so the two halves of a large subtree fill their own slices in parallel: a part's
/// row depends only on its halves'.
fn solve(bvh: &Bvh, prim_boxes: &[Aabb]) -> (Vec<Part>, Vec<Row>) {
    let mut sizes = vec![0u32; bvh.nodes.len()];
    let total = subtree_parts(bvh, 0, &mut sizes);
    let mut out = vec![
        Part {
            first: 0,
            count: 0,
            bounds: Aabb::EMPTY,
            kids: None,
        };
        total as usize
    ];
    let mut rows = vec![Row::default(); total as usize];
    let fill = Fill {
        bvh,
        prim_boxes,
        sizes: &sizes,
    };
    fill.node(0, 0, &mut out, &mut rows);
    (out, rows)
}

/// The parts of a range of `count` triangles: itself and, above one, both halves' parts.
fn range_parts(count: u32) -> u32 {
    (2 * count).max(2) - 1
}

/// The parts of binary node `i`'s subtree, recording each inner node's in `sizes` (depth is
/// at most [`crate::MAX_DEPTH`] in a valid tree).
fn subtree_parts(bvh: &Bvh, i: u32, sizes: &mut [u32]) -> u32 {
    let n = &bvh.nodes[i as usize];
    let size = if n.is_leaf() {
        range_parts(n.count)
    } else {
        let l = n.left_or_first;
        1 + subtree_parts(bvh, l, sizes) + subtree_parts(bvh, l + 1, sizes)
    };
    sizes[i as usize] = size;
    size
}

/// What filling the parts needs.
struct Fill<'a> {
    bvh: &'a Bvh,
    prim_boxes: &'a [Aabb],
    /// Parts per binary subtree, from [`subtree_parts`].
    sizes: &'a [u32],
}

impl Fill<'_> {
    /// Fills `out` and `rows` (their first elements are part `at`'s) with binary node `i`'s
    /// subtree.
    fn node(&self, i: u32, at: u32, out: &mut [Part], rows: &mut [Row]) {
        let n = &self.bvh.nodes[i as usize];
        if n.is_leaf() {
            self.range(n.left_or_first, n.count, at, out, rows);
            return;
        }
        let l = n.left_or_first;
        let left_size = self.sizes[l as usize] as usize;
        let serial = out.len() < SERIAL_PARTS;
        let (head, left, right) = split_subtree(out, left_size);
        let (row_head, left_rows, right_rows) = split_subtree(rows, left_size);
        let (a, b) = (at + 1, at + 1 + left_size as u32);
        if serial {
            self.node(l, a, left, left_rows);
            self.node(l + 1, b, right, right_rows);
        } else {
            rayon::join(
                || self.node(l, a, left, left_rows),
                || self.node(l + 1, b, right, right_rows),
            );
        }
        *head = Part {
            first: left[0].first.min(right[0].first),
            count: left[0].count + right[0].count,
            bounds: n.aabb(),
            kids: Some([a, b]),
        };
        *row_head = row(head, &left_rows[0], &right_rows[0]);
    }

    /// Fills `out` (its first element is part `at`) with the range of `count` triangles from
    /// `first` in leaf order, halved down to single triangles (a range's box is its halves').
    fn range(&self, first: u32, count: u32, at: u32, out: &mut [Part], rows: &mut [Row]) {
        if count <= 1 {
            let bounds = (first..first + count)
                .map(|k| self.prim_boxes[self.bvh.prim_indices[k as usize] as usize])
                .filter(|b| b.min.is_finite() && b.max.is_finite())
                .fold(Aabb::EMPTY, Aabb::union);
            out[0] = Part {
                first,
                count,
                bounds,
                kids: None,
            };
            rows[0] = row_of_leaf(&out[0]);
            return;
        }
        let h = count / 2;
        let left_size = range_parts(h);
        let (a, b) = (at + 1, at + 1 + left_size);
        let (head, left, right) = split_subtree(out, left_size as usize);
        let (row_head, left_rows, right_rows) = split_subtree(rows, left_size as usize);
        self.range(first, h, a, left, left_rows);
        self.range(first + h, count - h, b, right, right_rows);
        *head = Part {
            first,
            count,
            bounds: left[0].bounds.union(right[0].bounds),
            kids: Some([a, b]),
        };
        *row_head = row(head, &left_rows[0], &right_rows[0]);
    }
}

/// A subtree's slice (in preorder) as its root, its first half's `left` elements and the rest.
fn split_subtree<T>(s: &mut [T], left: usize) -> (&mut T, &mut [T], &mut [T]) {
    let (head, rest) = s.split_first_mut().expect("a subtree has a root");
    let (l, r) = rest.split_at_mut(left);
    (head, l, r)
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
        for n in [1, 2, 5, 40, 3000, 20_000] {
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
