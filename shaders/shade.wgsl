// The GPU renderer's shading stages, mirroring `raypack::render` (the CPU reference) stage for
// stage and function for function: `surface`, `hash2`, `cosine_direction` (in
// hemisphere.wgsl), `light_dir`, `shadow_ray`. Composed by `raypack::gpu_render` after
// types.wgsl, ray_offset.wgsl, generated constants, one of shade_normals_{flat,smooth}.wgsl
// (vertex normals are bound only when the scene has them) and hemisphere.wgsl.

// Twin of `raypack::gpu_render::ShadeParams` (64 bytes).
struct ShadeParams {
    light_pos: vec3<f32>,
    // SHADE_EYELIGHT, SHADE_LAMBERT or SHADE_AO.
    mode: u32,
    light_color: vec3<f32>,
    directional: u32,
    ao_len: f32,
    // Index of the secondary-ray sample this pass generates / accumulates.
    sample: u32,
    samples: u32,
    pad0: u32,
    pad1: vec4<u32>,
}

// Twin of `raypack::gpu_render::ShadeTri` (16 bytes), one per triangle in the scene's
// original order: the unit geometric normal and the material index.
struct ShadeTri {
    ng: vec3<f32>,
    material: u32,
}

// Twin of `raypack::gpu_render::GpuMaterial` (32 bytes).
struct Material {
    base_color: vec4<f32>,
    emission: vec4<f32>,
}

// Twin of `raypack::gpu_render::GpuPixel` (32 bytes): what the renderer reads back.
struct Pixel {
    color: vec3<f32>,
    depth: f32,
    normal: vec3<f32>,
    pad: f32,
}

struct Surface {
    position: vec3<f32>,
    ng: vec3<f32>,
    ns: vec3<f32>,
    albedo: vec3<f32>,
    emission: vec3<f32>,
}

@group(0) @binding(0) var<uniform> camera: CameraParams;
@group(0) @binding(1) var<uniform> shade: ShadeParams;
@group(0) @binding(2) var<storage, read> hits: array<Hit>;
@group(0) @binding(3) var<storage, read> shade_tris: array<ShadeTri>;

// The primary ray of pixel `index` (the same rays `trace_camera` traced).
fn primary_ray(index: u32) -> Ray {
    let i = index % camera.width;
    let j = camera.first_row + index / camera.width;
    let sx = 2.0 * (f32(i) + 0.5) / f32(camera.width) - 1.0;
    let sy = 1.0 - 2.0 * (f32(j) + 0.5) / f32(camera.full_height);
    let d = normalize(camera.forward + sx * camera.right + sy * camera.up);
    return Ray(camera.eye, 0.0, d, f32_inf());
}

fn pixel_index(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * SHADE_WG_SIZE;
}

fn surface(ray: Ray, hit: Hit) -> Surface {
    let st = shade_tris[hit.prim];
    var ng = st.ng;
    if dot(ng, ray.dir) > 0.0 {
        ng = -ng;
    }
    let ns = shading_normal(hit, ng, ray.dir);
    let m = load_material(st.material);
    let position = offset_ray_origin(ray.origin + ray.dir * hit.t, ng);
    return Surface(position, ng, ns, m.base_color.xyz, m.emission.xyz);
}

// PCG-style integer hash (mirrors `raypack::render::hash2`).
fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn hash2(pixel: u32, sample: u32) -> vec2<f32> {
    let a = pcg(pixel ^ pcg(sample));
    let b = pcg(a);
    return vec2<f32>(f32(a >> 8u) / 16777216.0, f32(b >> 8u) / 16777216.0);
}

fn light_dir(s: Surface) -> vec3<f32> {
    if shade.directional != 0u {
        return shade.light_pos;
    }
    let l = shade.light_pos - s.position;
    let len = length(l);
    return select(vec3<f32>(0.0), l / len, len > 0.0);
}

fn shadow_ray(s: Surface) -> Ray {
    if shade.directional != 0u {
        return Ray(s.position, 0.0, shade.light_pos, f32_inf());
    }
    return Ray(s.position, 0.0, shade.light_pos - s.position, 1.0);
}

// ---- Stage 1: one secondary ray per pixel for sample `shade.sample` (a miss pixel gets an
// empty interval, so it is never occluded).
@group(0) @binding(5) var<storage, read_write> secondary: array<Ray>;

@compute @workgroup_size(SHADE_WG_SIZE)
fn shade_rays(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let index = pixel_index(gid, groups);
    let n = camera.width * camera.height;
    if index >= n {
        return;
    }
    let hit = hits[index];
    var out = Ray(vec3<f32>(0.0), 0.0, vec3<f32>(0.0, 0.0, 1.0), 0.0);
    if hit.prim != INVALID_PRIM {
        let ray = primary_ray(index);
        let s = surface(ray, hit);
        if shade.mode == SHADE_LAMBERT {
            out = shadow_ray(s);
        } else {
            // Seeded by the pixel's index in the whole image, so a band matches it.
            let u = hash2(camera.first_row * camera.width + index, shade.sample);
            out = Ray(s.position, 0.0, cosine_direction(s.ns, u.x, u.y), shade.ao_len);
        }
    }
    secondary[index] = out;
}

// ---- Stage 2: count the unoccluded samples of each pixel.
@group(0) @binding(6) var<storage, read> occluded_bits: array<u32>;
@group(0) @binding(7) var<storage, read_write> open_count: array<u32>;

@compute @workgroup_size(SHADE_WG_SIZE)
fn shade_accumulate(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let index = pixel_index(gid, groups);
    if index >= camera.width * camera.height {
        return;
    }
    let blocked = (occluded_bits[index >> 5u] >> (index & 31u)) & 1u;
    let prev = select(open_count[index], 0u, shade.sample == 0u);
    open_count[index] = prev + (1u - blocked);
}

// ---- Stage 3: the colour of each pixel.
@group(0) @binding(8) var<storage, read_write> pixels: array<Pixel>;

@compute @workgroup_size(SHADE_WG_SIZE)
fn shade_resolve(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let index = pixel_index(gid, groups);
    if index >= camera.width * camera.height {
        return;
    }
    let hit = hits[index];
    if hit.prim == INVALID_PRIM {
        pixels[index] = Pixel(SHADE_BACKGROUND, f32_inf(), vec3<f32>(0.0), 0.0);
        return;
    }
    let ray = primary_ray(index);
    let s = surface(ray, hit);
    var c: vec3<f32>;
    if shade.mode == SHADE_EYELIGHT {
        c = s.albedo * abs(dot(s.ns, -normalize(ray.dir)));
    } else if shade.mode == SHADE_LAMBERT {
        let l = light_dir(s);
        let lit = select(max(dot(s.ns, l), 0.0), 0.0, open_count[index] == 0u);
        c = s.albedo * shade.light_color * (SHADE_AMBIENT + (1.0 - SHADE_AMBIENT) * lit);
    } else {
        c = s.albedo * (f32(open_count[index]) / f32(shade.samples));
    }
    c += s.emission;
    pixels[index] = Pixel(c, hit.t * length(ray.dir), s.ns, 0.0);
}
