//! GPU ray traversal for raypack on wgpu 30 (WGSL compute, Vulkan, headless).
//!
//! An embedder starts at [`Accel`]: one object per acceleration structure, built in one call
//! on the caller's device ([`GpuContext::from_device`]) or raypack's own ([`GpuContext::new`]),
//! refitted or rebuilt in place, queried with the same types as on the CPU
//! (`intersect -> Vec<Hit>`, `occluded -> Vec<bool>`, `*_into` on the caller's buffers with
//! [`Accel::finish`] for kernel errors), and traversed from the caller's own WGSL
//! ([`Accel::wgsl_module`]). [`InstancedAccel`] is its two-level sibling.
//!
//! ```
//! use raypack_bvh::Ray;
//! use raypack_gpu::{Accel, AccelDesc, ContextOptions, Geometry, GpuContext};
//! # fn main() -> Result<(), raypack_gpu::GpuError> {
//! let ctx = GpuContext::new(&ContextOptions::default())?;
//! let tris = [[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]];
//! let accel = Accel::new(&ctx, Geometry::Triangles(&tris), &AccelDesc::default())?;
//! let ray = Ray::infinite(glam::Vec3::new(0.2, 0.2, 1.0), -glam::Vec3::Z);
//! assert_eq!(accel.intersect(&[ray])?[0].prim, 0);
//! assert_eq!(accel.occluded(&[ray])?, [true]);
//! # Ok(()) }
//! ```
//!
//! [`GpuScene`] and [`Tracer`] are the layer below, for benchmarks, the renderer and the
//! kernel tests: an uploaded tree in one [`Layout`] ([`GpuScene::upload`]) and a compiled
//! kernel of any [`Kernel`], whose any-hit answers are raw bitset words, whose `*_buffers`
//! calls leave kernel errors in a status buffer until [`Tracer::check_status`], and which
//! refuses a scene of another layout with an error naming both.
//!
//! Five kernels ([`Kernel`]), closest-hit and any-hit each, every one checked against the CPU
//! reference `raypack_bvh::traverse` by the tests. Speeds are measured in benches/NOTES.md.
//! - [`Kernel::Single`] (`shaders/trace_single.wgsl` over `traverse.wgsl`), the default and
//!   the fastest everywhere measured: one ray per invocation, ordered traversal with a private
//!   stack of exactly the entries the tree needs, declared only for rays that enter the root
//!   and left uninitialised where the device takes SPIR-V as it is
//!   ([`TraceConfig::uninit_stack`]), fma slabs in the standard precision.
//! - [`Kernel::Plain`] (`trace_plain.wgsl`): the unoptimised single-ray baseline every
//!   benchmark reports next to the others.
//! - [`Kernel::Subgroup`] (`trace_subgroup.wgsl`): packets of one subgroup with a
//!   lane-replicated stack that hand their rays to the single-ray loop as soon as one lane
//!   leaves the packet (needs `Features::SUBGROUP`).
//! - [`Kernel::Packet`] (`trace_packet.wgsl`): the PRAM packet traversal of Günther, Popov,
//!   Seidel & Slusallek, *Realtime Ray Tracing on GPU with BVH-based Packet Traversal*
//!   (RT 2007): a workgroup is a packet, parallel OR / ±1 vote sums choose the children, one
//!   stack in workgroup memory, cooperative leaf loads. Votes are reduced either with subgroup
//!   operations ([`Reduction::Subgroup`]) or through workgroup memory ([`Reduction::Workgroup`]).
//! - [`Kernel::Wide`] (`trace_wide.wgsl`): one ray per invocation over a 4-wide BVH
//!   ([`GpuScene::new_wide`]); slower than `Single` on every input measured, kept as the base
//!   of a compressed wide BVH.
//!
//! Each kernel runs in three precisions ([`TraceOptions`]: standard, watertight, robust) with
//! or without wgpu's runtime bounds checks ([`TraceConfig::bounds_checks`]). The WGSL variants
//! a kernel can be composed as are listed once ([`compose::all_variants`]) and all of them are
//! validated by naga when the crate is built. The layer below, by hand:
//!
//! ```
//! use raypack_bvh::build::{build_triangles, BuildConfig};
//! use raypack_bvh::Ray;
//! use raypack_gpu::{ContextOptions, GpuContext, GpuScene, TraceConfig, Tracer};
//! # fn main() -> Result<(), raypack_gpu::GpuError> {
//! let tris = vec![[glam::Vec3::ZERO, glam::Vec3::X, glam::Vec3::Y]];
//! let bvh = build_triangles(&tris, &BuildConfig::default());
//! let ctx = GpuContext::new(&ContextOptions::default())?;
//! let scene = GpuScene::new(&ctx, &bvh, &bvh.gpu_triangles(&tris))?;
//! let tracer = Tracer::new(&ctx, TraceConfig::default())?;
//! let ray = Ray::infinite(glam::Vec3::new(0.2, 0.2, 1.0), -glam::Vec3::Z);
//! let hits = tracer.intersect(&scene, &[ray])?;
//! assert_eq!(hits[0].prim, 0);
//! assert!((hits[0].t - 1.0).abs() < 1e-6);
//! # Ok(()) }
//! ```

mod accel;
mod accel_module;
mod accel_wgsl;
pub mod compose;
mod config;
mod context;
mod instanced;
mod instanced_dispatch;
mod instanced_module;
mod instanced_timed;
mod params;
#[cfg(test)]
mod reduce;
mod requirements;
mod scene;
mod spirv;
mod tracer;
mod variants;

pub use accel::{Accel, AccelDesc, Geometry, Layout, occlusion_words};
pub use accel_module::{AccelModule, DEFAULT_GROUP, ModuleOptions, PARAMS_BINDING, STATUS_BINDING};
pub use config::{Kernel, Query, Reduction, TraceConfig};
pub use context::{AdapterInfoReport, ContextOptions, GpuContext};
pub use instanced::{GpuInstance, InstancedAccel, InstancedDesc};
pub use instanced_module::InstancedModule;
pub use params::{CameraParams, TraceParams};
pub use requirements::{
    DeviceRequirements, OPTIONAL_FEATURES, REQUIRED_FEATURES, REQUIRED_LIMITS, RequiredLimit,
};
pub use scene::{GpuScene, SceneOptions, SceneSource, SceneUpdate, write_buffer_par};
pub use tracer::{
    CountedAnswers, TimedRun, TimedWork, TimingSource, Tracer, WARMUP_MIN, occlusion_as_hits,
};

pub use raypack_bvh::traverse::{TraceOptions, TriangleTest};

// The constants composed into WGSL must equal the shared ones.
const _: () = assert!(compose::INVALID_PRIM == raypack_bvh::INVALID_PRIM);
const _: () = assert!(compose::EMPTY_SLOT == raypack_bvh::wide::EMPTY_SLOT);
const _: () = assert!(
    compose::IZE_FAR_SCALE.to_bits() == raypack_bvh::traverse::CONSERVATIVE_FAR_SCALE.to_bits()
);

/// Everything that can go wrong on the GPU side.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GpuError {
    /// No usable GPU (or CPU) adapter was found.
    #[error("no GPU adapter: {reason}")]
    NoAdapter { reason: String },
    /// The adapter asked for (`ContextOptions::adapter` or `RAYPACK_ADAPTER`) matched none of
    /// the adapters present.
    #[error("no adapter name contains '{wanted}'; available: {}", available.join(", "))]
    AdapterNotFound {
        wanted: String,
        available: Vec<String>,
    },
    /// The adapter refused to open a device.
    #[error("could not open a device on '{adapter}': {reason}")]
    RequestDevice { adapter: String, reason: String },
    /// The requested configuration needs a feature the device lacks.
    #[error("'{adapter}' lacks {feature}, needed for {needed_for}")]
    MissingFeature {
        adapter: String,
        feature: &'static str,
        needed_for: &'static str,
    },
    /// A device handed to [`GpuContext::from_device`] has a limit below what raypack needs.
    #[error(
        "'{adapter}': {limit} is {have}, raypack needs at least {need} (for {needed_for}); \
         request the adapter's limits (DeviceRequirements::for_adapter)"
    )]
    InsufficientLimit {
        adapter: String,
        limit: &'static str,
        have: u64,
        need: u64,
        needed_for: &'static str,
    },
    /// The scene needs more storage than the adapter's limits allow.
    #[error(
        "scene too large for '{adapter}': {what} need {bytes} bytes, but {limit} allows \
         {limit_bytes} bytes per binding × {max_bindings} bindings"
    )]
    SceneTooLarge {
        adapter: String,
        what: &'static str,
        bytes: u64,
        limit: &'static str,
        limit_bytes: u64,
        max_bindings: u32,
    },
    /// The BVH is deeper than any traversal stack the kernels are generated with.
    #[error("BVH depth {depth} exceeds the GPU traversal stack capacity {capacity}")]
    BvhTooDeep { depth: u32, capacity: u32 },
    /// The BVH's structure is inconsistent (child or leaf range out of bounds, a cycle).
    #[error("corrupt BVH: {reason}")]
    CorruptBvh { reason: String },
    /// A traversal exceeded its iteration cap on the GPU (a corrupt BVH); results are invalid.
    #[error("GPU traversal exceeded its iteration cap of {cap} (corrupt BVH?)")]
    IterationCap { cap: u32 },
    /// A GPU traversal stack overflowed; results are invalid.
    #[error("GPU traversal stack of {capacity} entries overflowed")]
    StackOverflow { capacity: u32 },
    /// A configuration value is out of range.
    #[error("invalid configuration: {reason}")]
    InvalidConfig { reason: String },
    /// A caller-supplied buffer is too small or has the wrong usage.
    #[error("buffer '{what}': {reason}")]
    BadBuffer { what: &'static str, reason: String },
    /// wgpu reported a validation or out-of-memory error.
    #[error("wgpu error during {during}: {message}")]
    Wgpu {
        during: &'static str,
        message: String,
    },
    /// Mapping a buffer for readback, or waiting for the device, failed.
    #[error("GPU readback failed: {reason}")]
    Readback { reason: String },
}

/// Result alias of this crate.
pub type Result<T, E = GpuError> = std::result::Result<T, E>;
