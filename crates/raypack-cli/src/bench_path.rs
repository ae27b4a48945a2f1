//! `raypack bench --path`: whole path-traced frames timed on the GPU per kernel (GPU
//! timestamps around every pass, no read-back, warm-up as the other rows), reported as
//! samples per second and Mrays/s over all bounces: camera, path and shadow rays of live
//! lanes, counted on the GPU (finished lanes' empty rays are not counted).

use anyhow::{Context, Result};
use raypack::bvh::build::BuildConfig;
use raypack::gpu_render::GpuRenderer;
use raypack::path::PathOptions;
use raypack::render::{RenderOptions, Shading};
use raypack::{CameraOverrides, Prepared};
use serde::Serialize;

use crate::bench_cmd::{BenchArgs, kernel_spec};
use crate::bench_report::ReportHead;
use crate::common::{self, DEFAULT_SCENE};

/// One kernel's path-traced frames.
#[derive(Serialize, Debug)]
pub struct PathResult {
    pub kernel: String,
    /// Median GPU time per frame (`None` without timestamps).
    pub gpu_ms: Option<f64>,
    /// Median wall-clock time per frame, first submit to idle.
    pub wall_ms: f64,
    /// Pixel samples (paths) per second, from `gpu_ms` (else `wall_ms`).
    pub samples_per_s: f64,
    /// Rays traced per frame: camera, path and shadow rays.
    pub rays: u64,
    pub rays_per_sample: f64,
    /// `rays` per second over all bounces, from `gpu_ms` (else `wall_ms`).
    pub mrays_per_s: f64,
}

#[derive(Serialize, Debug)]
pub struct PathReport {
    #[serde(flatten)]
    pub head: ReportHead,
    pub triangles: usize,
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub max_bounces: u32,
    pub seed: u32,
    /// `GPU timestamps` or `wall clock`.
    pub timing: String,
    pub path: Vec<PathResult>,
}

pub fn run(args: &BenchArgs) -> Result<i32> {
    let spec = args.scene.as_deref().unwrap_or(DEFAULT_SCENE);
    let scene = common::load_scene(spec)?;
    let p = Prepared::new(scene, &BuildConfig::balanced());
    let ctx =
        common::gpu_context(true, false, args.adapter.as_deref())?.context("no GPU adapter")?;
    let (width, height) = args.size;
    let trace = args.precision.trace_options();
    let ropts = RenderOptions {
        width,
        height,
        shading: Shading::Path,
        path: PathOptions {
            spp: args.spp,
            max_bounces: args.max_bounces,
            ..PathOptions::default()
        },
        camera: CameraOverrides {
            fill: args.fill,
            ..Default::default()
        },
        trace,
        ..RenderOptions::default()
    };
    ropts.path.check()?;
    let bar = common::bar(args.kernel.len() as u64, "timing path-traced frames");
    let mut results = Vec::new();
    for k in &args.kernel {
        bar.set_message(k.clone());
        let config = kernel_spec(k, &ctx, args.packet_size)?.with_options(trace);
        let renderer = GpuRenderer::with_config(&ctx, &p, config)?;
        let t = renderer.time_frames(&p, &ropts, args.warmup, args.repeats)?;
        let rays = renderer
            .path_rays_traced()?
            .context("the timed frames left no ray count")?;
        let secs = t.median_gpu_ms.unwrap_or(t.median_wall_ms) / 1e3;
        let samples = f64::from(width) * f64::from(height) * f64::from(args.spp);
        results.push(PathResult {
            kernel: k.clone(),
            gpu_ms: t.median_gpu_ms,
            wall_ms: t.median_wall_ms,
            samples_per_s: samples / secs,
            rays,
            rays_per_sample: rays as f64 / samples,
            mrays_per_s: rays as f64 / secs / 1e6,
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    let report = PathReport {
        head: ReportHead::new(&ctx, &p.scene.name),
        triangles: p.tris.len(),
        width,
        height,
        spp: args.spp,
        max_bounces: args.max_bounces,
        seed: ropts.path.seed,
        timing: common::timing_name(&ctx).into(),
        path: results,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(0);
    }
    println!(
        "{} — {} triangles, {}x{} at {} spp, {} bounces at most, on {} ({})",
        report.head.scene,
        report.triangles,
        width,
        height,
        report.spp,
        report.max_bounces,
        report.head.device,
        report.timing
    );
    println!(
        "{:<22} {:>10} {:>14} {:>12} {:>11} {:>11}",
        "kernel", "ms/frame", "samples/s", "rays", "rays/sample", "Mrays/s"
    );
    for r in &report.path {
        println!(
            "{:<22} {:>10.3} {:>14.4e} {:>12} {:>11.2} {:>11.1}",
            r.kernel,
            r.gpu_ms.unwrap_or(r.wall_ms),
            r.samples_per_s,
            r.rays,
            r.rays_per_sample,
            r.mrays_per_s
        );
    }
    Ok(0)
}
