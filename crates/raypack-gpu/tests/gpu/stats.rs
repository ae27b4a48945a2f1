//! The counting kernels: `single`'s per-ray counters equal the CPU reference's
//! (`traverse::intersect_per_ray`) ray for ray, closest-hit and any-hit, and counting changes
//! no answer; every other kernel's counting variant runs and gives the same hits.

use raypack_bvh::traverse::{self, TraceOptions};
use raypack_bvh::{Hit, RayStats};
use raypack_gpu::{CountedAnswers, GpuScene, Kernel, Query, TraceConfig, Tracer};
use raypack_testkit::gpu::gpu;

use crate::compare::configs;
use crate::scenes::scenes;

fn first_differences(cpu: &[RayStats], gpu: &[RayStats]) -> Vec<String> {
    cpu.iter()
        .zip(gpu)
        .enumerate()
        .filter(|(_, (c, g))| c != g)
        .take(5)
        .map(|(i, (c, g))| format!("ray {i}: cpu {c:?}, gpu {g:?}"))
        .collect()
}

#[test]
fn single_counts_equal_the_cpu_reference_ray_for_ray() {
    let Some((ctx, _serial)) = gpu() else { return };
    // The exact precisions: in standard, fused multiply-adds may move a box test by an ulp.
    for opts in [TraceOptions::watertight(), TraceOptions::robust()] {
        for s in &scenes()[1..] {
            let scene = GpuScene::new(ctx, &s.bvh, &s.gpu_tris).expect("upload");
            let tracer =
                Tracer::new(ctx, TraceConfig::default().with_options(opts)).expect("tracer");
            for (query, any) in [(Query::Closest, false), (Query::Any, true)] {
                let (cpu_hits, cpu) =
                    traverse::intersect_per_ray(&s.bvh, &s.tris, &s.rays, &opts, any);
                let (answers, counted) = tracer
                    .trace_counted(&scene, &s.rays, query)
                    .expect("counted trace");
                let diff = first_differences(&cpu, &counted);
                assert!(
                    diff.is_empty(),
                    "{} {query:?} {opts:?}: {} of {} rays count differently, first: {diff:#?}",
                    s.name,
                    cpu.iter().zip(&counted).filter(|(c, g)| c != g).count(),
                    s.rays.len()
                );
                assert!(counted.iter().any(|c| c.max_stack > 1 && c.tris > 0));
                if let CountedAnswers::Hits(h) = answers {
                    let plain: Vec<Hit> = tracer.intersect(&scene, &s.rays).expect("intersect");
                    assert_eq!(h, plain, "{}: counting changed the hits", s.name);
                    let cpu_prims: Vec<u32> = cpu_hits.iter().map(|h| h.prim).collect();
                    assert_eq!(h.iter().map(|h| h.prim).collect::<Vec<_>>(), cpu_prims);
                }
            }
        }
    }
}

#[test]
fn every_kernel_counts_without_changing_its_hits() {
    let Some((ctx, _serial)) = gpu() else { return };
    let s = &scenes()[2];
    let scene = GpuScene::new(ctx, &s.bvh, &s.gpu_tris).expect("upload");
    let (_, cpu) =
        traverse::intersect_per_ray(&s.bvh, &s.tris, &s.rays, &TraceOptions::default(), false);
    let cpu_tris: u64 = cpu.iter().map(|c| u64::from(c.tris)).sum();
    for cfg in configs(ctx)
        .into_iter()
        .filter(|c| c.kernel != Kernel::Wide)
    {
        let tracer = Tracer::new(ctx, cfg).expect("tracer");
        let (answers, counted) = tracer
            .trace_counted(&scene, &s.rays, Query::Closest)
            .expect("counted");
        let CountedAnswers::Hits(h) = answers else {
            panic!("closest-hit answers")
        };
        assert_eq!(
            h,
            tracer.intersect(&scene, &s.rays).expect("intersect"),
            "{cfg:?}"
        );
        // Packets test boxes and triangles for their own rays only, like the single-ray loop:
        // the same order of work, within a factor of a few.
        let tris: u64 = counted.iter().map(|c| u64::from(c.tris)).sum();
        let nodes: u64 = counted.iter().map(|c| u64::from(c.nodes)).sum();
        assert!(nodes > 0 && tris > 0, "{cfg:?}: nothing counted");
        assert!(
            tris >= cpu_tris / 4 && tris <= cpu_tris * 4,
            "{cfg:?}: {tris} triangle tests against the reference's {cpu_tris}"
        );
    }
}
