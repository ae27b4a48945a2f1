//! A BVH and its leaf-ordered triangles uploaded to the GPU.

use raypack_bvh::{Bvh, BvhNode, GpuTriangle};
use wgpu::util::DeviceExt as _;

use crate::compose::{MAX_CHUNKS, STACK_SIZES, TRI_BINDING_BASE};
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
}

/// Levels of the deepest leaf (a lone root leaf is 1), checking every index on the way; an
/// error for out-of-range children or leaf ranges and for cycles or shared nodes.
fn checked_depth(bvh: &Bvh, tri_count: usize) -> Result<u32> {
    let nodes = &bvh.nodes;
    if nodes.is_empty() {
        return Ok(0);
    }
    let mut visited = vec![false; nodes.len()];
    let mut stack = vec![(0usize, 1u32)];
    let mut depth = 0;
    while let Some((i, d)) = stack.pop() {
        if std::mem::replace(&mut visited[i], true) {
            return Err(GpuError::CorruptBvh {
                reason: format!("node {i} is reached twice"),
            });
        }
        depth = depth.max(d);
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
        } else {
            if first == 0 || first + 1 >= nodes.len() {
                return Err(GpuError::CorruptBvh {
                    reason: format!("node {i}: children {first}, {} out of range", first + 1),
                });
            }
            stack.push((first + 1, d + 1));
            stack.push((first, d + 1));
        }
    }
    Ok(depth)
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
                    usage: wgpu::BufferUsages::STORAGE,
                    mapped_at_creation: false,
                })
            } else {
                ctx.device
                    .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some(label),
                        contents: c,
                        usage: wgpu::BufferUsages::STORAGE,
                    })
            }
        })
        .collect()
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
        let limits = ctx.device.limits();
        let depth = if opts.skip_structure_check {
            *STACK_SIZES.last().unwrap_or(&0)
        } else {
            checked_depth(bvh, tris.len())?
        };
        let capacity = *STACK_SIZES.last().unwrap_or(&0);
        // Ordered traversal pushes at most one node per level below the root.
        let Some(&stack_size) = STACK_SIZES.iter().find(|&&s| s >= depth) else {
            return Err(GpuError::BvhTooDeep { depth, capacity });
        };
        let node_count = u32::try_from(bvh.nodes.len()).map_err(|_| GpuError::InvalidConfig {
            reason: "more than 2^32 nodes".into(),
        })?;
        let tri_count = u32::try_from(tris.len()).map_err(|_| GpuError::InvalidConfig {
            reason: "more than 2^32 triangles".into(),
        })?;

        // One binding holds at most min(binding limit, buffer limit) bytes.
        let adapter_chunk = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        let chunk_limit = opts
            .max_chunk_bytes
            .map_or(adapter_chunk, |b| b.min(adapter_chunk));
        let free_bindings = limits
            .max_storage_buffers_per_shader_stage
            .saturating_sub(DISPATCH_STORAGE_BINDINGS);
        let max_bindings = MAX_CHUNKS.min(free_bindings / 2).max(1);
        let plan = |what: &'static str, elem: usize, count: usize| -> Result<usize> {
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
        };
        let node_chunk_len = plan("BVH nodes", size_of::<BvhNode>(), bvh.nodes.len())?;
        let tri_chunk_len = plan("triangles", size_of::<GpuTriangle>(), tris.len())?;

        let (node_buffers, tri_buffers) = ctx.scoped("scene upload", || {
            let n = split_upload(
                ctx,
                "raypack nodes",
                bytemuck::cast_slice(&bvh.nodes),
                size_of::<BvhNode>(),
                node_chunk_len,
            );
            let t = split_upload(
                ctx,
                "raypack triangles",
                bytemuck::cast_slice(tris),
                size_of::<GpuTriangle>(),
                tri_chunk_len,
            );
            (n, t)
        })?;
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
        let bindings: Vec<(u32, &wgpu::Buffer)> = node_buffers
            .iter()
            .enumerate()
            .map(|(i, b)| (i as u32, b))
            .chain(
                tri_buffers
                    .iter()
                    .enumerate()
                    .map(|(i, b)| (TRI_BINDING_BASE + i as u32, b)),
            )
            .collect();
        let (layout, bind_group) = ctx.scoped("scene bind group", || {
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
        })?;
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
        })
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
        u64::from(self.node_count) * size_of::<BvhNode>() as u64
            + u64::from(self.tri_count) * size_of::<GpuTriangle>() as u64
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
