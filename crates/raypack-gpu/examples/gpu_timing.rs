//! GPU traversal time per kernel on an OBJ scene (a regression sanity number, not the bench):
//! `cargo run --release -p raypack-gpu --example gpu_timing -- PATH.obj [SIZE]`.
//! Camera rays as shared/peers/scene.py's `camera_rays` (SIZE × SIZE), generated on the GPU;
//! GPU timestamps, 2 warm-ups, median of 5.

use raypack_bvh::Aabb;
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_gpu::{
    CameraParams, ContextOptions, GpuContext, GpuScene, Query, TimedWork, TraceConfig, Tracer,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args.first().ok_or("usage: gpu_timing PATH.obj [SIZE]")?;
    let size: u32 = args.get(1).map_or(Ok(256), |s| s.parse())?;
    let tris = raypack_testkit::load_obj(std::path::Path::new(path))?;
    let bvh = build_triangles(&tris, &BuildConfig::default());
    let ctx = GpuContext::new(&ContextOptions::default())?;
    let scene = GpuScene::new(&ctx, &bvh, &bvh.gpu_triangles(&tris))?;
    let b = Aabb::from_points(&tris.iter().flatten().copied().collect::<Vec<_>>());
    let cam = CameraParams::peer(b.min, b.max, size, size);
    println!(
        "{} | {} triangles | {size}x{size} camera rays",
        ctx.name(),
        tris.len()
    );
    let configs = TraceConfig::every_kernel(&ctx);
    for (name, cfg) in configs {
        let tracer = Tracer::new(&ctx, cfg)?;
        let run = tracer.trace_timed(&scene, Query::Closest, TimedWork::Camera(cam), 2, 5)?;
        let hits = run.hits.iter().filter(|h| h.is_hit()).count();
        println!(
            "{name:>18}: {:8.3} ms ({:?})  {:8.2} Mrays/s  hits {hits}",
            run.median_ms,
            run.source,
            run.mrays_per_s()
        );
    }
    Ok(())
}
