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

use super::{Box3A, Ctx, Decision, NodeTask, Strategy, decide};

/// A primitive reference: its box and centroid (48 bytes). Its index travels in a parallel
/// `ids` array permuted in lockstep.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PrimRef {
    b: Box3A,
    c: Vec3A,
}

#[derive(Clone, Copy, Debug)]
struct Bin {
    bounds: Box3A,
    count: u32,
}

impl Bin {
    const EMPTY: Self = Self {
        bounds: Box3A::EMPTY,
        count: 0,
    };
}

/// Per-thread scratch space, reused across nodes so no node allocates.
#[derive(Debug, Default)]
struct Scratch {
    bins: Vec<Bin>,
    /// `A(R)·|R|` of the right side of boundary `k`, for one axis.
    right: Vec<f32>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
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
/// (a NaN product, impossible with sanitized input, lands in bin 0).
#[inline(always)]
fn bins_of(c: Vec3A, cmin: Vec3A, scale: Vec3A, last: u32) -> [u32; 3] {
    let k = ((c - cmin) * scale).to_array();
    [
        (k[0] as u32).min(last),
        (k[1] as u32).min(last),
        (k[2] as u32).min(last),
    ]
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

    fn split(self, ctx: &Ctx<'_>, depth: u32) -> Decision<Self> {
        let n = self.refs.len();
        let area = self.bounds.half_area();
        if n <= ctx.config.min_leaf_size as usize || n <= 1 {
            return Decision::Leaf;
        }
        let nb = ctx.config.bins.min(n as u32).max(2);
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

/// Bins the node's centroids on the enabled axes and returns the cheapest boundary.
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
    let last = nb - 1;
    let nb = nb as usize;
    s.bins.clear();
    s.bins.resize(3 * nb, Bin::EMPTY);
    s.right.resize(nb, 0.0);

    // Project every centroid into its bin: on the one enabled axis, or on all three (cheaper
    // than branching per axis).
    let bins = &mut s.bins;
    if let [true, false, false] | [false, true, false] | [false, false, true] = axes {
        let a = axes.iter().position(|&x| x).unwrap_or(0);
        for r in refs {
            let bin = &mut bins[a * nb + bins_of(r.c, cmin, scale, last)[a] as usize];
            bin.bounds = bin.bounds.union(r.b);
            bin.count += 1;
        }
    } else {
        for r in refs {
            let k = bins_of(r.c, cmin, scale, last);
            for a in 0..3 {
                let bin = &mut bins[a * nb + k[a] as usize];
                bin.bounds = bin.bounds.union(r.b);
                bin.count += 1;
            }
        }
    }

    let total = refs.len() as u32;
    let mut best: Option<Best> = None;
    for a in 0..3 {
        if !axes[a] {
            continue;
        }
        let bins = &s.bins[a * nb..(a + 1) * nb];
        // Sweep right to left: A(R)·|R| for boundary k (bins k.. on the right).
        let (mut rb, mut rn) = (Box3A::EMPTY, 0u32);
        for k in (1..nb).rev() {
            rb = rb.union(bins[k].bounds);
            rn += bins[k].count;
            s.right[k] = rb.half_area() * rn as f32;
        }
        // Sweep left to right; evaluate every boundary with both sides non-empty.
        let (mut lb, mut ln) = (Box3A::EMPTY, 0u32);
        for k in 1..nb {
            lb = lb.union(bins[k - 1].bounds);
            ln += bins[k - 1].count;
            if ln == 0 || ln == total {
                continue;
            }
            let children = lb.half_area() * ln as f32 + s.right[k];
            let cost = ctx.split_cost(area, children);
            if best.as_ref().is_none_or(|b| cost < b.cost) {
                best = Some(Best {
                    cost,
                    children,
                    axis: a,
                    boundary: k as u32,
                });
            }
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
