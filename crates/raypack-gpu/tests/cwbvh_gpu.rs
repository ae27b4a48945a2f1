//! The compressed wide BVH on the GPU (`trace_cwbvh`) against its CPU reference on the bunny:
//! closest and any hits in standard, watertight and robust (watertight and robust: every hit
//! bit-identical), 48-byte and indexed triangles, the counting variant ray for ray, and a
//! CWBVH scene refused by the binary kernels and their updates, and updated in place by its own.

use raypack_bvh::compare::compare_hits;
use raypack_bvh::traverse::{TraceOptions, intersect_cwbvh_per_ray};
use raypack_bvh::{BuildConfig, CwBvh, Hit, build_triangles};
use raypack_gpu::{
    CountedAnswers, GpuContext, GpuError, GpuScene, Kernel, Query, SceneOptions, SceneSource,
    SceneUpdate, TraceConfig, Tracer,
};
use raypack_testkit::gpu::gpu;
use raypack_testkit::{Rng, bounds, camera_rays, random_rays};

#[test]
fn cwbvh_kernel_matches_its_cpu_reference() {
    let Some((ctx, _guard)) = gpu() else { return };
    let tris = raypack_testkit::bunny();
    let bvh = build_triangles(&tris, &BuildConfig::balanced());
    let cw = CwBvh::from_binary(&bvh, &tris);
    let b = bounds(&tris);
    let mut rays = camera_rays(b, 48, 48);
    rays.extend(random_rays(b, 3000, &mut Rng::new(21)));
    let opts = SceneOptions::default();
    let soup = GpuScene::new_cwbvh(ctx, &cw, &cw.gpu_triangles(&tris), &opts).expect("upload");
    assert!(soup.is_cwbvh());
    let positions: Vec<[f32; 3]> = tris.iter().flatten().map(|v| v.to_array()).collect();
    let indices: Vec<[u32; 3]> = (0..tris.len() as u32)
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();
    let indexed =
        GpuScene::new_cwbvh_indexed(ctx, &cw, &positions, &indices, &opts).expect("upload");
    for precision in [
        TraceOptions::standard(),
        TraceOptions::watertight(),
        TraceOptions::robust(),
    ] {
        let (cpu, cpu_stats) = intersect_cwbvh_per_ray(&cw, &tris, &rays, &precision, false);
        let (cpu_any, _) = intersect_cwbvh_per_ray(&cw, &tris, &rays, &precision, true);
        let config = TraceConfig::for_kernel(Kernel::Cwbvh, ctx).with_options(precision);
        let tracer = Tracer::new(ctx, config).expect("tracer");
        for scene in [&soup, &indexed] {
            let gpu_hits = tracer.intersect(scene, &rays).expect("trace");
            let c = compare_hits(&rays, &gpu_hits, &cpu, &tris);
            assert!(
                c.hits_a > rays.len() / 5,
                "{precision:?}: {} hits",
                c.hits_a
            );
            if precision == TraceOptions::standard() {
                // fma slabs on the GPU: rounding may differ on a grazing ray.
                assert!(c.mismatches <= 2, "{precision:?}: {:?}", c.first_mismatches);
            } else {
                let bits = |h: &Hit| (h.prim, h.t.to_bits(), h.u.to_bits(), h.v.to_bits());
                let differ = gpu_hits
                    .iter()
                    .zip(&cpu)
                    .filter(|(a, b)| bits(a) != bits(b))
                    .count();
                assert_eq!(differ, 0, "{precision:?}: {:?}", c.first_mismatches);
            }
            let bitset = tracer.occluded(scene, &rays).expect("occluded");
            let occluded = (0..rays.len())
                .filter(|&i| (bitset[i / 32] >> (i % 32)) & 1 == 1)
                .count();
            let expected = cpu_any.iter().filter(|h| h.is_hit()).count();
            assert!(occluded.abs_diff(expected) <= 2, "{precision:?}: any hits");
        }
        if precision.is_robust() {
            let (answers, stats) = tracer
                .trace_counted(&soup, &rays, Query::Closest)
                .expect("counted");
            let CountedAnswers::Hits(h) = answers else {
                panic!("closest-hit answers expected")
            };
            assert_eq!(h.len(), rays.len());
            assert_eq!(
                stats, cpu_stats,
                "the counting kernel counts as the CPU does"
            );
        }
    }
    // The binary kernel refuses a CWBVH scene, and the cwbvh kernel a binary one.
    let single = Tracer::new(ctx, TraceConfig::default()).expect("tracer");
    assert!(matches!(
        single.intersect(&soup, &rays[..4]),
        Err(GpuError::InvalidConfig { .. })
    ));
    let binary = GpuScene::new(ctx, &bvh, &bvh.gpu_triangles(&tris)).expect("upload");
    let cwt = Tracer::new(ctx, TraceConfig::for_kernel(Kernel::Cwbvh, ctx)).expect("tracer");
    assert!(matches!(
        cwt.intersect(&binary, &rays[..4]),
        Err(GpuError::InvalidConfig { .. })
    ));
    // A CWBVH scene takes only its own updates, and a corrupt update leaves it as it was.
    let mut up = GpuScene::new_cwbvh(ctx, &cw, &cw.gpu_triangles(&tris), &opts).expect("upload");
    let e = up
        .update(ctx, &bvh, &bvh.gpu_triangles(&tris))
        .expect_err("a 48-byte update of a CWBVH scene");
    assert!(e.to_string().contains("the scene is a CWBVH scene"), "{e}");
    let indexed_source = SceneSource::CwbvhIndexed {
        cw: &cw,
        positions: &positions,
        indices: &indices,
    };
    assert!(up.update_from(ctx, indexed_source).is_err());
    let mut bad = cw.clone();
    bad.nodes[0].child_base = bad.nodes.len() as u32;
    let bad_tris = cw.gpu_triangles(&tris);
    let corrupt = SceneSource::Cwbvh {
        cw: &bad,
        tris: &bad_tris,
    };
    assert!(matches!(
        up.update_from(ctx, corrupt),
        Err(GpuError::CorruptBvh { .. })
    ));
    let same = SceneSource::Cwbvh {
        cw: &cw,
        tris: &bad_tris,
    };
    assert_eq!(
        up.update_from(ctx, same).expect("update"),
        SceneUpdate::InPlace
    );
    // The same topology again skips the walk; another one is checked again.
    assert_eq!(
        up.update_from(ctx, same).expect("update"),
        SceneUpdate::InPlace
    );
    assert!(matches!(
        up.update_from(ctx, corrupt),
        Err(GpuError::CorruptBvh { .. })
    ));
    assert_eq!(
        bits_of(&cw_hits(ctx, &up, &rays)),
        bits_of(&cw_hits(ctx, &soup, &rays)),
        "an in-place update traces as the upload it repeats"
    );
    // A corrupt tree is an upload error.

    bad.nodes[0].child_base = bad.nodes.len() as u32;
    assert!(matches!(
        GpuScene::new_cwbvh(ctx, &bad, &cw.gpu_triangles(&tris), &opts),
        Err(GpuError::CorruptBvh { .. })
    ));
}

fn cw_hits(ctx: &GpuContext, scene: &GpuScene, rays: &[raypack_bvh::Ray]) -> Vec<Hit> {
    let t = Tracer::new(ctx, TraceConfig::for_kernel(Kernel::Cwbvh, ctx)).expect("tracer");
    t.intersect(scene, rays).expect("trace")
}

fn bits_of(hits: &[Hit]) -> Vec<(u32, u32)> {
    hits.iter().map(|h| (h.prim, h.t.to_bits())).collect()
}
