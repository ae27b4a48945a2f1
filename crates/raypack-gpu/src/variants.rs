//! The shader variant space: every WGSL text a kernel can be composed as, and the one rule that
//! picks a scene's variant. `all_variants` (what `build.rs` validates) and
//! `ShaderVariant::for_scene` (what the tracer composes) are built from the same per-kernel
//! lists, and a test walks every scene shape to check that the second stays inside the first.
//!
//! Only what naga cannot take from an `override` is a variant: the length of a private array
//! (the ray stack), the number of storage bindings a scene is split across, the triangle
//! layout, and the packet reduction (subgroup operations need a capability). Everything else —
//! ray source, query, precision, chunk counts, workgroup size, the packet kernel's
//! workgroup-memory stack — is an override set at pipeline creation. This file is compiled by
//! `build.rs` too (through `#[path]`), so it depends on `std` only.

/// Stack capacities of the kernels whose stack size is a fixed step: `trace_plain` (the
/// baseline) takes the smallest not below the tree's need. The largest is the deepest tree any
/// kernel takes.
pub const STACK_SIZES: [u32; 3] = [32, 64, 128];

/// The kernels on `shaders/traverse.wgsl` get a stack of exactly what the tree can push, rounded
/// up to a multiple of this: +7 % over a 32-entry stack on the framed bunny (benches/NOTES.md
/// 2026-12-13).
pub const STACK_STEP: u32 = 4;

/// Most storage bindings one scene array (nodes or triangles) may be split across.
pub const MAX_CHUNKS: u32 = 4;

/// Stack entries a traverse.wgsl kernel gets for a tree whose ordered traversal pushes at most
/// `pushes` entries (depth − 1 for a binary tree).
pub const fn traverse_stack(pushes: u32) -> u32 {
    let n = if pushes == 0 { 1 } else { pushes };
    n.next_multiple_of(STACK_STEP)
}

/// Which entry point a variant holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ShaderKernel {
    /// `shaders/trace_plain.wgsl`, entry `trace_plain`: the unoptimised baseline.
    TracePlain,
    /// `shaders/trace_single.wgsl` (+ `traverse.wgsl`), entry `trace_single`.
    TraceSingle,
    /// `shaders/trace_subgroup.wgsl` (+ `traverse.wgsl`), entry `trace_subgroup`: packets of
    /// one subgroup with a lane-replicated stack (needs `Features::SUBGROUP`).
    TraceSubgroup,
    /// `shaders/trace_packet.wgsl`, entry `trace_packet`.
    TracePacket,
    /// `shaders/trace_wide.wgsl` (+ `traverse.wgsl`), entry `trace_wide`: one ray per
    /// invocation over a 4-wide BVH (`raypack_bvh::WideBvh`).
    TraceWide,
    /// `shaders/trace_instanced.wgsl` (+ `traverse.wgsl`), entry `trace_instanced`: one ray
    /// per invocation through a two-level structure (`raypack_gpu::InstancedAccel`).
    TraceInstanced,
    /// `shaders/trace_cwbvh.wgsl` (+ `traverse.wgsl`'s ray setup), entry `trace_cwbvh`: one
    /// ray per invocation over a compressed 8-wide BVH (`raypack_bvh::CwBvh`), its node array
    /// read as words.
    TraceCwbvh,
    /// `shaders/reduce_test.wgsl`, entry `reduce_test`: the packet reductions alone.
    ReduceTest,
}

/// How the packet kernel reduces votes across its workgroup.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ShaderReduction {
    /// `shaders/reduce_workgroup.wgsl`: workgroup memory only.
    Workgroup,
    /// `shaders/reduce_subgroup.wgsl`: subgroup operations plus workgroup atomics.
    Subgroup,
}

impl ShaderKernel {
    /// Every kernel.
    pub const ALL: [ShaderKernel; 8] = [
        ShaderKernel::TracePlain,
        ShaderKernel::TraceSingle,
        ShaderKernel::TraceSubgroup,
        ShaderKernel::TracePacket,
        ShaderKernel::TraceWide,
        ShaderKernel::TraceInstanced,
        ShaderKernel::TraceCwbvh,
        ShaderKernel::ReduceTest,
    ];

    /// The entry point's name (= the kernel's file name without `.wgsl`).
    pub fn entry_point(self) -> &'static str {
        match self {
            ShaderKernel::TracePlain => "trace_plain",
            ShaderKernel::TraceSingle => "trace_single",
            ShaderKernel::TraceSubgroup => "trace_subgroup",
            ShaderKernel::TracePacket => "trace_packet",
            ShaderKernel::TraceWide => "trace_wide",
            ShaderKernel::TraceInstanced => "trace_instanced",
            ShaderKernel::TraceCwbvh => "trace_cwbvh",
            ShaderKernel::ReduceTest => "reduce_test",
        }
    }

    /// True for the kernels built on `shaders/traverse.wgsl` (a private ray stack sized to the
    /// tree, which the own-SPIR-V path leaves uninitialised).
    pub fn on_traverse(self) -> bool {
        matches!(
            self,
            ShaderKernel::TraceSingle
                | ShaderKernel::TraceSubgroup
                | ShaderKernel::TraceWide
                | ShaderKernel::TraceInstanced
                | ShaderKernel::TraceCwbvh
        )
    }

    /// The reductions a variant of this kernel is composed with: a choice for the packet
    /// kernels, fixed for the others (subgroup for `trace_subgroup`, which votes with subgroup
    /// operations; workgroup, i.e. none, for the single-ray kernels).
    pub fn reductions(self) -> &'static [ShaderReduction] {
        match self {
            ShaderKernel::TracePacket | ShaderKernel::ReduceTest => {
                &[ShaderReduction::Workgroup, ShaderReduction::Subgroup]
            }
            ShaderKernel::TraceSubgroup => &[ShaderReduction::Subgroup],
            _ => &[ShaderReduction::Workgroup],
        }
    }

    /// The private-stack lengths this kernel's text is generated with; 0 alone where the
    /// kernel has no private stack (`trace_packet` sizes its workgroup stack by an override).
    pub fn stack_sizes(self) -> Vec<u32> {
        match self {
            k if k.on_traverse() => (1..=STACK_SIZES[2] / STACK_STEP)
                .map(|i| i * STACK_STEP)
                .collect(),
            ShaderKernel::TracePlain => STACK_SIZES.to_vec(),
            _ => vec![0],
        }
    }

    /// Storage bindings per scene array a variant may declare (none for `reduce_test`).
    pub fn chunk_bindings(self) -> std::ops::RangeInclusive<u32> {
        match self {
            ShaderKernel::ReduceTest => 0..=0,
            _ => 1..=MAX_CHUNKS,
        }
    }

    /// Whether a masked variant exists: every kernel that runs a leaf test of its own takes
    /// alpha-masked scenes (`trace_single`, `trace_subgroup` and `trace_wide` run
    /// `traverse.wgsl`'s; `trace_packet` and `trace_cwbvh` their own); `trace_plain` (the
    /// peers' kernel) and the instanced kernel refuse them.
    pub fn masks(self) -> &'static [bool] {
        match self {
            ShaderKernel::TraceSingle
            | ShaderKernel::TraceSubgroup
            | ShaderKernel::TracePacket
            | ShaderKernel::TraceWide
            | ShaderKernel::TraceCwbvh => &[false, true],
            _ => &[false],
        }
    }

    /// Whether a counting variant exists (every trace kernel).
    pub fn counts(self) -> &'static [bool] {
        match self {
            ShaderKernel::ReduceTest => &[false],
            _ => &[false, true],
        }
    }

    /// The triangle layouts a variant may read: the indexed layout is static and binary only.
    pub fn triangle_layouts(self) -> &'static [bool] {
        match self {
            ShaderKernel::TraceWide | ShaderKernel::TraceInstanced | ShaderKernel::ReduceTest => {
                &[false]
            }
            _ => &[false, true],
        }
    }
}

/// Everything that changes the WGSL text of a kernel (overrides do not).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ShaderVariant {
    pub kernel: ShaderKernel,
    pub reduction: ShaderReduction,
    /// Entries of the private ray stack (`const STACK_SIZE`); 0 for the kernels without one.
    pub stack_size: u32,
    /// Storage bindings declared per scene array; the chunks a scene uses (at most this many,
    /// `NODE_CHUNKS` / `TRI_CHUNKS`) are overrides, the unused bindings repeat the last chunk.
    pub chunk_bindings: u32,
    /// Triangles as `(i0, i1, i2, prim)` over shared positions (`GpuScene::new_indexed`)
    /// instead of 48-byte vertex triples; `load_tri` gathers the vertices.
    pub indexed_triangles: bool,
    /// The counting variant: the `/*stat …*/` markers of the kernels become counters written
    /// per ray to group 2 (`raypack bench --stats`); without it they stay comments, so the
    /// timed kernels' text is unchanged.
    pub stats: bool,
    /// The masked variant: every triangle hit passes `shaders/traverse_alpha.wgsl`'s alpha
    /// test (group 2) before it counts, in closest- and any-hit queries; only scenes with
    /// alpha-masked materials get it (`GpuScene::set_alpha_mask`), never with `stats`.
    pub alpha_mask: bool,
}

/// What of an uploaded scene decides its kernels' variant.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SceneShape {
    /// [`traverse_stack`] of the deepest tree uploaded so far.
    pub traverse_stack: u32,
    /// The [`STACK_SIZES`] entry the tree fits (the plain kernel's stack, the packet kernel's
    /// workgroup stack).
    pub stack_size: u32,
    /// `max(node chunks, triangle chunks)`.
    pub chunk_bindings: u32,
    pub indexed: bool,
    /// The scene has an alpha mask (`GpuScene::set_alpha_mask`).
    pub alpha_mask: bool,
}

impl ShaderVariant {
    /// The variant of `kernel` the tracer composes for `scene` (the one rule: a test checks
    /// that it lands in [`all_variants`] for every shape a scene can have).
    pub fn for_scene(
        kernel: ShaderKernel,
        reduction: ShaderReduction,
        scene: &SceneShape,
    ) -> ShaderVariant {
        let reductions = kernel.reductions();
        let reduction = if reductions.contains(&reduction) {
            reduction
        } else {
            reductions[0]
        };
        let stack_size = match kernel {
            k if k.on_traverse() => scene.traverse_stack,
            ShaderKernel::TracePlain => scene.stack_size,
            _ => 0,
        };
        ShaderVariant {
            kernel,
            reduction,
            stack_size,
            chunk_bindings: scene.chunk_bindings,
            indexed_triangles: scene.indexed,
            stats: false,
            alpha_mask: scene.alpha_mask,
        }
    }

    /// The same variant with the work counters on or off.
    pub fn with_stats(self, stats: bool) -> ShaderVariant {
        ShaderVariant { stats, ..self }
    }

    /// The entry point's name.
    pub fn entry_point(&self) -> &'static str {
        self.kernel.entry_point()
    }

    /// True when the source uses subgroup built-ins (needs `Features::SUBGROUP`).
    pub fn uses_subgroups(&self) -> bool {
        self.reduction == ShaderReduction::Subgroup
    }

    /// A short human-readable name, for labels and error messages.
    pub fn label(&self) -> String {
        format!(
            "{}[{:?},stack={},bindings×{}{}{}{}]",
            self.entry_point(),
            self.reduction,
            self.stack_size,
            self.chunk_bindings,
            if self.indexed_triangles {
                " indexed"
            } else {
                ""
            },
            if self.stats { " counting" } else { "" },
            if self.alpha_mask { " masked" } else { "" }
        )
    }
}

/// Every variant the runtime can compose, each once: what `build.rs` validates.
pub fn all_variants() -> Vec<ShaderVariant> {
    let mut out = Vec::new();
    for kernel in ShaderKernel::ALL {
        for &reduction in kernel.reductions() {
            for stack_size in kernel.stack_sizes() {
                for chunk_bindings in kernel.chunk_bindings() {
                    for &indexed_triangles in kernel.triangle_layouts() {
                        for &stats in kernel.counts() {
                            for &alpha_mask in kernel.masks() {
                                if stats && alpha_mask {
                                    continue;
                                }
                                out.push(ShaderVariant {
                                    kernel,
                                    reduction,
                                    stack_size,
                                    chunk_bindings,
                                    indexed_triangles,
                                    stats,
                                    alpha_mask,
                                });
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_variant_the_runtime_composes_is_validated_at_build_time() {
        let validated: std::collections::HashSet<ShaderVariant> =
            all_variants().into_iter().collect();
        assert_eq!(validated.len(), all_variants().len(), "duplicates");
        // Every shape an upload can produce: any push count up to the largest stack (binary
        // trees push depth − 1, wide trees up to 3 a level; deeper trees are refused), every
        // fixed stack step, every binding count, both layouts, with and without a mask.
        let mut checked = 0;
        for pushes in 0..=STACK_SIZES[2] {
            for stack_size in STACK_SIZES {
                for chunk_bindings in 1..=MAX_CHUNKS {
                    for (indexed, alpha_mask) in
                        [(false, false), (true, false), (false, true), (true, true)]
                    {
                        let shape = SceneShape {
                            traverse_stack: traverse_stack(pushes),
                            stack_size,
                            chunk_bindings,
                            indexed,
                            alpha_mask,
                        };
                        for kernel in ShaderKernel::ALL {
                            if kernel == ShaderKernel::ReduceTest
                                || !kernel.triangle_layouts().contains(&indexed)
                            {
                                continue;
                            }
                            for reduction in [ShaderReduction::Workgroup, ShaderReduction::Subgroup]
                            {
                                for stats in [false, true] {
                                    // The tracer refuses these (Tracer::pipeline).
                                    if alpha_mask && (stats || !kernel.masks().contains(&true)) {
                                        continue;
                                    }
                                    let v = ShaderVariant::for_scene(kernel, reduction, &shape)
                                        .with_stats(stats);
                                    assert!(
                                        validated.contains(&v),
                                        "{} (for {shape:?}) is not validated by build.rs",
                                        v.label()
                                    );
                                    checked += 1;
                                }
                            }
                        }
                    }
                }
            }
        }
        assert!(checked > 0);
        // The packet reductions alone (`run_packet_reduce`).
        for reduction in [ShaderReduction::Workgroup, ShaderReduction::Subgroup] {
            assert!(validated.contains(&crate::reduce::reduce_variant(reduction)));
        }
    }

    #[test]
    fn traverse_stacks_are_exact_steps() {
        assert_eq!(traverse_stack(0), 4);
        assert_eq!(traverse_stack(19), 20);
        assert_eq!(traverse_stack(20), 20);
        assert_eq!(traverse_stack(21), 24);
        assert_eq!(traverse_stack(STACK_SIZES[2]), STACK_SIZES[2]);
    }
}
