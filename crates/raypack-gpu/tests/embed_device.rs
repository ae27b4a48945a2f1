//! raypack on a device the caller opened: the caller's ray buffer in, the caller's hit buffer
//! out, the same hits as on raypack's own device; with the optional features turned off the
//! hits stay the same; a device below a required limit is refused with the limit's name.

use glam::Vec3;
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::{Hit, Ray};
use raypack_gpu::{DeviceRequirements, GpuContext, GpuError, GpuScene, TraceConfig, Tracer};
use raypack_testkit::{Rng, bounds, camera_rays, soup};
use wgpu::util::DeviceExt as _;

/// The adapter the shared test context runs on, enumerated afresh (as an embedding
/// application would).
fn same_adapter(name: &str) -> wgpu::Adapter {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::VULKAN,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN))
        .into_iter()
        .find(|a| a.get_info().name == name)
        .expect("the shared context's adapter")
}

fn open(adapter: &wgpu::Adapter, desc: &wgpu::DeviceDescriptor<'_>) -> (wgpu::Device, wgpu::Queue) {
    pollster::block_on(adapter.request_device(desc)).expect("device")
}

fn scene_and_rays() -> (Vec<[Vec3; 3]>, Vec<Ray>) {
    let tris = soup(300, 1.0, &mut Rng::new(13));
    let rays = camera_rays(bounds(&tris), 24, 20);
    (tris, rays)
}

/// Hits of `rays` traced on `ctx`, the rays in a buffer the caller made and the hits read
/// from a buffer the caller made.
fn trace_in_caller_buffers(ctx: &GpuContext, tris: &[[Vec3; 3]], rays: &[Ray]) -> Vec<Hit> {
    let (device, queue) = (ctx.device(), ctx.queue());
    let bvh = build_triangles(tris, &BuildConfig::default());
    let scene = GpuScene::new(ctx, &bvh, &bvh.gpu_triangles(tris)).expect("upload");
    let tracer = Tracer::new(ctx, TraceConfig::default()).expect("tracer");
    let ray_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("caller rays"),
        contents: bytemuck::cast_slice(rays),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let size = (rays.len() * size_of::<Hit>()) as u64;
    let hit_buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("caller hits"),
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("caller readback"),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = device.create_command_encoder(&Default::default());
    tracer
        .intersect_buffers(&scene, &ray_buf, &hit_buf, rays.len() as u32, &mut enc)
        .expect("record");
    enc.copy_buffer_to_buffer(&hit_buf, 0, &readback, 0, size);
    queue.submit([enc.finish()]);
    readback
        .slice(..)
        .map_async(wgpu::MapMode::Read, |r| r.expect("map"));
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("poll");
    let hits = bytemuck::pod_collect_to_vec(&readback.slice(..).get_mapped_range().expect("view"));
    tracer.check_status(&scene).expect("no kernel error");
    hits
}

fn bits(hits: &[Hit]) -> Vec<[u32; 4]> {
    hits.iter()
        .map(|h| [h.t.to_bits(), h.prim, h.u.to_bits(), h.v.to_bits()])
        .collect()
}

#[test]
fn callers_device_and_buffers_give_raypacks_hits() {
    let Some((own, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    let (tris, rays) = scene_and_rays();
    let adapter = same_adapter(own.name());
    let req = DeviceRequirements::for_adapter(&adapter).expect("requirements");
    let (device, queue) = open(&adapter, &req.descriptor(Some("caller")));
    let ctx = GpuContext::from_device(&device, &queue).expect("from_device");
    assert!(ctx.adapter().is_none());
    let got = trace_in_caller_buffers(&ctx, &tris, &rays);
    let want = trace_in_caller_buffers(own, &tris, &rays);
    assert!(got.iter().filter(|h| h.is_hit()).count() > rays.len() / 10);
    assert_eq!(bits(&got), bits(&want));
}

#[test]
fn without_optional_features_the_hits_are_the_same() {
    let Some((own, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    let (tris, rays) = scene_and_rays();
    let adapter = same_adapter(own.name());
    let desc = wgpu::DeviceDescriptor {
        required_features: wgpu::Features::empty(),
        ..DeviceRequirements::for_adapter(&adapter)
            .expect("requirements")
            .descriptor(Some("bare"))
    };
    let (device, queue) = open(&adapter, &desc);
    let ctx = GpuContext::from_device(&device, &queue).expect("from_device");
    assert!(!ctx.has_passthrough() && !ctx.has_subgroups() && !ctx.has_timestamps());
    let got = trace_in_caller_buffers(&ctx, &tris, &rays);
    let want = trace_in_caller_buffers(own, &tris, &rays);
    assert_eq!(bits(&got), bits(&want));
}

#[test]
fn a_device_below_a_required_limit_is_refused_by_name() {
    let Some((own, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    let adapter = same_adapter(own.name());
    let desc = wgpu::DeviceDescriptor {
        required_limits: wgpu::Limits {
            max_storage_buffers_per_shader_stage: 4,
            ..wgpu::Limits::downlevel_defaults()
        },
        ..Default::default()
    };
    let (device, queue) = open(&adapter, &desc);
    match GpuContext::from_device(&device, &queue) {
        Err(e @ GpuError::InsufficientLimit { .. }) => {
            assert!(
                e.to_string()
                    .contains("max_storage_buffers_per_shader_stage"),
                "{e}"
            );
        }
        other => panic!("expected InsufficientLimit, got {other:?}"),
    }
}
