//! What a [`Tracer`](crate::Tracer) runs: the kernel, the packet reduction, the query, and the
//! configuration that selects a kernel variant.

use raypack_bvh::traverse::TraceOptions;

use crate::GpuContext;

/// Which traversal kernel runs. Speeds are measured in benches/NOTES.md (2026-12-13): `Single`
/// is the fastest everywhere measured, on every ray type.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// `trace_single`: one ray per invocation, private stack, child pairs read as one 64-byte
    /// node with each child's reference carried (`shaders/traverse.wgsl`).
    #[default]
    Single,
    /// `trace_packet`: a workgroup per packet (Günther et al. 2007), one shared stack in
    /// workgroup memory, votes reduced by [`Reduction`].
    Packet,
    /// `trace_plain`: the unoptimised single-ray baseline every benchmark reports next to the
    /// others (the peers' "plain kernel" floor).
    Plain,
    /// `trace_subgroup`: packets of one subgroup, a stack replicated in every lane (no
    /// barriers, no workgroup memory), falling back to the single-ray loop as soon as one lane
    /// leaves the packet (needs `Features::SUBGROUP`).
    Subgroup,
    /// `trace_wide`: one ray per invocation over a 4-wide BVH (a scene uploaded with
    /// [`GpuScene::new_wide`](crate::GpuScene::new_wide)): half the steps of the binary tree,
    /// four box tests per step; 0.81–1.03× `Single` (a negative result kept as the base of a
    /// compressed wide BVH).
    Wide,
    /// `trace_cwbvh`: one ray per invocation over a compressed 8-wide BVH of 80-byte nodes (a
    /// scene uploaded with [`GpuScene::new_cwbvh`](crate::GpuScene::new_cwbvh)): children in
    /// octant order, so no sort; node groups and triangle masks on the stack.
    Cwbvh,
}

/// How `trace_packet` reduces its votes (ignored by the other kernels).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Reduction {
    /// Subgroup operations (`Features::SUBGROUP`) combined across subgroups by atomics.
    Subgroup,
    /// Workgroup memory only; always available.
    #[default]
    Workgroup,
}

impl Reduction {
    /// [`Reduction::Subgroup`] when the device has subgroups, else [`Reduction::Workgroup`].
    pub fn best(ctx: &GpuContext) -> Self {
        if ctx.has_subgroups() {
            Self::Subgroup
        } else {
            Self::Workgroup
        }
    }
}

/// Closest hit or any hit (occlusion).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Query {
    #[default]
    Closest,
    Any,
}

impl Query {
    /// The hits and bits bindings (3 and 4 of group 0) of a dispatch answering into `out`: the
    /// binding this query does not write gets its stand-in.
    pub(crate) fn outputs<'a>(
        self,
        out: &'a wgpu::Buffer,
        unused_hits: &'a wgpu::Buffer,
        unused_bits: &'a wgpu::Buffer,
    ) -> (&'a wgpu::Buffer, &'a wgpu::Buffer) {
        match self {
            Query::Closest => (out, unused_bits),
            Query::Any => (unused_hits, out),
        }
    }
}

/// Everything that selects a kernel variant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TraceConfig {
    pub kernel: Kernel,
    pub reduction: Reduction,
    /// Triangle test and slab conservativeness, as for the CPU reference. The standard test
    /// takes fma slabs in the kernels on `shaders/traverse.wgsl` (+11–21 %, benches/NOTES.md
    /// 2026-12-13); watertight and robust keep the CPU's exact, conservative slabs.
    pub options: TraceOptions,
    /// Invocations per workgroup; the packet size of [`Kernel::Packet`].
    pub workgroup_size: u32,
    /// Width of the pixel tile a workgroup covers for camera rays; must divide
    /// `workgroup_size` (tile height = `workgroup_size / tile_width`).
    pub tile_width: u32,
    /// wgpu's shader runtime checks (buffer bounds clamping, loop bounding, integer-division
    /// guards). `false` creates the modules with `create_shader_module_trusted` and
    /// [`wgpu::ShaderRuntimeChecks::unchecked`]: sound because every index the kernels read
    /// through comes from a tree that passed `validate()` before upload (child and triangle
    /// ranges in bounds), ray indices are checked against the ray count, and every loop is
    /// bounded by `params.iteration_cap` or a constant. +2–8 % (benches/NOTES.md 2026-12-13).
    pub bounds_checks: bool,
    /// Leave the private ray stack of the kernels on `shaders/traverse.wgsl` uninitialised,
    /// where the device has `Features::PASSTHROUGH_SHADERS`: WGSL zero-fills it for every ray
    /// that enters the root and no WGSL construct avoids that, so raypack compiles the kernel
    /// with its own naga call, removes the stack's initializer from the SPIR-V and hands it to
    /// the driver as it is (`src/spirv.rs`). Sound because an entry is read only below the stack
    /// pointer, which starts at 0: every entry read was pushed first. +2–10 %, identical hits
    /// (benches/NOTES.md 2026-12-13). `false`, like a device without passthrough, takes wgpu's
    /// shader path with the zero-filled stack (so tests can check that path too).
    pub uninit_stack: bool,
}

impl Default for TraceConfig {
    /// Single-ray kernel, workgroups of 64 (8×8 tiles), standard triangle test.
    fn default() -> Self {
        Self {
            kernel: Kernel::Single,
            reduction: Reduction::Workgroup,
            options: TraceOptions::default(),
            workgroup_size: 64,
            tile_width: 8,
            bounds_checks: true,
            uninit_stack: true,
        }
    }
}

impl TraceConfig {
    /// The packet kernel with the given reduction and packet size (tiles `8 × size / 8`).
    pub fn packet(reduction: Reduction, packet_size: u32) -> Self {
        Self {
            kernel: Kernel::Packet,
            reduction,
            workgroup_size: packet_size,
            tile_width: 8.min(packet_size.max(1)),
            ..Self::default()
        }
    }

    /// The usual configuration of `kernel` on this device: packets of 64 (8×8 tiles) with the
    /// best reduction for [`Kernel::Packet`], workgroups of 64 for the others.
    pub fn for_kernel(kernel: Kernel, ctx: &GpuContext) -> Self {
        match kernel {
            Kernel::Packet => Self::packet(Reduction::best(ctx), 64),
            k => Self {
                kernel: k,
                ..Self::default()
            },
        }
    }

    /// Every binary-tree kernel (and each reduction of the workgroup packet kernel) this device
    /// runs, with a short name: what `raypack verify` and the GPU examples check against the
    /// CPU. Where the defaults compile through raypack's own SPIR-V, wgpu's shader path (the
    /// fallback of devices without passthrough) is listed too.
    pub fn every_kernel(ctx: &GpuContext) -> Vec<(&'static str, Self)> {
        let mut v = vec![
            ("plain", Self::for_kernel(Kernel::Plain, ctx)),
            ("single", Self::for_kernel(Kernel::Single, ctx)),
            ("packet/workgroup", Self::packet(Reduction::Workgroup, 64)),
        ];
        if ctx.has_subgroups() {
            v.push(("packet/subgroup", Self::packet(Reduction::Subgroup, 64)));
            v.push(("subgroup", Self::for_kernel(Kernel::Subgroup, ctx)));
        }
        if ctx.has_passthrough() {
            let wgpu_path = |kernel| Self {
                uninit_stack: false,
                ..Self::for_kernel(kernel, ctx)
            };
            v.push(("single/wgpu-path", wgpu_path(Kernel::Single)));
            if ctx.has_subgroups() {
                v.push(("subgroup/wgpu-path", wgpu_path(Kernel::Subgroup)));
            }
        }
        v
    }

    #[must_use]
    pub fn with_options(mut self, options: TraceOptions) -> Self {
        self.options = options;
        self
    }
}
