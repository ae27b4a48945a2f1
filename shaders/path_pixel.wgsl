// Twin of `raypack::path::PathPixel` (48 bytes): one pixel's sums, written by the path tracer
// (path_accumulate.wgsl) and read by `raypack view`'s present pass (view_present.wgsl); both
// modules compose this one.
struct PathPixel {
    color: vec3<f32>,
    depth: f32,
    albedo: vec3<f32>,
    pad0: f32,
    normal: vec3<f32>,
    pad1: f32,
}
