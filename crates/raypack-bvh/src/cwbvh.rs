//! A compressed 8-wide BVH (CWBVH) after Ylitie, Karras & Laine, *Efficient incoherent ray
//! traversal on GPUs through compressed wide BVHs* (HPG 2017), collapsed from the binary tree.
//!
//! # Node (80 bytes, [`CwNode`]; WGSL reader: `shaders/trace_cwbvh.wgsl`)
//! A node stores its up to eight children: a per-node origin `p` (the node box's minimum) and a
//! power-of-two scale `2^(e − 127)` per axis (`e` a biased exponent byte), and per child 8-bit
//! planes `qlo`, `qhi` with `p + q · 2^(e−127)` at least as large as the child's exact box
//! (rounded outwards at build time, checked by [`CwBvh::validate`]). `q · 2^k` is exact in f32,
//! so the decoded plane is one rounding of one addition on the CPU and on the GPU alike, fused
//! or not. Inner children sit at `child_base + popcount(imask below the slot)`, the triangles
//! of leaf children at `tri_base + offset` (at most three a leaf, 24 a node). `meta[slot]`:
//! `0` for an unused slot; `0b001_11sss` (`56 + slot`) for an inner child; `unary(count) << 5 |
//! offset` for a leaf. Children are placed in slots by octant at build time (slot `o` holds the
//! child nearest for rays of octant `o`), so traversal needs no sort: a hit child's bit lands
//! at `24 + (slot ^ octinv)` for inner children and at its triangles' offsets for leaves, and
//! the highest bit is taken first.
//!
//! # Build
//! The paper's SAH-optimal collapse of the binary tree (`cwbvh_collapse.rs`: leaves of at
//! most three triangles, binary leaves of more cut in halves of their leaf order); slot
//! assignment by the paper's octant costs, greedily (smallest cost first). [`CwBvh::sah_cost`]
//! gives the tree's cost. The greedy collapse it replaced (largest child opened first) moved
//! 4–8 % more bytes per ray (benches/NOTES.md). Refit: [`CwBvh::refit`] recomputes the exact
//! boxes bottom up and quantises them again over the same topology; after large motion,
//! rebuild the binary tree and collapse again (benches/NOTES.md times both).

use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use rayon::prelude::*;

use crate::{Aabb, Bvh, GpuTriangle};

/// Children per node.
pub const CW_WIDTH: usize = 8;
/// Most triangles a leaf child holds (three unary bits of `meta`).
pub const CW_MAX_LEAF: u32 = 3;
/// Bias of the exponent bytes: the scale is `2^(e − 127)`, `f32::from_bits(e << 23)`.
const EXP_BIAS: i32 = 127;
/// Smallest and largest unbiased exponent used (so `255 · 2^k` is a finite normal f32).
const EXP_MIN: i32 = -126;
const EXP_MAX: i32 = 119;

/// One CWBVH node: `repr(C)`, `Pod`, 80 bytes (5 × `vec4<u32>` in WGSL).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct CwNode {
    /// Quantisation origin: the node box's minimum.
    pub origin: [f32; 3],
    /// Biased exponents of the per-axis scale.
    pub exp: [u8; 3],
    /// Bit `s` set: slot `s` is an inner child.
    pub imask: u8,
    /// Node index of the first inner child.
    pub child_base: u32,
    /// Index (into `prim_indices` / the triangle buffer) of the first leaf triangle.
    pub tri_base: u32,
    /// Per slot: unused (0), inner, or a leaf's unary count and offset (module docs).
    pub meta: [u8; CW_WIDTH],
    /// Quantised lower planes, per axis then slot.
    pub qlo: [[u8; CW_WIDTH]; 3],
    /// Quantised upper planes, per axis then slot.
    pub qhi: [[u8; CW_WIDTH]; 3],
}
const _: () = assert!(size_of::<CwNode>() == 80);

/// `meta` of an inner child in `slot`.
const fn inner_meta(slot: usize) -> u8 {
    (1 << 5) | (24 + slot as u8)
}

impl CwNode {
    /// The scale of axis `a`: `2^(exp[a] − 127)`.
    #[inline]
    pub fn scale(&self, a: usize) -> f32 {
        f32::from_bits(u32::from(self.exp[a]) << 23)
    }

    /// Plane `q` of axis `a` decoded as the kernels decode it (one rounding).
    #[inline]
    pub fn decode(&self, a: usize, q: u8) -> f32 {
        self.origin[a] + f32::from(q) * self.scale(a)
    }

    /// The decoded (conservative) box of `slot`; inverted for an unused slot.
    pub fn child_box(&self, slot: usize) -> Aabb {
        let c = |a: usize, q: &[[u8; CW_WIDTH]; 3]| self.decode(a, q[a][slot]);
        Aabb::new(
            Vec3::new(c(0, &self.qlo), c(1, &self.qlo), c(2, &self.qlo)),
            Vec3::new(c(0, &self.qhi), c(1, &self.qhi), c(2, &self.qhi)),
        )
    }

    /// True when `slot` is an inner child.
    #[inline]
    pub fn is_inner(&self, slot: usize) -> bool {
        self.meta[slot] & 0b1_1000 == 0b1_1000
    }

    /// `(offset, count)` of a leaf slot's triangles (count 0 for unused or inner slots).
    #[inline]
    pub fn leaf(&self, slot: usize) -> (u32, u32) {
        let m = self.meta[slot];
        if m == 0 || self.is_inner(slot) {
            return (0, 0);
        }
        (u32::from(m & 31), (m >> 5).count_ones())
    }

    /// Node index of inner slot `slot`.
    #[inline]
    pub fn child_index(&self, slot: usize) -> u32 {
        self.child_base + (u32::from(self.imask) & ((1u32 << slot) - 1)).count_ones()
    }
}

/// A compressed wide BVH: nodes (root first), its own triangle order, the exact root box.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CwBvh {
    pub nodes: Vec<CwNode>,
    /// `prim_indices[k]`: the original index of the k-th triangle in this tree's order.
    pub prim_indices: Vec<u32>,
    /// The exact bounds of the scene (the binary root's box): the kernels' root test and
    /// robust mode's scale.
    pub bounds: Aabb,
}

/// Slot of each child: the paper's cost `dot(child centre − node centre, octant direction)`
/// (slot `o` should hold the child a ray of octant `o` meets first), assigned greedily,
/// smallest cost first.
fn assign_slots(kids: &[(collapse::Child, Aabb)], node: &Aabb) -> [usize; CW_WIDTH] {
    let c = node.center();
    // One u64 per (child, slot): the cost in `f32::total_cmp` order above the pair, so an
    // integer sort gives the order of (cost, child, slot): 3.2× faster than sorting tuples
    // (benches/NOTES.md).
    let mut keys = [u64::MAX; CW_WIDTH * CW_WIDTH];
    for (k, (_, b)) in kids.iter().enumerate() {
        let d = if b.is_empty() {
            Vec3::ZERO
        } else {
            b.center() - c
        };
        for s in 0..CW_WIDTH {
            let sign = |bit: usize| if s & bit != 0 { -1.0 } else { 1.0 };
            let dir = Vec3::new(sign(4), sign(2), sign(1));
            let bits = d.dot(dir).to_bits();
            let ordered = if bits >> 31 == 1 {
                !bits
            } else {
                bits | 1 << 31
            };
            keys[k * CW_WIDTH + s] = u64::from(ordered) << 6 | (k * CW_WIDTH + s) as u64;
        }
    }
    let keys = &mut keys[..kids.len() * CW_WIDTH];
    keys.sort_unstable();
    let mut slot = [usize::MAX; CW_WIDTH];
    let mut used = [false; CW_WIDTH];
    for key in keys.iter() {
        let (k, s) = ((key >> 3 & 7) as usize, (key & 7) as usize);
        if slot[k] == usize::MAX && !used[s] {
            slot[k] = s;
            used[s] = true;
        }
    }
    slot
}

/// The biased exponent of an axis spanning `[lo, hi]` from `lo`: the smallest with
/// `lo + 255 · 2^k ≥ hi` as decoded.
fn axis_exponent(lo: f32, hi: f32) -> u8 {
    let ext = f64::from(hi) - f64::from(lo);
    let mut k = if ext > 0.0 {
        ((ext / 255.0).log2().ceil() as i32).clamp(EXP_MIN, EXP_MAX)
    } else {
        EXP_MIN
    };
    let decoded = |k: i32| lo + 255.0 * f32::from_bits(((k + EXP_BIAS) as u32) << 23);
    while k > EXP_MIN && decoded(k - 1) >= hi {
        k -= 1;
    }
    while k < EXP_MAX && decoded(k) < hi {
        k += 1;
    }
    (k + EXP_BIAS) as u8
}

/// The quantisation grid of a node whose children span `bounds`: origin and exponents.
fn set_frame(n: &mut CwNode, bounds: &Aabb) {
    if bounds.is_empty() {
        n.origin = [0.0; 3];
        n.exp = [EXP_BIAS as u8; 3];
    } else {
        n.origin = bounds.min.to_array();
        for a in 0..3 {
            n.exp[a] = axis_exponent(bounds.min[a], bounds.max[a]);
        }
    }
}

/// Quantises the children boxes of `node` (whose origin and exponents are set) outwards.
fn quantise(node: &mut CwNode, slot: usize, b: &Aabb) {
    for a in 0..3 {
        if b.is_empty() {
            node.qlo[a][slot] = 255;
            node.qhi[a][slot] = 0;
            continue;
        }
        let (lo, hi) = (b.min[a], b.max[a]);
        let s = f64::from(node.scale(a));
        let p = f64::from(node.origin[a]);
        let mut ql = ((f64::from(lo) - p) / s).floor().clamp(0.0, 255.0) as u8;
        while ql > 0 && node.decode(a, ql) > lo {
            ql -= 1;
        }
        let mut qh = ((f64::from(hi) - p) / s).ceil().clamp(0.0, 255.0) as u8;
        while qh < 255 && node.decode(a, qh) < hi {
            qh += 1;
        }
        node.qlo[a][slot] = ql;
        node.qhi[a][slot] = qh;
    }
}

/// A node made from one part of the plan, without its offsets (`child_base`, `tri_base`): its
/// leaves' triangle ranges and its inner children's parts, both in slot order.
struct Record {
    node: CwNode,
    leaves: Vec<(u32, u32)>,
    inner: Vec<u32>,
}

/// The node of part `p`: its children's slots, grid, planes and `meta`.
fn record(plan: &collapse::Plan, p: u32) -> Record {
    let bounds_of = |c: &collapse::Child| plan.parts[c.part() as usize].bounds;
    let kids: Vec<(collapse::Child, Aabb)> = plan
        .children(p)
        .into_iter()
        .map(|c| (c, bounds_of(&c)))
        .collect();
    let bounds = kids.iter().fold(Aabb::EMPTY, |u, (_, k)| u.union(*k));
    let slots = assign_slots(&kids, &bounds);
    let mut by_slot: [Option<usize>; CW_WIDTH] = [None; CW_WIDTH];
    for (k, &s) in slots[..kids.len()].iter().enumerate() {
        by_slot[s] = Some(k);
    }
    let mut r = Record {
        node: CwNode::zeroed(),
        leaves: Vec::new(),
        inner: Vec::new(),
    };
    let n = &mut r.node;
    set_frame(n, &bounds);
    let mut offset = 0;
    for (s, k) in by_slot.iter().enumerate() {
        let Some(k) = *k else {
            quantise(n, s, &Aabb::EMPTY);
            continue;
        };
        let (child, cb) = kids[k];
        quantise(n, s, &cb);
        match child {
            collapse::Child::Leaf(q) => {
                let part = &plan.parts[q as usize];
                debug_assert!(
                    part.count <= CW_MAX_LEAF,
                    "the plan's leaves hold at most 3"
                );
                n.meta[s] = (((1u32 << part.count) - 1) << 5 | offset) as u8;
                offset += part.count;
                r.leaves.push((part.first, part.count));
            }
            collapse::Child::Inner(q) => {
                n.imask |= 1 << s;
                n.meta[s] = inner_meta(s);
                r.inner.push(q);
            }
        }
    }
    r
}

impl CwBvh {
    /// Collapses `bvh` (a valid binary tree over `tris`, original order) into a CWBVH.
    pub fn from_binary(bvh: &Bvh, tris: &[[Vec3; 3]]) -> Self {
        let prim_boxes: Vec<Aabb> = tris.iter().map(|t| Aabb::from_points(t)).collect();
        Self::from_binary_boxes(bvh, &prim_boxes)
    }

    /// [`CwBvh::from_binary`] from the primitives' boxes (original order).
    pub fn from_binary_boxes(bvh: &Bvh, prim_boxes: &[Aabb]) -> Self {
        if bvh.nodes.is_empty() {
            return Self::default();
        }
        let plan = collapse::Plan::new(bvh, prim_boxes);
        let mut nodes: Vec<CwNode> = Vec::new();
        let mut prims: Vec<u32> = Vec::with_capacity(bvh.prim_indices.len());
        // Breadth first, a level at a time: a node's inner children are allocated together, in
        // slot order, so a level's nodes are the previous level's inner children in order.
        // Each level's records are made in parallel; only their offsets are serial.
        let mut level = vec![0u32];
        while !level.is_empty() {
            let records: Vec<Record> = level.par_iter().map(|&p| record(&plan, p)).collect();
            let mut next = Vec::new();
            let mut child_base = (nodes.len() + level.len()) as u32;
            for mut r in records {
                if r.node.imask != 0 {
                    r.node.child_base = child_base;
                    child_base += r.inner.len() as u32;
                }
                r.node.tri_base = prims.len() as u32;
                for &(first, count) in &r.leaves {
                    prims.extend_from_slice(&bvh.prim_indices[first as usize..][..count as usize]);
                }
                next.extend_from_slice(&r.inner);
                nodes.push(r.node);
            }
            level = next;
        }
        Self {
            nodes,
            prim_indices: prims,
            bounds: bvh.bounds(),
        }
    }

    /// Moves the tree to new vertex positions without changing its topology: every node's
    /// exact child boxes are recomputed bottom up from `tris` (original order, the tree's
    /// triangles at their new positions) and quantised again on a new grid; slots, leaves and
    /// indices stay. Much cheaper than collapsing again (benches/NOTES.md); the tree's quality
    /// drifts with the motion as a binary refit's does, so rebuild after large motion.
    pub fn refit(&mut self, tris: &[[Vec3; 3]]) {
        let n = self.nodes.len();
        // Breadth first, each level's nodes are contiguous and its children form the next
        // level: the levels, deepest first, each refitted in parallel.
        let mut ends = Vec::new();
        let (mut lo, mut hi) = (0usize, n.min(1));
        while lo < hi {
            ends.push((lo, hi));
            let next = self.nodes[lo..hi]
                .iter()
                .filter(|m| m.imask != 0)
                .map(|m| (m.child_base + m.imask.count_ones()) as usize)
                .max()
                .unwrap_or(hi);
            (lo, hi) = (hi, next.max(hi));
        }
        let mut exact = vec![Aabb::EMPTY; n];
        let prims = &self.prim_indices;
        for &(lo, hi) in ends.iter().rev() {
            let (upper, below) = exact.split_at_mut(hi);
            self.nodes[lo..hi]
                .par_iter_mut()
                .zip(&mut upper[lo..])
                .with_min_len(256)
                .for_each(|(m, out)| {
                    let mut kids = [Aabb::EMPTY; CW_WIDTH];
                    for (s, kid) in kids.iter_mut().enumerate() {
                        if m.is_inner(s) {
                            *kid = below[m.child_index(s) as usize - hi];
                        } else if m.meta[s] != 0 {
                            let (offset, count) = m.leaf(s);
                            let first = (m.tri_base + offset) as usize;
                            *kid = prims[first..first + count as usize]
                                .iter()
                                .map(|&p| Aabb::from_points(&tris[p as usize]))
                                .filter(|b| b.min.is_finite() && b.max.is_finite())
                                .fold(Aabb::EMPTY, Aabb::union);
                        }
                    }
                    let bounds = kids.iter().fold(Aabb::EMPTY, |u, k| u.union(*k));
                    set_frame(m, &bounds);
                    for (s, kid) in kids.iter().enumerate() {
                        quantise(m, s, kid);
                    }
                    *out = bounds;
                });
        }
        if let Some(root) = exact.first() {
            self.bounds = *root;
        }
    }

    /// Bytes of the node array (plus the one 80-byte header record the GPU reads the bounds
    /// from) and the primitive index array.
    pub fn bytes(&self) -> usize {
        (self.nodes.len() + 1) * size_of::<CwNode>() + self.prim_indices.len() * 4
    }

    /// The triangles in this tree's order, ready for upload.
    pub fn gpu_triangles(&self, tris: &[[Vec3; 3]]) -> Vec<GpuTriangle> {
        self.prim_indices
            .iter()
            .map(|&p| GpuTriangle::new(&tris[p as usize], p))
            .collect()
    }

    /// SAH cost with `C_node = C_tri = 1`, relative to the root box's area: each node costs
    /// the area of its box, each triangle the area of its leaf's (decoded) box.
    pub fn sah_cost(&self) -> f64 {
        let Some(root) = self.nodes.first() else {
            return 0.0;
        };
        let root_area = f64::from(self.bounds.half_area()).max(f64::MIN_POSITIVE);
        let mut cost = f64::from(node_box(root).half_area());
        for n in &self.nodes {
            for s in 0..CW_WIDTH {
                let a = f64::from(n.child_box(s).half_area());
                if n.is_inner(s) {
                    cost += a;
                } else {
                    cost += a * f64::from(n.leaf(s).1);
                }
            }
        }
        cost / root_area
    }
}

/// The box a node's quantisation grid spans from its origin over all used slots.
fn node_box(n: &CwNode) -> Aabb {
    (0..CW_WIDTH)
        .filter(|&s| n.meta[s] != 0)
        .fold(Aabb::EMPTY, |u, s| u.union(n.child_box(s)))
}

#[path = "cwbvh_validate.rs"]
mod validate;

#[path = "cwbvh_collapse.rs"]
mod collapse;

pub use validate::{CwBvhError, CwBvhStats};

/// `b` quantised outwards to 8 bits on the grid of a node spanning `parent` (what a quantised
/// node stores for a child), decoded: the box a quantised layout's traversal tests.
pub fn quantised_box(parent: &Aabb, b: &Aabb) -> Aabb {
    if parent.is_empty() || b.is_empty() {
        return *b;
    }
    let mut n = CwNode::zeroed();
    n.origin = parent.min.to_array();
    for a in 0..3 {
        n.exp[a] = axis_exponent(parent.min[a], parent.max[a]);
    }
    quantise(&mut n, 0, b);
    n.child_box(0)
}
