//! How a batch of rays is spread over the ambient rayon pool: tasks of [`RAY_CHUNK`] rays, one
//! traversal stack per task, answers in ray order. Shared by the binary, CWBVH and two-level
//! traversals.

use rayon::prelude::*;

use super::{LeafOrder, OriginalOrder, RayStats, TriSource, Triangles};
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

/// One rayon task's per-ray traversal: a tree, the precision mode and a stack of its own.
pub(super) trait Walker {
    /// One ray's closest hit (with `ANY`, the first hit found) and its work counters, the GPU
    /// counting kernels' numbers.
    fn trace<S: TriSource, const ANY: bool>(&mut self, src: &S, ray: &Ray) -> (Hit, RayStats);
}

/// Each ray's answer and counters on `tris` (original-order ones reached through
/// `prim_indices`), by a [`Walker`] from `walker` per task.
pub(super) fn per_ray<W: Walker>(
    walker: impl Fn() -> W + Sync,
    prim_indices: &[u32],
    tris: Triangles<'_>,
    rays: &[Ray],
    any_hit: bool,
) -> (Vec<Hit>, Vec<RayStats>) {
    fn run<W: Walker, S: TriSource, const ANY: bool>(
        walker: &(impl Fn() -> W + Sync),
        src: &S,
        rays: &[Ray],
    ) -> (Vec<Hit>, Vec<RayStats>) {
        rays.par_chunks(RAY_CHUNK)
            .flat_map_iter(|chunk| {
                let mut w = walker();
                chunk
                    .iter()
                    .map(|ray| w.trace::<S, ANY>(src, ray))
                    .collect::<Vec<_>>()
            })
            .unzip()
    }
    let original = |tris| OriginalOrder { tris, prim_indices };
    let w = &walker;
    match (tris, any_hit) {
        (Triangles::Original(t), false) => run::<W, _, false>(w, &original(t), rays),
        (Triangles::Original(t), true) => run::<W, _, true>(w, &original(t), rays),
        (Triangles::LeafOrdered(t), false) => run::<W, _, false>(w, &LeafOrder(t), rays),
        (Triangles::LeafOrdered(t), true) => run::<W, _, true>(w, &LeafOrder(t), rays),
    }
}
