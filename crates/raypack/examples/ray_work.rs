//! The CPU reference's work per camera ray on any scene, without a GPU: node visits, box and
//! triangle tests and stack depth per ray (the counters `raypack bench --stats` compares the
//! kernels' with), for the framed primary rays the bench traces.
//!
//! `cargo run --release -p raypack --example ray_work -- SCENE [SIZE]`, e.g.
//! `gen:copies:src=stanford-bunny.obj,tris=50000000 1024`.

use raypack::bvh::build::BuildConfig;
use raypack::bvh::traverse::{self, TraceOptions};
use raypack::stats::RayWork;
use raypack::{CameraOverrides, PinholeCamera, Prepared};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let spec = args.next().ok_or("usage: ray_work SCENE [SIZE]")?;
    let size: u32 = args.next().map_or(Ok(1024), |s| s.parse())?;
    let p = Prepared::new(raypack::scene::load(&spec)?, &BuildConfig::balanced());
    let overrides = CameraOverrides {
        fill: true,
        ..Default::default()
    };
    let rays = PinholeCamera::for_prepared(&p, &overrides)
        .params(size, size)
        .rays();
    let (hits, stats) =
        traverse::intersect_per_ray(&p.bvh, &p.tris, &rays, &TraceOptions::default(), false);
    let w = RayWork::of(&stats);
    println!(
        "{spec}: {} triangles, {} nodes; {} rays, {} hit; per ray: nodes {:.1}, boxes {:.1}, \
         triangles {:.2}, stack {:.1}",
        p.tris.len(),
        p.bvh.nodes.len(),
        rays.len(),
        hits.iter().filter(|h| h.is_hit()).count(),
        w.nodes_mean,
        w.boxes_mean,
        w.tris_mean,
        w.stack_mean,
    );
    Ok(())
}
