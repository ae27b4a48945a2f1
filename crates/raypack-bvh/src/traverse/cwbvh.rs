//! CPU reference traversal of a [`CwBvh`]: the loop `shaders/trace_cwbvh.wgsl` runs, with the
//! same box and triangle tests as the binary reference (so robust answers are bit-identical to
//! it wherever no tie between triangles is broken differently).
//!
//! # Loop (Ylitie, Karras & Laine 2017, without their warp-level postponing)
//! The current *node group* is `(child_base, hits << 24 | imask)`: the hit inner children of a
//! node, not yet visited. Take its highest hit bit `b` (slot `(b − 24) ^ octinv`, the nearest
//! remaining for the ray's octant), push the rest of the group when any remains, load that
//! child and test its eight decoded boxes against the closest hit so far: hit inner children
//! form the next node group, hit leaf children a *triangle group* `(tri_base, 24-bit mask)`
//! that is tested at once. With no node bits left, pop a group; an empty stack ends the ray.
//! Stack entries are groups (8 bytes), never culled by distance on pop: the boxes of the
//! popped group's children are tested when it is visited. The root group is `(0, 1 << 31)`.

use glam::Vec3;

use super::batch::{Walker, per_ray};
use super::ray_box::{RayData, ray_box};
use super::ray_tri::ray_tri;
use super::{RayStats, TraceOptions, TriSource, Triangles};
use crate::cwbvh::{CW_WIDTH, CwBvh};
use crate::validate::TRAVERSE_STACK_SIZE;
use crate::{Aabb, BvhNode, Hit, Ray};

/// A box as the slab test takes it.
#[inline(always)]
pub(super) fn as_node(b: &Aabb) -> BvhNode {
    BvhNode {
        min: b.min.to_array(),
        left_or_first: 0,
        max: b.max.to_array(),
        count: 0,
    }
}

/// `7 − octant`, the octant's bits (4: x, 2: y, 1: z) set for negative directions (by the sign
/// of `1 / dir`, so `-0.0` counts as negative, as on the GPU).
#[inline(always)]
fn octant_inverse(r: &RayData) -> u32 {
    let m = r.neg.bitmask();
    7 - (((m & 1) << 2) | (m & 2) | ((m >> 2) & 1))
}

#[inline(always)]
fn trace<S: TriSource, const ANY: bool>(
    cw: &CwBvh,
    src: &S,
    ray: &Ray,
    opts: &TraceOptions,
    stack: &mut [[u32; 2]; TRAVERSE_STACK_SIZE],
    stats: &mut RayStats,
) -> Hit {
    let mut best = Hit::MISS;
    let Some(mut r) = RayData::new(ray, opts) else {
        return best;
    };
    let nodes = cw.nodes.as_slice();
    if nodes.is_empty() {
        return best;
    }
    r.rescale_for(opts, cw.bounds.min, cw.bounds.max);
    stats.boxes += 1;
    if ray_box(&r, &as_node(&cw.bounds), r.tmax).is_none() {
        return best;
    }
    let octinv = octant_inverse(&r);
    let mut t_closest = r.tmax;
    let mut group = [0u32, 1 << 31];
    let mut sp = 0usize;
    // Each node is reached through one bit of its parent: at most one visit per node.
    let mut budget = nodes.len();
    loop {
        if group[1] > 0x00FF_FFFF {
            if budget == 0 {
                break;
            }
            budget -= 1;
            let b = 31 - group[1].leading_zeros();
            let slot = (b - 24) ^ octinv;
            let rel = (group[1] & 0xFF & ((1u32 << slot) - 1)).count_ones();
            group[1] &= !(1u32 << b);
            if group[1] > 0x00FF_FFFF {
                if sp == TRAVERSE_STACK_SIZE {
                    break; // Only an unvalidated tree gets here.
                }
                stack[sp] = group;
                sp += 1;
                stats.max_stack = stats.max_stack.max(sp as u32);
            }
            let Some(n) = nodes.get((group[0] + rel) as usize) else {
                break;
            };
            stats.nodes += 1;
            stats.boxes += CW_WIDTH as u32;
            let mut hitmask = 0u32;
            for s in 0..CW_WIDTH {
                let m = u32::from(n.meta[s]);
                if m == 0 {
                    continue;
                }
                if ray_box(&r, &as_node(&n.child_box(s)), t_closest).is_some() {
                    let at = if n.is_inner(s) {
                        (m ^ octinv) & 31
                    } else {
                        m & 31
                    };
                    hitmask |= (m >> 5) << at;
                }
            }
            group = [n.child_base, (hitmask & 0xFF00_0000) | u32::from(n.imask)];
            let mut tris = hitmask & 0x00FF_FFFF;
            while tris != 0 {
                let k = n.tri_base + tris.trailing_zeros();
                tris &= tris - 1;
                let Some((tri, prim)) = src.get(k as usize) else {
                    break;
                };
                stats.tris += 1;
                if let Some((t, u, v)) = ray_tri(&r, &tri, t_closest)
                    && src.accept(prim, u, v)
                {
                    t_closest = t;
                    best = Hit { t, prim, u, v };
                    if ANY {
                        return best;
                    }
                }
            }
        }
        if group[1] <= 0x00FF_FFFF {
            if sp == 0 {
                break;
            }
            sp -= 1;
            group = stack[sp];
        }
    }
    best
}

/// Each ray's closest hit (or with `any_hit`, the first hit found) through `cw` and its work
/// counters (`nodes`: CWBVH nodes loaded; `boxes`: 8 per node plus the root bounds; `tris`;
/// `max_stack`), the counts the GPU's counting `cwbvh` kernel reports. `tris` is original-order
/// triangles (reached through `cw.prim_indices`) or [`CwBvh::gpu_triangles`].
pub fn intersect_cwbvh_per_ray<'t>(
    cw: &CwBvh,
    tris: impl Into<Triangles<'t>>,
    rays: &[Ray],
    opts: &TraceOptions,
    any_hit: bool,
) -> (Vec<Hit>, Vec<RayStats>) {
    let walker = || CwWalker {
        cw,
        opts,
        stack: [[0; 2]; TRAVERSE_STACK_SIZE],
    };
    per_ray(walker, &cw.prim_indices, tris.into(), rays, any_hit)
}

/// [`intersect_cwbvh_per_ray`]'s traversal state.
struct CwWalker<'a> {
    cw: &'a CwBvh,
    opts: &'a TraceOptions,
    stack: [[u32; 2]; TRAVERSE_STACK_SIZE],
}

impl Walker for CwWalker<'_> {
    #[inline(always)]
    fn trace<S: TriSource, const ANY: bool>(&mut self, src: &S, ray: &Ray) -> (Hit, RayStats) {
        let mut s = RayStats::default();
        let h = trace::<S, ANY>(self.cw, src, ray, self.opts, &mut self.stack, &mut s);
        (h, s)
    }
}

/// Closest hits through `cw` ([`intersect_cwbvh_per_ray`] without the counters).
pub fn intersect_cwbvh(
    cw: &CwBvh,
    tris: &[[Vec3; 3]],
    rays: &[Ray],
    opts: &TraceOptions,
) -> Vec<Hit> {
    intersect_cwbvh_per_ray(cw, tris, rays, opts, false).0
}
