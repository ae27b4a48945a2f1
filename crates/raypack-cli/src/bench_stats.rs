//! `raypack bench --stats`: each kernel's counting variant over the bench's rays, summarised
//! per ray (mean and max node visits, box tests, triangle tests, stack depth), next to the CPU
//! reference's counts for the same rays.

use raypack::bvh::traverse::{self, TraceOptions};
use raypack::bvh::{Bvh, Ray, RayStats};
use raypack::gpu::{GpuScene, Query, Tracer};
use serde::Serialize;

/// Per-ray work of one kernel on one ray set.
#[derive(Serialize, Debug, Clone, Copy, PartialEq)]
pub struct RayWork {
    pub nodes_mean: f64,
    pub nodes_max: u32,
    pub boxes_mean: f64,
    pub tris_mean: f64,
    pub tris_max: u32,
    pub stack_mean: f64,
    pub stack_max: u32,
}

impl RayWork {
    pub fn of(stats: &[RayStats]) -> Self {
        let n = stats.len().max(1) as f64;
        let mean = |f: fn(&RayStats) -> u32| stats.iter().map(|s| f64::from(f(s))).sum::<f64>() / n;
        let max = |f: fn(&RayStats) -> u32| stats.iter().map(f).max().unwrap_or(0);
        Self {
            nodes_mean: mean(|s| s.nodes),
            nodes_max: max(|s| s.nodes),
            boxes_mean: mean(|s| s.boxes),
            tris_mean: mean(|s| s.tris),
            tris_max: max(|s| s.tris),
            stack_mean: mean(|s| s.max_stack),
            stack_max: max(|s| s.max_stack),
        }
    }
}

/// The counting run of `tracer` on `rays`, and how many rays count differently from `cpu`.
pub fn count(
    tracer: &Tracer,
    scene: &GpuScene,
    rays: &[Ray],
    query: Query,
    cpu: &[RayStats],
) -> raypack::gpu::Result<(RayWork, usize)> {
    let (_, gpu) = tracer.trace_counted(scene, rays, query)?;
    let differ = gpu.iter().zip(cpu).filter(|(g, c)| g != c).count();
    Ok((RayWork::of(&gpu), differ))
}

/// The CPU reference's per-ray counts (the `single` kernel's definition).
pub fn cpu_counts(
    bvh: &Bvh,
    tris: &[[glam::Vec3; 3]],
    rays: &[Ray],
    opts: &TraceOptions,
    query: Query,
) -> Vec<RayStats> {
    traverse::intersect_per_ray(bvh, tris, rays, opts, query == Query::Any).1
}

/// One table line: `nodes 41.2 (max 180)  boxes …`.
pub fn line(w: &RayWork) -> String {
    format!(
        "nodes {:>7.1} (max {:>5})  boxes {:>7.1}  tris {:>6.1} (max {:>5})  stack {:>4.1} (max {:>3})",
        w.nodes_mean, w.nodes_max, w.boxes_mean, w.tris_mean, w.tris_max, w.stack_mean, w.stack_max
    )
}
