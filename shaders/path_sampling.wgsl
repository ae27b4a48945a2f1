// The path tracer's sampler and sampling routines; twins in `raypack::path::sampling` (and
// `raypack::render` for the basis and the cosine distribution), operation for operation.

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

// Duff et al. 2017, "Building an Orthonormal Basis, Revisited".
fn orthonormal_pair(n: vec3<f32>) -> array<vec3<f32>, 2> {
    let sign = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    return array<vec3<f32>, 2>(
        vec3<f32>(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        vec3<f32>(b, sign + n.y * n.y * a, -n.y),
    );
}

fn cosine_direction(n: vec3<f32>, u1: f32, u2: f32) -> vec3<f32> {
    let tb = orthonormal_pair(n);
    let r = sqrt(u1);
    let phi = 6.2831855 * u2;
    let d = tb[0] * (r * cos(phi)) + tb[1] * (r * sin(phi)) + n * sqrt(max(1.0 - u1, 0.0));
    let len = length(d);
    return select(n, d / len, len > 0.0);
}

fn max3(v: vec3<f32>) -> f32 {
    return max(v.x, max(v.y, v.z));
}
