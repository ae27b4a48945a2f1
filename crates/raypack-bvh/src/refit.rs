//! Per-frame BVH update for animated triangles: refit (recompute every box bottom-up, keep the
//! topology), rebuild, and a policy that picks between them from the tree's SAH cost.
//!
//! Refitting follows Wald, Boulos & Shirley, *Ray Tracing Deformable Scenes using Dynamic
//! Bounding Volume Hierarchies* (ACM TOG 26(1), 2007): the tree built for one pose stays a
//! valid BVH for every later pose once its boxes are recomputed, but its quality drifts as
//! triangles move apart from the ones they were grouped with, so it is rebuilt when the
//! drift gets too large. Their rebuild trigger compares the refitted tree's SAH cost with the
//! cost it had right after its last rebuild; [`BvhUpdater`] does the same (see
//! [`UpdatePolicy::Auto`]).
//!
//! Node order: the builders place both children after their parent (`left_or_first > i` for
//! every inner node `i`, which [`Bvh::validate`] checks), so visiting nodes in reverse index
//! order finishes both children before their parent — one linear pass, no stack. [`Bvh::refit`]
//! checks that invariant as it goes and falls back to an explicit post-order walk for a tree
//! that breaks it.

use glam::Vec3;
use rayon::prelude::*;

use crate::{Aabb, Bvh, BvhNode};

/// Nodes below which [`Bvh::refit_par`] just calls [`Bvh::refit`].
const PARALLEL_MIN_NODES: usize = 1 << 15;
/// Slots ahead (below, for the reverse pass; above, for the parallel leaf pass) that a leaf
/// prefetches, in steps of `PREFETCH_STRIDE`.
const PREFETCH_AHEAD: usize = 4;
const PREFETCH_STRIDE: usize = 4;

/// The box of the three vertices.
#[inline(always)]
fn tri_box(t: &[Vec3; 3]) -> (Vec3, Vec3) {
    (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]))
}

/// The box of a leaf's triangles.
#[inline(always)]
fn leaf_box(node: &BvhNode, prim_indices: &[u32], tris: &[[Vec3; 3]]) -> (Vec3, Vec3) {
    let first = node.left_or_first as usize;
    let mut lo = Vec3::INFINITY;
    let mut hi = Vec3::NEG_INFINITY;
    for &p in &prim_indices[first..first + node.count as usize] {
        let (a, b) = tri_box(&tris[p as usize]);
        lo = lo.min(a);
        hi = hi.max(b);
    }
    (lo, hi)
}

/// Set node `i`'s box to the union of its children's (already final) boxes.
#[inline(always)]
fn union_children(nodes: &mut [BvhNode], i: usize) {
    let c = nodes[i].left_or_first as usize;
    let (l, r) = (&nodes[c], &nodes[c + 1]);
    let min = Vec3::from_array(l.min).min(Vec3::from_array(r.min));
    let max = Vec3::from_array(l.max).max(Vec3::from_array(r.max));
    nodes[i].min = min.to_array();
    nodes[i].max = max.to_array();
}

/// Hint the cache to load `items[prim_indices[slot]]` (a no-op off x86-64 or out of range).
#[inline(always)]
fn prefetch<T>(prim_indices: &[u32], items: &[T], slot: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(&p) = prim_indices.get(slot)
        && let Some(t) = items.get(p as usize)
    {
        prefetch_ptr(t);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (prim_indices, items, slot);
}

/// Hint the cache to load `*r`.
#[inline(always)]
fn prefetch_ptr<T>(r: &T) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        // SAFETY: SSE is part of the x86-64 baseline; a prefetch never faults or reads memory
        // into the program, and the pointer comes from a live reference.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(std::ptr::from_ref(r).cast::<i8>()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = r;
}

impl Bvh {
    /// True when every inner node's children have larger indices than the node (the builders'
    /// layout), so that a reverse linear pass refits correctly.
    pub fn children_after_parents(&self) -> bool {
        self.nodes
            .iter()
            .enumerate()
            .all(|(i, n)| n.is_leaf() || n.left_or_first as usize > i)
    }

    /// Recompute every node box bottom-up from `tris` (the same triangles, in the same original
    /// order, the tree was built over, at their new positions). Topology and `prim_indices` are
    /// kept. Single-threaded; see [`refit_par`](Self::refit_par).
    ///
    /// # Panics
    /// If the tree references a triangle index `>= tris.len()` or a child outside `nodes`
    /// (a tree that passes [`Bvh::validate`] for `tris.len()` primitives never does).
    pub fn refit(&mut self, tris: &[[Vec3; 3]]) {
        let nodes = &mut self.nodes[..];
        let prims = &self.prim_indices[..];
        // Reverse index order: children (higher indices) are final before their parent.
        for i in (0..nodes.len()).rev() {
            let n = nodes[i];
            if n.is_leaf() {
                // Leaves come in (roughly) decreasing slot order: prefetch the triangles a few
                // slots below this leaf, since the gather through prim_indices defeats the
                // hardware prefetcher once the triangles outgrow the cache. (Measured against
                // no prefetch and a node look-ahead; this was the fastest, see anim_stats.)
                let f = n.left_or_first as usize;
                for k in 1..=PREFETCH_AHEAD {
                    prefetch(prims, tris, f.wrapping_sub(k * PREFETCH_STRIDE));
                }
                let (lo, hi) = leaf_box(&n, prims, tris);
                nodes[i].min = lo.to_array();
                nodes[i].max = hi.to_array();
            } else if (n.left_or_first as usize) > i {
                union_children(nodes, i);
            } else {
                // A child before its parent: this tree is not in builder order.
                log::debug!(
                    "refit: node {i} has children at {} (before it); post-order walk",
                    n.left_or_first
                );
                self.refit_post_order(tris);
                return;
            }
        }
    }

    /// [`refit`](Self::refit) straight from an indexed mesh: triangle `p` is
    /// `positions[indices[p][0..3]]`. Saves building the `[[Vec3; 3]]` array each frame (a full
    /// extra pass over the triangles) when the tree was built over `indices`' triangles in order.
    ///
    /// # Panics
    /// As [`refit`](Self::refit), and if an index is `>= positions.len()`.
    pub fn refit_indexed(&mut self, positions: &[Vec3], indices: &[[u32; 3]]) {
        if !self.children_after_parents() {
            let tris: Vec<[Vec3; 3]> = indices
                .iter()
                .map(|t| t.map(|i| positions[i as usize]))
                .collect();
            self.refit_post_order(&tris);
            return;
        }
        let nodes = &mut self.nodes[..];
        let prims = &self.prim_indices[..];
        for i in (0..nodes.len()).rev() {
            let n = nodes[i];
            if n.is_leaf() {
                let f = n.left_or_first as usize;
                for k in 1..=PREFETCH_AHEAD {
                    prefetch(prims, indices, f.wrapping_sub(k * PREFETCH_STRIDE));
                }
                let mut lo = Vec3::INFINITY;
                let mut hi = Vec3::NEG_INFINITY;
                for &p in &prims[f..f + n.count as usize] {
                    for v in indices[p as usize] {
                        let q = positions[v as usize];
                        lo = lo.min(q);
                        hi = hi.max(q);
                    }
                }
                nodes[i].min = lo.to_array();
                nodes[i].max = hi.to_array();
            } else {
                union_children(nodes, i);
            }
        }
    }

    /// [`refit`](Self::refit) with the leaves (the part that reads triangles) in parallel on
    /// the rayon pool, then the inner nodes in one reverse pass. Falls back to `refit` for
    /// small trees or trees not in builder order.
    ///
    /// # Panics
    /// As [`refit`](Self::refit).
    pub fn refit_par(&mut self, tris: &[[Vec3; 3]]) {
        if self.nodes.len() < PARALLEL_MIN_NODES || !self.children_after_parents() {
            self.refit(tris);
            return;
        }
        let prims = &self.prim_indices[..];
        self.nodes.par_chunks_mut(4096).for_each(|chunk| {
            for n in chunk.iter_mut().filter(|n| n.is_leaf()) {
                let f = n.left_or_first as usize;
                for k in 1..=PREFETCH_AHEAD {
                    prefetch(prims, tris, f + n.count as usize + k * PREFETCH_STRIDE);
                }
                let (lo, hi) = leaf_box(n, prims, tris);
                n.min = lo.to_array();
                n.max = hi.to_array();
            }
        });
        let nodes = &mut self.nodes[..];
        for i in (0..nodes.len()).rev() {
            if !nodes[i].is_leaf() {
                union_children(nodes, i);
            }
        }
    }

    /// Refit by an explicit post-order walk from the root (any node order). Nodes not reached
    /// from the root keep their boxes. Stops after visiting `nodes.len()` nodes, so a cyclic
    /// tree ends too (with some boxes not refitted; validate such a tree).
    fn refit_post_order(&mut self, tris: &[[Vec3; 3]]) {
        if self.nodes.is_empty() {
            return;
        }
        let nodes = &mut self.nodes[..];
        let prims = &self.prim_indices[..];
        // (node, children done?)
        let mut stack = vec![(0usize, false)];
        let mut budget = nodes.len();
        while let Some((i, done)) = stack.pop() {
            let n = nodes[i];
            if n.is_leaf() {
                let (lo, hi) = leaf_box(&n, prims, tris);
                nodes[i].min = lo.to_array();
                nodes[i].max = hi.to_array();
            } else if done {
                union_children(nodes, i);
            } else {
                if budget == 0 {
                    log::warn!("refit: more visits than nodes (cyclic tree?); stopped");
                    return;
                }
                budget -= 1;
                let c = n.left_or_first as usize;
                stack.push((i, true));
                stack.push((c + 1, false));
                stack.push((c, false));
            }
        }
    }
}

/// How [`BvhUpdater::update`] brings the tree up to date each frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum UpdatePolicy {
    /// Always refit (topology from the first frame forever).
    Refit,
    /// Always rebuild from scratch.
    Rebuild,
    /// Refit, then rebuild if the refitted tree's SAH cost exceeds `(1 + threshold)` × the
    /// cost the tree had right after its last rebuild (Wald, Boulos & Shirley 2007). The cost
    /// at the last rebuild stands in for the cost a fresh build would have now — a cheap
    /// estimate (no trial build) that is exact while the pose's overall shape is steady and
    /// errs towards rebuilding when the pose grows more compact than at the last rebuild.
    Auto { threshold: f32 },
}

impl UpdatePolicy {
    /// The automatic policy with the default 20 % threshold.
    pub const AUTO: Self = Self::Auto { threshold: 0.2 };

    /// Parse `refit`, `rebuild`, `auto` or `auto:THRESHOLD` (e.g. `auto:0.3`).
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "refit" => Some(Self::Refit),
            "rebuild" => Some(Self::Rebuild),
            "auto" => Some(Self::AUTO),
            _ => {
                let t: f32 = s.strip_prefix("auto:")?.parse().ok()?;
                (t.is_finite() && t >= 0.0).then_some(Self::Auto { threshold: t })
            }
        }
    }
}

/// What one [`BvhUpdater::update`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpdateKind {
    /// The boxes were refitted; topology kept.
    Refit,
    /// The tree was built from scratch (policy `Rebuild`, or `Auto` past its threshold, or the
    /// triangle count changed). `Auto` refits first, so this frame paid for a refit too.
    Rebuilt,
}

/// Counters of a [`BvhUpdater`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    pub refits: usize,
    pub rebuilds: usize,
    /// SAH cost right after the last rebuild.
    pub rebuild_cost: f32,
    /// SAH cost after the last update.
    pub cost: f32,
}

/// Holds a tree across frames and applies an [`UpdatePolicy`]; the builder is passed in, so
/// this does not depend on any builder's configuration.
#[derive(Clone, Debug)]
pub struct BvhUpdater {
    bvh: Bvh,
    policy: UpdatePolicy,
    stats: UpdateStats,
    parallel: bool,
}

impl BvhUpdater {
    /// Build the first tree with `build`.
    pub fn new(
        policy: UpdatePolicy,
        tris: &[[Vec3; 3]],
        build: impl Fn(&[[Vec3; 3]]) -> Bvh,
    ) -> Self {
        let bvh = build(tris);
        let cost = bvh.sah_cost_default();
        Self {
            bvh,
            policy,
            stats: UpdateStats {
                refits: 0,
                rebuilds: 0,
                rebuild_cost: cost,
                cost,
            },
            parallel: false,
        }
    }

    /// Refit with [`Bvh::refit_par`] (rayon) instead of the single-threaded [`Bvh::refit`].
    #[must_use]
    pub fn with_parallel_refit(mut self, on: bool) -> Self {
        self.parallel = on;
        self
    }

    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }

    /// Swaps the updater's tree with `other`. A caller that keeps the current tree elsewhere
    /// between updates (the renderer's `Prepared`) swaps it in before [`BvhUpdater::update`] and
    /// out after, so no frame copies the tree.
    pub fn exchange(&mut self, other: &mut Bvh) {
        std::mem::swap(&mut self.bvh, other);
    }

    pub fn into_bvh(self) -> Bvh {
        self.bvh
    }

    pub fn policy(&self) -> UpdatePolicy {
        self.policy
    }

    pub fn stats(&self) -> UpdateStats {
        self.stats
    }

    /// Bring the tree up to date for `tris` (same triangles, same order, new positions).
    pub fn update(
        &mut self,
        tris: &[[Vec3; 3]],
        build: impl Fn(&[[Vec3; 3]]) -> Bvh,
    ) -> UpdateKind {
        if self.bvh.prim_indices.len() != tris.len() {
            log::debug!(
                "update: triangle count changed {} -> {}; rebuilding",
                self.bvh.prim_indices.len(),
                tris.len()
            );
            return self.rebuild(tris, build);
        }
        match self.policy {
            UpdatePolicy::Rebuild => self.rebuild(tris, build),
            UpdatePolicy::Refit => {
                self.refit(tris);
                self.stats.cost = self.bvh.sah_cost_default();
                UpdateKind::Refit
            }
            UpdatePolicy::Auto { threshold } => {
                self.refit(tris);
                let cost = self.bvh.sah_cost_default();
                if cost <= (1.0 + threshold.max(0.0)) * self.stats.rebuild_cost {
                    self.stats.cost = cost;
                    UpdateKind::Refit
                } else {
                    self.rebuild(tris, build)
                }
            }
        }
    }

    fn refit(&mut self, tris: &[[Vec3; 3]]) {
        if self.parallel {
            self.bvh.refit_par(tris);
        } else {
            self.bvh.refit(tris);
        }
        self.stats.refits += 1;
    }

    fn rebuild(&mut self, tris: &[[Vec3; 3]], build: impl Fn(&[[Vec3; 3]]) -> Bvh) -> UpdateKind {
        self.bvh = build(tris);
        let cost = self.bvh.sah_cost_default();
        self.stats.rebuilds += 1;
        self.stats.rebuild_cost = cost;
        self.stats.cost = cost;
        UpdateKind::Rebuilt
    }
}

/// The box of every triangle (what [`Bvh::validate`] takes).
pub fn triangle_boxes(tris: &[[Vec3; 3]]) -> Vec<Aabb> {
    tris.iter().map(|t| Aabb::from_points(t)).collect()
}
