//! The scene's GPU buffers: chunk planning under the adapter's binding limits, the bind group
//! over the chunks, and the (multi-threaded) writes into wgpu's staging memory.

use bytemuck::Zeroable as _;
use raypack_bvh::{BvhNode, GpuTriangle};
use wgpu::util::DeviceExt as _;

use super::{DISPATCH_STORAGE_BINDINGS, TriangleData};
use crate::compose::{MAX_CHUNKS, TRI_BINDING_BASE, VERTEX_BINDING};
use crate::{GpuContext, GpuError, Result};

/// The most bytes one binding may hold: min(binding limit, buffer limit), lowered to the
/// caller's `max_chunk_bytes`.
pub(super) fn chunk_limit(ctx: &GpuContext, max_chunk_bytes: Option<u64>) -> u64 {
    let limits = ctx.device.limits();
    let adapter_chunk = limits
        .max_storage_buffer_binding_size
        .min(limits.max_buffer_size);
    max_chunk_bytes.map_or(adapter_chunk, |b| b.min(adapter_chunk))
}

/// The name of the limit `chunk_limit` (from [`chunk_limit`]) is: the adapter's binding or
/// buffer size, or the chunk size the caller asked for.
pub(super) fn limit_name(ctx: &GpuContext, chunk_limit: u64) -> &'static str {
    let limits = ctx.device.limits();
    if chunk_limit == limits.max_storage_buffer_binding_size {
        "max_storage_buffer_binding_size"
    } else if chunk_limit == limits.max_buffer_size {
        "max_buffer_size"
    } else {
        "SceneOptions::max_chunk_bytes"
    }
}

/// The shared positions of the indexed layout (`None` for a soup), checked to fit their one
/// binding.
pub(super) fn vertex_bytes<'a>(
    ctx: &GpuContext,
    data: TriangleData<'a>,
    chunk_limit: u64,
) -> Result<Option<&'a [u8]>> {
    let v: &[u8] = match data {
        TriangleData::Soup(_) => return Ok(None),
        TriangleData::Indexed(_, v) => bytemuck::cast_slice(v),
    };
    if v.len() as u64 > chunk_limit {
        return Err(GpuError::SceneTooLarge {
            adapter: ctx.info.name.clone(),
            what: "vertex positions (one binding in the indexed layout)",
            bytes: v.len() as u64,
            limit: limit_name(ctx, chunk_limit),
            limit_bytes: chunk_limit,
            max_bindings: 1,
        });
    }
    Ok(Some(v))
}

/// The vertex binding's buffer over `v`.
pub(super) fn upload_vertices(ctx: &GpuContext, v: &[u8]) -> wgpu::Buffer {
    ctx.device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("raypack vertices"),
            // A zero-length storage binding is invalid.
            contents: if v.is_empty() { &[0u8; 16] } else { v },
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        })
}

pub(super) fn split_upload(
    ctx: &GpuContext,
    label: &'static str,
    bytes: &[u8],
    elem: usize,
    chunk_elems: usize,
) -> Vec<wgpu::Buffer> {
    let chunk_bytes = chunk_elems * elem;
    let chunks: Vec<&[u8]> = if bytes.is_empty() {
        vec![&[][..]]
    } else {
        bytes.chunks(chunk_bytes).collect()
    };
    chunks
        .into_iter()
        .map(|c| {
            if c.is_empty() {
                // Bindings cannot be empty: one zeroed element.
                ctx.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: elem as u64,
                    usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            } else {
                ctx.device
                    .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some(label),
                        contents: c,
                        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                    })
            }
        })
        .collect()
}

/// The binding numbers of group 1: `slots` node bindings from 0, `slots` triangle bindings
/// from `TRI_BINDING_BASE`, the shared vertices (indexed layout) at `VERTEX_BINDING`.
pub(super) fn binding_numbers(slots: u32, vertices: bool) -> Vec<u32> {
    (0..slots)
        .chain((0..slots).map(|i| TRI_BINDING_BASE + i))
        .chain(vertices.then_some(VERTEX_BINDING))
        .collect()
}

/// Buffer `k` of a chunk list, or its last one past the end (every list holds at least one).
pub(super) fn repeat_last(buffers: &[wgpu::Buffer], k: usize) -> &wgpu::Buffer {
    &buffers[k.min(buffers.len().saturating_sub(1))]
}

/// A read-only storage buffer binding of a compute shader.
pub(super) fn read_only_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// The bind group layout and bind group (group 1) over the node and triangle chunks: both
/// arrays get `max(node chunks, triangle chunks)` bindings (the kernel variant declares that
/// many), the array with fewer chunks repeating its last one in the extra bindings (its loader
/// never reads them: `NODE_CHUNKS` / `TRI_CHUNKS`).
pub(super) fn scene_bind_group(
    ctx: &GpuContext,
    node_buffers: &[wgpu::Buffer],
    tri_buffers: &[wgpu::Buffer],
    vertices: Option<&wgpu::Buffer>,
) -> Result<(wgpu::BindGroupLayout, wgpu::BindGroup)> {
    let slots = node_buffers.len().max(tri_buffers.len());
    let buffers = (0..slots)
        .map(|k| repeat_last(node_buffers, k))
        .chain((0..slots).map(|k| repeat_last(tri_buffers, k)))
        .chain(vertices);
    let numbers = binding_numbers(slots as u32, vertices.is_some());
    let bindings: Vec<(u32, &wgpu::Buffer)> = numbers.into_iter().zip(buffers).collect();
    ctx.scoped("scene bind group", || {
        let layout = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("raypack scene"),
                entries: &bindings
                    .iter()
                    .map(|(b, _)| read_only_entry(*b))
                    .collect::<Vec<_>>(),
            });
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("raypack scene"),
            layout: &layout,
            entries: &bindings
                .iter()
                .map(|(b, buf)| wgpu::BindGroupEntry {
                    binding: *b,
                    resource: buf.as_entire_binding(),
                })
                .collect::<Vec<_>>(),
        });
        (layout, bind_group)
    })
}

/// Elements per chunk for `count` elements of `elem` bytes under `chunk_limit` bytes a
/// binding; an error when they need more bindings than the kernels have.
pub(super) fn plan_chunks(
    ctx: &GpuContext,
    chunk_limit: u64,
    what: &'static str,
    elem: usize,
    count: usize,
) -> Result<usize> {
    let limits = ctx.device.limits();
    let free_bindings = limits
        .max_storage_buffers_per_shader_stage
        .saturating_sub(DISPATCH_STORAGE_BINDINGS);
    let max_bindings = MAX_CHUNKS.min(free_bindings / 2).max(1);
    // Elements per chunk: whole elements, a multiple of 4 bytes by construction.
    let per = (chunk_limit / elem as u64).max(1);
    let chunks = (count as u64).div_ceil(per).max(1);
    if chunks > u64::from(max_bindings) || per > u64::from(u32::MAX) {
        return Err(GpuError::SceneTooLarge {
            adapter: ctx.info.name.clone(),
            what,
            bytes: (count * elem) as u64,
            limit: limit_name(ctx, chunk_limit),
            limit_bytes: chunk_limit,
            max_bindings,
        });
    }
    Ok(per as usize)
}

/// Empty chunk buffers (`STORAGE | COPY_DST`) for `capacity` elements, `chunk_elems` a chunk
/// (the last one holds the rest; at least one element each, as bindings cannot be empty).
pub(super) fn alloc_chunks(
    ctx: &GpuContext,
    label: &'static str,
    elem: usize,
    chunk_elems: usize,
    capacity: usize,
) -> Vec<wgpu::Buffer> {
    let capacity = capacity.max(1);
    (0..capacity.div_ceil(chunk_elems))
        .map(|i| {
            let n = chunk_elems.min(capacity - i * chunk_elems);
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (n * elem) as u64,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })
        .collect()
}

/// Writes `bytes` into consecutive chunk buffers of `chunk_bytes` each (the caller checked
/// that they fit). Bytes past the data keep their old contents: traversal reaches only nodes
/// and triangles the new tree references. Large chunks are copied into wgpu's staging memory
/// by several threads ([`write_buffer_par`]).
pub(super) fn write_chunks(
    ctx: &GpuContext,
    buffers: &[wgpu::Buffer],
    bytes: &[u8],
    chunk_bytes: usize,
) {
    for (buf, data) in buffers.iter().zip(bytes.chunks(chunk_bytes)) {
        write_buffer_par(&ctx.queue, buf, data);
    }
}

/// Bytes below which [`write_buffer_par`] is a plain `queue.write_buffer`.
const PAR_WRITE_MIN: usize = 4 << 20;

/// Threads that copy into staging memory and compare topologies (at most 8: the copies are
/// bound by memory bandwidth, which a few cores saturate).
pub(super) fn copy_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(8))
}

/// `queue.write_buffer(buf, 0, bytes)` with the copy into the staging memory of
/// `queue.write_buffer_with` split over scoped threads: at 1M animated triangles a frame
/// stages ~100 MB, which one thread copies in ~10 ms.
pub fn write_buffer_par(queue: &wgpu::Queue, buf: &wgpu::Buffer, bytes: &[u8]) {
    let threads = copy_threads();
    let size = match wgpu::BufferSize::new(bytes.len() as u64) {
        Some(s) if bytes.len() >= PAR_WRITE_MIN && threads > 1 => s,
        _ => {
            if !bytes.is_empty() {
                queue.write_buffer(buf, 0, bytes);
            }
            return;
        }
    };
    // `None`: wgpu has reported the validation error (as `write_buffer` would).
    let Some(mut view) = queue.write_buffer_with(buf, 0, size) else {
        return;
    };
    // Fixed-size blocks: `WriteOnly<[u8; N]>` is `Send` (a `WriteOnly<[u8]>` is not).
    const BLOCK: usize = 1 << 16;
    let (blocks, tail) = view.slice(..).into_chunks::<BLOCK>();
    let mut blocks: Vec<_> = blocks.into_iter().zip(bytes.chunks_exact(BLOCK)).collect();
    let per = blocks.len().div_ceil(threads).max(1);
    std::thread::scope(|s| {
        while !blocks.is_empty() {
            let mine = blocks.split_off(blocks.len().saturating_sub(per));
            s.spawn(move || {
                for (dst, src) in mine {
                    let mut dst: wgpu::WriteOnly<'_, [u8]> = dst.into();
                    dst.copy_from_slice(src);
                }
            });
        }
    });
    let mut tail = tail;
    tail.copy_from_slice(bytes.chunks_exact(BLOCK).remainder());
}

/// Bytes one block of [`write_triangles_filled`] computes and copies: 1024 triangles.
const FILL_BLOCK: usize = 1024 * size_of::<GpuTriangle>();

/// Writes triangles `first..first + count` (as `fill(start, out)` produces them: `out[k]` is
/// triangle `start + k`) into `buf` from offset 0, computed block by block straight into the
/// staging memory of `queue.write_buffer_with` on several threads (a 48 KiB scratch block each,
/// which stays in cache), so no frame-sized triangle array is written and read again.
pub(super) fn write_triangles_filled(
    queue: &wgpu::Queue,
    buf: &wgpu::Buffer,
    first: usize,
    count: usize,
    fill: &(dyn Fn(usize, &mut [GpuTriangle]) + Sync),
) {
    let Some(size) = wgpu::BufferSize::new((count * size_of::<GpuTriangle>()) as u64) else {
        return;
    };
    // `None`: wgpu has reported the validation error (as `write_buffer` would).
    let Some(mut view) = queue.write_buffer_with(buf, 0, size) else {
        return;
    };
    const PER: usize = FILL_BLOCK / size_of::<GpuTriangle>();
    let (blocks, mut tail) = view.slice(..).into_chunks::<FILL_BLOCK>();
    let mut blocks: Vec<_> = blocks.into_iter().enumerate().collect();
    let threads = copy_threads();
    let per = blocks.len().div_ceil(threads).max(1);
    std::thread::scope(|s| {
        while !blocks.is_empty() {
            let mine = blocks.split_off(blocks.len().saturating_sub(per));
            s.spawn(move || {
                let mut scratch = vec![GpuTriangle::zeroed(); PER];
                for (b, dst) in mine {
                    fill(first + b * PER, &mut scratch);
                    let mut dst: wgpu::WriteOnly<'_, [u8]> = dst.into();
                    dst.copy_from_slice(bytemuck::cast_slice(&scratch));
                }
            });
        }
    });
    let done = count / PER * PER;
    let mut rest = vec![GpuTriangle::zeroed(); count - done];
    fill(first + done, &mut rest);
    tail.copy_from_slice(bytemuck::cast_slice(&rest));
}

/// `(left_or_first, count)` of every node, compared with `old` on several threads.
pub(super) fn same_topology(nodes: &[BvhNode], old: &[[u32; 2]]) -> bool {
    if nodes.len() != old.len() {
        return false;
    }
    let part = nodes.len().div_ceil(copy_threads()).max(1);
    std::thread::scope(|s| {
        let jobs: Vec<_> = nodes
            .chunks(part)
            .zip(old.chunks(part))
            .map(|(n, o)| {
                s.spawn(move || {
                    n.iter()
                        .zip(o)
                        .all(|(n, o)| [n.left_or_first, n.count] == *o)
                })
            })
            .collect();
        jobs.into_iter().all(|j| j.join().unwrap_or(false))
    })
}
