//! Exact SAH by full sweep (MacDonald & Booth, *Heuristics for ray tracing using space
//! subdivision*, The Visual Computer 1990; the "full sweep" builder of tinybvh and of
//! Wald 2007's comparison): for each axis, every object split between consecutive primitives of
//! the centroid order is evaluated, from a right-to-left sweep of suffix areas and a
//! left-to-right sweep of prefix areas.
//!
//! The primitives are sorted once per axis (by centroid coordinate, ties by index: a total
//! order). After a split the two other axis orders are stably partitioned by their rank on the
//! split axis, so every node's three ranges stay sorted with no re-sort: O(n log n) overall.

use super::{Box3A, Ctx, Decision, NodeTask, Prims, decide};

/// The three per-axis sorted orders plus the rank of each primitive in them.
#[derive(Debug)]
pub(crate) struct SortedAxes {
    orders: [Vec<u32>; 3],
    ranks: [Vec<u32>; 3],
    scratch: Vec<u32>,
    areas: Vec<f32>,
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

impl SortedAxes {
    pub fn new(prims: &Prims, parallel: bool) -> Self {
        let n = prims.len();
        let sort_axis = |a: usize| -> (Vec<u32>, Vec<u32>) {
            let mut keys: Vec<u64> = (0..n as u32)
                .map(|p| sort_key(prims.centroids[p as usize][a], p))
                .collect();
            keys.sort_unstable();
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
            areas: vec![0.0; n],
        }
    }

    /// The final primitive order (every leaf's range holds exactly its primitives).
    pub fn into_order(self) -> Vec<u32> {
        let [o, _, _] = self.orders;
        o
    }
}

/// One node's ranges of the three sorted orders (and matching scratch space).
#[derive(Debug)]
pub(crate) struct SweepTask<'a> {
    orders: [&'a mut [u32]; 3],
    ranks: &'a [Vec<u32>; 3],
    scratch: &'a mut [u32],
    areas: &'a mut [f32],
    first: u32,
    bounds: Box3A,
}

impl<'a> SweepTask<'a> {
    pub fn root(ctx: &Ctx<'_>, s: &'a mut SortedAxes) -> Self {
        let [o0, o1, o2] = &mut s.orders;
        Self::new(ctx, [o0, o1, o2], &s.ranks, &mut s.scratch, &mut s.areas, 0)
    }

    fn new(
        ctx: &Ctx<'_>,
        orders: [&'a mut [u32]; 3],
        ranks: &'a [Vec<u32>; 3],
        scratch: &'a mut [u32],
        areas: &'a mut [f32],
        first: u32,
    ) -> Self {
        let bounds = orders[0]
            .iter()
            .fold(Box3A::EMPTY, |b, &p| b.union(ctx.prims.boxes[p as usize]));
        Self {
            orders,
            ranks,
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
        let boxes = &ctx.prims.boxes;
        let Self {
            mut orders,
            ranks,
            scratch,
            areas,
            first,
            ..
        } = self;

        // Sweep every axis; keep the cheapest split (axis, i): left = order[..i].
        let mut best: Option<(f32, f32, usize, usize)> = None;
        if !ctx.depth_forces_median(depth, n) {
            for (a, ord) in orders.iter().enumerate() {
                let mut rb = Box3A::EMPTY;
                for i in (1..n).rev() {
                    rb = rb.union(boxes[ord[i] as usize]);
                    areas[i] = rb.half_area();
                }
                let mut lb = Box3A::EMPTY;
                for i in 1..n {
                    lb = lb.union(boxes[ord[i - 1] as usize]);
                    let children = lb.half_area() * i as f32 + areas[i] * (n - i) as f32;
                    let cost = ctx.split_cost(area, children);
                    if best.is_none_or(|b| cost < b.0) {
                        best = Some((cost, children, a, i));
                    }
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
                let c = &ctx.prims.centroids;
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
        let rank = &ranks[axis];
        let pivot = rank[orders[axis][mid] as usize];
        for (b, ord) in orders.iter_mut().enumerate() {
            if b == axis {
                continue;
            }
            let (mut w, mut r) = (0usize, 0usize);
            for k in 0..n {
                let p = ord[k];
                if rank[p as usize] < pivot {
                    ord[w] = p;
                    w += 1;
                } else {
                    scratch[r] = p;
                    r += 1;
                }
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
            SweepTask::new(ctx, [l0, l1, l2], ranks, ls, la, first),
            SweepTask::new(ctx, [r0, r1, r2], ranks, rs, ra, first + mid as u32),
        )
    }
}
