// trace_subgroup: the packet traversal of Günther et al. (RT 2007) with the packet = one
// subgroup (32 lanes on NVIDIA, 8 on lavapipe), so that its parallel OR and ±1 vote are single
// subgroup operations and nothing goes through workgroup memory or barriers:
// - at an inner node every active ray tests both children's boxes; subgroupAny per child says
//   whether the packet visits it; when it visits both, subgroupAdd of the rays' votes (+1: this
//   ray wants the left child first — it hits only the left one, or the left one nearer; -1 the
//   other way) picks the first child;
// - the packet's stack is the same in every lane (the node indices are uniform), and each
//   lane keeps its own entry distance next to them (+inf where its ray missed that child), so a
//   popped node needs no box re-test: a ray is active in it when that distance is still before
//   its closest hit, and the packet skips nodes no ray is active in;
// - at a leaf the active rays test every triangle (the lanes read the same address, which the
//   memory system broadcasts; the paper's cooperative load into shared memory was for 2007
//   hardware without caches).
// Beyond the paper, divergence ends the packet: as soon as one lane is not active in the node
// the packet enters, every lane goes on alone with the single-ray loop of
// shaders/traverse.wgsl, from that node (if it is active in it) and its copy of the stack — the
// same stack, since the lanes' copies are identical. Splitting at once beat splitting below
// 75 % or 25 % active lanes on every input (+3–13 % over 25 %; benches/NOTES.md 2026-12-13).
// The test runs before every step, the root's children included, and a packet whose active
// rays point into different direction octants splits before its first step.

fn trace_packet_sg(ray: Ray, lane_valid: bool, sg_size: u32) -> Hit {
    var best = Hit(ray.tmax, INVALID_PRIM, 0.0, 0.0);
    if params.node_count == 0u {
        return miss_hit();
    }
    // Lanes without a (valid) ray take part in the votes as inactive lanes.
    let takes_part = lane_valid && ray_valid(ray);
    let pre = ray_pre(ray);
    var stack: RayStack;
    stack_init(&stack);
    let root = load_node(0u);
    var cur = vec2<u32>(root.left_or_first, root.count);
    /*stat boxes(select(0u, 1u, takes_part))*/
    var lane_on = takes_part && child_box(pre, root, ray.tmin, best.t) != f32_inf();
    var done = !takes_part;
    var packet = subgroupAny(lane_on);
    var split = false;
    // Rays of different direction octants order children differently and soon part ways: such
    // a packet goes single-ray at once (random rays, mostly), before its first step.
    if packet {
        let d = ray.dir;
        let octant = select(0u, 1u, d.x < 0.0) | select(0u, 2u, d.y < 0.0) | select(0u, 4u, d.z < 0.0);
        let lo = subgroupMin(select(8u, octant, lane_on));
        let hi = subgroupMax(select(0u, octant, lane_on));
        split = lo != hi;
    }
    var iterations = 0u;
    while packet && !split {
        // Divergence ends the packet, tested before every step, the root's children included:
        // a packet whose rays do not all enter the root goes single-ray at once.
        if subgroupAdd(select(0u, 1u, lane_on)) < sg_size {
            split = true;
            break;
        }
        if iteration_capped(&iterations) {
            break;
        }
        var pop = false;
        if cur.y == 0u {
            /*stat node*/
            let l = load_node(cur.x);
            let r = load_node(cur.x + 1u);
            var tl = f32_inf();
            var tr = f32_inf();
            if lane_on {
                /*stat boxes(2u)*/
                tl = child_box(pre, l, ray.tmin, best.t);
                tr = child_box(pre, r, ray.tmin, best.t);
            }
            let ref_l = vec2<u32>(l.left_or_first, l.count);
            let ref_r = vec2<u32>(r.left_or_first, r.count);
            let hit_l = tl != f32_inf();
            let hit_r = tr != f32_inf();
            let any_l = subgroupAny(hit_l);
            let any_r = subgroupAny(hit_r);
            if any_l && any_r {
                var vote = 0i;
                if hit_l || hit_r {
                    vote = select(-1i, 1i, hit_l && (!hit_r || tl <= tr));
                }
                // Ties go to the left child, as in the single-ray order.
                let left_first = subgroupAdd(vote) >= 0i;
                let sp = stack.sp;
                if sp >= STACK_SIZE {
                    report_error(STATUS_STACK_OVERFLOW);
                    break;
                }
                stack_push(&stack, select(cur.x, cur.x + 1u, left_first), select(tl, tr, left_first));
                cur = select(ref_r, ref_l, left_first);
                lane_on = select(hit_r, hit_l, left_first);
            } else if any_l {
                cur = ref_l;
                lane_on = hit_l;
            } else if any_r {
                cur = ref_r;
                lane_on = hit_r;
            } else {
                pop = true;
            }
        } else {
            /*stat node*/
            if lane_on {
                if intersect_leaf(ray, pre, cur, &best) && ANY_HIT {
                    done = true;
                }
            }
            pop = true;
        }
        if pop {
            // The next node on the stack that some ray of the packet is active in.
            packet = false;
            while stack.sp > 0u {
                stack.sp -= 1u;
                let n = load_node(stack.node[stack.sp]);
                lane_on = !done && stack.t[stack.sp] <= best.t;
                if subgroupAny(lane_on) {
                    cur = vec2<u32>(n.left_or_first, n.count);
                    packet = true;
                    break;
                }
            }
        }
    }
    if split && !done {
        // Divergence: this lane goes on alone from the packet's node and stack.
        traverse_single(ray, pre, &stack, cur, lane_on, &best);
    }
    if best.prim == INVALID_PRIM {
        return miss_hit();
    }
    return best;
}

@compute @workgroup_size(WG_SIZE)
fn trace_subgroup(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(subgroup_size) sg_size: u32,
) {
    // Every lane runs the packet loop (idle lanes as inactive members), so the subgroup
    // operations see the whole subgroup.
    let slot = fetch_ray(wg.y * nwg.x + wg.x, lid);
    let hit = trace_packet_sg(slot.ray, slot.valid, sg_size);
    if slot.valid {
        store_result(slot.index, hit);
    }
}
