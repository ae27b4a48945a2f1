//! GPU traversal bench: GPU time from timestamp queries through criterion's `iter_custom`, so
//! criterion's statistics are over kernel time, not wall time. Small sizes (it also runs on
//! lavapipe, for regressions); the H100 numbers come from `raypack bench`.

use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use raypack::bvh::build::BuildConfig;
use raypack::gpu::{GpuContext, GpuScene, Query, Reduction, TimedWork, TraceConfig, Tracer};
use raypack::{CameraOverrides, PinholeCamera, Prepared};
use raypack_benches::{load, shared_scene};

fn gpu(c: &mut Criterion) {
    let ctx = match GpuContext::new(&Default::default()) {
        Ok(ctx) => ctx,
        Err(e) => {
            eprintln!("no GPU adapter ({e}); GPU benches skipped");
            return;
        }
    };
    let p = Prepared::new(
        load(&shared_scene("stanford_bunny/stanford-bunny.obj")),
        &BuildConfig::balanced(),
    );
    let scene = GpuScene::new(&ctx, &p.bvh, &p.bvh.gpu_triangles(&p.tris)).expect("upload");
    let side = if ctx.is_cpu() { 128 } else { 1024 };
    let cam = PinholeCamera::for_scene(&p.scene, &CameraOverrides::default()).params(side, side);
    let (lo, hi) = p.scene.bounds().expect("bounds");
    let random = raypack::rays::random_rays(lo, hi, (side * side) as usize, 1);
    let kernels = [
        ("single", TraceConfig::default()),
        (
            "packet64-workgroup",
            TraceConfig::packet(Reduction::Workgroup, 64),
        ),
        (
            "packet64-best",
            TraceConfig::packet(Reduction::best(&ctx), 64),
        ),
    ];
    let mut g = c.benchmark_group(format!("gpu/bunny/{}", ctx.name()));
    g.sample_size(10);
    g.throughput(Throughput::Elements(u64::from(side * side)));
    for (name, config) in kernels {
        let tracer = Tracer::new(&ctx, config).expect("tracer");
        for (rays, work) in [
            ("camera", TimedWork::Camera(cam)),
            ("random", TimedWork::Rays(&random)),
        ] {
            g.bench_function(BenchmarkId::new(name, rays), |b| {
                b.iter_custom(|iters| {
                    let run = tracer
                        .trace_timed(&scene, Query::Closest, work, 0, iters as u32)
                        .expect("trace");
                    Duration::from_secs_f64(run.runs_ms.iter().sum::<f64>() / 1e3)
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, gpu);
criterion_main!(benches);
