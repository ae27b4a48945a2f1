//! What the shading kernels read besides the BVH: the GPU-shared structs (each with its WGSL
//! twin in `shaders/shade.wgsl`), the per-triangle shading data and materials, and the
//! parallel writes that upload them.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use rayon::prelude::*;
use raypack_bvh::INVALID_PRIM;
use raypack_gpu::write_buffer_par;
use wgpu::util::DeviceExt as _;

use crate::render::{AMBIENT, BACKGROUND, DEFAULT_ALBEDO, Prepared};
use crate::shade_compose::ShadeConstants;

/// Uniform of the shading kernels. `repr(C)`, `Pod`, 64 bytes. WGSL twin: `ShadeParams` in
/// `shaders/shade.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ShadeParams {
    pub light_pos: [f32; 3],
    pub mode: u32,
    pub light_color: [f32; 3],
    pub directional: u32,
    pub ao_len: f32,
    pub sample: u32,
    pub samples: u32,
    pub pad0: u32,
    pub pad1: [u32; 4],
}
const _: () = assert!(size_of::<ShadeParams>() == 64);

/// Per-triangle shading data in the scene's original order: the unit geometric normal and
/// the material index. `repr(C)`, `Pod`, 16 bytes. WGSL twin: `ShadeTri`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ShadeTri {
    pub ng: [f32; 3],
    pub material: u32,
}
const _: () = assert!(size_of::<ShadeTri>() == 16);

/// A material as the shading kernels read it. `repr(C)`, `Pod`, 32 bytes. WGSL twin: `Material`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuMaterial {
    pub base_color: [f32; 4],
    pub emission: [f32; 4],
}
const _: () = assert!(size_of::<GpuMaterial>() == 32);

/// One rendered pixel as read back. `repr(C)`, `Pod`, 32 bytes. WGSL twin: `Pixel`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuPixel {
    pub color: [f32; 3],
    pub depth: f32,
    pub normal: [f32; 3],
    pub pad: f32,
}
const _: () = assert!(size_of::<GpuPixel>() == 32);

/// The constants the shading WGSL is composed with, from their Rust homes.
pub fn shade_constants() -> ShadeConstants {
    ShadeConstants {
        invalid_prim: INVALID_PRIM,
        ambient: AMBIENT,
        background: BACKGROUND,
        offset_origin: raypack_bvh::OFFSET_ORIGIN,
        offset_float_scale: raypack_bvh::OFFSET_FLOAT_SCALE,
        offset_int_scale: raypack_bvh::OFFSET_INT_SCALE,
    }
}

/// Per-triangle shading data (unit geometric normal, material index): the same values the CPU
/// renderer computes in [`crate::render::surface`]. Computed in parallel (rayon).
pub fn shade_tris(p: &Prepared) -> Vec<ShadeTri> {
    let mut v = Vec::new();
    shade_tris_into(p, &mut v);
    v
}

/// [`shade_tris`] into `out` (its allocation reused: `collect_into_vec`), for per-frame updates.
pub fn shade_tris_into(p: &Prepared, out: &mut Vec<ShadeTri>) {
    let st = ShadeTriFn::new(p);
    p.tris
        .par_iter()
        .enumerate()
        .map(|(i, t)| st.get(i, t))
        .collect_into_vec(out);
}

/// Computes one triangle's [`ShadeTri`] (shared by [`shade_tris_into`] and the in-place
/// upload of [`GpuRenderer::update`], so both give the same bits).
pub(super) struct ShadeTriFn<'a> {
    nmat: usize,
    ids: Option<&'a [u32]>,
}

impl<'a> ShadeTriFn<'a> {
    pub(super) fn new(p: &'a Prepared) -> Self {
        let nmat = p.scene.materials.len();
        Self {
            nmat,
            ids: p.scene.material_ids.as_deref().filter(|_| nmat > 0),
        }
    }

    #[inline]
    pub(super) fn get(&self, i: usize, [v0, v1, v2]: &[Vec3; 3]) -> ShadeTri {
        ShadeTri {
            ng: (*v1 - *v0).cross(*v2 - *v0).normalize_or_zero().to_array(),
            material: self.ids.map_or(0, |ids| ids[i].min(self.nmat as u32 - 1)),
        }
    }
}

/// Vertex normals as the shading kernels read them (`vec4` each, w = 0), in parallel into `out`.
pub(super) fn normals_into(n: &[Vec3], out: &mut Vec<[f32; 4]>) {
    n.par_iter()
        .map(|v| [v.x, v.y, v.z, 0.0])
        .collect_into_vec(out);
}

/// Bytes one task of [`write_buffer_fill_par`] computes and copies (a multiple of every
/// element size it is used with: 16 bytes).
const PAR_FILL_BLOCK: usize = 1 << 16;

/// Writes `count` elements of `T` into `buf` from offset 0, element `k` being what `fill`
/// puts at `out[k - start]` in `fill(start, out)`: the elements are computed block by block
/// on the rayon pool straight into wgpu's staging memory (`queue.write_buffer_with`), through a
/// 64 KiB scratch block per task that stays in cache — no frame-sized intermediate array and
/// no second pass over one. `size_of::<T>()` must divide 64 KiB (checked; otherwise the
/// elements go through one array and [`write_buffer_par`]).
pub(super) fn write_buffer_fill_par<T: Pod + Send>(
    queue: &wgpu::Queue,
    buf: &wgpu::Buffer,
    count: usize,
    fill: impl Fn(usize, &mut [T]) + Sync,
) {
    let elem = size_of::<T>();
    let bytes = count * elem;
    let size = match wgpu::BufferSize::new(bytes as u64) {
        Some(s) if elem > 0 && PAR_FILL_BLOCK.is_multiple_of(elem) => s,
        _ => {
            let mut v = vec![T::zeroed(); count];
            fill(0, &mut v);
            write_buffer_par(queue, buf, bytemuck::cast_slice(&v));
            return;
        }
    };
    // `None`: wgpu reported a validation error already (as write_buffer would).
    let Some(mut view) = queue.write_buffer_with(buf, 0, size) else {
        return;
    };
    let per = PAR_FILL_BLOCK / elem;
    let (blocks, mut tail) = view.slice(..).into_chunks::<PAR_FILL_BLOCK>();
    let blocks: Vec<_> = blocks.into_iter().enumerate().collect();
    blocks.into_par_iter().for_each_init(
        || vec![T::zeroed(); per],
        |scratch, (b, dst)| {
            fill(b * per, scratch);
            let mut dst: wgpu::WriteOnly<'_, [u8]> = dst.into();
            dst.copy_from_slice(bytemuck::cast_slice(scratch));
        },
    );
    let start = bytes / PAR_FILL_BLOCK * per;
    let mut rest = vec![T::zeroed(); count - start];
    fill(start, &mut rest);
    tail.copy_from_slice(bytemuck::cast_slice(&rest));
}

/// The material table (one default material when the scene has none).
pub fn gpu_materials(p: &Prepared) -> Vec<GpuMaterial> {
    let four = |v: Vec3| [v.x, v.y, v.z, 0.0];
    if p.scene.materials.is_empty() || p.scene.material_ids.is_none() {
        return vec![GpuMaterial {
            base_color: four(Vec3::splat(DEFAULT_ALBEDO)),
            emission: [0.0; 4],
        }];
    }
    p.scene
        .materials
        .iter()
        .map(|m| GpuMaterial {
            base_color: four(m.base_color),
            emission: four(m.emission),
        })
        .collect()
}

/// A storage buffer holding `bytes` (padded to the 16 bytes a binding needs at least).
pub(crate) fn storage_init(device: &wgpu::Device, label: &str, bytes: &[u8]) -> wgpu::Buffer {
    // A zero-length storage binding is invalid; bind at least 16 bytes.
    let padded;
    let contents = if bytes.len() < 16 {
        padded = [bytes, &[0u8; 16][..16 - bytes.len()]].concat();
        &padded[..]
    } else {
        bytes
    };
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
    })
}

/// A storage buffer of `size` bytes (at least 16) that kernels write and passes copy from and
/// clear: what the per-frame buffers of both renderers are.
pub(crate) fn storage_buffer(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16),
        usage: wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// The compute pipeline of `module`'s entry point `entry`, its layout derived from the
/// bindings the entry point uses.
pub(crate) fn compute_pipeline(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    entry: &str,
) -> wgpu::ComputePipeline {
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: None,
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

/// A bind group of group 0 of `pipe`: buffer `buf` at binding `b` for each `(b, buf)`.
pub(crate) fn bind_buffers(
    device: &wgpu::Device,
    pipe: &wgpu::ComputePipeline,
    label: &str,
    entries: &[(u32, &wgpu::Buffer)],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry<'_>> = entries
        .iter()
        .map(|(b, buf)| wgpu::BindGroupEntry {
            binding: *b,
            resource: buf.as_entire_binding(),
        })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout: &pipe.get_bind_group_layout(0),
        entries: &entries,
    })
}
