//! The viewer's tracing: the library's GPU path tracer one pass of samples per frame, into
//! per-pixel sums that stay on the GPU, or a whole eyelight, Lambert or AO image; either way
//! a buffer of [`PathPixel`]s that the present pass shows.

use anyhow::{Context, Result};
use raypack::gpu::{GpuContext, GpuScene, TraceConfig, Tracer};
use raypack::path::PathPixel;
use raypack::path::gpu::PathKernels;
use raypack::{GpuRenderer, Prepared, RenderOptions};

use super::accum::{FrameKey, Work};
use crate::render_cmd::{KernelArg, Precision, ShadingArg};

/// What the present pass reads: per-pixel sums and the factor that makes them means.
#[derive(Clone, Debug)]
pub struct Shown {
    pub pixels: wgpu::Buffer,
    pub width: u32,
    pub height: u32,
    /// 1 / samples per pixel (1 for a whole image).
    pub scale: f32,
}

/// A scene on the GPU and the kernels the viewer switches between.
#[derive(Debug)]
pub struct FrameTracer {
    ctx: GpuContext,
    prepared: Prepared,
    /// Every option but what a [`FrameKey`] sets.
    base: RenderOptions,
    scene: GpuScene,
    path: PathKernels,
    /// Traversal kernels made so far, per kernel and precision (compiling one takes a while).
    tracers: Vec<((KernelArg, Precision), Tracer)>,
    /// The shading renderer, for the kernel and precision it was made with.
    shaded: Option<((KernelArg, Precision), GpuRenderer)>,
    /// A whole shaded image, as [`PathPixel`]s.
    image: Option<wgpu::Buffer>,
}

impl FrameTracer {
    /// Uploads `prepared` to `ctx` and compiles the path tracer; `base` gives the path
    /// options (cap, bounces, seed, environment) and the AO samples.
    pub fn new(ctx: &GpuContext, prepared: Prepared, base: RenderOptions) -> Result<Self> {
        let tris = prepared.bvh.gpu_triangles(&prepared.tris);
        let scene = GpuScene::new(ctx, &prepared.bvh, &tris).context("uploading the scene")?;
        let path = PathKernels::new(ctx, &prepared).context("compiling the path tracer")?;
        Ok(Self {
            ctx: ctx.clone(),
            prepared,
            base,
            scene,
            path,
            tracers: Vec::new(),
            shaded: None,
            image: None,
        })
    }

    pub fn prepared(&self) -> &Prepared {
        &self.prepared
    }

    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// The render options of frame `key`: what `raypack render` gets from the same flags.
    pub fn options(&self, key: &FrameKey) -> RenderOptions {
        RenderOptions {
            width: key.width,
            height: key.height,
            shading: shading(key.shading),
            camera: key.camera,
            trace: key.precision.trace_options(),
            ..self.base.clone()
        }
    }

    /// Index in `tracers` of the traversal kernel for `kernel` at `precision`, compiled on
    /// first use.
    fn tracer(&mut self, kernel: KernelArg, precision: Precision) -> Result<usize> {
        let k = (kernel, precision);
        if let Some(i) = self.tracers.iter().position(|(key, _)| *key == k) {
            return Ok(i);
        }
        let config = TraceConfig::for_kernel(kernel.kernel(), &self.ctx)
            .with_options(precision.trace_options());
        let t = Tracer::new(&self.ctx, config)
            .with_context(|| format!("the {kernel:?} kernel on {}", self.ctx.name()))?;
        self.tracers.push((k, t));
        Ok(self.tracers.len() - 1)
    }

    /// Traces `work` of frame `key`. A `Samples` pass adds to the sums of the passes before
    /// it, so that after samples `0..n` they equal an `n`-sample `render`.
    pub fn trace(&mut self, key: &FrameKey, work: Work) -> Result<()> {
        let opts = self.options(key);
        match work {
            Work::Nothing => Ok(()),
            Work::Samples { first, count } => {
                let i = self.tracer(key.kernel, key.precision)?;
                let gpu = (&self.ctx, &self.scene, &self.tracers[i].1);
                self.path
                    .trace_samples(gpu, &self.prepared, &opts, (first, count))
                    .context("path tracing")?;
                Ok(())
            }
            Work::Whole => {
                let k = (key.kernel, key.precision);
                if self.shaded.as_ref().is_none_or(|(made, _)| *made != k) {
                    let r = GpuRenderer::new(
                        &self.ctx,
                        &self.prepared,
                        key.kernel.kernel(),
                        key.precision.trace_options(),
                    )
                    .context("making the shading renderer")?;
                    self.shaded = Some((k, r));
                }
                let Some((_, r)) = &self.shaded else {
                    unreachable!("made above")
                };
                let img = r.render(&self.prepared, &opts).context("shading")?;
                let pixels: Vec<PathPixel> = img
                    .color
                    .iter()
                    .map(|&color| PathPixel {
                        color,
                        ..Default::default()
                    })
                    .collect();
                let bytes: &[u8] = bytemuck::cast_slice(&pixels);
                let fits = self
                    .image
                    .as_ref()
                    .is_some_and(|b| b.size() == bytes.len() as u64);
                if !fits {
                    self.image = Some(self.ctx.device().create_buffer(&wgpu::BufferDescriptor {
                        label: Some("raypack view image"),
                        size: bytes.len() as u64,
                        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    }));
                }
                if let Some(b) = &self.image {
                    self.ctx.queue().write_buffer(b, 0, bytes);
                }
                Ok(())
            }
        }
    }

    /// What to show for frame `key` after `spp` samples (`None` before the first trace).
    pub fn shown(&self, key: &FrameKey, spp: u32) -> Option<Shown> {
        let (pixels, scale) = match key.shading {
            ShadingArg::Path => (self.path.sums()?, 1.0 / spp.max(1) as f32),
            _ => (self.image.clone()?, 1.0),
        };
        Some(Shown {
            pixels,
            width: key.width,
            height: key.height,
            scale,
        })
    }
}

/// The library's shading of a `--shading` value.
pub fn shading(s: ShadingArg) -> raypack::Shading {
    match s {
        ShadingArg::Path => raypack::Shading::Path,
        ShadingArg::Eyelight => raypack::Shading::EyeLight,
        ShadingArg::Lambert => raypack::Shading::Lambert,
        ShadingArg::Ao => raypack::Shading::Ao,
    }
}
