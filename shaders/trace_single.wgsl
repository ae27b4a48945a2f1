// trace_single: one ray per invocation (shaders/traverse.wgsl has the traversal and its notes).

fn trace_ray(ray: Ray) -> Hit {
    var best = Hit(ray.tmax, INVALID_PRIM, 0.0, 0.0);
    if params.node_count == 0u || !ray_valid(ray) {
        return miss_hit();
    }
    let pre = ray_pre(ray);
    var stack: RayStack;
    let root = load_node(0u);
    let alive = child_box(pre, root, ray.tmin, best.t) != f32_inf();
    traverse_single(ray, pre, &stack, vec2<u32>(root.left_or_first, root.count), alive, &best);
    if best.prim == INVALID_PRIM {
        return miss_hit();
    }
    return best;
}

@compute @workgroup_size(WG_SIZE)
fn trace_single(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let slot = fetch_ray(wg.y * nwg.x + wg.x, lid);
    if !slot.valid {
        return;
    }
    store_result(slot.index, trace_ray(slot.ray));
}
