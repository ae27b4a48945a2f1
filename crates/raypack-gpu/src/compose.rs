//! WGSL composition: WGSL has no `#include`, so every kernel variant is assembled here from the
//! modules in `shaders/` plus a generated prelude (constants, and the scene bindings whose count
//! is a variant). This file is compiled twice: as `raypack_gpu::compose` and, through
//! `#[path]`, by `build.rs`, which validates every variant with naga — so the runtime and the
//! build check compose byte-identical sources. It must therefore depend on `std` only.
//!
//! Constants flow one way, Rust → WGSL: sizes that naga 30 cannot take from an `override`
//! (private array lengths such as the traversal stack) are generated as `const`s; flags and
//! workgroup sizes are `override`s (`shaders/overrides.wgsl`) set at pipeline creation.

use std::fmt::Write as _;

/// Traversal stack capacities a variant can be generated with (entries). A scene uses the
/// smallest one not below its BVH depth.
pub const STACK_SIZES: [u32; 3] = [32, 64, 128];

/// Most storage bindings one scene array (nodes or triangles) may be split across.
pub const MAX_CHUNKS: u32 = 4;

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

/// Largest workgroup (packet) size the workgroup-memory reduction supports.
pub const MAX_WG_SIZE: u32 = 1024;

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

/// Where rays come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ShaderRaySource {
    /// The caller's ray buffer (`shaders/ray_source_buffer.wgsl`).
    Buffer,
    /// Generated from `CameraParams` per pixel tile (`shaders/ray_source_camera.wgsl`).
    Camera,
}

/// Everything that changes the WGSL text of a kernel (overrides do not).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ShaderVariant {
    pub kernel: ShaderKernel,
    pub reduction: ShaderReduction,
    pub source: ShaderRaySource,
    pub stack_size: u32,
    pub node_chunks: u32,
    pub tri_chunks: u32,
    /// The single-ray stack lives in workgroup memory, one slice per lane (kernels on
    /// `shaders/traverse.wgsl` only; needs a workgroup of at most [`STACK_LANES`]).
    pub workgroup_stack: bool,
    /// Stack entries hold the ray's entry distance next to the node index (popped entries
    /// beyond the closest hit are skipped without a load); without, entries are indices only
    /// and a popped node's box is tested again.
    pub stack_distances: bool,
    /// Triangles as `(i0, i1, i2, prim)` over shared positions (`GpuScene::new_indexed`)
    /// instead of 48-byte vertex triples; `load_tri` gathers the vertices.
    pub indexed_triangles: bool,
}

/// Lanes the workgroup-memory stack has room for (the largest workgroup it allows).
pub const STACK_LANES: u32 = 64;

/// Bytes of workgroup memory the workgroup stack of `stack_size` entries takes.
pub const fn workgroup_stack_bytes(stack_size: u32) -> u32 {
    stack_size * STACK_LANES * 8
}

impl ShaderVariant {
    /// The entry point's name (= the kernel's file name without `.wgsl`).
    pub fn entry_point(&self) -> &'static str {
        match self.kernel {
            ShaderKernel::TracePlain => "trace_plain",
            ShaderKernel::TraceSingle => "trace_single",
            ShaderKernel::TraceSubgroup => "trace_subgroup",
            ShaderKernel::TracePacket => "trace_packet",
            ShaderKernel::TraceWide => "trace_wide",
            ShaderKernel::ReduceTest => "reduce_test",
        }
    }

    /// True for the kernels built on `shaders/traverse.wgsl` (its generated ray stack, sized to
    /// the tree; `FAST_BOX`; the uninitialised-stack and workgroup-stack knobs).
    pub fn on_traverse(&self) -> bool {
        matches!(
            self.kernel,
            ShaderKernel::TraceSingle | ShaderKernel::TraceSubgroup | ShaderKernel::TraceWide
        )
    }

    /// True when the source uses subgroup built-ins (needs `Features::SUBGROUP`).
    pub fn uses_subgroups(&self) -> bool {
        match self.kernel {
            ShaderKernel::TracePlain | ShaderKernel::TraceSingle | ShaderKernel::TraceWide => false,
            ShaderKernel::TraceSubgroup => true,
            ShaderKernel::TracePacket | ShaderKernel::ReduceTest => {
                self.reduction == ShaderReduction::Subgroup
            }
        }
    }

    /// A short human-readable name, for labels and error messages.
    pub fn label(&self) -> String {
        format!(
            "{}[{:?},{:?},stack={}{},nodes×{},tris×{}{}]",
            self.entry_point(),
            self.reduction,
            self.source,
            self.stack_size,
            if self.workgroup_stack {
                " (workgroup)"
            } else {
                ""
            },
            self.node_chunks,
            self.tri_chunks,
            if self.indexed_triangles {
                " indexed"
            } else {
                ""
            }
        )
    }
}

/// Every variant `build.rs` validates: all kernels × reductions × ray sources × stack sizes with
/// one and [`MAX_CHUNKS`] chunks, plus every chunk combination for one configuration.
pub fn all_variants() -> Vec<ShaderVariant> {
    let mut out = Vec::new();
    let reductions = [ShaderReduction::Workgroup, ShaderReduction::Subgroup];
    let sources = [ShaderRaySource::Buffer, ShaderRaySource::Camera];
    let kernels = [
        ShaderKernel::TracePlain,
        ShaderKernel::TraceSingle,
        ShaderKernel::TraceSubgroup,
        ShaderKernel::TracePacket,
        ShaderKernel::TraceWide,
    ];
    for kernel in kernels {
        for reduction in reductions {
            // Only the workgroup-memory packet kernel has a choice of reduction.
            let fixed = match kernel {
                ShaderKernel::TraceSubgroup => ShaderReduction::Subgroup,
                ShaderKernel::TracePacket => reduction,
                _ => ShaderReduction::Workgroup,
            };
            if fixed != reduction {
                continue;
            }
            for source in sources {
                for stack_size in STACK_SIZES {
                    for (node_chunks, tri_chunks) in [(1, 1), (MAX_CHUNKS, MAX_CHUNKS)] {
                        out.push(ShaderVariant {
                            kernel,
                            reduction,
                            source,
                            stack_size,
                            node_chunks,
                            tri_chunks,
                            workgroup_stack: false,
                            stack_distances: true,
                            indexed_triangles: false,
                        });
                    }
                }
                for node_chunks in 1..=MAX_CHUNKS {
                    for tri_chunks in 1..=MAX_CHUNKS {
                        let v = ShaderVariant {
                            kernel,
                            reduction,
                            source,
                            stack_size: STACK_SIZES[1],
                            node_chunks,
                            tri_chunks,
                            workgroup_stack: false,
                            stack_distances: true,
                            indexed_triangles: false,
                        };
                        if !out.contains(&v) {
                            out.push(v);
                        }
                    }
                }
            }
        }
    }
    for reduction in reductions {
        out.push(ShaderVariant {
            kernel: ShaderKernel::ReduceTest,
            reduction,
            source: ShaderRaySource::Buffer,
            stack_size: STACK_SIZES[0],
            node_chunks: 1,
            tri_chunks: 1,
            workgroup_stack: false,
            stack_distances: true,
            indexed_triangles: false,
        });
    }
    // Workgroup-memory stacks for the kernels built on traverse.wgsl, at the sizes that fit
    // 48 KiB.
    for kernel in [
        ShaderKernel::TraceSingle,
        ShaderKernel::TraceSubgroup,
        ShaderKernel::TraceWide,
    ] {
        for source in [ShaderRaySource::Buffer, ShaderRaySource::Camera] {
            for stack_size in [STACK_SIZES[0], STACK_SIZES[1]] {
                for chunks in [1, MAX_CHUNKS] {
                    // The workgroup stack, and the private stack of indices only.
                    for (workgroup_stack, stack_distances) in [(true, true), (false, false)] {
                        out.push(ShaderVariant {
                            kernel,
                            reduction: if kernel == ShaderKernel::TraceSubgroup {
                                ShaderReduction::Subgroup
                            } else {
                                ShaderReduction::Workgroup
                            },
                            source,
                            stack_size,
                            node_chunks: chunks,
                            tri_chunks: chunks,
                            workgroup_stack,
                            stack_distances,
                            indexed_triangles: false,
                        });
                    }
                }
            }
        }
    }
    // The indexed (compact) triangle layout, every trace kernel, one stack size.
    let indexed: Vec<ShaderVariant> = out
        .iter()
        .filter(|v| {
            v.kernel != ShaderKernel::ReduceTest
                && v.stack_size == STACK_SIZES[0]
                && !v.workgroup_stack
                && v.stack_distances
        })
        .map(|v| ShaderVariant {
            indexed_triangles: true,
            ..*v
        })
        .collect();
    out.extend(indexed);
    out
}

/// The ray stack of the kernels on `shaders/traverse.wgsl`: private arrays, or a slice of
/// workgroup memory per lane (entry `i` of lane `l` at `i * STACK_LANES + l`, so the lanes of a
/// subgroup touch consecutive words).
fn stack_decls(v: &ShaderVariant) -> String {
    let d = v.stack_distances;
    let mut s = format!(
        "// Generated by raypack_gpu::compose: the ray stack ({}, {}).\n\
         const STACK_DISTANCES: bool = {d};\n",
        if v.workgroup_stack {
            "workgroup memory"
        } else {
            "private"
        },
        if d { "index + distance" } else { "indices" }
    );
    // Where entry # of this ray lives, per array; the accessors below are the same text for
    // both homes.
    let (node_at, t_at) = if v.workgroup_stack {
        let n = v.stack_size * STACK_LANES;
        let _ = writeln!(s, "const STACK_LANES: u32 = {STACK_LANES}u;");
        let _ = writeln!(s, "var<workgroup> wg_stack_node: array<u32, {n}>;");
        if d {
            let _ = writeln!(s, "var<workgroup> wg_stack_t: array<f32, {n}>;");
        }
        s.push_str(
            "struct RayStack {\n    sp: u32,\n    lane: u32,\n}\n\
             fn stack_init(s: ptr<function, RayStack>, lid: u32) {\n    (*s).lane = lid;\n}\n",
        );
        (
            "wg_stack_node[(#) * STACK_LANES + (*s).lane]",
            "wg_stack_t[(#) * STACK_LANES + (*s).lane]",
        )
    } else {
        s.push_str("struct RayStack {\n    node: array<u32, STACK_SIZE>,\n");
        if d {
            s.push_str("    t: array<f32, STACK_SIZE>,\n");
        }
        s.push_str("    sp: u32,\n}\nfn stack_init(s: ptr<function, RayStack>, lid: u32) {\n    (*s).sp = 0u;\n}\n");
        ("(*s).node[#]", "(*s).t[#]")
    };
    let at = |e: &str, i: &str| e.replace('#', i);
    let _ = writeln!(
        s,
        "fn stack_node(s: ptr<function, RayStack>, i: u32) -> u32 {{\n    return {};\n}}",
        at(node_at, "i")
    );
    let store_t = if d {
        format!("    {} = t;\n", at(t_at, "(*s).sp"))
    } else {
        String::new()
    };
    let _ = writeln!(
        s,
        "fn stack_push(s: ptr<function, RayStack>, node: u32, t: f32) {{\n    {} = node;\n{store_t}    (*s).sp += 1u;\n}}",
        at(node_at, "(*s).sp")
    );
    let _ = writeln!(
        s,
        "fn stack_t(s: ptr<function, RayStack>, i: u32) -> f32 {{\n    return {};\n}}",
        if d { at(t_at, "i") } else { "0.0".into() }
    );
    s
}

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
        let mut text = text.to_string();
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
const SOURCE_BUFFER: (&str, &str) = shader!("ray_source_buffer.wgsl");
const SOURCE_CAMERA: (&str, &str) = shader!("ray_source_camera.wgsl");
const REDUCE_WORKGROUP: (&str, &str) = shader!("reduce_workgroup.wgsl");
const REDUCE_SUBGROUP: (&str, &str) = shader!("reduce_subgroup.wgsl");
const TRAVERSE: (&str, &str) = shader!("traverse.wgsl");
const TRACE_PLAIN: (&str, &str) = shader!("trace_plain.wgsl");
const TRACE_SINGLE: (&str, &str) = shader!("trace_single.wgsl");
const TRACE_SUBGROUP: (&str, &str) = shader!("trace_subgroup.wgsl");
const TRACE_PACKET: (&str, &str) = shader!("trace_packet.wgsl");
const TRACE_WIDE: (&str, &str) = shader!("trace_wide.wgsl");
const REDUCE_TEST: (&str, &str) = shader!("reduce_test.wgsl");

/// Every WGSL file composition reads (for `build.rs`'s `rerun-if-changed`).
pub const SHADER_FILES: [&str; 16] = [
    TYPES.0,
    OVERRIDES.0,
    RAY_BOX.0,
    RAY_TRI.0,
    IO.0,
    SOURCE_BUFFER.0,
    SOURCE_CAMERA.0,
    REDUCE_WORKGROUP.0,
    REDUCE_SUBGROUP.0,
    TRAVERSE.0,
    TRACE_PLAIN.0,
    TRACE_SINGLE.0,
    TRACE_SUBGROUP.0,
    TRACE_PACKET.0,
    TRACE_WIDE.0,
    REDUCE_TEST.0,
];

/// The generated constants every variant starts with.
fn prelude_constants(v: &ShaderVariant) -> String {
    let mut s = String::from("// Generated by raypack_gpu::compose from Rust constants.\n");
    let _ = writeln!(s, "const STACK_SIZE: u32 = {}u;", v.stack_size);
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

/// Group 1: the scene, each array split over `chunks` bindings of `*_chunk_len` elements, and
/// the loaders that hide the split.
fn scene_bindings(v: &ShaderVariant) -> String {
    let mut s = String::from("// Generated by raypack_gpu::compose: scene bindings (group 1).\n");
    let (tri_name, tri_ty, tri_loader) = if v.indexed_triangles {
        ("tri_idx", "vec4<u32>", "load_tri_index")
    } else {
        ("tris", "Triangle", "load_tri")
    };
    let arrays = [
        (
            "nodes",
            "BvhNode",
            "load_node",
            "node_chunk_len",
            v.node_chunks,
            0,
        ),
        (
            tri_name,
            tri_ty,
            tri_loader,
            "tri_chunk_len",
            v.tri_chunks,
            TRI_BINDING_BASE,
        ),
    ];
    for (name, ty, loader, len, chunks, base) in arrays {
        for c in 0..chunks {
            let _ = writeln!(
                s,
                "@group(1) @binding({}) var<storage, read> {name}{c}: array<{ty}>;",
                base + c
            );
        }
        let _ = writeln!(s, "fn {loader}(i: u32) -> {ty} {{");
        if chunks == 1 {
            let _ = writeln!(s, "    return {name}0[i];");
        } else {
            let _ = writeln!(s, "    let c = i / params.{len};");
            let _ = writeln!(s, "    let j = i - c * params.{len};");
            let _ = writeln!(s, "    switch c {{");
            for c in 0..chunks - 1 {
                let _ = writeln!(s, "        case {c}u: {{ return {name}{c}[j]; }}");
            }
            let _ = writeln!(s, "        default: {{ return {name}{}[j]; }}", chunks - 1);
            let _ = writeln!(s, "    }}");
        }
        let _ = writeln!(s, "}}");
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
    };
    c.push("<generated constants>", &prelude_constants(v));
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
    match v.source {
        ShaderRaySource::Buffer => c.push(SOURCE_BUFFER.0, SOURCE_BUFFER.1),
        ShaderRaySource::Camera => c.push(SOURCE_CAMERA.0, SOURCE_CAMERA.1),
    }
    match v.kernel {
        ShaderKernel::TracePlain => c.push(TRACE_PLAIN.0, TRACE_PLAIN.1),
        ShaderKernel::TraceSingle => {
            c.push("<generated stack>", &stack_decls(v));
            c.push(TRAVERSE.0, TRAVERSE.1);
            c.push(TRACE_SINGLE.0, TRACE_SINGLE.1);
        }
        ShaderKernel::TraceSubgroup => {
            c.push("<generated stack>", &stack_decls(v));
            c.push(TRAVERSE.0, TRAVERSE.1);
            c.push(TRACE_SUBGROUP.0, TRACE_SUBGROUP.1);
        }
        ShaderKernel::TracePacket => {
            c.push(reduce.0, &reduce.1);
            c.push(TRACE_PACKET.0, TRACE_PACKET.1);
        }
        ShaderKernel::TraceWide => {
            c.push("<generated stack>", &stack_decls(v));
            c.push(TRAVERSE.0, TRAVERSE.1);
            c.push(TRACE_WIDE.0, TRACE_WIDE.1);
            // trace_single's root test and entry point over the wide traversal (the
            // replacements keep every line where it was, so `locate` stays exact).
            let single = TRACE_SINGLE
                .1
                .replace("traverse_single(", "traverse_wide(")
                .replace("fn trace_single(", "fn trace_wide(");
            c.push(TRACE_SINGLE.0, &single);
        }
        ShaderKernel::ReduceTest => {}
    }
    c
}
