//! The GPU context a test binary shares, and the lock that runs its GPU tests one at a time.
//! A missing adapter fails the tests unless `RAYPACK_GPU_TESTS=off`, which skips them with a
//! notice.

use std::sync::{Mutex, MutexGuard, OnceLock, PoisonError};

use raypack_gpu::{ContextOptions, GpuContext};

/// The shared context and a lock that runs the GPU tests one at a time (lavapipe and the CPU
/// reference share the cores; interleaving them only thrashes), or `None` (with a notice) when
/// GPU tests are turned off.
pub fn gpu() -> Option<(&'static GpuContext, MutexGuard<'static, ()>)> {
    static LOCK: Mutex<()> = Mutex::new(());
    let ctx = context()?;
    Some((ctx, LOCK.lock().unwrap_or_else(PoisonError::into_inner)))
}

/// The shared context, or `None` (with a notice) when `RAYPACK_GPU_TESTS=off`; panics with
/// what to install when there is no adapter.
pub fn context() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| {
        if crate::gpu_tests_off() {
            // Written past the test harness's capture so the skip is visible in every run.
            use std::io::Write as _;
            let _ = writeln!(
                std::io::stderr(),
                "RAYPACK_GPU_TESTS=off: skipping the GPU tests"
            );
            return None;
        }
        match GpuContext::new(&ContextOptions::default()) {
            Ok(c) => Some(c),
            Err(e) => panic!(
                "no GPU adapter ({e}); install a Vulkan driver (Debian: mesa-vulkan-drivers) or \
                 set RAYPACK_GPU_TESTS=off to skip the GPU tests"
            ),
        }
    })
    .as_ref()
}

/// Runs a caller's compute kernel the way an embedder would: `source` (the caller's WGSL, with
/// the module's appended) has entry `main` at `@workgroup_size(64)`, `rays_in` at group 0
/// binding 0 (read-only) and one read-write `u32` array per `out_words` entry at bindings
/// 1, 2, …, each `out_words[k] × rays.len()` words; the module's `layout` and `bind_group`
/// sit at `group`. One invocation a ray; returns every output array.
pub fn run_user_kernel(
    ctx: &GpuContext,
    source: &str,
    group: u32,
    layout: &wgpu::BindGroupLayout,
    bind_group: &wgpu::BindGroup,
    rays: &[raypack_bvh::Ray],
    out_words: &[u64],
) -> Vec<Vec<u32>> {
    use wgpu::util::DeviceExt as _;
    let device = ctx.device();
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("user kernel"),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let storage = |binding: u32| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage {
                read_only: binding == 0,
            },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let entries: Vec<_> = (0..=out_words.len() as u32).map(storage).collect();
    let own = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: None,
        entries: &entries,
    });
    let mut groups: Vec<Option<&wgpu::BindGroupLayout>> = vec![None; group as usize + 1];
    groups[0] = Some(&own);
    groups[group as usize] = Some(layout);
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: None,
        bind_group_layouts: &groups,
        immediate_size: 0,
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("user kernel"),
        layout: Some(&pipeline_layout),
        module: &shader,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    let n = rays.len() as u64;
    let ray_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: bytemuck::cast_slice(rays),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let outs: Vec<wgpu::Buffer> = out_words
        .iter()
        .map(|w| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: None,
                size: n * w * 4,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            })
        })
        .collect();
    let bg_entries: Vec<wgpu::BindGroupEntry<'_>> = std::iter::once(&ray_buf)
        .chain(&outs)
        .enumerate()
        .map(|(k, b)| wgpu::BindGroupEntry {
            binding: k as u32,
            resource: b.as_entire_binding(),
        })
        .collect();
    let bg = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &own,
        entries: &bg_entries,
    });
    let mut enc = device.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bg, &[]);
        pass.set_bind_group(group, bind_group, &[]);
        pass.dispatch_workgroups(n.div_ceil(64) as u32, 1, 1);
    }
    ctx.queue().submit([enc.finish()]);
    outs.iter()
        .zip(out_words)
        .map(|(b, w)| {
            let bytes = ctx
                .read_buffer(b, n * w * 4)
                .expect("read the kernel's output");
            bytemuck::pod_collect_to_vec(&bytes)
        })
        .collect()
}
