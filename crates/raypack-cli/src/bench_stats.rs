//! `raypack bench --stats`: each kernel's counting variant over the bench's rays, summarised
//! per ray (mean and max node visits, box tests, triangle tests, stack depth), next to the CPU
//! reference's counts for the same rays.

use raypack::bvh::traverse::{self, TraceOptions};
use raypack::bvh::{Bvh, Ray, RayStats};
use raypack::gpu::{GpuScene, Query, Tracer};

pub use raypack::stats::RayWork;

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
