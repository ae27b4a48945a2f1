//! The GPU renderer: camera rays traced by `raypack_gpu` (single-ray or packet kernel), then
//! the shading stages of `shaders/shade.wgsl` — secondary rays (shadow or AO) generated on the
//! GPU, traced with the any-hit kernel on buffers that never leave the GPU, accumulated, and
//! resolved to colour, depth and normal. Only the final pixels are read back.
//!
//! It mirrors [`crate::render::render_cpu`] stage for stage, and the GPU images are tested
//! against the CPU ones.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use rayon::prelude::*;
use raypack_bvh::{GpuTriangle, INVALID_PRIM};
use raypack_gpu::{GpuContext, GpuScene, TraceOptions};
use raypack_gpu::{Kernel, Query, TraceConfig, Tracer, write_buffer_par};
use wgpu::util::DeviceExt as _;

use crate::Error;
use crate::camera::PinholeCamera;
use crate::output::Image;
use crate::render::{
    AMBIENT, AO_RADIUS, BACKGROUND, DEFAULT_ALBEDO, Prepared, RenderOptions, Shading, ShadingLight,
};
use crate::shade_compose::{
    self, SHADE_AO, SHADE_EYELIGHT, SHADE_LAMBERT, SHADE_WG_SIZE, ShadeConstants,
};

/// Uniform of the shading kernels. `repr(C)`, `Pod`, 64 bytes. WGSL twin: `ShadeParams` in
/// `shaders/shade.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ShadeParams {
    pub light_pos: [f32; 3],
    pub mode: u32,
    pub light_color: [f32; 3],
    pub directional: u32,
    pub ao_len: f32,
    pub sample: u32,
    pub samples: u32,
    pub pad0: u32,
    pub pad1: [u32; 4],
}
const _: () = assert!(size_of::<ShadeParams>() == 64);

/// Per-triangle shading data in the scene's original order: the unit geometric normal and
/// the material index. `repr(C)`, `Pod`, 16 bytes. WGSL twin: `ShadeTri`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ShadeTri {
    pub ng: [f32; 3],
    pub material: u32,
}
const _: () = assert!(size_of::<ShadeTri>() == 16);

/// A material as the shading kernels read it. `repr(C)`, `Pod`, 32 bytes. WGSL twin: `Material`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuMaterial {
    pub base_color: [f32; 4],
    pub emission: [f32; 4],
}
const _: () = assert!(size_of::<GpuMaterial>() == 32);

/// One rendered pixel as read back. `repr(C)`, `Pod`, 32 bytes. WGSL twin: `Pixel`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuPixel {
    pub color: [f32; 3],
    pub depth: f32,
    pub normal: [f32; 3],
    pub pad: f32,
}
const _: () = assert!(size_of::<GpuPixel>() == 32);

/// The constants the shading WGSL is composed with, from their Rust homes.
pub fn shade_constants() -> ShadeConstants {
    ShadeConstants {
        invalid_prim: INVALID_PRIM,
        ambient: AMBIENT,
        background: BACKGROUND,
        offset_origin: raypack_bvh::OFFSET_ORIGIN,
        offset_float_scale: raypack_bvh::OFFSET_FLOAT_SCALE,
        offset_int_scale: raypack_bvh::OFFSET_INT_SCALE,
    }
}

/// Per-triangle shading data (unit geometric normal, material index): the same values the CPU
/// renderer computes in [`crate::render::surface`]. Computed in parallel (rayon).
pub fn shade_tris(p: &Prepared) -> Vec<ShadeTri> {
    let mut v = Vec::new();
    shade_tris_into(p, &mut v);
    v
}

/// [`shade_tris`] into `out` (its allocation reused: `collect_into_vec`), for per-frame updates.
pub fn shade_tris_into(p: &Prepared, out: &mut Vec<ShadeTri>) {
    let st = ShadeTriFn::new(p);
    p.tris
        .par_iter()
        .enumerate()
        .map(|(i, t)| st.get(i, t))
        .collect_into_vec(out);
}

/// Computes one triangle's [`ShadeTri`] (shared by [`shade_tris_into`] and the in-place
/// upload of [`GpuRenderer::update`], so both give the same bits).
struct ShadeTriFn<'a> {
    nmat: usize,
    ids: Option<&'a [u32]>,
}

impl<'a> ShadeTriFn<'a> {
    fn new(p: &'a Prepared) -> Self {
        let nmat = p.scene.materials.len();
        Self {
            nmat,
            ids: p.scene.material_ids.as_deref().filter(|_| nmat > 0),
        }
    }

    #[inline]
    fn get(&self, i: usize, [v0, v1, v2]: &[Vec3; 3]) -> ShadeTri {
        ShadeTri {
            ng: (*v1 - *v0).cross(*v2 - *v0).normalize_or_zero().to_array(),
            material: self.ids.map_or(0, |ids| ids[i].min(self.nmat as u32 - 1)),
        }
    }
}

/// Vertex normals as the shading kernels read them (`vec4` each, w = 0), in parallel into `out`.
fn normals_into(n: &[Vec3], out: &mut Vec<[f32; 4]>) {
    n.par_iter()
        .map(|v| [v.x, v.y, v.z, 0.0])
        .collect_into_vec(out);
}

/// Bytes one task of [`write_buffer_fill_par`] computes and copies (a multiple of every
/// element size it is used with: 16 bytes).
const PAR_FILL_BLOCK: usize = 1 << 16;

/// Writes `count` elements of `T` into `buf` from offset 0, element `k` being what `fill`
/// puts at `out[k - start]` in `fill(start, out)`: the elements are computed block by block
/// on the rayon pool straight into wgpu's staging memory (`queue.write_buffer_with`), through a
/// 64 KiB scratch block per task that stays in cache — no frame-sized intermediate array and
/// no second pass over one. `size_of::<T>()` must divide 64 KiB (checked; otherwise the
/// elements go through one array and [`write_buffer_par`]).
fn write_buffer_fill_par<T: Pod + Send>(
    queue: &wgpu::Queue,
    buf: &wgpu::Buffer,
    count: usize,
    fill: impl Fn(usize, &mut [T]) + Sync,
) {
    let elem = size_of::<T>();
    let bytes = count * elem;
    let size = match wgpu::BufferSize::new(bytes as u64) {
        Some(s) if elem > 0 && PAR_FILL_BLOCK.is_multiple_of(elem) => s,
        _ => {
            let mut v = vec![T::zeroed(); count];
            fill(0, &mut v);
            write_buffer_par(queue, buf, bytemuck::cast_slice(&v));
            return;
        }
    };
    // `None`: wgpu reported a validation error already (as write_buffer would).
    let Some(mut view) = queue.write_buffer_with(buf, 0, size) else {
        return;
    };
    let per = PAR_FILL_BLOCK / elem;
    let (blocks, mut tail) = view.slice(..).into_chunks::<PAR_FILL_BLOCK>();
    let blocks: Vec<_> = blocks.into_iter().enumerate().collect();
    blocks.into_par_iter().for_each_init(
        || vec![T::zeroed(); per],
        |scratch, (b, dst)| {
            fill(b * per, scratch);
            let mut dst: wgpu::WriteOnly<'_, [u8]> = dst.into();
            dst.copy_from_slice(bytemuck::cast_slice(scratch));
        },
    );
    let start = bytes / PAR_FILL_BLOCK * per;
    let mut rest = vec![T::zeroed(); count - start];
    fill(start, &mut rest);
    tail.copy_from_slice(bytemuck::cast_slice(&rest));
}

/// The material table (one default material when the scene has none).
pub fn gpu_materials(p: &Prepared) -> Vec<GpuMaterial> {
    let four = |v: Vec3| [v.x, v.y, v.z, 0.0];
    if p.scene.materials.is_empty() || p.scene.material_ids.is_none() {
        return vec![GpuMaterial {
            base_color: four(Vec3::splat(DEFAULT_ALBEDO)),
            emission: [0.0; 4],
        }];
    }
    p.scene
        .materials
        .iter()
        .map(|m| GpuMaterial {
            base_color: four(m.base_color),
            emission: four(m.emission),
        })
        .collect()
}

/// A scene on the GPU with everything needed to render frames of it; buffers and pipelines
/// are reused from frame to frame.
#[derive(Debug)]
pub struct GpuRenderer {
    ctx: GpuContext,
    pub scene: GpuScene,
    tracer: Tracer,
    shade_tris: wgpu::Buffer,
    materials: wgpu::Buffer,
    normals: Option<(wgpu::Buffer, wgpu::Buffer)>,
    rays_pipe: wgpu::ComputePipeline,
    accumulate_pipe: wgpu::ComputePipeline,
    resolve_pipe: wgpu::ComputePipeline,
    frame: std::sync::Mutex<Option<FrameBuffers>>,
    /// Reused CPU-side arrays of [`GpuRenderer::update`] for the cases that recreate buffers
    /// (the in-place path writes straight into staging memory): shading data, vertex normals.
    scratch_shade: Vec<ShadeTri>,
    scratch_normals: Vec<[f32; 4]>,
}

/// The buffers of one image size: hits, secondary rays, occlusion bits, open-sample counts and
/// the resolved pixels.
#[derive(Debug)]
struct FrameBuffers {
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
        let usage = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST;
        let buffer = |label: &str, size: u64| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16),
                usage,
                mapped_at_creation: false,
            })
        };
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

fn storage_init(device: &wgpu::Device, label: &str, bytes: &[u8]) -> wgpu::Buffer {
    // A zero-length storage binding is invalid; bind at least 16 bytes.
    let padded;
    let contents = if bytes.len() < 16 {
        padded = [bytes, &[0u8; 16][..16 - bytes.len()]].concat();
        &padded[..]
    } else {
        bytes
    };
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
    })
}

impl GpuRenderer {
    /// Uploads the scene (BVH, leaf-ordered triangles, shading data) and compiles the kernels.
    pub fn new(
        ctx: &GpuContext,
        p: &Prepared,
        kernel: Kernel,
        options: TraceOptions,
    ) -> Result<Self, Error> {
        Self::with_config(
            ctx,
            p,
            TraceConfig::for_kernel(kernel, ctx).with_options(options),
        )
    }

    /// As [`GpuRenderer::new`] with a full traversal configuration (tuning knobs included).
    pub fn with_config(ctx: &GpuContext, p: &Prepared, config: TraceConfig) -> Result<Self, Error> {
        let gpu_tris = p.bvh.gpu_triangles(&p.tris);
        // The 4-wide kernel reads the collapsed tree (static scenes: updates refuse it).
        let scene = if config.kernel == Kernel::Wide {
            let wide = raypack_bvh::WideBvh::from_binary(&p.bvh);
            GpuScene::new_wide(ctx, &wide, &gpu_tris, &raypack_gpu::SceneOptions::default())?
        } else {
            GpuScene::new(ctx, &p.bvh, &gpu_tris)?
        };
        let tracer = Tracer::new(ctx, config)?;
        let device = ctx.device();
        let smooth = p.scene.normals.is_some();
        let shade_tris = storage_init(
            device,
            "raypack shade tris",
            bytemuck::cast_slice(&shade_tris(p)),
        );
        let materials = storage_init(
            device,
            "raypack materials",
            bytemuck::cast_slice(&gpu_materials(p)),
        );
        let normals = p.scene.normals.as_ref().map(|n| {
            let idx: Vec<u32> = p.scene.indices.iter().flatten().copied().collect();
            let nrm: Vec<[f32; 4]> = n.iter().map(|v| [v.x, v.y, v.z, 0.0]).collect();
            (
                storage_init(device, "raypack indices", bytemuck::cast_slice(&idx)),
                storage_init(device, "raypack vertex normals", bytemuck::cast_slice(&nrm)),
            )
        });
        let src = shade_compose::compose_shade(&shade_constants(), smooth);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("raypack shade"),
            source: wgpu::ShaderSource::Wgsl(src.into()),
        });
        let pipe = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        Ok(Self {
            ctx: ctx.clone(),
            scene,
            tracer,
            shade_tris,
            materials,
            normals,
            rays_pipe: pipe("shade_rays"),
            accumulate_pipe: pipe("shade_accumulate"),
            resolve_pipe: pipe("shade_resolve"),
            frame: std::sync::Mutex::new(None),
            scratch_shade: Vec::new(),
            scratch_normals: Vec::new(),
        })
    }

    /// Brings the GPU copy up to date after `p`'s triangles moved and its tree was refitted or
    /// rebuilt (same scene topology: same triangles, indices and materials; new positions,
    /// normals and BVH). The BVH and leaf-ordered triangles go through
    /// [`GpuScene::update`] (in place unless a buffer must grow); the per-triangle shading data
    /// ([`ShadeTri`]: geometric normals change under animation) and the vertex normals are
    /// rewritten in place with `queue.write_buffer`. Materials and vertex indices do not
    /// change and are not uploaded. No pipeline is rebuilt; the shading bind groups are made
    /// per frame by [`render`](Self::render) anyway, so recreated buffers need nothing else.
    ///
    /// A changed triangle or vertex count recreates the shading buffers too (and the index
    /// buffer); the returned [`raypack_gpu::SceneUpdate`] is `Recreated` if anything was.
    pub fn update(&mut self, p: &Prepared) -> Result<raypack_gpu::SceneUpdate, Error> {
        use raypack_gpu::SceneUpdate;
        let t0 = std::time::Instant::now();
        // Leaf-ordered triangles, in parallel into the reused array (`Bvh::gpu_triangles`).
        let tris = &p.tris;
        let n_tris = tris.len();
        if let Some(&bad) = p
            .bvh
            .prim_indices
            .par_iter()
            .find_any(|&&i| i as usize >= n_tris)
        {
            return Err(Error::InvalidOption(format!(
                "GpuRenderer::update: the tree references triangle {bad} of {n_tris}"
            )));
        }
        let t_leaf = t0.elapsed();
        // Leaf-ordered triangles (as `Bvh::gpu_triangles`) computed straight into the staging
        // memory by `GpuScene::update_filled`, block by block on several threads.
        let prims = &p.bvh.prim_indices[..];
        let fill = |start: usize, out: &mut [GpuTriangle]| {
            for (o, &i) in out.iter_mut().zip(&prims[start..]) {
                *o = GpuTriangle::new(&tris[i as usize], i);
            }
        };
        let mut kind = self
            .scene
            .update_filled(&self.ctx, &p.bvh, prims.len(), &fill)?;
        let t_scene = t0.elapsed();
        let device = self.ctx.device();
        let queue = self.ctx.queue();
        let st_len = (p.tris.len() * size_of::<ShadeTri>()) as u64;
        if st_len == self.shade_tris.size() {
            // Computed straight into the staging memory.
            let st = ShadeTriFn::new(p);
            write_buffer_fill_par(queue, &self.shade_tris, p.tris.len(), |start, out| {
                for (k, o) in out.iter_mut().enumerate() {
                    *o = st.get(start + k, &p.tris[start + k]);
                }
            });
        } else if st_len < 16 && self.shade_tris.size() == 16 {
            shade_tris_into(p, &mut self.scratch_shade);
            write_buffer_par(
                queue,
                &self.shade_tris,
                bytemuck::cast_slice(&self.scratch_shade),
            );
        } else {
            shade_tris_into(p, &mut self.scratch_shade);
            let st_bytes: &[u8] = bytemuck::cast_slice(&self.scratch_shade);
            self.shade_tris = storage_init(device, "raypack shade tris", st_bytes);
            kind = SceneUpdate::Recreated;
        }
        let t_shade = t0.elapsed();
        match (&p.scene.normals, &mut self.normals) {
            (Some(n), Some((idx, nrm))) if (n.len() * 16) as u64 == nrm.size() => {
                // Converted straight into the staging memory (as `normals_into`).
                write_buffer_fill_par(queue, nrm, n.len(), |start, out: &mut [[f32; 4]]| {
                    for (o, v) in out.iter_mut().zip(&n[start..]) {
                        *o = [v.x, v.y, v.z, 0.0];
                    }
                });
                let nidx = (p.scene.indices.len() * 12) as u64;
                if nidx != idx.size() && !(nidx < 16 && idx.size() == 16) {
                    let i: Vec<u32> = p.scene.indices.iter().flatten().copied().collect();
                    *idx = storage_init(device, "raypack indices", bytemuck::cast_slice(&i));
                    kind = SceneUpdate::Recreated;
                }
            }
            (Some(n), Some(pair)) => {
                let i: Vec<u32> = p.scene.indices.iter().flatten().copied().collect();
                normals_into(n, &mut self.scratch_normals);
                *pair = (
                    storage_init(device, "raypack indices", bytemuck::cast_slice(&i)),
                    storage_init(
                        device,
                        "raypack vertex normals",
                        bytemuck::cast_slice(&self.scratch_normals),
                    ),
                );
                kind = SceneUpdate::Recreated;
            }
            (None, None) => {}
            // The shading pipelines are composed with or without smooth normals.
            _ => {
                return Err(Error::InvalidOption(
                    "GpuRenderer::update: the scene gained or lost vertex normals; \
                     make a new renderer"
                        .into(),
                ));
            }
        }
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        log::debug!(
            "GpuRenderer::update: index check {:.2} ms, BVH + leaf-ordered triangles {:.2} ms, \
             shade tris {:.2} ms, normals {:.2} ms",
            ms(t_leaf),
            ms(t_scene - t_leaf),
            ms(t_shade - t_scene),
            ms(t0.elapsed() - t_shade)
        );
        Ok(kind)
    }

    /// GPU bytes of the scene: BVH + triangles + shading data (normals only when present).
    pub fn bytes(&self) -> u64 {
        self.scene.bytes()
            + self.shade_tris.size()
            + self.materials.size()
            + self
                .normals
                .as_ref()
                .map_or(0, |(a, b)| a.size() + b.size())
    }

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
        let entries: Vec<wgpu::BindGroupEntry<'_>> = entries
            .iter()
            .map(|(b, buf)| wgpu::BindGroupEntry {
                binding: *b,
                resource: buf.as_entire_binding(),
            })
            .collect();
        self.ctx
            .device()
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("raypack shade"),
                layout: &pipe.get_bind_group_layout(0),
                entries: &entries,
            })
    }

    /// Renders one frame and reads it back.
    ///
    /// The pixels are copied into a read-back buffer kept with the frame buffers, mapped, and
    /// converted into the [`Image`] straight from the mapped memory in parallel (rayon): no
    /// staging buffer per frame and no intermediate copies of the 32 bytes/pixel.
    pub fn render(&self, p: &Prepared, opts: &RenderOptions) -> Result<Image, Error> {
        self.run_frame(p, opts, None)?;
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
            height: opts.height,
            color: Vec::new(),
            depth: Vec::new(),
            normal: Vec::new(),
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
    fn run_frame(
        &self,
        p: &Prepared,
        opts: &RenderOptions,
        timestamps: Option<&wgpu::QuerySet>,
    ) -> Result<(), Error> {
        if opts.width == 0 || opts.height == 0 {
            return Err(Error::InvalidOption(
                "image size must be at least 1x1".into(),
            ));
        }
        if opts.shading == Shading::Ao && opts.ao_samples == 0 {
            return Err(Error::InvalidOption(
                "--ao-samples must be at least 1".into(),
            ));
        }
        let device = self.ctx.device();
        let queue = self.ctx.queue();
        let cam = PinholeCamera::for_prepared(p, &opts.camera);
        let camera = cam.params(opts.width, opts.height);
        let n = u32::try_from(camera.pixel_count())
            .map_err(|_| Error::InvalidOption("image has more than 2^32 pixels".into()))?;
        let light = ShadingLight::for_scene(p, &cam);
        let (mode, samples) = match opts.shading {
            Shading::EyeLight => (SHADE_EYELIGHT, 0),
            Shading::Lambert => (SHADE_LAMBERT, 1),
            Shading::Ao => (SHADE_AO, opts.ao_samples),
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

    /// Times whole frames on the GPU (timestamps before the first pass and after the last; no
    /// read-back): `warmup` frames, then the median of `repeats`. Also the wall-clock time of
    /// each frame from its first submit to the GPU going idle (CPU recording included).
    pub fn time_frames(
        &self,
        p: &Prepared,
        opts: &RenderOptions,
        warmup: u32,
        repeats: u32,
    ) -> Result<FrameTiming, Error> {
        let device = self.ctx.device();
        let ts = self.ctx.has_timestamps();
        let query_set = ts.then(|| {
            device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("raypack frame timing"),
                ty: wgpu::QueryType::Timestamp,
                count: 2,
            })
        });
        let resolve = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("raypack frame timing resolve"),
            size: 16,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let period_ns = f64::from(self.ctx.queue().get_timestamp_period());
        let mut gpu_ms = Vec::new();
        let mut wall_ms = Vec::new();
        // Warm up for `warmup` frames and at least WARMUP_MIN (clocks ramp up from idle).
        let warm_start = std::time::Instant::now();
        let mut warm = 0u32;
        while warm < warmup || (warm < 10_000 && warm_start.elapsed() < raypack_gpu::WARMUP_MIN) {
            self.run_frame(p, opts, None)?;
            self.ctx.wait()?;
            warm += 1;
        }
        for i in warmup..warmup + repeats.max(1) {
            let t0 = std::time::Instant::now();
            self.run_frame(p, opts, query_set.as_ref())?;
            if let Some(qs) = &query_set {
                let mut enc = device.create_command_encoder(&Default::default());
                enc.resolve_query_set(qs, 0..2, &resolve, 0);
                self.ctx.queue().submit([enc.finish()]);
            }
            self.ctx.wait()?;
            let wall = t0.elapsed().as_secs_f64() * 1e3;
            if i < warmup {
                continue;
            }
            wall_ms.push(wall);
            if ts {
                let t: Vec<u64> =
                    bytemuck::pod_collect_to_vec(&self.ctx.read_buffer(&resolve, 16)?);
                gpu_ms.push(t[1].saturating_sub(t[0]) as f64 * period_ns / 1e6);
            }
        }
        self.tracer.check_status(&self.scene)?;
        Ok(FrameTiming {
            median_gpu_ms: (!gpu_ms.is_empty()).then(|| median(&gpu_ms)),
            median_wall_ms: median(&wall_ms),
            gpu_ms,
            wall_ms,
        })
    }
}

/// Colour, depth and normal of every pixel from the read-back `px`, in parallel.
fn fill_image(image: &mut Image, px: &[GpuPixel]) {
    let ((color, depth), normal): ((Vec<[f32; 3]>, Vec<f32>), Vec<[f32; 3]>) = px
        .par_iter()
        .map(|q| ((q.color, q.depth), q.normal))
        .unzip();
    image.color = color;
    image.depth = depth;
    image.normal = normal;
}

/// What [`GpuRenderer::time_frames`] measured, in milliseconds per frame.
#[derive(Clone, Debug)]
pub struct FrameTiming {
    /// Median GPU time (`None` without `TIMESTAMP_QUERY`).
    pub median_gpu_ms: Option<f64>,
    /// Median wall-clock time, submit to idle.
    pub median_wall_ms: f64,
    pub gpu_ms: Vec<f64>,
    pub wall_ms: Vec<f64>,
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

/// An empty compute pass that writes timestamp `index` of `qs` (at its start for 0, its end
/// otherwise).
fn timestamp_pass(enc: &mut wgpu::CommandEncoder, qs: &wgpu::QuerySet, index: u32) {
    let _ = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
        label: Some("raypack frame timestamp"),
        timestamp_writes: Some(wgpu::ComputePassTimestampWrites {
            query_set: qs,
            beginning_of_pass_write_index: (index == 0).then_some(index),
            end_of_pass_write_index: (index != 0).then_some(index),
        }),
    });
}
