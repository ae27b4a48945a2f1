//! The two-level traversal ([`crate::tlas`]): the ordered loop of [`super::trace`] over the top
//! level, whose leaves are instances; each instance's ray is taken to object space and traced
//! through its mesh by [`super::trace`] itself, with the interval ending at the closest hit so
//! far. WGSL twin: `shaders/trace_instanced.wgsl` (same loop, same order of tests).

use rayon::prelude::*;

use super::ray_box::{RayData, ray_box};
use super::{
    AnyHit, EMPTY_STACK, OriginalOrder, RAY_CHUNK, Stack, TraceOptions, TraceQuery, pop_in_front,
    trace,
};
use crate::tlas::{InstanceHit, InstancedBvh};
use crate::validate::TRAVERSE_STACK_SIZE;
use crate::{Ray, TraceStats};

/// The closest hit of one ray over every instance (with `Q::ANY_HIT`, the first found).
fn trace_instanced<Q: TraceQuery>(
    scene: &InstancedBvh,
    ray: &Ray,
    opts: &TraceOptions,
    stacks: &mut (Stack, Stack),
    stats: &mut TraceStats,
) -> InstanceHit {
    let mut best = InstanceHit::MISS;
    let Some(r) = RayData::new(ray, opts) else {
        return best;
    };
    let nodes = scene.top.nodes.as_slice();
    let Some(root) = nodes.first() else {
        return best;
    };
    if Q::COUNT {
        stats.boxes_tested += 1;
    }
    if ray_box(&r, root, r.tmax).is_none() {
        return best;
    }
    let (top, bottom) = stacks;
    let mut t_closest = r.tmax;
    let mut sp = 0usize;
    let mut node = 0usize;
    let mut budget = nodes.len();
    while budget > 0 {
        budget -= 1;
        if Q::COUNT {
            stats.nodes_visited += 1;
        }
        let n = &nodes[node];
        if n.is_leaf() {
            let first = n.left_or_first as usize;
            for slot in first..first + n.count as usize {
                let Some(&i) = scene.top.prim_indices.get(slot) else {
                    break;
                };
                let inst = &scene.instances()[i as usize];
                let mesh = &scene.meshes[inst.mesh as usize];
                let obj = scene.inverse(i as usize).object_ray(ray, t_closest);
                let src = OriginalOrder {
                    tris: &mesh.tris,
                    prim_indices: &mesh.bvh.prim_indices,
                };
                let h = trace::<Q, _>(&mesh.bvh, &src, &obj, opts, bottom, stats);
                if h.is_hit() {
                    t_closest = h.t;
                    best = InstanceHit {
                        hit: h,
                        instance: i,
                    };
                    if Q::ANY_HIT {
                        return best;
                    }
                }
            }
        } else {
            let c = n.left_or_first as usize;
            if c + 1 >= nodes.len() {
                break;
            }
            if Q::COUNT {
                stats.boxes_tested += 2;
            }
            let tl = ray_box(&r, &nodes[c], t_closest);
            let tr = ray_box(&r, &nodes[c + 1], t_closest);
            match (tl, tr) {
                (Some(a), Some(b)) => {
                    let (near, far, t_far) = if b < a { (c + 1, c, a) } else { (c, c + 1, b) };
                    if sp == TRAVERSE_STACK_SIZE {
                        break;
                    }
                    top[sp] = (far as u32, t_far);
                    sp += 1;
                    node = near;
                    continue;
                }
                (Some(_), None) => {
                    node = c;
                    continue;
                }
                (None, Some(_)) => {
                    node = c + 1;
                    continue;
                }
                (None, None) => {}
            }
        }
        match pop_in_front(top, &mut sp, t_closest) {
            Some(i) => node = i,
            None => return best,
        }
    }
    best
}

fn batch<Q: TraceQuery>(
    scene: &InstancedBvh,
    rays: &[Ray],
    opts: &TraceOptions,
) -> (Vec<InstanceHit>, TraceStats) {
    let mut out = vec![InstanceHit::MISS; rays.len()];
    let chunk = |(hits, rays): (&mut [InstanceHit], &[Ray])| {
        let mut stacks = (EMPTY_STACK, EMPTY_STACK);
        let mut stats = TraceStats::default();
        for (h, ray) in hits.iter_mut().zip(rays) {
            *h = trace_instanced::<Q>(scene, ray, opts, &mut stacks, &mut stats);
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

/// The closest hit of every ray in the two-level `scene` (answer `i` for `rays[i]`), in the
/// precision of `opts`; chunks of [`RAY_CHUNK`] rays run on the ambient rayon pool.
pub fn intersect_instances(
    scene: &InstancedBvh,
    rays: &[Ray],
    opts: &TraceOptions,
) -> Vec<InstanceHit> {
    batch::<TraceOptions>(scene, rays, opts).0
}

/// Whether anything lies on each ray in `(tmin, tmax)` in the two-level `scene` (any-hit:
/// each ray stops at the first hit found).
pub fn occluded_instances(scene: &InstancedBvh, rays: &[Ray], opts: &TraceOptions) -> Vec<bool> {
    batch::<AnyHit>(scene, rays, opts)
        .0
        .iter()
        .map(InstanceHit::is_hit)
        .collect()
}
