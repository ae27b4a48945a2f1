//! How a batch of rays is spread over the ambient rayon pool: tasks of [`RAY_CHUNK`] rays, one
//! traversal stack per task, answers in ray order. Shared by the binary, CWBVH and two-level
//! traversals.

use rayon::prelude::*;

use super::{LeafOrder, OriginalOrder, RayStats, TraceOptions, TriSource, Triangles};
use crate::{Hit, Ray, TraceStats};

/// Rays per rayon task in the batched queries.
pub const RAY_CHUNK: usize = 1024;

/// Every ray's answer from `each` (given its task's scratch stack, a copy of `stack`, and the
/// task's counters) with the counters summed over all rays. A batch of at most one chunk runs on
/// the calling thread.
pub(super) fn chunked<H, K>(
    rays: &[Ray],
    miss: H,
    stack: K,
    each: impl Fn(&mut K, &Ray, &mut TraceStats) -> H + Sync,
) -> (Vec<H>, TraceStats)
where
    H: Copy + Send + Sync,
    K: Copy + Send + Sync,
{
    let mut out = vec![miss; rays.len()];
    let chunk = |(hits, rays): (&mut [H], &[Ray])| {
        let mut stack = stack;
        let mut stats = TraceStats::default();
        for (h, ray) in hits.iter_mut().zip(rays) {
            *h = each(&mut stack, ray, &mut stats);
        }
        stats
    };
    let stats = if rays.len() <= RAY_CHUNK {
        chunk((&mut out, rays))
    } else {
        out.par_chunks_mut(RAY_CHUNK)
            .zip(rays.par_chunks(RAY_CHUNK))
            .map(chunk)
            .reduce(TraceStats::default, TraceStats::add)
    };
    (out, stats)
}

/// A tree whose traversal reports each ray's own work counters (the GPU counting kernels'
/// numbers).
pub(super) trait PerRayTrace: Sync {
    /// The traversal stack.
    type Stack: Copy + Send + Sync;
    /// An empty stack.
    const EMPTY: Self::Stack;
    /// `prim_indices`: leaf slot → original triangle index.
    fn prim_indices(&self) -> &[u32];
    /// One ray's closest hit (with `ANY`, the first hit found) and counters.
    fn trace_counted<S: TriSource, const ANY: bool>(
        &self,
        src: &S,
        ray: &Ray,
        opts: &TraceOptions,
        stack: &mut Self::Stack,
    ) -> (Hit, RayStats);
}

/// Each ray's answer and counters through `tree` ([`PerRayTrace::trace_counted`]) on `tris`.
pub(super) fn per_ray<T: PerRayTrace>(
    tree: &T,
    tris: Triangles<'_>,
    rays: &[Ray],
    opts: &TraceOptions,
    any_hit: bool,
) -> (Vec<Hit>, Vec<RayStats>) {
    fn run<T: PerRayTrace, S: TriSource, const ANY: bool>(
        tree: &T,
        src: &S,
        rays: &[Ray],
        opts: &TraceOptions,
    ) -> (Vec<Hit>, Vec<RayStats>) {
        rays.par_chunks(RAY_CHUNK)
            .flat_map_iter(|chunk| {
                let mut stack = T::EMPTY;
                chunk
                    .iter()
                    .map(|ray| tree.trace_counted::<S, ANY>(src, ray, opts, &mut stack))
                    .collect::<Vec<_>>()
            })
            .unzip()
    }
    let original = |tris| OriginalOrder {
        tris,
        prim_indices: tree.prim_indices(),
    };
    match (tris, any_hit) {
        (Triangles::Original(t), false) => run::<T, _, false>(tree, &original(t), rays, opts),
        (Triangles::Original(t), true) => run::<T, _, true>(tree, &original(t), rays, opts),
        (Triangles::LeafOrdered(t), false) => run::<T, _, false>(tree, &LeafOrder(t), rays, opts),
        (Triangles::LeafOrdered(t), true) => run::<T, _, true>(tree, &LeafOrder(t), rays, opts),
    }
}
