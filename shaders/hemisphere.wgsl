// Directions about a normal, shared by the shading kernels (ambient occlusion) and the path
// tracer (its BSDF sample); twins in `raypack::render`, operation for operation.

// Duff et al. 2017, "Building an Orthonormal Basis, Revisited" (mirrors
// `raypack::render::orthonormal_pair`).
fn orthonormal_pair(n: vec3<f32>) -> array<vec3<f32>, 2> {
    let sign = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    return array<vec3<f32>, 2>(
        vec3<f32>(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        vec3<f32>(b, sign + n.y * n.y * a, -n.y),
    );
}

// A cosine-distributed direction about the unit normal `n` from two uniform numbers (mirrors
// `raypack::render::cosine_direction`).
fn cosine_direction(n: vec3<f32>, u1: f32, u2: f32) -> vec3<f32> {
    let tb = orthonormal_pair(n);
    let r = sqrt(u1);
    let phi = 6.2831855 * u2;
    let d = tb[0] * (r * cos(phi)) + tb[1] * (r * sin(phi)) + n * sqrt(max(1.0 - u1, 0.0));
    let len = length(d);
    return select(n, d / len, len > 0.0);
}
