// The path tracer's sampler and sampling routines; twins in `raypack::path::sampling`,
// operation for operation (the cosine distribution is hemisphere.wgsl's).

// Jarzynski & Olano, "Hash Functions for GPU Rendering" (JCGT 2020): pcg4d.
fn pcg4d(v_in: vec4<u32>) -> vec4<u32> {
    var v = v_in * 1664525u + 1013904223u;
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    v = v ^ (v >> vec4<u32>(16u));
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    return v;
}

// Four uniform numbers in [0, 1) for sample `sample` of pixel `pixel` in dimension `dim`.
fn sample4(pixel: u32, sample: u32, dim: u32) -> vec4<f32> {
    let h = pcg4d(vec4<u32>(pixel, sample, dim, params.seed));
    return vec4<f32>(h >> vec4<u32>(8u)) * (1.0 / 16777216.0);
}

fn dim_light(hit: u32) -> u32 {
    return 2u * hit - 1u;
}

fn dim_bsdf(hit: u32) -> u32 {
    return 2u * hit;
}

// Veach & Guibas 1995, beta = 2.
fn power_heuristic(a: f32, b: f32) -> f32 {
    let a2 = a * a;
    let b2 = b * b;
    return select(0.0, a2 / (a2 + b2), a2 + b2 > 0.0);
}

fn sample_triangle(p0: vec3<f32>, e1: vec3<f32>, e2: vec3<f32>, u: f32, v: f32) -> vec3<f32> {
    let su = sqrt(u);
    return p0 + e1 * (su * (1.0 - v)) + e2 * (su * v);
}

fn max3(v: vec3<f32>) -> f32 {
    return max(v.x, max(v.y, v.z));
}
