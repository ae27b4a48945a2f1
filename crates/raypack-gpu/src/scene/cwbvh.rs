//! A compressed wide BVH ([`CwBvh`]) on the GPU, for [`Kernel::Cwbvh`](crate::Kernel::Cwbvh):
//! the node array as 80-byte records (record 0 the scene's bounds, node k at record k + 1, its
//! child indices rebased), its triangles in the tree's own order, 48-byte or indexed.

use raypack_bvh::cwbvh::CwNode;
use raypack_bvh::{Aabb, Bvh, CwBvh, GpuTriangle};

use super::{GpuScene, SceneOptions, TreeParts, TriangleData, leaf_quads};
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
        let depth = if opts.skip_structure_check {
            *STACK_SIZES.last().unwrap_or(&0)
        } else {
            let stats = cw
                .validate(&prim_boxes())
                .map_err(|e| GpuError::CorruptBvh {
                    reason: e.to_string(),
                })?;
            stats.depth
        };
        let recs = records(cw);
        let tree = TreeParts {
            nodes: bytemuck::cast_slice(&recs),
            // Whole records per chunk, so a record's five words never straddle two bindings;
            // the kernel's loader reads `vec4<u32>`s.
            elem: CW_RECORD,
            read: 16,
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

    /// True for the compressed wide BVH of [`GpuScene::new_cwbvh`].
    pub fn is_cwbvh(&self) -> bool {
        self.cwbvh
    }
}
