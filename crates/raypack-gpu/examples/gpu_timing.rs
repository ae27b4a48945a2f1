//! GPU traversal time per kernel on an OBJ scene (a regression sanity number, not the bench):
//! `cargo run --release -p raypack-gpu --example gpu_timing -- PATH.obj [SIZE]`.
//! Camera rays as shared/peers/scene.py's `camera_rays` (SIZE × SIZE), generated on the GPU;
//! GPU timestamps, 2 warm-ups, median of 5.

use glam::Vec3;
use raypack_bvh::Aabb;
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_gpu::{
    CameraParams, ContextOptions, GpuContext, GpuScene, Query, TimedWork, TraceConfig, Tracer,
};

fn load_obj(path: &str) -> Result<Vec<[Vec3; 3]>, Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(path)?;
    let (mut v, mut tris) = (Vec::new(), Vec::new());
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.take(3).map(str::parse).collect::<Result<_, _>>()?;
                v.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let idx: Vec<usize> = it
                    .map(|t| {
                        t.split('/')
                            .next()
                            .unwrap_or("")
                            .parse::<usize>()
                            .map(|i| i - 1)
                    })
                    .collect::<Result<_, _>>()?;
                for k in 1..idx.len().saturating_sub(1) {
                    tris.push([v[idx[0]], v[idx[k]], v[idx[k + 1]]]);
                }
            }
            _ => {}
        }
    }
    Ok(tris)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args.first().ok_or("usage: gpu_timing PATH.obj [SIZE]")?;
    let size: u32 = args.get(1).map_or(Ok(256), |s| s.parse())?;
    let tris = load_obj(path)?;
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
