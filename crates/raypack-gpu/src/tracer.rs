//! Kernel selection, cached pipelines, dispatch and readback, GPU timing.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use raypack_bvh::traverse::{TraceOptions, TriangleTest};
use raypack_bvh::{Hit, Ray};
use wgpu::util::DeviceExt as _;

use crate::compose::{
    self, STATUS_ERRORS, STATUS_ITERATION_CAP, STATUS_MAX_ITERATIONS, STATUS_STACK_OVERFLOW,
    STATUS_WORDS, ShaderKernel, ShaderRaySource, ShaderReduction, ShaderVariant,
};
use crate::{CameraParams, GpuContext, GpuError, GpuScene, Result, TraceParams};

/// Which traversal kernel runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// `trace_single`: one ray per invocation, private stack, child pairs read as one 64-byte
    /// node with each child's reference carried (`shaders/traverse.wgsl`).
    #[default]
    Single,
    /// `trace_packet`: a workgroup per packet (Günther et al. 2007), one shared stack in
    /// workgroup memory, votes reduced by [`Reduction`].
    Packet,
    /// `trace_plain`: the unoptimised single-ray baseline every benchmark reports next to the
    /// others (PEERS.md's "plain kernel" floor).
    Plain,
    /// `trace_subgroup`: packets of one subgroup, a stack replicated in every lane (no
    /// barriers, no workgroup memory), and a fall-back to the single-ray loop when fewer than
    /// [`Tuning::split_percent`] of the lanes are active (needs `Features::SUBGROUP`).
    Subgroup,
    /// Picks per ray source, from the measurements in benches/NOTES.md: see
    /// [`Kernel::resolve`].
    Auto,
    /// `trace_wide`: one ray per invocation over a 4-wide BVH (a scene uploaded with
    /// [`GpuScene::new_wide`]): half the steps of the binary tree, four box tests per step.
    Wide,
}

impl Kernel {
    /// The kernel [`Kernel::Auto`] runs for camera rays (`camera`) or ray buffers, on a device
    /// with or without subgroups; other kernels return themselves.
    ///
    /// The choice is measured, per ray type (benches/NOTES.md, H100, session 2): `Single` was the
    /// fastest for camera rays (scattered copies and a framed object), shadow, AO and diffuse
    /// rays alike — `Subgroup` reached 0.75–0.89× of it and `Packet` 0.1–0.5×; on lavapipe
    /// (subgroups of 8) `Single` wins too. So `Auto` is `Single` everywhere today; the table
    /// lives here so that a device where packets win changes one line.
    pub fn resolve(self, _camera: bool, _has_subgroups: bool) -> Kernel {
        match self {
            Kernel::Auto => Kernel::Single,
            k => k,
        }
    }
}

/// Knobs of the kernels' inner loops; each one's speed and accuracy is measured in
/// benches/NOTES.md. Defaults are the measured best that keeps results equal to the CPU
/// reference's.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Tuning {
    /// `fma(b, 1/d, -o/d)` slabs: 8–15 % faster on the H100 and no measured change in the
    /// GPU-vs-CPU mismatch counts of `standard` on the PEERS inputs (benches/NOTES.md), but
    /// they round differently from the CPU reference's slabs and skip its on-plane handling of
    /// axis-parallel rays. On by default; ignored (off) with conservative slabs and with the
    /// watertight test, so watertight and robust keep the exact, conservative slab test.
    pub fast_box: bool,
    /// [`Kernel::Subgroup`]: split the packet into single rays when fewer than this percentage
    /// of the subgroup's lanes are active in the node it enters (0: never split).
    pub split_percent: u32,
    /// Compile the kernel with a stack of at least this many entries (0: what the tree's depth
    /// needs; the plain and workgroup-packet kernels round up to `compose::STACK_SIZES`). For
    /// measuring what the stack's size costs: WGSL zero-initialises it for every ray.
    pub min_stack: u32,
    /// Keep the single-ray stack in workgroup memory (a slice per lane) instead of private
    /// arrays, which WGSL zero-fills for every ray. Taken only where it fits: workgroups of at
    /// most `compose::STACK_LANES` and the adapter's workgroup memory; else private.
    pub workgroup_stack: bool,
    /// Stack entries carry the ray's entry distance (8 bytes; popped entries beyond the closest
    /// hit are skipped without a load). `false`: node indices only (4 bytes, half the per-ray
    /// zero-fill) and a popped node's box is tested again.
    pub stack_distances: bool,
    /// Compile the kernel with raypack's own naga call (src/spirv.rs) and hand the SPIR-V to
    /// the driver as it is (`Features::PASSTHROUGH_SHADERS`) instead of through wgpu's shader
    /// path: the same WGSL, the same naga, the same runtime checks as
    /// [`TraceConfig::bounds_checks`] asks for. Alone it is the control for `uninit_stack`.
    pub own_spirv: bool,
    /// Leave the private ray stack uninitialised (implies `own_spirv`; the kernels on
    /// shaders/traverse.wgsl only): WGSL zero-fills it for every ray that enters the root and
    /// no WGSL construct avoids that, so the SPIR-V's initializer is removed
    /// (`spirv::strip_array_initializers`). Sound because an entry is read only below the stack
    /// pointer, which `stack_init` sets to 0: every entry read was pushed first. On by default:
    /// +2–6 % on every PEERS input, +10 % on the framed bunny, identical hits (H100, session 3,
    /// benches/NOTES.md). A device without `PASSTHROUGH_SHADERS` runs the zero-filled stack.
    pub uninit_stack: bool,
}

impl Default for Tuning {
    fn default() -> Self {
        Self {
            fast_box: true,
            // Measured on the H100 (benches/NOTES.md, call 8): splitting as soon as one lane
            // leaves the packet beat 75 % and 25 % on every input (+3–13 % over 25 %).
            split_percent: 100,
            min_stack: 0,
            workgroup_stack: false,
            stack_distances: true,
            own_spirv: false,
            uninit_stack: true,
        }
    }
}

/// How `trace_packet` reduces its votes (ignored by [`Kernel::Single`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Reduction {
    /// Subgroup operations (`Features::SUBGROUP`) combined across subgroups by atomics.
    Subgroup,
    /// Workgroup memory only; always available.
    #[default]
    Workgroup,
}

impl Reduction {
    /// [`Reduction::Subgroup`] when the device has subgroups, else [`Reduction::Workgroup`].
    pub fn best(ctx: &GpuContext) -> Self {
        if ctx.has_subgroups() {
            Self::Subgroup
        } else {
            Self::Workgroup
        }
    }
}

/// Closest hit or any hit (occlusion).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Query {
    #[default]
    Closest,
    Any,
}

/// Everything that selects a kernel variant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TraceConfig {
    pub kernel: Kernel,
    pub reduction: Reduction,
    /// Triangle test and slab conservativeness, as for the CPU reference.
    pub options: TraceOptions,
    /// Invocations per workgroup; the packet size of [`Kernel::Packet`].
    pub workgroup_size: u32,
    /// Width of the pixel tile a workgroup covers for camera rays; must divide
    /// `workgroup_size` (tile height = `workgroup_size / tile_width`).
    pub tile_width: u32,
    /// wgpu's shader runtime checks (buffer bounds clamping, loop bounding, integer-division
    /// guards). `false` creates the modules with `create_shader_module_trusted` and
    /// [`wgpu::ShaderRuntimeChecks::unchecked`]: sound because every index the kernels read
    /// through comes from a tree that passed `validate()` before upload (child and triangle
    /// ranges in bounds), ray indices are checked against the ray count, and every loop is
    /// bounded by `params.iteration_cap` or a constant. A speed/safety knob: measured in
    /// benches/NOTES.md.
    pub bounds_checks: bool,
    /// Inner-loop knobs.
    pub tuning: Tuning,
}

impl Default for TraceConfig {
    /// Single-ray kernel, workgroups of 64 (8×8 tiles), standard triangle test.
    fn default() -> Self {
        Self {
            kernel: Kernel::Single,
            reduction: Reduction::Workgroup,
            options: TraceOptions::default(),
            workgroup_size: 64,
            tile_width: 8,
            bounds_checks: true,
            tuning: Tuning::default(),
        }
    }
}

impl TraceConfig {
    /// The packet kernel with the given reduction and packet size (tiles `8 × size / 8`).
    pub fn packet(reduction: Reduction, packet_size: u32) -> Self {
        Self {
            kernel: Kernel::Packet,
            reduction,
            workgroup_size: packet_size,
            tile_width: 8.min(packet_size.max(1)),
            ..Self::default()
        }
    }

    /// The usual configuration of `kernel` on this device: packets of 64 (8×8 tiles) with the
    /// best reduction for [`Kernel::Packet`], workgroups of 64 for the others.
    pub fn for_kernel(kernel: Kernel, ctx: &GpuContext) -> Self {
        match kernel {
            Kernel::Packet => Self::packet(Reduction::best(ctx), 64),
            k => Self {
                kernel: k,
                ..Self::default()
            },
        }
    }

    /// Every kernel (and each reduction of the workgroup packet kernel) this device runs, with
    /// a short name: what `raypack verify` and the GPU examples check against the CPU.
    pub fn every_kernel(ctx: &GpuContext) -> Vec<(&'static str, Self)> {
        let mut v = vec![
            ("plain", Self::for_kernel(Kernel::Plain, ctx)),
            ("single", Self::for_kernel(Kernel::Single, ctx)),
            ("packet/workgroup", Self::packet(Reduction::Workgroup, 64)),
        ];
        if ctx.has_subgroups() {
            v.push(("packet/subgroup", Self::packet(Reduction::Subgroup, 64)));
            v.push(("subgroup", Self::for_kernel(Kernel::Subgroup, ctx)));
        }
        if ctx.has_passthrough() {
            // The defaults compile through raypack's own SPIR-V; keep wgpu's path checked too.
            let zerofill = |kernel| {
                let mut c = Self::for_kernel(kernel, ctx);
                c.tuning.uninit_stack = false;
                c
            };
            v.push(("single+zerofill", zerofill(Kernel::Single)));
            if ctx.has_subgroups() {
                v.push(("subgroup+zerofill", zerofill(Kernel::Subgroup)));
            }
        }
        v
    }

    #[must_use]
    pub fn with_options(mut self, options: TraceOptions) -> Self {
        self.options = options;
        self
    }
}

/// Where a timing came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimingSource {
    /// GPU timestamp queries around the compute pass.
    Timestamps,
    /// Wall clock around submit + wait (the device has no `TIMESTAMP_QUERY`).
    WallClock,
}

/// The result of [`Tracer::trace_timed`].
#[derive(Clone, Debug)]
pub struct TimedRun {
    /// Median over the repeats, in milliseconds.
    pub median_ms: f64,
    /// Every repeat, in milliseconds, in run order.
    pub runs_ms: Vec<f64>,
    pub source: TimingSource,
    /// Rays traced per repeat.
    pub rays: u64,
    /// The answers of the last repeat: hits (closest) or occlusion bits as `prim != MISS`
    /// hits with `t = 0` (any-hit).
    pub hits: Vec<Hit>,
}

impl TimedRun {
    /// Million rays per second at the median time.
    pub fn mrays_per_s(&self) -> f64 {
        if self.median_ms > 0.0 {
            self.rays as f64 / (self.median_ms * 1e3)
        } else {
            0.0
        }
    }
}

/// Least wall time [`Tracer::trace_timed`] warms the GPU up for before timing.
pub const WARMUP_MIN: std::time::Duration = std::time::Duration::from_millis(200);
/// Most warm-up runs (bounds the warm-up of very short dispatches on slow devices).
const MAX_WARMUP_RUNS: u32 = 10_000;

/// What [`Tracer::trace_timed`] traces.
#[derive(Clone, Copy, Debug)]
pub enum TimedWork<'a> {
    Rays(&'a [Ray]),
    Camera(CameraParams),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct PipelineKey {
    variant: ShaderVariant,
    query: Query,
    test: TriangleTest,
    conservative: bool,
    workgroup_size: u32,
    tile_width: u32,
    tuning: Tuning,
}

/// Runs traversal kernels; pipelines are compiled once per variant and cached.
#[derive(Debug)]
pub struct Tracer {
    ctx: GpuContext,
    config: TraceConfig,
    group0: wgpu::BindGroupLayout,
    status: wgpu::Buffer,
    /// Stand-ins for the bindings a variant does not use (each binding needs a buffer, and a
    /// buffer may not be bound read-only and read-write in one dispatch).
    dummy_rays: wgpu::Buffer,
    dummy_hits: wgpu::Buffer,
    dummy_bits: wgpu::Buffer,
    dummy_uniform: wgpu::Buffer,
    modules: Mutex<HashMap<ShaderVariant, wgpu::ShaderModule>>,
    pipelines: Mutex<HashMap<PipelineKey, Arc<wgpu::ComputePipeline>>>,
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
        if config.tuning.own_spirv && !ctx.has_passthrough() {
            return Err(GpuError::MissingFeature {
                adapter: name,
                feature: "PASSTHROUGH_SHADERS",
                needed_for: "kernels compiled by raypack (own SPIR-V)",
            });
        }
        if config.tuning.split_percent > 100 {
            return Err(GpuError::InvalidConfig {
                reason: format!(
                    "split percentage {} must be in 0..=100",
                    config.tuning.split_percent
                ),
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

    fn variant(&self, scene: &GpuScene, source: ShaderRaySource) -> ShaderVariant {
        let (node_chunks, tri_chunks) = scene.chunks();
        let kernel = self
            .config
            .kernel
            .resolve(source == ShaderRaySource::Camera, self.ctx.has_subgroups());
        let shader_kernel = match kernel {
            Kernel::Plain => ShaderKernel::TracePlain,
            Kernel::Single | Kernel::Auto => ShaderKernel::TraceSingle,
            Kernel::Subgroup => ShaderKernel::TraceSubgroup,
            Kernel::Packet => ShaderKernel::TracePacket,
            Kernel::Wide => ShaderKernel::TraceWide,
        };
        let mut v = ShaderVariant {
            kernel: shader_kernel,
            reduction: match (kernel, self.config.reduction) {
                (Kernel::Packet, Reduction::Subgroup) | (Kernel::Subgroup, _) => {
                    ShaderReduction::Subgroup
                }
                _ => ShaderReduction::Workgroup,
            },
            source,
            stack_size: 0,
            node_chunks,
            tri_chunks,
            workgroup_stack: false,
            stack_distances: true,
            indexed_triangles: scene.is_indexed(),
        };
        // WGSL zero-fills a private stack for every ray, so its size is a cost: the kernels on
        // traverse.wgsl get exactly what the tree can push (benches/NOTES.md); the baseline and
        // the workgroup packet kernel keep the fixed sizes.
        let tuning = &self.config.tuning;
        if v.on_traverse() {
            v.stack_size = scene.stack_need.max(tuning.min_stack.next_multiple_of(4));
            v.workgroup_stack = tuning.workgroup_stack
                && self.config.workgroup_size <= compose::STACK_LANES
                && v.stack_size <= compose::STACK_SIZES[1]
                && compose::workgroup_stack_bytes(v.stack_size)
                    <= self.ctx.device.limits().max_compute_workgroup_storage_size;
            v.stack_distances = tuning.stack_distances;
        } else {
            v.stack_size = compose::STACK_SIZES
                .iter()
                .copied()
                .find(|&s| s >= scene.stack_size.max(tuning.min_stack))
                .unwrap_or(scene.stack_size);
        }
        v
    }

    /// The cached pipeline of a variant, compiling it on first use.
    fn pipeline(
        &self,
        scene: &GpuScene,
        source: ShaderRaySource,
        query: Query,
    ) -> Result<Arc<wgpu::ComputePipeline>> {
        let wide_kernel = self.config.kernel == Kernel::Wide;
        if wide_kernel != scene.is_wide() {
            return Err(GpuError::InvalidConfig {
                reason: if wide_kernel {
                    "the wide kernel needs a 4-wide scene (GpuScene::new_wide)".into()
                } else {
                    format!(
                        "a 4-wide scene needs the wide kernel, not {:?}",
                        self.config.kernel
                    )
                },
            });
        }
        let variant = self.variant(scene, source);
        let key = PipelineKey {
            variant,
            query,
            test: self.config.options.test,
            conservative: self.config.options.conservative_slabs,
            workgroup_size: self.config.workgroup_size,
            tile_width: self.config.tile_width,
            tuning: self.config.tuning,
        };
        let mut pipelines = self.pipelines.lock().map_err(|_| GpuError::Wgpu {
            during: "pipeline cache",
            message: "a thread panicked while holding the cache".into(),
        })?;
        if let Some(p) = pipelines.get(&key) {
            return Ok(p.clone());
        }
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        let mut constants = vec![
            ("WG_SIZE", f64::from(key.workgroup_size)),
            ("TILE_W", f64::from(key.tile_width)),
            ("ANY_HIT", flag(query == Query::Any)),
            ("WATERTIGHT", flag(key.test == TriangleTest::Watertight)),
            ("CONSERVATIVE", flag(key.conservative)),
        ];
        // Overrides only the kernels built on shaders/traverse.wgsl declare.
        if variant.on_traverse() {
            // Watertight modes always use Ize's conservative far distance (ray_box.wgsl).
            let fast_box =
                key.tuning.fast_box && !key.conservative && key.test == TriangleTest::Standard;
            constants.push(("FAST_BOX", flag(fast_box)));
        }
        if variant.kernel == ShaderKernel::TraceSubgroup {
            constants.push(("SPLIT_PERCENT", f64::from(key.tuning.split_percent)));
        }
        let uninit = key.tuning.uninit_stack
            && variant.on_traverse()
            && !variant.workgroup_stack
            && self.ctx.has_passthrough();
        let own = key.tuning.own_spirv || uninit;
        // Our own SPIR-V comes with its overrides resolved.
        let (module, constants) = if own {
            let scene_bindings = scene.binding_numbers();
            let layouts: [&[u32]; 2] = [&GROUP0_BINDINGS, &scene_bindings];
            let module = self.own_module(&variant, &constants, &layouts, uninit)?;
            (module, Vec::new())
        } else {
            (self.module(&variant)?, constants)
        };
        let device = &self.ctx.device;
        let pipeline = self.ctx.scoped("pipeline creation", || {
            let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("raypack trace"),
                bind_group_layouts: &[Some(&self.group0), Some(&scene.layout)],
                immediate_size: 0,
            });
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(&variant.label()),
                layout: Some(&layout),
                module: &module,
                entry_point: Some(variant.entry_point()),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &constants,
                    // The workgroup stack writes every entry before reading it; zero-filling
                    // it would cost what moving it out of private memory saves.
                    zero_initialize_workgroup_memory: !variant.workgroup_stack,
                },
                cache: None,
            })
        })?;
        let pipeline = Arc::new(pipeline);
        pipelines.insert(key, pipeline.clone());
        log::debug!(
            "compiled {} ({query:?}, {:?})",
            variant.label(),
            self.config.options
        );
        Ok(pipeline)
    }

    fn module(&self, variant: &ShaderVariant) -> Result<wgpu::ShaderModule> {
        let mut modules = self.modules.lock().map_err(|_| GpuError::Wgpu {
            during: "shader cache",
            message: "a thread panicked while holding the cache".into(),
        })?;
        if let Some(m) = modules.get(variant) {
            return Ok(m.clone());
        }
        let composed = compose::compose(variant);
        let desc = wgpu::ShaderModuleDescriptor {
            label: Some(&variant.label()),
            source: wgpu::ShaderSource::Wgsl(composed.source.into()),
        };
        let module = self.ctx.scoped("shader module creation", || {
            if self.config.bounds_checks {
                self.ctx.device.create_shader_module(desc)
            } else {
                // SAFETY: see `TraceConfig::bounds_checks`: indices come from a validated tree
                // and checked ray counts, and every loop has a bound.
                unsafe {
                    self.ctx
                        .device
                        .create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked())
                }
            }
        })?;
        modules.insert(*variant, module.clone());
        Ok(module)
    }

    /// `variant` compiled by `spirv::compile` with `constants` and passed to the driver as it
    /// is (see [`Tuning::own_spirv`]); one module per pipeline, as the overrides are baked in.
    fn own_module(
        &self,
        variant: &ShaderVariant,
        constants: &[(&str, f64)],
        layouts: &[&[u32]],
        uninit_stack: bool,
    ) -> Result<wgpu::ShaderModule> {
        let composed = compose::compose(variant);
        let opts = crate::spirv::SpirvOptions {
            bounds_checks: self.config.bounds_checks,
            uninit_arrays: uninit_stack,
            zero_init_workgroup: !variant.workgroup_stack,
        };
        let entry = variant.entry_point();
        let (words, stripped) =
            crate::spirv::compile(&composed.source, entry, constants, layouts, opts).map_err(
                |message| GpuError::Wgpu {
                    during: "SPIR-V generation",
                    message,
                },
            )?;
        if uninit_stack && stripped == 0 {
            return Err(GpuError::Wgpu {
                during: "SPIR-V generation",
                message: format!("{}: found no stack initializer to remove", variant.label()),
            });
        }
        log::debug!(
            "{}: own SPIR-V, {} words, {stripped} array initializers removed",
            variant.label(),
            words.len()
        );
        let label = variant.label();
        let desc = wgpu::ShaderModuleDescriptorPassthrough {
            label: Some(&label),
            entry_points: std::borrow::Cow::Owned(vec![wgpu::PassthroughShaderEntryPoint {
                name: entry.into(),
                workgroup_size: (self.config.workgroup_size, 1, 1),
            }]),
            spirv: Some(std::borrow::Cow::Owned(words)),
            ..Default::default()
        };
        self.ctx.scoped("shader module creation", || {
            // SAFETY: the words are naga's own output for a module that naga validated, with
            // the runtime checks `TraceConfig::bounds_checks` asks for; the only edit removes
            // initializers of stacks that are written before they are read (`Tuning`).
            unsafe { self.ctx.device.create_shader_module_passthrough(desc) }
        })
    }

    /// Records one traversal dispatch into `encoder`.
    fn encode(
        &self,
        scene: &GpuScene,
        query: Query,
        source: &Source<'_>,
        out: &wgpu::Buffer,
        encoder: &mut wgpu::CommandEncoder,
        timestamps: Option<&wgpu::QuerySet>,
    ) -> Result<()> {
        let (src_kind, rays_buf, ray_count, camera) = match source {
            Source::Rays { buffer, count } => (ShaderRaySource::Buffer, *buffer, *count, None),
            Source::Camera(c) => (ShaderRaySource::Camera, &self.dummy_rays, 0, Some(*c)),
        };
        let pipeline = self.pipeline(scene, src_kind, query)?;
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
        let params = TraceParams {
            ray_count,
            node_count: scene.node_count,
            iteration_cap: scene.iteration_cap(),
            node_chunk_len: scene.node_chunk_len,
            tri_chunk_len: scene.tri_chunk_len,
            tri_count: scene.tri_count,
            pad0: 0,
            pad1: 0,
        };
        let device = &self.ctx.device;
        self.ctx.scoped("dispatch", || {
            let params_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("raypack params"),
                contents: bytemuck::bytes_of(&params),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let camera_buf = camera.map(|c| {
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("raypack camera"),
                    contents: bytemuck::bytes_of(&c),
                    usage: wgpu::BufferUsages::UNIFORM,
                })
            });
            let (hits, bits) = match query {
                Query::Closest => (out, &self.dummy_bits),
                Query::Any => (&self.dummy_hits, out),
            };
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
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("raypack trace"),
                timestamp_writes: timestamps.map(|q| wgpu::ComputePassTimestampWrites {
                    query_set: q,
                    beginning_of_pass_write_index: Some(0),
                    end_of_pass_write_index: Some(1),
                }),
            });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bg, &[]);
            pass.set_bind_group(1, &scene.bind_group, &[]);
            if gx > 0 {
                pass.dispatch_workgroups(gx, gy, 1);
            }
        })
    }

    fn check_buffer(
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

    /// Records closest-hit traversal of `count` rays from the caller's `rays` buffer
    /// (`STORAGE`, `count` × 32-byte [`Ray`]s) into `hits` (`STORAGE`, `count` × 16-byte
    /// [`Hit`]s) on `encoder`; nothing is read back. Call [`Tracer::check_status`] after the
    /// submission to learn whether the traversal hit an error.
    pub fn intersect_buffers(
        &self,
        scene: &GpuScene,
        rays: &wgpu::Buffer,
        hits: &wgpu::Buffer,
        count: u32,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<()> {
        Self::check_buffer(
            "rays",
            rays,
            u64::from(count) * 32,
            wgpu::BufferUsages::STORAGE,
        )?;
        Self::check_buffer(
            "hits",
            hits,
            u64::from(count) * 16,
            wgpu::BufferUsages::STORAGE,
        )?;
        self.encode(
            scene,
            Query::Closest,
            &Source::Rays {
                buffer: rays,
                count,
            },
            hits,
            encoder,
            None,
        )
    }

    /// Records any-hit traversal of `count` rays into the bitset `bits` (`STORAGE | COPY_DST`,
    /// `ceil(count / 32)` u32 words; bit `i % 32` of word `i / 32` is set when ray `i` is
    /// occluded). The words are cleared first, on the same encoder.
    pub fn occluded_buffers(
        &self,
        scene: &GpuScene,
        rays: &wgpu::Buffer,
        bits: &wgpu::Buffer,
        count: u32,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<()> {
        let words = u64::from(count).div_ceil(32) * 4;
        Self::check_buffer(
            "rays",
            rays,
            u64::from(count) * 32,
            wgpu::BufferUsages::STORAGE,
        )?;
        Self::check_buffer(
            "bits",
            bits,
            words,
            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        )?;
        encoder.clear_buffer(bits, 0, Some(words.next_multiple_of(4)));
        self.encode(
            scene,
            Query::Any,
            &Source::Rays {
                buffer: rays,
                count,
            },
            bits,
            encoder,
            None,
        )
    }

    /// Records camera-ray generation and traversal in one dispatch (a workgroup per pixel
    /// tile). `out` receives `width × height` [`Hit`]s (closest) or the occlusion bitset (any;
    /// cleared first, needs `COPY_DST`), ray index `j * width + i`.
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
        match query {
            Query::Closest => {
                Self::check_buffer("hits", out, n * 16, wgpu::BufferUsages::STORAGE)?;
            }
            Query::Any => {
                let words = n.div_ceil(32) * 4;
                Self::check_buffer(
                    "bits",
                    out,
                    words,
                    wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                )?;
                encoder.clear_buffer(out, 0, Some(words.next_multiple_of(4)));
            }
        }
        self.encode(scene, query, &Source::Camera(*camera), out, encoder, None)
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

    /// GPU time of tracing `work`: `warmup` untimed runs, then `repeats` timed ones (GPU
    /// timestamps around the compute pass when the device has `TIMESTAMP_QUERY`, else the
    /// wall clock around submit + wait); the median is reported.
    pub fn trace_timed(
        &self,
        scene: &GpuScene,
        query: Query,
        work: TimedWork<'_>,
        warmup: u32,
        repeats: u32,
    ) -> Result<TimedRun> {
        let repeats = repeats.max(1);
        let ray_buf;
        let source = match work {
            TimedWork::Rays(rays) => {
                let count = u32::try_from(rays.len())
                    .ok()
                    .filter(|&c| u64::from(c) <= self.max_batch());
                let Some(count) = count else {
                    return Err(GpuError::InvalidConfig {
                        reason: format!(
                            "{} rays exceed one dispatch ({}); time smaller batches",
                            rays.len(),
                            self.max_batch()
                        ),
                    });
                };
                ray_buf = self.upload_rays(rays)?;
                Source::Rays {
                    buffer: &ray_buf,
                    count,
                }
            }
            TimedWork::Camera(c) => Source::Camera(c),
        };
        let n = source.rays();
        let bytes = match query {
            Query::Closest => n * 16,
            Query::Any => n.div_ceil(32) * 4,
        };
        let out = self.output_buffer(bytes)?;
        let device = &self.ctx.device;
        let ts = self.ctx.has_timestamps();
        let (query_set, resolve) = if ts {
            let qs = device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("raypack timing"),
                ty: wgpu::QueryType::Timestamp,
                count: 2,
            });
            let rb = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("raypack timing resolve"),
                size: 16,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            (Some(qs), Some(rb))
        } else {
            (None, None)
        };
        let period_ns = f64::from(self.ctx.queue.get_timestamp_period());
        let mut runs = Vec::with_capacity(repeats as usize);
        // Warm up for at least `warmup` runs and WARMUP_MIN of wall time: a GPU idling between
        // short dispatches sits at a low clock (seen: 375 MHz of 1,980 on the H100), and a
        // sub-millisecond kernel timed right after a pause measures the clock ramp.
        let warm_start = Instant::now();
        let mut warm = 0u32;
        while warm < warmup || (warm < MAX_WARMUP_RUNS && warm_start.elapsed() < WARMUP_MIN) {
            let mut enc = device.create_command_encoder(&Default::default());
            self.encode(scene, query, &source, &out, &mut enc, None)?;
            self.ctx.submit(enc.finish())?;
            self.ctx.wait()?;
            warm += 1;
        }
        for i in warmup..warmup + repeats {
            let mut enc = device.create_command_encoder(&Default::default());
            if query == Query::Any {
                enc.clear_buffer(&out, 0, None);
            }
            self.encode(scene, query, &source, &out, &mut enc, query_set.as_ref())?;
            if let (Some(qs), Some(rb)) = (&query_set, &resolve) {
                enc.resolve_query_set(qs, 0..2, rb, 0);
            }
            let t0 = Instant::now();
            self.ctx.submit(enc.finish())?;
            self.ctx.wait()?;
            let wall_ms = t0.elapsed().as_secs_f64() * 1e3;
            let ms = match &resolve {
                Some(rb) => {
                    let t: Vec<u64> = bytemuck::pod_collect_to_vec(&self.ctx.read_buffer(rb, 16)?);
                    t[1].saturating_sub(t[0]) as f64 * period_ns / 1e6
                }
                None => wall_ms,
            };
            if i >= warmup {
                runs.push(ms);
            }
        }
        self.check_status(scene)?;
        let data = self.ctx.read_buffer(&out, bytes.next_multiple_of(4))?;
        let hits = match query {
            Query::Closest => bytemuck::pod_collect_to_vec(&data[..bytes as usize]),
            Query::Any => {
                let words: Vec<u32> = bytemuck::pod_collect_to_vec(&data[..bytes as usize]);
                (0..n as usize)
                    .map(|i| {
                        if words[i / 32] >> (i % 32) & 1 == 1 {
                            Hit {
                                t: 0.0,
                                prim: 0,
                                u: 0.0,
                                v: 0.0,
                            }
                        } else {
                            Hit::MISS
                        }
                    })
                    .collect()
            }
        };
        let mut sorted = runs.clone();
        sorted.sort_by(f64::total_cmp);
        let median_ms = if sorted.len() % 2 == 1 {
            sorted[sorted.len() / 2]
        } else {
            0.5 * (sorted[sorted.len() / 2 - 1] + sorted[sorted.len() / 2])
        };
        Ok(TimedRun {
            median_ms,
            runs_ms: runs,
            source: if ts {
                TimingSource::Timestamps
            } else {
                TimingSource::WallClock
            },
            rays: n,
            hits,
        })
    }
}
