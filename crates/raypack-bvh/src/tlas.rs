//! Two-level acceleration structures (Embree's instances, OptiX's instance acceleration
//! structures): a bottom-level BVH per mesh ([`Blas`], built once, in the mesh's own space) and a
//! top-level BVH over the instances' world boxes ([`InstancedBvh`]), each [`Instance`] holding a
//! 3×4 object-to-world transform ([`Transform3x4`]) and a mesh id. Moving instances
//! ([`InstancedBvh::set_transforms`]) touches only the top level: a refit of its boxes or a
//! rebuild over at most the instance count; the meshes are never read again.
//!
//! Traversal ([`crate::traverse::intersect_instances`], WGSL twin `shaders/trace_instanced.wgsl`):
//! the ordered loop of [`crate::traverse`] over the top level; at a top-level leaf the ray is
//! taken to the instance's object space ([`Transform3x4::object_ray`]) and the unchanged
//! single-level loop runs over the mesh with the interval `(tmin, closest hit so far)`. The
//! direction is transformed without normalising, so `t` means the same in both spaces and the
//! closest hit over all instances is the smallest `t`. A hit is an [`InstanceHit`]: the
//! single-level [`Hit`] (its `prim` is the triangle's index in its mesh) and the instance.
//!
//! # Precision, and what robust mode keeps
//! The inverse transform is computed in f64 and rounded once to f32 ([`Transform3x4::inverse`]).
//! The object-space ray is then computed in f32 in one fixed order,
//! `o'ᵢ = ((wᵢ₀·oₓ + wᵢ₁·o_y) + wᵢ₂·o_z) + wᵢ₃` and the same without `wᵢ₃` for `d'` (the GPU
//! may fuse these into fmas). Each component is off from the exact image of the ray under the
//! exact inverse by at most `γ(3)·(|wᵢ₀ oₓ| + |wᵢ₁ o_y| + |wᵢ₂ o_z| + |wᵢ₃|)` plus the rounding
//! of `w` itself (`2⁻²⁴` relative per entry), i.e. a few f32 ulps of the ray's coordinates in
//! object space. What robust mode ([`crate::TraceOptions::robust`]) guarantees still holds for
//! the ray that is traced:
//! - *watertight meshes stay watertight*: shared edges are shared bit for bit in the mesh's
//!   space, and the watertight test is watertight for every ray, the transformed one included;
//! - *no box culls a hit*: the instance's world box is computed in f64 from its mesh's boxes,
//!   widened by the error bound of an f32 transform and rounded outward to f32, and the mesh's own boxes are tested with Ize's conservative
//!   slabs in object space;
//! - *no over/underflow*: the per-ray power-of-two scale is taken from the mesh's root box and
//!   the object-space origin.
//!
//! What is weaker than for a flattened scene: the traced ray is the exact one perturbed by the
//! bound above, so `t` and the hit point carry that error on top of the triangle test's (a
//! relative `t` error of about `4·2⁻²⁴·(|o'| + t·|d'|)/(t·|d'|)`), and a ray within that distance
//! of a mesh edge may hit either neighbour. A flattened scene has the same kind of error, in
//! its vertices: `M·v` rounded to f32; the two agree to the rule of [`compare_flattened`] (same instance and
//! primitive except within 1e-6 relative of an edge, `t` within 1e-5), which the tests check.

mod compare;

pub use compare::{EDGE_REL_TOL, FlatComparison, FlatDiff, compare_flattened};

use bytemuck::{Pod, Zeroable};
use glam::{DMat4, DVec3, Mat4, Vec3};

use crate::build::{BuildConfig, build, build_triangles};
use crate::{Aabb, Bvh, BvhNode, Hit, INVALID_PRIM, Ray};

/// An affine transform as three rows `[m₀ m₁ m₂ t]`: `p' = M·p + t`.
///
/// `repr(C)`, `Pod`, 48 bytes (row-major, as Vulkan's `VkTransformMatrixKHR` and OptiX).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Transform3x4 {
    pub rows: [[f32; 4]; 3],
}
const _: () = assert!(size_of::<Transform3x4>() == 48);

impl Default for Transform3x4 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Transform3x4 {
    pub const IDENTITY: Self = Self {
        rows: [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ],
    };

    /// The affine part of `m` (its last row is ignored).
    pub fn from_mat4(m: &Mat4) -> Self {
        let r = m.transpose().to_cols_array_2d();
        Self {
            rows: [r[0], r[1], r[2]],
        }
    }

    pub fn to_mat4(&self) -> Mat4 {
        let [a, b, c] = self.rows;
        Mat4::from_cols_array_2d(&[a, b, c, [0.0, 0.0, 0.0, 1.0]]).transpose()
    }

    fn to_dmat4(self) -> DMat4 {
        let r = self.rows.map(|row| row.map(f64::from));
        DMat4::from_cols_array_2d(&[r[0], r[1], r[2], [0.0, 0.0, 0.0, 1.0]]).transpose()
    }

    /// `M·p + t` in f32, in the order the kernels use.
    #[inline]
    pub fn transform_point(&self, p: Vec3) -> Vec3 {
        let f = |r: &[f32; 4]| ((r[0] * p.x + r[1] * p.y) + r[2] * p.z) + r[3];
        Vec3::new(f(&self.rows[0]), f(&self.rows[1]), f(&self.rows[2]))
    }

    /// `M·v` in f32, in the order the kernels use.
    #[inline]
    pub fn transform_vector(&self, v: Vec3) -> Vec3 {
        let f = |r: &[f32; 4]| (r[0] * v.x + r[1] * v.y) + r[2] * v.z;
        Vec3::new(f(&self.rows[0]), f(&self.rows[1]), f(&self.rows[2]))
    }

    /// The inverse, computed in f64 and rounded to f32; `None` when the transform is singular
    /// (determinant zero at f64 precision) or not finite.
    pub fn inverse(&self) -> Option<Self> {
        let m = self.to_dmat4();
        let det = m.determinant();
        if !det.is_finite() || det == 0.0 || !self.rows.iter().flatten().all(|x| x.is_finite()) {
            return None;
        }
        let inv = m.inverse().transpose().to_cols_array_2d();
        let row = |r: [f64; 4]| r.map(|x| x as f32);
        let out = Self {
            rows: [row(inv[0]), row(inv[1]), row(inv[2])],
        };
        out.rows
            .iter()
            .flatten()
            .all(|x| x.is_finite())
            .then_some(out)
    }

    /// The ray in the space this transform maps from (`self` is world-to-object): origin and
    /// direction transformed, the interval `(ray.tmin, tmax)`; `t` is unchanged by it.
    #[inline]
    pub fn object_ray(&self, ray: &Ray, tmax: f32) -> Ray {
        Ray::new(
            self.transform_point(ray.o()),
            self.transform_vector(ray.d()),
            ray.tmin,
            tmax,
        )
    }

    /// The box of `b` transformed, computed in f64 from its corners, widened by the rounding
    /// error an f32 transform of a point can make (`TRANSFORM_ERROR`) and rounded outward to
    /// f32: it holds every point of `b`'s image and every f32-transformed point of `b`.
    pub fn transform_box(&self, b: &Aabb) -> Aabb {
        if b.is_empty() {
            return Aabb::EMPTY;
        }
        let m = self.to_dmat4();
        let (lo, hi) = (b.min.as_dvec3(), b.max.as_dvec3());
        let abs = DMat4::from_cols(
            m.x_axis.abs(),
            m.y_axis.abs(),
            m.z_axis.abs(),
            m.w_axis.abs(),
        );
        let mut out = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        for k in 0..8 {
            let c = DVec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            );
            let p = m.transform_point3(c);
            // What f32 rounding of this transform (or of a ray by the inverse) can move a
            // point: γ(4) of the magnitudes summed.
            let e = abs.transform_point3(c.abs()) * TRANSFORM_ERROR;
            out = (out.0.min(p - e), out.1.max(p + e));
        }
        let down = |x: f64| {
            let f = x as f32;
            if f64::from(f) > x { f.next_down() } else { f }
        };
        let up = |x: f64| {
            let f = x as f32;
            if f64::from(f) < x { f.next_up() } else { f }
        };
        Aabb::new(
            Vec3::new(down(out.0.x), down(out.0.y), down(out.0.z)),
            Vec3::new(up(out.1.x), up(out.1.y), up(out.1.z)),
        )
    }
}

/// Relative error bound of an f32 affine transform of a point, `γ(4) = 4ε/(1 − 4ε)`
/// (`ε = 2⁻²⁴`), doubled for the rounding of the transform's own entries.
const TRANSFORM_ERROR: f64 =
    2.0 * (4.0 * 5.960_464_477_539_063e-8) / (1.0 - 4.0 * 5.960_464_477_539_063e-8);

/// One placement of a mesh: its object-to-world transform and the mesh's index.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Instance {
    pub transform: Transform3x4,
    pub mesh: u32,
}

/// A closest hit in a two-level scene: the hit in the mesh's terms (`prim` indexes the mesh's
/// triangles) and the instance it was found in; a miss has `instance == INVALID_PRIM`.
///
/// `repr(C)`, `Pod`, 20 bytes. WGSL twin: `InstanceHit` in `shaders/trace_instanced.wgsl`
/// (the batch kernel writes the 16-byte [`Hit`]s and the instance ids to separate buffers, so
/// the `Hit` layout of every kernel stays as it is).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct InstanceHit {
    pub hit: Hit,
    pub instance: u32,
}
const _: () = assert!(size_of::<InstanceHit>() == 20);

impl InstanceHit {
    pub const MISS: Self = Self {
        hit: Hit::MISS,
        instance: INVALID_PRIM,
    };

    #[inline]
    pub fn is_hit(&self) -> bool {
        self.hit.is_hit()
    }
}

impl Default for InstanceHit {
    fn default() -> Self {
        Self::MISS
    }
}

/// A bottom-level structure: one mesh's triangles in its own space, in their original order,
/// and the BVH over them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Blas {
    pub tris: Vec<[Vec3; 3]>,
    pub bvh: Bvh,
}

impl Blas {
    /// Builds the mesh's tree with `config`.
    pub fn new(tris: Vec<[Vec3; 3]>, config: &BuildConfig) -> Self {
        let bvh = build_triangles(&tris, config);
        Self { tris, bvh }
    }
}

/// What can be wrong with a two-level scene.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum InstanceError {
    #[error("instance {instance} places mesh {mesh}, but there are {meshes} meshes")]
    NoSuchMesh {
        instance: usize,
        mesh: u32,
        meshes: usize,
    },
    #[error("instance {instance}: the transform is singular or not finite: {rows:?}")]
    Singular {
        instance: usize,
        rows: [[f32; 4]; 3],
    },
    #[error("{given} transforms for {instances} instances")]
    CountMismatch { given: usize, instances: usize },
}

/// A two-level scene: meshes ([`Blas`]), instances, and the top-level BVH over the instances'
/// world boxes (its primitive `i` is instance `i`). See the module docs.
#[derive(Clone, Debug)]
pub struct InstancedBvh {
    pub meshes: Vec<Blas>,
    instances: Vec<Instance>,
    /// World-to-object transform of each instance ([`Transform3x4::inverse`]).
    inverses: Vec<Transform3x4>,
    /// World box of each instance ([`Transform3x4::transform_box`] of its mesh's boxes).
    boxes: Vec<Aabb>,
    /// The top level.
    pub top: Bvh,
    config: BuildConfig,
}

/// Nodes near the root whose transformed boxes bound an instance: a rotated mesh's box from
/// its root alone is up to √3 times too wide per axis.
const BOX_FRONTIER: usize = 16;

/// The builder settings of the top level: one instance a leaf (an instance costs a transform
/// and a whole traversal, so a leaf of two is never cheaper to test than an inner node).
pub fn top_level_config(base: &BuildConfig) -> BuildConfig {
    BuildConfig {
        max_leaf_size: 1,
        min_leaf_size: 1,
        ..base.clone()
    }
}

impl InstancedBvh {
    /// The two-level scene of `instances` over `meshes`, its top level built with `config`'s
    /// strategy ([`top_level_config`]).
    pub fn new(
        meshes: Vec<Blas>,
        instances: Vec<Instance>,
        config: &BuildConfig,
    ) -> Result<Self, InstanceError> {
        for (i, inst) in instances.iter().enumerate() {
            if inst.mesh as usize >= meshes.len() {
                return Err(InstanceError::NoSuchMesh {
                    instance: i,
                    mesh: inst.mesh,
                    meshes: meshes.len(),
                });
            }
        }
        let mut s = Self {
            meshes,
            instances: Vec::new(),
            inverses: Vec::new(),
            boxes: Vec::new(),
            top: Bvh::default(),
            config: top_level_config(config),
        };
        s.instances = instances;
        let transforms: Vec<Transform3x4> = s.instances.iter().map(|i| i.transform).collect();
        s.place(&transforms)?;
        s.rebuild();
        Ok(s)
    }

    pub fn instances(&self) -> &[Instance] {
        &self.instances
    }

    /// World-to-object transform of instance `i`.
    pub fn inverse(&self, i: usize) -> &Transform3x4 {
        &self.inverses[i]
    }

    /// World boxes of the instances (the top level's primitives).
    pub fn instance_boxes(&self) -> &[Aabb] {
        &self.boxes
    }

    /// Triangles placed in the world (each instance counts its mesh's).
    pub fn placed_triangles(&self) -> usize {
        self.instances
            .iter()
            .map(|i| self.meshes[i.mesh as usize].tris.len())
            .sum()
    }

    /// Triangles stored (each mesh once).
    pub fn unique_triangles(&self) -> usize {
        self.meshes.iter().map(|m| m.tris.len()).sum()
    }

    /// Moves every instance to `transforms[i]` (object-to-world) and recomputes the inverses
    /// and world boxes; the top level is stale until [`refit`](Self::refit) or
    /// [`rebuild`](Self::rebuild). The meshes are not touched.
    pub fn set_transforms(&mut self, transforms: &[Transform3x4]) -> Result<(), InstanceError> {
        if transforms.len() != self.instances.len() {
            return Err(InstanceError::CountMismatch {
                given: transforms.len(),
                instances: self.instances.len(),
            });
        }
        self.place(transforms)
    }

    fn place(&mut self, transforms: &[Transform3x4]) -> Result<(), InstanceError> {
        let mut inverses = Vec::with_capacity(transforms.len());
        let mut boxes = Vec::with_capacity(transforms.len());
        for (i, t) in transforms.iter().enumerate() {
            let inv = t.inverse().ok_or(InstanceError::Singular {
                instance: i,
                rows: t.rows,
            })?;
            inverses.push(inv);
            let mesh = &self.meshes[self.instances[i].mesh as usize];
            boxes.push(
                frontier(&mesh.bvh)
                    .iter()
                    .fold(Aabb::EMPTY, |b, n| b.union(t.transform_box(&n.aabb()))),
            );
        }
        for (inst, t) in self.instances.iter_mut().zip(transforms) {
            inst.transform = *t;
        }
        self.inverses = inverses;
        self.boxes = boxes;
        Ok(())
    }

    /// Brings the top level's boxes up to the instances' current boxes (same topology):
    /// a reverse pass over at most `2 × instances` nodes.
    pub fn refit(&mut self) {
        let nodes = &mut self.top.nodes;
        for j in (0..nodes.len()).rev() {
            let n = nodes[j];
            let b = if n.is_leaf() {
                let f = n.left_or_first as usize;
                self.top.prim_indices[f..f + n.count as usize]
                    .iter()
                    .fold(Aabb::EMPTY, |b, &p| b.union(self.boxes[p as usize]))
            } else {
                let c = n.left_or_first as usize;
                nodes[c].aabb().union(nodes[c + 1].aabb())
            };
            nodes[j].set_aabb(b);
        }
    }

    /// Builds the top level afresh over the instances' current boxes.
    pub fn rebuild(&mut self) {
        let centroids: Vec<Vec3> = self.boxes.iter().map(|b| (b.min + b.max) * 0.5).collect();
        self.top = build(&self.boxes, &centroids, &self.config);
    }

    /// Bytes of the two-level layout the GPU holds: the top level's nodes, 64 bytes per
    /// instance record, and each mesh's nodes and 48-byte triangles once.
    pub fn bytes(&self) -> u64 {
        let node = size_of::<BvhNode>() as u64;
        let top = self.top.nodes.len() as u64 * node + self.instances.len() as u64 * 64;
        top + self
            .meshes
            .iter()
            .map(|m| m.bvh.nodes.len() as u64 * node + m.tris.len() as u64 * 48)
            .sum::<u64>()
    }

    /// The scene flattened into world-space triangles, instance after instance (each in its
    /// mesh's triangle order), vertices transformed in f32 ([`Transform3x4::transform_point`]),
    /// with the first flattened triangle of each instance: flattened triangle
    /// `first[i] + prim` is instance `i`'s `prim`.
    pub fn flatten(&self) -> (Vec<[Vec3; 3]>, Vec<u32>) {
        let mut tris = Vec::with_capacity(self.placed_triangles());
        let mut first = Vec::with_capacity(self.instances.len());
        for inst in &self.instances {
            first.push(tris.len() as u32);
            let m = &self.meshes[inst.mesh as usize];
            tris.extend(
                m.tris
                    .iter()
                    .map(|t| t.map(|v| inst.transform.transform_point(v))),
            );
        }
        (tris, first)
    }
}

/// Up to [`BOX_FRONTIER`] nodes whose boxes together cover the tree: breadth first from the
/// root, an inner node replaced by its two children while room is left.
fn frontier(bvh: &Bvh) -> Vec<BvhNode> {
    let Some(root) = bvh.nodes.first() else {
        return Vec::new();
    };
    let mut out = vec![*root];
    let mut k = 0;
    while k < out.len() && out.len() < BOX_FRONTIER {
        let n = out[k];
        if n.is_leaf() {
            k += 1;
            continue;
        }
        let c = n.left_or_first as usize;
        out.swap_remove(k);
        out.push(bvh.nodes[c]);
        out.push(bvh.nodes[c + 1]);
    }
    out
}
