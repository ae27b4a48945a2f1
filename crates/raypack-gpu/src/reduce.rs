//! The variant of the packet reductions alone (`shaders/reduce_test.wgsl`), which the tests
//! run on crafted lane patterns (tests/gpu/reduce.rs) and `build.rs` validates.

use crate::compose::{ShaderKernel, ShaderReduction, ShaderVariant};

/// The variant of `reduce_test.wgsl` with `reduction` (no scene, no stack).
pub(crate) fn reduce_variant(reduction: ShaderReduction) -> ShaderVariant {
    ShaderVariant {
        kernel: ShaderKernel::ReduceTest,
        reduction,
        stack_size: 0,
        chunk_bindings: 0,
        indexed_triangles: false,
        stats: false,
        alpha_mask: false,
    }
}
