//! The packet reductions run alone (`shaders/reduce_test.wgsl`), so that the tests can check
//! both paths on crafted lane patterns independently of traversal.

use raypack_gpu::compose::{self, ShaderKernel, ShaderReduction, ShaderVariant};
use raypack_gpu::{GpuContext, Reduction};
use wgpu::util::DeviceExt as _;

/// One lane's inputs: two flags to OR and a vote to sum.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LaneVote {
    pub a: bool,
    pub b: bool,
    pub vote: i32,
}

/// Runs `packet_reduce` over `lanes` in workgroups of `workgroup_size` lanes (the length must
/// be a multiple of it). For each workgroup returns two results of `(OR a, OR b, Σ vote)`: the
/// first call on `(a, b, vote)`, the second on `(b, a, -vote)` in the same invocation (which
/// checks that the reduction state is reset between calls).
pub fn run_packet_reduce(
    ctx: &GpuContext,
    reduction: Reduction,
    workgroup_size: u32,
    lanes: &[LaneVote],
) -> Result<Vec<[[i32; 3]; 2]>, String> {
    let wg = workgroup_size as usize;
    if wg == 0 || !lanes.len().is_multiple_of(wg) || workgroup_size > compose::MAX_WG_SIZE {
        return Err(format!(
            "{} lanes are not whole workgroups of {wg}",
            lanes.len()
        ));
    }
    if reduction == Reduction::Subgroup && !ctx.has_subgroups() {
        return Err("the subgroup reduction needs SUBGROUP".into());
    }
    let groups = lanes.len() / wg;
    let variant = ShaderVariant {
        kernel: ShaderKernel::ReduceTest,
        reduction: match reduction {
            Reduction::Subgroup => ShaderReduction::Subgroup,
            Reduction::Workgroup => ShaderReduction::Workgroup,
        },
        stack_size: 0,
        chunk_bindings: 0,
        indexed_triangles: false,
        stats: false,
        alpha_mask: false,
    };
    let input: Vec<[i32; 4]> = lanes
        .iter()
        .map(|l| [i32::from(l.a), i32::from(l.b), l.vote, 0])
        .collect();
    let out_bytes = (groups.max(1) * 2 * 16) as u64;
    let device = ctx.device();
    let max = device.limits().max_compute_workgroups_per_dimension as usize;
    let (gx, gy) = (groups.clamp(1, max), groups.div_ceil(max).max(1));
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("raypack reduce_test"),
        source: wgpu::ShaderSource::Wgsl(compose::compose(&variant).source.into()),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("raypack reduce_test"),
        layout: None,
        module: &module,
        entry_point: Some("reduce_test"),
        compilation_options: wgpu::PipelineCompilationOptions {
            constants: &[("WG_SIZE", f64::from(workgroup_size))],
            zero_initialize_workgroup_memory: true,
        },
        cache: None,
    });
    let in_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("reduce lanes"),
        contents: bytemuck::cast_slice(&input),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let out = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("reduce out"),
        size: out_bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let bg = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("reduce"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: in_buf.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: out.as_entire_binding(),
            },
        ],
    });
    let mut enc = device.create_command_encoder(&Default::default());
    if groups > 0 {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bg, &[]);
        pass.dispatch_workgroups(gx as u32, gy as u32, 1);
    }
    ctx.queue().submit([enc.finish()]);
    let data: Vec<[i32; 4]> = bytemuck::pod_collect_to_vec(
        &ctx.read_buffer(&out, out_bytes)
            .map_err(|e| e.to_string())?,
    );
    Ok((0..groups)
        .map(|g| {
            let r = |k: usize| [data[2 * g + k][0], data[2 * g + k][1], data[2 * g + k][2]];
            [r(0), r(1)]
        })
        .collect())
}
