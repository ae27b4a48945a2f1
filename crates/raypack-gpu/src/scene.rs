//! A BVH and its leaf-ordered triangles uploaded to the GPU: the layouts (48-byte triangles,
//! indexed, 4-wide, compressed 8-wide), the scene's shape that picks the kernels' variant, and its
//! sizes. Buffers: `buffers.rs`; the structure check: `check.rs`; updates: `update.rs`.

mod buffers;
mod check;
mod cwbvh;
mod update;

use raypack_bvh::wide::WIDTH;
use raypack_bvh::{Bvh, BvhNode, CwBvh, GpuTriangle, WideBvh};
use wgpu::util::DeviceExt as _;

pub use buffers::write_buffer_par;

use crate::compose::{STACK_SIZES, SceneShape, traverse_stack};
use crate::{GpuContext, GpuError, Layout, Result};
use buffers::{
    binding_numbers, chunk_limit, plan_chunks, read_only_entry, scene_bind_group, split_upload,
    upload_vertices, vertex_bytes,
};
use check::{checked_depth, checked_tree};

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
    /// Entries the kernels on `shaders/traverse.wgsl` get ([`traverse_stack`] of the most the
    /// deepest tree seen so far can push). Never shrinks, so a rebuilt tree one level
    /// shallower does not recompile the kernels.
    pub(crate) stack_need: u32,
    /// Bytes one binding may hold (the adapter's limit or [`SceneOptions::max_chunk_bytes`]).
    pub(crate) chunk_limit: u64,
    /// Nodes and triangles the current buffers can hold without being recreated.
    pub(crate) node_capacity: usize,
    pub(crate) tri_capacity: usize,
    /// `(left_or_first, count)` of every node (for a CWBVH, `cwbvh.rs`'s three pairs a node)
    /// and the triangle count of the tree the last update checked: an update with the same
    /// topology (a refit) skips the structure walk. Empty until the first update.
    pub(crate) checked_topology: (Vec<[u32; 2]>, usize),
    /// The compact layout ([`GpuScene::new_indexed`]): shared vertex positions (3 × f32 each);
    /// the triangle chunks then hold `(i0, i1, i2, prim)` per triangle instead of 48-byte
    /// vertex triples.
    pub(crate) vertices: Option<wgpu::Buffer>,
    /// The node array is a [`WideBvh`] (4 slots per inner node, `trace_wide`) instead of a
    /// binary tree ([`GpuScene::update_wide`] updates it).
    pub(crate) wide: bool,
    /// The node array is a compressed wide BVH's 80-byte records ([`GpuScene::new_cwbvh`]).
    pub(crate) cwbvh: bool,
    /// The alpha mask of [`GpuScene::set_alpha_mask`]: its layout and bind group (group 2 of
    /// the masked kernel variant).
    pub(crate) alpha: Option<AlphaGroup>,
}

/// The buffers and bind group of an alpha mask.
#[derive(Debug)]
pub(crate) struct AlphaGroup {
    pub(crate) layout: wgpu::BindGroupLayout,
    pub(crate) bind_group: wgpu::BindGroup,
}

/// The triangles an upload takes: 48-byte vertex triples, or leaf-ordered index quads over
/// shared positions.
#[derive(Clone, Copy)]
enum TriangleData<'a> {
    Soup(&'a [GpuTriangle]),
    Indexed(&'a [[u32; 4]], &'a [[f32; 3]]),
}

impl<'a> TriangleData<'a> {
    /// The triangle array's bytes, the size of one element and the element count.
    fn bytes(self) -> (&'a [u8], usize, usize) {
        match self {
            Self::Soup(t) => (bytemuck::cast_slice(t), size_of::<GpuTriangle>(), t.len()),
            Self::Indexed(t, _) => (bytemuck::cast_slice(t), 16, t.len()),
        }
    }
}

/// A tree's node array as the kernels read it, and the stack its shape needs.
struct TreeParts<'a> {
    /// The node array's bytes, `elem` bytes an element (an element never straddles two
    /// chunks); `read`: the bytes the kernel's loader reads at once, the unit of
    /// [`GpuScene::node_chunk_len`].
    nodes: &'a [u8],
    elem: usize,
    read: usize,
    /// The array's name in errors and the buffers' label.
    what: &'static str,
    label: &'static str,
    /// The tree's depth and the most entries a traversal pushes.
    depth: u32,
    pushes: u32,
    wide: bool,
    cwbvh: bool,
}

/// `(i0, i1, i2, prim)` of every triangle in `bvh`'s leaf order, each index checked against
/// the `nv` vertices.
pub(crate) fn leaf_quads(bvh: &Bvh, nv: usize, indices: &[[u32; 3]]) -> Result<Vec<[u32; 4]>> {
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
    Ok(leaf)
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

/// A tree and its triangles in one of the three [`Layout`]s: what [`GpuScene::upload`] and
/// [`GpuScene::update_from`] take. The layout picks the kernel ([`Layout::kernel`]).
#[derive(Clone, Copy, Debug)]
pub enum SceneSource<'a> {
    /// A binary tree and its leaf-ordered 48-byte triangles ([`Bvh::gpu_triangles`]).
    Triangles {
        bvh: &'a Bvh,
        tris: &'a [GpuTriangle],
    },
    /// A binary tree over shared `positions` and original-order `indices`: 12 bytes a vertex
    /// and, in the tree's leaf order, `(i0, i1, i2, prim)` a triangle (16 bytes) instead of
    /// 48-byte vertex triples — about 50–60 GPU bytes per triangle with the BVH instead of
    /// ~82 (`raypack info` prints both). The kernels gather a triangle's vertices through its
    /// indices (a dependent load; the speed cost is measured in benches/NOTES.md). Hits are
    /// bit-identical to the 48-byte layout's (the same f32 positions reach the same tests).
    Indexed {
        bvh: &'a Bvh,
        positions: &'a [[f32; 3]],
        indices: &'a [[u32; 3]],
    },
    /// A [`WideBvh`] and its leaf-ordered triangles (the binary tree's
    /// [`Bvh::gpu_triangles`]: the collapse keeps the leaves).
    Wide {
        wide: &'a WideBvh,
        tris: &'a [GpuTriangle],
    },
    /// A compressed 8-wide BVH ([`CwBvh`], 80-byte nodes) and its triangles in its own order
    /// ([`CwBvh::gpu_triangles`]), for [`Kernel::Cwbvh`](crate::Kernel::Cwbvh).
    Cwbvh {
        cw: &'a CwBvh,
        tris: &'a [GpuTriangle],
    },
    /// A compressed 8-wide BVH over shared `positions` and original-order `indices` (the
    /// smallest layout: ~30 GPU bytes a triangle on a mesh sharing its vertices).
    CwbvhIndexed {
        cw: &'a CwBvh,
        positions: &'a [[f32; 3]],
        indices: &'a [[u32; 3]],
    },
}

impl SceneSource<'_> {
    pub fn layout(&self) -> Layout {
        match self {
            Self::Triangles { .. } => Layout::Triangles,
            Self::Indexed { .. } => Layout::Indexed,
            Self::Wide { .. } => Layout::Wide,
            Self::Cwbvh { .. } => Layout::Cwbvh,
            Self::CwbvhIndexed { .. } => Layout::CwbvhIndexed,
        }
    }
}

impl GpuScene {
    /// Uploads a tree and its triangles in the layout `source` gives. The other constructors
    /// are shorthands for it; [`GpuScene::update_from`] brings the scene up to date.
    pub fn upload(ctx: &GpuContext, source: SceneSource<'_>, opts: &SceneOptions) -> Result<Self> {
        match source {
            SceneSource::Triangles { bvh, tris } => {
                Self::upload_tree(ctx, bvh, false, TriangleData::Soup(tris), opts)
            }
            SceneSource::Indexed {
                bvh,
                positions,
                indices,
            } => {
                let leaf = leaf_quads(bvh, positions.len(), indices)?;
                let data = TriangleData::Indexed(&leaf, positions);
                Self::upload_tree(ctx, bvh, false, data, opts)
            }
            SceneSource::Wide { wide, tris } => {
                let tree = Bvh {
                    nodes: wide.nodes.clone(),
                    prim_indices: Vec::new(),
                };
                Self::upload_tree(ctx, &tree, true, TriangleData::Soup(tris), opts)
            }
            SceneSource::Cwbvh { cw, tris } => Self::new_cwbvh(ctx, cw, tris, opts),
            SceneSource::CwbvhIndexed {
                cw,
                positions,
                indices,
            } => Self::new_cwbvh_indexed(ctx, cw, positions, indices, opts),
        }
    }

    /// [`GpuScene::upload`] of [`SceneSource::Triangles`] with the default options.
    pub fn new(ctx: &GpuContext, bvh: &Bvh, tris: &[GpuTriangle]) -> Result<Self> {
        Self::with_options(ctx, bvh, tris, &SceneOptions::default())
    }

    /// [`GpuScene::upload`] of [`SceneSource::Triangles`].
    pub fn with_options(
        ctx: &GpuContext,
        bvh: &Bvh,
        tris: &[GpuTriangle],
        opts: &SceneOptions,
    ) -> Result<Self> {
        Self::upload(ctx, SceneSource::Triangles { bvh, tris }, opts)
    }

    /// [`GpuScene::upload`] of [`SceneSource::Indexed`], the compact layout.
    pub fn new_indexed(
        ctx: &GpuContext,
        bvh: &Bvh,
        positions: &[[f32; 3]],
        indices: &[[u32; 3]],
        opts: &SceneOptions,
    ) -> Result<Self> {
        let source = SceneSource::Indexed {
            bvh,
            positions,
            indices,
        };
        Self::upload(ctx, source, opts)
    }

    /// [`GpuScene::upload`] of [`SceneSource::Wide`], for [`Kernel::Wide`](crate::Kernel::Wide).
    pub fn new_wide(
        ctx: &GpuContext,
        wide: &WideBvh,
        tris: &[GpuTriangle],
        opts: &SceneOptions,
    ) -> Result<Self> {
        Self::upload(ctx, SceneSource::Wide { wide, tris }, opts)
    }

    /// `bvh.nodes` is a binary tree, or a [`WideBvh`]'s node array when `wide`.
    fn upload_tree(
        ctx: &GpuContext,
        bvh: &Bvh,
        wide: bool,
        data: TriangleData<'_>,
        opts: &SceneOptions,
    ) -> Result<Self> {
        let tri_len = data.bytes().2;
        let capacity = *STACK_SIZES.last().unwrap_or(&0);
        let (depth, pushes) = if opts.skip_structure_check {
            (capacity, capacity)
        } else if wide {
            checked_tree(&bvh.nodes, WIDTH, tri_len)?
        } else {
            let d = checked_depth(bvh, tri_len)?;
            // Ordered binary traversal pushes at most one node per level below the root.
            (d, d.saturating_sub(1))
        };
        let tree = TreeParts {
            nodes: bytemuck::cast_slice(&bvh.nodes),
            elem: size_of::<BvhNode>(),
            read: size_of::<BvhNode>(),
            what: "BVH nodes",
            label: "raypack nodes",
            depth,
            pushes,
            wide,
            cwbvh: false,
        };
        Self::upload_parts(ctx, tree, data, opts)
    }

    /// Uploads `tree`'s nodes and `data`'s triangles in chunks of at most the binding limit
    /// (each count checked to fit a `u32`) with the smallest stack that fits `tree`, and makes
    /// the scene's bind group.
    fn upload_parts(
        ctx: &GpuContext,
        tree: TreeParts<'_>,
        data: TriangleData<'_>,
        opts: &SceneOptions,
    ) -> Result<Self> {
        let (tri_bytes, tri_elem, tri_len) = data.bytes();
        let (depth, pushes) = (tree.depth, tree.pushes);
        let need = pushes.max(depth);
        let Some(&stack_size) = STACK_SIZES.iter().find(|&&s| s >= need) else {
            return Err(GpuError::BvhTooDeep {
                depth: need,
                capacity: *STACK_SIZES.last().unwrap_or(&0),
            });
        };
        let node_len = tree.nodes.len() / tree.elem;
        let node_count = u32::try_from(node_len).map_err(|_| GpuError::InvalidConfig {
            reason: "more than 2^32 nodes".into(),
        })?;
        let tri_count = u32::try_from(tri_len).map_err(|_| GpuError::InvalidConfig {
            reason: "more than 2^32 triangles".into(),
        })?;

        let chunk_limit = chunk_limit(ctx, opts.max_chunk_bytes);
        let plan = |what, elem, count| plan_chunks(ctx, chunk_limit, what, elem, count);
        let node_chunk = plan(tree.what, tree.elem, node_len)?;
        let tri_chunk = plan("triangles", tri_elem, tri_len)?;
        let vertex_bytes = vertex_bytes(ctx, data, chunk_limit)?;

        let (node_buffers, tri_buffers, vertices) = ctx.scoped("scene upload", || {
            let n = split_upload(ctx, tree.label, tree.nodes, tree.elem, node_chunk);
            let t = split_upload(ctx, "raypack triangles", tri_bytes, tri_elem, tri_chunk);
            let v = vertex_bytes.map(|v| upload_vertices(ctx, v));
            (n, t, v)
        })?;
        let (layout, bind_group) =
            scene_bind_group(ctx, &node_buffers, &tri_buffers, vertices.as_ref())?;
        log::debug!(
            "GPU scene: {node_count} {} in {} chunk(s), {tri_count} triangles in {} chunk(s), \
             depth {depth}, stack {stack_size}",
            tree.what,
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
            node_chunk_len: (node_chunk * tree.elem / tree.read) as u32,
            tri_chunk_len: tri_chunk as u32,
            depth,
            stack_size,
            stack_need: traverse_stack(pushes),
            chunk_limit,
            node_capacity: node_len.max(1),
            tri_capacity: tri_len.max(1),
            checked_topology: (Vec::new(), 0),
            vertices,
            wide: tree.wide,
            cwbvh: tree.cwbvh,
            alpha: None,
        })
    }

    /// Makes every traversal of this scene pass its triangle hits through an alpha test
    /// (`shaders/traverse_alpha.wgsl`), so rays go through the holes of masked surfaces:
    /// `records` has two `[f32; 4]` per triangle in the original order (UVs, the threshold the
    /// texture's alpha must reach, ≤ 0 for never cut, and the texture slot's bits, `u32::MAX`
    /// for none), `texels` the packed textures. The `single`, `subgroup`, `packet`, `wide` and
    /// `cwbvh` kernels trace masked scenes; `plain` refuses them.
    pub fn set_alpha_mask(
        &mut self,
        ctx: &GpuContext,
        records: &[[f32; 4]],
        texels: &[u32],
    ) -> Result<()> {
        if records.len() != 2 * self.tri_count as usize {
            return Err(GpuError::InvalidConfig {
                reason: format!(
                    "{} alpha records for {} triangles (two each)",
                    records.len(),
                    self.tri_count
                ),
            });
        }
        let buffer = |label: &str, bytes: &[u8]| {
            ctx.device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    // A zero-length storage binding is invalid.
                    contents: if bytes.is_empty() { &[0u8; 16] } else { bytes },
                    usage: wgpu::BufferUsages::STORAGE,
                })
        };
        let group = ctx.scoped("alpha mask upload", || {
            let tris = buffer("raypack alpha records", bytemuck::cast_slice(records));
            let tex = buffer("raypack alpha textures", bytemuck::cast_slice(texels));
            let layout = ctx
                .device
                .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                    label: Some("raypack alpha mask"),
                    entries: &[read_only_entry(0), read_only_entry(1)],
                });
            let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("raypack alpha mask"),
                layout: &layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: tris.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: tex.as_entire_binding(),
                    },
                ],
            });
            AlphaGroup { layout, bind_group }
        })?;
        self.alpha = Some(group);
        Ok(())
    }

    /// True after [`GpuScene::set_alpha_mask`].
    pub fn has_alpha_mask(&self) -> bool {
        self.alpha.is_some()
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
        let record = if self.cwbvh {
            cwbvh::CW_RECORD
        } else {
            size_of::<BvhNode>()
        };
        u64::from(self.node_count) * record as u64 + tri
    }

    /// The binding numbers of the scene's bind group layout (group 1).
    pub(crate) fn binding_numbers(&self) -> Vec<u32> {
        binding_numbers(self.chunk_bindings(), self.vertices.is_some())
    }

    /// The buffer behind each binding number of group 1 (what [`Self::binding_numbers`]
    /// lists, in its order).
    pub(crate) fn bindings(&self) -> Vec<(u32, &wgpu::Buffer)> {
        let slots = self.chunk_bindings() as usize;
        let buffers = (0..slots)
            .map(|k| buffers::repeat_last(&self.node_buffers, k))
            .chain((0..slots).map(|k| buffers::repeat_last(&self.tri_buffers, k)))
            .chain(self.vertices.as_ref());
        self.binding_numbers().into_iter().zip(buffers).collect()
    }

    /// Bindings per array the kernels declare: the larger chunk count of the two arrays.
    fn chunk_bindings(&self) -> u32 {
        self.node_buffers.len().max(self.tri_buffers.len()) as u32
    }

    /// What of this scene picks its kernels' variant.
    pub(crate) fn shape(&self) -> SceneShape {
        SceneShape {
            traverse_stack: self.stack_need,
            stack_size: self.stack_size,
            chunk_bindings: self.chunk_bindings(),
            indexed: self.is_indexed(),
            alpha_mask: self.alpha.is_some(),
        }
    }

    /// The layout it was uploaded in ([`SceneSource::layout`]).
    pub fn layout(&self) -> Layout {
        match (self.cwbvh, self.wide, self.is_indexed()) {
            (true, _, false) => Layout::Cwbvh,
            (true, _, true) => Layout::CwbvhIndexed,
            (_, true, _) => Layout::Wide,
            (_, _, true) => Layout::Indexed,
            _ => Layout::Triangles,
        }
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
