//! The packet reductions alone on crafted lane patterns, and what must be an error rather than
//! a hang or a fault: corrupt and too-deep trees, scenes beyond the binding limits, invalid
//! configurations.

use glam::Vec3;
use raypack_bvh::{Bvh, BvhNode, GpuTriangle, Ray};
use raypack_gpu::{GpuError, GpuScene, Reduction, SceneOptions, TraceConfig, Tracer};

use raypack_testkit::Rng;
use raypack_testkit::gpu::gpu;

use crate::compare::configs;
use crate::reduce::{LaneVote, run_packet_reduce};
use crate::scenes::scenes;

fn expected(lanes: &[LaneVote]) -> [[i32; 3]; 2] {
    let a = lanes.iter().any(|l| l.a) as i32;
    let b = lanes.iter().any(|l| l.b) as i32;
    let s: i32 = lanes.iter().map(|l| l.vote).sum();
    [[a, b, s], [b, a, -s]]
}

#[test]
fn reductions_on_crafted_patterns() {
    let Some((ctx, _serial)) = gpu() else { return };
    let mut paths = vec![Reduction::Workgroup];
    if ctx.has_subgroups() {
        paths.push(Reduction::Subgroup);
    }
    for wg in [1u32, 7, 8, 32, 48, 64, 256, 1024] {
        let n = wg as usize;
        let mut groups: Vec<Vec<LaneVote>> = Vec::new();
        groups.push(vec![LaneVote::default(); n]); // nobody
        for lane in [0, n / 2, n - 1] {
            // one lane in the first, a middle or the last subgroup
            let mut g = vec![LaneVote::default(); n];
            g[lane] = LaneVote {
                a: true,
                b: false,
                vote: -1,
            };
            groups.push(g);
        }
        groups.push(
            (0..n)
                .map(|i| LaneVote {
                    a: true,
                    b: true,
                    vote: if i % 2 == 0 { 1 } else { -1 },
                })
                .collect(),
        );
        groups.push(vec![
            LaneVote {
                a: false,
                b: true,
                vote: 1
            };
            n
        ]);
        groups.push(vec![
            LaneVote {
                a: true,
                b: false,
                vote: -1
            };
            n
        ]);
        let mut r = Rng::new(u64::from(wg));
        for _ in 0..4 {
            groups.push(
                (0..n)
                    .map(|_| LaneVote {
                        a: r.f32() < 0.1,
                        b: r.f32() < 0.1,
                        vote: (r.next_u64() % 3) as i32 - 1,
                    })
                    .collect(),
            );
        }
        let lanes: Vec<LaneVote> = groups.iter().flatten().copied().collect();
        for &path in &paths {
            let got = run_packet_reduce(ctx, path, wg, &lanes).expect("reduce");
            for (gi, g) in groups.iter().enumerate() {
                assert_eq!(
                    got[gi],
                    expected(g),
                    "{path:?} reduction, workgroup size {wg}, pattern {gi}: lanes {:?}",
                    g.iter()
                        .enumerate()
                        .filter(|(_, l)| l.a || l.b || l.vote != 0)
                        .take(8)
                        .collect::<Vec<_>>()
                );
            }
        }
    }
}

#[test]
fn corrupt_and_deep_trees_are_errors_not_hangs() {
    let Some((ctx, _serial)) = gpu() else { return };
    let tris = [[Vec3::ZERO, Vec3::X, Vec3::Y]; 2];
    let gt: Vec<GpuTriangle> = tris
        .iter()
        .enumerate()
        .map(|(i, t)| GpuTriangle::new(t, i as u32))
        .collect();
    let node = |min: [f32; 3], max: [f32; 3], first, count| BvhNode {
        min,
        left_or_first: first,
        max,
        count,
    };
    // Node 1 is its own left child; its sibling (node 2) is far away, so traversal loops.
    let cyclic = Bvh {
        nodes: vec![
            node([-1.0; 3], [1.0; 3], 1, 0),
            node([-1.0; 3], [1.0; 3], 1, 0),
            node([50.0; 3], [51.0; 3], 0, 2),
        ],
        prim_indices: vec![0, 1],
    };
    let e = GpuScene::new(ctx, &cyclic, &gt);
    assert!(matches!(e, Err(GpuError::CorruptBvh { .. })), "{e:?}");
    let opts = SceneOptions {
        skip_structure_check: true,
        ..Default::default()
    };
    let scene = GpuScene::with_options(ctx, &cyclic, &gt, &opts).expect("unchecked upload");
    let rays = vec![Ray::infinite(Vec3::new(0.2, 0.2, 0.5), -Vec3::Z); 5];
    for cfg in configs(ctx) {
        let e = Tracer::new(ctx, cfg)
            .expect("tracer")
            .intersect(&scene, &rays);
        assert!(
            matches!(
                e,
                Err(GpuError::IterationCap { .. } | GpuError::StackOverflow { .. })
            ),
            "{cfg:?}: a cyclic BVH gave {e:?}"
        );
    }
    // A caterpillar tree deeper than the largest stack is refused before launch.
    let depth = 200u32;
    // Node 0 and each node 2k+2 are inner with children 2k+1 (a leaf) and 2k+2 (the next).
    let mut fixed = Vec::new();
    fixed.push(node([-1.0; 3], [1.0; 3], 1, 0));
    for k in 0..depth - 1 {
        fixed.push(node([-1.0; 3], [1.0; 3], 0, 1));
        if k + 1 < depth - 1 {
            fixed.push(node([-1.0; 3], [1.0; 3], 2 * k + 3, 0));
        } else {
            fixed.push(node([-1.0; 3], [1.0; 3], 1, 1));
        }
    }
    let deep = Bvh {
        nodes: fixed,
        prim_indices: vec![0, 1],
    };
    let e = GpuScene::new(ctx, &deep, &gt);
    assert!(
        matches!(e, Err(GpuError::BvhTooDeep { depth: 200, .. })),
        "{e:?}"
    );
}

#[test]
fn too_large_scene_names_the_limit() {
    let Some((ctx, _serial)) = gpu() else { return };
    let s = &scenes()[0];
    // 1 KiB bindings cannot hold 3000 triangles in MAX_CHUNKS bindings.
    let opts = SceneOptions {
        max_chunk_bytes: Some(1024),
        ..Default::default()
    };
    let e = GpuScene::with_options(ctx, &s.bvh, &s.gpu_tris, &opts);
    let Err(e) = e else {
        panic!("a 1 KiB binding limit accepted {} triangles", s.tris.len())
    };
    let msg = e.to_string();
    // The limit that bound is the one asked for, not the adapter's.
    assert!(
        msg.contains("SceneOptions::max_chunk_bytes allows 1024 bytes"),
        "{msg}"
    );
    assert!(matches!(e, GpuError::SceneTooLarge { .. }));
    let scene = GpuScene::new(ctx, &s.bvh, &s.gpu_tris).expect("upload");
    let bpt = scene.bytes_per_triangle();
    assert!(
        bpt > 48.0 && bpt < 48.0 + 2.0 * 32.0 + 1.0,
        "bytes per triangle {bpt}"
    );
    let bad = Tracer::new(
        ctx,
        TraceConfig {
            tile_width: 3,
            ..TraceConfig::default()
        },
    );
    assert!(
        matches!(bad, Err(GpuError::InvalidConfig { .. })),
        "{bad:?}"
    );
}
