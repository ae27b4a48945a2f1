//! Exact SAH by full sweep (MacDonald & Booth, *Heuristics for ray tracing using space
//! subdivision*, The Visual Computer 1990; the "full sweep" builder of tinybvh and of
//! Wald 2007's comparison): for each axis, every object split between consecutive primitives of
//! the centroid order is evaluated, from a right-to-left sweep of suffix areas and a
//! left-to-right sweep of prefix areas.
//!
//! The primitives are sorted once per axis (by centroid coordinate, ties by index: a total
//! order). After a split the two other axis orders are stably partitioned by their rank on the
//! split axis (branch-free), so every node's three ranges stay sorted with no re-sort and no
//! allocation: O(n log n) overall. The three axes are swept in one loop, one SIMD lane each
//! (the counts left and right of position `i` are the same on every axis), and the suffix
//! areas of the right-to-left sweep are kept per position for the left-to-right one.

use glam::{Vec3A, Vec4};

use super::{Box3A, Ctx, Decision, NodeTask, Prims, decide, half_areas};

/// The three per-axis sorted orders plus the rank of each primitive in them.
#[derive(Debug, Default)]
pub(crate) struct SortedAxes {
    orders: [Vec<u32>; 3],
    ranks: [Vec<u32>; 3],
    scratch: Vec<u32>,
    areas: Vec<Vec4>,
}

/// A key that sorts like `(centroid[axis].total_cmp, index)`.
#[inline]
fn sort_key(c: f32, p: u32) -> u64 {
    let bits = c.to_bits();
    // Flip so that unsigned order equals float total order.
    let ordered = if bits >> 31 == 1 {
        !bits
    } else {
        bits | 0x8000_0000
    };
    (u64::from(ordered) << 32) | u64::from(p)
}

/// Sorts [`sort_key`]s whose low 32 bits are distinct (the primitive or position index):
/// an LSD radix sort on the high 32 bits, 8 bits a pass, stable, so keys built in index order
/// come out exactly as a full sort of the `u64`s would order them. A pass whose digit is the
/// same for every key (typically the top byte: centroids of one scene share sign and exponent
/// range) is skipped. Below 1024 keys the comparison sort is cheaper (measured) and is used.
fn sort_keys(keys: &mut Vec<u64>, tmp: &mut Vec<u64>) {
    let n = keys.len();
    if n < 1024 {
        keys.sort_unstable();
        return;
    }
    debug_assert!(
        keys.windows(2).all(|w| (w[0] as u32) < (w[1] as u32)),
        "radix keys must be in index order"
    );
    let mut hist = [[0u32; 256]; 4];
    for &k in keys.iter() {
        let h = (k >> 32) as u32;
        for (p, counts) in hist.iter_mut().enumerate() {
            counts[((h >> (8 * p)) & 255) as usize] += 1;
        }
    }
    tmp.clear();
    tmp.resize(n, 0);
    for (p, counts) in hist.iter_mut().enumerate() {
        if counts.iter().any(|&c| c as usize == n) {
            continue;
        }
        let mut sum = 0u32;
        for c in counts.iter_mut() {
            let here = *c;
            *c = sum;
            sum += here;
        }
        let shift = 32 + 8 * p;
        for &k in keys.iter() {
            let d = ((k >> shift) & 255) as usize;
            tmp[counts[d] as usize] = k;
            counts[d] += 1;
        }
        std::mem::swap(keys, tmp);
    }
}

impl SortedAxes {
    pub fn new(prims: &Prims, parallel: bool) -> Self {
        let n = prims.len();
        let sort_axis = |a: usize| -> (Vec<u32>, Vec<u32>) {
            let mut keys: Vec<u64> = (0..n as u32)
                .map(|p| sort_key(prims.centroids[p as usize][a], p))
                .collect();
            sort_keys(&mut keys, &mut Vec::new());
            let order: Vec<u32> = keys.iter().map(|&k| k as u32).collect();
            let mut rank = vec![0u32; n];
            for (r, &p) in order.iter().enumerate() {
                rank[p as usize] = r as u32;
            }
            (order, rank)
        };
        let [(o0, r0), (o1, r1), (o2, r2)] = if parallel && n >= super::PARALLEL_MIN_PRIMS {
            let (x, (y, z)) = rayon::join(
                || sort_axis(0),
                || rayon::join(|| sort_axis(1), || sort_axis(2)),
            );
            [x, y, z]
        } else {
            [sort_axis(0), sort_axis(1), sort_axis(2)]
        };
        Self {
            orders: [o0, o1, o2],
            ranks: [r0, r1, r2],
            scratch: vec![0; n],
            areas: vec![Vec4::ZERO; n],
        }
    }

    /// The final primitive order (every leaf's range holds exactly its primitives).
    pub fn into_order(self) -> Vec<u32> {
        let [o, _, _] = self.orders;
        o
    }

    /// The task of the node whose primitives (`boxes`, `centroids`) these orders sort, at
    /// position `first` of the final order.
    fn task<'a>(
        &'a mut self,
        boxes: &'a [Box3A],
        centroids: &'a [Vec3A],
        first: u32,
    ) -> SweepTask<'a> {
        let [o0, o1, o2] = &mut self.orders;
        let [r0, r1, r2] = &self.ranks;
        let input = SweepInput {
            ranks: [r0, r1, r2],
            boxes,
            centroids,
        };
        SweepTask::new(
            [o0, o1, o2],
            input,
            &mut self.scratch,
            &mut self.areas,
            first,
        )
    }
}

/// What every node's task of one build reads and never writes: the rank of each primitive in
/// each axis order, and the primitives' boxes and centroids.
#[derive(Clone, Copy, Debug)]
struct SweepInput<'a> {
    ranks: [&'a [u32]; 3],
    boxes: &'a [Box3A],
    centroids: &'a [Vec3A],
}

/// One node's ranges of the three sorted orders (and matching scratch space). The orders hold
/// indices into `boxes` / `centroids` (the whole input for [`Strategy::SweepSah`], one node's
/// primitives when a hybrid build hands a node over, see [`build_local`]).
///
/// [`Strategy::SweepSah`]: super::Strategy::SweepSah
#[derive(Debug)]
pub(crate) struct SweepTask<'a> {
    orders: [&'a mut [u32]; 3],
    input: SweepInput<'a>,
    scratch: &'a mut [u32],
    areas: &'a mut [Vec4],
    first: u32,
    bounds: Box3A,
}

impl<'a> SweepTask<'a> {
    pub fn root(prims: &'a Prims, s: &'a mut SortedAxes) -> Self {
        s.task(&prims.boxes, &prims.centroids, 0)
    }

    fn new(
        orders: [&'a mut [u32]; 3],
        input: SweepInput<'a>,
        scratch: &'a mut [u32],
        areas: &'a mut [Vec4],
        first: u32,
    ) -> Self {
        let bounds = orders[0]
            .iter()
            .fold(Box3A::EMPTY, |b, &p| b.union(input.boxes[p as usize]));
        Self {
            orders,
            input,
            scratch,
            areas,
            first,
            bounds,
        }
    }
}

impl NodeTask for SweepTask<'_> {
    fn bounds(&self) -> Box3A {
        self.bounds
    }

    fn first(&self) -> u32 {
        self.first
    }

    fn len(&self) -> usize {
        self.orders[0].len()
    }

    fn split(self, ctx: &Ctx<'_>, depth: u32) -> Decision<Self> {
        let n = self.len();
        let area = self.bounds.half_area();
        if n <= ctx.config.min_leaf_size as usize || n <= 1 {
            return Decision::Leaf;
        }
        let Self {
            mut orders,
            input,
            scratch,
            areas,
            first,
            ..
        } = self;
        let SweepInput {
            ranks,
            boxes,
            centroids,
        } = input;

        // A node that is a leaf whatever its best split costs needs no sweep.
        if n <= ctx.config.max_leaf_size as usize {
            let prim_areas: f32 = orders[0]
                .iter()
                .map(|&p| boxes[p as usize].half_area())
                .sum();
            if ctx.leaf_wins_anyway(depth, n, area, prim_areas) {
                return Decision::Leaf;
            }
        }

        // Sweep every axis; keep the cheapest split (axis, i): left = order[..i], i.e. the
        // smallest `A(L)·|L| + A(R)·|R|` (the first on ties, axes in x, y, z order). The three
        // axes run in one loop, one SIMD lane each (their counts are the same at every i).
        let mut best: Option<(f32, f32, usize, usize)> = None;
        if !ctx.depth_forces_median(depth, n) {
            let [o0, o1, o2] = [&orders[0][..n], &orders[1][..n], &orders[2][..n]];
            let gather = |acc: &mut [Box3A; 3], (p0, p1, p2): (u32, u32, u32)| {
                acc[0] = acc[0].union(boxes[p0 as usize]);
                acc[1] = acc[1].union(boxes[p1 as usize]);
                acc[2] = acc[2].union(boxes[p2 as usize]);
            };
            let triples = |from: usize, to: usize| {
                o0[from..to]
                    .iter()
                    .zip(&o1[from..to])
                    .zip(&o2[from..to])
                    .map(|((&a, &b), &c)| (a, b, c))
            };
            // Right to left: areas[i] = A(order[i..]) per axis lane.
            let mut rb = [Box3A::EMPTY; 3];
            for (ar, t) in areas[1..n].iter_mut().zip(triples(1, n)).rev() {
                gather(&mut rb, t);
                *ar = half_areas(&rb);
            }
            // Left to right: split i has order[..i] on the left. The winning index travels
            // as the bits of a float lane (select moves bits; no conversion).
            let mut lb = [Box3A::EMPTY; 3];
            let (mut min_children, mut min_i) = (Vec4::INFINITY, Vec4::ZERO);
            for (i, (t, &ar)) in triples(0, n - 1).zip(&areas[1..n]).enumerate() {
                gather(&mut lb, t);
                let left = Vec4::splat((i + 1) as f32);
                let right = Vec4::splat((n - 1 - i) as f32);
                let children = half_areas(&lb) * left + ar * right;
                let better = children.cmplt(min_children);
                min_children = Vec4::select(better, children, min_children);
                min_i = Vec4::select(better, Vec4::splat(f32::from_bits((i + 1) as u32)), min_i);
            }
            let (min_children, min_i) = (min_children.to_array(), min_i.to_array());
            for a in 0..3 {
                let (children, i) = (min_children[a], min_i[a].to_bits() as usize);
                if i > 0 && best.is_none_or(|b| children < b.1) {
                    best = Some((ctx.split_cost(area, children), children, a, i));
                }
            }
        }

        let take = decide(ctx, depth, n, area, best.map(|b| (b.0, b.1)));
        let (axis, mid) = match (take, best) {
            (None, _) => return Decision::Leaf,
            (Some(true), Some((_, _, a, i))) => (a, i),
            _ => {
                // Median split on the axis of largest centroid extent (the ends of each
                // sorted order give the centroid bounds).
                let c = centroids;
                let ext = |a: usize| c[orders[a][n - 1] as usize][a] - c[orders[a][0] as usize][a];
                let (ex, ey, ez) = (ext(0), ext(1), ext(2));
                let a = if ex >= ey && ex >= ez {
                    0
                } else if ey >= ez {
                    1
                } else {
                    2
                };
                (a, n / 2)
            }
        };

        // Stably partition the two other orders by rank on the split axis.
        let rank = ranks[axis];
        let pivot = rank[orders[axis][mid] as usize];
        for (b, ord) in orders.iter_mut().enumerate() {
            if b == axis {
                continue;
            }
            // Branch-free: each index is written to both sides' next slot; only the cursor of
            // its own side moves on (the other slot is overwritten later or lies past the end).
            let (mut w, mut r) = (0usize, 0usize);
            let (ord, scratch) = (&mut ord[..n], &mut scratch[..n]);
            for k in 0..n {
                let p = ord[k];
                let left = rank[p as usize] < pivot;
                // SAFETY: `w + r = k < n` before this step, so `w, r < n`, the length of
                // both slices.
                unsafe {
                    *ord.get_unchecked_mut(w) = p;
                    *scratch.get_unchecked_mut(r) = p;
                }
                w += usize::from(left);
                r += usize::from(!left);
            }
            debug_assert_eq!(w, mid);
            ord[w..].copy_from_slice(&scratch[..r]);
        }

        let [o0, o1, o2] = orders;
        let (l0, r0) = o0.split_at_mut(mid);
        let (l1, r1) = o1.split_at_mut(mid);
        let (l2, r2) = o2.split_at_mut(mid);
        let (ls, rs) = scratch.split_at_mut(mid);
        let (la, ra) = areas.split_at_mut(mid);
        Decision::Split(
            SweepTask::new([l0, l1, l2], input, ls, la, first),
            SweepTask::new([r0, r1, r2], input, rs, ra, first + mid as u32),
        )
    }
}

/// Reusable storage of [`build_local`] (one per thread, taken out while in use so a nested
/// call could never alias it).
#[derive(Debug, Default)]
struct LocalScratch {
    boxes: Vec<Box3A>,
    centroids: Vec<Vec3A>,
    ids: Vec<u32>,
    keys: Vec<u64>,
    tmp: Vec<u64>,
    axes: SortedAxes,
}

thread_local! {
    static LOCAL: std::cell::Cell<LocalScratch> = std::cell::Cell::new(LocalScratch::default());
}

/// Builds the whole subtree of one node by the exact sweep (the hand-over of
/// [`Strategy::Binned3dSweep`](super::Strategy::Binned3dSweep)). `items` are the node's
/// primitives (box, centroid) in their current order and `ids` their indices, at positions
/// `first..first + n` of the final primitive order; on return `ids` is in the subtree's leaf
/// order. The subtree is written into `out` with its root at slot `node`, exactly as
/// [`super::grow`] writes one. Runs on the calling thread (no fork), so the tree does not depend
/// on the thread count; ties in the per-axis sorts are broken by the current position, which
/// is itself deterministic.
pub(crate) fn build_local(
    ctx: &Ctx<'_>,
    items: impl ExactSizeIterator<Item = (Box3A, Vec3A)>,
    ids: &mut [u32],
    first: u32,
    node: usize,
    depth: u32,
    out: &mut Vec<crate::BvhNode>,
) {
    let mut s = LOCAL.with(std::cell::Cell::take);
    let n = items.len();
    s.boxes.clear();
    s.centroids.clear();
    for (b, c) in items {
        s.boxes.push(b);
        s.centroids.push(c);
    }
    for a in 0..3 {
        s.keys.clear();
        s.keys
            .extend((0..n as u32).map(|k| sort_key(s.centroids[k as usize][a], k)));
        sort_keys(&mut s.keys, &mut s.tmp);
        let (order, rank) = (&mut s.axes.orders[a], &mut s.axes.ranks[a]);
        order.clear();
        order.extend(s.keys.iter().map(|&k| k as u32));
        rank.clear();
        rank.resize(n, 0);
        for (r, &p) in order.iter().enumerate() {
            rank[p as usize] = r as u32;
        }
    }
    s.axes.scratch.clear();
    s.axes.scratch.resize(n, 0);
    s.axes.areas.clear();
    s.axes.areas.resize(n, Vec4::ZERO);
    {
        let local = Ctx {
            config: ctx.config,
            parallel: false,
        };
        let task = s.axes.task(&s.boxes, &s.centroids, first);
        super::grow(&local, task, node, depth, out);
    }
    s.ids.clear();
    s.ids.extend_from_slice(ids);
    for (dst, &k) in ids.iter_mut().zip(&s.axes.orders[0]) {
        *dst = s.ids[k as usize];
    }
    LOCAL.with(|l| l.set(s));
}

#[cfg(test)]
mod tests {
    use super::{sort_key, sort_keys};

    /// The radix path orders exactly as a full sort of the keys, for every kind of float
    /// (negative, signed zeros, subnormal, huge, repeated) and sizes around the cut-over.
    #[test]
    fn radix_sort_equals_full_sort() {
        let mut rng = raypack_testkit::Rng::new(0x5047);
        let mut next = || rng.next_u64();
        let specials = [0.0f32, -0.0, 1e-40, -1e-40, 3.0e38, -3.0e38, 1.0, -1.0];
        for n in [1usize, 63, 64, 1023, 1024, 1025, 5000] {
            for kind in 0..3 {
                let mut keys: Vec<u64> = (0..n as u32)
                    .map(|i| {
                        let r = next();
                        let c = match kind {
                            0 => f32::from_bits(r as u32) % 1e6,
                            1 => specials[(r % specials.len() as u64) as usize],
                            _ => (r % 7) as f32 - 3.0 + (r >> 40) as f32 * 1e-9,
                        };
                        let c = if c.is_nan() { 0.5 } else { c };
                        sort_key(c, i)
                    })
                    .collect();
                let mut want = keys.clone();
                want.sort_unstable();
                sort_keys(&mut keys, &mut Vec::new());
                assert_eq!(keys, want, "n = {n}, kind {kind}");
            }
        }
    }
}
