//! Every Rust struct shared with WGSL has the size and member offsets of its WGSL twin in
//! `shaders/types.wgsl`, as naga lays it out (a test, not a comment, keeps them equal), and a
//! composed source maps its lines back to the files they come from.

use std::mem::{offset_of, size_of};

use naga::{Module, TypeInner};
use raypack_bvh::{BvhNode, GpuTriangle, Hit, Ray};
use raypack_gpu::compose::{self, ShaderKernel, ShaderReduction, ShaderVariant};
use raypack_gpu::{CameraParams, TraceParams};

fn module() -> Module {
    // types.wgsl uses generated constants, so parse a composed kernel that includes it.
    let v = ShaderVariant {
        kernel: ShaderKernel::TraceSingle,
        reduction: ShaderReduction::Workgroup,
        stack_size: compose::STACK_SIZES[0],
        chunk_bindings: 1,
        indexed_triangles: false,
        stats: false,
        alpha_mask: false,
    };
    let src = compose::compose(&v).source;
    naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{}", e.emit_to_string(&src)))
}

/// (size, [(member, offset)]) of the WGSL struct `name`.
fn wgsl_layout(m: &Module, name: &str) -> (u32, Vec<(String, u32)>) {
    for (_, ty) in m.types.iter() {
        if ty.name.as_deref() == Some(name)
            && let TypeInner::Struct { members, span } = &ty.inner
        {
            let ms = members
                .iter()
                .map(|mb| (mb.name.clone().unwrap_or_default(), mb.offset))
                .collect();
            return (*span, ms);
        }
    }
    panic!("struct {name} not found in the composed WGSL");
}

fn check(m: &Module, wgsl: &str, rust_size: usize, rust: &[(&str, usize)]) {
    let (size, members) = wgsl_layout(m, wgsl);
    assert_eq!(
        size as usize, rust_size,
        "{wgsl}: WGSL size {size}, Rust size {rust_size}"
    );
    assert_eq!(
        members.len(),
        rust.len(),
        "{wgsl}: member count differs: {members:?}"
    );
    for ((wn, wo), (rn, ro)) in members.iter().zip(rust) {
        assert_eq!(wn, rn, "{wgsl}: member names differ");
        assert_eq!(
            *wo as usize, *ro,
            "{wgsl}.{wn}: WGSL offset {wo}, Rust offset {ro}"
        );
    }
}

#[test]
fn shared_structs_match_their_wgsl_twins() {
    let m = module();
    check(
        &m,
        "BvhNode",
        size_of::<BvhNode>(),
        &[
            ("min", offset_of!(BvhNode, min)),
            ("left_or_first", offset_of!(BvhNode, left_or_first)),
            ("max", offset_of!(BvhNode, max)),
            ("count", offset_of!(BvhNode, count)),
        ],
    );
    check(
        &m,
        "Triangle",
        size_of::<GpuTriangle>(),
        &[
            ("v0", offset_of!(GpuTriangle, v0)),
            ("v1", offset_of!(GpuTriangle, v1)),
            ("v2", offset_of!(GpuTriangle, v2)),
        ],
    );
    check(
        &m,
        "Ray",
        size_of::<Ray>(),
        &[
            ("origin", offset_of!(Ray, origin)),
            ("tmin", offset_of!(Ray, tmin)),
            ("dir", offset_of!(Ray, dir)),
            ("tmax", offset_of!(Ray, tmax)),
        ],
    );
    check(
        &m,
        "Hit",
        size_of::<Hit>(),
        &[
            ("t", offset_of!(Hit, t)),
            ("prim", offset_of!(Hit, prim)),
            ("u", offset_of!(Hit, u)),
            ("v", offset_of!(Hit, v)),
        ],
    );
    check(
        &m,
        "TraceParams",
        size_of::<TraceParams>(),
        &[
            ("ray_count", offset_of!(TraceParams, ray_count)),
            ("node_count", offset_of!(TraceParams, node_count)),
            ("iteration_cap", offset_of!(TraceParams, iteration_cap)),
            ("node_chunk_len", offset_of!(TraceParams, node_chunk_len)),
            ("tri_chunk_len", offset_of!(TraceParams, tri_chunk_len)),
            ("tri_count", offset_of!(TraceParams, tri_count)),
            ("pad0", offset_of!(TraceParams, pad0)),
            ("pad1", offset_of!(TraceParams, pad1)),
        ],
    );
    check(
        &m,
        "CameraParams",
        size_of::<CameraParams>(),
        &[
            ("eye", offset_of!(CameraParams, eye)),
            ("width", offset_of!(CameraParams, width)),
            ("forward", offset_of!(CameraParams, forward)),
            ("height", offset_of!(CameraParams, height)),
            ("right", offset_of!(CameraParams, right)),
            ("first_row", offset_of!(CameraParams, first_row)),
            ("up", offset_of!(CameraParams, up)),
            ("full_height", offset_of!(CameraParams, full_height)),
        ],
    );
}

#[test]
fn composed_errors_map_back_to_files() {
    // A line inside trace_single.wgsl of the composed source maps back to that file.
    let v = ShaderVariant {
        kernel: ShaderKernel::TraceSingle,
        reduction: ShaderReduction::Workgroup,
        stack_size: 64,
        chunk_bindings: 3,
        indexed_triangles: false,
        stats: false,
        alpha_mask: false,
    };
    let c = compose::compose(&v);
    let line = c
        .source
        .lines()
        .position(|l| l.starts_with("fn trace_ray("))
        .expect("trace_ray in the composed source") as u32
        + 1;
    let (file, l) = c.locate(line);
    assert_eq!(file, "shaders/trace_single.wgsl");
    let text = include_str!("../../../shaders/trace_single.wgsl");
    assert!(
        text.lines()
            .nth(l as usize - 1)
            .is_some_and(|s| s.starts_with("fn trace_ray("))
    );
    assert!(c.source.contains("const STACK_SIZE: u32 = 64u;"));
    assert!(
        c.source
            .contains("var<storage, read> tris2: array<Triangle>;")
    );
}
