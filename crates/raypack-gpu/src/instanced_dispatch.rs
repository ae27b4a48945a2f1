//! The GPU side of an [`InstancedAccel`](crate::InstancedAccel): the upload of the two-level
//! arrays, the top-level-only update, the `trace_instanced` pipelines (wgpu's WGSL path, or
//! raypack's own SPIR-V with the stacks left uninitialised, as the tracer's) and their
//! dispatch: the tracer's group 0 plus binding 6, the instance of each closest hit.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use raypack_bvh::tlas::{InstanceHit, InstancedBvh};
use raypack_bvh::{Bvh, BvhNode, Hit, Ray};
use wgpu::util::DeviceExt as _;

use crate::compose::{self, STACK_SIZES, ShaderKernel, ShaderReduction, ShaderVariant};
use crate::instanced::{
    InstancedDesc, gpu_arrays, join, mesh_depth, stack_need_with, top_capacity, top_region,
};
use crate::tracer::{compute_pipeline, overrides, own_spirv, passthrough_module};
use crate::{
    GpuContext, GpuError, GpuScene, Query, Result, SceneOptions, TraceConfig, TraceParams, Tracer,
};

/// Group 0 of `trace_instanced`: the tracer's six bindings and the instance ids.
const GROUP0: [u32; 7] = [0, 1, 2, 3, 4, 5, 6];

/// One dispatch's buffers: `count` rays from `rays`, their answers in `out` (16-byte hits for
/// [`Query::Closest`], the occlusion bitset for [`Query::Any`]) and, for closest hits, the
/// instance of each hit in `instances` (a `u32` per ray).
#[derive(Clone, Copy, Debug)]
pub(crate) struct InstancedIo<'a> {
    pub(crate) query: Query,
    pub(crate) rays: &'a wgpu::Buffer,
    pub(crate) out: &'a wgpu::Buffer,
    pub(crate) instances: Option<&'a wgpu::Buffer>,
    pub(crate) count: u32,
}

impl<'a> InstancedIo<'a> {
    pub(crate) fn closest(
        rays: &'a wgpu::Buffer,
        hits: &'a wgpu::Buffer,
        instances: &'a wgpu::Buffer,
        count: u32,
    ) -> Self {
        Self {
            query: Query::Closest,
            rays,
            out: hits,
            instances: Some(instances),
            count,
        }
    }

    pub(crate) fn any(rays: &'a wgpu::Buffer, bits: &'a wgpu::Buffer, count: u32) -> Self {
        Self {
            query: Query::Any,
            rays,
            out: bits,
            instances: None,
            count,
        }
    }
}

#[derive(Debug)]
pub(crate) struct InstancedGpu {
    pub(crate) ctx: GpuContext,
    pub(crate) scene: GpuScene,
    /// The status buffer and its reader (`Tracer::check_status`).
    pub(crate) tracer: Tracer,
    group0: wgpu::BindGroupLayout,
    dummy: wgpu::Buffer,
    dummy_uniform: wgpu::Buffer,
    roots: Vec<u32>,
    /// Levels of the deepest mesh tree (the meshes never change after the upload).
    mesh_depth: u32,
    config: TraceConfig,
    pipelines: Mutex<HashMap<(ShaderVariant, Query), Arc<wgpu::ComputePipeline>>>,
    pending: AtomicBool,
}

fn entry(binding: u32, ty: wgpu::BufferBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl InstancedGpu {
    pub(crate) fn upload(ctx: &GpuContext, s: &InstancedBvh, desc: &InstancedDesc) -> Result<Self> {
        let mesh_depth = mesh_depth(s);
        let need = stack_need_with(s, mesh_depth)?;
        let (nodes, tris, roots) = gpu_arrays(s);
        let arrays = Bvh {
            nodes,
            prim_indices: Vec::new(),
        };
        // Each level's tree was built here (every index in range, no cycle); the stack the
        // two levels need is set below instead of the single-level check's.
        let opts = SceneOptions {
            skip_structure_check: true,
            ..desc.scene
        };
        let mut scene = GpuScene::with_options(ctx, &arrays, &tris, &opts)?;
        scene.stack_need = need;
        scene.stack_size = STACK_SIZES
            .iter()
            .copied()
            .find(|&k| k >= need)
            .unwrap_or(STACK_SIZES[2]);
        scene.depth = need;
        let config = TraceConfig {
            options: desc.options,
            ..TraceConfig::default()
        };
        let tracer = Tracer::new(ctx, config)?;
        let storage = |read_only| wgpu::BufferBindingType::Storage { read_only };
        let uniform = wgpu::BufferBindingType::Uniform;
        let device = &ctx.device;
        let group0 = ctx.scoped("instanced layout", || {
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("raypack instanced dispatch"),
                entries: &[
                    entry(0, uniform),
                    entry(1, uniform),
                    entry(2, storage(true)),
                    entry(3, storage(false)),
                    entry(4, storage(false)),
                    entry(5, storage(false)),
                    entry(6, storage(false)),
                ],
            })
        })?;
        let dummy = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("raypack instanced unused"),
            size: 64,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let dummy_uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("raypack instanced camera"),
            size: size_of::<crate::CameraParams>() as u64,
            usage: wgpu::BufferUsages::UNIFORM,
            mapped_at_creation: false,
        });
        Ok(Self {
            ctx: ctx.clone(),
            scene,
            tracer,
            group0,
            dummy,
            dummy_uniform,
            roots,
            mesh_depth,
            config,
            pipelines: Mutex::new(HashMap::new()),
            pending: false.into(),
        })
    }

    /// Uploads the top level and the instance records of `s` (the meshes stay as they are).
    pub(crate) fn update_top(&mut self, s: &InstancedBvh) -> Result<()> {
        let need = stack_need_with(s, self.mesh_depth)?;
        if need > self.scene.stack_need {
            self.scene.stack_need = need;
            self.scene.depth = need;
        }
        let mut region = vec![
            <BvhNode as bytemuck::Zeroable>::zeroed();
            top_capacity(s.instances().len()) + 2 * s.instances().len()
        ];
        top_region(s, &self.roots, &mut region);
        let per = self.scene.node_chunk_len.max(1) as usize;
        for (c, buf) in self.scene.node_buffers.iter().enumerate() {
            let lo = c * per;
            if lo >= region.len() {
                break;
            }
            let hi = region.len().min(lo + per);
            self.ctx
                .queue
                .write_buffer(buf, 0, bytemuck::cast_slice(&region[lo..hi]));
        }
        Ok(())
    }

    pub(crate) fn mark_pending(&self) {
        self.pending.store(true, Ordering::Relaxed);
    }

    pub(crate) fn take_pending(&self) -> bool {
        self.pending.swap(false, Ordering::Relaxed)
    }

    pub(crate) fn check(&self) -> Result<()> {
        self.tracer.check_status(&self.scene).map(|_| ())
    }

    pub(crate) fn finish(&self) -> Result<()> {
        self.take_pending();
        self.check()
    }

    fn variant(&self) -> ShaderVariant {
        ShaderVariant::for_scene(
            ShaderKernel::TraceInstanced,
            ShaderReduction::Workgroup,
            &self.scene.shape(),
        )
    }

    fn pipeline(&self, query: Query) -> Result<Arc<wgpu::ComputePipeline>> {
        let variant = self.variant();
        let mut cache = self.pipelines.lock().map_err(|_| GpuError::Wgpu {
            during: "pipeline cache",
            message: "a thread panicked while holding the cache".into(),
        })?;
        if let Some(p) = cache.get(&(variant, query)) {
            return Ok(p.clone());
        }
        let constants = overrides(&self.config, false, query, self.scene.chunks());
        // Our own SPIR-V comes with its overrides resolved.
        let (module, constants) = if self.config.uninit_stack && self.ctx.has_passthrough() {
            let scene_bindings = self.scene.binding_numbers();
            let layouts: [&[u32]; 2] = [&GROUP0, &scene_bindings];
            let (words, _) = own_spirv(&self.config, &variant, &constants, &layouts)?;
            let module = passthrough_module(&self.ctx, &self.config, &variant, words)?;
            (module, Vec::new())
        } else {
            let source = compose::compose(&variant).source;
            let module = self.ctx.scoped("shader module creation", || {
                self.ctx
                    .device
                    .create_shader_module(wgpu::ShaderModuleDescriptor {
                        label: Some(&variant.label()),
                        source: wgpu::ShaderSource::Wgsl(source.into()),
                    })
            })?;
            (module, constants)
        };
        let groups = [Some(&self.group0), Some(&self.scene.layout)];
        let pipeline = compute_pipeline(
            &self.ctx,
            "raypack instanced",
            &groups,
            &module,
            &variant,
            &constants,
        )?;
        let pipeline = Arc::new(pipeline);
        cache.insert((variant, query), pipeline.clone());
        Ok(pipeline)
    }

    /// Records the dispatch `io` (with `timestamps` written at the pass's start and end, when
    /// given).
    pub(crate) fn encode(
        &self,
        io: InstancedIo<'_>,
        encoder: &mut wgpu::CommandEncoder,
        timestamps: Option<&wgpu::QuerySet>,
    ) -> Result<()> {
        let InstancedIo {
            query,
            rays,
            out,
            instances,
            count,
        } = io;
        let pipeline = self.pipeline(query)?;
        let params = TraceParams::for_scene(&self.scene, count);
        let groups = u64::from(count).div_ceil(u64::from(self.config.workgroup_size));
        let limits = self.ctx.device.limits();
        let (gx, gy) = crate::tracer::grid(groups, limits.max_compute_workgroups_per_dimension)?;
        let device = &self.ctx.device;
        self.ctx.scoped("instanced dispatch", || {
            let params_buf = self.ctx.uniform("raypack instanced params", &params);
            let (hits, bits) = query.outputs(out, &self.dummy, &self.dummy);
            let buffers = [
                &params_buf,
                &self.dummy_uniform,
                rays,
                hits,
                bits,
                self.tracer.status_buffer(),
                instances.unwrap_or(&self.dummy),
            ];
            let entries: Vec<wgpu::BindGroupEntry<'_>> = GROUP0
                .iter()
                .zip(buffers)
                .map(|(&binding, b)| wgpu::BindGroupEntry {
                    binding,
                    resource: b.as_entire_binding(),
                })
                .collect();
            let bg = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("raypack instanced dispatch"),
                layout: &self.group0,
                entries: &entries,
            });
            let mut pass =
                crate::tracer::begin_pass(encoder, "raypack trace_instanced", timestamps);
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bg, &[]);
            pass.set_bind_group(1, &self.scene.bind_group, &[]);
            if gx > 0 {
                pass.dispatch_workgroups(gx, gy, 1);
            }
        })?;
        self.mark_pending();
        Ok(())
    }

    /// [`InstancedGpu::encode`] of the caller's buffers, each checked first (and the occlusion
    /// bitset cleared).
    pub(crate) fn encode_checked(
        &self,
        io: InstancedIo<'_>,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<()> {
        let n = u64::from(io.count);
        Tracer::check_rays(io.rays, io.count)?;
        Tracer::check_out(io.query, io.out, n, encoder)?;
        if let Some(ids) = io.instances {
            Tracer::check_buffer("instances", ids, n * 4, wgpu::BufferUsages::STORAGE)?;
        }
        self.encode(io, encoder, None)
    }

    pub(crate) fn buffer(
        &self,
        label: &'static str,
        bytes: u64,
        contents: Option<&[u8]>,
    ) -> wgpu::Buffer {
        let usage = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST;
        match contents {
            Some(c) => self
                .ctx
                .device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents: c,
                    usage,
                }),
            None => self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes.max(16).next_multiple_of(16),
                usage,
                mapped_at_creation: false,
            }),
        }
    }

    /// Rays per dispatch of the blocking queries (a multiple of 32).
    pub(crate) fn batch(&self) -> usize {
        let l = self.ctx.device.limits();
        let by_binding = l.max_storage_buffer_binding_size.min(l.max_buffer_size) / 32;
        (by_binding.min(1 << 24) / 32 * 32).max(32) as usize
    }

    pub(crate) fn intersect(&self, rays: &[Ray]) -> Result<Vec<InstanceHit>> {
        self.take_pending();
        let mut out = Vec::with_capacity(rays.len());
        for chunk in rays.chunks(self.batch()) {
            let n = chunk.len() as u64;
            let rb = self.buffer("raypack rays", 0, Some(bytemuck::cast_slice(chunk)));
            let hb = self.buffer("raypack hits", n * 16, None);
            let ib = self.buffer("raypack instances", n * 4, None);
            let mut enc = self.ctx.device.create_command_encoder(&Default::default());
            let io = InstancedIo::closest(&rb, &hb, &ib, n as u32);
            self.encode_checked(io, &mut enc)?;
            self.ctx.submit(enc.finish())?;
            let hits: Vec<Hit> = bytemuck::pod_collect_to_vec(&self.ctx.read_buffer(&hb, n * 16)?);
            let inst: Vec<u32> = bytemuck::pod_collect_to_vec(&self.ctx.read_buffer(&ib, n * 4)?);
            self.finish()?;
            out.extend(join(hits, &inst));
        }
        Ok(out)
    }

    pub(crate) fn occluded(&self, rays: &[Ray]) -> Result<Vec<u32>> {
        self.take_pending();
        let mut out = Vec::with_capacity(rays.len().div_ceil(32));
        for chunk in rays.chunks(self.batch()) {
            let n = chunk.len() as u64;
            let words = n.div_ceil(32) * 4;
            let rb = self.buffer("raypack rays", 0, Some(bytemuck::cast_slice(chunk)));
            let bb = self.buffer("raypack bits", words, None);
            let mut enc = self.ctx.device.create_command_encoder(&Default::default());
            self.encode_checked(InstancedIo::any(&rb, &bb, n as u32), &mut enc)?;
            self.ctx.submit(enc.finish())?;
            let data = self.ctx.read_buffer(&bb, words.next_multiple_of(4))?;
            self.finish()?;
            out.extend(bytemuck::pod_collect_to_vec::<u8, u32>(
                &data[..words as usize],
            ));
        }
        Ok(out)
    }
}
