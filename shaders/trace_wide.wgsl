// trace_wide: one ray per invocation over a 4-wide BVH (`raypack_bvh::WideBvh`): an inner node
// is four consecutive BvhNode slots (128 bytes) holding its children's boxes and references;
// a step tests all four boxes, goes to the nearest hit child and pushes the others, farthest
// first, so that the next pop is the next nearest. Half the steps of the binary tree for the
// same leaves, the four box tests independent of each other (Wald, Benthin & Boulos 2008;
// Ylitie, Karras & Laine 2017 for GPUs). Stack, box and triangle tests: shaders/traverse.wgsl;
// the root test and `trace_slot` are trace_single.wgsl's, composed with `traverse_wide` in
// place of `traverse_single`, and the entry point trace_entry.wgsl's (raypack_gpu::compose).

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

// The same signature as traverse_single: from node `cur_in` (when `alive_in`), then the stack.
fn traverse_wide(ray: Ray, pre: RayPre, stack: ptr<function, RayStack>, cur_in: vec2<u32>, alive_in: bool, best: ptr<function, Hit>) {
    var cur = cur_in;
    var alive = alive_in || pop_node(stack, &cur, (*best).t);
    var iterations = 0u;
    while alive && !iteration_capped(&iterations) {
        if cur.y == 0u {
            /*stat node*/ /*stat boxes(4u)*/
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
                alive = pop_node(stack, &cur, (*best).t);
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
            /*stat node*/
            if intersect_leaf(ray, pre, cur, best) && ANY_HIT {
                return;
            }
            alive = pop_node(stack, &cur, (*best).t);
        }
    }
}
