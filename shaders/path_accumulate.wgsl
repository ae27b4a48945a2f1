// Stage 3 of the path tracer: each pixel's lanes of the pass added to its sums (the first
// sample of the frame starts them afresh and sets the depth). Twin:
// `raypack::path::cpu::path_accumulate`.

@group(0) @binding(12) var<storage, read_write> sums: array<PathPixel>;

@compute @workgroup_size(PATH_WG_SIZE)
fn path_accumulate(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    for (var pixel = gid.x; pixel < params.pixels; pixel += grid_size(groups)) {
        var sum = sums[pixel];
        for (var k = 0u; k < params.samples; k++) {
            let st = paths[k * params.pixels + pixel];
            if params.sample_base + k == 0u {
                sum = PathPixel(vec3<f32>(0.0), st.hit_t, vec3<f32>(0.0), 0.0, vec3<f32>(0.0), 0.0);
            }
            sum.color += st.radiance;
            sum.albedo += st.albedo;
            sum.normal += st.normal;
        }
        sums[pixel] = sum;
    }
}
