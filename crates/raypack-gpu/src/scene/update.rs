//! Bringing an uploaded scene up to date with a refitted or rebuilt tree, in each of the three
//! layouts: in place when the arrays fit, else into recreated buffers; a refit's unchanged
//! topology skips the check.

use raypack_bvh::wide::WIDTH;
use raypack_bvh::{Bvh, BvhNode, GpuTriangle, WideBvh};
use wgpu::util::DeviceExt as _;

use super::buffers::{
    alloc_chunks, limit_name, plan_chunks, same_topology, scene_bind_group, write_buffer_par,
    write_chunks, write_triangles_filled,
};
use super::check::checked_tree;
use super::{GpuScene, SceneSource, SceneUpdate};
use crate::compose::{STACK_SIZES, traverse_stack};
use crate::{GpuContext, GpuError, Layout, Result};

impl GpuScene {
    /// Brings the scene up to date in the layout `source` gives, which must be the one it was
    /// uploaded in ([`GpuScene::layout`]): [`update`](Self::update),
    /// [`update_indexed`](Self::update_indexed), [`update_wide`](Self::update_wide) or, for the
    /// compressed layouts, `update_cwbvh` (in place when the records, triangles and stack fit
    /// the current buffers, else uploaded afresh), whose docs say what is kept and what
    /// recreated.
    pub fn update_from(
        &mut self,
        ctx: &GpuContext,
        source: SceneSource<'_>,
    ) -> Result<SceneUpdate> {
        match source {
            SceneSource::Triangles { bvh, tris } => self.update(ctx, bvh, tris),
            SceneSource::Indexed {
                bvh,
                positions,
                indices,
            } => self.update_indexed(ctx, bvh, positions, indices),
            SceneSource::Wide { wide, tris } => self.update_wide(ctx, wide, tris),
            SceneSource::Cwbvh { .. } | SceneSource::CwbvhIndexed { .. } => {
                self.update_cwbvh(ctx, source)
            }
        }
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
    /// wgpu's staging memory by several threads. The other layouts: [`update_wide`](Self::update_wide),
    /// [`update_indexed`](Self::update_indexed).
    pub fn update(
        &mut self,
        ctx: &GpuContext,
        bvh: &Bvh,
        tris: &[GpuTriangle],
    ) -> Result<SceneUpdate> {
        self.refuse_layout(Layout::Triangles)?;
        self.update_soup(ctx, &bvh.nodes, 2, tris)
    }

    /// [`update`](Self::update) of a 4-wide scene ([`GpuScene::new_wide`]): `wide` collapsed
    /// from the refitted or rebuilt binary tree, `tris` that tree's leaf-ordered triangles.
    pub fn update_wide(
        &mut self,
        ctx: &GpuContext,
        wide: &WideBvh,
        tris: &[GpuTriangle],
    ) -> Result<SceneUpdate> {
        self.refuse_layout(Layout::Wide)?;
        self.update_soup(ctx, &wide.nodes, WIDTH, tris)
    }

    /// The update of a layout whose triangle chunks hold 48-byte triangles (binary or wide).
    fn update_soup(
        &mut self,
        ctx: &GpuContext,
        nodes: &[BvhNode],
        width: usize,
        tris: &[GpuTriangle],
    ) -> Result<SceneUpdate> {
        let tri_bytes: &[u8] = bytemuck::cast_slice(tris);
        let tris = Tris {
            count: tris.len(),
            elem: size_of::<GpuTriangle>(),
            write: &|ctx, buffers, per| {
                write_chunks(ctx, buffers, tri_bytes, per * size_of::<GpuTriangle>());
            },
        };
        self.update_impl(ctx, nodes, width, &tris, None)
    }

    /// [`update`](Self::update) of an indexed scene ([`GpuScene::new_indexed`]): the shared
    /// positions are written whole, and the index quads in `bvh`'s leaf order (a rebuild
    /// reorders them; a refit writes the same ones).
    pub fn update_indexed(
        &mut self,
        ctx: &GpuContext,
        bvh: &Bvh,
        positions: &[[f32; 3]],
        indices: &[[u32; 3]],
    ) -> Result<SceneUpdate> {
        self.refuse_layout(Layout::Indexed)?;
        let quads = super::leaf_quads(bvh, positions.len(), indices)?;
        let quad_bytes: &[u8] = bytemuck::cast_slice(&quads);
        let tris = Tris {
            count: quads.len(),
            elem: 16,
            write: &|ctx, buffers, per| write_chunks(ctx, buffers, quad_bytes, per * 16),
        };
        self.update_impl(
            ctx,
            &bvh.nodes,
            2,
            &tris,
            Some(bytemuck::cast_slice(positions)),
        )
    }

    /// An error unless the scene has the layout an update call is for.
    pub(super) fn refuse_layout(&self, want: Layout) -> Result<()> {
        let name = |l: Layout| match l {
            Layout::Wide => "a 4-wide scene (update_wide)",
            Layout::Indexed => "an indexed scene (update_indexed)",
            Layout::Triangles => "a 48-byte triangle scene (update, update_filled)",
            Layout::Cwbvh => "a CWBVH scene (update_from with SceneSource::Cwbvh)",
            Layout::CwbvhIndexed => {
                "an indexed CWBVH scene (update_from with SceneSource::CwbvhIndexed)"
            }
        };
        let have = self.layout();
        if have != want {
            return Err(GpuError::InvalidConfig {
                reason: format!(
                    "this update is for {}, but the scene is {}",
                    name(want),
                    name(have)
                ),
            });
        }
        Ok(())
    }

    /// Writes the node and triangle arrays into the current buffers.
    fn write_arrays(&self, ctx: &GpuContext, node_bytes: &[u8], tris: &Tris<'_>) -> Result<()> {
        ctx.scoped("scene update", || {
            write_chunks(
                ctx,
                &self.node_buffers,
                node_bytes,
                self.node_chunk_len as usize * size_of::<BvhNode>(),
            );
            (tris.write)(ctx, &self.tri_buffers, self.tri_chunk_len as usize);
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
        self.refuse_layout(Layout::Triangles)?;
        let tris = Tris {
            count: tri_count,
            elem: size_of::<GpuTriangle>(),
            write: &|ctx, buffers, per| {
                for (k, buf) in buffers.iter().enumerate() {
                    let first = k * per;
                    if first >= tri_count {
                        break;
                    }
                    write_triangles_filled(
                        &ctx.queue,
                        buf,
                        first,
                        per.min(tri_count - first),
                        fill,
                    );
                }
            },
        };
        self.update_impl(ctx, &bvh.nodes, 2, &tris, None)
    }

    /// The body of every update: `nodes` is a binary tree (`width` 2) or a wide one, `tris`
    /// writes the leaf-ordered triangle records, `vertices` the indexed layout's positions.
    fn update_impl(
        &mut self,
        ctx: &GpuContext,
        nodes: &[BvhNode],
        width: usize,
        tris: &Tris<'_>,
        vertices: Option<&[u8]>,
    ) -> Result<SceneUpdate> {
        let n_tris = tris.count;
        // A refit keeps the topology the last update checked: skip the structure walk then.
        // The new topology is recorded only once the update succeeded.
        let unchanged =
            self.checked_topology.1 == n_tris && same_topology(nodes, &self.checked_topology.0);
        // Ordered binary traversal pushes at most one node per level below the root.
        let (depth, pushes) = if unchanged {
            (self.depth, 0)
        } else if width == 2 {
            let (d, _) = checked_tree(nodes, 2, n_tris)?;
            (d, d.saturating_sub(1))
        } else {
            checked_tree(nodes, width, n_tris)?
        };
        let capacity = *STACK_SIZES.last().unwrap_or(&0);
        let Some(&needed) = STACK_SIZES.iter().find(|&&s| s >= pushes.max(depth)) else {
            return Err(GpuError::BvhTooDeep {
                depth: pushes.max(depth),
                capacity,
            });
        };
        let vertex_bytes = match vertices {
            Some(v) if v.len() as u64 > self.chunk_limit => {
                return Err(GpuError::SceneTooLarge {
                    adapter: ctx.info.name.clone(),
                    what: "vertex positions (one binding in the indexed layout)",
                    bytes: v.len() as u64,
                    limit: limit_name(ctx, self.chunk_limit),
                    limit_bytes: self.chunk_limit,
                    max_bindings: 1,
                });
            }
            v => v,
        };
        let node_count = u32::try_from(nodes.len()).map_err(|_| GpuError::InvalidConfig {
            reason: "more than 2^32 nodes".into(),
        })?;
        let tri_count = u32::try_from(n_tris).map_err(|_| GpuError::InvalidConfig {
            reason: "more than 2^32 triangles".into(),
        })?;
        let node_bytes: &[u8] = bytemuck::cast_slice(nodes);
        // The positions fit their buffer, or it is recreated (and with it the bind group).
        let mut new_vertices = None;
        if let (Some(v), Some(buf)) = (vertex_bytes, &self.vertices) {
            if v.len() as u64 <= buf.size() {
                ctx.scoped("scene update", || write_buffer_par(&ctx.queue, buf, v))?;
            } else {
                new_vertices = Some(ctx.scoped("scene reallocation", || {
                    ctx.device
                        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                            label: Some("raypack vertices"),
                            contents: v,
                            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                        })
                })?);
            }
        }
        let fits = nodes.len() <= self.node_capacity && n_tris <= self.tri_capacity;
        let kind = if fits && new_vertices.is_none() {
            self.write_arrays(ctx, node_bytes, tris)?;
            SceneUpdate::InPlace
        } else if fits {
            self.vertices = new_vertices;
            let (layout, bind_group) = scene_bind_group(
                ctx,
                &self.node_buffers,
                &self.tri_buffers,
                self.vertices.as_ref(),
            )?;
            self.write_arrays(ctx, node_bytes, tris)?;
            self.layout = layout;
            self.bind_group = bind_group;
            SceneUpdate::Recreated
        } else {
            // Grow: capacity with headroom, falling back to the exact size at the limit.
            let grow = |n: usize| n + n / 8;
            if new_vertices.is_some() {
                self.vertices = new_vertices;
            }
            let node_cap = grow(nodes.len()).max(self.node_capacity);
            let tri_cap = grow(n_tris).max(self.tri_capacity);
            let node_el = size_of::<BvhNode>();
            let tri_el = tris.elem;
            let (node_cap, node_chunk_len) =
                match plan_chunks(ctx, self.chunk_limit, "BVH nodes", node_el, node_cap) {
                    Ok(per) => (node_cap, per),
                    Err(_) => (
                        nodes.len(),
                        plan_chunks(ctx, self.chunk_limit, "BVH nodes", node_el, nodes.len())?,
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
                (tris.write)(ctx, &t, tri_chunk_len);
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
        if !unchanged {
            self.stack_need = self.stack_need.max(traverse_stack(pushes));
        }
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
                .extend(nodes.iter().map(|n| [n.left_or_first, n.count]));
            topo.1 = n_tris;
        }
        Ok(kind)
    }
}

/// The leaf-ordered triangle records an update writes: `count` of `elem` bytes each, written
/// by `write(ctx, buffers, elements per chunk)`.
struct Tris<'a> {
    count: usize,
    elem: usize,
    write: &'a (dyn Fn(&GpuContext, &[wgpu::Buffer], usize) + Sync),
}
