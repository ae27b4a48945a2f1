// The entry point of the kernels that trace one ray per invocation, from the caller's rays or
// the camera (ray_source.wgsl). raypack_gpu::compose appends it to the kernel's module and
// names it after the kernel (`trace_single`, `trace_plain`, …); the module's `trace_slot`
// traces the lane's ray and stores its answer.
@compute @workgroup_size(WG_SIZE)
fn trace_entry(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let slot = fetch_ray(wg.y * nwg.x + wg.x, lid);
    if !slot.valid {
        return;
    }
    trace_slot(slot);
}
