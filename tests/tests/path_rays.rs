//! The path tracer's ray count (what "Mrays/s over all bounces" divides by): the GPU's
//! counter equals the CPU's count of the same paths (same seed), camera rays alone at zero
//! bounces, and more rays for more bounces. A missing GPU adapter fails unless
//! `RAYPACK_GPU_TESTS=off`.

use glam::Vec3;
use raypack::bvh::build::BuildConfig;
use raypack::gpu::{ContextOptions, GpuContext, Kernel, TraceOptions};
use raypack::path::PathOptions;
use raypack::{GpuRenderer, Prepared, RenderOptions, Shading};

fn context() -> Option<GpuContext> {
    if std::env::var("RAYPACK_GPU_TESTS").is_ok_and(|v| v == "off") {
        eprintln!("RAYPACK_GPU_TESTS=off: skipping the GPU ray-count test");
        return None;
    }
    match GpuContext::new(&ContextOptions::default()) {
        Ok(c) => Some(c),
        Err(e) => panic!(
            "no GPU adapter ({e}); install lavapipe (mesa-vulkan-drivers) or set RAYPACK_GPU_TESTS=off"
        ),
    }
}

fn options(size: u32, spp: u32, max_bounces: u32) -> RenderOptions {
    RenderOptions {
        width: size,
        height: size,
        shading: Shading::Path,
        path: PathOptions {
            spp,
            max_bounces,
            seed: 7,
            env: Vec3::ZERO,
        },
        ..Default::default()
    }
}

fn cpu_rays(p: &Prepared, o: &RenderOptions) -> u64 {
    raypack::path::cpu::render_rows_counted(p, o, 0..o.height, &|_, _| {})
        .expect("CPU path render")
        .1
}

fn gpu_rays(r: &GpuRenderer, p: &Prepared, o: &RenderOptions) -> u64 {
    r.render_no_readback(p, o).expect("GPU path render");
    r.path_rays_traced()
        .expect("ray count read-back")
        .expect("a path-traced frame was rendered")
}

#[test]
fn gpu_counts_the_rays_the_cpu_traces() {
    let Some(ctx) = context() else { return };
    let scene = raypack::scene::load("gen:cornell").expect("gen:cornell");
    let p = Prepared::new(scene, &BuildConfig::balanced());
    let r = GpuRenderer::new(&ctx, &p, Kernel::Single, TraceOptions::default()).expect("renderer");
    // Zero bounces: the camera rays alone.
    let o = options(20, 3, 0);
    assert_eq!(cpu_rays(&p, &o), 20 * 20 * 3);
    assert_eq!(gpu_rays(&r, &p, &o), 20 * 20 * 3);
    let o = options(24, 4, 5);
    let cpu = cpu_rays(&p, &o);
    let gpu = gpu_rays(&r, &p, &o);
    // Camera rays plus, per bounce, at most a path ray and a shadow ray per lane.
    let lanes = 24 * 24 * 4;
    assert!(
        cpu > 2 * lanes && cpu < lanes * (1 + 2 * 5),
        "{cpu} rays for {lanes} lanes"
    );
    assert_eq!(gpu, cpu, "GPU and CPU ray counts of the same paths");
    // The counter restarts with each frame.
    assert_eq!(gpu_rays(&r, &p, &o), cpu, "a second frame's count");
}
