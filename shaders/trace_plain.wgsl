// trace_plain: the same-run baseline every benchmark reports next to the others: the simplest
// correct single-ray kernel, as the peers' ~100-line floor. One ray per invocation, a private
// stack, ordered traversal (the nearer child first, the farther one pushed with its entry
// distance and skipped on pop when a closer hit was found meanwhile); every step reads the
// node, then both children. Mirrors `raypack_bvh::traverse::{intersect, occluded}`. Kept
// unoptimised on purpose. STACK_SIZE is generated from Rust (naga 30 cannot size a private
// array with an override).


fn trace_ray_plain(ray: Ray) -> Hit {
    var best = Hit(ray.tmax, INVALID_PRIM, 0.0, 0.0);
    if params.node_count == 0u || !ray_valid(ray) {
        return miss_hit();
    }
    let box_pre = ray_box_pre(ray);
    let tri_pre = watertight_pre(ray);
    var stack_node: array<u32, STACK_SIZE>;
    var stack_t: array<f32, STACK_SIZE>;
    var sp = 0u;
    var node_index = 0u;
    let root = load_node(0u);
    /*stat boxes(1u)*/
    var alive = ray_box(box_pre, root.min, root.max, ray.tmin, best.t) != f32_inf();
    var iterations = 0u;
    while alive && !iteration_capped(&iterations) {
        let node = load_node(node_index);
        /*stat node*/
        var descend = false;
        if node.count == 0u {
            // Inner node: test both children, go to the nearer, push the farther.
            let li = node.left_or_first;
            /*stat boxes(2u)*/
            let l = load_node(li);
            let r = load_node(li + 1u);
            let tl = ray_box(box_pre, l.min, l.max, ray.tmin, best.t);
            let tr = ray_box(box_pre, r.min, r.max, ray.tmin, best.t);
            let hit_l = tl != f32_inf();
            let hit_r = tr != f32_inf();
            if hit_l && hit_r {
                if sp >= STACK_SIZE {
                    report_error(STATUS_STACK_OVERFLOW);
                    break;
                }
                let left_first = tl <= tr;
                stack_node[sp] = select(li, li + 1u, left_first);
                stack_t[sp] = select(tl, tr, left_first);
                sp += 1u;
                /*stat depth(sp)*/
                node_index = select(li + 1u, li, left_first);
                descend = true;
            } else if hit_l {
                node_index = li;
                descend = true;
            } else if hit_r {
                node_index = li + 1u;
                descend = true;
            }
        } else {
            // Leaf: test its triangles against the closest hit so far.
            for (var k = 0u; k < node.count; k += 1u) {
                let tri = load_tri(node.left_or_first + k);
                /*stat tri*/
                let h = ray_tri(ray, tri_pre, tri, best.t);
                if h.x != f32_inf() {
                    best = Hit(h.x, tri_prim(tri), h.y, h.z);
                    if ANY_HIT {
                        break;
                    }
                }
            }
            if ANY_HIT && best.prim != INVALID_PRIM {
                break;
            }
        }
        if descend {
            continue;
        }
        // Pop the next node the ray still reaches before its closest hit.
        alive = false;
        while sp > 0u {
            sp -= 1u;
            if stack_t[sp] <= best.t {
                node_index = stack_node[sp];
                alive = true;
                break;
            }
        }
    }
    if best.prim == INVALID_PRIM {
        return miss_hit();
    }
    return best;
}

// The entry point's work (shaders/trace_entry.wgsl).
fn trace_slot(slot: RaySlot) {
    store_result(slot.index, trace_ray_plain(slot.ray));
}
