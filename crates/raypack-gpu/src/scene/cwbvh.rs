//! A compressed wide BVH ([`CwBvh`]) on the GPU, for [`Kernel::Cwbvh`](crate::Kernel::Cwbvh):
//! the node array as 80-byte records (record 0 the scene's bounds, node k at record k + 1, its
//! child indices rebased), its triangles in the tree's own order, 48-byte or indexed.

use raypack_bvh::cwbvh::CwNode;
use raypack_bvh::{Aabb, Bvh, CwBvh, GpuTriangle};

use super::buffers::{
    chunk_limit, plan_chunks, scene_bind_group, split_upload, upload_vertices, vertex_bytes,
};
use super::{GpuScene, SceneOptions, TriangleData, leaf_quads};
use crate::compose::{STACK_SIZES, traverse_stack};
use crate::{GpuContext, GpuError, Result};

/// Bytes of one node record.
pub(crate) const CW_RECORD: usize = size_of::<CwNode>();

/// The uploaded records: the bounds header, then the nodes with child indices + 1.
fn records(cw: &CwBvh) -> Vec<CwNode> {
    let mut header = <CwNode as bytemuck::Zeroable>::zeroed();
    let words: &mut [u32; 20] = bytemuck::cast_mut(&mut header);
    let (lo, hi) = (cw.bounds.min.to_array(), cw.bounds.max.to_array());
    for a in 0..3 {
        words[a] = lo[a].to_bits();
        words[4 + a] = hi[a].to_bits();
    }
    std::iter::once(header)
        .chain(cw.nodes.iter().map(|n| CwNode {
            child_base: n.child_base + u32::from(n.imask != 0),
            ..*n
        }))
        .collect()
}

impl GpuScene {
    /// Uploads `cw` and its triangles in its order ([`CwBvh::gpu_triangles`]), for
    /// [`Kernel::Cwbvh`](crate::Kernel::Cwbvh). The tree is validated first (unless
    /// [`SceneOptions::skip_structure_check`]): the kernel trusts its indices.
    pub fn new_cwbvh(
        ctx: &GpuContext,
        cw: &CwBvh,
        tris: &[GpuTriangle],
        opts: &SceneOptions,
    ) -> Result<Self> {
        let check = || {
            let mut boxes = vec![Aabb::EMPTY; tris.len()];
            for (t, &p) in tris.iter().zip(&cw.prim_indices) {
                let v = |a: &[f32; 4]| glam::Vec3::new(a[0], a[1], a[2]);
                if let Some(b) = boxes.get_mut(p as usize) {
                    *b = Aabb::from_points(&[v(&t.v0), v(&t.v1), v(&t.v2)]);
                }
            }
            boxes
        };
        Self::upload_cwbvh(ctx, cw, TriangleData::Soup(tris), check, opts)
    }

    /// [`GpuScene::new_cwbvh`] with the compact triangles: `positions` once each and
    /// `(i0, i1, i2, prim)` per triangle in the tree's order (original-order `indices`).
    pub fn new_cwbvh_indexed(
        ctx: &GpuContext,
        cw: &CwBvh,
        positions: &[[f32; 3]],
        indices: &[[u32; 3]],
        opts: &SceneOptions,
    ) -> Result<Self> {
        let order = Bvh {
            nodes: Vec::new(),
            prim_indices: cw.prim_indices.clone(),
        };
        let quads = leaf_quads(&order, positions.len(), indices)?;
        let check = || {
            indices
                .iter()
                .map(|t| {
                    let v = |i: u32| glam::Vec3::from_array(positions[i as usize]);
                    Aabb::from_points(&[v(t[0]), v(t[1]), v(t[2])])
                })
                .collect()
        };
        Self::upload_cwbvh(
            ctx,
            cw,
            TriangleData::Indexed(&quads, positions),
            check,
            opts,
        )
    }

    fn upload_cwbvh(
        ctx: &GpuContext,
        cw: &CwBvh,
        data: TriangleData<'_>,
        prim_boxes: impl FnOnce() -> Vec<Aabb>,
        opts: &SceneOptions,
    ) -> Result<Self> {
        let (tri_bytes, tri_elem, tri_len): (&[u8], usize, usize) = match data {
            TriangleData::Soup(t) => (bytemuck::cast_slice(t), size_of::<GpuTriangle>(), t.len()),
            TriangleData::Indexed(t, _) => (bytemuck::cast_slice(t), 16, t.len()),
        };
        let capacity = *STACK_SIZES.last().unwrap_or(&0);
        let depth = if opts.skip_structure_check {
            capacity
        } else {
            let stats = cw
                .validate(&prim_boxes())
                .map_err(|e| GpuError::CorruptBvh {
                    reason: e.to_string(),
                })?;
            stats.depth
        };
        // A visit pushes at most the rest of its group: one entry per level below the root.
        let pushes = depth.saturating_sub(1);
        let Some(&stack_size) = STACK_SIZES.iter().find(|&&s| s >= depth) else {
            return Err(GpuError::BvhTooDeep { depth, capacity });
        };
        let recs = records(cw);
        let node_count = u32::try_from(recs.len()).map_err(|_| GpuError::InvalidConfig {
            reason: "more than 2^32 nodes".into(),
        })?;
        let tri_count = u32::try_from(tri_len).map_err(|_| GpuError::InvalidConfig {
            reason: "more than 2^32 triangles".into(),
        })?;
        let chunk_limit = chunk_limit(ctx, opts.max_chunk_bytes);
        // Whole records per chunk, so a record's five words never straddle two bindings.
        let node_chunk = plan_chunks(ctx, chunk_limit, "CWBVH nodes", CW_RECORD, recs.len())?;
        let tri_chunk = plan_chunks(ctx, chunk_limit, "triangles", tri_elem, tri_len)?;
        let vertex_bytes = vertex_bytes(ctx, data, chunk_limit)?;
        let (node_buffers, tri_buffers, vertices) = ctx.scoped("scene upload", || {
            let n = split_upload(
                ctx,
                "raypack CWBVH nodes",
                bytemuck::cast_slice(&recs),
                CW_RECORD,
                node_chunk,
            );
            let t = split_upload(ctx, "raypack triangles", tri_bytes, tri_elem, tri_chunk);
            let v = vertex_bytes.map(|v| upload_vertices(ctx, v));
            (n, t, v)
        })?;
        let (layout, bind_group) =
            scene_bind_group(ctx, &node_buffers, &tri_buffers, vertices.as_ref())?;
        log::debug!(
            "GPU CWBVH: {} nodes in {} chunk(s), {tri_count} triangles, depth {depth}",
            cw.nodes.len(),
            node_buffers.len()
        );
        Ok(Self {
            node_buffers,
            tri_buffers,
            layout,
            bind_group,
            node_count,
            tri_count,
            // In words: the kernel's loader reads `vec4<u32>`s.
            node_chunk_len: (node_chunk * CW_RECORD / 16) as u32,
            tri_chunk_len: tri_chunk as u32,
            depth,
            stack_size,
            stack_need: traverse_stack(pushes),
            chunk_limit,
            node_capacity: recs.len(),
            tri_capacity: tri_len.max(1),
            checked_topology: (Vec::new(), 0),
            vertices,
            wide: false,
            cwbvh: true,
            alpha: None,
        })
    }

    /// True for the compressed wide BVH of [`GpuScene::new_cwbvh`].
    pub fn is_cwbvh(&self) -> bool {
        self.cwbvh
    }
}
