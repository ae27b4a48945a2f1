//! The tracer's pipelines: which variant a scene gets, its overrides, and the cached shader
//! modules (wgpu's WGSL path, or raypack's own SPIR-V with the stack left uninitialised).

use std::sync::Arc;

use raypack_bvh::traverse::TriangleTest;

use super::{GROUP0_BINDINGS, Tracer};
use crate::compose::{self, ShaderKernel, ShaderReduction, ShaderVariant};
use crate::{GpuContext, GpuError, GpuScene, Kernel, Query, Reduction, Result, TraceConfig};

/// Everything a compiled pipeline depends on: the variant and the values of its overrides.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(super) struct PipelineKey {
    variant: ShaderVariant,
    query: Query,
    camera: bool,
    test: TriangleTest,
    conservative: bool,
    workgroup_size: u32,
    tile_width: u32,
    /// Chunks of the scene's node and triangle arrays (`NODE_CHUNKS`, `TRI_CHUNKS`).
    chunks: (u32, u32),
    /// The packet kernel's workgroup stack (`STACK_SIZE` there is an override).
    packet_stack: u32,
    uninit_stack: bool,
}

impl Tracer {
    /// The variant this tracer's kernel takes on `scene` ([`ShaderVariant::for_scene`]).
    fn variant(&self, scene: &GpuScene) -> ShaderVariant {
        let kernel = match self.config.kernel {
            Kernel::Plain => ShaderKernel::TracePlain,
            Kernel::Single => ShaderKernel::TraceSingle,
            Kernel::Subgroup => ShaderKernel::TraceSubgroup,
            Kernel::Packet => ShaderKernel::TracePacket,
            Kernel::Wide => ShaderKernel::TraceWide,
            Kernel::Cwbvh => ShaderKernel::TraceCwbvh,
        };
        let reduction = match self.config.reduction {
            Reduction::Subgroup => ShaderReduction::Subgroup,
            Reduction::Workgroup => ShaderReduction::Workgroup,
        };
        ShaderVariant::for_scene(kernel, reduction, &scene.shape())
    }

    /// The cached pipeline of a variant (its counting variant with `stats`), compiling it on
    /// first use.
    pub(super) fn pipeline(
        &self,
        scene: &GpuScene,
        camera: bool,
        query: Query,
        stats: bool,
    ) -> Result<Arc<wgpu::ComputePipeline>> {
        let cw_kernel = self.config.kernel == Kernel::Cwbvh;
        if cw_kernel != scene.is_cwbvh() {
            return Err(GpuError::InvalidConfig {
                reason: if cw_kernel {
                    "the cwbvh kernel needs a CWBVH scene (GpuScene::new_cwbvh)".into()
                } else {
                    format!(
                        "a CWBVH scene needs the cwbvh kernel, not {:?}",
                        self.config.kernel
                    )
                },
            });
        }
        let wide_kernel = self.config.kernel == Kernel::Wide;
        if wide_kernel != scene.is_wide() {
            let layout = scene.layout();
            return Err(GpuError::InvalidConfig {
                reason: format!(
                    "kernel {:?} cannot trace a scene uploaded in layout {layout:?}: that \
                     layout takes kernel {:?} (Layout::kernel; an Accel picks it itself)",
                    self.config.kernel,
                    layout.kernel()
                ),
            });
        }
        let variant = self.variant(scene).with_stats(stats);
        if variant.alpha_mask && (stats || !variant.kernel.masks().contains(&true)) {
            return Err(GpuError::InvalidConfig {
                reason: format!(
                    "an alpha-masked scene is traced by the single, subgroup, packet, wide and \
                     cwbvh kernels only, without counters (not {:?}{})",
                    self.config.kernel,
                    if stats { ", counting" } else { "" }
                ),
            });
        }
        let key = PipelineKey {
            variant,
            query,
            camera,
            test: self.config.options.test,
            conservative: self.config.options.conservative_slabs,
            workgroup_size: self.config.workgroup_size,
            tile_width: self.config.tile_width,
            chunks: scene.chunks(),
            packet_stack: if variant.kernel == ShaderKernel::TracePacket {
                scene.stack_size
            } else {
                0
            },
            uninit_stack: self.config.uninit_stack,
        };
        let mut pipelines = self.pipelines.lock().map_err(|_| GpuError::Wgpu {
            during: "pipeline cache",
            message: "a thread panicked while holding the cache".into(),
        })?;
        if let Some(p) = pipelines.get(&key) {
            return Ok(p.clone());
        }
        let mut constants = overrides(&self.config, camera, query, key.chunks);
        if key.packet_stack > 0 {
            constants.push(("STACK_SIZE", f64::from(key.packet_stack)));
        }
        let uninit = key.uninit_stack && variant.kernel.on_traverse() && self.ctx.has_passthrough();
        // Our own SPIR-V comes with its overrides resolved.
        let (module, constants) = if uninit {
            let scene_bindings = scene.binding_numbers();
            let third: &[u32] = if variant.alpha_mask { &[0, 1] } else { &[0] };
            let layouts: [&[u32]; 3] = [&GROUP0_BINDINGS, &scene_bindings, third];
            let groups = if stats || variant.alpha_mask { 3 } else { 2 };
            (
                self.own_module(&variant, &constants, &layouts[..groups])?,
                Vec::new(),
            )
        } else {
            (self.module(&variant)?, constants)
        };
        let groups = [
            Some(&self.group0),
            Some(&scene.layout),
            Some(match &scene.alpha {
                Some(a) if variant.alpha_mask => &a.layout,
                _ => &self.stats_layout,
            }),
        ];
        let groups = &groups[..if stats || variant.alpha_mask { 3 } else { 2 }];
        let pipeline = compute_pipeline(
            &self.ctx,
            "raypack trace",
            groups,
            &module,
            &variant,
            &constants,
        )?;
        let pipeline = Arc::new(pipeline);
        pipelines.insert(key, pipeline.clone());
        log::debug!(
            "compiled {} ({query:?}, {:?})",
            variant.label(),
            self.config.options
        );
        Ok(pipeline)
    }

    /// `variant` through wgpu's shader path, cached per variant (overrides are set per
    /// pipeline).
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

    /// `variant` compiled by `spirv::compile` with `constants`, its stack's initializer removed,
    /// and passed to the driver as it is (see [`TraceConfig::uninit_stack`]); one module per
    /// pipeline, as the overrides are baked in.
    fn own_module(
        &self,
        variant: &ShaderVariant,
        constants: &[(&str, f64)],
        layouts: &[&[u32]],
    ) -> Result<wgpu::ShaderModule> {
        let (words, stripped) = own_spirv(&self.config, variant, constants, layouts)?;
        if stripped == 0 {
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
        passthrough_module(&self.ctx, &self.config, variant, words)
    }
}

/// The overrides every traversal kernel takes: `config`'s workgroup, tile and precision mode,
/// the query, and the scene's node and triangle chunk counts.
pub(crate) fn overrides(
    config: &TraceConfig,
    camera: bool,
    query: Query,
    chunks: (u32, u32),
) -> Vec<(&'static str, f64)> {
    let flag = |b: bool| if b { 1.0 } else { 0.0 };
    vec![
        ("WG_SIZE", f64::from(config.workgroup_size)),
        ("TILE_W", f64::from(config.tile_width)),
        ("CAMERA_RAYS", flag(camera)),
        ("ANY_HIT", flag(query == Query::Any)),
        (
            "WATERTIGHT",
            flag(config.options.test == TriangleTest::Watertight),
        ),
        ("CONSERVATIVE", flag(config.options.conservative_slabs)),
        ("NODE_CHUNKS", f64::from(chunks.0)),
        ("TRI_CHUNKS", f64::from(chunks.1)),
    ]
}

/// `variant` compiled by `spirv::compile` with `constants` resolved and its arrays'
/// initializers removed: the words and how many initializers were removed.
pub(crate) fn own_spirv(
    config: &TraceConfig,
    variant: &ShaderVariant,
    constants: &[(&str, f64)],
    layouts: &[&[u32]],
) -> Result<(Vec<u32>, usize)> {
    let composed = compose::compose(variant);
    let opts = crate::spirv::SpirvOptions {
        bounds_checks: config.bounds_checks,
        uninit_arrays: true,
    };
    let entry = variant.entry_point();
    crate::spirv::compile(&composed.source, entry, constants, layouts, opts).map_err(|message| {
        GpuError::Wgpu {
            during: "SPIR-V generation",
            message,
        }
    })
}

/// [`own_spirv`]'s `words` for `variant` passed to the driver as they are (see
/// [`TraceConfig::uninit_stack`]).
pub(crate) fn passthrough_module(
    ctx: &GpuContext,
    config: &TraceConfig,
    variant: &ShaderVariant,
    words: Vec<u32>,
) -> Result<wgpu::ShaderModule> {
    let label = variant.label();
    let desc = wgpu::ShaderModuleDescriptorPassthrough {
        label: Some(&label),
        entry_points: std::borrow::Cow::Owned(vec![wgpu::PassthroughShaderEntryPoint {
            name: variant.entry_point().into(),
            workgroup_size: (config.workgroup_size, 1, 1),
        }]),
        spirv: Some(std::borrow::Cow::Owned(words)),
        ..Default::default()
    };
    ctx.scoped("shader module creation", || {
        // SAFETY: the words are naga's own output for a module that naga validated, with
        // the runtime checks `TraceConfig::bounds_checks` asks for; the only edit removes
        // initializers of stacks that are written before they are read.
        unsafe { ctx.device.create_shader_module_passthrough(desc) }
    })
}

/// The compute pipeline of `variant`'s `module` over the bind group layouts `groups`, with
/// the overrides `constants` (none for [`own_spirv`]'s modules, which have them resolved).
pub(crate) fn compute_pipeline(
    ctx: &GpuContext,
    label: &str,
    groups: &[Option<&wgpu::BindGroupLayout>],
    module: &wgpu::ShaderModule,
    variant: &ShaderVariant,
    constants: &[(&str, f64)],
) -> Result<wgpu::ComputePipeline> {
    let device = &ctx.device;
    ctx.scoped("pipeline creation", || {
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(label),
            bind_group_layouts: groups,
            immediate_size: 0,
        });
        device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(&variant.label()),
            layout: Some(&layout),
            module,
            entry_point: Some(variant.entry_point()),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants,
                zero_initialize_workgroup_memory: true,
            },
            cache: None,
        })
    })
}
