//! raypack: a real-time ray tracer on wgpu, after Günther, Popov, Seidel & Slusallek,
//! *Realtime Ray Tracing on GPU with BVH-based Packet Traversal* (RT 2007).
//!
//! To trace rays in a program of your own, start at [`Accel`]: one acceleration structure
//! built in one call on your `wgpu::Device` ([`GpuContext::from_device`]) or on the CPU,
//! refitted or rebuilt in place, queried as `intersect -> Vec<Hit>` and
//! `occluded -> Vec<bool>` on both, or on your buffers (`*_into`, then [`Accel::finish`]),
//! and traversed from your own WGSL ([`Accel::wgsl_module`]); the README's library section
//! shows both paths. [`gpu::GpuScene`] and [`gpu::Tracer`] are the layer below it, for
//! benchmarks and the renderer.
//!
//! To render scenes: [`Scene`](raypack_scene::Scene) → [`Bvh`](raypack_bvh::Bvh) →
//! [`render`] → [`Image`]. Lower layers are re-exported for users who want them directly:
//! [`scene`] (loaders and generators), [`bvh`] (builders, CPU reference traversal) and
//! [`gpu`] (WGSL compute traversal).
//!
//! ```no_run
//! use raypack::{RenderOptions, Shading};
//! let scene = raypack::scene::load("gen:cornell")?;
//! let prepared = raypack::Prepared::new(scene, &raypack::bvh::build::BuildConfig::balanced());
//! let opts = RenderOptions { width: 256, height: 256, shading: Shading::Lambert, ..Default::default() };
//! let image = raypack::render_cpu(&prepared, &opts)?;
//! raypack::output::write_image(&image, "cornell.png".as_ref(), &prepared.scene.source)?;
//! # Ok::<(), raypack::Error>(())
//! ```

pub use raypack_bvh as bvh;
pub use raypack_gpu as gpu;
pub use raypack_scene as scene;

pub mod animate;
pub mod camera;
pub mod gpu_render;
pub mod instances;
pub mod output;
pub mod path;
pub mod rays;
pub mod render;
pub mod shade_compose;
pub mod shard;
pub mod stats;
pub mod tile;

pub use camera::{CameraOverrides, PinholeCamera};
// What an embedder of the traversal needs, at the top: the caller's device, one object per
// acceleration structure, its WGSL module, and the ray and hit layouts.
pub use gpu_render::GpuRenderer;
pub use output::Image;
pub use raypack_bvh::{BuildConfig, Hit, INVALID_PRIM, Ray};
pub use raypack_gpu::{
    Accel, AccelDesc, AccelModule, DeviceRequirements, Geometry, GpuContext, GpuError, Layout,
    ModuleOptions, TraceOptions,
};
pub use render::{Prepared, RenderOptions, Shading, render_cpu};

/// The README's library example (`doc/library.md`, which `tests/readme_library.rs` finds in
/// the README word for word), run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../doc/library.md")]
pub struct ReadmeLibrary;

use std::path::PathBuf;

/// Everything that can go wrong in raypack's embeddable API.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The scene could not be loaded or is invalid.
    #[error(transparent)]
    Scene(#[from] raypack_scene::SceneError),
    /// The GPU path failed (no adapter, a limit exceeded, a kernel error flag).
    #[error(transparent)]
    Gpu(#[from] raypack_gpu::GpuError),
    /// The BVH failed validation.
    #[error(transparent)]
    Bvh(#[from] raypack_bvh::validate::BvhError),
    /// An output would replace one of the scene's input files.
    #[error("refusing to write {path}: it is one of the scene's input files")]
    OutputIsInput { path: PathBuf },
    /// An output file could not be written.
    #[error("cannot write {path}: {reason}")]
    Output { path: PathBuf, reason: String },
    /// An option value is out of range or contradicts another.
    #[error("invalid option: {0}")]
    InvalidOption(String),
    /// Bands of an image that do not fit together (size, scene, options, a band missing or
    /// repeated), or a band file or its metadata that cannot be read.
    #[error("cannot merge bands: {0}")]
    Merge(String),
}
