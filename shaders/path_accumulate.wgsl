// Stage 3 of the path tracer: each pixel's lanes of the pass added to its sums (the first
// sample of the frame starts them afresh and sets the depth), and the rays the lanes traced
// added to a 64-bit counter (one global atomic per workgroup). Twin:
// `raypack::path::cpu::path_accumulate`.

@group(0) @binding(12) var<storage, read_write> sums: array<PathPixel>;
// Rays traced since the counter was cleared: low word, high word.
@group(0) @binding(16) var<storage, read_write> ray_count: array<atomic<u32>, 2>;

var<workgroup> group_rays: atomic<u32>;

@compute @workgroup_size(PATH_WG_SIZE)
fn path_accumulate(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) local: u32,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    var rays = 0u;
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
            rays += st.rays;
        }
        sums[pixel] = sum;
    }
    atomicAdd(&group_rays, rays);
    workgroupBarrier();
    if local == 0u {
        let n = atomicLoad(&group_rays);
        let old = atomicAdd(&ray_count[0], n);
        // The add that wraps the low word carries into the high one.
        if old > 0xffffffffu - n {
            atomicAdd(&ray_count[1], 1u);
        }
    }
}
