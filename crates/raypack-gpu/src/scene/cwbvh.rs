//! A compressed wide BVH ([`CwBvh`]) on the GPU, for [`Kernel::Cwbvh`](crate::Kernel::Cwbvh):
//! the node array as 80-byte records (record 0 the scene's bounds, node k at record k + 1, its
//! child indices rebased), its triangles in the tree's own order, 48-byte or indexed.

use raypack_bvh::cwbvh::CwNode;
use raypack_bvh::{Aabb, Bvh, CwBvh, GpuTriangle};

use super::buffers::{write_buffer_par, write_chunks};
use super::{
    GpuScene, SceneOptions, SceneSource, SceneUpdate, TreeParts, TriangleData, leaf_quads,
};
use crate::compose::STACK_SIZES;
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
    /// [`Kernel::Cwbvh`](crate::Kernel::Cwbvh): [`GpuScene::upload`] of
    /// [`SceneSource::Cwbvh`]. The tree is validated first (unless
    /// [`SceneOptions::skip_structure_check`]): the kernel trusts its indices.
    pub fn new_cwbvh(
        ctx: &GpuContext,
        cw: &CwBvh,
        tris: &[GpuTriangle],
        opts: &SceneOptions,
    ) -> Result<Self> {
        let data = TriangleData::Soup(tris);
        let depth = cw_depth(cw, data, opts.skip_structure_check)?;
        Self::upload_cwbvh(ctx, cw, data, depth, opts)
    }

    /// [`GpuScene::new_cwbvh`] with the compact triangles: `positions` once each and
    /// `(i0, i1, i2, prim)` per triangle in the tree's order (original-order `indices`);
    /// [`GpuScene::upload`] of [`SceneSource::CwbvhIndexed`].
    pub fn new_cwbvh_indexed(
        ctx: &GpuContext,
        cw: &CwBvh,
        positions: &[[f32; 3]],
        indices: &[[u32; 3]],
        opts: &SceneOptions,
    ) -> Result<Self> {
        let quads = cw_quads(cw, positions, indices)?;
        let data = TriangleData::Indexed(&quads, positions);
        let depth = cw_depth(cw, data, opts.skip_structure_check)?;
        Self::upload_cwbvh(ctx, cw, data, depth, opts)
    }

    fn upload_cwbvh(
        ctx: &GpuContext,
        cw: &CwBvh,
        data: TriangleData<'_>,
        depth: u32,
        opts: &SceneOptions,
    ) -> Result<Self> {
        let recs = records(cw);
        let tree = TreeParts {
            nodes: bytemuck::cast_slice(&recs),
            // Whole records per chunk, so a record's five words never straddle two bindings;
            // the kernel's loader reads `vec4<u32>`s.
            elem: CW_RECORD,
            read: READ,
            what: "CWBVH nodes",
            label: "raypack CWBVH nodes",
            depth,
            // A visit pushes at most the rest of its group: one entry per level below the root.
            pushes: depth.saturating_sub(1),
            wide: false,
            cwbvh: true,
        };
        Self::upload_parts(ctx, tree, data, opts)
    }

    /// [`GpuScene::update_from`] of a compressed scene: `source` holds the tree refitted in
    /// place ([`CwBvh::refit`]) or collapsed again from a rebuilt binary tree, in the layout the
    /// scene was uploaded in. It is validated as an upload is, unless its topology equals the
    /// one the last update checked (a refit). When the records, the triangles and the stack fit
    /// the current buffers (always after a refit), they are written in place
    /// ([`SceneUpdate::InPlace`]); else the scene is uploaded afresh with the same chunk limit
    /// ([`SceneUpdate::Recreated`]).
    pub(super) fn update_cwbvh(
        &mut self,
        ctx: &GpuContext,
        source: SceneSource<'_>,
    ) -> Result<SceneUpdate> {
        self.refuse_layout(source.layout())?;
        let quads;
        let (cw, data) = match source {
            SceneSource::Cwbvh { cw, tris } => (cw, TriangleData::Soup(tris)),
            SceneSource::CwbvhIndexed {
                cw,
                positions,
                indices,
            } => {
                quads = cw_quads(cw, positions, indices)?;
                (cw, TriangleData::Indexed(&quads, positions))
            }
            _ => unreachable!("refuse_layout passed a layout that is not compressed"),
        };
        // A refit keeps the topology the last update checked: skip the walk then (as the binary
        // layouts do; the planes are not what keeps the kernel's indices in bounds).
        let (tri_bytes, tri_elem, tri_len) = data.bytes();
        let topology = cw_topology(cw);
        let unchanged = self.checked_topology.1 == tri_len && self.checked_topology.0 == topology;
        let depth = if unchanged {
            self.depth
        } else {
            cw_depth(cw, data, false)?
        };
        let Some(&needed) = STACK_SIZES.iter().find(|&&s| s >= depth) else {
            return Err(GpuError::BvhTooDeep {
                depth,
                capacity: *STACK_SIZES.last().unwrap_or(&0),
            });
        };
        let recs = records(cw);
        let vertices = match data {
            TriangleData::Indexed(_, p) => Some(bytemuck::cast_slice::<_, u8>(p)),
            TriangleData::Soup(_) => None,
        };
        let vertices_fit = match (vertices, &self.vertices) {
            (Some(v), Some(buf)) => v.len() as u64 <= buf.size(),
            (None, None) => true,
            _ => false,
        };
        let fits = recs.len() <= self.node_capacity
            && tri_len == self.tri_count as usize
            && needed <= self.stack_size
            && vertices_fit;
        if !fits {
            let opts = SceneOptions {
                max_chunk_bytes: Some(self.chunk_limit),
                skip_structure_check: false,
            };
            *self = Self::upload_cwbvh(ctx, cw, data, depth, &opts)?;
            self.checked_topology = (topology, tri_len);
            return Ok(SceneUpdate::Recreated);
        }
        ctx.scoped("scene update", || {
            let node_chunk = self.node_chunk_len as usize * READ;
            write_chunks(
                ctx,
                &self.node_buffers,
                bytemuck::cast_slice(&recs),
                node_chunk,
            );
            let tri_chunk = self.tri_chunk_len as usize * tri_elem;
            write_chunks(ctx, &self.tri_buffers, tri_bytes, tri_chunk);
            if let (Some(v), Some(buf)) = (vertices, &self.vertices) {
                write_buffer_par(&ctx.queue, buf, v);
            }
        })?;
        self.node_count = recs.len() as u32;
        self.depth = depth;
        self.checked_topology = (topology, tri_len);
        Ok(SceneUpdate::InPlace)
    }

    /// True for the compressed wide BVH of [`GpuScene::new_cwbvh`].
    pub fn is_cwbvh(&self) -> bool {
        self.cwbvh
    }
}

/// Bytes the kernel's node loader reads at once (a `vec4<u32>`), the unit of the node chunks.
const READ: usize = 16;

/// What of `cw` keeps the kernel's indices in bounds, three pairs a node: `(child_base,
/// tri_base)`, the slots' `meta` bytes, `(imask, 0)` (the planes are left out: a refit moves
/// only them).
fn cw_topology(cw: &CwBvh) -> Vec<[u32; 2]> {
    cw.nodes
        .iter()
        .flat_map(|n| {
            let meta: [u32; 2] = bytemuck::cast(n.meta);
            [[n.child_base, n.tri_base], meta, [u32::from(n.imask), 0]]
        })
        .collect()
}

/// `(i0, i1, i2, prim)` of every triangle in `cw`'s order.
fn cw_quads(cw: &CwBvh, positions: &[[f32; 3]], indices: &[[u32; 3]]) -> Result<Vec<[u32; 4]>> {
    let order = Bvh {
        nodes: Vec::new(),
        prim_indices: cw.prim_indices.clone(),
    };
    leaf_quads(&order, positions.len(), indices)
}

/// The depth of `cw` after validating it over `data`'s triangles (in `cw`'s order), or the
/// largest stack's depth unchecked when `skip`.
fn cw_depth(cw: &CwBvh, data: TriangleData<'_>, skip: bool) -> Result<u32> {
    if skip {
        return Ok(*STACK_SIZES.last().unwrap_or(&0));
    }
    let boxes = prim_boxes(cw, data);
    let stats = cw.validate(&boxes).map_err(|e| GpuError::CorruptBvh {
        reason: e.to_string(),
    })?;
    Ok(stats.depth)
}

/// The original-order box of every primitive of `data`, whose records are in `cw`'s order.
fn prim_boxes(cw: &CwBvh, data: TriangleData<'_>) -> Vec<Aabb> {
    let v = |a: &[f32]| glam::Vec3::new(a[0], a[1], a[2]);
    let n = data.bytes().2;
    let mut boxes = vec![Aabb::EMPTY; n];
    match data {
        TriangleData::Soup(tris) => {
            for (t, &p) in tris.iter().zip(&cw.prim_indices) {
                if let Some(b) = boxes.get_mut(p as usize) {
                    *b = Aabb::from_points(&[v(&t.v0), v(&t.v1), v(&t.v2)]);
                }
            }
        }
        TriangleData::Indexed(quads, positions) => {
            // leaf_quads checked every index.
            for q in quads {
                if let Some(b) = boxes.get_mut(q[3] as usize) {
                    let p = |i: u32| v(&positions[i as usize]);
                    *b = Aabb::from_points(&[p(q[0]), p(q[1]), p(q[2])]);
                }
            }
        }
    }
    boxes
}
