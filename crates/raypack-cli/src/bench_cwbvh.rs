//! The compressed wide BVH of `raypack bench --kernel cwbvh`: collapsed from the scene's binary
//! tree and uploaded once, 48-byte or (with `--indexed`) indexed triangles.

use std::time::Instant;

use anyhow::Result;
use raypack::Prepared;
use raypack::bvh::CwBvh;
use raypack::gpu::{GpuContext, GpuScene, SceneOptions};

/// The CWBVH scene when `wanted`.
pub fn cwbvh_scene(
    ctx: &GpuContext,
    p: &Prepared,
    wanted: bool,
    indexed: bool,
    opts: &SceneOptions,
) -> Result<Option<GpuScene>> {
    if !wanted {
        return Ok(None);
    }
    let t0 = Instant::now();
    let cw = CwBvh::from_binary(&p.bvh, &p.tris);
    let collapse_ms = t0.elapsed().as_secs_f64() * 1e3;
    let s = if indexed {
        let positions: Vec<[f32; 3]> = p.scene.positions.iter().map(|v| v.to_array()).collect();
        GpuScene::new_cwbvh_indexed(ctx, &cw, &positions, &p.scene.indices, opts)?
    } else {
        GpuScene::new_cwbvh(ctx, &cw, &cw.gpu_triangles(&p.tris), opts)?
    };
    log::info!(
        "CWBVH: {} nodes (collapse {collapse_ms:.1} ms), {:.1} GPU B/triangle",
        cw.nodes.len(),
        s.bytes_per_triangle()
    );
    Ok(Some(s))
}
