// trace_wide: one ray per invocation over a 4-wide BVH (`raypack_bvh::WideBvh`): an inner node
// is four consecutive BvhNode slots (128 bytes) holding its children's boxes and references;
// a step tests all four boxes, goes to the nearest hit child and pushes the others, farthest
// first, so that the next pop is the next nearest. Half the steps of the binary tree for the
// same leaves, the four box tests independent of each other (Wald, Benthin & Boulos 2008;
// Ylitie, Karras & Laine 2017 for GPUs). Stack, box and triangle tests: shaders/traverse.wgsl.

// Entry distance into slot `n` (+inf: missed or unused).
fn slot_box(pre: RayPre, n: BvhNode, tmin: f32, t_far: f32) -> f32 {
    if n.count == 0u && n.left_or_first == EMPTY_SLOT {
        return f32_inf();
    }
    return child_box(pre, n, tmin, t_far);
}

// Orders (ta, ia) before (tb, ib) by distance (a stable compare-exchange).
fn order(ta: ptr<function, f32>, ia: ptr<function, u32>, tb: ptr<function, f32>, ib: ptr<function, u32>) {
    if *tb < *ta {
        let t = *ta;
        *ta = *tb;
        *tb = t;
        let i = *ia;
        *ia = *ib;
        *ib = i;
    }
}

fn traverse_wide(ray: Ray, pre: RayPre, stack: ptr<function, RayStack>, root: vec2<u32>, best: ptr<function, Hit>) {
    var cur = root;
    var alive = true;
    var iterations = 0u;
    while alive {
        iterations += 1u;
        if iterations > params.iteration_cap {
            report_error(STATUS_ITERATION_CAP);
            return;
        }
        if cur.y == 0u {
            let base = cur.x;
            let n0 = load_node(base);
            let n1 = load_node(base + 1u);
            let n2 = load_node(base + 2u);
            let n3 = load_node(base + 3u);
            var t0 = slot_box(pre, n0, ray.tmin, (*best).t);
            var t1 = slot_box(pre, n1, ray.tmin, (*best).t);
            var t2 = slot_box(pre, n2, ray.tmin, (*best).t);
            var t3 = slot_box(pre, n3, ray.tmin, (*best).t);
            var i0 = base;
            var i1 = base + 1u;
            var i2 = base + 2u;
            var i3 = base + 3u;
            // A sorting network over the four (distance, slot) pairs; misses (+inf) sort last.
            order(&t0, &i0, &t1, &i1);
            order(&t2, &i2, &t3, &i3);
            order(&t0, &i0, &t2, &i2);
            order(&t1, &i1, &t3, &i3);
            order(&t1, &i1, &t2, &i2);
            if t0 == f32_inf() {
                alive = pop_node(ray, pre, stack, &cur, (*best).t);
                continue;
            }
            let pushes = select(0u, 1u, t1 != f32_inf()) + select(0u, 1u, t2 != f32_inf()) + select(0u, 1u, t3 != f32_inf());
            if (*stack).sp + pushes > STACK_SIZE {
                report_error(STATUS_STACK_OVERFLOW);
                return;
            }
            if t3 != f32_inf() {
                stack_push(stack, i3, t3);
            }
            if t2 != f32_inf() {
                stack_push(stack, i2, t2);
            }
            if t1 != f32_inf() {
                stack_push(stack, i1, t1);
            }
            // The nearest slot's reference, from the nodes already loaded.
            let k = i0 - base;
            var near = n0;
            if k == 1u {
                near = n1;
            } else if k == 2u {
                near = n2;
            } else if k == 3u {
                near = n3;
            }
            cur = vec2<u32>(near.left_or_first, near.count);
        } else {
            if intersect_leaf(ray, pre, cur, best) && ANY_HIT {
                return;
            }
            alive = pop_node(ray, pre, stack, &cur, (*best).t);
        }
    }
}

// Below the root in a function of its own, so that only rays that enter the root set up a
// stack (as in trace_single).
fn trace_wide_from_root(ray: Ray, pre: RayPre, root: BvhNode, lid: u32) -> Hit {
    var best = Hit(ray.tmax, INVALID_PRIM, 0.0, 0.0);
    var stack: RayStack;
    stack_init(&stack, lid);
    traverse_wide(ray, pre, &stack, vec2<u32>(root.left_or_first, root.count), &best);
    return best;
}

fn trace_ray_wide(ray: Ray, lid: u32) -> Hit {
    if params.node_count == 0u || !ray_valid(ray) {
        return miss_hit();
    }
    let pre = ray_pre(ray);
    let root = load_node(0u);
    if child_box(pre, root, ray.tmin, ray.tmax) == f32_inf() {
        return miss_hit();
    }
    let best = trace_wide_from_root(ray, pre, root, lid);
    if best.prim == INVALID_PRIM {
        return miss_hit();
    }
    return best;
}

@compute @workgroup_size(WG_SIZE)
fn trace_wide(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let slot = fetch_ray(wg.y * nwg.x + wg.x, lid);
    if !slot.valid {
        return;
    }
    store_result(slot.index, trace_ray_wide(slot.ray, lid));
}
