//! InstancedAccel on the GPU (lavapipe in CI) against the flattened scene: the same instance
//! and primitive for every primary, shadow and diffuse ray except at edges, `t` within 1e-5,
//! in the standard and robust precisions, closest and any hits; moving instances re-uploads
//! the top level only and still agrees; the top level split across bindings; the CPU backend
//! answers as the CPU reference.

use glam::{Mat4, Vec3};
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::tlas::{Blas, InstancedBvh, Transform3x4, compare_flattened};
use raypack_bvh::traverse::{self, TraceOptions, intersect_instances};
use raypack_gpu::{InstancedAccel, InstancedDesc, SceneOptions};
use raypack_testkit::instances::{
    bunnies_and_spheres, from_scene, scattered, secondary_rays, shared_instanced,
};
use raypack_testkit::{Rng, camera_rays, icosphere};

/// `accel` (on the GPU) against the flattened scene and against the CPU's two-level answers.
fn check(
    what: &str,
    accel: &InstancedAccel,
    flat: &[[Vec3; 3]],
    flat_of: &dyn Fn(u32, u32) -> u32,
    size: usize,
) {
    let bvh = build_triangles(flat, &BuildConfig::default());
    let b = bvh.bounds();
    let opts = accel.options();
    let primary = camera_rays(b, size, size);
    let hits = traverse::intersect(&bvh, flat, &primary, &opts);
    let (shadow, diffuse) = secondary_rays(flat, &primary, &hits, b, 9);
    for (kind, rays) in [
        ("primary", &primary),
        ("shadow", &shadow),
        ("diffuse", &diffuse),
    ] {
        let f = traverse::intersect(&bvh, flat, rays, &opts);
        let g = accel.intersect(rays).expect("GPU closest hits");
        let cmp = compare_flattened(rays, &g, &f, flat, flat_of);
        println!("{what} {kind} {opts:?}: {cmp}");
        assert!(cmp.is_equal(), "{what} {kind} {opts:?}: {cmp}");
        assert!(kind != "primary" || cmp.hits > 0, "{what}: nothing hit");
        let occ = accel.occluded(rays).expect("GPU any hits");
        let bad: Vec<usize> = (0..rays.len())
            .filter(|&k| occ[k] != g[k].is_hit())
            .collect();
        assert!(
            bad.is_empty(),
            "{what} {kind}: any-hit differs from closest on rays {bad:?}"
        );
    }
    accel.finish().expect("no kernel error");
}

fn desc(options: TraceOptions) -> InstancedDesc {
    InstancedDesc {
        options,
        ..InstancedDesc::default()
    }
}

#[test]
fn generated_instances_equal_the_flattened_scene_and_move() {
    let Some((ctx, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    let scene = bunnies_and_spheres(12, 4);
    for opts in [TraceOptions::standard(), TraceOptions::robust()] {
        let mut accel =
            InstancedAccel::with_bvh(Some(ctx), scene.clone(), &desc(opts)).expect("upload");
        let (flat, first) = accel.bvh().flatten();
        let of = |i: u32, p: u32| first[i as usize] + p;
        check("generated", &accel, &flat, &of, 64);
        // Move every instance; refit, then rebuild, the top level.
        let mut rng = Rng::new(8);
        let moved: Vec<Transform3x4> = accel
            .bvh()
            .instances()
            .iter()
            .map(|i| {
                let step = Mat4::from_translation(rng.vec3(-0.2, 0.2))
                    * Mat4::from_rotation_x(rng.range(-0.5, 0.5));
                Transform3x4::from_mat4(&(step * i.transform.to_mat4()))
            })
            .collect();
        for rebuild in [false, true] {
            accel.set_transforms(&moved, rebuild).expect("update");
            let (flat, first) = accel.bvh().flatten();
            let of = |i: u32, p: u32| first[i as usize] + p;
            check(
                if rebuild { "rebuilt" } else { "refitted" },
                &accel,
                &flat,
                &of,
                48,
            );
        }
    }
}

#[test]
fn shared_scenes_that_reuse_meshes_equal_their_flattening() {
    let Some((ctx, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    for (rel, size) in [
        ("2cylinder_engine/2CylinderEngine.glb", 64),
        ("cesium_milk_truck/CesiumMilkTruck.gltf", 48),
    ] {
        let (s, flat) = shared_instanced(rel);
        let scene = from_scene(&s, &BuildConfig::default());
        let of = |i: u32, p: u32| s.flat_prim(i as usize, p);
        for opts in [TraceOptions::standard(), TraceOptions::robust()] {
            let accel =
                InstancedAccel::with_bvh(Some(ctx), scene.clone(), &desc(opts)).expect("upload");
            check(rel, &accel, &flat, &of, size);
        }
    }
}

#[test]
fn a_top_level_split_across_bindings_updates_in_place() {
    let Some((ctx, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    let cfg = BuildConfig::default();
    let scene: InstancedBvh = scattered(vec![Blas::new(icosphere(1), &cfg)], 300, 6);
    let d = InstancedDesc {
        scene: SceneOptions {
            max_chunk_bytes: Some(32 * 384),
            ..SceneOptions::default()
        },
        ..InstancedDesc::default()
    };
    let mut accel = InstancedAccel::with_bvh(Some(ctx), scene, &d).expect("upload");
    assert!(
        accel.gpu_scene().expect("on the GPU").chunks().0 > 1,
        "nodes in one chunk"
    );
    let moved: Vec<Transform3x4> = accel
        .bvh()
        .instances()
        .iter()
        .map(|i| {
            Transform3x4::from_mat4(&(Mat4::from_translation(Vec3::X) * i.transform.to_mat4()))
        })
        .collect();
    accel.set_transforms(&moved, true).expect("update");
    let (flat, first) = accel.bvh().flatten();
    let of = |i: u32, p: u32| first[i as usize] + p;
    check("split", &accel, &flat, &of, 48);
    // The CPU backend is the CPU reference.
    let cpu = InstancedAccel::with_bvh(None, accel.bvh().clone(), &d).expect("cpu");
    let rays = camera_rays(raypack_testkit::bounds(&flat), 32, 32);
    assert_eq!(
        cpu.intersect(&rays).expect("cpu"),
        intersect_instances(accel.bvh(), &rays, &TraceOptions::default())
    );
    assert!(cpu.gpu_scene().is_none() && cpu.finish().is_ok());
}
