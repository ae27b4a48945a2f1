// Structs shared with Rust. Each one is pinned to its Rust twin (size and member offsets) by
// crates/raypack-gpu/tests/layout.rs, which parses this file with naga.

// Twin of `raypack_bvh::BvhNode` (32 bytes). count == 0: inner node with children at
// left_or_first and left_or_first + 1; count > 0: leaf with triangles left_or_first.. + count.
struct BvhNode {
    min: vec3<f32>,
    left_or_first: u32,
    max: vec3<f32>,
    count: u32,
}

// Twin of `raypack_bvh::GpuTriangle` (48 bytes): vertices padded to vec4; v0.w holds the
// original primitive index as f32 bits.
struct Triangle {
    v0: vec4<f32>,
    v1: vec4<f32>,
    v2: vec4<f32>,
}

// Twin of `raypack_bvh::Ray` (32 bytes). A hit needs tmin < t < tmax.
struct Ray {
    origin: vec3<f32>,
    tmin: f32,
    dir: vec3<f32>,
    tmax: f32,
}

// Twin of `raypack_bvh::Hit` (16 bytes). A miss has prim == INVALID_PRIM and t == +inf.
struct Hit {
    t: f32,
    prim: u32,
    u: f32,
    v: f32,
}

// Twin of `raypack_gpu::TraceParams` (32 bytes): per-dispatch constants.
struct TraceParams {
    ray_count: u32,
    node_count: u32,
    iteration_cap: u32,
    node_chunk_len: u32,
    tri_chunk_len: u32,
    tri_count: u32,
    pad0: u32,
    pad1: u32,
}

// Twin of `raypack_gpu::CameraParams` (64 bytes): a pinhole camera. `right` is scaled by
// tan(fov_y / 2) * aspect and `up` by tan(fov_y / 2), so that pixel (i, j) looks along
// normalize(forward + sx * right + sy * up) with sx, sy in [-1, 1]. Its `height` rows are
// rows first_row .. of a full_height-row image (a band; a whole image starts at row 0).
struct CameraParams {
    eye: vec3<f32>,
    width: u32,
    forward: vec3<f32>,
    height: u32,
    right: vec3<f32>,
    first_row: u32,
    up: vec3<f32>,
    full_height: u32,
}

// One ray a kernel invocation works on: where its result goes and whether it exists at all
// (the last workgroup of a batch, or a tile hanging over the image edge, has idle lanes).
struct RaySlot {
    ray: Ray,
    index: u32,
    valid: bool,
}

fn f32_inf() -> f32 {
    return bitcast<f32>(0x7f800000u);
}

fn miss_hit() -> Hit {
    return Hit(f32_inf(), INVALID_PRIM, 0.0, 0.0);
}
