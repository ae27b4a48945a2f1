//! An [`Accel`]'s traversal inside the caller's own WGSL (Warp's `wp.mesh_query_ray`, for
//! wgpu): [`Accel::wgsl_module`] returns WGSL source with
//!
//! ```wgsl
//! struct RpRay { origin: vec3<f32>, tmin: f32, dir: vec3<f32>, tmax: f32 }
//! struct RpHit { t: f32, prim: u32, u: f32, v: f32 }   // a miss: prim == rp_INVALID_PRIM, t == +inf
//! fn rp_intersect(ray: RpRay) -> RpHit   // the closest hit in (tmin, tmax)
//! fn rp_occluded(ray: RpRay) -> bool     // anything in (tmin, tmax)
//! ```
//!
//! (with [`ModuleOptions::filter`], calling the caller's `fn rp_filter(prim: u32, u: f32,
//! v: f32) -> bool` on every triangle hit: cut-outs, skipping the surface a ray leaves, or
//! per-ray masks through a `var<private>` the caller sets before each query), generated from
//! the batch kernels' own source for the accel's layout, stack size and chunking (so its hits
//! equal [`Accel::intersect`]'s bit for bit), and the layout of the bind group its bindings
//! live in; [`Accel::bind_group`] makes that bind group.
//!
//! Composition is plain concatenation: put the module's source before or after the caller's
//! own, in one `create_shader_module` call. The module reserves one bind group index
//! ([`ModuleOptions::group`], [`DEFAULT_GROUP`] unless chosen) and every top-level name that
//! starts with `rp_` or `Rp`; it declares no entry point and no override. Kernel errors (a
//! corrupt tree's iteration cap) land in the accel's status: call [`Accel::finish`] after
//! submitting the caller's work. A rebuild can deepen the tree past the module's stack and an
//! upload that outgrows its buffers changes the bindings: [`AccelModule::is_current`] says
//! when to regenerate the module and rebuild the pipeline ([`Accel::bind_group`] refuses a
//! stale one).

use raypack_bvh::traverse::{TraceOptions, TriangleTest};

use crate::accel_wgsl::{Spec, library};
use crate::compose::{self, ShaderKernel, ShaderReduction, ShaderVariant, VERTEX_BINDING};
use crate::{Accel, GpuContext, GpuError, GpuScene, Layout, Result};

/// The bind group index the module uses unless told otherwise: the last of the four every
/// WebGPU device has, so that the caller keeps 0–2.
pub const DEFAULT_GROUP: u32 = 3;

/// Binding of the module's parameters (a uniform `RpTraceParams`) in its group.
pub const PARAMS_BINDING: u32 = VERTEX_BINDING + 1;

/// Binding of the module's status words (read-write storage) in its group.
pub const STATUS_BINDING: u32 = VERTEX_BINDING + 2;

/// Where the module's bindings go.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ModuleOptions {
    /// The bind group index the module reserves.
    pub group: u32,
    /// Shader stages that call `rp_intersect` / `rp_occluded`.
    pub visibility: wgpu::ShaderStages,
    /// Every triangle hit, in both queries, first asks the caller's
    /// `fn rp_filter(prim: u32, u: f32, v: f32) -> bool` (Embree's filter functions, OptiX's
    /// any-hit programs), which the caller's source must define: a rejected hit neither
    /// shortens the ray nor ends `rp_occluded`. `prim` is the triangle's index in the
    /// geometry, `u` and `v` the barycentrics of its second and third vertex, as in `RpHit`.
    /// The CPU twin is `raypack_bvh::traverse::intersect_filtered`. The two-level module
    /// calls `fn rp_filter_instance(instance: u32, prim: u32, u: f32, v: f32) -> bool` instead
    /// (`prim` the mesh's triangle, `u`, `v` in object space).
    pub filter: bool,
}

impl Default for ModuleOptions {
    fn default() -> Self {
        Self {
            group: DEFAULT_GROUP,
            visibility: wgpu::ShaderStages::COMPUTE,
            filter: false,
        }
    }
}

/// Everything the module's text and layout depend on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct ModuleKey {
    pub(crate) variant: ShaderVariant,
    pub(crate) chunks: (u32, u32),
    pub(crate) options: TraceOptions,
    pub(crate) module: ModuleOptions,
}

/// WGSL traversal for the caller's shaders and the layout of its bind group.
#[derive(Debug)]
pub struct AccelModule {
    source: String,
    key: ModuleKey,
    layout: wgpu::BindGroupLayout,
}

/// The accessors of a generated module (a struct of `source`, `key` and `layout`) and its
/// `is_current` against the `$accel` it was generated from.
macro_rules! module_accessors {
    ($accel:ty) => {
        /// The WGSL source to concatenate with the caller's.
        pub fn source(&self) -> &str {
            &self.source
        }

        /// The bind group index the module's bindings use.
        pub fn group(&self) -> u32 {
            self.key.module.group
        }

        /// The layout to put at [`Self::group`] of the caller's pipeline layout.
        pub fn bind_group_layout(&self) -> &wgpu::BindGroupLayout {
            &self.layout
        }

        /// True while the module still fits `accel` (same stack, bindings and precision);
        /// false after a rebuild or upload that changed them: regenerate it and rebuild the
        /// pipeline.
        pub fn is_current(&self, accel: &$accel) -> bool {
            accel
                .module_key(&self.key.module)
                .is_ok_and(|k| k == self.key)
        }
    };
}
pub(crate) use module_accessors;

impl AccelModule {
    module_accessors!(Accel);
}

impl Accel {
    /// The traversal as WGSL for the caller's shaders, at [`DEFAULT_GROUP`] (see the module
    /// documentation of `accel_module` in the crate docs).
    pub fn wgsl_module(&self) -> Result<AccelModule> {
        self.wgsl_module_with(&ModuleOptions::default())
    }

    /// [`Accel::wgsl_module`] at the group and visibility of `opts`.
    pub fn wgsl_module_with(&self, opts: &ModuleOptions) -> Result<AccelModule> {
        let g = self.gpu("wgsl_module")?;
        let layout = module_layout(&g.ctx, &g.scene, opts, "raypack accel module")?;
        let key = self.module_key(opts)?;
        let source = module_source(&key, "trace_ray", ACCEL_ENTRIES)?;
        Ok(AccelModule {
            source,
            key,
            layout,
        })
    }

    /// The bind group of `module` over this accel's current buffers; an error when the module
    /// is not [current](AccelModule::is_current). Work that uses it must be followed by
    /// [`Accel::finish`] once submitted.
    pub fn bind_group(&self, module: &AccelModule) -> Result<wgpu::BindGroup> {
        let g = self.gpu("bind_group")?;
        if !module.is_current(self) {
            return Err(GpuError::InvalidConfig {
                reason: "the WGSL module was generated for an earlier tree or other bindings; \
                         regenerate it (Accel::wgsl_module) and rebuild the pipeline"
                    .into(),
            });
        }
        let bg = module_bind_group(
            &g.ctx,
            &g.scene,
            &module.layout,
            &g.params,
            g.tracer.status_buffer(),
            "raypack accel module",
        )?;
        g.mark_pending();
        Ok(bg)
    }

    fn module_key(&self, module: &ModuleOptions) -> Result<ModuleKey> {
        let g = self.gpu("wgsl_module")?;
        let kernel = match self.layout() {
            Layout::Wide => ShaderKernel::TraceWide,
            Layout::Cwbvh | Layout::CwbvhIndexed => ShaderKernel::TraceCwbvh,
            Layout::Triangles | Layout::Indexed => ShaderKernel::TraceSingle,
        };
        Ok(ModuleKey {
            variant: ShaderVariant::for_scene(kernel, ShaderReduction::Workgroup, &g.scene.shape()),
            chunks: g.scene.chunks(),
            options: self.trace_config().options,
            module: *module,
        })
    }
}

/// The bind group layout of a module over `scene` at `opts`: the scene's bindings, then the
/// parameters and the status; an error when `opts.group` is beyond the device's groups.
pub(crate) fn module_layout(
    ctx: &GpuContext,
    scene: &GpuScene,
    opts: &ModuleOptions,
    label: &'static str,
) -> Result<wgpu::BindGroupLayout> {
    let max = ctx.device.limits().max_bind_groups;
    if opts.group >= max {
        return Err(GpuError::InvalidConfig {
            reason: format!(
                "bind group {} is beyond the device's {max} groups",
                opts.group
            ),
        });
    }
    let entries: Vec<wgpu::BindGroupLayoutEntry> = scene
        .binding_numbers()
        .into_iter()
        .map(|b| buffer_entry(b, opts.visibility, storage(true)))
        .chain([
            buffer_entry(
                PARAMS_BINDING,
                opts.visibility,
                wgpu::BufferBindingType::Uniform,
            ),
            buffer_entry(STATUS_BINDING, opts.visibility, storage(false)),
        ])
        .collect();
    ctx.scoped(label, || {
        ctx.device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries: &entries,
            })
    })
}

/// The bind group at a module's `layout` over `scene`'s buffers, `params` and `status`.
pub(crate) fn module_bind_group(
    ctx: &GpuContext,
    scene: &GpuScene,
    layout: &wgpu::BindGroupLayout,
    params: &wgpu::Buffer,
    status: &wgpu::Buffer,
    label: &'static str,
) -> Result<wgpu::BindGroup> {
    let bindings = scene.bindings();
    let entries: Vec<wgpu::BindGroupEntry<'_>> = bindings
        .iter()
        .map(|(b, buf)| (*b, *buf))
        .chain([(PARAMS_BINDING, params), (STATUS_BINDING, status)])
        .map(|(binding, buf)| wgpu::BindGroupEntry {
            binding,
            resource: buf.as_entire_binding(),
        })
        .collect();
    ctx.scoped(label, || {
        ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(label),
            layout,
            entries: &entries,
        })
    })
}

pub(crate) fn storage(read_only: bool) -> wgpu::BufferBindingType {
    wgpu::BufferBindingType::Storage { read_only }
}

pub(crate) fn buffer_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    ty: wgpu::BufferBindingType,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// The entry functions of the [`Accel`]'s module.
const ACCEL_ENTRIES: &str = "\
// The closest hit of `ray` in (tmin, tmax); a miss has prim rp_INVALID_PRIM, t +inf.
fn rp_intersect(ray: RpRay) -> RpHit {
    return rp_trace_ray(ray);
}

// True when anything lies on `ray` in (tmin, tmax).
fn rp_occluded(ray: RpRay) -> bool {
    return rp_trace_ray_any(ray).prim != rp_INVALID_PRIM;
}
";

/// The stand-in for the caller's hit filter when a filtered module is validated alone.
const FILTER_STUB: &str = "fn rp_filter(prim: u32, u: f32, v: f32) -> bool { return true; }";
const FILTER_INSTANCE_STUB: &str =
    "fn rp_filter_instance(instance: u32, prim: u32, u: f32, v: f32) -> bool { return true; }";

/// The module's WGSL: the variant's library reached from its function `root` (and root's
/// any-hit copy) and the `entries` calling them, checked by naga.
pub(crate) fn module_source(key: &ModuleKey, root: &'static str, entries: &str) -> Result<String> {
    let group = key.module.group;
    let flag = |b: bool| b.to_string();
    let spec = Spec {
        root,
        literals: vec![
            (
                "WATERTIGHT",
                flag(key.options.test == TriangleTest::Watertight),
            ),
            ("CONSERVATIVE", flag(key.options.conservative_slabs)),
            ("NODE_CHUNKS", format!("{}u", key.chunks.0)),
            ("TRI_CHUNKS", format!("{}u", key.chunks.1)),
        ],
        bindings: [
            ("params", (group, PARAMS_BINDING)),
            ("status", (group, STATUS_BINDING)),
        ]
        .into_iter()
        .collect(),
        scene_group: group,
    };
    let composed = compose::compose(&key.variant).source;
    let instanced = key.variant.kernel == ShaderKernel::TraceInstanced;
    let composed = if key.module.filter {
        compose::with_hit_filter(&composed, instanced).ok_or_else(|| GpuError::InvalidConfig {
            reason: format!("{} has no leaf test to filter", key.variant.label()),
        })?
    } else {
        composed
    };
    let lib = library(&composed, &spec).map_err(|message| GpuError::Wgpu {
        during: "WGSL module generation",
        message,
    })?;
    let source = format!(
        "// raypack traversal ({}), generated by raypack_gpu's wgsl_module from the batch\n\
         // kernels' source. Reserves bind group {group} and the names starting rp_ / Rp.\n\
         {lib}\n{entries}",
        key.variant.label()
    );
    // A filtered module is checked with a filter that accepts every hit in the caller's place.
    let checked: std::borrow::Cow<'_, str> = if key.module.filter {
        let stub = if instanced {
            FILTER_INSTANCE_STUB
        } else {
            FILTER_STUB
        };
        format!("{source}\n{stub}").into()
    } else {
        source.as_str().into()
    };
    let parsed = naga::front::wgsl::parse_str(&checked).map_err(|e| GpuError::Wgpu {
        during: "WGSL module generation",
        message: e.emit_to_string(&checked),
    })?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&parsed)
    .map_err(|e| GpuError::Wgpu {
        during: "WGSL module validation",
        message: e.emit_to_string(&checked),
    })?;
    Ok(source)
}
