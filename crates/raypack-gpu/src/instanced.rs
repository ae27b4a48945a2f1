//! [`InstancedAccel`]: the [`Accel`](crate::Accel)'s two-level sibling (Embree's instances,
//! OptiX's instance acceleration structures) over `raypack_bvh::tlas`: a bottom-level tree
//! per mesh, built and uploaded once, and a top level over the instances' world boxes that
//! [`InstancedAccel::set_transforms`] refits or rebuilds and re-uploads alone. One query API
//! on the CPU and the GPU (`shaders/trace_instanced.wgsl`), closest and any hits, the same
//! [`Ray`] and 16-byte [`Hit`] buffers as the `Accel`'s, and the same status rules
//! ([`InstancedAccel::finish`]).
//!
//! GPU layout, all in the scene's node and triangle arrays (so its chunking and the user
//! module's bindings are the single-level ones):
//! - nodes `0 .. top_capacity`: the top level (`2 × instances − 1` slots reserved, so a
//!   rebuild never moves what follows), its leaves pointing at instance records;
//! - then two slots per instance ([`GpuInstance`], in the top level's leaf order);
//! - then each mesh's nodes, child and leaf indices rebased onto the shared arrays; the
//!   triangle array holds each mesh's 48-byte triangles once, `prim` = the index in its mesh.
//!
//! Buffers of the `*_into` calls: rays and hits as [`Accel`](crate::Accel)'s (`Ray` 32 bytes,
//! `Hit` 16 bytes: `prim` the triangle's index in its mesh), plus `instances`: one `u32` per
//! ray, the instance of its hit (`INVALID_PRIM` for a miss).

use bytemuck::{Pod, Zeroable};
use raypack_bvh::build::BuildConfig;
use raypack_bvh::tlas::{Blas, Instance, InstanceHit, InstancedBvh, Transform3x4};
use raypack_bvh::traverse::{TraceOptions, intersect_instances, occluded_instances};
use raypack_bvh::{Bvh, BvhNode, GpuTriangle, INVALID_PRIM, Ray};

use crate::compose::{STACK_SIZES, traverse_stack};
use crate::instanced_dispatch::{InstancedGpu, InstancedIo};
use crate::{GpuContext, GpuError, GpuScene, Result, SceneOptions};

/// One instance as the kernel reads it: two 32-byte node slots.
///
/// `repr(C)`, `Pod`, 64 bytes. WGSL twin: `InstanceRecord` in `shaders/trace_instanced.wgsl`
/// (`load_instance`): the world-to-object rows, the mesh's root node slot and the instance.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuInstance {
    pub world_to_object: [[f32; 4]; 3],
    pub blas_root: u32,
    pub instance: u32,
    pub pad: [u32; 2],
}
const _: () = assert!(size_of::<GpuInstance>() == 2 * size_of::<BvhNode>());

/// How an [`InstancedAccel`] is built and traced.
#[derive(Clone, Debug, Default)]
pub struct InstancedDesc {
    /// Build quality of the meshes and of the top level.
    pub build: BuildConfig,
    /// Triangle test and slab precision, the same on the CPU and the GPU.
    pub options: TraceOptions,
    /// Upload options (binding chunk size).
    pub scene: SceneOptions,
}

/// A two-level acceleration structure on the CPU or a GPU device; see the module docs.
#[derive(Debug)]
pub struct InstancedAccel {
    desc: InstancedDesc,
    cpu: InstancedBvh,
    gpu: Option<Box<InstancedGpu>>,
}

/// Levels of the deepest leaf of `bvh` (0 for an empty tree).
fn depth(bvh: &Bvh) -> u32 {
    let mut out = 0;
    let mut stack = vec![(0usize, 1u32)];
    while let Some((i, d)) = stack.pop() {
        let Some(n) = bvh.nodes.get(i) else { continue };
        out = out.max(d);
        if !n.is_leaf() && d < 1024 {
            let c = n.left_or_first as usize;
            stack.push((c, d + 1));
            stack.push((c + 1, d + 1));
        }
    }
    out
}

/// The node slots the top level may ever take: a binary tree over `n` leaves of one.
pub(crate) fn top_capacity(instances: usize) -> usize {
    (2 * instances).saturating_sub(1).max(1)
}

/// The GPU arrays of `s`: every node slot and every triangle, and each mesh's root slot.
pub(crate) fn gpu_arrays(s: &InstancedBvh) -> (Vec<BvhNode>, Vec<GpuTriangle>, Vec<u32>) {
    let cap = top_capacity(s.instances().len());
    let mesh_base = cap + 2 * s.instances().len();
    let mut nodes = vec![BvhNode::zeroed(); mesh_base];
    let mut tris = Vec::with_capacity(s.unique_triangles());
    let mut roots = Vec::with_capacity(s.meshes.len());
    for m in &s.meshes {
        let (nb, tb) = (nodes.len() as u32, tris.len() as u32);
        roots.push(nb);
        nodes.extend(m.bvh.nodes.iter().map(|n| {
            let mut n = *n;
            n.left_or_first += if n.is_leaf() { tb } else { nb };
            n
        }));
        tris.extend(m.bvh.gpu_triangles(&m.tris));
    }
    top_region(s, &roots, &mut nodes[..mesh_base]);
    (nodes, tris, roots)
}

/// Writes the top level and the instance records into `out` (`top_capacity + 2 × instances`
/// slots).
pub(crate) fn top_region(s: &InstancedBvh, roots: &[u32], out: &mut [BvhNode]) {
    let cap = top_capacity(s.instances().len());
    for (k, n) in s.top.nodes.iter().enumerate() {
        let mut n = *n;
        if n.is_leaf() {
            n.left_or_first = (cap + 2 * n.left_or_first as usize) as u32;
        }
        out[k] = n;
    }
    out[s.top.nodes.len()..cap].fill(BvhNode::zeroed());
    for (k, &i) in s.top.prim_indices.iter().enumerate() {
        let rec = GpuInstance {
            world_to_object: s.inverse(i as usize).rows,
            blas_root: roots[s.instances()[i as usize].mesh as usize],
            instance: i,
            pad: [0; 2],
        };
        let pair: [BvhNode; 2] = bytemuck::cast(rec);
        out[cap + 2 * k..cap + 2 * k + 2].copy_from_slice(&pair);
    }
}

/// Levels of the deepest mesh tree of `s` (fixed: moving instances never changes it).
pub(crate) fn mesh_depth(s: &InstancedBvh) -> u32 {
    s.meshes.iter().map(|m| depth(&m.bvh)).max().unwrap_or(0)
}

/// Entries the kernel's stacks need (top level and meshes alike, the meshes' depth known:
/// [`mesh_depth`]), checked against the largest stack the variants have; only the top level
/// is walked.
pub(crate) fn stack_need_with(s: &InstancedBvh, mesh_depth: u32) -> Result<u32> {
    let deepest = mesh_depth.max(depth(&s.top));
    let capacity = STACK_SIZES[2];
    if deepest.saturating_sub(1) > capacity {
        return Err(GpuError::BvhTooDeep {
            depth: deepest,
            capacity,
        });
    }
    Ok(traverse_stack(deepest.saturating_sub(1)))
}

impl InstancedAccel {
    /// Builds a tree per mesh and the top level over `instances`, and uploads them to `ctx`.
    pub fn new(
        ctx: &GpuContext,
        meshes: Vec<Vec<[glam::Vec3; 3]>>,
        instances: Vec<Instance>,
        desc: &InstancedDesc,
    ) -> Result<Self> {
        let mut a = Self::new_cpu(meshes, instances, desc)?;
        a.gpu = Some(Box::new(InstancedGpu::upload(ctx, &a.cpu, desc)?));
        Ok(a)
    }

    /// [`InstancedAccel::new`] for CPU queries.
    pub fn new_cpu(
        meshes: Vec<Vec<[glam::Vec3; 3]>>,
        instances: Vec<Instance>,
        desc: &InstancedDesc,
    ) -> Result<Self> {
        let blas = meshes
            .into_iter()
            .map(|t| Blas::new(t, &desc.build))
            .collect();
        let cpu = InstancedBvh::new(blas, instances, &desc.build).map_err(invalid)?;
        Ok(Self {
            desc: desc.clone(),
            cpu,
            gpu: None,
        })
    }

    /// An accel over a two-level structure built elsewhere, uploaded to `ctx` when given.
    pub fn with_bvh(
        ctx: Option<&GpuContext>,
        cpu: InstancedBvh,
        desc: &InstancedDesc,
    ) -> Result<Self> {
        let gpu = match ctx {
            Some(ctx) => Some(Box::new(InstancedGpu::upload(ctx, &cpu, desc)?)),
            None => None,
        };
        Ok(Self {
            desc: desc.clone(),
            cpu,
            gpu,
        })
    }

    /// The two-level structure (meshes, instances, top level).
    pub fn bvh(&self) -> &InstancedBvh {
        &self.cpu
    }

    pub fn options(&self) -> TraceOptions {
        self.desc.options
    }

    /// GPU bytes of the two-level layout (the CPU structure's count when on the CPU).
    pub fn bytes(&self) -> u64 {
        match &self.gpu {
            Some(g) => g.scene.bytes(),
            None => self.cpu.bytes(),
        }
    }

    /// The uploaded arrays; `None` on the CPU.
    pub fn gpu_scene(&self) -> Option<&GpuScene> {
        self.gpu.as_ref().map(|g| &g.scene)
    }

    pub(crate) fn gpu(&self, what: &str) -> Result<&InstancedGpu> {
        self.gpu.as_deref().ok_or_else(|| GpuError::InvalidConfig {
            reason: format!("{what} needs an instanced accel on a GPU device"),
        })
    }

    /// Moves the instances to `transforms` (object-to-world, one per instance) and brings
    /// the top level up to date: a refit of its boxes, or with `rebuild` a new top level
    /// over the instances' boxes; only the top level and the instance records are uploaded.
    /// A rebuild that deepens the top level past the kernel's stack recompiles it (and makes a
    /// user module stale).
    pub fn set_transforms(&mut self, transforms: &[Transform3x4], rebuild: bool) -> Result<()> {
        self.cpu.set_transforms(transforms).map_err(invalid)?;
        if rebuild {
            self.cpu.rebuild();
        } else {
            self.cpu.refit();
        }
        match &mut self.gpu {
            Some(g) => g.update_top(&self.cpu),
            None => Ok(()),
        }
    }

    /// Closest hit of every ray, with its instance.
    pub fn intersect(&self, rays: &[Ray]) -> Result<Vec<InstanceHit>> {
        match &self.gpu {
            None => Ok(intersect_instances(&self.cpu, rays, &self.desc.options)),
            Some(g) => g.intersect(rays),
        }
    }

    /// Whether anything lies on each ray in `(tmin, tmax)`.
    pub fn occluded(&self, rays: &[Ray]) -> Result<Vec<bool>> {
        match &self.gpu {
            None => Ok(occluded_instances(&self.cpu, rays, &self.desc.options)),
            Some(g) => {
                let words = g.occluded(rays)?;
                Ok(crate::accel::occlusion_bools(&words, rays.len()))
            }
        }
    }

    /// Records closest-hit traversal of `count` rays from `rays` into `hits` (16-byte
    /// [`Hit`](raypack_bvh::Hit)s) and `instances` (a `u32` per ray) on `encoder`; call
    /// [`finish`](Self::finish) after submitting.
    pub fn intersect_into(
        &self,
        rays: &wgpu::Buffer,
        hits: &wgpu::Buffer,
        instances: &wgpu::Buffer,
        count: u32,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<()> {
        let g = self.gpu("intersect_into")?;
        g.encode_checked(InstancedIo::closest(rays, hits, instances, count), encoder)
    }

    /// Records any-hit traversal of `count` rays into the bitset `bits` (`STORAGE |
    /// COPY_DST`, [`occlusion_words`](crate::occlusion_words)`(count)` words, cleared first).
    pub fn occluded_into(
        &self,
        rays: &wgpu::Buffer,
        bits: &wgpu::Buffer,
        count: u32,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<()> {
        let g = self.gpu("occluded_into")?;
        g.encode_checked(InstancedIo::any(rays, bits, count), encoder)
    }

    /// Waits for submitted work and reads the kernel's status, as
    /// [`Accel::finish`](crate::Accel::finish) does; always `Ok` on the CPU.
    pub fn finish(&self) -> Result<()> {
        match &self.gpu {
            None => Ok(()),
            Some(g) => g.finish(),
        }
    }
}

impl Drop for InstancedAccel {
    fn drop(&mut self) {
        if let Some(g) = &self.gpu
            && g.take_pending()
            && let Err(e) = g.check()
        {
            log::error!("an instanced accel dropped with an unchecked kernel error: {e}");
        }
    }
}

fn invalid(e: raypack_bvh::tlas::InstanceError) -> GpuError {
    GpuError::InvalidConfig {
        reason: e.to_string(),
    }
}

/// The instance of each hit of `hits` (`INVALID_PRIM` where it missed).
pub(crate) fn join(hits: Vec<raypack_bvh::Hit>, instances: &[u32]) -> Vec<InstanceHit> {
    hits.into_iter()
        .zip(instances)
        .map(|(hit, &instance)| InstanceHit {
            hit,
            instance: if hit.is_hit() { instance } else { INVALID_PRIM },
        })
        .collect()
}
