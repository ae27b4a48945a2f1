// trace_single: one ray per invocation (shaders/traverse.wgsl has the traversal and its notes).

// The traversal below the root, in a function of its own so that its stack (which WGSL
// zero-initialises, and naga declares at the top of the function that owns it) is only set up
// for rays that enter the root box: most camera rays of the PEERS inputs miss it.
fn trace_from_root(ray: Ray, pre: RayPre, root: BvhNode) -> Hit {
    var best = Hit(ray.tmax, INVALID_PRIM, 0.0, 0.0);
    var stack: RayStack;
    stack_init(&stack);
    traverse_single(ray, pre, &stack, vec2<u32>(root.left_or_first, root.count), true, &best);
    return best;
}

fn trace_ray(ray: Ray) -> Hit {
    if params.node_count == 0u || !ray_valid(ray) {
        return miss_hit();
    }
    let pre = ray_pre(ray);
    let root = load_node(0u);
    /*stat boxes(1u)*/
    if child_box(pre, root, ray.tmin, ray.tmax) == f32_inf() {
        return miss_hit();
    }
    let best = trace_from_root(ray, pre, root);
    if best.prim == INVALID_PRIM {
        return miss_hit();
    }
    return best;
}

// The entry point's work (shaders/trace_entry.wgsl).
fn trace_slot(slot: RaySlot) {
    store_result(slot.index, trace_ray(slot.ray));
}
