//! GPU images equal the CPU reference images within a stated tolerance:
//! every shading mode × both kernels, on the Cornell box (flat, materials, a light), the bunny
//! and spot (vertex normals), at 64×64. A missing adapter fails unless
//! `RAYPACK_GPU_TESTS=off`.

use raypack::bvh::build::BuildConfig;
use raypack::gpu::{Kernel, TraceOptions};
use raypack::{GpuRenderer, Image, Prepared, RenderOptions, Shading, render_cpu};
use raypack_testkit::gpu::context;
use raypack_testkit::shared_dir;

/// A pixel "differs" when a channel differs by more than this (linear units)...
const PIXEL_TOL: f32 = 0.02;
/// ...and at most this share of the pixels may differ: silhouette pixels whose primary ray
/// grazes an edge can flip between two triangles when the GPU's `normalize` differs by an ulp.
const MAX_DIFFERING: f64 = 0.01;

fn differing(a: &Image, b: &Image) -> (usize, Vec<String>) {
    let mut n = 0;
    let mut first = Vec::new();
    for (i, (x, y)) in a.color.iter().zip(&b.color).enumerate() {
        if (0..3)
            .any(|k| (x[k] - y[k]).abs() > PIXEL_TOL || !(x[k].is_finite() && y[k].is_finite()))
        {
            n += 1;
            if first.len() < 5 {
                first.push(format!(
                    "pixel ({}, {}): gpu {x:?} cpu {y:?}",
                    i as u32 % a.width,
                    i as u32 / a.width
                ));
            }
        }
    }
    (n, first)
}

#[test]
fn gpu_images_match_cpu_reference() {
    let Some(ctx) = context() else { return };
    let shared = shared_dir();
    let scenes = [
        "gen:cornell".to_owned(),
        shared
            .join("scenes/stanford_bunny/stanford-bunny.obj")
            .to_string_lossy()
            .into_owned(),
        shared
            .join("scenes/spot/spot_triangulated.obj")
            .to_string_lossy()
            .into_owned(),
    ];
    let mut failures = Vec::new();
    for spec in &scenes {
        let scene = raypack::scene::load(spec).unwrap_or_else(|e| panic!("{spec}: {e}"));
        let p = Prepared::new(scene, &BuildConfig::balanced());
        for kernel in [Kernel::Single, Kernel::Packet] {
            let r =
                GpuRenderer::new(ctx, &p, kernel, TraceOptions::default()).expect("GPU renderer");
            for shading in [Shading::EyeLight, Shading::Lambert, Shading::Ao] {
                let opts = RenderOptions {
                    width: 64,
                    height: 64,
                    shading,
                    ao_samples: 4,
                    ..Default::default()
                };
                let gpu = r.render(&p, &opts).expect("GPU render");
                let cpu = render_cpu(&p, &opts).expect("CPU render");
                let (n, first) = differing(&gpu, &cpu);
                let share = n as f64 / gpu.color.len() as f64;
                let rmse = gpu.rmse(&cpu).expect("same size");
                println!(
                    "{} {kernel:?} {shading:?}: {n} pixels differ, rmse {rmse:.5}",
                    p.scene.name
                );
                if share > MAX_DIFFERING || rmse > 0.01 {
                    failures.push(format!(
                        "{} {kernel:?} {shading:?}: {n} of {} pixels differ by > {PIXEL_TOL}, rmse {rmse:.4}; first: {}",
                        p.scene.name,
                        gpu.color.len(),
                        first.join("; ")
                    ));
                }
                let hits = gpu.depth.iter().filter(|d| d.is_finite()).count();
                assert!(
                    hits > 0,
                    "{} {kernel:?}: the GPU image shows nothing",
                    p.scene.name
                );
            }
        }
    }
    assert!(
        failures.is_empty(),
        "GPU vs CPU images:\n{}",
        failures.join("\n")
    );
}
