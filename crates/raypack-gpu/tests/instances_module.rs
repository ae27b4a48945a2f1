//! InstancedAccel::wgsl_module in a caller's kernel (lavapipe in CI): `rp_intersect_instance`,
//! `rp_intersect` and `rp_occluded` give the batch API's answers bit for bit, for generated
//! instances and 2CylinderEngine, in the standard and robust precisions, with the arrays split
//! across bindings, and after the instances move (refit: the module stays current); with the
//! filter hook, the caller's `rp_filter_instance` decides hits as a filter on the flattened
//! scene does on the CPU.

use glam::{Mat4, Vec3};
use raypack_bvh::build::BuildConfig;
use raypack_bvh::tlas::{InstanceHit, InstancedBvh, Transform3x4, compare_flattened};
use raypack_bvh::traverse::{AnyHit, TraceOptions, intersect_filtered};
use raypack_bvh::{Hit, Ray};
use raypack_gpu::{
    GpuContext, InstancedAccel, InstancedDesc, InstancedModule, ModuleOptions, SceneOptions,
};
use raypack_testkit::camera_rays;
use raypack_testkit::instances::{
    bunnies_and_spheres, from_scene, secondary_rays, shared_instanced,
};

/// Words the caller's kernel writes per ray: t, prim, u, v, instance, and the closest hit
/// without its instance (t, prim, u, v), then occluded.
const WORDS: u64 = 10;

const KERNEL: &str = "@group(0) @binding(0) var<storage, read> rays_in: array<RpRay>;
@group(0) @binding(1) var<storage, read_write> out: array<u32>;
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&rays_in) { return; }
    let h = rp_intersect_instance(rays_in[i]);
    let p = rp_intersect(rays_in[i]);
    let o = 10u * i;
    out[o] = bitcast<u32>(h.hit.t);
    out[o + 1u] = h.hit.prim;
    out[o + 2u] = bitcast<u32>(h.hit.u);
    out[o + 3u] = bitcast<u32>(h.hit.v);
    out[o + 4u] = h.instance;
    out[o + 5u] = bitcast<u32>(p.t);
    out[o + 6u] = p.prim;
    out[o + 7u] = bitcast<u32>(p.u);
    out[o + 8u] = bitcast<u32>(p.v);
    out[o + 9u] = select(0u, 1u, rp_occluded(rays_in[i]));
}";

/// Runs the caller's kernel over `rays` and returns its words.
fn user_kernel(
    ctx: &GpuContext,
    accel: &InstancedAccel,
    module: &InstancedModule,
    rays: &[Ray],
) -> Vec<u32> {
    user_kernel_with(ctx, accel, module, rays, "")
}

/// [`user_kernel`] with `more` WGSL of the caller's (its hit filter) in the source.
fn user_kernel_with(
    ctx: &GpuContext,
    accel: &InstancedAccel,
    module: &InstancedModule,
    rays: &[Ray],
    more: &str,
) -> Vec<u32> {
    let accel_bg = accel.bind_group(module).expect("accel bind group");
    let source = format!("{more}\n{KERNEL}\n{}", module.source());
    raypack_testkit::gpu::run_user_kernel(
        ctx,
        &source,
        module.group(),
        module.bind_group_layout(),
        &accel_bg,
        rays,
        &[WORDS],
    )
    .remove(0)
}

fn hit_bits(h: &Hit) -> [u32; 4] {
    [h.t.to_bits(), h.prim, h.u.to_bits(), h.v.to_bits()]
}

/// The module's answers against the batch API's, word for word.
fn check(what: &str, ctx: &GpuContext, accel: &InstancedAccel, rays: &[Ray]) {
    let module = accel.wgsl_module().expect("module");
    assert!(module.is_current(accel), "{what}: a fresh module is stale");
    let words = user_kernel(ctx, accel, &module, rays);
    accel.finish().expect("no kernel error");
    let batch: Vec<InstanceHit> = accel.intersect(rays).expect("batch closest");
    let occluded = accel.occluded(rays).expect("batch any");
    let mut hits = 0;
    for (k, (b, occ)) in batch.iter().zip(&occluded).enumerate() {
        let w = &words[k * WORDS as usize..(k + 1) * WORDS as usize];
        let want = hit_bits(&b.hit);
        assert_eq!(w[..4], want, "{what}: ray {k} closest hit");
        assert_eq!(w[4], b.instance, "{what}: ray {k} instance");
        assert_eq!(w[5..9], want, "{what}: ray {k} rp_intersect");
        assert_eq!(w[9] == 1, *occ, "{what}: ray {k} occluded");
        hits += usize::from(b.is_hit());
    }
    assert!(hits > 0, "{what}: nothing hit");
}

/// Camera rays over the flattened scene and diffuse rays from their hits.
fn rays_for(scene: &InstancedBvh) -> Vec<Ray> {
    let (flat, _) = scene.flatten();
    let b = raypack_testkit::bounds(&flat);
    let bvh = raypack_bvh::build::build_triangles(&flat, &BuildConfig::default());
    let mut rays = camera_rays(b, 40, 40);
    let hits = raypack_bvh::traverse::intersect(&bvh, &flat, &rays, &TraceOptions::default());
    let (shadow, diffuse) = secondary_rays(&flat, &rays, &hits, b, 3);
    rays.extend(shadow);
    rays.extend(diffuse);
    rays
}

#[test]
fn the_instanced_module_gives_the_batch_answers_bit_for_bit() {
    let Some((ctx, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    let cfg = BuildConfig::default();
    let generated = bunnies_and_spheres(12, 4);
    let (s, _) = shared_instanced("2cylinder_engine/2CylinderEngine.glb");
    let engine = from_scene(&s, &cfg);
    // (scene, precision, binding chunk, moved after the first check)
    let cases = [
        (
            "generated",
            &generated,
            TraceOptions::standard(),
            Some(1 << 20),
            true,
        ),
        (
            "2CylinderEngine",
            &engine,
            TraceOptions::robust(),
            None,
            false,
        ),
    ];
    for (name, scene, options, chunk, moves) in cases {
        let desc = InstancedDesc {
            options,
            scene: SceneOptions {
                max_chunk_bytes: chunk,
                ..SceneOptions::default()
            },
            ..InstancedDesc::default()
        };
        let mut accel = InstancedAccel::with_bvh(Some(ctx), scene.clone(), &desc).expect("upload");
        if chunk.is_some() {
            assert!(accel.gpu_scene().expect("gpu").chunks().0 > 1, "one chunk");
        }
        let rays = rays_for(scene);
        let what = format!("{name} {options:?} chunk {chunk:?}");
        check(&what, ctx, &accel, &rays);
        if !moves {
            continue;
        }
        // Moved and refitted: the same module layout, the new answers.
        let moved: Vec<Transform3x4> = accel
            .bvh()
            .instances()
            .iter()
            .map(|i| {
                let step = Mat4::from_translation(Vec3::new(0.05, 0.0, -0.03));
                Transform3x4::from_mat4(&(step * i.transform.to_mat4()))
            })
            .collect();
        let module = accel.wgsl_module().expect("module");
        accel.set_transforms(&moved, false).expect("refit");
        assert!(
            module.is_current(&accel),
            "{what}: a refit made the module stale"
        );
        check(&format!("{what}, moved"), ctx, &accel, &rays);
    }
}

#[test]
fn an_instanced_hit_filter_decides_which_hits_count() {
    let Some((ctx, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    let cfg = BuildConfig::default();
    let scene = bunnies_and_spheres(12, 6);
    let rays = rays_for(&scene);
    let options = TraceOptions::default();
    // The CPU's expectation: the flattened scene under the same filter on (instance, prim).
    let (flat, first) = scene.flatten();
    let keep = |instance: u32, prim: u32| !(instance + prim).is_multiple_of(3);
    let flat_keep = |f: u32, _: f32, _: f32| {
        let i = first.partition_point(|&x| x <= f) - 1;
        keep(i as u32, f - first[i])
    };
    let bvh = raypack_bvh::build::build_triangles(&flat, &cfg);
    let want = intersect_filtered(&bvh, &flat, &rays, &options, &flat_keep);
    let want_any = intersect_filtered(&bvh, &flat, &rays, &AnyHit(options), &flat_keep);
    let unfiltered = raypack_bvh::traverse::intersect(&bvh, &flat, &rays, &options);
    let rejected = unfiltered
        .iter()
        .zip(&want)
        .filter(|(a, b)| a.prim != b.prim)
        .count();
    let hit = unfiltered.iter().filter(|h| h.is_hit()).count();
    assert!(
        rejected > hit / 5,
        "the filter must matter: {rejected} of {hit} hits, {} rays",
        rays.len()
    );

    let desc = InstancedDesc {
        options,
        ..InstancedDesc::default()
    };
    let accel = InstancedAccel::with_bvh(Some(ctx), scene, &desc).expect("upload");
    let opts = ModuleOptions {
        filter: true,
        ..ModuleOptions::default()
    };
    let module = accel.wgsl_module_with(&opts).expect("filtered module");
    let filter = "fn rp_filter_instance(instance: u32, prim: u32, u: f32, v: f32) -> bool {
    return (instance + prim) % 3u != 0u;
}";
    let words = user_kernel_with(ctx, &accel, &module, &rays, filter);
    accel.finish().expect("no kernel error");
    let w = |k: usize, j: usize| words[k * WORDS as usize + j];
    let hits: Vec<InstanceHit> = (0..rays.len())
        .map(|k| InstanceHit {
            hit: Hit {
                t: f32::from_bits(w(k, 0)),
                prim: w(k, 1),
                u: f32::from_bits(w(k, 2)),
                v: f32::from_bits(w(k, 3)),
            },
            instance: w(k, 4),
        })
        .collect();
    let cmp = compare_flattened(&rays, &hits, &want, &flat, |i, p| first[i as usize] + p);
    assert!(cmp.is_equal(), "{cmp}");
    let differ = (0..rays.len())
        .filter(|&k| (w(k, 9) == 1) != want_any[k])
        .count();
    assert!(differ <= rays.len() / 200, "{differ} occlusions differ");
}
