//! `raypack info`: scene statistics.

use anyhow::Result;
use clap::Args;

use crate::common;

#[derive(Args, Debug, Clone)]
pub struct InfoArgs {
    /// The scene (see `raypack --help`); without one, only the GPU adapter is described.
    pub scene: Option<String>,
    /// Use the first GPU adapter whose name contains this.
    #[arg(long)]
    pub adapter: Option<String>,
}

pub fn run(args: &InfoArgs) -> Result<i32> {
    let ctx = common::gpu_context(false, false, args.adapter.as_deref())?;
    match &ctx {
        Some(c) => print!("{}", c.info()),
        None => println!("GPU: none (the CPU backend will be used)"),
    }
    if let Some(spec) = &args.scene {
        let s = common::load_scene(spec)?;
        let (lo, hi) = s.bounds().unwrap_or_default();
        let v = s.positions.len();
        let t = s.triangle_count();
        println!("scene       {}", s.name);
        println!("triangles   {t}");
        println!("vertices    {v}");
        println!("bounds      {lo} .. {hi}");
        let attr = |present: bool| if present { "yes" } else { "no" };
        println!("normals     {}", attr(s.normals.is_some()));
        println!("uvs         {}", attr(s.uvs.is_some()));
        println!("materials   {}", s.materials.len());
        println!("cameras     {}", s.cameras.len());
        println!("lights      {}", s.lights.len());
        if let Some(r) = &s.rays {
            println!("rays        {}", r.origins.len());
        }
        let pos = v * 12 + t * 12;
        let attrs = s.normals.as_ref().map_or(0, |n| n.len() * 12)
            + s.uvs.as_ref().map_or(0, |u| u.len() * 8)
            + s.material_ids.as_ref().map_or(0, |m| m.len() * 4);
        println!(
            "CPU bytes   {} positions+indices, {} attributes",
            pos, attrs
        );
        let flat = gpu_bytes(s);
        instance_bytes(spec, flat)?;
    }
    Ok(0)
}

/// For a glTF scene that places a mesh more than once: its two-level layout
/// (`raypack_gpu::InstancedAccel`: top level, 64-byte instance records, each mesh once)
/// against the flattened one's BVH + triangles.
fn instance_bytes(spec: &str, flat: usize) -> Result<()> {
    let path = std::path::Path::new(spec);
    let gltf = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"));
    if !gltf {
        return Ok(());
    }
    let s = raypack::scene::gltf_instances::load_instanced(path)?;
    if !s.reuses_meshes() {
        println!("instances   none (no mesh is placed twice)");
        return Ok(());
    }
    let cfg = raypack::bvh::build::BuildConfig::balanced();
    let two = crate::bench_instanced::two_level(&s, &cfg)?;
    println!(
        "instances   {} meshes, {} instances: {} of {} triangles stored",
        s.meshes.len(),
        s.instances.len(),
        s.unique_triangles(),
        s.placed_triangles()
    );
    println!(
        "bytes       flattened {flat}, instanced {} ({:.1} % of flattened)",
        two.bytes(),
        100.0 * two.bytes() as f64 / flat.max(1) as f64
    );
    Ok(())
}

/// GPU bytes of the scene as `GpuScene` and `GpuRenderer` lay it out, split into the BVH, the
/// triangles the kernels test, and the shading attributes — only those the scene has (no
/// normal buffers without normals), since only what the scene requires is uploaded.
fn gpu_bytes(scene: raypack::scene::Scene) -> usize {
    use raypack::bvh::{BvhNode, GpuTriangle};
    use raypack::gpu_render::{GpuMaterial, ShadeTri};
    let pb = common::spinner("building the BVH (default builder)");
    let p = raypack::Prepared::new(scene, &raypack::bvh::build::BuildConfig::balanced());
    pb.finish_and_clear();
    let t = p.tris.len().max(1) as f64;
    let bvh = p.bvh.nodes.len() * size_of::<BvhNode>();
    let tris = p.tris.len() * size_of::<GpuTriangle>();
    let shade = p.tris.len() * size_of::<ShadeTri>()
        + p.scene.materials.len().max(1) * size_of::<GpuMaterial>();
    let normals = p
        .scene
        .normals
        .as_ref()
        .map_or(0, |n| p.scene.indices.len() * 12 + n.len() * 16);
    let per = |b: usize| b as f64 / t;
    println!(
        "GPU bytes   trace: BVH {bvh} ({:.1} B/tri) + triangles {tris} ({:.1} B/tri) = {:.1} B/tri",
        per(bvh),
        per(tris),
        per(bvh + tris)
    );
    let indexed = p.tris.len() * 16 + p.scene.positions.len() * 12;
    println!(
        "            compact (bench --indexed): BVH + indices {} + vertices {} = {:.1} B/tri",
        p.tris.len() * 16,
        p.scene.positions.len() * 12,
        per(bvh + indexed)
    );
    println!(
        "            shading: per-triangle normal+material {shade} ({:.1} B/tri), vertex normals {normals}{}",
        per(shade),
        if p.scene.normals.is_none() {
            " (none: flat shading)"
        } else {
            ""
        }
    );
    bvh + tris
}
