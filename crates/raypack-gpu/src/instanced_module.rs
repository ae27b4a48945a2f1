//! An [`InstancedAccel`]'s two-level traversal inside the caller's own WGSL, as
//! [`Accel::wgsl_module`](crate::Accel::wgsl_module) gives the single-level one:
//! [`InstancedAccel::wgsl_module`] returns WGSL source with
//!
//! ```wgsl
//! struct RpRay { origin: vec3<f32>, tmin: f32, dir: vec3<f32>, tmax: f32 }
//! struct RpHit { t: f32, prim: u32, u: f32, v: f32 }   // prim: the triangle's index in its mesh
//! struct RpInstanceHit { hit: RpHit, instance: u32 }   // a miss: instance == rp_INVALID_PRIM
//! fn rp_intersect_instance(ray: RpRay) -> RpInstanceHit  // the closest hit and its instance
//! fn rp_intersect(ray: RpRay) -> RpHit                    // the same hit without the instance
//! fn rp_occluded(ray: RpRay) -> bool                      // anything in (tmin, tmax)
//! ```
//!
//! generated from `shaders/trace_instanced.wgsl`'s own source for the accel's stack size,
//! chunking and precision, so its answers equal [`InstancedAccel::intersect`]'s and
//! [`InstancedAccel::occluded`]'s bit for bit. The rules are the single-level module's
//! (`accel_module`): one reserved bind group ([`ModuleOptions::group`]), the `rp_` / `Rp`
//! names, kernel errors in the accel's status ([`InstancedAccel::finish`]), and the hit filter
//! hook ([`ModuleOptions::filter`]: the caller's `rp_filter_instance(instance, prim, u, v)`
//! decides every triangle hit, e.g. cut-out leaves on instanced plants). Moving instances
//! ([`InstancedAccel::set_transforms`]) keeps a module current unless a rebuild deepens the top
//! level past its stack: [`InstancedModule::is_current`] says when to regenerate it.

use crate::accel_module::{
    ModuleKey, module_accessors, module_bind_group, module_layout, module_source,
};
use crate::compose::{ShaderKernel, ShaderReduction, ShaderVariant};
use crate::{GpuError, InstancedAccel, ModuleOptions, Result, TraceParams};

/// The entry functions of the instanced module.
const ENTRIES: &str = "\
// The closest hit of `ray` in (tmin, tmax) and its instance; a miss has instance
// rp_INVALID_PRIM and prim rp_INVALID_PRIM, t +inf.
fn rp_intersect_instance(ray: RpRay) -> RpInstanceHit {
    return rp_trace_instanced_ray(ray);
}

// The closest hit of `ray` in (tmin, tmax); `prim` indexes the triangles of its instance's mesh.
fn rp_intersect(ray: RpRay) -> RpHit {
    return rp_trace_instanced_ray(ray).hit;
}

// True when anything lies on `ray` in (tmin, tmax).
fn rp_occluded(ray: RpRay) -> bool {
    return rp_trace_instanced_ray_any(ray).hit.prim != rp_INVALID_PRIM;
}
";

/// WGSL two-level traversal for the caller's shaders and the layout of its bind group.
#[derive(Debug)]
pub struct InstancedModule {
    source: String,
    key: ModuleKey,
    layout: wgpu::BindGroupLayout,
}

impl InstancedModule {
    module_accessors!(InstancedAccel);
}

impl InstancedAccel {
    /// The two-level traversal as WGSL for the caller's shaders, at [`DEFAULT_GROUP`](crate::DEFAULT_GROUP) (see the
    /// `instanced_module` docs in the crate).
    pub fn wgsl_module(&self) -> Result<InstancedModule> {
        self.wgsl_module_with(&ModuleOptions::default())
    }

    /// [`InstancedAccel::wgsl_module`] at the group and visibility of `opts`.
    pub fn wgsl_module_with(&self, opts: &ModuleOptions) -> Result<InstancedModule> {
        let g = self.gpu("wgsl_module")?;
        let layout = module_layout(&g.ctx, &g.scene, opts, "raypack instanced module")?;
        let key = self.module_key(opts)?;
        let source = module_source(&key, "trace_instanced_ray", ENTRIES)?;
        Ok(InstancedModule {
            source,
            key,
            layout,
        })
    }

    /// The bind group of `module` over this accel's buffers; an error when the module is not
    /// [current](InstancedModule::is_current). Work that uses it must be followed by
    /// [`InstancedAccel::finish`] once submitted.
    pub fn bind_group(&self, module: &InstancedModule) -> Result<wgpu::BindGroup> {
        let g = self.gpu("bind_group")?;
        if !module.is_current(self) {
            return Err(GpuError::InvalidConfig {
                reason: "the WGSL module was generated for a shallower top level or other \
                         bindings; regenerate it (InstancedAccel::wgsl_module) and rebuild the \
                         pipeline"
                    .into(),
            });
        }
        // The node and triangle counts never change after the upload (the top level has its
        // slots reserved), so the parameters are written once per bind group.
        let p = TraceParams::for_scene(&g.scene, 0);
        let params = g.ctx.uniform("raypack instanced module parameters", &p);
        let bg = module_bind_group(
            &g.ctx,
            &g.scene,
            &module.layout,
            &params,
            g.tracer.status_buffer(),
            "raypack instanced module",
        )?;
        g.mark_pending();
        Ok(bg)
    }

    fn module_key(&self, module: &ModuleOptions) -> Result<ModuleKey> {
        let g = self.gpu("wgsl_module")?;
        Ok(ModuleKey {
            variant: ShaderVariant::for_scene(
                ShaderKernel::TraceInstanced,
                ShaderReduction::Workgroup,
                &g.scene.shape(),
            ),
            chunks: g.scene.chunks(),
            options: self.options(),
            module: *module,
        })
    }
}
