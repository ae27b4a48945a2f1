//! A BVH and its leaf-ordered triangles uploaded to the GPU.

use bytemuck::Zeroable as _;
use raypack_bvh::wide::{WIDTH, is_empty_slot};
use raypack_bvh::{Bvh, BvhNode, GpuTriangle, WideBvh};
use wgpu::util::DeviceExt as _;

use crate::compose::{MAX_CHUNKS, STACK_SIZES, TRI_BINDING_BASE, VERTEX_BINDING};
use crate::{GpuContext, GpuError, Result};

/// Upload options.
#[derive(Clone, Copy, Debug, Default)]
pub struct SceneOptions {
    /// Split the node and triangle arrays into chunks of at most this many bytes (rounded down
    /// to whole elements) even where the adapter allows larger bindings. `None`: the adapter's
    /// `min(max_storage_buffer_binding_size, max_buffer_size)`. Used to test the split path.
    pub max_chunk_bytes: Option<u64>,
    /// Upload without checking the tree's structure (indices, cycles, depth) and use the
    /// largest stack. Only for testing the kernels' own bounds: a corrupt tree then ends in
    /// [`GpuError::IterationCap`] or [`GpuError::StackOverflow`] instead of hanging the GPU.
    pub skip_structure_check: bool,
}

/// Storage bindings group 0 of the traversal kernels uses (rays, hits, bits, status).
pub(crate) const DISPATCH_STORAGE_BINDINGS: u32 = 4;

/// A scene on the GPU: node chunks, triangle chunks and their bind group (group 1).
#[derive(Debug)]
pub struct GpuScene {
    pub(crate) node_buffers: Vec<wgpu::Buffer>,
    pub(crate) tri_buffers: Vec<wgpu::Buffer>,
    pub(crate) layout: wgpu::BindGroupLayout,
    pub(crate) bind_group: wgpu::BindGroup,
    pub(crate) node_count: u32,
    pub(crate) tri_count: u32,
    pub(crate) node_chunk_len: u32,
    pub(crate) tri_chunk_len: u32,
    pub(crate) depth: u32,
    pub(crate) stack_size: u32,
    /// Entries the kernels on `shaders/traverse.wgsl` get: the most the deepest tree seen so
    /// far can push (depth − 1), rounded up to a multiple of 4. Never shrinks, so a rebuilt
    /// tree one level shallower does not recompile the kernels.
    pub(crate) stack_need: u32,
    /// Bytes one binding may hold (the adapter's limit or [`SceneOptions::max_chunk_bytes`]).
    pub(crate) chunk_limit: u64,
    /// Nodes and triangles the current buffers can hold without being recreated.
    pub(crate) node_capacity: usize,
    pub(crate) tri_capacity: usize,
    /// `(left_or_first, count)` of every node and the triangle count of the tree the last
    /// [`GpuScene::update`] checked: an update with the same topology (a refit) skips the
    /// structure walk. Empty until the first update.
    pub(crate) checked_topology: (Vec<[u32; 2]>, usize),
    /// The compact layout ([`GpuScene::new_indexed`]): shared vertex positions (3 × f32 each);
    /// the triangle chunks then hold `(i0, i1, i2, prim)` per triangle instead of 48-byte
    /// vertex triples.
    pub(crate) vertices: Option<wgpu::Buffer>,
    /// The node array is a [`WideBvh`] (4 slots per inner node, `trace_wide`) instead of a
    /// binary tree. Static only, like the indexed layout.
    pub(crate) wide: bool,
}

/// The triangles an upload takes: 48-byte vertex triples, or leaf-ordered index quads over
/// shared positions.
#[derive(Clone, Copy)]
enum TriangleData<'a> {
    Soup(&'a [GpuTriangle]),
    Indexed(&'a [[u32; 4]], &'a [[f32; 3]]),
}

/// What [`GpuScene::update`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SceneUpdate {
    /// The new nodes and triangles were written into the existing buffers
    /// (`queue.write_buffer`); bind group and pipelines kept.
    InPlace,
    /// An array outgrew its buffers (or its chunk plan changed): buffers, bind group layout and
    /// bind group were recreated, with 1/8 headroom so that a rebuilt tree whose node count
    /// wobbles from frame to frame does not recreate them again.
    Recreated,
}

/// The stack the traverse.wgsl kernels need for a tree of `depth` levels: ordered traversal
/// pushes at most one entry per level below the root; rounded up to a multiple of 4.
pub(crate) fn exact_stack(depth: u32) -> u32 {
    depth.saturating_sub(1).max(1).next_multiple_of(4)
}

/// Levels of the deepest leaf (a lone root leaf is 1) and the most stack entries an ordered
/// traversal can push on the way down (an inner node pushes all of its children but the
/// nearest), checking every index on the way: an error for out-of-range children or leaf
/// ranges, for cycles or shared nodes, and for a referenced empty slot. `width` is 2 for a
/// binary [`Bvh`] (children at `left_or_first` and `+ 1`), [`WIDTH`] for a [`WideBvh`]'s node
/// array (four slots, unused ones marked by `EMPTY_SLOT`).
fn checked_tree(nodes: &[BvhNode], width: usize, tri_count: usize) -> Result<(u32, u32)> {
    if nodes.is_empty() {
        return Ok((0, 0));
    }
    let mut visited = vec![false; nodes.len()];
    let mut stack = vec![(0usize, 1u32, 0u32)];
    let (mut depth, mut need) = (0, 0);
    while let Some((i, d, pushed)) = stack.pop() {
        if std::mem::replace(&mut visited[i], true) {
            return Err(GpuError::CorruptBvh {
                reason: format!("node {i} is reached twice"),
            });
        }
        depth = depth.max(d);
        need = need.max(pushed);
        let n = &nodes[i];
        let first = n.left_or_first as usize;
        if n.is_leaf() {
            if first + n.count as usize > tri_count {
                return Err(GpuError::CorruptBvh {
                    reason: format!(
                        "leaf {i}: triangles {first}..{} out of range ({tri_count})",
                        first + n.count as usize
                    ),
                });
            }
            continue;
        }
        if width > 2 && is_empty_slot(n) {
            return Err(GpuError::CorruptBvh {
                reason: format!("node {i}: an empty slot is referenced"),
            });
        }
        if first == 0 || first + width > nodes.len() {
            return Err(GpuError::CorruptBvh {
                reason: format!("node {i}: children {first}..{} out of range", first + width),
            });
        }
        // No allocation per node: this walk runs over every node of every upload.
        let used = |k: &usize| width == 2 || !is_empty_slot(&nodes[*k]);
        let children = (first..first + width).filter(used).count() as u32;
        if children == 0 {
            return Err(GpuError::CorruptBvh {
                reason: format!("node {i}: an inner node without children"),
            });
        }
        let below = pushed + children - 1;
        // Reversed, so the first child is walked first (the order only affects messages).
        for k in (first..first + width).rev().filter(used) {
            stack.push((k, d + 1, below));
        }
    }
    Ok((depth, need))
}

/// Levels of the deepest leaf of a binary tree, checked as [`checked_tree`] does.
fn checked_depth(bvh: &Bvh, tri_count: usize) -> Result<u32> {
    checked_tree(&bvh.nodes, 2, tri_count).map(|(depth, _)| depth)
}

fn split_upload(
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

/// The binding numbers of group 1: node chunks from 0, triangle chunks from
/// `TRI_BINDING_BASE`, the shared vertices (indexed layout) at `VERTEX_BINDING`.
fn binding_numbers(node_chunks: usize, tri_chunks: usize, vertices: bool) -> Vec<u32> {
    (0..node_chunks as u32)
        .chain((0..tri_chunks as u32).map(|i| TRI_BINDING_BASE + i))
        .chain(vertices.then_some(VERTEX_BINDING))
        .collect()
}

/// The bind group layout and bind group (group 1) over the node and triangle chunks.
fn scene_bind_group(
    ctx: &GpuContext,
    node_buffers: &[wgpu::Buffer],
    tri_buffers: &[wgpu::Buffer],
    vertices: Option<&wgpu::Buffer>,
) -> Result<(wgpu::BindGroupLayout, wgpu::BindGroup)> {
    let entry = |binding: u32| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let buffers = node_buffers.iter().chain(tri_buffers).chain(vertices);
    let numbers = binding_numbers(node_buffers.len(), tri_buffers.len(), vertices.is_some());
    let bindings: Vec<(u32, &wgpu::Buffer)> = numbers.into_iter().zip(buffers).collect();
    ctx.scoped("scene bind group", || {
        let layout = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("raypack scene"),
                entries: &bindings.iter().map(|(b, _)| entry(*b)).collect::<Vec<_>>(),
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
fn plan_chunks(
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
            limit: "max_storage_buffer_binding_size",
            limit_bytes: chunk_limit,
            max_bindings,
        });
    }
    Ok(per as usize)
}

/// Empty chunk buffers (`STORAGE | COPY_DST`) for `capacity` elements, `chunk_elems` a chunk
/// (the last one holds the rest; at least one element each, as bindings cannot be empty).
fn alloc_chunks(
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
fn write_chunks(ctx: &GpuContext, buffers: &[wgpu::Buffer], bytes: &[u8], chunk_bytes: usize) {
    for (buf, data) in buffers.iter().zip(bytes.chunks(chunk_bytes)) {
        write_buffer_par(&ctx.queue, buf, data);
    }
}

/// Bytes below which [`write_buffer_par`] is a plain `queue.write_buffer`.
const PAR_WRITE_MIN: usize = 4 << 20;

/// Threads that copy into staging memory and compare topologies (at most 8: the copies are
/// bound by memory bandwidth, which a few cores saturate).
fn copy_threads() -> usize {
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
fn write_triangles_filled(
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
fn same_topology(nodes: &[BvhNode], old: &[[u32; 2]]) -> bool {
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

impl GpuScene {
    /// Uploads `bvh` and its leaf-ordered triangles ([`Bvh::gpu_triangles`]).
    pub fn new(ctx: &GpuContext, bvh: &Bvh, tris: &[GpuTriangle]) -> Result<Self> {
        Self::with_options(ctx, bvh, tris, &SceneOptions::default())
    }

    /// [`GpuScene::new`] with explicit [`SceneOptions`].
    pub fn with_options(
        ctx: &GpuContext,
        bvh: &Bvh,
        tris: &[GpuTriangle],
        opts: &SceneOptions,
    ) -> Result<Self> {
        Self::upload(ctx, bvh, TriangleData::Soup(tris), opts)
    }

    /// The compact layout: `positions` once each (12 bytes a vertex) and, in `bvh`'s leaf
    /// order, `(i0, i1, i2, prim)` per triangle (16 bytes) instead of 48-byte vertex triples —
    /// about 50–60 GPU bytes per triangle with the BVH instead of ~82 (`raypack info` prints
    /// both). The kernels gather a triangle's vertices through its indices (a dependent load;
    /// the speed cost is measured in benches/NOTES.md). Hits are bit-identical to the 48-byte
    /// layout's (the same f32 positions reach the same tests). Static scenes only:
    /// [`GpuScene::update`] refuses an indexed scene.
    pub fn new_indexed(
        ctx: &GpuContext,
        bvh: &Bvh,
        positions: &[[f32; 3]],
        indices: &[[u32; 3]],
        opts: &SceneOptions,
    ) -> Result<Self> {
        let nv = positions.len();
        let mut leaf = Vec::with_capacity(bvh.prim_indices.len());
        for &p in &bvh.prim_indices {
            let t = indices
                .get(p as usize)
                .ok_or_else(|| GpuError::InvalidConfig {
                    reason: format!(
                        "BVH primitive {p} has no triangle ({} given)",
                        indices.len()
                    ),
                })?;
            if t.iter().any(|&i| i as usize >= nv) {
                return Err(GpuError::InvalidConfig {
                    reason: format!("triangle {p} indexes a vertex beyond the {nv} given"),
                });
            }
            leaf.push([t[0], t[1], t[2], p]);
        }
        Self::upload(ctx, bvh, TriangleData::Indexed(&leaf, positions), opts)
    }

    /// A [`WideBvh`] and its leaf-ordered triangles (the binary tree's [`Bvh::gpu_triangles`]:
    /// the collapse keeps the leaves) for [`Kernel::Wide`](crate::Kernel::Wide). Static only.
    pub fn new_wide(
        ctx: &GpuContext,
        wide: &WideBvh,
        tris: &[GpuTriangle],
        opts: &SceneOptions,
    ) -> Result<Self> {
        let tree = Bvh {
            nodes: wide.nodes.clone(),
            prim_indices: Vec::new(),
        };
        Self::upload_tree(ctx, &tree, true, TriangleData::Soup(tris), opts)
    }

    fn upload(
        ctx: &GpuContext,
        bvh: &Bvh,
        data: TriangleData<'_>,
        opts: &SceneOptions,
    ) -> Result<Self> {
        Self::upload_tree(ctx, bvh, false, data, opts)
    }

    /// `bvh.nodes` is a binary tree, or a [`WideBvh`]'s node array when `wide`.
    fn upload_tree(
        ctx: &GpuContext,
        bvh: &Bvh,
        wide: bool,
        data: TriangleData<'_>,
        opts: &SceneOptions,
    ) -> Result<Self> {
        let (tri_bytes, tri_elem, tri_len): (&[u8], usize, usize) = match data {
            TriangleData::Soup(t) => (bytemuck::cast_slice(t), size_of::<GpuTriangle>(), t.len()),
            TriangleData::Indexed(t, _) => (bytemuck::cast_slice(t), 16, t.len()),
        };
        let limits = ctx.device.limits();
        let capacity = *STACK_SIZES.last().unwrap_or(&0);
        let (depth, pushes) = if opts.skip_structure_check {
            (capacity, capacity)
        } else if wide {
            checked_tree(&bvh.nodes, WIDTH, tri_len)?
        } else {
            let d = checked_depth(bvh, tri_len)?;
            (d, d.saturating_sub(1))
        };
        // Ordered binary traversal pushes at most one node per level below the root.
        let Some(&stack_size) = STACK_SIZES.iter().find(|&&s| s >= pushes.max(depth)) else {
            return Err(GpuError::BvhTooDeep {
                depth: pushes.max(depth),
                capacity,
            });
        };
        let node_count = u32::try_from(bvh.nodes.len()).map_err(|_| GpuError::InvalidConfig {
            reason: "more than 2^32 nodes".into(),
        })?;
        let tri_count = u32::try_from(tri_len).map_err(|_| GpuError::InvalidConfig {
            reason: "more than 2^32 triangles".into(),
        })?;

        // One binding holds at most min(binding limit, buffer limit) bytes.
        let adapter_chunk = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        let chunk_limit = opts
            .max_chunk_bytes
            .map_or(adapter_chunk, |b| b.min(adapter_chunk));
        let plan = |what, elem, count| plan_chunks(ctx, chunk_limit, what, elem, count);
        let node_chunk_len = plan("BVH nodes", size_of::<BvhNode>(), bvh.nodes.len())?;
        let tri_chunk_len = plan("triangles", tri_elem, tri_len)?;
        let vertex_bytes: Option<&[u8]> = match data {
            TriangleData::Soup(_) => None,
            TriangleData::Indexed(_, v) => Some(bytemuck::cast_slice(v)),
        };
        if let Some(v) = vertex_bytes
            && v.len() as u64 > chunk_limit
        {
            return Err(GpuError::SceneTooLarge {
                adapter: ctx.info.name.clone(),
                what: "vertex positions (one binding in the indexed layout)",
                bytes: v.len() as u64,
                limit: "max_storage_buffer_binding_size",
                limit_bytes: chunk_limit,
                max_bindings: 1,
            });
        }

        let (node_buffers, tri_buffers, vertices) = ctx.scoped("scene upload", || {
            let n = split_upload(
                ctx,
                "raypack nodes",
                bytemuck::cast_slice(&bvh.nodes),
                size_of::<BvhNode>(),
                node_chunk_len,
            );
            let t = split_upload(ctx, "raypack triangles", tri_bytes, tri_elem, tri_chunk_len);
            let v = vertex_bytes.map(|v| {
                ctx.device
                    .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("raypack vertices"),
                        // A zero-length storage binding is invalid.
                        contents: if v.is_empty() { &[0u8; 16] } else { v },
                        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                    })
            });
            (n, t, v)
        })?;
        let (layout, bind_group) =
            scene_bind_group(ctx, &node_buffers, &tri_buffers, vertices.as_ref())?;
        log::debug!(
            "GPU scene: {node_count} nodes in {} chunk(s), {tri_count} triangles in {} chunk(s), \
             depth {depth}, stack {stack_size}",
            node_buffers.len(),
            tri_buffers.len()
        );
        Ok(Self {
            node_buffers,
            tri_buffers,
            layout,
            bind_group,
            node_count,
            tri_count,
            node_chunk_len: node_chunk_len as u32,
            tri_chunk_len: tri_chunk_len as u32,
            depth,
            stack_size,
            stack_need: if wide {
                pushes.max(1).next_multiple_of(4)
            } else {
                exact_stack(depth)
            },
            chunk_limit,
            node_capacity: bvh.nodes.len().max(1),
            tri_capacity: tri_len.max(1),
            checked_topology: (Vec::new(), 0),
            vertices,
            wide,
        })
    }

    /// Brings the scene up to date with a refitted or rebuilt tree over the same scene:
    /// `tris` are `bvh`'s leaf-ordered triangles ([`Bvh::gpu_triangles`]).
    ///
    /// - Both arrays fit the current buffers (always after a refit — same topology, same
    ///   counts — and after a rebuild whose node count stays within the capacity): they are
    ///   written whole with `queue.write_buffer` into the existing buffers; bind group and
    ///   pipelines are kept. Returns [`SceneUpdate::InPlace`].
    /// - An array outgrew its buffers: they are recreated with 1/8 headroom, together with the
    ///   bind group layout and bind group. The traversal pipelines are cached by variant
    ///   (stack size, chunk counts) in the [`Tracer`](crate::Tracer) and need no rebuild
    ///   unless the chunk count changed, in which case the tracer compiles that variant once.
    ///   Returns [`SceneUpdate::Recreated`].
    ///
    /// Stack size: the kernels' traversal stack is chosen from the tree depth. A rebuild that
    /// makes the tree deeper than the current stack switches to the next larger stack size
    /// (the tracer compiles and caches that variant on first use); a shallower tree keeps the
    /// larger stack, so a depth that wobbles between frames never recompiles anything. A tree
    /// deeper than every stack size is [`GpuError::BvhTooDeep`] and leaves the scene as it was.
    ///
    /// The structure is checked (as in [`GpuScene::new`]) unless it equals, node for node,
    /// the one the previous update checked (a refit: only boxes changed); a corrupt tree is
    /// [`GpuError::CorruptBvh`] and leaves the scene as it was. Large arrays are copied into
    /// wgpu's staging memory by several threads.
    pub fn update(
        &mut self,
        ctx: &GpuContext,
        bvh: &Bvh,
        tris: &[GpuTriangle],
    ) -> Result<SceneUpdate> {
        let tri_bytes: &[u8] = bytemuck::cast_slice(tris);
        self.update_impl(ctx, bvh, tris.len(), &|ctx, buffers, per| {
            write_chunks(ctx, buffers, tri_bytes, per * size_of::<GpuTriangle>());
        })
    }

    /// [`update`](Self::update) without a leaf-ordered triangle array: triangle `k` of the
    /// `tri_count` is what `fill(start, out)` writes at `out[k - start]` (called on several
    /// threads for disjoint blocks of about 1024 triangles, in no particular order). The
    /// triangles are computed straight into wgpu's staging memory — at 1M animated triangles
    /// this saves writing a 48 MB array and reading it back every frame. Same checks and
    /// results as `update` with the array `fill` describes.
    pub fn update_filled(
        &mut self,
        ctx: &GpuContext,
        bvh: &Bvh,
        tri_count: usize,
        fill: &(dyn Fn(usize, &mut [GpuTriangle]) + Sync),
    ) -> Result<SceneUpdate> {
        self.update_impl(ctx, bvh, tri_count, &|ctx, buffers, per| {
            for (k, buf) in buffers.iter().enumerate() {
                let first = k * per;
                if first >= tri_count {
                    break;
                }
                write_triangles_filled(&ctx.queue, buf, first, per.min(tri_count - first), fill);
            }
        })
    }

    /// The body of [`update`](Self::update): `write_tris(ctx, buffers, chunk_elems)` writes
    /// the `n_tris` leaf-ordered triangles into `buffers` (chunks of `chunk_elems` each).
    fn update_impl(
        &mut self,
        ctx: &GpuContext,
        bvh: &Bvh,
        n_tris: usize,
        write_tris: &(dyn Fn(&GpuContext, &[wgpu::Buffer], usize) + Sync),
    ) -> Result<SceneUpdate> {
        if self.wide {
            return Err(GpuError::InvalidConfig {
                reason: "a wide (4-ary) GPU scene is static; upload animated scenes with \
                         GpuScene::new"
                    .into(),
            });
        }
        if self.vertices.is_some() {
            return Err(GpuError::InvalidConfig {
                reason: "an indexed (compact) GPU scene is static; upload animated scenes \
                         with GpuScene::new (48-byte triangles)"
                    .into(),
            });
        }
        // A refit keeps the topology the last update checked: skip the structure walk then.
        // The new topology is recorded only once the update succeeded.
        let unchanged = self.checked_topology.1 == n_tris
            && same_topology(&bvh.nodes, &self.checked_topology.0);
        let depth = if unchanged {
            self.depth
        } else {
            checked_depth(bvh, n_tris)?
        };
        let capacity = *STACK_SIZES.last().unwrap_or(&0);
        let Some(&needed) = STACK_SIZES.iter().find(|&&s| s >= depth) else {
            return Err(GpuError::BvhTooDeep { depth, capacity });
        };
        let node_count = u32::try_from(bvh.nodes.len()).map_err(|_| GpuError::InvalidConfig {
            reason: "more than 2^32 nodes".into(),
        })?;
        let tri_count = u32::try_from(n_tris).map_err(|_| GpuError::InvalidConfig {
            reason: "more than 2^32 triangles".into(),
        })?;
        let node_bytes: &[u8] = bytemuck::cast_slice(&bvh.nodes);
        let fits = bvh.nodes.len() <= self.node_capacity && n_tris <= self.tri_capacity;
        let kind = if fits {
            ctx.scoped("scene update", || {
                write_chunks(
                    ctx,
                    &self.node_buffers,
                    node_bytes,
                    self.node_chunk_len as usize * size_of::<BvhNode>(),
                );
                write_tris(ctx, &self.tri_buffers, self.tri_chunk_len as usize);
            })?;
            SceneUpdate::InPlace
        } else {
            // Grow: capacity with headroom, falling back to the exact size at the limit.
            let grow = |n: usize| n + n / 8;
            let node_cap = grow(bvh.nodes.len()).max(self.node_capacity);
            let tri_cap = grow(n_tris).max(self.tri_capacity);
            let node_el = size_of::<BvhNode>();
            let tri_el = size_of::<GpuTriangle>();
            let (node_cap, node_chunk_len) =
                match plan_chunks(ctx, self.chunk_limit, "BVH nodes", node_el, node_cap) {
                    Ok(per) => (node_cap, per),
                    Err(_) => (
                        bvh.nodes.len(),
                        plan_chunks(ctx, self.chunk_limit, "BVH nodes", node_el, bvh.nodes.len())?,
                    ),
                };
            let (tri_cap, tri_chunk_len) =
                match plan_chunks(ctx, self.chunk_limit, "triangles", tri_el, tri_cap) {
                    Ok(per) => (tri_cap, per),
                    Err(_) => (
                        n_tris,
                        plan_chunks(ctx, self.chunk_limit, "triangles", tri_el, n_tris)?,
                    ),
                };
            let (node_buffers, tri_buffers) = ctx.scoped("scene reallocation", || {
                let n = alloc_chunks(ctx, "raypack nodes", node_el, node_chunk_len, node_cap);
                let t = alloc_chunks(ctx, "raypack triangles", tri_el, tri_chunk_len, tri_cap);
                write_chunks(ctx, &n, node_bytes, node_chunk_len * node_el);
                write_tris(ctx, &t, tri_chunk_len);
                (n, t)
            })?;
            let (layout, bind_group) =
                scene_bind_group(ctx, &node_buffers, &tri_buffers, self.vertices.as_ref())?;
            log::info!(
                "GPU scene outgrew its buffers ({} -> {} nodes, {} -> {} triangles): \
                 recreated buffers and bind group",
                self.node_capacity,
                node_cap.max(1),
                self.tri_capacity,
                tri_cap.max(1)
            );
            self.node_buffers = node_buffers;
            self.tri_buffers = tri_buffers;
            self.layout = layout;
            self.bind_group = bind_group;
            self.node_chunk_len = node_chunk_len as u32;
            self.tri_chunk_len = tri_chunk_len as u32;
            self.node_capacity = node_cap.max(1);
            self.tri_capacity = tri_cap.max(1);
            SceneUpdate::Recreated
        };
        self.stack_need = self.stack_need.max(exact_stack(depth));
        if needed > self.stack_size {
            log::info!(
                "GPU scene: tree depth {depth} needs a {needed}-entry stack (was {})",
                self.stack_size
            );
            self.stack_size = needed;
        }
        self.depth = depth;
        self.node_count = node_count;
        self.tri_count = tri_count;
        if !unchanged {
            let topo = &mut self.checked_topology;
            topo.0.clear();
            topo.0
                .extend(bvh.nodes.iter().map(|n| [n.left_or_first, n.count]));
            topo.1 = n_tris;
        }
        Ok(kind)
    }

    /// Nodes and triangles the current buffers hold without being recreated by
    /// [`GpuScene::update`].
    pub fn capacity(&self) -> (usize, usize) {
        (self.node_capacity, self.tri_capacity)
    }

    pub fn node_count(&self) -> u32 {
        self.node_count
    }

    pub fn triangle_count(&self) -> u32 {
        self.tri_count
    }

    /// Levels of the deepest leaf (a lone root leaf is 1).
    pub fn depth(&self) -> u32 {
        self.depth
    }

    /// Traversal stack entries of the kernels used for this scene.
    pub fn stack_size(&self) -> u32 {
        self.stack_size
    }

    /// How many bindings the node and triangle arrays are split across.
    pub fn chunks(&self) -> (u32, u32) {
        (
            self.node_buffers.len() as u32,
            self.tri_buffers.len() as u32,
        )
    }

    /// GPU bytes of the scene (nodes + triangles).
    pub fn bytes(&self) -> u64 {
        let tri = match &self.vertices {
            None => u64::from(self.tri_count) * size_of::<GpuTriangle>() as u64,
            Some(v) => u64::from(self.tri_count) * 16 + v.size(),
        };
        u64::from(self.node_count) * size_of::<BvhNode>() as u64 + tri
    }

    /// The binding numbers of the scene's bind group layout (group 1).
    pub(crate) fn binding_numbers(&self) -> Vec<u32> {
        binding_numbers(
            self.node_buffers.len(),
            self.tri_buffers.len(),
            self.vertices.is_some(),
        )
    }

    /// True for the 4-wide tree of [`GpuScene::new_wide`].
    pub fn is_wide(&self) -> bool {
        self.wide
    }

    /// True for the compact layout of [`GpuScene::new_indexed`].
    pub fn is_indexed(&self) -> bool {
        self.vertices.is_some()
    }

    /// GPU bytes per triangle (nodes and triangles together); 0 for an empty scene.
    pub fn bytes_per_triangle(&self) -> f64 {
        if self.tri_count == 0 {
            0.0
        } else {
            self.bytes() as f64 / f64::from(self.tri_count)
        }
    }

    /// The loop bound every kernel enforces: each node is visited at most once per ray or
    /// packet, plus one iteration per WG_SIZE triangles of a leaf for the packet kernel.
    pub(crate) fn iteration_cap(&self) -> u32 {
        self.node_count
            .saturating_mul(2)
            .saturating_add(self.tri_count)
            .saturating_add(16)
    }
}
