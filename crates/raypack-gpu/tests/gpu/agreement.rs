//! Every kernel agrees with the CPU reference: on each test scene with buffer rays, on camera
//! rays generated on the GPU, with odd packet sizes and split bindings, with caller-owned
//! buffers, and in timed runs.

use glam::Vec3;
use raypack_bvh::traverse::{self, TraceOptions};
use raypack_bvh::{Hit, Ray};
use raypack_gpu::{
    CameraParams, GpuError, GpuScene, Query, Reduction, SceneOptions, TimedWork, TraceConfig,
    Tracer,
};

use raypack_testkit::gpu::gpu;
use raypack_testkit::{Rng, bounds};

use crate::compare::{assert_agree, check_scene, configs};
use crate::scenes::scenes;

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
    let mut r = Rng::new(3);
    let rays: Vec<Ray> = (0..2000)
        .map(|_| Ray::infinite(Vec3::ZERO, r.unit()))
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
    // several storage bindings per array: both arrays split, and one array in one chunk while
    // the other takes several (its loader then reads the first of several bindings).
    let Some((ctx, _serial)) = gpu() else { return };
    let s = &scenes()[0];
    let cpu = traverse::intersect(&s.bvh, &s.tris, &s.rays, &TraceOptions::default());
    let node_bytes = (s.bvh.nodes.len() * size_of::<raypack_bvh::BvhNode>()) as u64;
    let tri_bytes = (s.gpu_tris.len() * size_of::<raypack_bvh::GpuTriangle>()) as u64;
    let mut cfgs = vec![
        TraceConfig::default(),
        TraceConfig::for_kernel(raypack_gpu::Kernel::Plain, ctx),
        TraceConfig::packet(Reduction::Workgroup, 8),
        TraceConfig::packet(Reduction::Workgroup, 48),
        TraceConfig::packet(Reduction::Workgroup, 256),
    ];
    if ctx.has_subgroups() {
        cfgs.push(TraceConfig::for_kernel(raypack_gpu::Kernel::Subgroup, ctx));
        cfgs.push(TraceConfig::packet(Reduction::Subgroup, 16));
        cfgs.push(TraceConfig::packet(Reduction::Subgroup, 40));
        cfgs.push(TraceConfig::packet(Reduction::Subgroup, 128));
    }
    for (chunk_bytes, both) in [(64 * 1024, true), (node_bytes.min(tri_bytes), false)] {
        let opts = SceneOptions {
            max_chunk_bytes: Some(chunk_bytes),
            ..Default::default()
        };
        let split = GpuScene::with_options(ctx, &s.bvh, &s.gpu_tris, &opts).expect("upload");
        let (nc, tc) = split.chunks();
        assert!(
            nc.max(tc) >= 2
                && (if both {
                    nc.min(tc) >= 2
                } else {
                    nc.min(tc) == 1
                }),
            "{chunk_bytes}-byte chunks: got {nc} node and {tc} triangle chunks"
        );
        for cfg in &cfgs {
            let hits = Tracer::new(ctx, *cfg)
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
