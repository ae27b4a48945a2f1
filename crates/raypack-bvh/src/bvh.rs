//! The tree: [`Bvh`], its GPU-shared [`BvhNode`] and [`GpuTriangle`] layouts, and the leaf-ordered
//! triangle buffer the GPU reads.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;

use crate::Aabb;

/// The primitive index of "no primitive" (a miss).
pub const INVALID_PRIM: u32 = u32::MAX;

/// One node of a binary BVH, in the layout the GPU kernels read.
///
/// `repr(C)`, `Pod`, 32 bytes. WGSL twin: `BvhNode` in `shaders/types.wgsl`.
/// - `count == 0`: an inner node; its children are nodes `left_or_first` and
///   `left_or_first + 1` (siblings are adjacent, so both boxes are one 64-byte read).
/// - `count > 0`: a leaf holding primitives `prim_indices[left_or_first .. left_or_first + count]`
///   (and, on the GPU, triangles `left_or_first ..` of the leaf-ordered triangle buffer).
///
/// Node 0 is the root. A tree over zero primitives is a single leaf with `count == 0`... which
/// would read as an inner node, so an empty tree is represented by an empty `nodes` vector.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct BvhNode {
    pub min: [f32; 3],
    pub left_or_first: u32,
    pub max: [f32; 3],
    pub count: u32,
}
const _: () = assert!(size_of::<BvhNode>() == 32);

impl BvhNode {
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.count > 0
    }

    #[inline]
    pub fn aabb(&self) -> Aabb {
        Aabb::new(Vec3::from_array(self.min), Vec3::from_array(self.max))
    }

    #[inline]
    pub fn set_aabb(&mut self, b: Aabb) {
        self.min = b.min.to_array();
        self.max = b.max.to_array();
    }
}

/// A binary BVH: nodes (root first) and the primitive permutation the leaves index into.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Bvh {
    pub nodes: Vec<BvhNode>,
    /// `prim_indices[k]` is the original index of the k-th primitive in leaf order.
    pub prim_indices: Vec<u32>,
}

impl Bvh {
    /// Bytes of the node array plus the primitive index array.
    pub fn bytes(&self) -> usize {
        self.nodes.len() * size_of::<BvhNode>() + self.prim_indices.len() * 4
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Bounds of the whole tree (the root's box), or the empty box.
    pub fn bounds(&self) -> Aabb {
        self.nodes.first().map_or(Aabb::EMPTY, BvhNode::aabb)
    }
}

/// A triangle as the GPU kernels read it: three vertices, each padded to a `vec4<f32>`;
/// `v0[3]` holds the triangle's original primitive index as `f32::from_bits(prim)`, so the
/// kernels need no index indirection. Stored in leaf order (`prim_indices` order).
///
/// `repr(C)`, `Pod`, 48 bytes. WGSL twin: `Triangle` in `shaders/types.wgsl`. Vertices (not
/// edges) are stored so that the watertight test sees bit-identical shared edges.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuTriangle {
    pub v0: [f32; 4],
    pub v1: [f32; 4],
    pub v2: [f32; 4],
}
const _: () = assert!(size_of::<GpuTriangle>() == 48);

impl GpuTriangle {
    pub fn new(tri: &[Vec3; 3], prim: u32) -> Self {
        let [a, b, c] = *tri;
        Self {
            v0: [a.x, a.y, a.z, f32::from_bits(prim)],
            v1: [b.x, b.y, b.z, 0.0],
            v2: [c.x, c.y, c.z, 0.0],
        }
    }

    pub fn prim(&self) -> u32 {
        self.v0[3].to_bits()
    }
}

impl Bvh {
    /// The triangles in leaf order, ready for upload.
    pub fn gpu_triangles(&self, tris: &[[Vec3; 3]]) -> Vec<GpuTriangle> {
        self.prim_indices
            .iter()
            .map(|&p| GpuTriangle::new(&tris[p as usize], p))
            .collect()
    }
}
