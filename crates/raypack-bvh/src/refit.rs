//! Refit for animated triangles: recompute every box bottom-up and keep the topology, serially
//! or on the rayon pool. [`BvhUpdater`] is the policy that picks between refit and rebuild.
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
use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

use crate::{Aabb, Bvh, BvhNode};

mod update;
pub use update::{BvhUpdater, UpdateKind, UpdatePolicy, UpdateStats, sah_cost_par};

/// Nodes below which [`Bvh::refit_par`] just calls [`Bvh::refit`].
const PARALLEL_MIN_NODES: usize = 1 << 15;
/// Subtrees [`Bvh::refit_par`] aims for per rayon thread (several, so that uneven subtrees
/// still balance across the threads).
pub const SUBTREES_PER_THREAD: usize = 4;
/// Ranges of fewer nodes than this are not split further by [`Bvh::refit_par`].
const MIN_RANGE_NODES: usize = 2048;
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

/// `half_area(n) · max(count, 1)`: one node's term of the SAH cost sum (as [`sah_cost_par`]
/// and [`Bvh::sah_cost_default`] weigh a node).
#[inline(always)]
fn node_area_term(n: &BvhNode) -> f64 {
    f64::from(n.aabb().half_area()) * f64::from(n.count.max(1))
}

/// [`node_area_term`] summed over `nodes` in order.
fn area_sum(nodes: &[BvhNode]) -> f64 {
    nodes.iter().map(node_area_term).sum()
}

/// The largest index among the descendants of inner node `x` in the builders' depth-first
/// layout (child pair, left subtree, right subtree): the last node of the right child's
/// subtree, or of the left child's when the right child is a leaf. `None` when a child index
/// is out of range or not after its parent (another layout).
fn last_descendant(nodes: &[BvhNode], mut x: usize) -> Option<usize> {
    loop {
        let c = nodes[x].left_or_first as usize;
        if c <= x || c + 1 >= nodes.len() {
            return None;
        }
        if !nodes[c + 1].is_leaf() {
            x = c + 1;
        } else if !nodes[c].is_leaf() {
            x = c;
        } else {
            return Some(c + 1);
        }
    }
}

/// Node ranges `[lo, hi)`, sorted and disjoint, each holding (in the depth-first layout) the
/// descendants of one cut node: the cut is grown from the root by splitting the node with the
/// largest range until there are `target` ranges or none is worth splitting. `None` for a tree
/// not in that layout (the caller refits serially).
fn subtree_ranges(nodes: &[BvhNode], target: usize) -> Option<Vec<(usize, usize)>> {
    let range_of = |x: usize| -> Option<(usize, usize)> {
        let lo = nodes[x].left_or_first as usize;
        Some((lo, last_descendant(nodes, x)? + 1))
    };
    let root = nodes.first()?;
    if root.is_leaf() {
        return None;
    }
    // (cut node, its descendants' range)
    let mut cut = vec![(0usize, range_of(0)?)];
    while cut.len() < target {
        let (k, &(_, (lo, hi))) = cut
            .iter()
            .enumerate()
            .max_by_key(|(_, (_, (lo, hi)))| hi - lo)?;
        if hi - lo < 2 * MIN_RANGE_NODES {
            break;
        }
        // The cut node's children are the first two of its range.
        cut.swap_remove(k);
        for c in [lo, lo + 1] {
            if !nodes[c].is_leaf() {
                cut.push((c, range_of(c)?));
            }
        }
    }
    let mut ranges: Vec<(usize, usize)> = cut.into_iter().map(|(_, r)| r).collect();
    ranges.sort_unstable();
    let disjoint = ranges.windows(2).all(|w| w[0].1 <= w[1].0);
    (disjoint && ranges.iter().all(|&(lo, hi)| lo < hi && hi <= nodes.len())).then_some(ranges)
}

/// Refits `part` = `nodes[lo..lo + part.len()]` by a reverse pass, as [`Bvh::refit`] does:
/// every inner node's children must lie after it inside the range (else `None`, boxes partly
/// written). Returns the range's [`node_area_term`] sum (0 unless `want_sum`).
fn refit_range(
    part: &mut [BvhNode],
    lo: usize,
    prims: &[u32],
    tris: &[[Vec3; 3]],
    want_sum: bool,
) -> Option<f64> {
    let hi = lo + part.len();
    let mut sum = 0.0f64;
    for j in (0..part.len()).rev() {
        let n = part[j];
        if n.is_leaf() {
            // Prefetch as `refit` does (leaves come in roughly decreasing slot order).
            let f = n.left_or_first as usize;
            for k in 1..=PREFETCH_AHEAD {
                prefetch(prims, tris, f.wrapping_sub(k * PREFETCH_STRIDE));
            }
            let (a, b) = leaf_box(&n, prims, tris);
            part[j].min = a.to_array();
            part[j].max = b.to_array();
        } else {
            let c = n.left_or_first as usize;
            if c <= lo + j || c + 1 >= hi {
                return None;
            }
            let (l, r) = (&part[c - lo], &part[c + 1 - lo]);
            let min = Vec3::from_array(l.min).min(Vec3::from_array(r.min));
            let max = Vec3::from_array(l.max).max(Vec3::from_array(r.max));
            part[j].min = min.to_array();
            part[j].max = max.to_array();
        }
        if want_sum {
            sum += node_area_term(&part[j]);
        }
    }
    Some(sum)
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
        // One reverse pass over the whole array (children, at higher indices, are final before
        // their parent); `None` when a child sits before its parent: not the builders' order.
        if refit_range(&mut self.nodes, 0, &self.prim_indices, tris, false).is_none() {
            log::debug!("refit: a node's children come before it; post-order walk");
            self.refit_post_order(tris);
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

    /// [`refit`](Self::refit) on the rayon pool, bit-identical to it. The tree is cut into
    /// subtrees (about [`SUBTREES_PER_THREAD`] per pool thread, the largest split first); with
    /// the builders' depth-first layout (a node's child pair, then the left child's subtree,
    /// then the right child's) the descendants of each cut node fill one contiguous range of
    /// `nodes`, so every range is refitted by its own reverse pass in parallel (leaves read
    /// their triangles there too), then the few nodes above the cut in one short reverse pass.
    /// Every range is checked as it is refitted (each inner node's children lie after it,
    /// inside the range); a tree in any other layout falls back to [`refit`](Self::refit).
    ///
    /// # Panics
    /// As [`refit`](Self::refit).
    pub fn refit_par(&mut self, tris: &[[Vec3; 3]]) {
        let _ = self.refit_par_impl(tris, false);
    }

    /// [`refit_par`](Self::refit_par) that also returns `Σ half_area(node) · max(count, 1)`
    /// over all nodes after the refit (the numerator of the SAH cost with
    /// `C_trav = C_isect = 1`; divide by the root's half area), summed in the same pass over the
    /// nodes. The sum is in f64 in a fixed order (per range, then over the ranges in order), so
    /// it is the same for every thread count of the same tree shape.
    ///
    /// # Panics
    /// As [`refit`](Self::refit).
    pub fn refit_par_area_sum(&mut self, tris: &[[Vec3; 3]]) -> f64 {
        match self.refit_par_impl(tris, true) {
            Some(s) => s,
            None => area_sum(&self.nodes),
        }
    }

    /// The parallel refit; the area sum when `want_sum` and the parallel path ran.
    fn refit_par_impl(&mut self, tris: &[[Vec3; 3]], want_sum: bool) -> Option<f64> {
        if self.nodes.len() < PARALLEL_MIN_NODES {
            self.refit(tris);
            return None;
        }
        let target = SUBTREES_PER_THREAD * rayon::current_num_threads().max(1);
        let Some(ranges) = subtree_ranges(&self.nodes, target) else {
            self.refit(tris);
            return None;
        };
        let prims = &self.prim_indices[..];
        // Split `nodes` into the ranges (disjoint, sorted) and the gaps between them.
        let mut parts: Vec<(usize, &mut [BvhNode])> = Vec::with_capacity(ranges.len());
        let mut rest = &mut self.nodes[..];
        let mut at = 0usize;
        for &(lo, hi) in &ranges {
            let (_gap, tail) = std::mem::take(&mut rest).split_at_mut(lo - at);
            let (part, tail) = tail.split_at_mut(hi - lo);
            parts.push((lo, part));
            rest = tail;
            at = hi;
        }
        let ok = AtomicBool::new(true);
        let sums: Vec<f64> = parts
            .into_par_iter()
            .map(
                |(lo, part)| match refit_range(part, lo, prims, tris, want_sum) {
                    Some(s) => s,
                    None => {
                        ok.store(false, Ordering::Relaxed);
                        0.0
                    }
                },
            )
            .collect();
        if !ok.into_inner() {
            log::debug!("refit_par: a subtree range is not closed; serial refit");
            self.refit(tris);
            return None;
        }
        // The nodes outside every range (those above the cut), in reverse index order.
        let nodes = &mut self.nodes[..];
        let mut sum = 0.0f64;
        let mut next = ranges.len();
        let mut i = nodes.len();
        while i > 0 {
            if next > 0 && i == ranges[next - 1].1 {
                next -= 1;
                i = ranges[next].0;
                continue;
            }
            i -= 1;
            let n = nodes[i];
            if n.is_leaf() {
                let (lo, hi) = leaf_box(&n, prims, tris);
                nodes[i].min = lo.to_array();
                nodes[i].max = hi.to_array();
            } else if (n.left_or_first as usize) > i {
                union_children(nodes, i);
            } else {
                log::debug!("refit_par: node {i} has children before it; serial refit");
                self.refit(tris);
                return None;
            }
            if want_sum {
                sum += node_area_term(&nodes[i]);
            }
        }
        Some(sum + sums.iter().sum::<f64>())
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

/// The box of every triangle (what [`Bvh::validate`] takes).
pub fn triangle_boxes(tris: &[[Vec3; 3]]) -> Vec<Aabb> {
    tris.iter().map(|t| Aabb::from_points(t)).collect()
}

#[cfg(test)]
mod tests {
    use bytemuck::Zeroable;

    use super::*;

    /// SplitMix64 points in `[-1, 1)³`.
    fn points(n: usize, seed: u64) -> Vec<Vec3> {
        let mut s = seed;
        let mut f = move || {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        (0..n).map(|_| Vec3::new(f(), f(), f())).collect()
    }

    /// Small random triangles around random centres.
    fn soup(n: usize, seed: u64) -> Vec<[Vec3; 3]> {
        let c = points(n, seed);
        let d = points(3 * n, seed ^ 0xABCD);
        (0..n)
            .map(|i| [0, 1, 2].map(|k| c[i] * 50.0 + d[3 * i + k]))
            .collect()
    }

    /// A tree over `n` primitives in the builders' depth-first layout (child pair, then the left
    /// subtree, then the right), with uneven splits (3/8 : 5/8) and leaves of 1 to 4
    /// primitives, so that the subtrees the parallel refit cuts differ in size. Boxes zero.
    fn dfs_tree(n: usize) -> Bvh {
        fn grow(nodes: &mut Vec<BvhNode>, node: usize, first: u32, count: u32) {
            if count <= 1 + (first % 4) {
                nodes[node].left_or_first = first;
                nodes[node].count = count;
                return;
            }
            let c = nodes.len();
            nodes[node].left_or_first = c as u32;
            nodes.push(BvhNode::zeroed());
            nodes.push(BvhNode::zeroed());
            let l = (count * 3 / 8).max(1);
            grow(nodes, c, first, l);
            grow(nodes, c + 1, first + l, count - l);
        }
        let mut nodes = vec![BvhNode::zeroed()];
        grow(&mut nodes, 0, 0, n as u32);
        // A fixed shuffle of the primitive order, so leaves gather from all over `tris`.
        let prim_indices = (0..n as u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 7) % n as u32)
            .collect::<Vec<_>>();
        let mut seen = vec![false; n];
        let mut order: Vec<u32> = prim_indices
            .into_iter()
            .filter(|&p| !std::mem::replace(&mut seen[p as usize], true))
            .collect();
        order.extend((0..n as u32).filter(|&p| !seen[p as usize]));
        Bvh {
            nodes,
            prim_indices: order,
        }
    }

    /// The same tree with its nodes in breadth-first order (children still after parents and
    /// pairs adjacent, but subtrees not contiguous).
    fn bfs_layout(bvh: &Bvh) -> Bvh {
        let mut order = vec![0usize];
        let mut k = 0;
        while k < order.len() {
            let n = bvh.nodes[order[k]];
            if !n.is_leaf() {
                order.push(n.left_or_first as usize);
                order.push(n.left_or_first as usize + 1);
            }
            k += 1;
        }
        let mut map = vec![0u32; bvh.nodes.len()];
        for (new, &old) in order.iter().enumerate() {
            map[old] = new as u32;
        }
        let nodes = order
            .iter()
            .map(|&old| {
                let mut n = bvh.nodes[old];
                if !n.is_leaf() {
                    n.left_or_first = map[n.left_or_first as usize];
                }
                n
            })
            .collect();
        Bvh {
            nodes,
            prim_indices: bvh.prim_indices.clone(),
        }
    }

    fn on_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a rayon pool")
            .install(f)
    }

    #[test]
    fn parallel_refit_of_a_million_triangles_is_bit_identical() {
        let n = 1 << 20;
        let tris = soup(n, 7);
        let mut serial = dfs_tree(n);
        assert!(serial.children_after_parents());
        let topology = serial.clone();
        serial.refit(&tris);
        let want_sum = area_sum(&serial.nodes);
        assert!(serial.nodes.len() > 500_000, "{} nodes", serial.nodes.len());
        for threads in [1, 2, 3, 16] {
            let mut par = topology.clone();
            let sum = on_threads(threads, || par.refit_par_area_sum(&tris));
            assert!(
                par == serial,
                "{threads} threads: boxes differ from the serial refit"
            );
            let rel = (sum - want_sum).abs() / want_sum;
            assert!(
                rel < 1e-12,
                "{threads} threads: area sum {sum} vs {want_sum}"
            );
            // The cut really splits the tree (the parallel path ran, not the fallback).
            let target = SUBTREES_PER_THREAD * threads;
            let ranges = subtree_ranges(&topology.nodes, target).expect("depth-first layout");
            let covered: usize = ranges.iter().map(|(lo, hi)| hi - lo).sum();
            assert!(
                ranges.len() >= target.min(64) && covered + 4 * target > topology.nodes.len(),
                "{threads} threads: {} ranges covering {covered} of {} nodes",
                ranges.len(),
                topology.nodes.len()
            );
        }
        // Sums are the same for every thread count (fixed summation order per cut shape).
        let mut again = topology.clone();
        let s16 = on_threads(16, || again.refit_par_area_sum(&tris));
        let mut again2 = topology.clone();
        assert_eq!(s16, on_threads(16, || again2.refit_par_area_sum(&tris)));
    }

    #[test]
    fn parallel_refit_of_other_layouts_equals_serial() {
        let n = 100_000;
        let tris = soup(n, 3);
        let bfs = bfs_layout(&dfs_tree(n));
        assert!(bfs.children_after_parents());
        let mut serial = bfs.clone();
        serial.refit(&tris);
        let mut par = bfs.clone();
        on_threads(4, || par.refit_par(&tris));
        assert!(
            par == serial,
            "breadth-first layout: parallel refit differs"
        );
        // A tree whose children come before their parents (root's pair moved to the end).
        let mut odd = dfs_tree(n);
        let last = odd.nodes.len();
        let c = odd.nodes[0].left_or_first as usize;
        let (l, r) = (odd.nodes[c], odd.nodes[c + 1]);
        odd.nodes.push(l);
        odd.nodes.push(r);
        odd.nodes[0].left_or_first = last as u32;
        let mut serial = odd.clone();
        serial.refit(&tris);
        let mut par = odd.clone();
        on_threads(4, || par.refit_par(&tris));
        assert!(par == serial, "moved pair: parallel refit differs");
    }
}
