// Wächter & Binder, "A Fast and Robust Method for Avoiding Self-Intersection", Ray Tracing
// Gems (2019), ch. 6: push a ray origin off a surface by a few ULPs in integer space.
// Mirrors `raypack_bvh::offset_ray_origin` operation for operation.
fn offset_ray_origin(p: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    let of_i = vec3<i32>(OFFSET_INT_SCALE * n);
    var out = p;
    for (var k = 0u; k < 3u; k++) {
        let off = select(of_i[k], -of_i[k], p[k] < 0.0);
        let p_i = bitcast<f32>(bitcast<i32>(p[k]) + off);
        out[k] = select(p_i, p[k] + OFFSET_FLOAT_SCALE * n[k], abs(p[k]) < OFFSET_ORIGIN);
    }
    return out;
}
