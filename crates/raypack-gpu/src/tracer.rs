//! The tracer: a validated configuration, the dispatch of one traversal, the kernels' status,
//! and the traces that upload rays and read the answers back. Pipelines: `pipeline.rs`; timed
//! runs: `timing.rs`.

mod pipeline;
mod stats;
mod timing;

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use raypack_bvh::{Hit, Ray};
use wgpu::util::DeviceExt as _;

pub(crate) use pipeline::{compute_pipeline, overrides, own_spirv, passthrough_module};
pub use stats::CountedAnswers;
pub use timing::{TimedRun, TimedWork, TimingSource, WARMUP_MIN, occlusion_as_hits};
pub(crate) use timing::{occlusion_hits, time_dispatch};

use crate::compose::{
    self, STATUS_ERRORS, STATUS_ITERATION_CAP, STATUS_MAX_ITERATIONS, STATUS_STACK_OVERFLOW,
    STATUS_WORDS, ShaderVariant,
};
use crate::{
    CameraParams, GpuContext, GpuError, GpuScene, Kernel, Query, Reduction, Result, TraceConfig,
    TraceParams,
};

/// Runs traversal kernels; pipelines are compiled once per variant and cached.
#[derive(Debug)]
pub struct Tracer {
    ctx: GpuContext,
    config: TraceConfig,
    group0: wgpu::BindGroupLayout,
    /// Group 2 of the counting variants: the per-ray counters.
    stats_layout: wgpu::BindGroupLayout,
    status: wgpu::Buffer,
    /// Stand-ins for the bindings a variant does not use (each binding needs a buffer, and a
    /// buffer may not be bound read-only and read-write in one dispatch).
    dummy_rays: wgpu::Buffer,
    dummy_hits: wgpu::Buffer,
    dummy_bits: wgpu::Buffer,
    dummy_uniform: wgpu::Buffer,
    modules: Mutex<HashMap<ShaderVariant, wgpu::ShaderModule>>,
    pipelines: Mutex<HashMap<pipeline::PipelineKey, Arc<wgpu::ComputePipeline>>>,
}

/// Ray data of one dispatch.
enum Source<'a> {
    Rays {
        buffer: &'a wgpu::Buffer,
        count: u32,
    },
    Camera(CameraParams),
}

impl Source<'_> {
    fn rays(&self) -> u64 {
        match self {
            Source::Rays { count, .. } => u64::from(*count),
            Source::Camera(c) => c.pixel_count(),
        }
    }
}

/// The binding numbers of the tracer's group 0 (params, camera, rays, hits, bits, status).
const GROUP0_BINDINGS: [u32; 6] = [0, 1, 2, 3, 4, 5];

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// A compute pass, its start and end written to queries 0 and 1 of `timestamps` if given.
pub(crate) fn begin_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    timestamps: Option<&wgpu::QuerySet>,
) -> wgpu::ComputePass<'e> {
    encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
        label: Some(label),
        timestamp_writes: timestamps.map(|q| wgpu::ComputePassTimestampWrites {
            query_set: q,
            beginning_of_pass_write_index: Some(0),
            end_of_pass_write_index: Some(1),
        }),
    })
}

/// Splits `groups` workgroups into a 2D grid within the per-dimension limit.
pub(crate) fn grid(groups: u64, max_dim: u32) -> Result<(u32, u32)> {
    if groups == 0 {
        return Ok((0, 0));
    }
    let x = groups.min(u64::from(max_dim));
    let y = groups.div_ceil(x);
    if y > u64::from(max_dim) {
        return Err(GpuError::InvalidConfig {
            reason: format!("{groups} workgroups exceed the adapter's {max_dim}² dispatch grid"),
        });
    }
    Ok((x as u32, y as u32))
}

impl Tracer {
    /// A tracer for `config`; errors when the configuration is invalid for this device.
    pub fn new(ctx: &GpuContext, config: TraceConfig) -> Result<Self> {
        let l = ctx.device.limits();
        let wg = config.workgroup_size;
        let name = ctx.info.name.clone();
        if wg == 0
            || wg > compose::MAX_WG_SIZE
            || wg > l.max_compute_invocations_per_workgroup
            || wg > l.max_compute_workgroup_size_x
        {
            return Err(GpuError::InvalidConfig {
                reason: format!(
                    "workgroup size {wg} must be in 1..={} on '{name}'",
                    l.max_compute_invocations_per_workgroup
                        .min(l.max_compute_workgroup_size_x)
                        .min(compose::MAX_WG_SIZE)
                ),
            });
        }
        if config.tile_width == 0 || !wg.is_multiple_of(config.tile_width) {
            return Err(GpuError::InvalidConfig {
                reason: format!(
                    "tile width {} must divide the workgroup size {wg}",
                    config.tile_width
                ),
            });
        }
        if matches!(config.kernel, Kernel::Subgroup) && !ctx.has_subgroups() {
            return Err(GpuError::MissingFeature {
                adapter: name,
                feature: "SUBGROUP",
                needed_for: "the subgroup packet kernel",
            });
        }
        if config.kernel == Kernel::Packet {
            if config.reduction == Reduction::Subgroup && !ctx.has_subgroups() {
                return Err(GpuError::MissingFeature {
                    adapter: name,
                    feature: "SUBGROUP",
                    needed_for: "the packet kernel's subgroup reduction",
                });
            }
            // sh_tris + sh_lanes (workgroup path) + the largest stack + scalars.
            let lanes = if config.reduction == Reduction::Workgroup {
                16
            } else {
                0
            };
            let need = wg * (48 + lanes) + 4 * compose::STACK_SIZES[2] + 64;
            if need > l.max_compute_workgroup_storage_size {
                return Err(GpuError::InvalidConfig {
                    reason: format!(
                        "packet size {wg} needs {need} bytes of workgroup memory; '{name}' \
                         allows {}",
                        l.max_compute_workgroup_storage_size
                    ),
                });
            }
        }
        let device = &ctx.device;
        let group0 = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("raypack dispatch"),
            entries: &[
                uniform_entry(GROUP0_BINDINGS[0]),
                uniform_entry(GROUP0_BINDINGS[1]),
                storage_entry(GROUP0_BINDINGS[2], true),
                storage_entry(GROUP0_BINDINGS[3], false),
                storage_entry(GROUP0_BINDINGS[4], false),
                storage_entry(GROUP0_BINDINGS[5], false),
            ],
        });
        let stats_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("raypack ray counters"),
            entries: &[storage_entry(0, false)],
        });
        let status = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("raypack status"),
            size: u64::from(STATUS_WORDS) * 4,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let dummy = |label| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: 64,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            })
        };
        let (dummy_rays, dummy_hits, dummy_bits) = (
            dummy("raypack unused rays"),
            dummy("raypack unused hits"),
            dummy("raypack unused bits"),
        );
        let dummy_uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("raypack unused camera"),
            size: size_of::<CameraParams>() as u64,
            usage: wgpu::BufferUsages::UNIFORM,
            mapped_at_creation: false,
        });
        Ok(Self {
            ctx: ctx.clone(),
            config,
            group0,
            stats_layout,
            status,
            dummy_rays,
            dummy_hits,
            dummy_bits,
            dummy_uniform,
            modules: Mutex::new(HashMap::new()),
            pipelines: Mutex::new(HashMap::new()),
        })
    }

    pub fn config(&self) -> &TraceConfig {
        &self.config
    }

    /// The status words the kernels report errors in ([`Tracer::check_status`] reads them).
    pub(crate) fn status_buffer(&self) -> &wgpu::Buffer {
        &self.status
    }

    /// Records one traversal dispatch into `encoder`, the counting variant writing each ray's
    /// counters to `stats` when given.
    #[expect(clippy::too_many_arguments, reason = "one dispatch's every input")]
    fn encode(
        &self,
        scene: &GpuScene,
        query: Query,
        source: &Source<'_>,
        out: &wgpu::Buffer,
        encoder: &mut wgpu::CommandEncoder,
        timestamps: Option<&wgpu::QuerySet>,
        stats: Option<&wgpu::Buffer>,
    ) -> Result<()> {
        let (rays_buf, ray_count, camera) = match source {
            Source::Rays { buffer, count } => (*buffer, *count, None),
            Source::Camera(c) => (&self.dummy_rays, 0, Some(*c)),
        };
        let pipeline = self.pipeline(scene, camera.is_some(), query, stats.is_some())?;
        let wg = self.config.workgroup_size;
        let groups = match camera {
            None => u64::from(ray_count).div_ceil(u64::from(wg)),
            Some(c) => {
                let th = wg / self.config.tile_width;
                u64::from(c.width.div_ceil(self.config.tile_width))
                    * u64::from(c.height.div_ceil(th))
            }
        };
        let (gx, gy) = grid(
            groups,
            self.ctx
                .device
                .limits()
                .max_compute_workgroups_per_dimension,
        )?;
        let params = TraceParams::for_scene(scene, ray_count);
        let device = &self.ctx.device;
        self.ctx.scoped("dispatch", || {
            let params_buf = self.ctx.uniform("raypack params", &params);
            let camera_buf = camera.map(|c| self.ctx.uniform("raypack camera", &c));
            let (hits, bits) = query.outputs(out, &self.dummy_hits, &self.dummy_bits);
            let bg = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("raypack dispatch"),
                layout: &self.group0,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: params_buf.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: camera_buf
                            .as_ref()
                            .unwrap_or(&self.dummy_uniform)
                            .as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: rays_buf.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: hits.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 4,
                        resource: bits.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 5,
                        resource: self.status.as_entire_binding(),
                    },
                ],
            });
            let mut pass = begin_pass(encoder, "raypack trace", timestamps);
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bg, &[]);
            pass.set_bind_group(1, &scene.bind_group, &[]);
            let stats_group = stats.map(|buf| {
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("raypack ray counters"),
                    layout: &self.stats_layout,
                    entries: &[wgpu::BindGroupEntry {
                        binding: 0,
                        resource: buf.as_entire_binding(),
                    }],
                })
            });
            if let Some(bg) = &stats_group {
                pass.set_bind_group(compose::STATS_GROUP, bg, &[]);
            } else if let Some(a) = &scene.alpha {
                pass.set_bind_group(compose::ALPHA_GROUP, &a.bind_group, &[]);
            }
            if gx > 0 {
                pass.dispatch_workgroups(gx, gy, 1);
            }
        })
    }

    /// Checks that `rays` holds `count` 32-byte rays as a storage buffer.
    pub(crate) fn check_rays(rays: &wgpu::Buffer, count: u32) -> Result<()> {
        Self::check_buffer(
            "rays",
            rays,
            u64::from(count) * 32,
            wgpu::BufferUsages::STORAGE,
        )
    }

    /// Checks that `buf` has `usage` and at least `needed` bytes (one, when `needed` is 0).
    pub(crate) fn check_buffer(
        what: &'static str,
        buf: &wgpu::Buffer,
        needed: u64,
        usage: wgpu::BufferUsages,
    ) -> Result<()> {
        if !buf.usage().contains(usage) {
            return Err(GpuError::BadBuffer {
                what,
                reason: format!("usage {:?} lacks {usage:?}", buf.usage()),
            });
        }
        if buf.size() < needed.max(1) {
            return Err(GpuError::BadBuffer {
                what,
                reason: format!("{} bytes, need {needed}", buf.size()),
            });
        }
        Ok(())
    }

    /// Checks that `out` holds `n` answers of `query`: 16-byte hits (`STORAGE`), or the
    /// occlusion bitset (`STORAGE | COPY_DST`), which is cleared on `encoder`.
    pub(crate) fn check_out(
        query: Query,
        out: &wgpu::Buffer,
        n: u64,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<()> {
        match query {
            Query::Closest => Self::check_buffer("hits", out, n * 16, wgpu::BufferUsages::STORAGE),
            Query::Any => {
                let words = n.div_ceil(32) * 4;
                let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
                Self::check_buffer("bits", out, words, usage)?;
                encoder.clear_buffer(out, 0, Some(words.next_multiple_of(4)));
                Ok(())
            }
        }
    }

    /// Records `query` over the caller's `count` rays into `out`, both checked first.
    fn encode_rays(
        &self,
        scene: &GpuScene,
        query: Query,
        rays: &wgpu::Buffer,
        out: &wgpu::Buffer,
        count: u32,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<()> {
        Self::check_rays(rays, count)?;
        Self::check_out(query, out, u64::from(count), encoder)?;
        let source = Source::Rays {
            buffer: rays,
            count,
        };
        self.encode(scene, query, &source, out, encoder, None, None)
    }

    /// Records closest-hit traversal of `count` rays from the caller's `rays` buffer
    /// (`STORAGE`, `count` × 32-byte [`Ray`]s) into `hits` (`STORAGE`, `count` × 16-byte
    /// [`Hit`]s) on `encoder`; nothing is read back.
    ///
    /// Errors: a wrong buffer (size, usage) or a kernel/layout mismatch is this call's `Err`;
    /// a kernel error (iteration cap, stack overflow: a corrupt tree) lands in the tracer's
    /// status buffer, where it stays, ORed with later ones, until [`Tracer::check_status`]
    /// reads and clears it. Call that after the submission; the next blocking call of this
    /// tracer ([`Tracer::intersect`], [`Tracer::occluded`]) reports it too. The results of a
    /// dispatch with an error are invalid. [`Accel`](crate::Accel)'s `*_into` calls track this
    /// for the caller ([`Accel::finish`](crate::Accel::finish)).
    pub fn intersect_buffers(
        &self,
        scene: &GpuScene,
        rays: &wgpu::Buffer,
        hits: &wgpu::Buffer,
        count: u32,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<()> {
        self.encode_rays(scene, Query::Closest, rays, hits, count, encoder)
    }

    /// Records any-hit traversal of `count` rays into the bitset `bits` (`STORAGE | COPY_DST`,
    /// `ceil(count / 32)` u32 words; bit `i % 32` of word `i / 32` is set when ray `i` is
    /// occluded). The words are cleared first, on the same encoder. Errors are reported as
    /// [`Tracer::intersect_buffers`]' are: kernel errors through the status buffer and
    /// [`Tracer::check_status`].
    pub fn occluded_buffers(
        &self,
        scene: &GpuScene,
        rays: &wgpu::Buffer,
        bits: &wgpu::Buffer,
        count: u32,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<()> {
        self.encode_rays(scene, Query::Any, rays, bits, count, encoder)
    }

    /// Records camera-ray generation and traversal in one dispatch (a workgroup per pixel
    /// tile). `out` receives `width × height` [`Hit`]s (closest) or the occlusion bitset (any;
    /// cleared first, needs `COPY_DST`), ray index `j * width + i`. Kernel errors go to the
    /// status buffer, as [`Tracer::intersect_buffers`]' do.
    pub fn trace_camera(
        &self,
        scene: &GpuScene,
        camera: &CameraParams,
        query: Query,
        out: &wgpu::Buffer,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<()> {
        let n = camera.pixel_count();
        if n > u64::from(u32::MAX) {
            return Err(GpuError::InvalidConfig {
                reason: format!("{n} pixels exceed 2^32"),
            });
        }
        Self::check_out(query, out, n, encoder)?;
        let source = Source::Camera(*camera);
        self.encode(scene, query, &source, out, encoder, None, None)
    }

    /// Reads and clears the status the kernels report; an error if any dispatch since the
    /// last check exceeded its iteration cap or overflowed its stack. Returns the largest
    /// per-packet iteration count seen (packet kernel only; 0 otherwise).
    pub fn check_status(&self, scene: &GpuScene) -> Result<u32> {
        let words: Vec<u32> = bytemuck::pod_collect_to_vec(
            &self
                .ctx
                .read_buffer(&self.status, u64::from(STATUS_WORDS) * 4)?,
        );
        self.ctx
            .queue
            .write_buffer(&self.status, 0, &[0u8; STATUS_WORDS as usize * 4]);
        let errors = words[STATUS_ERRORS as usize];
        if errors & STATUS_ITERATION_CAP != 0 {
            return Err(GpuError::IterationCap {
                cap: scene.iteration_cap(),
            });
        }
        if errors & STATUS_STACK_OVERFLOW != 0 {
            return Err(GpuError::StackOverflow {
                capacity: scene.stack_size,
            });
        }
        Ok(words[STATUS_MAX_ITERATIONS as usize])
    }

    /// Largest batch of rays one dispatch takes (a multiple of 32, so bitsets stay aligned).
    fn max_batch(&self) -> u64 {
        let l = self.ctx.device.limits();
        let by_binding = l.max_storage_buffer_binding_size.min(l.max_buffer_size) / 32;
        let by_grid = u64::from(l.max_compute_workgroups_per_dimension).pow(2)
            * u64::from(self.config.workgroup_size);
        (by_binding.min(by_grid).min(u64::from(u32::MAX)) / 32 * 32).max(32)
    }

    fn upload_rays(&self, rays: &[Ray]) -> Result<wgpu::Buffer> {
        self.ctx.scoped("ray upload", || {
            self.ctx
                .device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("raypack rays"),
                    contents: bytemuck::cast_slice(rays),
                    usage: wgpu::BufferUsages::STORAGE,
                })
        })
    }

    fn output_buffer(&self, bytes: u64) -> Result<wgpu::Buffer> {
        self.ctx.scoped("output allocation", || {
            self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("raypack output"),
                size: bytes.max(16).next_multiple_of(16),
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })
    }

    fn run_batches(
        &self,
        scene: &GpuScene,
        rays: &[Ray],
        query: Query,
        mut sink: impl FnMut(usize, &[u8]),
    ) -> Result<()> {
        let batch = self.max_batch() as usize;
        for (bi, chunk) in rays.chunks(batch).enumerate() {
            let count = chunk.len() as u32;
            let rays_buf = self.upload_rays(chunk)?;
            let bytes = match query {
                Query::Closest => u64::from(count) * 16,
                Query::Any => u64::from(count).div_ceil(32) * 4,
            };
            let out = self.output_buffer(bytes)?;
            let mut enc = self.ctx.device.create_command_encoder(&Default::default());
            match query {
                Query::Closest => {
                    self.intersect_buffers(scene, &rays_buf, &out, count, &mut enc)?
                }
                Query::Any => self.occluded_buffers(scene, &rays_buf, &out, count, &mut enc)?,
            }
            self.ctx.submit(enc.finish())?;
            let data = self.ctx.read_buffer(&out, bytes.next_multiple_of(4))?;
            self.check_status(scene)?;
            sink(bi * batch, &data[..bytes as usize]);
        }
        Ok(())
    }

    /// Closest hit of every ray (uploads, traces, reads back; split into batches as the
    /// adapter's limits require).
    pub fn intersect(&self, scene: &GpuScene, rays: &[Ray]) -> Result<Vec<Hit>> {
        let mut out = Vec::with_capacity(rays.len());
        self.run_batches(scene, rays, Query::Closest, |_, data| {
            out.extend_from_slice(&bytemuck::pod_collect_to_vec::<u8, Hit>(data));
        })?;
        Ok(out)
    }

    /// Occlusion of every ray as a bitset: bit `i % 32` of word `i / 32` is set when ray `i`
    /// hits anything in `(tmin, tmax)`.
    pub fn occluded(&self, scene: &GpuScene, rays: &[Ray]) -> Result<Vec<u32>> {
        let mut out = vec![0u32; rays.len().div_ceil(32)];
        self.run_batches(scene, rays, Query::Any, |first, data| {
            let words: Vec<u32> = bytemuck::pod_collect_to_vec(data);
            let w0 = first / 32;
            out[w0..w0 + words.len()].copy_from_slice(&words);
        })?;
        Ok(out)
    }

    /// Camera rays generated and traced on the GPU, read back: `width × height` hits.
    pub fn intersect_camera(&self, scene: &GpuScene, camera: &CameraParams) -> Result<Vec<Hit>> {
        let n = camera.pixel_count();
        let out = self.output_buffer(n * 16)?;
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        self.trace_camera(scene, camera, Query::Closest, &out, &mut enc)?;
        self.ctx.submit(enc.finish())?;
        let data = self.ctx.read_buffer(&out, n * 16)?;
        self.check_status(scene)?;
        Ok(bytemuck::pod_collect_to_vec(&data))
    }
}
