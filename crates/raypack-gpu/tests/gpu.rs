//! GPU kernels against the CPU reference (`raypack_bvh::traverse`) on lavapipe or any adapter.
//!
//! For each kernel × reduction path × closest/any-hit × triangle test, on a random triangle
//! soup, a closed icosphere and the Stanford bunny, with camera and random rays: the GPU's
//! answers agree with the CPU reference per `raypack_bvh::compare` (same primitive or both
//! miss, t within 1e-5 relative; anything else must be a tie). The first differing rays are
//! printed with both hits.
//!
//! A missing adapter FAILS these tests unless `RAYPACK_GPU_TESTS=off`, which skips them with
//! a notice.

use std::path::PathBuf;
use std::sync::OnceLock;

mod common;
use common::gpu;

use glam::Vec3;
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::compare::{Agreement, classify, compare_hits};
use raypack_bvh::traverse::{self, TraceOptions, TriangleTest};
use raypack_bvh::{Aabb, Bvh, BvhNode, GpuTriangle, Hit, Ray};
use raypack_gpu::{
    CameraParams, GpuContext, GpuError, GpuScene, Kernel, LaneVote, Query, Reduction, SceneOptions,
    TimedWork, TraceConfig, Tracer, Tuning, run_packet_reduce,
};

// ---------------------------------------------------------------------------------------------
// Context

// ---------------------------------------------------------------------------------------------
// Scenes and rays

/// SplitMix64: a tiny deterministic generator.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    fn vec3(&mut self) -> Vec3 {
        Vec3::new(self.f32(), self.f32(), self.f32())
    }

    /// Roughly uniform unit direction.
    fn dir(&mut self) -> Vec3 {
        loop {
            let v = self.vec3() * 2.0 - Vec3::ONE;
            let l = v.length_squared();
            if l > 1e-4 && l <= 1.0 {
                return v / l.sqrt();
            }
        }
    }
}

fn soup(n: usize, seed: u64) -> Vec<[Vec3; 3]> {
    let mut r = Rng(seed);
    (0..n)
        .map(|_| {
            let c = r.vec3();
            let s = 0.02 + 0.1 * r.f32();
            [
                c + (r.vec3() - 0.5) * s,
                c + (r.vec3() - 0.5) * s,
                c + (r.vec3() - 0.5) * s,
            ]
        })
        .collect()
}

/// A closed icosphere: shared vertices are bit-identical (built from an index mesh).
fn icosphere(subdiv: u32) -> Vec<[Vec3; 3]> {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut v: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut f: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdiv {
        let mut mid = std::collections::HashMap::new();
        let mut m = |a: usize, b: usize, v: &mut Vec<Vec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                v.push(((v[a] + v[b]) * 0.5).normalize());
                v.len() - 1
            })
        };
        f = f
            .iter()
            .flat_map(|&[a, b, c]| {
                let (ab, bc, ca) = (m(a, b, &mut v), m(b, c, &mut v), m(c, a, &mut v));
                [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
            })
            .collect();
    }
    f.iter().map(|&[a, b, c]| [v[a], v[b], v[c]]).collect()
}

fn shared_dir() -> PathBuf {
    std::env::var_os("RAYPACK_SHARED").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"),
        PathBuf::from,
    )
}

/// The `v` and `f` lines of an OBJ, faces fan-triangulated (as shared/peers/scene.py).
fn load_obj(path: &std::path::Path) -> Vec<[Vec3; 3]> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (set RAYPACK_SHARED to the shared folder)",
            path.display()
        )
    });
    let mut verts = Vec::new();
    let mut tris = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it
                    .take(3)
                    .map(|s| s.parse().expect("vertex coordinate"))
                    .collect();
                assert_eq!(
                    c.len(),
                    3,
                    "{}:{}: vertex needs 3 coordinates",
                    path.display(),
                    n + 1
                );
                verts.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let idx: Vec<usize> = it
                    .map(|t| {
                        let i: i64 = t
                            .split('/')
                            .next()
                            .unwrap_or("")
                            .parse()
                            .expect("face index");
                        if i > 0 {
                            i as usize - 1
                        } else {
                            (verts.len() as i64 + i) as usize
                        }
                    })
                    .collect();
                for k in 1..idx.len().saturating_sub(1) {
                    tris.push([verts[idx[0]], verts[idx[k]], verts[idx[k + 1]]]);
                }
            }
            _ => {}
        }
    }
    tris
}

fn bunny() -> Vec<[Vec3; 3]> {
    load_obj(&shared_dir().join("scenes/stanford_bunny/stanford-bunny.obj"))
}

fn bounds(tris: &[[Vec3; 3]]) -> Aabb {
    Aabb::from_points(&tris.iter().flatten().copied().collect::<Vec<_>>())
}

/// Random rays: origins in the (slightly grown) bounds, random directions; every third ray is
/// a finite segment (tmax = a fraction of the diagonal), the rest unbounded.
fn random_rays(b: &Aabb, n: usize, seed: u64) -> Vec<Ray> {
    let mut r = Rng(seed);
    let ext = b.extent();
    let diag = ext.length();
    (0..n)
        .map(|i| {
            let o = b.min - 0.1 * ext + r.vec3() * 1.2 * ext;
            let tmax = if i % 3 == 0 {
                diag * (0.05 + 0.5 * r.f32())
            } else {
                f32::INFINITY
            };
            Ray::new(o, r.dir(), 0.0, tmax)
        })
        .collect()
}

struct TestScene {
    name: &'static str,
    tris: Vec<[Vec3; 3]>,
    bvh: Bvh,
    gpu_tris: Vec<GpuTriangle>,
    rays: Vec<Ray>,
}

fn make_scene(name: &'static str, tris: Vec<[Vec3; 3]>) -> TestScene {
    let bvh = build_triangles(&tris, &BuildConfig::default());
    let boxes: Vec<Aabb> = tris.iter().map(|t| Aabb::from_points(t)).collect();
    bvh.validate(&boxes)
        .unwrap_or_else(|e| panic!("{name}: BVH invalid: {e}"));
    let gpu_tris = bvh.gpu_triangles(&tris);
    let b = bounds(&tris);
    let camera = CameraParams::peer(b.min, b.max, 40, 32);
    let mut rays = camera.rays();
    rays.extend(random_rays(&b, 1500, 7));
    TestScene {
        name,
        tris,
        bvh,
        gpu_tris,
        rays,
    }
}

fn scenes() -> &'static [TestScene] {
    static S: OnceLock<Vec<TestScene>> = OnceLock::new();
    S.get_or_init(|| {
        vec![
            make_scene("soup", soup(3000, 1)),
            make_scene("icosphere", icosphere(4)),
            make_scene("bunny", bunny()),
        ]
    })
}

// ---------------------------------------------------------------------------------------------
// Comparison

fn configs(ctx: &GpuContext) -> Vec<TraceConfig> {
    let mut c = vec![
        TraceConfig::for_kernel(Kernel::Plain, ctx),
        TraceConfig::default(),
        // Without wgpu's runtime checks, with the stack in workgroup memory.
        TraceConfig {
            bounds_checks: false,
            tuning: Tuning {
                workgroup_stack: true,
                ..Tuning::default()
            },
            ..TraceConfig::default()
        },
        // 4-byte stack entries (boxes re-tested on pop), exact slabs.
        TraceConfig {
            tuning: Tuning {
                stack_distances: false,
                fast_box: false,
                ..Tuning::default()
            },
            ..TraceConfig::default()
        },
        TraceConfig::packet(Reduction::Workgroup, 64),
        // wgpu's own shader path with WGSL's zero-filled stack (the default leaves the stack
        // uninitialised through raypack's SPIR-V where the device takes SPIR-V as it is).
        TraceConfig {
            tuning: Tuning {
                uninit_stack: false,
                ..Tuning::default()
            },
            ..TraceConfig::default()
        },
    ];
    if ctx.has_subgroups() {
        c.push(TraceConfig::packet(Reduction::Subgroup, 64));
        // Subgroup packets that never split, and that split as soon as one lane is idle
        // (so the hand-over to the single-ray loop runs on every scene).
        for (split_percent, workgroup_stack, stack_distances) in
            [(0, false, false), (100, true, true)]
        {
            c.push(TraceConfig {
                tuning: Tuning {
                    split_percent,
                    workgroup_stack,
                    stack_distances,
                    ..Tuning::default()
                },
                ..TraceConfig::for_kernel(Kernel::Subgroup, ctx)
            });
        }
    } else {
        eprintln!("adapter lacks SUBGROUP: the subgroup packet path is not tested here");
    }
    c
}

const OPTIONS: [TraceOptions; 2] = [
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
fn assert_agree(what: &str, rays: &[Ray], cpu: &[Hit], gpu: &[Hit], tris: &[[Vec3; 3]]) {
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
fn assert_occlusion_agrees(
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

fn check_scene(s: &TestScene) {
    let Some((ctx, _serial)) = gpu() else { return };
    let scene = GpuScene::new(ctx, &s.bvh, &s.gpu_tris).expect("upload");
    check_against_cpu(ctx, s, &scene, &configs(ctx));
}

/// Every configuration in both precision modes on `scene` (the test scene's tree, binary or
/// collapsed) against the CPU reference: closest hits and any-hit answers.
fn check_against_cpu(ctx: &GpuContext, s: &TestScene, scene: &GpuScene, configs: &[TraceConfig]) {
    for opts in OPTIONS {
        let cpu_hits = traverse::intersect(&s.bvh, &s.tris, &s.rays, &opts);
        let cpu_occ = traverse::occluded(&s.bvh, &s.tris, &s.rays, &opts);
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

#[test]
fn soup_matches_cpu_reference() {
    check_scene(&scenes()[0]);
}

#[test]
fn icosphere_matches_cpu_reference() {
    check_scene(&scenes()[1]);
}

#[test]
fn bunny_matches_cpu_reference() {
    check_scene(&scenes()[2]);
}

#[test]
fn watertight_icosphere_has_no_holes() {
    // Every ray from the centre of a closed mesh hits it with the watertight test.
    let Some((ctx, _serial)) = gpu() else { return };
    let s = &scenes()[1];
    let scene = GpuScene::new(ctx, &s.bvh, &s.gpu_tris).expect("upload");
    let mut r = Rng(3);
    let rays: Vec<Ray> = (0..2000)
        .map(|_| Ray::infinite(Vec3::ZERO, r.dir()))
        .collect();
    for cfg in configs(ctx) {
        let cfg = cfg.with_options(TraceOptions::robust());
        let hits = Tracer::new(ctx, cfg)
            .expect("tracer")
            .intersect(&scene, &rays)
            .expect("intersect");
        let holes: Vec<usize> = (0..rays.len()).filter(|&i| !hits[i].is_hit()).collect();
        assert!(
            holes.is_empty(),
            "{cfg:?}: rays {:?} escaped the closed icosphere",
            &holes[..holes.len().min(10)]
        );
    }
}

#[test]
fn camera_rays_on_gpu_match_cpu_reference() {
    let Some((ctx, _serial)) = gpu() else { return };
    let s = &scenes()[2];
    let scene = GpuScene::new(ctx, &s.bvh, &s.gpu_tris).expect("upload");
    // 37 × 29 pixels: tiles hang over both image edges.
    let cam = {
        let b = bounds(&s.tris);
        CameraParams::peer(b.min, b.max, 37, 29)
    };
    let rays = cam.rays();
    let cpu = traverse::intersect(&s.bvh, &s.tris, &rays, &TraceOptions::default());
    for cfg in configs(ctx) {
        let tracer = Tracer::new(ctx, cfg).expect("tracer");
        let hits = tracer.intersect_camera(&scene, &cam).expect("camera");
        assert_agree(
            &format!("camera {:?}/{:?}", cfg.kernel, cfg.reduction),
            &rays,
            &cpu,
            &hits,
            &s.tris,
        );
    }
    // Non-square tiles (16 × 2) and another packet size.
    let cfg = TraceConfig {
        tile_width: 16,
        ..TraceConfig::packet(Reduction::Workgroup, 32)
    };
    let hits = Tracer::new(ctx, cfg)
        .expect("tracer")
        .intersect_camera(&scene, &cam)
        .expect("camera");
    assert_agree("camera packet 16x2", &rays, &cpu, &hits, &s.tris);
    assert!(
        cpu.iter().filter(|h| h.is_hit()).count() > 100,
        "camera misses the bunny"
    );
}

#[test]
fn packet_sizes_and_split_bindings() {
    // Packet sizes that are not the subgroup size, not powers of two, and a scene split over
    // several storage bindings per array.
    let Some((ctx, _serial)) = gpu() else { return };
    let s = &scenes()[0];
    let cpu = traverse::intersect(&s.bvh, &s.tris, &s.rays, &TraceOptions::default());
    let opts = SceneOptions {
        max_chunk_bytes: Some(64 * 1024),
        ..Default::default()
    };
    let split = GpuScene::with_options(ctx, &s.bvh, &s.gpu_tris, &opts).expect("upload");
    let (nc, tc) = split.chunks();
    assert!(
        nc >= 2 && tc >= 2,
        "expected a split scene, got {nc} node and {tc} triangle chunks"
    );
    let mut cfgs = vec![
        TraceConfig::default(),
        TraceConfig::packet(Reduction::Workgroup, 8),
        TraceConfig::packet(Reduction::Workgroup, 48),
        TraceConfig::packet(Reduction::Workgroup, 256),
    ];
    if ctx.has_subgroups() {
        cfgs.push(TraceConfig::packet(Reduction::Subgroup, 16));
        cfgs.push(TraceConfig::packet(Reduction::Subgroup, 40));
        cfgs.push(TraceConfig::packet(Reduction::Subgroup, 128));
    }
    for cfg in cfgs {
        let hits = Tracer::new(ctx, cfg)
            .expect("tracer")
            .intersect(&split, &s.rays)
            .expect("intersect");
        let what = format!(
            "split {nc}+{tc} {:?}/{:?}/{}",
            cfg.kernel, cfg.reduction, cfg.workgroup_size
        );
        assert_agree(&what, &s.rays, &cpu, &hits, &s.tris);
    }
}

#[test]
fn caller_owned_buffers_need_no_round_trip() {
    use wgpu::util::DeviceExt as _;
    let Some((ctx, _serial)) = gpu() else { return };
    let s = &scenes()[1];
    let scene = GpuScene::new(ctx, &s.bvh, &s.gpu_tris).expect("upload");
    let tracer = Tracer::new(ctx, TraceConfig::packet(Reduction::Workgroup, 64)).expect("tracer");
    let n = s.rays.len() as u32;
    let dev = ctx.device();
    let rays = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: bytemuck::cast_slice(&s.rays),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let hits = dev.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: u64::from(n) * 16,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let read = dev.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: u64::from(n) * 16,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = dev.create_command_encoder(&Default::default());
    tracer
        .intersect_buffers(&scene, &rays, &hits, n, &mut enc)
        .expect("encode");
    enc.copy_buffer_to_buffer(&hits, 0, &read, 0, None);
    ctx.queue().submit([enc.finish()]);
    read.slice(..)
        .map_async(wgpu::MapMode::Read, |r| r.expect("map"));
    dev.poll(wgpu::PollType::wait_indefinitely()).expect("poll");
    let got: Vec<Hit> =
        bytemuck::pod_collect_to_vec(&read.slice(..).get_mapped_range().expect("range"));
    tracer.check_status(&scene).expect("status");
    let cpu = traverse::intersect(&s.bvh, &s.tris, &s.rays, &TraceOptions::default());
    assert_agree("caller buffers", &s.rays, &cpu, &got, &s.tris);
    // A too-small output buffer is an error, not a GPU fault.
    let small = dev.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 16,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let mut enc = dev.create_command_encoder(&Default::default());
    let e = tracer.intersect_buffers(&scene, &rays, &small, n, &mut enc);
    assert!(matches!(e, Err(GpuError::BadBuffer { .. })), "{e:?}");
}

// ---------------------------------------------------------------------------------------------
// Reductions alone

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
        let mut r = Rng(wg as u64);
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

// ---------------------------------------------------------------------------------------------
// Errors and limits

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
    assert!(msg.contains("max_storage_buffer_binding_size"), "{msg}");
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

#[test]
fn timed_runs_report_gpu_time() {
    let Some((ctx, _serial)) = gpu() else { return };
    let s = &scenes()[2];
    let scene = GpuScene::new(ctx, &s.bvh, &s.gpu_tris).expect("upload");
    let b = bounds(&s.tris);
    let cam = CameraParams::peer(b.min, b.max, 64, 64);
    let cpu = traverse::intersect(&s.bvh, &s.tris, &cam.rays(), &TraceOptions::default());
    for cfg in configs(ctx) {
        let tracer = Tracer::new(ctx, cfg).expect("tracer");
        let run = tracer
            .trace_timed(&scene, Query::Closest, TimedWork::Camera(cam), 1, 3)
            .expect("timed");
        assert_eq!(run.runs_ms.len(), 3);
        assert!(run.median_ms > 0.0 && run.median_ms.is_finite(), "{run:?}");
        assert_agree("timed camera", &cam.rays(), &cpu, &run.hits, &s.tris);
        eprintln!(
            "{:?}/{:?}: {} rays in {:.3} ms ({:?}) = {:.2} Mrays/s on {}",
            cfg.kernel,
            cfg.reduction,
            run.rays,
            run.median_ms,
            run.source,
            run.mrays_per_s(),
            ctx.name()
        );
        let occ = tracer
            .trace_timed(&scene, Query::Any, TimedWork::Rays(&s.rays), 0, 1)
            .expect("timed any");
        assert_eq!(occ.hits.len(), s.rays.len());
    }
}

/// Shared vertices and index triples for a triangle list (vertices with equal bits merged).
fn indexed(tris: &[[Vec3; 3]]) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let mut map = std::collections::HashMap::new();
    let mut positions = Vec::new();
    let indices = tris
        .iter()
        .map(|t| {
            t.map(|v| {
                *map.entry(v.to_array().map(f32::to_bits))
                    .or_insert_with(|| {
                        positions.push(v.to_array());
                        (positions.len() - 1) as u32
                    })
            })
        })
        .collect();
    (positions, indices)
}

/// Fails at the first ray whose two answers differ in any bit (primitive, t, u, v).
fn assert_bit_identical(what: &str, rays: &[Ray], a: &[Hit], b: &[Hit]) {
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
                tuning: Tuning {
                    uninit_stack,
                    ..Tuning::default()
                },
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
        // A wide scene with a binary kernel (and the reverse) is an error, not garbage.
        let single = Tracer::new(ctx, TraceConfig::default()).expect("tracer");
        assert!(matches!(
            single.intersect(&scene, &s.rays),
            Err(GpuError::InvalidConfig { .. })
        ));
        let binary = GpuScene::new(ctx, &s.bvh, &s.gpu_tris).expect("upload");
        let wide_tracer =
            Tracer::new(ctx, TraceConfig::for_kernel(Kernel::Wide, ctx)).expect("tracer");
        assert!(matches!(
            wide_tracer.intersect(&binary, &s.rays),
            Err(GpuError::InvalidConfig { .. })
        ));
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
                let run = |uninit_stack: bool, own_spirv: bool| {
                    let cfg = TraceConfig {
                        bounds_checks,
                        tuning: Tuning {
                            uninit_stack,
                            own_spirv,
                            ..Tuning::default()
                        },
                        ..TraceConfig::for_kernel(kernel, ctx)
                    };
                    let tracer = Tracer::new(ctx, cfg).expect("tracer");
                    let hits = tracer.intersect(&scene, &s.rays).expect("intersect");
                    let occ = tracer.occluded(&scene, &s.rays).expect("occluded");
                    (hits, occ)
                };
                let (zero, zero_occ) = run(false, false);
                for (what, (hits, occ)) in [
                    ("own SPIR-V, zero-filled", run(false, true)),
                    ("uninitialised", run(true, false)),
                ] {
                    assert_bit_identical(
                        &format!(
                            "{} {kernel:?} checks {bounds_checks}: wgpu path vs {what}",
                            s.name
                        ),
                        &s.rays,
                        &zero,
                        &hits,
                    );
                    assert_eq!(
                        zero_occ, occ,
                        "{} {kernel:?}: any-hit differs ({what})",
                        s.name
                    );
                }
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
    // Indexed scenes are static.
    let s = &scenes()[0];
    let (positions, indices) = indexed(&s.tris);
    let mut compact =
        GpuScene::new_indexed(ctx, &s.bvh, &positions, &indices, &SceneOptions::default())
            .expect("indexed upload");
    assert!(matches!(
        compact.update(ctx, &s.bvh, &s.gpu_tris),
        Err(GpuError::InvalidConfig { .. })
    ));
    // A triangle that indexes past the vertices is an error, not an out-of-bounds read.
    let mut bad = indices.clone();
    bad[0][1] = positions.len() as u32;
    assert!(matches!(
        GpuScene::new_indexed(ctx, &s.bvh, &positions, &bad, &SceneOptions::default()),
        Err(GpuError::InvalidConfig { .. })
    ));
}
