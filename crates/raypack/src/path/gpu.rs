//! The GPU path tracer: the wavefront of `shaders/path_*.wgsl` around the traversal kernels
//! of `raypack_gpu` (closest hit for path rays, any hit for shadow rays), on buffers that
//! never leave the GPU. Per pass (a batch of samples of every pixel): `path_raygen`, then per
//! bounce `intersect_buffers`, `path_shade` and `occluded_buffers`, then `path_accumulate`
//! into per-pixel sums, which are read back once at the end.
//!
//! Lanes whose path has ended trace empty rays (one root-box test) rather than being
//! compacted away: no indirect dispatch, and the same lane layout as the CPU. The rays
//! actually cast (camera, path and shadow rays of live lanes) are counted per lane and summed
//! by `path_accumulate` into a 64-bit counter, read by [`PathKernels::rays_traced`].

use std::sync::{Mutex, PoisonError};

use raypack_gpu::{GpuContext, GpuError, GpuScene, Tracer};
use wgpu::util::DeviceExt as _;

use super::alpha::AlphaMask;
use super::compose::{ENTRY_POINTS, PATH_WG_SIZE, PathVariant, compose_variant_mapped};
use super::lights::{LightInfo, LightTable, PathLight};
use super::material::{pack_textures, triangle_uvs};
use super::{
    PathParams, PathPixel, PathState, Progress, frame_camera, pass_params, passes, resolve,
    samples_per_pass,
};
use crate::Error;
use crate::gpu_render::{
    bind_buffers, compute_pipeline, shade_tris, storage_buffer, storage_init, timestamp_pass,
};
use crate::output::Image;
use crate::render::{Prepared, RenderOptions};

/// Storage buffers the shading stage binds: paths, rays, materials, hits, triangles, lights,
/// shadow rays, occlusion bits; with vertex normals their indices and the normals, with
/// textures the UVs and the packed textures, with an environment map its tables.
const SHADE_STORAGE_BUFFERS: u32 = 8;

/// The path tracer's pipelines and scene tables (materials, lights, per-triangle normals),
/// made once per scene; the traversal's own scene and kernels are borrowed at render time.
#[derive(Debug)]
pub struct PathKernels {
    pipelines: [wgpu::ComputePipeline; 3],
    shade_tris: wgpu::Buffer,
    materials: wgpu::Buffer,
    lights: wgpu::Buffer,
    normals: Option<(wgpu::Buffer, wgpu::Buffer)>,
    /// Textured scenes: per-triangle UVs and the packed textures.
    textures: Option<(wgpu::Buffer, wgpu::Buffer)>,
    /// The environment map's tables.
    env: Option<wgpu::Buffer>,
    lights_info: LightInfo,
    /// The scene has an alpha mask, which the traversal's scene must carry too.
    masked: bool,
    frame: Mutex<Option<PathFrame>>,
}

/// The buffers of one frame size.
#[derive(Debug)]
struct PathFrame {
    pixels: u32,
    lanes: u32,
    paths: wgpu::Buffer,
    rays: wgpu::Buffer,
    hits: wgpu::Buffer,
    shadows: wgpu::Buffer,
    bits: wgpu::Buffer,
    sums: wgpu::Buffer,
    /// Rays traced by the latest `trace` call (two `u32` words, low first).
    ray_count: wgpu::Buffer,
}

impl PathFrame {
    fn new(device: &wgpu::Device, pixels: u32, lanes: u32) -> Self {
        let buffer = |label: &str, size: u64| storage_buffer(device, label, size);
        let l = u64::from(lanes);
        Self {
            pixels,
            lanes,
            paths: buffer("raypack path states", l * size_of::<PathState>() as u64),
            rays: buffer("raypack path rays", l * 32),
            hits: buffer("raypack path hits", l * 16),
            shadows: buffer("raypack path shadow rays", l * 32),
            bits: buffer("raypack path occlusion bits", l.div_ceil(32) * 4),
            sums: buffer(
                "raypack path pixel sums",
                u64::from(pixels) * size_of::<PathPixel>() as u64,
            ),
            ray_count: buffer("raypack path ray count", 8),
        }
    }
}

impl PathKernels {
    /// Uploads `p`'s shading tables and compiles the stages.
    pub fn new(ctx: &GpuContext, p: &Prepared) -> Result<Self, Error> {
        let device = ctx.device();
        let table = LightTable::new(p);
        let variant = PathVariant {
            smooth: p.scene.normals.is_some(),
            textured: !table.texture_slots.is_empty(),
            env_map: table.env.is_some(),
        };
        let needed = SHADE_STORAGE_BUFFERS
            + 2 * u32::from(variant.smooth)
            + 2 * u32::from(variant.textured)
            + u32::from(variant.env_map);
        let limits = device.limits();
        let have = limits.max_storage_buffers_per_shader_stage;
        if have < needed {
            return Err(GpuError::InvalidConfig {
                reason: format!(
                    "path tracing needs {needed} storage buffers per shader stage, '{}' allows {have}",
                    ctx.name()
                ),
            }
            .into());
        }
        let max_binding = limits.max_storage_buffer_binding_size;
        let lights_info = table.info();
        let textures = if variant.textured {
            let packed = pack_textures(&table.texture_slots, &p.scene.textures, max_binding)
                .ok_or_else(|| GpuError::InvalidConfig {
                    reason: format!(
                        "{} texture slots do not fit '{}''s {max_binding}-byte storage binding",
                        table.texture_slots.len(),
                        ctx.name()
                    ),
                })?;
            let uvs = triangle_uvs(p);
            Some((
                storage_init(device, "raypack path uvs", bytemuck::cast_slice(&uvs)),
                storage_init(
                    device,
                    "raypack path textures",
                    bytemuck::cast_slice(&packed),
                ),
            ))
        } else {
            None
        };
        let env = match &table.env {
            Some(e) if 4 * e.data.len() as u64 > max_binding => {
                return Err(GpuError::InvalidConfig {
                    reason: format!(
                        "the {}x{} environment map needs {} bytes; '{}' binds at most {max_binding}",
                        e.width,
                        e.height,
                        4 * e.data.len(),
                        ctx.name()
                    ),
                }
                .into());
            }
            Some(e) => Some(storage_init(
                device,
                "raypack path environment",
                bytemuck::cast_slice(&e.data),
            )),
            None => None,
        };
        // A binding holds at least one element: an unused placeholder light.
        let lights = if table.lights.is_empty() {
            vec![PathLight::default()]
        } else {
            table.lights
        };
        let normals = p.scene.normals.as_ref().map(|n| {
            let idx: Vec<u32> = p.scene.indices.iter().flatten().copied().collect();
            let nrm: Vec<[f32; 4]> = n.iter().map(|v| [v.x, v.y, v.z, 0.0]).collect();
            (
                storage_init(device, "raypack path indices", bytemuck::cast_slice(&idx)),
                storage_init(device, "raypack path normals", bytemuck::cast_slice(&nrm)),
            )
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("raypack path"),
            source: wgpu::ShaderSource::Wgsl(compose_variant_mapped(variant).0.into()),
        });
        let pipelines = ENTRY_POINTS.map(|entry| compute_pipeline(device, &module, entry));
        Ok(Self {
            pipelines,
            shade_tris: storage_init(
                device,
                "raypack path triangles",
                bytemuck::cast_slice(&shade_tris(p)),
            ),
            materials: storage_init(
                device,
                "raypack path materials",
                bytemuck::cast_slice(&table.materials),
            ),
            lights: storage_init(device, "raypack path lights", bytemuck::cast_slice(&lights)),
            normals,
            textures,
            env,
            lights_info,
            masked: AlphaMask::new(p).is_some(),
            frame: Mutex::new(None),
        })
    }

    fn bind(
        &self,
        device: &wgpu::Device,
        stage: usize,
        entries: &[(u32, &wgpu::Buffer)],
    ) -> wgpu::BindGroup {
        bind_buffers(device, &self.pipelines[stage], ENTRY_POINTS[stage], entries)
    }

    /// Renders rows `rows` of a path-traced frame of `p` (whose BVH and triangles `scene`
    /// holds, traced by `tracer`) and reads it back, calling `progress` after each pass.
    pub fn render_rows(
        &self,
        gpu: (&GpuContext, &GpuScene, &Tracer),
        p: &Prepared,
        opts: &RenderOptions,
        rows: std::ops::Range<u32>,
        progress: Progress<'_>,
    ) -> Result<Image, Error> {
        let (width, height) = (opts.width, rows.len() as u32);
        self.trace_rows(gpu, p, opts, rows, progress, None)?;
        let cache = self.frame.lock().unwrap_or_else(PoisonError::into_inner);
        let Some(f) = cache.as_ref() else {
            unreachable!("trace_rows made the buffers")
        };
        let bytes = u64::from(f.pixels) * size_of::<PathPixel>() as u64;
        let sums: Vec<PathPixel> =
            bytemuck::pod_collect_to_vec(&gpu.0.read_buffer(&f.sums, bytes)?);
        Ok(resolve(&sums, width, height, opts.path.spp))
    }

    /// Traces rows `rows` of a path-traced frame into the per-pixel sums, which stay on the
    /// GPU; `timestamps`: a two-entry query set written before the first pass and after the
    /// last.
    pub fn trace_rows(
        &self,
        gpu: (&GpuContext, &GpuScene, &Tracer),
        p: &Prepared,
        opts: &RenderOptions,
        rows: std::ops::Range<u32>,
        progress: Progress<'_>,
        timestamps: Option<&wgpu::QuerySet>,
    ) -> Result<(), Error> {
        self.trace(gpu, p, opts, rows, progress, timestamps, None)
    }

    /// Traces only samples `first..first + count` of every pixel of a whole frame, added to
    /// the per-pixel sums that earlier calls left (sample 0 restarts them): a progressive
    /// viewer's one pass per frame. After samples `0..n` the sums equal an `n`-sample
    /// [`trace_rows`](Self::trace_rows), bit for bit (the same per-sample values, added in
    /// the same order). `count` is at most [`samples_per_pass`] of the frame at `opts.path.spp`.
    pub fn trace_samples(
        &self,
        gpu: (&GpuContext, &GpuScene, &Tracer),
        p: &Prepared,
        opts: &RenderOptions,
        (first, count): (u32, u32),
    ) -> Result<(), Error> {
        let most = samples_per_pass(
            u64::from(opts.width) * u64::from(opts.height),
            opts.path.spp,
        );
        if count == 0 || count > most {
            return Err(Error::InvalidOption(format!(
                "a pass of this frame traces 1 to {most} samples, got {count}"
            )));
        }
        let pass = Some((first, count));
        self.trace(gpu, p, opts, 0..opts.height, &|_, _| {}, None, pass)
    }

    /// The rays (camera, path and shadow rays of live lanes) that the latest
    /// [`trace_rows`](Self::trace_rows), [`render_rows`](Self::render_rows) or
    /// [`trace_samples`](Self::trace_samples) call traced; `None` before the first.
    pub fn rays_traced(&self, ctx: &GpuContext) -> Result<Option<u64>, Error> {
        let cache = self.frame.lock().unwrap_or_else(PoisonError::into_inner);
        let Some(f) = cache.as_ref() else {
            return Ok(None);
        };
        let w: Vec<u32> = bytemuck::pod_collect_to_vec(&ctx.read_buffer(&f.ray_count, 8)?);
        Ok(Some(u64::from(w[0]) | (u64::from(w[1]) << 32)))
    }

    /// The per-pixel sums ([`PathPixel`]s, storage and copy source) of the latest frame.
    pub fn sums(&self) -> Option<wgpu::Buffer> {
        let cache = self.frame.lock().unwrap_or_else(PoisonError::into_inner);
        cache.as_ref().map(|f| f.sums.clone())
    }

    #[expect(
        clippy::too_many_arguments,
        reason = "trace_rows and trace_samples in one body"
    )]
    fn trace(
        &self,
        (ctx, scene, tracer): (&GpuContext, &GpuScene, &Tracer),
        p: &Prepared,
        opts: &RenderOptions,
        rows: std::ops::Range<u32>,
        progress: Progress<'_>,
        timestamps: Option<&wgpu::QuerySet>,
        only: Option<(u32, u32)>,
    ) -> Result<(), Error> {
        let (camera, n) = frame_camera(p, opts, rows)?;
        if self.masked && !scene.has_alpha_mask() {
            return Err(GpuError::InvalidConfig {
                reason: format!(
                    "{} has alpha-masked materials, but its GPU scene has no alpha mask \
                     (raypack::path::alpha::upload)",
                    p.scene.name
                ),
            }
            .into());
        }
        let path = &opts.path;
        let device = ctx.device();
        let queue = ctx.queue();
        let lanes = n * samples_per_pass(u64::from(n), path.spp);
        let mut cache = self.frame.lock().unwrap_or_else(PoisonError::into_inner);
        if cache
            .as_ref()
            .is_none_or(|f| f.pixels != n || f.lanes != lanes)
        {
            *cache = Some(PathFrame::new(device, n, lanes));
        }
        let Some(f) = cache.as_ref() else {
            unreachable!("filled above")
        };
        let uniform = |label: &str, bytes: &[u8]| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            })
        };
        let cam_buf = uniform("raypack path camera", bytemuck::bytes_of(&camera));
        let par_buf = uniform(
            "raypack path params",
            bytemuck::bytes_of(&PathParams::default()),
        );
        let common = [(0, &cam_buf), (1, &par_buf), (2, &f.paths), (3, &f.rays)];
        let raygen_bg = self.bind(device, 0, &common);
        let mut shade_entries = vec![
            (1, &par_buf),
            (2, &f.paths),
            (3, &f.rays),
            (4, &self.materials),
            (5, &f.hits),
            (6, &self.shade_tris),
            (7, &self.lights),
            (8, &f.shadows),
            (11, &f.bits),
        ];
        if let Some((idx, nrm)) = &self.normals {
            shade_entries.extend([(9, idx), (10, nrm)]);
        }
        if let Some((uvs, texels)) = &self.textures {
            shade_entries.extend([(13, uvs), (14, texels)]);
        }
        if let Some(env) = &self.env {
            shade_entries.push((15, env));
        }
        let shade_bg = self.bind(device, 1, &shade_entries);
        let acc_bg = self.bind(
            device,
            2,
            &[
                (1, &par_buf),
                (2, &f.paths),
                (12, &f.sums),
                (16, &f.ray_count),
            ],
        );
        let max_groups = device.limits().max_compute_workgroups_per_dimension;
        let dispatch = |enc: &mut wgpu::CommandEncoder, stage: usize, bg, count: u32| {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(ENTRY_POINTS[stage]),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipelines[stage]);
            pass.set_bind_group(0, bg, &[]);
            // Grid-stride loops cover what one dimension of workgroups does not.
            pass.dispatch_workgroups(count.div_ceil(PATH_WG_SIZE).clamp(1, max_groups), 1, 1);
        };
        let all = only.map_or_else(|| passes(u64::from(n), path.spp), |pass| vec![pass]);
        for (k, &pass) in all.iter().enumerate() {
            let params = pass_params(&camera, path, &self.lights_info, pass);
            queue.write_buffer(&par_buf, 0, bytemuck::bytes_of(&params));
            let mut enc = device.create_command_encoder(&Default::default());
            if k == 0 {
                enc.clear_buffer(&f.ray_count, 0, None);
            }
            if let Some(qs) = timestamps.filter(|_| k == 0) {
                timestamp_pass(&mut enc, qs, 0);
            }
            dispatch(&mut enc, 0, &raygen_bg, params.lanes);
            for bounce in 0..=path.max_bounces {
                tracer.intersect_buffers(scene, &f.rays, &f.hits, params.lanes, &mut enc)?;
                dispatch(&mut enc, 1, &shade_bg, params.lanes);
                if bounce < path.max_bounces {
                    tracer.occluded_buffers(scene, &f.shadows, &f.bits, params.lanes, &mut enc)?;
                }
            }
            dispatch(&mut enc, 2, &acc_bg, params.pixels);
            if let Some(qs) = timestamps.filter(|_| k + 1 == all.len()) {
                timestamp_pass(&mut enc, qs, 1);
            }
            queue.submit([enc.finish()]);
            ctx.wait()?;
            progress(pass.0 + pass.1, path.spp);
        }
        tracer.check_status(scene)?;
        Ok(())
    }
}

/// [`PathKernels`] made on first use and kept until [`PathCache::invalidate`]: what a
/// renderer that path-traces only sometimes holds.
#[derive(Debug, Default)]
pub struct PathCache {
    kernels: Mutex<Option<PathKernels>>,
}

impl PathCache {
    /// [`PathKernels::render_rows`], making the kernels first if needed.
    pub fn render_rows(
        &self,
        gpu: (&GpuContext, &GpuScene, &Tracer),
        p: &Prepared,
        opts: &RenderOptions,
        rows: std::ops::Range<u32>,
        progress: Progress<'_>,
    ) -> Result<Image, Error> {
        self.with_kernels(gpu.0, p, |k| k.render_rows(gpu, p, opts, rows, progress))
    }

    fn with_kernels<T>(
        &self,
        ctx: &GpuContext,
        p: &Prepared,
        f: impl FnOnce(&PathKernels) -> Result<T, Error>,
    ) -> Result<T, Error> {
        let mut k = self.kernels.lock().unwrap_or_else(PoisonError::into_inner);
        if k.is_none() {
            *k = Some(PathKernels::new(ctx, p)?);
        }
        let Some(k) = k.as_ref() else {
            unreachable!("filled above")
        };
        f(k)
    }

    /// [`PathKernels::trace_rows`] (no read-back), making the kernels first if needed.
    pub fn trace_rows(
        &self,
        gpu: (&GpuContext, &GpuScene, &Tracer),
        p: &Prepared,
        opts: &RenderOptions,
        rows: std::ops::Range<u32>,
        timestamps: Option<&wgpu::QuerySet>,
    ) -> Result<(), Error> {
        self.with_kernels(gpu.0, p, |k| {
            k.trace_rows(gpu, p, opts, rows, &|_, _| {}, timestamps)
        })
    }

    /// [`PathKernels::rays_traced`]; `None` before the first path-traced frame.
    pub fn rays_traced(&self, ctx: &GpuContext) -> Result<Option<u64>, Error> {
        let k = self.kernels.lock().unwrap_or_else(PoisonError::into_inner);
        match k.as_ref() {
            Some(k) => k.rays_traced(ctx),
            None => Ok(None),
        }
    }

    /// Drops the kernels' scene tables (the scene's geometry or materials changed).
    pub fn invalidate(&self) {
        *self.kernels.lock().unwrap_or_else(PoisonError::into_inner) = None;
    }
}
