//! One frame on the GPU: the per-image buffers, the shading passes around the traversal, and
//! the read-back of the pixels into an [`Image`].

use rayon::prelude::*;
use raypack_gpu::Query;
use wgpu::util::DeviceExt as _;

use super::GpuRenderer;
use super::data::{GpuPixel, ShadeParams};
use super::timing::timestamp_pass;
use crate::Error;
use crate::camera::PinholeCamera;
use crate::output::Image;
use crate::render::{AO_RADIUS, Prepared, RenderOptions, Shading, ShadingLight};
use crate::shade_compose::{SHADE_AO, SHADE_EYELIGHT, SHADE_LAMBERT, SHADE_WG_SIZE};

/// The buffers of one image size: hits, secondary rays, occlusion bits, open-sample counts and
/// the resolved pixels.
#[derive(Debug)]
pub(super) struct FrameBuffers {
    count: u64,
    hits: wgpu::Buffer,
    secondary: wgpu::Buffer,
    bits: wgpu::Buffer,
    open: wgpu::Buffer,
    image: wgpu::Buffer,
    /// `MAP_READ` copy of `image`, kept across frames (no staging buffer per read-back).
    readback: wgpu::Buffer,
}

impl FrameBuffers {
    fn new(device: &wgpu::Device, n: u64) -> Self {
        let buffer = |label: &str, size: u64| super::storage_buffer(device, label, size);
        Self {
            count: n,
            hits: buffer("raypack hits", n * 16),
            secondary: buffer("raypack secondary rays", n * 32),
            bits: buffer("raypack occlusion bits", n.div_ceil(32) * 4),
            open: buffer("raypack open counts", n * 4),
            image: buffer("raypack pixels", n * 32),
            readback: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("raypack pixels read-back"),
                size: (n * 32).max(16),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
        }
    }
}

impl GpuRenderer {
    fn dispatch(
        &self,
        enc: &mut wgpu::CommandEncoder,
        pipe: &wgpu::ComputePipeline,
        bg: &wgpu::BindGroup,
        n: u32,
    ) {
        let groups = n.div_ceil(SHADE_WG_SIZE);
        let max = self
            .ctx
            .device()
            .limits()
            .max_compute_workgroups_per_dimension;
        let (gx, gy) = if groups <= max {
            (groups, 1)
        } else {
            (max, groups.div_ceil(max))
        };
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("raypack shade"),
            timestamp_writes: None,
        });
        pass.set_pipeline(pipe);
        pass.set_bind_group(0, bg, &[]);
        pass.dispatch_workgroups(gx, gy, 1);
    }

    fn bind(
        &self,
        pipe: &wgpu::ComputePipeline,
        entries: &[(u32, &wgpu::Buffer)],
    ) -> wgpu::BindGroup {
        super::bind_buffers(self.ctx.device(), pipe, "raypack shade", entries)
    }

    /// Renders one frame and reads it back.
    ///
    /// The pixels are copied into a read-back buffer kept with the frame buffers, mapped, and
    /// converted into the [`Image`] straight from the mapped memory in parallel (rayon): no
    /// staging buffer per frame and no intermediate copies of the 32 bytes/pixel.
    pub fn render(&self, p: &Prepared, opts: &RenderOptions) -> Result<Image, Error> {
        self.render_rows(p, opts, 0..opts.height)
    }

    /// Renders image rows `rows` of the frame `opts` describes and reads them back: an image
    /// of `rows.len()` rows equal to those rows of [`render`](Self::render)'s (same rays, same
    /// per-pixel seeds; see [`crate::tile`]).
    pub fn render_rows(
        &self,
        p: &Prepared,
        opts: &RenderOptions,
        rows: std::ops::Range<u32>,
    ) -> Result<Image, Error> {
        if opts.shading == Shading::Path {
            return self.render_path(p, opts, rows, &|_, _| {});
        }
        let height = rows.len() as u32;
        self.run_band(p, opts, rows, None)?;
        let cache = self
            .frame
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let Some(FrameBuffers {
            count: n64,
            image: pixels,
            readback,
            ..
        }) = cache.as_ref()
        else {
            unreachable!("run_frame made the buffers")
        };
        let bytes = *n64 * 32;
        let mut image = Image {
            width: opts.width,
            height,
            color: Vec::new(),
            depth: Vec::new(),
            normal: Vec::new(),
            albedo: Vec::new(),
        };
        if bytes > 0 {
            let mut enc = self
                .ctx
                .device()
                .create_command_encoder(&Default::default());
            enc.copy_buffer_to_buffer(pixels, 0, readback, 0, bytes);
            self.ctx.queue().submit([enc.finish()]);
            let slice = readback.slice(..bytes);
            let (tx, rx) = std::sync::mpsc::channel();
            slice.map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
            self.ctx.wait()?;
            let mapped = rx
                .recv()
                .map_err(|e| raypack_gpu::GpuError::Readback {
                    reason: e.to_string(),
                })?
                .map_err(|e| raypack_gpu::GpuError::Readback {
                    reason: e.to_string(),
                });
            if let Err(e) = mapped {
                return Err(e.into());
            }
            let mut convert = || -> Result<(), Error> {
                let view =
                    slice
                        .get_mapped_range()
                        .map_err(|e| raypack_gpu::GpuError::Readback {
                            reason: e.to_string(),
                        })?;
                // Mapped memory is only 16-byte aligned by contract: read unaligned-safe.
                let px: &[GpuPixel] = match bytemuck::try_cast_slice(&view) {
                    Ok(px) => px,
                    Err(_) => {
                        let owned: Vec<GpuPixel> = bytemuck::pod_collect_to_vec(&view);
                        fill_image(&mut image, &owned);
                        return Ok(());
                    }
                };
                fill_image(&mut image, px);
                Ok(())
            };
            let r = convert();
            readback.unmap();
            r?;
        }
        self.tracer.check_status(&self.scene)?;
        Ok(image)
    }

    /// Path-traces rows `rows` of the frame ([`crate::path`]), calling `progress` after each
    /// pass.
    pub fn render_path(
        &self,
        p: &Prepared,
        opts: &RenderOptions,
        rows: std::ops::Range<u32>,
        progress: crate::path::Progress<'_>,
    ) -> Result<Image, Error> {
        let gpu = (&self.ctx, &self.scene, &self.tracer);
        self.path.render_rows(gpu, p, opts, rows, progress)
    }

    /// Renders one frame and waits for the GPU to finish it, without reading the pixels back
    /// (what `raypack animate --no-write` times): the same passes as [`render`](Self::render),
    /// and the same kernel status check.
    pub fn render_no_readback(&self, p: &Prepared, opts: &RenderOptions) -> Result<(), Error> {
        self.run_frame(p, opts, None)?;
        // The status read-back waits for the frame's submit to finish.
        self.tracer.check_status(&self.scene)?;
        Ok(())
    }

    /// Records and submits every pass of one frame (primary rays, per sample: secondary rays,
    /// their any-hit trace and accumulation, then the resolve); the pixels stay in the cached
    /// frame buffers. `timestamps`: a two-entry query set written before the first pass and
    /// after the last.
    pub(super) fn run_frame(
        &self,
        p: &Prepared,
        opts: &RenderOptions,
        timestamps: Option<&wgpu::QuerySet>,
    ) -> Result<(), Error> {
        self.run_band(p, opts, 0..opts.height, timestamps)
    }

    /// [`run_frame`](Self::run_frame) for image rows `rows` only.
    fn run_band(
        &self,
        p: &Prepared,
        opts: &RenderOptions,
        rows: std::ops::Range<u32>,
        timestamps: Option<&wgpu::QuerySet>,
    ) -> Result<(), Error> {
        opts.check()?;
        crate::tile::check_rows(&rows, opts.height)?;
        let device = self.ctx.device();
        let queue = self.ctx.queue();
        let cam = PinholeCamera::for_prepared(p, &opts.camera);
        let camera = cam
            .params(opts.width, opts.height)
            .band(rows.start, rows.len() as u32);
        let n = u32::try_from(camera.pixel_count())
            .map_err(|_| Error::InvalidOption("image has more than 2^32 pixels".into()))?;
        let light = ShadingLight::for_scene(p, &cam);
        let (mode, samples) = match opts.shading {
            Shading::EyeLight => (SHADE_EYELIGHT, 0),
            Shading::Lambert => (SHADE_LAMBERT, 1),
            Shading::Ao => (SHADE_AO, opts.ao_samples),
            Shading::Path => {
                let gpu = (&self.ctx, &self.scene, &self.tracer);
                return self.path.trace_rows(gpu, p, opts, rows, timestamps);
            }
        };
        let params = ShadeParams {
            light_pos: light.position.to_array(),
            mode,
            light_color: light.color.to_array(),
            directional: u32::from(light.directional),
            ao_len: AO_RADIUS * p.diagonal(),
            sample: 0,
            samples: samples.max(1),
            ..Default::default()
        };
        let n64 = u64::from(n);
        // Per-image buffers are kept from frame to frame and remade only when the size changes.
        let mut cache = self
            .frame
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if cache.as_ref().is_none_or(|f| f.count != n64) {
            *cache = Some(FrameBuffers::new(device, n64));
        }
        let Some(FrameBuffers {
            hits,
            secondary,
            bits,
            open,
            image: pixels,
            ..
        }) = cache.as_ref()
        else {
            unreachable!("filled above")
        };
        let cam_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("raypack shade camera"),
            contents: bytemuck::bytes_of(&camera),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let par_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("raypack shade params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let mut shared: Vec<(u32, &wgpu::Buffer)> = vec![
            (0, &cam_buf),
            (1, &par_buf),
            (2, hits),
            (3, &self.shade_tris),
            (4, &self.materials),
        ];
        if let Some((idx, nrm)) = &self.normals {
            shared.push((9, idx));
            shared.push((10, nrm));
        }
        let rays_bg = self.bind(
            &self.rays_pipe,
            &[shared.as_slice(), &[(5, secondary)]].concat(),
        );
        let acc_bg = self.bind(
            &self.accumulate_pipe,
            &[(0, &cam_buf), (1, &par_buf), (6, bits), (7, open)],
        );
        let res_bg = self.bind(
            &self.resolve_pipe,
            &[shared.as_slice(), &[(7, open), (8, pixels)]].concat(),
        );

        // The whole frame is one command buffer (one submit): primary rays, then per sample the
        // secondary rays, their any-hit trace and accumulation, then the resolve. Each sample's
        // uniform is copied in from a buffer holding all of them, in order with the passes.
        let per_sample: Vec<ShadeParams> = (0..samples.max(1))
            .map(|k| ShadeParams {
                sample: k,
                ..params
            })
            .collect();
        let all_params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("raypack shade params per sample"),
            contents: bytemuck::cast_slice(&per_sample),
            usage: wgpu::BufferUsages::COPY_SRC,
        });
        let psize = size_of::<ShadeParams>() as u64;
        let mut enc = device.create_command_encoder(&Default::default());
        if let Some(qs) = timestamps {
            timestamp_pass(&mut enc, qs, 0);
        }
        self.tracer
            .trace_camera(&self.scene, &camera, Query::Closest, hits, &mut enc)?;
        for k in 0..samples {
            enc.copy_buffer_to_buffer(&all_params, u64::from(k) * psize, &par_buf, 0, psize);
            self.dispatch(&mut enc, &self.rays_pipe, &rays_bg, n);
            self.tracer
                .occluded_buffers(&self.scene, secondary, bits, n, &mut enc)?;
            self.dispatch(&mut enc, &self.accumulate_pipe, &acc_bg, n);
        }
        self.dispatch(&mut enc, &self.resolve_pipe, &res_bg, n);
        if let Some(qs) = timestamps {
            timestamp_pass(&mut enc, qs, 1);
        }
        queue.submit([enc.finish()]);
        Ok(())
    }
}

/// Colour, depth and normal of every pixel from the read-back `px`, in parallel.
fn fill_image(image: &mut Image, px: &[GpuPixel]) {
    let ((color, depth), normal): ((Vec<_>, Vec<_>), Vec<_>) = px
        .par_iter()
        .map(|q| ((q.color, q.depth), q.normal))
        .unzip();
    image.color = color;
    image.depth = depth;
    image.normal = normal;
}
