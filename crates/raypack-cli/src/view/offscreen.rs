//! `raypack view --offscreen`: the viewer's frame loop (trace one pass, present) into an
//! offscreen texture instead of a window, for machines without a window system; prints the
//! frame rate. Every frame waits for the GPU, as a frame on screen does before the next.

use std::time::Instant;

use anyhow::Result;
use raypack::gpu::{ContextOptions, GpuContext};

use super::ViewArgs;
use super::accum::millions;
use super::present::{self, Readback};
use super::state::{Viewer, prepare};

/// The target's format: linear 8-bit, so the present pass encodes sRGB as on most surfaces.
const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

pub fn run(args: &ViewArgs) -> Result<i32> {
    let frames = args.frames.unwrap_or(1);
    let prepared = prepare(args)?;
    let ctx = GpuContext::new(&ContextOptions {
        adapter: args.adapter.clone(),
        require_hardware: false,
    })?;
    let tris = prepared.tris.len();
    let mut viewer = Viewer::new(&ctx, prepared, args, FORMAT)?;
    let size = args.size();
    let target = present::offscreen_texture(ctx.device(), FORMAT, size);
    let view = target.create_view(&Default::default());
    let bar = crate::common::bar(frames, "frames");
    let mut times = Vec::with_capacity(frames as usize);
    let mut rays = 0u64;
    let t_all = Instant::now();
    for i in 0..frames {
        let t0 = Instant::now();
        if viewer.acc.idle() {
            viewer.acc.restart();
        }
        rays += viewer.advance(size)?;
        let mut enc = ctx.device().create_command_encoder(&Default::default());
        viewer.draw(&mut enc, &view, size);
        let shot = (i + 1 == frames && args.screenshot.is_some())
            .then(|| Readback::record(ctx.device(), &mut enc, &target));
        ctx.queue().submit([enc.finish()]);
        ctx.wait()?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        if let Some(r) = shot {
            let path = viewer.screenshot_path();
            viewer.save(&r, &path)?;
        }
        bar.inc(1);
    }
    let total = t_all.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let median = crate::common::median(times);
    println!(
        "{}: {tris} triangles, {}x{} offscreen on {}, {}: {frames} frames in {:.2} s, \
         median {median:.2} ms ({:.1} FPS), {:.1} FPS overall, {} Mrays/s (camera rays), {} spp at the end",
        viewer.tracer.prepared().scene.name,
        size.0,
        size.1,
        ctx.name(),
        viewer.settings.describe(),
        total,
        1e3 / median,
        frames as f64 / total,
        millions(rays as f64 / total / 1e6),
        viewer.acc.spp(),
    );
    println!("{}", viewer.render_command(size));
    Ok(0)
}
