//! BVH construction and CPU reference traversal for raypack.
//!
//! Builders take only boxes and centroids plus a [`BuildConfig`] (after madmann91/bvh v2);
//! triangles are a helper layer on top ([`build_triangles`]). The tree is a binary BVH in the
//! GPU-ready [`BvhNode`] layout (32 bytes a node), shared byte for byte with `shaders/types.wgsl`.
//!
//! Algorithms:
//! - exact SAH by full sweep over the primitives sorted per axis (MacDonald & Booth 1990);
//! - binned SAH after Wald, *On fast Construction of SAH-based Bounding Volume Hierarchies*
//!   (RT 2007), with the 1D (largest axis) and 3D (all axes) variants compared by
//!   Günther, Popov, Seidel & Slusallek, *Realtime Ray Tracing on GPU with BVH-based Packet
//!   Traversal* (RT 2007);
//! - watertight ray/triangle intersection after Woop, Benthin & Wald (JCGT 2013);
//! - conservative slab tests after Ize, *Robust BVH Ray Traversal* (JCGT 2013).

mod aabb;
mod bvh;
mod ray;

pub use aabb::Aabb;
pub use bvh::{Bvh, BvhNode, GpuTriangle, INVALID_PRIM};
pub use ray::{Hit, OFFSET_FLOAT_SCALE, OFFSET_INT_SCALE, OFFSET_ORIGIN, Ray, offset_ray_origin};

pub mod build;
pub mod compare;
pub mod cwbvh;
pub mod reference64;
pub mod refit;
pub mod robust;
pub mod sah;
pub mod tlas;
pub mod traverse;
pub mod validate;
pub mod wide;

pub use build::{BuildConfig, Strategy, build, build_triangles};
pub use compare::{HitComparison, checksum_agrees, compare_hits};
pub use cwbvh::CwBvh;
pub use sah::{LeafStats, quality_pct, sah_cost_of_nodes};
pub use traverse::{RayStats, TraceOptions, TraceStats, TriangleTest};
pub use validate::{BvhError, BvhStats, MAX_DEPTH, TRAVERSE_STACK_SIZE};
pub use wide::WideBvh;
