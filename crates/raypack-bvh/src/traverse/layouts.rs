//! Bytes a ray fetches in each node layout, counted on the CPU by traversals that load what
//! the GPU kernels load: the binary tree (a 64-byte child pair per inner node, a 32-byte node
//! re-read per pop), the uncompressed 4-wide tree (128 bytes per inner node, 32 per pop), a
//! 4-wide tree of 64-byte quantised nodes (tinybvh's BVH4_GPU size: the 4-wide tree's boxes
//! quantised to 8 bits on their parent's grid, the stack holding child references) and the
//! CWBVH (80 bytes per node). Triangles are 48 bytes a test in every layout. `raypack bvh
//! --layouts` prints the comparison (benches/NOTES.md 2026-12-17).

use rayon::prelude::*;

use super::cwbvh::as_node;
use super::ray_box::{RayData, ray_box};
use super::ray_tri::ray_tri;
use super::{OriginalOrder, TraceOptions, TriSource, intersect_cwbvh_per_ray};
use crate::cwbvh::{CwBvh, quantised_box};
use crate::wide::{WIDTH, WideBvh, is_empty_slot};
use crate::{Aabb, Bvh, BvhNode, GpuTriangle, Hit, Ray};

/// One layout's mean work per ray.
#[derive(Clone, Debug, PartialEq)]
pub struct LayoutWork {
    pub layout: &'static str,
    /// Bytes of one node record as fetched (a binary pair, a 4-wide node, a CWBVH node).
    pub node_bytes: u32,
    /// Node records fetched per ray (pops that re-read a node counted at their own size).
    pub nodes_per_ray: f64,
    pub tris_per_ray: f64,
    pub node_bytes_per_ray: f64,
    /// At 48 bytes a triangle test.
    pub tri_bytes_per_ray: f64,
    /// GPU bytes of the node array per triangle.
    pub node_memory_per_tri: f64,
    /// Rays whose closest hit differs from the binary tree's (prim or t): 0 but for ties.
    pub differs: usize,
}

impl LayoutWork {
    pub fn bytes_per_ray(&self) -> f64 {
        self.node_bytes_per_ray + self.tri_bytes_per_ray
    }
}

#[derive(Clone, Copy, Default)]
struct Work {
    records: u64,
    bytes: u64,
    tris: u64,
}

/// Ordered traversal over slot-array trees: `width` 2 (binary, children at `left_or_first`
/// and `+1`) or 4 ([`WideBvh`]); `boxes[i]` is the box slot `i` is tested with; an inner
/// visit fetches `visit` bytes, a pop `pop` bytes.
#[expect(clippy::too_many_arguments, reason = "one traversal's every input")]
fn ordered<S: TriSource>(
    nodes: &[BvhNode],
    boxes: &[Aabb],
    width: usize,
    src: &S,
    ray: &Ray,
    opts: &TraceOptions,
    visit: u64,
    pop: u64,
    w: &mut Work,
) -> Hit {
    let mut best = Hit::MISS;
    let Some(mut r) = RayData::new(ray, opts) else {
        return best;
    };
    let Some(root) = nodes.first() else {
        return best;
    };
    r.rescale_for(opts, root.aabb().min, root.aabb().max);
    if ray_box(&r, root, r.tmax).is_none() {
        return best;
    }
    let mut t_closest = r.tmax;
    let mut stack: Vec<(usize, f32)> = Vec::with_capacity(64);
    let mut cur = Some(0usize);
    while let Some(i) = cur.take() {
        let n = &nodes[i];
        if n.is_leaf() {
            for k in n.left_or_first..n.left_or_first + n.count {
                let Some((tri, prim)) = src.get(k as usize) else {
                    break;
                };
                w.tris += 1;
                if let Some((t, u, v)) = ray_tri(&r, &tri, t_closest) {
                    t_closest = t;
                    best = Hit { t, prim, u, v };
                }
            }
        } else {
            w.records += 1;
            w.bytes += visit;
            let f = n.left_or_first as usize;
            let mut hit: Vec<(f32, usize)> = (f..f + width)
                .filter(|&k| width == 2 || !is_empty_slot(&nodes[k]))
                .filter_map(|k| ray_box(&r, &as_node(&boxes[k]), t_closest).map(|t| (t, k)))
                .collect();
            // Nearest first; the rest pushed farthest first (ties: slot order).
            hit.sort_by(|a, b| a.0.total_cmp(&b.0));
            if let Some(&(_, near)) = hit.first() {
                for &(t, k) in hit[1..].iter().rev() {
                    stack.push((k, t));
                }
                cur = Some(near);
                continue;
            }
        }
        while let Some((k, t)) = stack.pop() {
            if t <= t_closest {
                w.records += u64::from(pop > 0);
                w.bytes += pop;
                cur = Some(k);
                break;
            }
        }
    }
    best
}

fn mean_work(
    layout: &'static str,
    node_bytes: u32,
    rays: &[Ray],
    per_ray: &[(Hit, Work)],
    reference: &[Hit],
    node_memory: usize,
    tri_count: usize,
) -> LayoutWork {
    let n = rays.len().max(1) as f64;
    let sum = per_ray.iter().fold(Work::default(), |a, (_, w)| Work {
        records: a.records + w.records,
        bytes: a.bytes + w.bytes,
        tris: a.tris + w.tris,
    });
    LayoutWork {
        layout,
        node_bytes,
        nodes_per_ray: sum.records as f64 / n,
        tris_per_ray: sum.tris as f64 / n,
        node_bytes_per_ray: sum.bytes as f64 / n,
        tri_bytes_per_ray: sum.tris as f64 * size_of::<GpuTriangle>() as f64 / n,
        node_memory_per_tri: node_memory as f64 / tri_count.max(1) as f64,
        differs: per_ray
            .iter()
            .zip(reference)
            .filter(|((a, _), b)| a.prim != b.prim || a.t != b.t)
            .count(),
    }
}

/// The work per ray of `rays` in the four layouts, all built from `bvh` over `tris` (original
/// order): binary, 4-wide (128 B), 4-wide quantised (64 B), CWBVH (80 B).
pub fn layout_work(
    bvh: &Bvh,
    wide: &WideBvh,
    cw: &CwBvh,
    tris: &[[glam::Vec3; 3]],
    rays: &[Ray],
    opts: &TraceOptions,
) -> Vec<LayoutWork> {
    let run = |nodes: &[BvhNode], boxes: &[Aabb], width, prims: &[u32], visit, pop| {
        let src = OriginalOrder {
            tris,
            prim_indices: prims,
        };
        rays.par_iter()
            .map(|ray| {
                let mut w = Work::default();
                let h = ordered(nodes, boxes, width, &src, ray, opts, visit, pop, &mut w);
                (h, w)
            })
            .collect::<Vec<_>>()
    };
    let count = tris.len();
    let bin_boxes: Vec<Aabb> = bvh.nodes.iter().map(BvhNode::aabb).collect();
    let binary = run(&bvh.nodes, &bin_boxes, 2, &bvh.prim_indices, 64, 32);
    let reference: Vec<Hit> = binary.iter().map(|(h, _)| *h).collect();
    let mut out = vec![mean_work(
        "binary (32 B nodes, 64 B pairs)",
        64,
        rays,
        &binary,
        &reference,
        bvh.nodes.len() * 32,
        count,
    )];
    let wide_boxes: Vec<Aabb> = wide.nodes.iter().map(BvhNode::aabb).collect();
    let w4 = run(&wide.nodes, &wide_boxes, WIDTH, &wide.prim_indices, 128, 32);
    out.push(mean_work(
        "4-wide (128 B nodes)",
        128,
        rays,
        &w4,
        &reference,
        wide.nodes.len() * 32,
        count,
    ));
    // Every group's slot boxes quantised on the group's own box (the parent's grid).
    let mut q_boxes = wide_boxes.clone();
    for n in wide
        .nodes
        .iter()
        .filter(|n| !n.is_leaf() && !is_empty_slot(n))
    {
        let f = n.left_or_first as usize;
        let parent = (f..f + WIDTH).fold(Aabb::EMPTY, |u, k| u.union(wide_boxes[k]));
        for k in f..f + WIDTH {
            q_boxes[k] = quantised_box(&parent, &wide_boxes[k]);
        }
    }
    let inner = wide
        .nodes
        .iter()
        .filter(|n| !n.is_leaf() && !is_empty_slot(n))
        .count();
    let w4q = run(&wide.nodes, &q_boxes, WIDTH, &wide.prim_indices, 64, 0);
    out.push(mean_work(
        "4-wide quantised (64 B nodes)",
        64,
        rays,
        &w4q,
        &reference,
        inner * 64,
        count,
    ));
    let (hits, stats) = intersect_cwbvh_per_ray(cw, tris, rays, opts, false);
    let cw_work: Vec<(Hit, Work)> = hits
        .into_iter()
        .zip(stats)
        .map(|(h, s)| {
            let w = Work {
                records: u64::from(s.nodes),
                bytes: 80 * u64::from(s.nodes),
                tris: u64::from(s.tris),
            };
            (h, w)
        })
        .collect();
    out.push(mean_work(
        "CWBVH (80 B nodes)",
        80,
        rays,
        &cw_work,
        &reference,
        cw.bytes() - cw.prim_indices.len() * 4,
        count,
    ));
    out
}
