//! Embedding raypack-gpu the way a user's program would: make (or load) triangles, build a
//! BVH, upload it, trace the program's own rays on the GPU and read the hits back.
//!
//! `cargo run -p raypack-gpu --example trace_rays [--adapter NAME]`

use glam::Vec3;
use raypack_bvh::Ray;
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_gpu::{ContextOptions, GpuContext, GpuScene, Kernel, Reduction, TraceConfig, Tracer};

/// A unit-radius UV sphere of `n × 2n` quads (two triangles each) at the origin.
fn sphere(n: u32) -> Vec<[Vec3; 3]> {
    let p = |i: u32, j: u32| {
        let th = std::f32::consts::PI * i as f32 / n as f32;
        let ph = std::f32::consts::PI * j as f32 / n as f32;
        Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin())
    };
    let mut tris = Vec::new();
    for i in 0..n {
        for j in 0..2 * n {
            let (a, b, c, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
            tris.push([a, b, c]);
            tris.push([a, c, d]);
        }
    }
    tris
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut opts = ContextOptions::default();
    while let Some(a) = args.next() {
        if a == "--adapter" {
            opts.adapter = args.next();
        }
    }
    // 1. The scene and its BVH.
    let tris = sphere(32);
    let bvh = build_triangles(&tris, &BuildConfig::default());

    // 2. The GPU: context, scene upload, a tracer.
    let ctx = GpuContext::new(&opts)?;
    println!("{}", ctx.info());
    let scene = GpuScene::new(&ctx, &bvh, &bvh.gpu_triangles(&tris))?;
    println!(
        "scene: {} triangles, {:.1} GPU bytes/triangle",
        scene.triangle_count(),
        scene.bytes_per_triangle()
    );

    // 3. The caller's rays: a fan from (0, 0, 3) towards the sphere, plus shadow-style rays.
    let rays: Vec<Ray> = (0..1000)
        .map(|k| {
            let x = (k % 40) as f32 / 20.0 - 1.0;
            let y = (k / 40) as f32 / 12.5 - 1.0;
            Ray::infinite(Vec3::new(0.0, 0.0, 3.0), Vec3::new(x, y, -3.0))
        })
        .collect();
    let packet = if ctx.has_subgroups() {
        Reduction::Subgroup
    } else {
        Reduction::Workgroup
    };
    for config in [TraceConfig::default(), TraceConfig::packet(packet, 64)] {
        let tracer = Tracer::new(&ctx, config)?;
        // 4. Closest hits and occlusion, read back to the CPU.
        let hits = tracer.intersect(&scene, &rays)?;
        let occluded = tracer.occluded(&scene, &rays)?;
        let n_hit = hits.iter().filter(|h| h.is_hit()).count();
        let n_occ: u32 = occluded.iter().map(|w| w.count_ones()).sum();
        let first = hits.iter().find(|h| h.is_hit());
        println!(
            "{:?}: {n_hit} of {} rays hit (occluded: {n_occ}); first hit {first:?}",
            config.kernel,
            rays.len()
        );
        assert_eq!(n_hit as u32, n_occ, "closest-hit and any-hit disagree");
        if config.kernel == Kernel::Packet {
            println!("packet reduction: {packet:?}");
        }
    }
    Ok(())
}
