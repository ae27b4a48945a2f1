//! The GPU renderer: camera rays traced by `raypack_gpu` (single-ray or packet kernel), then
//! the shading stages of `shaders/shade.wgsl` — secondary rays (shadow or AO) generated on the
//! GPU, traced with the any-hit kernel on buffers that never leave the GPU, accumulated, and
//! resolved to colour, depth and normal. Only the final pixels are read back.
//!
//! It mirrors [`crate::render::render_cpu`] stage for stage, and the GPU images are tested
//! against the CPU ones.
//!
//! The GPU-shared structs and shading data live in `data`, one frame's passes and read-back
//! in `frame`, whole-frame timing in `timing`.

mod data;
mod frame;
mod timing;

pub use data::{
    GpuMaterial, GpuPixel, ShadeParams, ShadeTri, gpu_materials, shade_constants, shade_tris,
    shade_tris_into,
};
pub use timing::FrameTiming;

use rayon::prelude::*;
use raypack_bvh::GpuTriangle;
use raypack_gpu::{GpuContext, GpuScene, TraceOptions};
use raypack_gpu::{Kernel, TraceConfig, Tracer, write_buffer_par};

use crate::Error;
use crate::render::Prepared;
use crate::shade_compose;
use data::{ShadeTriFn, normals_into, write_buffer_fill_par};
pub(crate) use data::{bind_buffers, compute_pipeline, storage_buffer, storage_init};
use frame::FrameBuffers;
pub(crate) use timing::timestamp_pass;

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
    /// The path tracer's kernels and tables, made on the first path-traced frame.
    path: crate::path::gpu::PathCache,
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
        let mut scene = if config.kernel == Kernel::Wide {
            let wide = raypack_bvh::WideBvh::from_binary(&p.bvh);
            GpuScene::new_wide(ctx, &wide, &gpu_tris, &raypack_gpu::SceneOptions::default())?
        } else {
            GpuScene::new(ctx, &p.bvh, &gpu_tris)?
        };
        crate::path::alpha::upload(ctx, p, &mut scene)?;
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
        let pipe = |entry: &str| compute_pipeline(device, &module, entry);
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
            path: Default::default(),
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
        self.path.invalidate();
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
}
