// The path tracer's shared structs and bindings (twins in `raypack::path`, pinned by
// crates/raypack/tests/path_shaders.rs). Composed by `raypack::path::compose` after the
// generated constants, types.wgsl and ray_offset.wgsl, and before shade_normals_*.wgsl (which
// binds `materials` at 4 and, for smooth normals, 9 and 10).

// Twin of `raypack::path::PathParams` (64 bytes): per-pass constants.
struct PathParams {
    width: u32,
    height: u32,
    pixels: u32,
    lanes: u32,
    sample_base: u32,
    samples: u32,
    max_bounces: u32,
    seed: u32,
    env: vec3<f32>,
    light_count: u32,
    first_pixel: u32,
    env_width: u32,
    env_height: u32,
    env_select: f32,
}

// Twin of `raypack::path::PathState` (80 bytes): one lane between stages.
struct PathState {
    throughput: vec3<f32>,
    pdf: f32,
    radiance: vec3<f32>,
    depth: u32,
    nee: vec3<f32>,
    alive: u32,
    albedo: vec3<f32>,
    hit_t: f32,
    normal: vec3<f32>,
    // Rays this lane has traced (its camera ray, path rays and shadow rays).
    rays: u32,
}

// Twin of `raypack::path::material::PathMaterial` (64 bytes).
struct Material {
    base_color: vec3<f32>,
    double_sided: u32,
    emission: vec3<f32>,
    light_density: f32,
    metallic: f32,
    roughness: f32,
    specular: f32,
    alpha: f32,
    base_texture: u32,
    emissive_texture: u32,
    mr_texture: u32,
    alpha_cutoff: f32,
}

// A material at one surface point (twin of `raypack_scene::SurfacePoint`).
struct SurfacePoint {
    base_color: vec3<f32>,
    alpha: f32,
    emission: vec3<f32>,
    metallic: f32,
    roughness: f32,
}

// Twin of `raypack::path::lights::PathLight` (80 bytes); see there for what each kind keeps.
struct PathLight {
    p0: vec3<f32>,
    kind: u32,
    e1: vec3<f32>,
    pdf: f32,
    e2: vec3<f32>,
    cdf: f32,
    emission: vec3<f32>,
    cos_outer: f32,
    cos_inner: f32,
    double_sided: u32,
    prim: u32,
    material: u32,
}

// Twin of `raypack::gpu_render::ShadeTri` (16 bytes): unit geometric normal (as wound) and
// material, per triangle in the scene's order.
struct ShadeTri {
    ng: vec3<f32>,
    material: u32,
}

@group(0) @binding(0) var<uniform> camera: CameraParams;
@group(0) @binding(1) var<uniform> params: PathParams;
@group(0) @binding(2) var<storage, read_write> paths: array<PathState>;
@group(0) @binding(3) var<storage, read_write> rays: array<Ray>;

// A ray that hits nothing (empty interval): what finished lanes trace.
fn empty_ray() -> Ray {
    return Ray(vec3<f32>(0.0), 0.0, vec3<f32>(0.0, 0.0, 1.0), 0.0);
}

// The number of invocations of a grid-stride loop's dispatch.
fn grid_size(groups: vec3<u32>) -> u32 {
    return groups.x * PATH_WG_SIZE;
}

// The pixel (in the frame) and the sample a lane traces.
fn lane_pixel_sample(lane: u32) -> vec2<u32> {
    return vec2<u32>(lane % params.pixels, params.sample_base + lane / params.pixels);
}

// The sampler's pixel index: the pixel's index in the whole image.
fn sampler_pixel(pixel: u32) -> u32 {
    return params.first_pixel + pixel;
}
