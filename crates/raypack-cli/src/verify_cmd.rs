//! `raypack verify`: our CPU reference traversal against obvhs on the same rays.

use anyhow::Result;
use clap::Args;
use raypack::bvh::build::BuildConfig;
use raypack::bvh::compare::compare_hits;
use raypack::bvh::traverse::{TraceOptions, intersect};
use raypack::bvh::{Aabb, Ray};
use raypack::gpu::{GpuScene, Kernel, SceneOptions, TraceConfig, Tracer};
use raypack::{CameraOverrides, PinholeCamera, Prepared};
use raypack_lab::reference::{ObvhsPreset, ObvhsReference};

use crate::common::{self, DEFAULT_SCENE};

#[derive(Args, Debug, Clone)]
pub struct VerifyArgs {
    /// The scene (see `raypack --help`).
    pub scene: Option<String>,
    /// Rays to compare: half camera rays, half random rays through the bounds (a raw: dump's
    /// own rays are used as they are, when it has them).
    #[arg(long, default_value_t = 131_072)]
    pub rays: usize,
    /// Seed of the random rays.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Skip the GPU kernels (by default both are compared when an adapter exists).
    #[arg(long)]
    pub no_gpu: bool,
    /// Use the first GPU adapter whose name contains this.
    #[arg(long)]
    pub adapter: Option<String>,
}

/// The rays `verify` compares: the dump's own rays if it has them, else camera rays (a square
/// image of about n/2 pixels) plus n/2 random rays through the scene bounds.
pub fn verify_rays(p: &Prepared, n: usize, seed: u64) -> Vec<Ray> {
    if let Some(d) = &p.scene.rays {
        return raypack::rays::dump_rays(d);
    }
    let side = ((n / 2) as f64).sqrt().max(1.0) as u32;
    let cam = PinholeCamera::for_scene(&p.scene, &CameraOverrides::default());
    let mut rays = cam.rays(side, side);
    let (lo, hi) = p.scene.bounds().unwrap_or_default();
    rays.extend(raypack::rays::random_rays(
        lo,
        hi,
        n.saturating_sub(rays.len()),
        seed,
    ));
    rays
}

pub fn run(args: &VerifyArgs) -> Result<i32> {
    let spec = args.scene.as_deref().unwrap_or(DEFAULT_SCENE);
    let scene = common::load_scene(spec)?;
    let p = Prepared::new(scene, &BuildConfig::balanced());
    let boxes: Vec<Aabb> = p.tris.iter().map(|t| Aabb::from_points(t)).collect();
    p.bvh.validate(&boxes)?;
    let rays = verify_rays(&p, args.rays, args.seed);

    let pb = common::spinner("tracing: raypack CPU reference");
    let ours = intersect(&p.bvh, &p.tris, &rays, &TraceOptions::default());
    pb.set_message("tracing: obvhs");
    let reference = ObvhsReference::build(&p.tris, ObvhsPreset::Medium);
    let theirs = reference.intersect(&rays);
    pb.finish_and_clear();

    let cmp = compare_hits(&rays, &ours, &theirs, &p.tris);
    println!(
        "{}: {} triangles, {} rays",
        p.scene.name,
        p.tris.len(),
        rays.len()
    );
    println!(
        "raypack CPU (standard) vs obvhs {}:",
        ObvhsPreset::Medium.name()
    );
    println!("{cmp}");
    let mut bad = cmp.mismatches;

    // Both GPU kernels (each reduction path of the packet kernel) against the CPU reference:
    // closest hits, and any-hit answers against closest-hit existence.
    if let Some(ctx) = common::gpu_context(false, args.no_gpu, args.adapter.as_deref())? {
        let gpu_tris = p.bvh.gpu_triangles(&p.tris);
        let gscene = GpuScene::new(&ctx, &p.bvh, &gpu_tris)?;
        // The 4-wide kernel traces the collapsed tree over the same leaves.
        let wide = raypack::bvh::WideBvh::from_binary(&p.bvh);
        let wscene = GpuScene::new_wide(&ctx, &wide, &gpu_tris, &SceneOptions::default())?;
        let mut configs = TraceConfig::every_kernel(&ctx);
        configs.push(("wide", TraceConfig::for_kernel(Kernel::Wide, &ctx)));
        for (name, config) in configs {
            let gscene = if config.kernel == Kernel::Wide {
                &wscene
            } else {
                &gscene
            };
            let tracer = Tracer::new(&ctx, config)?;
            let pb = common::spinner(&format!("tracing: GPU {name}"));
            let gpu = tracer.intersect(gscene, &rays)?;
            let occ = tracer.occluded(gscene, &rays)?;
            pb.finish_and_clear();
            let c = compare_hits(&rays, &gpu, &ours, &p.tris);
            let any_bad = (0..rays.len())
                .filter(|&i| (occ[i / 32] >> (i % 32) & 1 == 1) != gpu[i].is_hit())
                .count();
            println!("GPU {name} on {} vs raypack CPU: {c}", ctx.name());
            println!("GPU {name} any-hit vs its closest hit: {any_bad} rays differ");
            bad += c.mismatches + any_bad;
        }
    }
    Ok(if bad > 0 { 1 } else { 0 })
}
