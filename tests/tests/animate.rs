//! Dynamic scenes on the GPU: after a refit and after a rebuild, hits traced by the
//! GPU on the *updated* `GpuScene` equal the CPU reference on the same tree at the first, a
//! middle and the last frame of cesium_man; a stale (never updated) GPU scene does not, so the
//! update is what makes them agree. Also: a rebuilt tree that outgrows the buffers recreates
//! them; `GpuRenderer::update` renders exactly what a fresh renderer renders; the frame loop
//! reports one timing per frame. A missing adapter fails unless `RAYPACK_GPU_TESTS=off`.

use glam::Vec3;
use raypack::animate::{AnimateOptions, animate};
use raypack::bvh::build::{BuildConfig, build_triangles};
use raypack::bvh::compare::compare_hits;
use raypack::bvh::refit::{BvhUpdater, UpdateKind, UpdatePolicy, triangle_boxes};
use raypack::bvh::traverse::{self, TraceOptions};
use raypack::bvh::{Bvh, Ray};
use raypack::gpu::{GpuScene, Reduction, SceneUpdate, TraceConfig, Tracer};
use raypack::scene::AnimatedScene;
use raypack::{CameraOverrides, GpuRenderer, PinholeCamera, Prepared, RenderOptions, Shading};
use raypack_testkit::gpu::context;
use raypack_testkit::shared_dir;

fn cesium_man() -> AnimatedScene {
    let path = shared_dir().join("scenes/cesium_man/CesiumMan.gltf");
    AnimatedScene::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Camera rays over the frame-0 bounds (fixed camera) plus one ray from the camera through
/// every 7th triangle's centroid of the current pose: the moved geometry is certainly hit.
fn rays(cam: &PinholeCamera, tris: &[[Vec3; 3]]) -> Vec<Ray> {
    let mut rays = cam.rays(48, 48);
    rays.extend(tris.iter().step_by(7).map(|t| {
        let c = (t[0] + t[1] + t[2]) / 3.0;
        Ray::infinite(cam.eye, (c - cam.eye).normalize())
    }));
    rays
}

fn check_frame(
    what: &str,
    tracer: &Tracer,
    scene: &GpuScene,
    bvh: &Bvh,
    tris: &[[Vec3; 3]],
    rays: &[Ray],
) -> usize {
    let cpu = traverse::intersect(bvh, tris, rays, &TraceOptions::default());
    let gpu = tracer.intersect(scene, rays).expect("GPU intersect");
    let cmp = compare_hits(rays, &gpu, &cpu, tris);
    assert!(
        cmp.hits_b > rays.len() / 8,
        "{what}: only {} of {} rays hit on the CPU; the test rays miss the model",
        cmp.hits_b,
        rays.len()
    );
    cmp.mismatches
}

#[test]
fn gpu_hits_after_refit_and_rebuild_equal_cpu_reference() {
    let Some(ctx) = context() else { return };
    let anim = cesium_man();
    let (index, _, duration) = anim.animations()[0];
    assert!(duration > 0.0, "cesium_man's animation has no duration");
    let config = BuildConfig::balanced();
    let build = |t: &[[Vec3; 3]]| build_triangles(t, &config);

    let mut posed = anim.scene();
    anim.pose_at(index, 0.0, &mut posed);
    let tris0 = posed.triangles();
    let cam = PinholeCamera::for_scene(&posed, &CameraOverrides::default());

    for (policy, kernel) in [
        (UpdatePolicy::Refit, TraceConfig::default()),
        (UpdatePolicy::Rebuild, TraceConfig::default()),
        (
            UpdatePolicy::Refit,
            TraceConfig::packet(Reduction::Workgroup, 64),
        ),
    ] {
        let tracer = Tracer::new(ctx, kernel).expect("tracer");
        let mut updater = BvhUpdater::new(policy, &tris0, build);
        let mut scene =
            GpuScene::new(ctx, updater.bvh(), &updater.bvh().gpu_triangles(&tris0)).expect("scene");
        let stale =
            GpuScene::new(ctx, updater.bvh(), &updater.bvh().gpu_triangles(&tris0)).expect("scene");
        for t in [0.0, 0.5 * duration, duration] {
            let what = format!("{policy:?} {:?} t={t}", kernel.kernel);
            anim.pose_at(index, t, &mut posed);
            let tris = posed.triangles();
            let kind = updater.update(&tris, build);
            let expect_kind = match policy {
                UpdatePolicy::Refit => UpdateKind::Refit,
                _ => UpdateKind::Rebuilt,
            };
            assert_eq!(kind, expect_kind, "{what}");
            let bvh = updater.bvh();
            bvh.validate(&triangle_boxes(&tris))
                .unwrap_or_else(|e| panic!("{what}: invalid tree: {e}"));
            let up = scene
                .update(ctx, bvh, &bvh.gpu_triangles(&tris))
                .expect("GPU scene update");
            if policy == UpdatePolicy::Refit {
                assert_eq!(
                    up,
                    SceneUpdate::InPlace,
                    "{what}: a refit must update in place"
                );
            }
            assert_eq!(scene.node_count() as usize, bvh.nodes.len(), "{what}");
            let rays = rays(&cam, &tris);
            let bad = check_frame(&what, &tracer, &scene, bvh, &tris, &rays);
            assert_eq!(
                bad, 0,
                "{what}: {bad} GPU hits differ from the CPU reference"
            );
            if t == 0.5 * duration {
                // The frame-0 upload answers for frame 0's pose: the update is what matters.
                // (Only mid-animation: cesium_man's last keyframe repeats its first pose.)
                let cpu = traverse::intersect(bvh, &tris, &rays, &TraceOptions::default());
                let old = tracer.intersect(&stale, &rays).expect("GPU intersect");
                let cmp = compare_hits(&rays, &old, &cpu, &tris);
                assert!(
                    cmp.mismatches > 0,
                    "{what}: the stale GPU scene agrees with the new pose; the animation did not move anything"
                );
            }
        }
    }
}

#[test]
fn a_tree_that_outgrows_the_buffers_recreates_them() {
    let Some(ctx) = context() else { return };
    let anim = cesium_man();
    let mut posed = anim.scene();
    anim.pose_at(0, 0.0, &mut posed);
    let tris = posed.triangles();
    // Few nodes first (leaves of up to 16), then a tree with single-triangle leaves.
    let coarse = build_triangles(
        &tris,
        &BuildConfig {
            max_leaf_size: 16,
            min_leaf_size: 16,
            ..BuildConfig::balanced()
        },
    );
    let fine = build_triangles(
        &tris,
        &BuildConfig {
            max_leaf_size: 1,
            min_leaf_size: 1,
            ..BuildConfig::balanced()
        },
    );
    assert!(
        fine.nodes.len() > coarse.nodes.len(),
        "leaf size 1 should need more nodes ({} vs {})",
        fine.nodes.len(),
        coarse.nodes.len()
    );
    let mut scene = GpuScene::new(ctx, &coarse, &coarse.gpu_triangles(&tris)).expect("scene");
    let up = scene
        .update(ctx, &fine, &fine.gpu_triangles(&tris))
        .expect("update");
    assert_eq!(up, SceneUpdate::Recreated);
    assert!(scene.capacity().0 >= fine.nodes.len());
    let tracer = Tracer::new(ctx, TraceConfig::default()).expect("tracer");
    let cam = PinholeCamera::for_scene(&posed, &CameraOverrides::default());
    let rays = rays(&cam, &tris);
    let bad = check_frame("recreated", &tracer, &scene, &fine, &tris, &rays);
    assert_eq!(
        bad, 0,
        "after recreation: {bad} GPU hits differ from the CPU"
    );
    // And back to the smaller tree: in place (capacity suffices), still exact.
    let up = scene
        .update(ctx, &coarse, &coarse.gpu_triangles(&tris))
        .expect("update");
    assert_eq!(up, SceneUpdate::InPlace);
    let bad = check_frame("shrunk", &tracer, &scene, &coarse, &tris, &rays);
    assert_eq!(
        bad, 0,
        "after shrinking in place: {bad} GPU hits differ from the CPU"
    );
}

#[test]
fn renderer_update_renders_what_a_fresh_renderer_renders() {
    let Some(ctx) = context() else { return };
    let anim = cesium_man();
    let config = BuildConfig::balanced();
    let mut p = Prepared::new(anim.scene(), &config);
    let mut r = GpuRenderer::new(
        ctx,
        &p,
        raypack::gpu::Kernel::Single,
        TraceOptions::default(),
    )
    .expect("renderer");
    let opts = RenderOptions {
        width: 40,
        height: 40,
        shading: Shading::Lambert,
        ..Default::default()
    };
    let before = r.render(&p, &opts).expect("render");
    anim.pose_at(0, 0.6 * anim.duration(0), &mut p.scene);
    p.tris = p.scene.triangles();
    p.bvh.refit(&p.tris);
    r.update(&p).expect("renderer update");
    let updated = r.render(&p, &opts).expect("render");
    let fresh = GpuRenderer::new(
        ctx,
        &p,
        raypack::gpu::Kernel::Single,
        TraceOptions::default(),
    )
    .expect("renderer")
    .render(&p, &opts)
    .expect("render");
    assert_eq!(
        updated.color, fresh.color,
        "updated vs fresh renderer: colours"
    );
    assert_eq!(
        updated.normal, fresh.normal,
        "updated vs fresh renderer: normals"
    );
    assert_ne!(
        before.color, updated.color,
        "the pose change did not change the image"
    );
}

#[test]
fn frame_loop_times_every_frame() {
    let Some(ctx) = context() else { return };
    let anim = cesium_man();
    for policy in [
        UpdatePolicy::Refit,
        UpdatePolicy::Rebuild,
        UpdatePolicy::AUTO,
    ] {
        let opts = AnimateOptions {
            frames: 3,
            fps: 4.0,
            policy,
            render: RenderOptions {
                width: 24,
                height: 24,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut seen = Vec::new();
        let frames = animate(&anim, &opts, Some(ctx), |i, img| {
            assert_eq!((img.width, img.height), (24, 24));
            seen.push(i);
            Ok(())
        })
        .expect("animate");
        assert_eq!(seen, [0, 1, 2]);
        assert_eq!(frames.len(), 3);
        for f in &frames {
            assert!(f.sah_cost.is_finite() && f.sah_cost > 0.0, "{f:?}");
            assert!(f.trace_shade_ms > 0.0 && f.total_ms() >= f.trace_shade_ms);
            if policy == UpdatePolicy::Rebuild {
                assert_eq!(f.kind, UpdateKind::Rebuilt);
            } else if policy == UpdatePolicy::Refit {
                assert_eq!(f.kind, UpdateKind::Refit);
            }
        }
        // The CPU path gives the same number of frames (no upload).
        let cpu = animate(&anim, &opts, None, |_, _| Ok(())).expect("animate on the CPU");
        assert!(cpu.iter().all(|f| f.upload_ms == 0.0) && cpu.len() == 3);
    }
    let bad = AnimateOptions {
        animation: 99,
        ..Default::default()
    };
    assert!(animate(&anim, &bad, None, |_, _| Ok(())).is_err());
}

/// The frame loop's parallel helpers equal their serial references: `gather_triangles` is
/// `Scene::triangles`, `sah_cost_par` is `Bvh::sah_cost_default` (to f32 rounding of a sum in
/// another order), after a build and after a refit to another pose.
#[test]
fn parallel_gather_and_sah_match_the_serial_ones() {
    use raypack::animate::{gather_triangles, sah_cost_par};
    let anim = cesium_man();
    let mut scene = anim.scene();
    let mut tris = vec![[Vec3::ZERO; 3]; 3]; // stale contents must be replaced
    gather_triangles(&scene, &mut tris);
    assert_eq!(tris, scene.triangles());
    let mut bvh = build_triangles(&tris, &BuildConfig::balanced());
    bvh.validate(&triangle_boxes(&tris)).expect("valid tree");
    let close = |a: f32, b: f32| (a - b).abs() <= 1e-5 * b.abs().max(1.0);
    let (par, ser) = (sah_cost_par(&bvh), bvh.sah_cost_default());
    assert!(close(par, ser), "after build: {par} vs {ser}");
    anim.pose_at(0, 0.6 * anim.duration(0), &mut scene);
    gather_triangles(&scene, &mut tris);
    assert_eq!(tris, scene.triangles());
    bvh.refit_par(&tris);
    let (par, ser) = (sah_cost_par(&bvh), bvh.sah_cost_default());
    assert!(close(par, ser), "after refit: {par} vs {ser}");
}

/// `read_back: false` renders every frame (trace_shade timed) but never calls the sink;
/// `async_rebuild` with auto:0 swaps background-built trees in (a slow sink leaves the small
/// build ample time) and every frame stays timed.
#[test]
fn frame_loop_without_read_back_and_with_async_rebuild() {
    let anim = cesium_man();
    let render = RenderOptions {
        width: 16,
        height: 16,
        ..Default::default()
    };
    let ctx = context();
    let opts = AnimateOptions {
        frames: 3,
        fps: 4.0,
        render: render.clone(),
        read_back: false,
        ..Default::default()
    };
    let frames = animate(&anim, &opts, ctx, |i, _| {
        panic!("sink called for frame {i} without read-back")
    })
    .expect("animate without read-back");
    assert_eq!(frames.len(), 3);
    assert!(
        frames
            .iter()
            .all(|f| f.write_ms == 0.0 && f.trace_shade_ms > 0.0),
        "{frames:?}"
    );

    let opts = AnimateOptions {
        frames: 8,
        fps: 6.0,
        policy: UpdatePolicy::Auto { threshold: 0.0 },
        async_rebuild: true,
        render,
        ..Default::default()
    };
    let frames = animate(&anim, &opts, None, |_, _| {
        std::thread::sleep(std::time::Duration::from_millis(150));
        Ok(())
    })
    .expect("animate with async rebuilds");
    assert_eq!(frames.len(), 8);
    assert!(
        frames
            .iter()
            .all(|f| f.sah_cost.is_finite() && f.sah_cost > 0.0)
    );
    assert!(
        frames.iter().any(|f| f.kind == UpdateKind::Rebuilt),
        "no background rebuild was swapped in: {:?}",
        frames
            .iter()
            .map(|f| (f.kind, f.sah_cost))
            .collect::<Vec<_>>()
    );
}
