//! Binned SAH after Wald, *On fast Construction of SAH-based Bounding Volume Hierarchies*
//! (IEEE RT 2007): centroids are projected into `bins` equal-width bins along an axis of the
//! node's centroid bounds; the SAH is evaluated only at the `bins - 1` bin boundaries, from one
//! pass over the primitives plus two sweeps over the bins. [`Strategy::Binned1d`] bins along the
//! axis of largest centroid extent only; [`Strategy::Binned3d`] bins all three axes in the same
//! pass and takes the cheapest (Günther, Popov, Seidel & Slusallek 2007 compare the two).
//!
//! Every pass reads memory sequentially: a node's references are binned, then partitioned out
//! of place into a second buffer (branch-free) with the children's centroid bounds taken in a
//! short pass over the result; the children's boxes come from the winning bins. A reference is just the box
//! (32 bytes, [`BoxRef`]) when every centroid is its box centre — always so for triangles —
//! and box + centroid (48 bytes, [`CentroidRef`]) otherwise; both give the same tree for the
//! same centroids. The two bin sweeps evaluate the three axes at once, one SIMD lane per axis.
//! A node of `n < bins` primitives uses `max(n, 2)` bins (a node of `n` primitives has at most
//! `n - 1` distinct object splits; fewer bins keep the per-node bin sweep from dominating the
//! small nodes near the leaves).

use std::cell::RefCell;
use std::cmp::Ordering;

use glam::{UVec4, Vec3A, Vec4};

use super::{Box3A, Ctx, Decision, NodeTask, Strategy, decide, sweep};
use crate::BvhNode;

/// A primitive reference as the binned builder moves it: a box and a centroid. Its index
/// travels in a parallel `ids` array permuted in lockstep.
pub(crate) trait PrimRef: Copy + Send + Sync + std::fmt::Debug {
    fn new(b: Box3A, c: Vec3A) -> Self;
    fn bounds(&self) -> Box3A;
    fn centroid(&self) -> Vec3A;
}

/// The box only (32 bytes); the centroid is the box centre `(min + max) · 0.5`, computed with
/// the same arithmetic as the stored centroids it replaces, so it is bit-identical to them.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BoxRef(Box3A);

impl PrimRef for BoxRef {
    #[inline(always)]
    fn new(b: Box3A, _c: Vec3A) -> Self {
        Self(b)
    }
    #[inline(always)]
    fn bounds(&self) -> Box3A {
        self.0
    }
    #[inline(always)]
    fn centroid(&self) -> Vec3A {
        (self.0.min + self.0.max) * 0.5
    }
}

/// A box and a caller-given centroid (48 bytes).
#[derive(Clone, Copy, Debug)]
pub(crate) struct CentroidRef {
    b: Box3A,
    c: Vec3A,
}

impl PrimRef for CentroidRef {
    #[inline(always)]
    fn new(b: Box3A, c: Vec3A) -> Self {
        Self { b, c }
    }
    #[inline(always)]
    fn bounds(&self) -> Box3A {
        self.b
    }
    #[inline(always)]
    fn centroid(&self) -> Vec3A {
        self.c
    }
}

/// True when `c` is bit for bit the centre [`BoxRef::centroid`] computes for `b`.
#[inline]
pub(crate) fn is_box_centre(b: &Box3A, c: Vec3A) -> bool {
    let m = (b.min + b.max) * 0.5;
    m.to_array().map(f32::to_bits) == c.to_array().map(f32::to_bits)
}

const MAX_BINS: usize = super::MAX_BINS as usize;

/// Per-thread scratch space, reused across nodes so no node allocates: the bins of all three
/// axes as separate arrays of boxes, their counts (lanes 0..3, one per axis; 32 bytes a bin,
/// like a box, so the binning loop addresses both with one scaled index), and `A(R)·|R|` of the
/// right side of each boundary (one lane per axis). Every bin is empty between nodes: the
/// node that used a bin empties it after its last read, so no node fills its bins first.
#[derive(Debug)]
struct Scratch {
    bounds: [[Box3A; MAX_BINS]; 3],
    counts: [[u32; 8]; MAX_BINS],
    right: [Vec4; MAX_BINS],
}

impl Default for Scratch {
    fn default() -> Self {
        Self {
            bounds: [[Box3A::EMPTY; MAX_BINS]; 3],
            counts: [[0; 8]; MAX_BINS],
            right: [Vec4::ZERO; MAX_BINS],
        }
    }
}

thread_local! {
    static SCRATCH: RefCell<Box<Scratch>> = RefCell::new(Box::default());
}

/// One node's range of the references, in one of two buffers: the partition moves a node's
/// references from the buffer they are in to the same range of the other one (out of place,
/// so it needs no data-dependent branch), and the children continue there.
#[derive(Debug)]
pub(crate) struct BinnedTask<'a, R> {
    /// The node's references and their primitive indices, where they are now.
    refs: &'a mut [R],
    ids: &'a mut [u32],
    /// The same range of the other buffer.
    alt_refs: &'a mut [R],
    alt_ids: &'a mut [u32],
    /// True when `ids` lies in the output index array (else `alt_ids` does, and a finished
    /// leaf copies its indices there).
    primary: bool,
    first: u32,
    bounds: Box3A,
    centroid_bounds: Box3A,
}

impl<'a, R: PrimRef> BinnedTask<'a, R> {
    /// The root over all references; `ids` is the output index array, `alt_*` the second
    /// buffer (same lengths; contents irrelevant).
    pub fn root(
        refs: &'a mut [R],
        ids: &'a mut [u32],
        alt_refs: &'a mut [R],
        alt_ids: &'a mut [u32],
    ) -> Self {
        let (b, cb) = bounds_of(refs);
        Self {
            refs,
            ids,
            alt_refs,
            alt_ids,
            primary: true,
            first: 0,
            bounds: b,
            centroid_bounds: cb,
        }
    }

    /// Ends the node as a leaf: its indices go to the output array.
    fn leaf(self) -> Decision<Self> {
        if !self.primary {
            self.alt_ids.copy_from_slice(self.ids);
        }
        Decision::Leaf
    }
}

/// The centroid bounds of `refs`.
fn centroid_bounds_of<R: PrimRef>(refs: &[R]) -> Box3A {
    refs.iter()
        .fold(Box3A::EMPTY, |cb, r| cb.grow(r.centroid()))
}

fn bounds_of<R: PrimRef>(refs: &[R]) -> (Box3A, Box3A) {
    refs.iter()
        .fold((Box3A::EMPTY, Box3A::EMPTY), |(b, cb), r| {
            (b.union(r.bounds()), cb.grow(r.centroid()))
        })
}

/// Bin indices of a centroid on all three axes: `min(last, floor((c - cmin) · scale))`, a
/// negative or NaN product (impossible with sanitized input) in bin 0. The clamps run in
/// float, once in SIMD for the three axes (`max` returns its second argument for a NaN lane:
/// SSE `maxps` semantics, as glam documents), so the truncation only ever sees values in
/// `[0, last]` and one `cvttps2dq` converts all lanes.
#[inline(always)]
fn bins_of(c: Vec3A, cmin: Vec3A, scale: Vec3A, last: Vec3A) -> [usize; 3] {
    let x = ((c - cmin) * scale).max(Vec3A::ZERO).min(last);
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of the x86_64 baseline, so the instruction always exists.
    let k: [u32; 4] = bytemuck::cast(unsafe { std::arch::x86_64::_mm_cvttps_epi32(x.into()) });
    #[cfg(not(target_arch = "x86_64"))]
    let k = [x.x as u32, x.y as u32, x.z as u32, 0];
    // `k < nb <= MAX_BINS`: the masks only drop bounds checks.
    [
        k[0] as usize & (MAX_BINS - 1),
        k[1] as usize & (MAX_BINS - 1),
        k[2] as usize & (MAX_BINS - 1),
    ]
}

/// Half areas of three non-empty boxes, one per lane (`x, y, z` = boxes 0, 1, 2; lane `w` is
/// don't-care), with the arithmetic of [`Box3A::half_area`] lane by lane (the clamp of the
/// extent at zero is a no-op for a non-empty box: `max - min >= 0`, never `-0.0`).
#[inline(always)]
pub(crate) fn half_areas(b: &[Box3A; 3]) -> Vec4 {
    let [e0, e1, e2] = b.map(|b| b.max - b.min);
    #[cfg(target_arch = "x86_64")]
    let (ex, ey, ez) = {
        use std::arch::x86_64::{
            __m128, _mm_movelh_ps, _mm_shuffle_ps, _mm_unpackhi_ps, _mm_unpacklo_ps,
        };
        let (e0, e1, e2) = (__m128::from(e0), __m128::from(e1), __m128::from(e2));
        // SAFETY: SSE is part of the x86_64 baseline.
        unsafe {
            // Transpose: t0 = (e0x e1x e0y e1y), t1 = (e0z e1z e0w e1w).
            let t0 = _mm_unpacklo_ps(e0, e1);
            let t1 = _mm_unpackhi_ps(e0, e1);
            (
                Vec4::from(_mm_movelh_ps(t0, e2)),
                Vec4::from(_mm_shuffle_ps::<0b11_01_11_10>(t0, e2)),
                Vec4::from(_mm_shuffle_ps::<0b11_10_01_00>(t1, e2)),
            )
        }
    };
    #[cfg(not(target_arch = "x86_64"))]
    let (ex, ey, ez) = (
        Vec4::new(e0.x, e1.x, e2.x, 0.0),
        Vec4::new(e0.y, e1.y, e2.y, 0.0),
        Vec4::new(e0.z, e1.z, e2.z, 0.0),
    );
    ex * ey + ey * ez + ez * ex
}

struct Best {
    cost: f32,
    children: f32,
    axis: usize,
    boundary: u32,
    /// The children's boxes: the unions of the bins left and right of `boundary` on `axis`
    /// (exactly the unions of their primitives' boxes, as the partition uses the same bins).
    left: Box3A,
    right: Box3A,
}

impl<R: PrimRef> NodeTask for BinnedTask<'_, R> {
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
        let items = self.refs.iter().map(|r| (r.bounds(), r.centroid()));
        sweep::build_local(ctx, items, self.ids, self.first, node, depth, out);
        if !self.primary {
            self.alt_ids.copy_from_slice(self.ids);
        }
        Ok(())
    }

    fn split(self, ctx: &Ctx<'_>, depth: u32) -> Decision<Self> {
        let n = self.refs.len();
        let area = self.bounds.half_area();
        if n <= ctx.config.min_leaf_size as usize || n <= 1 {
            return self.leaf();
        }
        // A node that is a leaf whatever its best split costs needs no binning.
        if n <= ctx.config.max_leaf_size as usize {
            let prim_areas: f32 = self.refs.iter().map(|r| r.bounds().half_area()).sum();
            if ctx.leaf_wins_anyway(depth, n, area, prim_areas) {
                return self.leaf();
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
            return self.leaf();
        };
        let Self {
            mut refs,
            mut ids,
            mut alt_refs,
            mut alt_ids,
            mut primary,
            first,
            centroid_bounds,
            ..
        } = self;
        let mut split = None;
        if let (true, Some(b)) = (sah, &best) {
            // Left = bin index below the boundary, i.e. `!(x >= k)` for the unclamped bin
            // coordinate `x = (c - cmin) · scale`: for `0 <= x` the truncation `floor(x) < k`
            // of an integer `k` is `x < k`, and a negative or NaN `x` (bin 0) is left, exactly
            // as [`bins_of`] bins it (`k <= last`, so the upper clamp never matters).
            let bit = 1u32 << b.axis;
            let kv = Vec3A::splat(b.boundary as f32);
            let mid = partition_into(refs, ids, alt_refs, alt_ids, |c| {
                ((c - cmin) * scale).cmpge(kv).bitmask() & bit == 0
            });
            std::mem::swap(&mut refs, &mut alt_refs);
            std::mem::swap(&mut ids, &mut alt_ids);
            primary = !primary;
            if mid > 0 && mid < n {
                let lcb = centroid_bounds_of(&refs[..mid]);
                let rcb = centroid_bounds_of(&refs[mid..]);
                split = Some((mid, b.left, lcb, b.right, rcb));
            }
        }
        let (mid, lb, lcb, rb, rcb) = match split {
            Some(s) => s,
            None => {
                let mid = n / 2;
                median_split(refs, ids, centroid_bounds.largest_axis(), mid);
                let (lb, lcb) = bounds_of(&refs[..mid]);
                let (rb, rcb) = bounds_of(&refs[mid..]);
                (mid, lb, lcb, rb, rcb)
            }
        };
        let (lr, rr) = refs.split_at_mut(mid);
        let (li, ri) = ids.split_at_mut(mid);
        let (alr, arr) = alt_refs.split_at_mut(mid);
        let (ali, ari) = alt_ids.split_at_mut(mid);
        Decision::Split(
            BinnedTask {
                refs: lr,
                ids: li,
                alt_refs: alr,
                alt_ids: ali,
                primary,
                first,
                bounds: lb,
                centroid_bounds: lcb,
            },
            BinnedTask {
                refs: rr,
                ids: ri,
                alt_refs: arr,
                alt_ids: ari,
                primary,
                first: first + mid as u32,
                bounds: rb,
                centroid_bounds: rcb,
            },
        )
    }
}

/// Reorders so that `refs[..mid]` hold the `mid` smallest by (centroid on `axis`, index).
fn median_split<R: PrimRef>(refs: &mut [R], ids: &mut [u32], axis: usize, mid: usize) {
    let mut order: Vec<(f32, u32, usize)> = refs
        .iter()
        .zip(ids.iter())
        .enumerate()
        .map(|(k, (r, &id))| (r.centroid()[axis], id, k))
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
/// smallest `A(L)·|L| + A(R)·|R|`; the first one on ties, axes in x, y, z order) with its
/// children's boxes. Leaves every bin empty again.
#[expect(
    clippy::too_many_arguments,
    reason = "one hot helper, all arguments are plain data"
)]
fn find_best_split<R: PrimRef>(
    ctx: &Ctx<'_>,
    s: &mut Scratch,
    refs: &[R],
    nb: u32,
    axes: [bool; 3],
    cmin: Vec3A,
    scale: Vec3A,
    area: f32,
) -> Option<Best> {
    let last = Vec3A::splat((nb - 1) as f32);
    let nb = nb as usize;
    let Scratch {
        bounds,
        counts,
        right,
    } = s;

    // Project every centroid into its bin: on the one enabled axis, or on all three (cheaper
    // than branching per axis). The bins of a disabled axis stay empty.
    if let [true, false, false] | [false, true, false] | [false, false, true] = axes {
        let a = axes.iter().position(|&x| x).unwrap_or(0);
        let b = &mut bounds[a];
        for r in refs {
            let k = bins_of(r.centroid(), cmin, scale, last)[a];
            b[k] = b[k].union(r.bounds());
            counts[k][a] += 1;
        }
    } else {
        let [b0, b1, b2] = bounds;
        for r in refs {
            let bx = r.bounds();
            let [k0, k1, k2] = bins_of(r.centroid(), cmin, scale, last);
            b0[k0] = b0[k0].union(bx);
            counts[k0][0] += 1;
            b1[k1] = b1[k1].union(bx);
            counts[k1][1] += 1;
            b2[k2] = b2[k2].union(bx);
            counts[k2][2] += 1;
        }
    }

    // Bin counts as floats, one lane per axis: `cvtdq2ps` where every count fits an `i32`.
    let small = refs.len() <= i32::MAX as usize;
    let to_f32 = |v: UVec4| -> Vec4 {
        #[cfg(target_arch = "x86_64")]
        if small {
            use std::arch::x86_64::{__m128i, _mm_cvtepi32_ps};
            // SAFETY: SSE2 is part of the x86_64 baseline; every lane is below 2^31.
            return Vec4::from(unsafe { _mm_cvtepi32_ps(bytemuck::cast::<UVec4, __m128i>(v)) });
        }
        v.as_vec4()
    };

    // Sweep right to left, all three axes at once: right[k] = A(R)·|R| for boundary k (bins
    // k.. on the right), one lane per axis.
    let (mut rb, mut rn) = ([Box3A::EMPTY; 3], UVec4::ZERO);
    for k in (1..nb).rev() {
        for (a, acc) in rb.iter_mut().enumerate() {
            *acc = acc.union(bounds[a][k]);
        }
        rn += UVec4::from_slice(&counts[k][..4]);
        right[k] = half_areas(&rb) * to_f32(rn);
    }
    // Sweep left to right over boundaries 1..nb. Bins 0 and nb - 1 hold the extreme
    // centroids, so both sides of every boundary are non-empty (the partition falls back to a
    // median split should rounding ever leave one empty).
    let (mut lb, mut ln) = ([Box3A::EMPTY; 3], UVec4::ZERO);
    let (mut min_children, mut min_k, mut boundary) = (Vec4::INFINITY, Vec4::ZERO, Vec4::ONE);
    for k in 0..nb - 1 {
        for (a, acc) in lb.iter_mut().enumerate() {
            *acc = acc.union(bounds[a][k]);
        }
        ln += UVec4::from_slice(&counts[k][..4]);
        let children = half_areas(&lb) * to_f32(ln) + right[k + 1];
        let better = children.cmplt(min_children);
        min_children = Vec4::select(better, children, min_children);
        min_k = Vec4::select(better, boundary, min_k);
        boundary += Vec4::ONE;
    }

    let (min_children, min_k) = (min_children.to_array(), min_k.to_array());
    let mut best: Option<Best> = None;
    for a in (0..3).filter(|&a| axes[a]) {
        let (children, k) = (min_children[a], min_k[a] as u32);
        if k > 0 && best.as_ref().is_none_or(|b| children < b.children) {
            best = Some(Best {
                cost: ctx.split_cost(area, children),
                children,
                axis: a,
                boundary: k,
                left: Box3A::EMPTY,
                right: Box3A::EMPTY,
            });
        }
    }
    // The winner's child boxes from its bins; then empty every bin used.
    if let Some(b) = best.as_mut() {
        let (l, r) = bounds[b.axis][..nb].split_at(b.boundary as usize);
        b.left = l.iter().fold(Box3A::EMPTY, |u, &x| u.union(x));
        b.right = r.iter().fold(Box3A::EMPTY, |u, &x| u.union(x));
    }
    for b in bounds.iter_mut() {
        b[..nb].fill(Box3A::EMPTY);
    }
    counts[..nb].fill([0; 8]);
    best
}

/// Out-of-place partition of `src` (and `src_ids` in lockstep) into `dst`: the elements with
/// `is_left` of their centroid go to the front of `dst` in their order, the others to the back
/// in reverse order. Returns the left count. No data-dependent branch (the destination is a
/// select), so a random left/right pattern costs no mispredictions — the in-place Hoare
/// partition it replaces spent more time mispredicting than computing. Deterministic: depends
/// only on the input order.
fn partition_into<R: PrimRef>(
    src: &[R],
    src_ids: &[u32],
    dst: &mut [R],
    dst_ids: &mut [u32],
    is_left: impl Fn(Vec3A) -> bool,
) -> usize {
    let n = src.len();
    assert!(src_ids.len() == n && dst.len() == n && dst_ids.len() == n);
    let (mut l, mut r) = (0usize, n);
    for (x, &id) in src.iter().zip(src_ids) {
        let left = is_left(x.centroid());
        let d = if left { l } else { r - 1 };
        // SAFETY: `l + (n - r)` elements are placed before this one, fewer than `n`, so
        // `l < r <= n` and `d < n`, the length of both destination slices (asserted above).
        unsafe {
            *dst.get_unchecked_mut(d) = *x;
            *dst_ids.get_unchecked_mut(d) = id;
        }
        l += usize::from(left);
        r -= usize::from(!left);
    }
    l
}
