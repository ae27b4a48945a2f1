//! WGSL composition: WGSL has no `#include`, so every kernel variant is assembled here from the
//! modules in `shaders/` plus a generated prelude (constants, and the scene bindings whose count
//! is a variant). This file and `variants.rs` are compiled twice: as part of `raypack_gpu` and,
//! through `#[path]`, by `build.rs`, which validates every variant with naga — so the runtime
//! and the build check compose byte-identical sources. They depend on `std` only.
//!
//! Constants flow one way, Rust → WGSL: sizes that naga 30 cannot take from an `override`
//! (private array lengths such as the traversal stack) are generated as `const`s; flags,
//! counts and workgroup sizes are `override`s (`shaders/overrides.wgsl`) set at pipeline
//! creation.

use std::fmt::Write as _;

pub use crate::variants::{
    MAX_CHUNKS, STACK_SIZES, STACK_STEP, SceneShape, ShaderKernel, ShaderReduction, ShaderVariant,
    all_variants, traverse_stack,
};

/// Binding index of the first triangle chunk in group 1 (node chunks start at 0).
pub const TRI_BINDING_BASE: u32 = 8;

/// Binding of the shared vertex positions of the indexed (compact) triangle layout.
pub const VERTEX_BINDING: u32 = TRI_BINDING_BASE + MAX_CHUNKS;

/// The primitive index of a miss (`raypack_bvh::INVALID_PRIM`).
pub const INVALID_PRIM: u32 = u32::MAX;

/// `left_or_first` of an unused slot of a 4-wide node (`raypack_bvh::wide::EMPTY_SLOT`).
pub const EMPTY_SLOT: u32 = u32::MAX;

/// Index of the error bits in the status buffer.
pub const STATUS_ERRORS: u32 = 0;
/// Index of the largest loop iteration count in the status buffer.
pub const STATUS_MAX_ITERATIONS: u32 = 1;
/// Error bit: a traversal loop exceeded its iteration cap (a corrupt BVH).
pub const STATUS_ITERATION_CAP: u32 = 1;
/// Error bit: a traversal stack overflowed (a BVH deeper than checked).
pub const STATUS_STACK_OVERFLOW: u32 = 2;
/// Words in the status buffer.
pub const STATUS_WORDS: u32 = 4;

/// `1 + 2·γ(3)`, `γ(n) = n·ε / (1 - n·ε)`, `ε = 2⁻²⁴`: Ize 2013's far-distance scale.
pub const IZE_FAR_SCALE: f32 = {
    let e = f32::EPSILON * 0.5;
    1.0 + 2.0 * ((3.0 * e) / (1.0 - 3.0 * e))
};

/// Bind group of the counting variants' per-ray counters (`ray_stats`, binding 0).
pub const STATS_GROUP: u32 = 2;

/// Bind group of the masked variants' alpha data (`shaders/traverse_alpha.wgsl`: per-triangle
/// records at binding 0, packed textures at 1); a variant is never both masked and counting.
pub const ALPHA_GROUP: u32 = 2;

/// The leaf test's hit condition in `shaders/traverse.wgsl`, `shaders/trace_packet.wgsl` and
/// `shaders/trace_cwbvh.wgsl`, which the masked variant extends with the alpha test (the same
/// line, so `locate` stays exact).
const HIT_TEST: &str = "if h.x != f32_inf() {";
const MASKED_HIT_TEST: &str = "if h.x != f32_inf() && alpha_pass(tri_prim(tri), h.y, h.z) {";
/// The same condition calling the caller's filter (the WGSL module's hit filter hook):
/// `rp_filter(prim, u, v)`, or for the two-level kernel `rp_filter_instance(instance, prim, u,
/// v)` with the instance `trace_instanced.wgsl` keeps in `hit_instance`.
const FILTERED_HIT_TEST: &str = "if h.x != f32_inf() && rp_filter(tri_prim(tri), h.y, h.z) {";
const FILTERED_INSTANCE_HIT_TEST: &str =
    "if h.x != f32_inf() && rp_filter_instance(hit_instance, tri_prim(tri), h.y, h.z) {";

/// `source` (a composed kernel) with every leaf test's hit condition calling the caller's
/// filter ([`FILTERED_HIT_TEST`]; `instanced`: [`FILTERED_INSTANCE_HIT_TEST`]); `None` when it
/// has no leaf test.
pub(crate) fn with_hit_filter(source: &str, instanced: bool) -> Option<String> {
    let call = if instanced {
        FILTERED_INSTANCE_HIT_TEST
    } else {
        FILTERED_HIT_TEST
    };
    source
        .contains(HIT_TEST)
        .then(|| source.replace(HIT_TEST, call))
}

/// Largest workgroup (packet) size the workgroup-memory reduction supports.
pub const MAX_WG_SIZE: u32 = 1024;

/// One module's lines inside a composed source.
#[derive(Clone, Debug)]
struct Segment {
    file: &'static str,
    /// 1-based line of the composed source where this module starts.
    first_line: u32,
    lines: u32,
}

/// A composed WGSL source with the map back to its files.
#[derive(Clone, Debug)]
pub struct Composed {
    pub source: String,
    segments: Vec<Segment>,
    /// Expand the `/*stat …*/` markers of pushed modules into counters.
    stats: bool,
}

impl Composed {
    /// The file and 1-based line a 1-based line of the composed source comes from.
    pub fn locate(&self, line: u32) -> (&'static str, u32) {
        for s in &self.segments {
            if line >= s.first_line && line < s.first_line + s.lines {
                return (s.file, line - s.first_line + 1);
            }
        }
        ("<composed>", line)
    }

    fn push(&mut self, file: &'static str, text: &str) {
        let first_line = self.source.lines().count() as u32 + 1;
        let mut text = if self.stats {
            expand_stats(text)
        } else {
            text.to_string()
        };
        if !text.ends_with('\n') {
            text.push('\n');
        }
        let lines = text.lines().count() as u32;
        self.source.push_str(&text);
        self.segments.push(Segment {
            file,
            first_line,
            lines,
        });
    }
}

macro_rules! shader {
    ($name:literal) => {
        (
            concat!("shaders/", $name),
            include_str!(concat!("../../../shaders/", $name)),
        )
    };
}

const TYPES: (&str, &str) = shader!("types.wgsl");
const OVERRIDES: (&str, &str) = shader!("overrides.wgsl");
const RAY_BOX: (&str, &str) = shader!("ray_box.wgsl");
const RAY_TRI: (&str, &str) = shader!("ray_tri.wgsl");
const IO: (&str, &str) = shader!("io.wgsl");
const RAY_SOURCE: (&str, &str) = shader!("ray_source.wgsl");
const REDUCE_WORKGROUP: (&str, &str) = shader!("reduce_workgroup.wgsl");
const REDUCE_SUBGROUP: (&str, &str) = shader!("reduce_subgroup.wgsl");
const TRAVERSE: (&str, &str) = shader!("traverse.wgsl");
const TRACE_PLAIN: (&str, &str) = shader!("trace_plain.wgsl");
const TRACE_SINGLE: (&str, &str) = shader!("trace_single.wgsl");
const TRACE_SUBGROUP: (&str, &str) = shader!("trace_subgroup.wgsl");
const TRACE_PACKET: (&str, &str) = shader!("trace_packet.wgsl");
const TRACE_WIDE: (&str, &str) = shader!("trace_wide.wgsl");
const TRACE_INSTANCED: (&str, &str) = shader!("trace_instanced.wgsl");
const TRACE_CWBVH: (&str, &str) = shader!("trace_cwbvh.wgsl");
const REDUCE_TEST: (&str, &str) = shader!("reduce_test.wgsl");
const TRAVERSE_ALPHA: (&str, &str) = shader!("traverse_alpha.wgsl");
const TEXTURE_BILINEAR: (&str, &str) = shader!("texture_bilinear.wgsl");
const TRACE_ENTRY: (&str, &str) = shader!("trace_entry.wgsl");

/// Every WGSL file composition reads (for `build.rs`'s `rerun-if-changed`).
pub const SHADER_FILES: [&str; 20] = [
    TYPES.0,
    OVERRIDES.0,
    RAY_BOX.0,
    RAY_TRI.0,
    IO.0,
    RAY_SOURCE.0,
    REDUCE_WORKGROUP.0,
    REDUCE_SUBGROUP.0,
    TRAVERSE.0,
    TRACE_PLAIN.0,
    TRACE_SINGLE.0,
    TRACE_SUBGROUP.0,
    TRACE_PACKET.0,
    TRACE_WIDE.0,
    TRACE_INSTANCED.0,
    TRACE_CWBVH.0,
    REDUCE_TEST.0,
    TRAVERSE_ALPHA.0,
    TEXTURE_BILINEAR.0,
    TRACE_ENTRY.0,
];

/// The generated constants every variant starts with.
fn prelude_constants(v: &ShaderVariant) -> String {
    let mut s = String::from("// Generated by raypack_gpu::compose from Rust constants.\n");
    if v.stack_size > 0 {
        let _ = writeln!(s, "const STACK_SIZE: u32 = {}u;", v.stack_size);
    }
    let _ = writeln!(s, "const INVALID_PRIM: u32 = {INVALID_PRIM}u;");
    let _ = writeln!(s, "const STATUS_ERRORS: u32 = {STATUS_ERRORS}u;");
    let _ = writeln!(
        s,
        "const STATUS_MAX_ITERATIONS: u32 = {STATUS_MAX_ITERATIONS}u;"
    );
    let _ = writeln!(
        s,
        "const STATUS_ITERATION_CAP: u32 = {STATUS_ITERATION_CAP}u;"
    );
    let _ = writeln!(
        s,
        "const STATUS_STACK_OVERFLOW: u32 = {STATUS_STACK_OVERFLOW}u;"
    );
    // `{:?}` prints the shortest decimal that reads back as the same f32.
    let _ = writeln!(s, "const IZE_FAR_SCALE: f32 = {IZE_FAR_SCALE:?};");
    let _ = writeln!(s, "const EMPTY_SLOT: u32 = {EMPTY_SLOT}u;");
    s
}

/// Group 1: the scene, each array over `chunk_bindings` bindings of which the first
/// `NODE_CHUNKS` / `TRI_CHUNKS` (overrides) hold `*_chunk_len` elements each, and the loaders
/// that hide the split. An array in one chunk is indexed directly: the override folds the
/// chunk switch away.
fn scene_bindings(v: &ShaderVariant) -> String {
    let mut s = String::from(
        "// Generated by raypack_gpu::compose: scene bindings (group 1).\n\
         override NODE_CHUNKS: u32 = 1u;\n\
         override TRI_CHUNKS: u32 = 1u;\n",
    );
    let (tri_name, tri_ty, tri_loader) = if v.indexed_triangles {
        ("tri_idx", "vec4<u32>", "load_tri_index")
    } else {
        ("tris", "Triangle", "load_tri")
    };
    // The compressed wide BVH's 80-byte records are read as words (`shaders/trace_cwbvh.wgsl`);
    // `load_node` then reads a record's first two words as a BvhNode (record 0: the bounds).
    let cw = v.kernel == ShaderKernel::TraceCwbvh;
    let (node_ty, node_loader) = if cw {
        ("vec4<u32>", "load_node_word")
    } else {
        ("BvhNode", "load_node")
    };
    let arrays = [
        (
            "nodes",
            node_ty,
            node_loader,
            "node_chunk_len",
            "NODE_CHUNKS",
            0,
        ),
        (
            tri_name,
            tri_ty,
            tri_loader,
            "tri_chunk_len",
            "TRI_CHUNKS",
            TRI_BINDING_BASE,
        ),
    ];
    let b = v.chunk_bindings.max(1);
    for (name, ty, loader, len, count, base) in arrays {
        for c in 0..b {
            let _ = writeln!(
                s,
                "@group(1) @binding({}) var<storage, read> {name}{c}: array<{ty}>;",
                base + c
            );
        }
        let _ = writeln!(s, "fn {loader}(i: u32) -> {ty} {{");
        if b > 1 {
            let _ = writeln!(s, "    if {count} == 1u {{ return {name}0[i]; }}");
            let _ = writeln!(s, "    let c = i / params.{len};");
            let _ = writeln!(s, "    let j = i - c * params.{len};");
            let _ = writeln!(s, "    switch c {{");
            for c in 0..b - 1 {
                let _ = writeln!(s, "        case {c}u: {{ return {name}{c}[j]; }}");
            }
            let _ = writeln!(s, "        default: {{ return {name}{}[j]; }}", b - 1);
            let _ = writeln!(s, "    }}");
        } else {
            let _ = writeln!(s, "    return {name}0[i];");
        }
        let _ = writeln!(s, "}}");
    }
    if cw {
        let _ = writeln!(
            s,
            "fn load_node(i: u32) -> BvhNode {{\n    \
                 let a = load_node_word(5u * i);\n    \
                 let b = load_node_word(5u * i + 1u);\n    \
                 return BvhNode(bitcast<vec3<f32>>(a.xyz), a.w, bitcast<vec3<f32>>(b.xyz), b.w);\n}}"
        );
    }
    if v.indexed_triangles {
        let _ = writeln!(
            s,
            "@group(1) @binding({VERTEX_BINDING}) var<storage, read> verts: array<f32>;\n\
             fn load_vertex(i: u32) -> vec3<f32> {{\n    \
                 let k = 3u * i;\n    \
                 return vec3<f32>(verts[k], verts[k + 1u], verts[k + 2u]);\n}}\n\
             fn load_tri(i: u32) -> Triangle {{\n    \
                 let q = load_tri_index(i);\n    \
                 return Triangle(vec4<f32>(load_vertex(q.x), bitcast<f32>(q.w)), \
             vec4<f32>(load_vertex(q.y), 0.0), vec4<f32>(load_vertex(q.z), 0.0));\n}}"
        );
    }
    s
}

/// The counting variant's text of a module: each `/*stat NAME*/` or `/*stat NAME(EXPR)*/`
/// marker becomes one statement on the same line (so `locate` stays exact): `reset`, `node`,
/// `boxes(n)`, `tri`, `depth(sp)` (the stack's high-water mark) and `store(index)`. The
/// counters are `rp_stat` = (nodes, boxes, triangles, stack depth), as
/// `raypack_bvh::RayStats`.
fn expand_stats(text: &str) -> String {
    const OPEN: &str = "/*stat ";
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(at) = rest.find(OPEN) {
        out.push_str(&rest[..at]);
        let body = &rest[at + OPEN.len()..];
        let end = body.find("*/").unwrap_or(body.len());
        let marker = body[..end].trim();
        let (name, arg) = match marker.split_once('(') {
            Some((n, a)) => (n, a.strip_suffix(')').unwrap_or(a)),
            None => (marker, ""),
        };
        let stmt = match name {
            "reset" => "rp_stat = vec4<u32>(0u);".to_string(),
            "node" => "rp_stat.x += 1u;".to_string(),
            "boxes" => format!("rp_stat.y += {arg};"),
            "tri" => "rp_stat.z += 1u;".to_string(),
            "depth" => format!("rp_stat.w = max(rp_stat.w, {arg});"),
            "store" => format!("ray_stats[{arg}] = rp_stat;"),
            // An unknown marker fails naga validation in build.rs, with its file and line.
            other => format!("unknown_stat_marker_{other}();"),
        };
        out.push_str(&stmt);
        rest = &body[(end + 2).min(body.len())..];
    }
    out.push_str(rest);
    out
}

/// The workgroup-memory tree reduction's steps, on one line so `locate` stays exact: strides
/// are the powers of two below `WG_SIZE`, largest first, each guarded by the override.
fn reduce_steps() -> String {
    let mut s = String::new();
    let mut stride = MAX_WG_SIZE / 2;
    while stride >= 1 {
        let _ = write!(
            s,
            "if WG_SIZE > {stride}u {{ if lid < {stride}u && lid + {stride}u < WG_SIZE {{ \
             sh_lanes[lid] += sh_lanes[lid + {stride}u]; }} workgroupBarrier(); }} "
        );
        stride /= 2;
    }
    s
}

/// Assembles the WGSL of one variant.
pub fn compose(v: &ShaderVariant) -> Composed {
    let mut c = Composed {
        source: String::new(),
        segments: Vec::new(),
        stats: v.stats,
    };
    c.push("<generated constants>", &prelude_constants(v));
    if v.stats {
        c.push(
            "<generated counters>",
            &format!(
                "var<private> rp_stat: vec4<u32>;\n\
                 @group({STATS_GROUP}) @binding(0) var<storage, read_write> ray_stats: \
                 array<vec4<u32>>;\n"
            ),
        );
    }
    c.push(OVERRIDES.0, OVERRIDES.1);
    let reduce = match v.reduction {
        ShaderReduction::Workgroup => (
            REDUCE_WORKGROUP.0,
            REDUCE_WORKGROUP.1.replace("REDUCE_STEPS", &reduce_steps()),
        ),
        ShaderReduction::Subgroup => (REDUCE_SUBGROUP.0, REDUCE_SUBGROUP.1.to_string()),
    };
    if v.kernel == ShaderKernel::ReduceTest {
        c.push(reduce.0, &reduce.1);
        c.push(REDUCE_TEST.0, REDUCE_TEST.1);
        return c;
    }
    c.push(TYPES.0, TYPES.1);
    c.push(IO.0, IO.1);
    c.push("<generated scene bindings>", &scene_bindings(v));
    c.push(RAY_BOX.0, RAY_BOX.1);
    c.push(RAY_TRI.0, RAY_TRI.1);
    c.push(RAY_SOURCE.0, RAY_SOURCE.1);
    // The masked variant's leaf test, and the filter it calls.
    let hit_test = |(name, text): (&str, &str)| -> String {
        if !v.alpha_mask {
            return text.to_string();
        }
        // A leaf test whose hit condition changed shape fails validation here, not silently.
        match text.matches(HIT_TEST).count() {
            1 => text.replace(HIT_TEST, MASKED_HIT_TEST),
            _ => format!("{text}\nalpha hit test not found in {name}\n"),
        }
    };
    if v.kernel.on_traverse() {
        c.push(TRAVERSE.0, &hit_test(TRAVERSE));
    }
    match v.kernel {
        ShaderKernel::TracePlain => c.push(TRACE_PLAIN.0, TRACE_PLAIN.1),
        ShaderKernel::TraceSingle => c.push(TRACE_SINGLE.0, TRACE_SINGLE.1),
        ShaderKernel::TraceSubgroup => c.push(TRACE_SUBGROUP.0, TRACE_SUBGROUP.1),
        ShaderKernel::TracePacket => {
            c.push(reduce.0, &reduce.1);
            c.push(TRACE_PACKET.0, &hit_test(TRACE_PACKET));
        }
        ShaderKernel::TraceWide => {
            c.push(TRACE_WIDE.0, TRACE_WIDE.1);
            // trace_single's root test over the wide traversal (the replacement keeps every
            // line where it was, so `locate` stays exact).
            let single = TRACE_SINGLE.1.replace("traverse_single(", "traverse_wide(");
            c.push(TRACE_SINGLE.0, &single);
        }
        ShaderKernel::TraceInstanced => c.push(TRACE_INSTANCED.0, TRACE_INSTANCED.1),
        ShaderKernel::TraceCwbvh => c.push(TRACE_CWBVH.0, &hit_test(TRACE_CWBVH)),
        ShaderKernel::ReduceTest => {}
    }
    if v.alpha_mask {
        c.push(TRAVERSE_ALPHA.0, TRAVERSE_ALPHA.1);
        c.push(TEXTURE_BILINEAR.0, TEXTURE_BILINEAR.1);
    }
    if !matches!(
        v.kernel,
        ShaderKernel::TraceSubgroup | ShaderKernel::TracePacket | ShaderKernel::ReduceTest
    ) {
        // One ray per invocation: the shared entry point, named after the kernel.
        let entry = format!("fn {}(", v.kernel.entry_point());
        c.push(
            TRACE_ENTRY.0,
            &TRACE_ENTRY.1.replace("fn trace_entry(", &entry),
        );
    }
    c
}
