//! The two-level traversal ([`crate::tlas`]): the ordered loop of [`super::trace`] over the top
//! level, whose leaves are instances; each instance's ray is taken to object space and traced
//! through its mesh by [`super::trace`] itself, with the interval ending at the closest hit so
//! far. WGSL twin: `shaders/trace_instanced.wgsl` (same loop, same order of tests).

use super::batch::chunked;
use super::ray_box::RayData;
use super::{
    AnyHit, EMPTY_STACK, Leaf, OriginalOrder, Stack, TraceOptions, TraceQuery, trace, walk,
};
use crate::tlas::{InstanceHit, InstancedBvh};
use crate::{Ray, TraceStats};

/// The closest hit of one ray over every instance (with `Q::ANY_HIT`, the first found).
fn trace_instanced<Q: TraceQuery>(
    scene: &InstancedBvh,
    ray: &Ray,
    opts: &TraceOptions,
    stacks: &mut (Stack, Stack),
    stats: &mut TraceStats,
) -> InstanceHit {
    let Some(r) = RayData::new(ray, opts) else {
        return InstanceHit::MISS;
    };
    let (top, bottom) = stacks;
    let nodes = scene.top.nodes.as_slice();
    walk::<Q, _>(
        &r,
        nodes,
        top,
        stats,
        InstanceHit::MISS,
        |slot, t_closest, stats| {
            let Some(&i) = scene.top.prim_indices.get(slot) else {
                return Leaf::End;
            };
            let inst = &scene.instances()[i as usize];
            let mesh = &scene.meshes[inst.mesh as usize];
            let obj = scene.inverse(i as usize).object_ray(ray, t_closest);
            let src = OriginalOrder {
                tris: &mesh.tris,
                prim_indices: &mesh.bvh.prim_indices,
            };
            let hit = trace::<Q, _>(&mesh.bvh, &src, &obj, opts, bottom, stats);
            if hit.is_hit() {
                Leaf::Hit(hit.t, InstanceHit { hit, instance: i })
            } else {
                Leaf::Miss
            }
        },
    )
}

fn batch<Q: TraceQuery>(
    scene: &InstancedBvh,
    rays: &[Ray],
    opts: &TraceOptions,
) -> (Vec<InstanceHit>, TraceStats) {
    let stacks = (EMPTY_STACK, EMPTY_STACK);
    chunked(rays, InstanceHit::MISS, stacks, |stacks, ray, stats| {
        trace_instanced::<Q>(scene, ray, opts, stacks, stats)
    })
}

/// The closest hit of every ray in the two-level `scene` (answer `i` for `rays[i]`), in the
/// precision of `opts`; chunks of [`RAY_CHUNK`](super::RAY_CHUNK) rays run on the ambient rayon pool.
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
