//! CesiumMilkTruck animated through top-level updates only (`raypack::animate::AnimInstances`,
//! `animate_instanced`): at every frame the instanced accel, refitted or rebuilt, hits what the
//! flattened posed scene hits (same instance and primitive except at edges, `t` within 1e-5),
//! on the CPU and on lavapipe; the meshes never change while the wheels turn; the frame loop
//! renders every frame through the top level alone; skinned scenes are refused.

use raypack::animate::{AnimInstances, AnimateOptions, animate_instanced};
use raypack::bvh::refit::{UpdateKind, UpdatePolicy};
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::tlas::compare_flattened;
use raypack_bvh::traverse::{TraceOptions, intersect};
use raypack_gpu::InstancedDesc;
use raypack_scene::AnimatedScene;
use raypack_testkit::{bounds, camera_rays, shared_scene};

const TRUCK: &str = "cesium_milk_truck/CesiumMilkTruck.gltf";

#[test]
fn milk_truck_frames_equal_the_flattened_pose_through_top_level_updates() {
    let anim = AnimatedScene::load(shared_scene(TRUCK)).expect("loads");
    let inst = AnimInstances::new(&anim).expect("rigid parts");
    assert!(
        inst.meshes.len() < inst.mesh_of.len(),
        "the wheels' mesh is placed twice: {:?}",
        inst.mesh_of
    );
    let gpu = raypack_testkit::gpu::gpu();
    let mut backends = vec![None];
    backends.extend(gpu.as_ref().map(|(c, _)| Some(*c)));
    for ctx in &backends {
        let backend = if ctx.is_some() { "gpu" } else { "cpu" };
        for opts in [TraceOptions::standard(), TraceOptions::robust()] {
            let desc = InstancedDesc {
                options: opts,
                ..InstancedDesc::default()
            };
            let mut accel = inst.accel(&anim, 0, 0.0, &desc, *ctx).expect("accel");
            let meshes = accel.bvh().meshes.clone();
            let mut scene = anim.scene();
            anim.pose_at(0, 0.0, &mut scene);
            let first = scene.triangles();
            let first_bvh = build_triangles(&first, &BuildConfig::default());
            let mut moved_somewhere = false;
            for (k, t) in [0.0f32, 0.35, 0.7, 1.05].into_iter().enumerate() {
                accel
                    .set_transforms(&inst.transforms(&anim, 0, t), k % 2 == 1)
                    .expect("top-level update");
                anim.pose_at(0, t, &mut scene);
                let flat = scene.triangles();
                let bvh = build_triangles(&flat, &BuildConfig::default());
                let rays = camera_rays(bounds(&flat), 48, 48);
                let f = intersect(&bvh, &flat, &rays, &opts);
                let g = accel.intersect(&rays).expect("instanced hits");
                let of = |i: u32, p: u32| inst.flat_prim(i, p);
                let cmp = compare_flattened(&rays, &g, &f, &flat, of);
                println!("{backend} t={t} {opts:?}: {cmp}");
                assert!(cmp.is_equal(), "{backend} t={t} {opts:?}: {cmp}");
                assert!(cmp.hits > 100, "{backend} t={t}: the truck is not in view");
                assert!(accel.bvh().meshes == meshes, "a mesh changed at t={t}");
                // The frame-0 pose answers these rays differently: the top level really moved.
                let stale = intersect(&first_bvh, &first, &rays, &opts);
                moved_somewhere |= stale
                    .iter()
                    .zip(&f)
                    .any(|(a, b)| a.prim != b.prim || a.t != b.t);
            }
            assert!(moved_somewhere, "{backend}: the wheels never moved a hit");
            accel.finish().expect("no kernel error");
        }
    }
}

#[test]
fn the_instanced_frame_loop_updates_only_the_top_level() {
    let anim = AnimatedScene::load(shared_scene(TRUCK)).expect("loads");
    let gpu = raypack_testkit::gpu::gpu();
    for policy in [UpdatePolicy::Refit, UpdatePolicy::Rebuild] {
        let mut opts = AnimateOptions {
            frames: 3,
            policy,
            ..AnimateOptions::default()
        };
        opts.render.width = 32;
        opts.render.height = 32;
        let mut images = Vec::new();
        let timings = animate_instanced(&anim, &opts, gpu.as_ref().map(|(c, _)| *c), |i, im| {
            images.push((i, im.clone()));
            Ok(())
        })
        .expect("animates");
        assert_eq!(timings.len(), 3);
        let want = match policy {
            UpdatePolicy::Rebuild => UpdateKind::Rebuilt,
            _ => UpdateKind::Refit,
        };
        assert!(timings.iter().all(|t| t.kind == want), "{timings:?}");
        assert_eq!(images.len(), 3);
        for (i, im) in &images {
            let hit = im.depth.iter().filter(|d| d.is_finite()).count();
            assert!(hit > 100, "frame {i}: {hit} pixels hit");
        }
    }
    let skinned = AnimatedScene::load(shared_scene("cesium_man/CesiumMan.gltf")).expect("loads");
    let e = AnimInstances::new(&skinned).expect_err("a skinned scene is refused");
    assert!(e.to_string().contains("skinned"), "{e}");
}
