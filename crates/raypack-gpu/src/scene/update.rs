//! Bringing an uploaded scene up to date with a refitted or rebuilt tree: in place when the
//! arrays fit, else into recreated buffers; a refit's unchanged topology skips the check.

use raypack_bvh::{Bvh, BvhNode, GpuTriangle};

use super::buffers::{
    alloc_chunks, plan_chunks, same_topology, scene_bind_group, write_chunks,
    write_triangles_filled,
};
use super::check::checked_depth;
use super::{GpuScene, SceneUpdate};
use crate::compose::{STACK_SIZES, traverse_stack};
use crate::{GpuContext, GpuError, Result};

impl GpuScene {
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
        self.stack_need = self.stack_need.max(traverse_stack(depth.saturating_sub(1)));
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
}
