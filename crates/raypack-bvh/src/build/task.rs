//! The recursion every builder shares: the SAH cost model ([`Ctx`]), one node under
//! construction ([`NodeTask`]), the leaf/split decision ([`decide`]) and [`grow`], which writes
//! the depth-first node layout, forking large subtrees onto rayon.

use bytemuck::Zeroable;

use super::prims::Box3A;
use super::{BuildConfig, MAX_BINS, PARALLEL_MIN_PRIMS, Strategy};
use crate::BvhNode;
use crate::validate::MAX_DEPTH;

/// What every recursive step can read.
#[derive(Debug)]
pub(crate) struct Ctx<'a> {
    pub config: &'a BuildConfig,
    pub parallel: bool,
}

impl Ctx<'_> {
    /// Scaled (multiplied by `A(N)`) cost of a leaf holding `n` primitives in a node of half
    /// area `area`.
    #[inline]
    pub fn leaf_cost(&self, area: f32, n: usize) -> f32 {
        self.config.intersection_cost * area * n as f32
    }

    /// Scaled cost of a split whose children have the given `A·|·|` sums.
    #[inline]
    pub fn split_cost(&self, area: f32, children_area_count: f32) -> f32 {
        self.config.traversal_cost * area + self.config.intersection_cost * children_area_count
    }

    /// Bins per axis for a node of `n` primitives (see [`BuildConfig::prims_per_bin`]): at
    /// least 2, at most `n` (a node of `n` primitives has at most `n - 1` distinct object
    /// splits per axis).
    #[inline]
    pub fn bins_for(&self, n: usize) -> u32 {
        let c = self.config;
        let mut nb = c.bins;
        if c.strategy == Strategy::Binned3dSweep && c.prims_per_bin > 0 {
            let adaptive = (n / c.prims_per_bin as usize).min(MAX_BINS as usize) as u32;
            nb = nb.max(adaptive);
        }
        nb.min(u32::try_from(n).unwrap_or(u32::MAX)).max(2)
    }

    /// True when a node of `n <= max_leaf_size` primitives with half area `area` and summed
    /// primitive half areas `prim_areas` stays a leaf whatever its best split: every split
    /// costs at least `C_trav·A(N) + C_isect·Σ A(p)` (a child's box contains each of its
    /// primitives' boxes, so `A(L)·|L| ≥ Σ_{p∈L} A(p)`), so when the leaf is no dearer than
    /// that bound the SAH search can be skipped without changing the tree.
    #[inline]
    pub fn leaf_wins_anyway(&self, depth: u32, n: usize, area: f32, prim_areas: f32) -> bool {
        n <= self.config.max_leaf_size as usize
            && !self.depth_forces_median(depth, n)
            && self.leaf_cost(area, n) <= self.split_cost(area, prim_areas)
    }

    /// True when the depth budget forces median splits for a node of `n` primitives at
    /// `depth` (root = 1): an SAH split could leave `n - 1` primitives one level deeper, whose
    /// median-split subtree needs `ceil(log2(n))` more levels.
    #[inline]
    pub fn depth_forces_median(&self, depth: u32, n: usize) -> bool {
        depth + 1 + ceil_log2(n) > MAX_DEPTH
    }
}

#[inline]
fn ceil_log2(n: usize) -> u32 {
    if n <= 1 {
        0
    } else {
        usize::BITS - (n - 1).leading_zeros()
    }
}

/// What a node decides: stay a leaf, or split into two child tasks.
pub(crate) enum Decision<T> {
    Leaf,
    Split(T, T),
}

/// One node under construction: a contiguous range of the primitive order.
pub(crate) trait NodeTask: Sized + Send {
    /// The node's box (union of its primitives' boxes).
    fn bounds(&self) -> Box3A;
    /// First position of the node's range in the final primitive order.
    fn first(&self) -> u32;
    /// Number of primitives in the range.
    fn len(&self) -> usize;
    /// Decide leaf or split; on split, partition the range and return both halves
    /// (left = lower positions).
    fn split(self, ctx: &Ctx<'_>, depth: u32) -> Decision<Self>;
    /// Either builds the task's whole subtree by another builder into `out` (root at slot
    /// `node`, the same layout [`grow`] writes) and returns `Ok`, or gives the task back.
    fn hand_over(
        self,
        _ctx: &Ctx<'_>,
        _node: usize,
        _depth: u32,
        _out: &mut Vec<BvhNode>,
    ) -> Result<(), Self> {
        Err(self)
    }
}

/// Shared leaf/split decision. `best` = scaled cost and `A(L)|L| + A(R)|R|` of the best split
/// found, if any. Returns `None` for a leaf, `Some(true)` to take the SAH split, `Some(false)`
/// for a median split.
pub(crate) fn decide(
    ctx: &Ctx<'_>,
    depth: u32,
    n: usize,
    area: f32,
    best: Option<(f32, f32)>,
) -> Option<bool> {
    let cfg = ctx.config;
    if n <= cfg.min_leaf_size as usize || n <= 1 {
        return None;
    }
    let may_leaf = n <= cfg.max_leaf_size as usize;
    if ctx.depth_forces_median(depth, n) {
        return if may_leaf { None } else { Some(false) };
    }
    match best {
        None => {
            if may_leaf {
                None
            } else {
                Some(false)
            }
        }
        Some((cost, children)) => {
            if may_leaf && ctx.leaf_cost(area, n) <= cost {
                None
            } else if !may_leaf
                && children.partial_cmp(&(area * n as f32)) != Some(std::cmp::Ordering::Less)
            {
                // Forced split that separates nothing: cut at the median instead.
                Some(false)
            } else {
                Some(true)
            }
        }
    }
}

/// Builds the subtree of `task` into `out`, whose slot `node` is the task's node.
pub(super) fn grow<T: NodeTask>(
    ctx: &Ctx<'_>,
    task: T,
    node: usize,
    depth: u32,
    out: &mut Vec<BvhNode>,
) {
    let Err(task) = task.hand_over(ctx, node, depth, out) else {
        return;
    };
    out[node].set_aabb(task.bounds().to_aabb());
    let first = task.first();
    let count = task.len() as u32;
    match task.split(ctx, depth) {
        Decision::Leaf => {
            out[node].left_or_first = first;
            out[node].count = count;
        }
        Decision::Split(l, r) => {
            let c = out.len();
            out[node].left_or_first = c as u32;
            out[node].count = 0;
            out.push(BvhNode::zeroed());
            out.push(BvhNode::zeroed());
            if ctx.parallel && l.len() + r.len() >= PARALLEL_MIN_PRIMS {
                // Fork: build each subtree into its own vector, then append left, then right —
                // the same order the sequential path writes.
                let (lv, rv) =
                    rayon::join(|| subtree(ctx, l, depth + 1), || subtree(ctx, r, depth + 1));
                append(out, c, &lv);
                append(out, c + 1, &rv);
            } else {
                grow(ctx, l, c, depth + 1, out);
                grow(ctx, r, c + 1, depth + 1, out);
            }
        }
    }
}

/// A subtree built into its own vector (element 0 = its root, children indices local).
fn subtree<T: NodeTask>(ctx: &Ctx<'_>, task: T, depth: u32) -> Vec<BvhNode> {
    let mut v = Vec::with_capacity(2 * task.len());
    v.push(BvhNode::zeroed());
    grow(ctx, task, 0, depth, &mut v);
    v
}

/// Appends a locally indexed subtree: its root goes to `slot`, the rest to the end of `out`.
fn append(out: &mut Vec<BvhNode>, slot: usize, sub: &[BvhNode]) {
    let base = out.len() as u32;
    // Local index k >= 1 lands at base + k - 1.
    let remap = |mut n: BvhNode| {
        if !n.is_leaf() {
            n.left_or_first = base + n.left_or_first - 1;
        }
        n
    };
    out[slot] = remap(sub[0]);
    out.extend(sub[1..].iter().map(|&n| remap(n)));
}
