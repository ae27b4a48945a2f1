//! The configurations under test and the comparisons with the CPU reference: closest hits,
//! occlusion bits, and bit-identity between two GPU paths.

use glam::Vec3;
use raypack_bvh::compare::{Agreement, classify, compare_hits};
use raypack_bvh::traverse::{self, TraceOptions, TriangleTest};
use raypack_bvh::{Hit, Ray};
use raypack_gpu::{GpuContext, GpuScene, Kernel, Reduction, TraceConfig, Tracer};
use raypack_testkit::gpu::gpu;

use crate::scenes::TestScene;

/// Every kernel and path the binary-tree tests run: each kernel, with and without wgpu's
/// runtime checks, and wgpu's shader path next to raypack's own SPIR-V (the default where the
/// device takes SPIR-V as it is).
pub fn configs(ctx: &GpuContext) -> Vec<TraceConfig> {
    let wgpu_path = |c: TraceConfig| TraceConfig {
        uninit_stack: false,
        ..c
    };
    let mut c = vec![
        TraceConfig::for_kernel(Kernel::Plain, ctx),
        TraceConfig::default(),
        TraceConfig {
            bounds_checks: false,
            ..TraceConfig::default()
        },
        wgpu_path(TraceConfig::default()),
        TraceConfig::packet(Reduction::Workgroup, 64),
    ];
    if ctx.has_subgroups() {
        c.push(TraceConfig::packet(Reduction::Subgroup, 64));
        let subgroup = TraceConfig::for_kernel(Kernel::Subgroup, ctx);
        c.push(subgroup);
        c.push(wgpu_path(TraceConfig {
            bounds_checks: false,
            ..subgroup
        }));
    } else {
        eprintln!("adapter lacks SUBGROUP: the subgroup packet path is not tested here");
    }
    c
}

pub const OPTIONS: [TraceOptions; 2] = [
    TraceOptions {
        test: TriangleTest::Standard,
        conservative_slabs: false,
    },
    TraceOptions {
        test: TriangleTest::Watertight,
        conservative_slabs: true,
    },
];

/// Fails with the first differing rays when `gpu` disagrees with `cpu` beyond ties.
pub fn assert_agree(what: &str, rays: &[Ray], cpu: &[Hit], gpu: &[Hit], tris: &[[Vec3; 3]]) {
    assert_eq!(cpu.len(), gpu.len(), "{what}: answer counts differ");
    let c = compare_hits(rays, cpu, gpu, tris);
    if !c.ok() {
        let mut msg = format!(
            "{what}: {} of {} rays mismatch ({} agree, {} ties); first ones (ray, CPU, GPU):\n",
            c.mismatches, c.rays, c.agree, c.ties
        );
        for ((i, a, b), r) in c.first_mismatches.iter().zip(&c.mismatch_rays) {
            msg += &format!("  ray {i}: {r:?}\n    cpu {a:?}\n    gpu {b:?}\n");
        }
        panic!("{msg}");
    }
    eprintln!(
        "{what}: {} rays, {} agree, {} ties, {} hits",
        c.rays, c.agree, c.ties, c.hits_b
    );
}

/// Occlusion bits against the CPU's any-hit answers; a difference is allowed only where the
/// closest-hit answers of CPU and GPU tie (an edge or vertex hit).
pub fn assert_occlusion_agrees(
    what: &str,
    s: &TestScene,
    cpu_occ: &[bool],
    bits: &[u32],
    cpu_hits: &[Hit],
    gpu_hits: &[Hit],
) {
    let mut bad = Vec::new();
    let mut ties = 0;
    for (i, &c) in cpu_occ.iter().enumerate() {
        let g = bits[i / 32] >> (i % 32) & 1 == 1;
        if c != g {
            if classify(&s.rays[i], &cpu_hits[i], &gpu_hits[i], &s.tris) == Agreement::Tie {
                ties += 1;
            } else {
                bad.push((i, c, g));
            }
        }
    }
    if !bad.is_empty() {
        let mut msg = format!(
            "{what}: {} of {} occlusion answers differ:\n",
            bad.len(),
            cpu_occ.len()
        );
        for &(i, c, g) in bad.iter().take(10) {
            msg += &format!(
                "  ray {i}: {:?}\n    cpu occluded={c} closest {:?}\n    gpu occluded={g} closest {:?}\n",
                s.rays[i], cpu_hits[i], gpu_hits[i]
            );
        }
        panic!("{msg}");
    }
    let occ = cpu_occ.iter().filter(|&&b| b).count();
    eprintln!(
        "{what}: {} rays, {occ} occluded, {ties} ties",
        cpu_occ.len()
    );
}

pub fn check_scene(s: &TestScene) {
    let Some((ctx, _serial)) = gpu() else { return };
    let scene = GpuScene::new(ctx, &s.bvh, &s.gpu_tris).expect("upload");
    check_against_cpu(ctx, s, &scene, &configs(ctx));
}

/// Every configuration in both precision modes on `scene` (the test scene's tree, binary or
/// collapsed) against the CPU reference: closest hits and any-hit answers.
pub fn check_against_cpu(
    ctx: &GpuContext,
    s: &TestScene,
    scene: &GpuScene,
    configs: &[TraceConfig],
) {
    for opts in OPTIONS {
        let cpu_hits = traverse::intersect(&s.bvh, &s.tris, &s.rays, &opts);
        let cpu_occ = traverse::intersect(&s.bvh, &s.tris, &s.rays, &traverse::AnyHit(opts));
        for cfg in configs {
            let cfg = cfg.with_options(opts);
            let what = format!(
                "{} {:?}/{:?} {:?} checks {}",
                s.name, cfg.kernel, cfg.reduction, opts.test, cfg.bounds_checks
            );
            let tracer = Tracer::new(ctx, cfg).expect("tracer");
            let hits = tracer.intersect(scene, &s.rays).expect("intersect");
            assert_agree(
                &format!("{what} closest"),
                &s.rays,
                &cpu_hits,
                &hits,
                &s.tris,
            );
            let bits = tracer.occluded(scene, &s.rays).expect("occluded");
            assert_occlusion_agrees(&format!("{what} any"), s, &cpu_occ, &bits, &cpu_hits, &hits);
        }
    }
}

/// Fails at the first ray whose two answers differ in any bit (primitive, t, u, v).
pub fn assert_bit_identical(what: &str, rays: &[Ray], a: &[Hit], b: &[Hit]) {
    assert_eq!(a.len(), b.len(), "{what}: answer counts differ");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            x.prim == y.prim
                && x.t.to_bits() == y.t.to_bits()
                && x.u.to_bits() == y.u.to_bits()
                && x.v.to_bits() == y.v.to_bits(),
            "{what}: ray {i} {:?}: {x:?} vs {y:?}",
            rays[i]
        );
    }
}
