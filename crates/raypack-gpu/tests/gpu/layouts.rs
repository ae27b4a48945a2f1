//! The other scene layouts and compile paths give the same answers: the 4-wide tree, the
//! uninitialised stack of raypack's own SPIR-V, and the indexed (compact) triangles.

use raypack_gpu::{
    GpuError, GpuScene, Kernel, Layout, SceneOptions, SceneSource, SceneUpdate, TraceConfig, Tracer,
};
use raypack_testkit::gpu::gpu;

use crate::compare::{assert_bit_identical, check_against_cpu, configs};
use crate::scenes::{indexed, scenes};

#[test]
fn wide_bvh_matches_cpu_reference() {
    let Some((ctx, _guard)) = gpu() else { return };
    for s in scenes() {
        let wide = raypack_bvh::WideBvh::from_binary(&s.bvh);
        let scene =
            GpuScene::new_wide(ctx, &wide, &s.gpu_tris, &SceneOptions::default()).expect("upload");
        assert!(scene.is_wide());
        let wide_configs: Vec<TraceConfig> = [(true, true), (false, false)]
            .into_iter()
            .map(|(bounds_checks, uninit_stack)| TraceConfig {
                bounds_checks,
                uninit_stack,
                ..TraceConfig::for_kernel(Kernel::Wide, ctx)
            })
            .collect();
        check_against_cpu(ctx, s, &scene, &wide_configs);
        // A corrupt wide tree is an upload error, not a GPU hang: a slot that points back at
        // its own node (a cycle), and children past the end.
        if wide.nodes.len() > 1 {
            let opts = SceneOptions::default();
            let mut cyclic = wide.clone();
            let inner = (1..cyclic.nodes.len())
                .find(|&i| cyclic.nodes[i].count == 0 && cyclic.nodes[i].left_or_first != u32::MAX);
            if let Some(i) = inner {
                cyclic.nodes[i].left_or_first = 1;
                assert!(matches!(
                    GpuScene::new_wide(ctx, &cyclic, &s.gpu_tris, &opts),
                    Err(GpuError::CorruptBvh { .. })
                ));
            }
            let mut past = wide.clone();
            past.nodes[0].left_or_first = past.nodes.len() as u32 - 2;
            assert!(matches!(
                GpuScene::new_wide(ctx, &past, &s.gpu_tris, &opts),
                Err(GpuError::CorruptBvh { .. })
            ));
        }
        // A wide scene with a binary kernel (and the reverse) is an error naming both, not
        // garbage.
        let names_both = |r: raypack_gpu::Result<Vec<raypack_bvh::Hit>>, kernel, layout| match r {
            Err(GpuError::InvalidConfig { reason }) => {
                assert!(
                    reason.contains(&format!("kernel {kernel}"))
                        && reason.contains(&format!("layout {layout}")),
                    "{reason}"
                );
            }
            other => panic!("a kernel/layout mismatch gave {other:?}"),
        };
        assert_eq!(scene.layout(), Layout::Wide);
        let single = Tracer::new(ctx, TraceConfig::default()).expect("tracer");
        names_both(single.intersect(&scene, &s.rays), "Single", "Wide");
        let binary = GpuScene::new(ctx, &s.bvh, &s.gpu_tris).expect("upload");
        assert_eq!(binary.layout(), Layout::Triangles);
        let wide_tracer =
            Tracer::new(ctx, TraceConfig::for_kernel(Kernel::Wide, ctx)).expect("tracer");
        names_both(wide_tracer.intersect(&binary, &s.rays), "Wide", "Triangles");
    }
}

#[test]
fn uninitialised_stack_gives_bit_identical_hits() {
    let Some((ctx, _guard)) = gpu() else { return };
    // lavapipe (CI) and the NVIDIA driver both take SPIR-V as it is; without it the default
    // would silently be the zero-filled stack and this test would compare a path with itself.
    assert!(
        ctx.has_passthrough(),
        "{} lacks PASSTHROUGH_SHADERS",
        ctx.name()
    );
    let mut kernels = vec![Kernel::Single];
    if ctx.has_subgroups() {
        kernels.push(Kernel::Subgroup);
    }
    for s in scenes() {
        let scene = GpuScene::new(ctx, &s.bvh, &s.gpu_tris).expect("upload");
        for &kernel in &kernels {
            for bounds_checks in [true, false] {
                let run = |uninit_stack: bool| {
                    let cfg = TraceConfig {
                        bounds_checks,
                        uninit_stack,
                        ..TraceConfig::for_kernel(kernel, ctx)
                    };
                    let tracer = Tracer::new(ctx, cfg).expect("tracer");
                    let hits = tracer.intersect(&scene, &s.rays).expect("intersect");
                    let occ = tracer.occluded(&scene, &s.rays).expect("occluded");
                    (hits, occ)
                };
                let (zero, zero_occ) = run(false);
                let (hits, occ) = run(true);
                let what = format!(
                    "{} {kernel:?} checks {bounds_checks}: wgpu path vs uninitialised stack",
                    s.name
                );
                assert_bit_identical(&what, &s.rays, &zero, &hits);
                assert_eq!(zero_occ, occ, "{what}: any-hit differs");
            }
        }
    }
}

#[test]
fn indexed_layout_gives_bit_identical_hits_in_fewer_bytes() {
    let Some((ctx, _guard)) = gpu() else { return };
    for s in scenes() {
        let soup = GpuScene::new(ctx, &s.bvh, &s.gpu_tris).expect("upload");
        let (positions, indices) = indexed(&s.tris);
        let compact =
            GpuScene::new_indexed(ctx, &s.bvh, &positions, &indices, &SceneOptions::default())
                .expect("indexed upload");
        assert!(compact.is_indexed() && !soup.is_indexed());
        // A random soup shares no vertices (16 + 36 bytes a triangle > 48); meshes do.
        assert!(
            s.name == "soup" || compact.bytes() < soup.bytes(),
            "{}: indexed {} B >= soup {} B",
            s.name,
            compact.bytes(),
            soup.bytes()
        );
        for cfg in configs(ctx) {
            let tracer = Tracer::new(ctx, cfg).expect("tracer");
            let a = tracer.intersect(&soup, &s.rays).expect("soup trace");
            let b = tracer.intersect(&compact, &s.rays).expect("indexed trace");
            assert_bit_identical(
                &format!("{} / {cfg:?}: 48-byte layout vs indexed", s.name),
                &s.rays,
                &a,
                &b,
            );
            let oa = tracer.occluded(&soup, &s.rays).expect("soup any-hit");
            let ob = tracer.occluded(&compact, &s.rays).expect("indexed any-hit");
            assert_eq!(oa, ob, "{} / {cfg:?}: any-hit differs", s.name);
        }
        if s.name == "bunny" {
            let bpt = compact.bytes_per_triangle();
            assert!(bpt <= 64.0, "bunny indexed: {bpt:.1} B/tri");
        }
    }
    // An indexed scene refuses the 48-byte update (it has update_indexed).
    let s = &scenes()[0];
    let (positions, indices) = indexed(&s.tris);
    let mut compact =
        GpuScene::new_indexed(ctx, &s.bvh, &positions, &indices, &SceneOptions::default())
            .expect("indexed upload");
    assert!(matches!(
        compact.update(ctx, &s.bvh, &s.gpu_tris),
        Err(GpuError::InvalidConfig { .. })
    ));
    // ... and takes its own through the layout-generic call.
    let source = SceneSource::Indexed {
        bvh: &s.bvh,
        positions: &positions,
        indices: &indices,
    };
    assert_eq!(
        (source.layout(), compact.layout()),
        (Layout::Indexed, Layout::Indexed)
    );
    assert_eq!(
        compact.update_from(ctx, source).expect("update_from"),
        SceneUpdate::InPlace
    );
    // A triangle that indexes past the vertices is an error, not an out-of-bounds read.
    let mut bad = indices.clone();
    bad[0][1] = positions.len() as u32;
    assert!(matches!(
        GpuScene::new_indexed(ctx, &s.bvh, &positions, &bad, &SceneOptions::default()),
        Err(GpuError::InvalidConfig { .. })
    ));
}
