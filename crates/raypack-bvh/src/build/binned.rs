//! Binned SAH after Wald, *On fast Construction of SAH-based Bounding Volume Hierarchies*
//! (IEEE RT 2007): centroids are projected into `bins` equal-width bins along an axis of the
//! node's centroid bounds; the SAH is evaluated only at the `bins - 1` bin boundaries, from one
//! pass over the primitives plus two sweeps over the bins. [`Strategy::Binned1d`] bins along the
//! axis of largest centroid extent only; [`Strategy::Binned3d`] bins all three axes in the same
//! pass and takes the cheapest (Günther, Popov, Seidel & Slusallek 2007 compare the two).
//!
//! As in Wald's builder the primitive references (box + centroid) are partitioned in place, so
//! every pass reads memory sequentially; the children's bounds and centroid bounds are
//! accumulated during the partition, so each level costs two passes (bin, partition).
//! A node of `n < bins` primitives uses `max(n, 2)` bins (a node of `n` primitives has at most
//! `n - 1` distinct object splits; fewer bins keep the per-node bin sweep from dominating the
//! small nodes near the leaves).

use std::cell::RefCell;
use std::cmp::Ordering;

use glam::Vec3A;

use super::{Box3A, Ctx, Decision, NodeTask, Strategy, decide, sweep};
use crate::BvhNode;

/// A primitive reference: its box and centroid (48 bytes). Its index travels in a parallel
/// `ids` array permuted in lockstep.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PrimRef {
    b: Box3A,
    c: Vec3A,
}

const MAX_BINS: usize = super::MAX_BINS as usize;

/// Per-thread scratch space, reused across nodes so no node allocates: the bins of all three
/// axes as separate arrays of boxes and counts (structure of arrays; only the first `nb` of
/// each are reset and read per node), and `A(R)·|R|` of the right side of each boundary.
#[derive(Debug)]
struct Scratch {
    bounds: [[Box3A; MAX_BINS]; 3],
    counts: [[u32; MAX_BINS]; 3],
    right: [f32; MAX_BINS],
}

impl Default for Scratch {
    fn default() -> Self {
        Self {
            bounds: [[Box3A::EMPTY; MAX_BINS]; 3],
            counts: [[0; MAX_BINS]; 3],
            right: [0.0; MAX_BINS],
        }
    }
}

thread_local! {
    static SCRATCH: RefCell<Box<Scratch>> = RefCell::new(Box::default());
}

/// The references of all primitives, in input order.
pub(crate) fn prim_refs(ctx: &Ctx<'_>) -> (Vec<PrimRef>, Vec<u32>) {
    let p = ctx.prims;
    let refs = p
        .boxes
        .iter()
        .zip(&p.centroids)
        .map(|(&b, &c)| PrimRef { b, c })
        .collect();
    (refs, (0..p.len() as u32).collect())
}

/// One node's range of the references.
#[derive(Debug)]
pub(crate) struct BinnedTask<'a> {
    refs: &'a mut [PrimRef],
    ids: &'a mut [u32],
    first: u32,
    bounds: Box3A,
    centroid_bounds: Box3A,
}

impl<'a> BinnedTask<'a> {
    pub fn root(refs: &'a mut [PrimRef], ids: &'a mut [u32]) -> Self {
        let (b, cb) = bounds_of(refs);
        Self {
            refs,
            ids,
            first: 0,
            bounds: b,
            centroid_bounds: cb,
        }
    }
}

fn bounds_of(refs: &[PrimRef]) -> (Box3A, Box3A) {
    refs.iter()
        .fold((Box3A::EMPTY, Box3A::EMPTY), |(b, cb), r| {
            (b.union(r.b), cb.grow(r.c))
        })
}

/// Bin indices of a centroid on all three axes: `min(last, floor((c - cmin) · scale))`
/// (a NaN product, impossible with sanitized input, lands in bin 0). Clamping in float to
/// `[0, last]` before truncating gives exactly the saturating `as u32` then `min(last)` of
/// [`bin_of`], with the clamps done once in SIMD for the three axes.
#[inline(always)]
fn bins_of(c: Vec3A, cmin: Vec3A, scale: Vec3A, last: Vec3A) -> [u32; 3] {
    // `max` returns its argument for a NaN lane (SSE `maxps` semantics, as glam documents).
    let x = ((c - cmin) * scale).max(Vec3A::ZERO).min(last);
    let k = x.to_array();
    [k[0] as u32, k[1] as u32, k[2] as u32]
}

/// [`bins_of`] on one axis (the same arithmetic, so partition and binning agree).
#[inline(always)]
fn bin_of(c: f32, cmin: f32, scale: f32, last: u32) -> u32 {
    (((c - cmin) * scale) as u32).min(last)
}

struct Best {
    cost: f32,
    children: f32,
    axis: usize,
    boundary: u32,
}

impl NodeTask for BinnedTask<'_> {
    fn bounds(&self) -> Box3A {
        self.bounds
    }

    fn first(&self) -> u32 {
        self.first
    }

    fn len(&self) -> usize {
        self.refs.len()
    }

    fn hand_over(
        self,
        ctx: &Ctx<'_>,
        node: usize,
        depth: u32,
        out: &mut Vec<BvhNode>,
    ) -> Result<(), Self> {
        let n = self.refs.len();
        if ctx.config.strategy != Strategy::Binned3dSweep
            || n > ctx.config.sweep_below as usize
            || n <= ctx.config.min_leaf_size as usize
        {
            return Err(self);
        }
        let items = self.refs.iter().map(|r| (r.b, r.c));
        sweep::build_local(ctx, items, self.ids, self.first, node, depth, out);
        Ok(())
    }

    fn split(self, ctx: &Ctx<'_>, depth: u32) -> Decision<Self> {
        let n = self.refs.len();
        let area = self.bounds.half_area();
        if n <= ctx.config.min_leaf_size as usize || n <= 1 {
            return Decision::Leaf;
        }
        // A node that is a leaf whatever its best split costs needs no binning.
        if n <= ctx.config.max_leaf_size as usize {
            let prim_areas: f32 = self.refs.iter().map(|r| r.b.half_area()).sum();
            if ctx.leaf_wins_anyway(depth, n, area, prim_areas) {
                return Decision::Leaf;
            }
        }
        let nb = ctx.bins_for(n);
        let cmin = self.centroid_bounds.min;
        let cext = (self.centroid_bounds.max - cmin).max(Vec3A::ZERO);
        let scale = Vec3A::splat(nb as f32) / cext;
        let mut axes = [false; 3];
        match ctx.config.strategy {
            Strategy::Binned1d => axes[self.centroid_bounds.largest_axis()] = true,
            _ => axes = [true; 3],
        }
        // An axis with all centroids equal offers no split.
        for (a, on) in axes.iter_mut().enumerate() {
            *on &= cext[a] > 0.0;
        }

        let best = if axes.iter().any(|&a| a) && !ctx.depth_forces_median(depth, n) {
            SCRATCH.with(|s| {
                let mut s = s.borrow_mut();
                find_best_split(ctx, &mut s, self.refs, nb, axes, cmin, scale, area)
            })
        } else {
            None
        };

        let take = decide(
            ctx,
            depth,
            n,
            area,
            best.as_ref().map(|b| (b.cost, b.children)),
        );
        let Some(sah) = take else {
            return Decision::Leaf;
        };
        let Self {
            refs,
            ids,
            first,
            centroid_bounds,
            ..
        } = self;
        let mut split = None;
        if let (true, Some(b)) = (sah, &best) {
            let (a, k, last) = (b.axis, b.boundary, nb - 1);
            let (cm, sc) = (cmin[a], scale[a]);
            split = Some(partition(refs, ids, |r| bin_of(r.c[a], cm, sc, last) < k));
        }
        let (mid, lb, lcb, rb, rcb) = match split {
            Some(s) if s.0 > 0 && s.0 < n => s,
            _ => {
                let mid = n / 2;
                median_split(refs, ids, centroid_bounds.largest_axis(), mid);
                let (lb, lcb) = bounds_of(&refs[..mid]);
                let (rb, rcb) = bounds_of(&refs[mid..]);
                (mid, lb, lcb, rb, rcb)
            }
        };
        let (lr, rr) = refs.split_at_mut(mid);
        let (li, ri) = ids.split_at_mut(mid);
        Decision::Split(
            BinnedTask {
                refs: lr,
                ids: li,
                first,
                bounds: lb,
                centroid_bounds: lcb,
            },
            BinnedTask {
                refs: rr,
                ids: ri,
                first: first + mid as u32,
                bounds: rb,
                centroid_bounds: rcb,
            },
        )
    }
}

/// Reorders so that `refs[..mid]` hold the `mid` smallest by (centroid on `axis`, index).
fn median_split(refs: &mut [PrimRef], ids: &mut [u32], axis: usize, mid: usize) {
    let mut order: Vec<(f32, u32, usize)> = refs
        .iter()
        .zip(ids.iter())
        .enumerate()
        .map(|(k, (r, &id))| (r.c[axis], id, k))
        .collect();
    order.select_nth_unstable_by(mid, |x, y| cmp_key((x.0, x.1), (y.0, y.1)));
    let old_refs = refs.to_vec();
    for (dst, &(_, id, k)) in order.iter().enumerate() {
        refs[dst] = old_refs[k];
        ids[dst] = id;
    }
}

pub(crate) fn cmp_key(a: (f32, u32), b: (f32, u32)) -> Ordering {
    a.0.total_cmp(&b.0).then(a.1.cmp(&b.1))
}

/// Bins the node's centroids on the enabled axes and returns the cheapest boundary (the
/// smallest `A(L)·|L| + A(R)·|R|`; the first one on ties, axes in x, y, z order).
#[expect(
    clippy::too_many_arguments,
    reason = "one hot helper, all arguments are plain data"
)]
fn find_best_split(
    ctx: &Ctx<'_>,
    s: &mut Scratch,
    refs: &[PrimRef],
    nb: u32,
    axes: [bool; 3],
    cmin: Vec3A,
    scale: Vec3A,
    area: f32,
) -> Option<Best> {
    let last_v = Vec3A::splat((nb - 1) as f32);
    let nb = nb as usize;
    for a in 0..3 {
        s.bounds[a][..nb].fill(Box3A::EMPTY);
        s.counts[a][..nb].fill(0);
    }

    // Project every centroid into its bin: on the one enabled axis, or on all three (cheaper
    // than branching per axis). `k < nb <= MAX_BINS`, so the masks only drop bounds checks.
    if let [true, false, false] | [false, true, false] | [false, false, true] = axes {
        let a = axes.iter().position(|&x| x).unwrap_or(0);
        let (bounds, counts) = (&mut s.bounds[a], &mut s.counts[a]);
        for r in refs {
            let k = bins_of(r.c, cmin, scale, last_v)[a] as usize & (MAX_BINS - 1);
            bounds[k] = bounds[k].union(r.b);
            counts[k] += 1;
        }
    } else {
        let [b0, b1, b2] = &mut s.bounds;
        let [n0, n1, n2] = &mut s.counts;
        for r in refs {
            let [k0, k1, k2] =
                bins_of(r.c, cmin, scale, last_v).map(|k| k as usize & (MAX_BINS - 1));
            b0[k0] = b0[k0].union(r.b);
            n0[k0] += 1;
            b1[k1] = b1[k1].union(r.b);
            n1[k1] += 1;
            b2[k2] = b2[k2].union(r.b);
            n2[k2] += 1;
        }
    }

    let mut best: Option<Best> = None;
    for (a, _) in axes.iter().enumerate().filter(|&(_, &on)| on) {
        let (bounds, counts) = (&s.bounds[a][..nb], &s.counts[a][..nb]);
        let right = &mut s.right[..nb];
        // Sweep right to left: A(R)·|R| for boundary k (bins k.. on the right).
        let (mut rb, mut rn) = (Box3A::EMPTY, 0u32);
        for ((r, b), &c) in right.iter_mut().zip(bounds).zip(counts).skip(1).rev() {
            rb = rb.union(*b);
            rn += c;
            *r = rb.half_area() * rn as f32;
        }
        // Sweep left to right over boundaries 1..nb. Bins 0 and nb - 1 hold the extreme
        // centroids, so both sides of every boundary are non-empty (the partition falls back
        // to a median split should rounding ever leave one empty).
        let (mut lb, mut ln) = (Box3A::EMPTY, 0u32);
        let (mut min_children, mut min_k) = (f32::INFINITY, 0);
        for (k, ((b, &c), &r)) in bounds.iter().zip(counts).zip(&right[1..]).enumerate() {
            lb = lb.union(*b);
            ln += c;
            let children = lb.half_area() * ln as f32 + r;
            if children < min_children {
                min_children = children;
                min_k = k + 1;
            }
        }
        if min_k > 0 && best.as_ref().is_none_or(|b| min_children < b.children) {
            best = Some(Best {
                cost: ctx.split_cost(area, min_children),
                children: min_children,
                axis: a,
                boundary: min_k as u32,
            });
        }
    }
    best
}

/// Hoare-style in-place partition of `refs` (and `ids` in lockstep); left = `is_left`.
/// Returns the left count and the bounds and centroid bounds of both sides, each element being
/// classified exactly once. Deterministic: depends only on the input order.
fn partition(
    refs: &mut [PrimRef],
    ids: &mut [u32],
    is_left: impl Fn(&PrimRef) -> bool,
) -> (usize, Box3A, Box3A, Box3A, Box3A) {
    let (mut lb, mut lcb, mut rb, mut rcb) =
        (Box3A::EMPTY, Box3A::EMPTY, Box3A::EMPTY, Box3A::EMPTY);
    let (mut i, mut j) = (0usize, refs.len());
    loop {
        while i < j && is_left(&refs[i]) {
            lb = lb.union(refs[i].b);
            lcb = lcb.grow(refs[i].c);
            i += 1;
        }
        while i < j && !is_left(&refs[j - 1]) {
            rb = rb.union(refs[j - 1].b);
            rcb = rcb.grow(refs[j - 1].c);
            j -= 1;
        }
        if i >= j {
            return (i, lb, lcb, rb, rcb);
        }
        // refs[i] belongs right, refs[j - 1] left: swap and count both.
        refs.swap(i, j - 1);
        ids.swap(i, j - 1);
        lb = lb.union(refs[i].b);
        lcb = lcb.grow(refs[i].c);
        rb = rb.union(refs[j - 1].b);
        rcb = rcb.grow(refs[j - 1].c);
        i += 1;
        j -= 1;
    }
}
