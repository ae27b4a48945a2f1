// trace_packet: the PRAM packet traversal of Günther, Popov, Seidel & Slusallek, "Realtime
// Ray Tracing on GPU with BVH-based Packet Traversal" (RT 2007). A workgroup is a packet of
// WG_SIZE rays (a pixel tile for camera rays) that walks the BVH together:
// - at an inner node every active ray tests both children; a parallel OR decides whether
//   anyone visits each child; when both are visited, a parallel sum of +-1 votes picks the
//   child more rays want first, and the other goes on ONE stack in workgroup memory, written
//   by invocation 0 only;
// - at a leaf the invocations load its triangles cooperatively into workgroup memory (WG_SIZE
//   at a time), then every active ray tests all of them;
// - a ray is active in a node when its box test (entry distance <= its closest hit) passed:
//   for a child it descends into, the test it just made; for a popped node, it tests the box
//   again. Finished rays (any-hit found, idle lanes) stay masked while the packet continues.
// All decisions go through workgroup memory read with workgroupUniformLoad, so the loop's
// control flow is uniform and the barriers inside it are valid.

const NODE_DONE: u32 = 0xffffffffu;
// How rays decide whether they are active in the node the packet enters.
const ENTER_RETEST: u32 = 0u;
const ENTER_LEFT: u32 = 1u;
const ENTER_RIGHT: u32 = 2u;
// The packet continues the same leaf with its next WG_SIZE triangles.
const ENTER_CONTINUE: u32 = 3u;

// Entries of the packet's stack (the tree's depth rounded up to raypack_gpu's STACK_SIZES): an
// override, as the stack is in workgroup memory.
override STACK_SIZE: u32 = 32u;

// The node the packet is in: (index or NODE_DONE, count, left_or_first, ENTER_*).
var<workgroup> sh_cur: vec4<u32>;
var<workgroup> sh_stack: array<u32, STACK_SIZE>;
// Touched by invocation 0 only.
var<workgroup> sh_sp: u32;
var<workgroup> sh_iterations: u32;
var<workgroup> sh_tris: array<Triangle, WG_SIZE>;

// Invocation 0: move the packet to `node`.
fn packet_enter(node: u32, mode: u32) {
    let n = load_node(node);
    sh_cur = vec4<u32>(node, n.count, n.left_or_first, mode);
}

// Invocation 0: move the packet to the top of the stack, or finish.
fn packet_pop() {
    if sh_sp == 0u {
        sh_cur = vec4<u32>(NODE_DONE, 0u, 0u, 0u);
    } else {
        sh_sp -= 1u;
        packet_enter(sh_stack[sh_sp], ENTER_RETEST);
    }
}

@compute @workgroup_size(WG_SIZE)
fn trace_packet(ids: LaneIds) {
    let lid = ids.lid;
    let slot = fetch_ray(ids.wg.y * ids.nwg.x + ids.wg.x, lid);
    let ray = slot.ray;
    let box_pre = ray_box_pre(ray);
    let tri_pre = watertight_pre(ray);
    var best = Hit(ray.tmax, INVALID_PRIM, 0.0, 0.0);
    // Finished: an idle lane, an invalid ray, or an any-hit ray that found its hit.
    var done = !slot.valid || !ray_valid(ray);
    var hit_l = false;
    var hit_r = false;
    var in_node = false;

    if lid == 0u {
        sh_sp = 0u;
        sh_iterations = 0u;
        if params.node_count == 0u {
            sh_cur = vec4<u32>(NODE_DONE, 0u, 0u, 0u);
        } else {
            packet_enter(0u, ENTER_RETEST);
        }
    }
    loop {
        let cur = workgroupUniformLoad(&sh_cur);
        if cur.x == NODE_DONE {
            break;
        }
        // Enter the node: is this ray active in it?
        switch cur.w {
            case ENTER_LEFT: {
                in_node = hit_l;
            }
            case ENTER_RIGHT: {
                in_node = hit_r;
            }
            case ENTER_CONTINUE: {}
            default: {
                let n = load_node(cur.x);
                /*stat boxes(select(0u, 1u, !done))*/
                in_node = ray_box(box_pre, n.min, n.max, ray.tmin, best.t) != f32_inf();
            }
        }
        in_node = in_node && !done;

        if cur.y == 0u {
            // Inner node: every active ray tests both children.
            /*stat node*/
            let l = load_node(cur.z);
            let r = load_node(cur.z + 1u);
            var tl = f32_inf();
            var tr = f32_inf();
            if in_node {
                /*stat boxes(2u)*/
                tl = ray_box(box_pre, l.min, l.max, ray.tmin, best.t);
                tr = ray_box(box_pre, r.min, r.max, ray.tmin, best.t);
            }
            hit_l = tl != f32_inf();
            hit_r = tr != f32_inf();
            var vote = 0;
            if hit_l && hit_r {
                vote = select(-1, 1, tl <= tr);
            }
            // Parallel OR per child and parallel sum of the order votes.
            let red = packet_reduce(ids, hit_l, hit_r, vote);
            if lid == 0u {
                let go_l = red.x != 0;
                let go_r = red.y != 0;
                if go_l && go_r {
                    // Ties go to the left child, as in the single-ray order.
                    let left_first = red.z >= 0;
                    if sh_sp >= STACK_SIZE {
                        report_error(STATUS_STACK_OVERFLOW);
                        sh_cur = vec4<u32>(NODE_DONE, 0u, 0u, 0u);
                    } else {
                        sh_stack[sh_sp] = select(cur.z, cur.z + 1u, left_first);
                        sh_sp += 1u;
                        packet_enter(select(cur.z + 1u, cur.z, left_first), select(ENTER_RIGHT, ENTER_LEFT, left_first));
                    }
                } else if go_l {
                    packet_enter(cur.z, ENTER_LEFT);
                } else if go_r {
                    packet_enter(cur.z + 1u, ENTER_RIGHT);
                } else {
                    packet_pop();
                }
            }
        } else {
            // Leaf: skip it unless some ray is active.
            /*stat node*/
            let red = packet_reduce(ids, in_node, false, 0);
            let n = min(cur.y, WG_SIZE);
            if red.x != 0 {
                // Load up to WG_SIZE triangles cooperatively, then all rays test them.
                if lid < n {
                    sh_tris[lid] = load_tri(cur.z + lid);
                }
                workgroupBarrier();
                if in_node {
                    for (var k = 0u; k < n; k += 1u) {
                        let tri = sh_tris[k];
                        /*stat tri*/
                        let h = ray_tri(ray, tri_pre, tri, best.t);
                        if h.x != f32_inf() {
                            best = Hit(h.x, tri_prim(tri), h.y, h.z);
                            if ANY_HIT {
                                done = true;
                                break;
                            }
                        }
                    }
                }
                workgroupBarrier();
            }
            if lid == 0u {
                if red.x != 0 && cur.y > n {
                    sh_cur = vec4<u32>(cur.x, cur.y - n, cur.z + n, ENTER_CONTINUE);
                } else {
                    packet_pop();
                }
            }
        }
        // Bound the loop: a corrupt BVH (a cycle) ends in an error flag, not a hang.
        if lid == 0u {
            sh_iterations += 1u;
            if sh_iterations > params.iteration_cap {
                report_error(STATUS_ITERATION_CAP);
                sh_cur = vec4<u32>(NODE_DONE, 0u, 0u, 0u);
            }
        }
    }
    if lid == 0u {
        report_iterations(sh_iterations);
    }
    if slot.valid {
        store_result(slot.index, best);
    }
}
