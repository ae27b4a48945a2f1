// Stage 1 of the path tracer: a camera ray per lane, its pixel jittered (a box filter), and
// a fresh path. Twin: `raypack::path::cpu::path_raygen`.

// `CameraParams::ray` with the pixel centre replaced by the jitter (u, v) in [0, 1)^2 (row
// j counted from the camera's first row).
fn camera_ray_jittered(i: u32, j: u32, u: f32, v: f32) -> Ray {
    let sx = 2.0 * (f32(i) + u) / f32(camera.width) - 1.0;
    let sy = 1.0 - 2.0 * (f32(camera.first_row + j) + v) / f32(camera.full_height);
    let d = normalize(camera.forward + sx * camera.right + sy * camera.up);
    return Ray(camera.eye, 0.0, d, f32_inf());
}

@compute @workgroup_size(PATH_WG_SIZE)
fn path_raygen(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    for (var lane = gid.x; lane < params.lanes; lane += grid_size(groups)) {
        let ps = lane_pixel_sample(lane);
        let u = sample4(sampler_pixel(ps.x), ps.y, DIM_CAMERA);
        rays[lane] = camera_ray_jittered(ps.x % params.width, ps.x / params.width, u.x, u.y);
        paths[lane] = PathState(vec3<f32>(1.0), 0.0, vec3<f32>(0.0), 0u, vec3<f32>(0.0), 1u, vec3<f32>(0.0), f32_inf(), vec3<f32>(0.0), 1u);
    }
}
