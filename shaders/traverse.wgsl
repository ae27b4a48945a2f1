// traverse: the single-ray traversal loop shared by trace_single and trace_subgroup (which falls
// back to it when its packet diverges). One ray, a private stack, ordered traversal (the nearer child
// first, the farther one pushed with its entry distance and skipped on pop when a closer hit
// was found meanwhile). Mirrors `raypack_bvh::traverse::{intersect, occluded}`.
//
// The difference from trace_plain (the baseline): a node is never read for itself. Children
// are stored side by side (left at `left_or_first`, right at `left_or_first + 1`), so the 64
// bytes of the pair are one node of Aila & Laine's layout ("Understanding the Efficiency of
// Ray Traversal on GPUs", HPG 2009): the traversal carries each child's (left_or_first, count)
// from the pair it was tested in — down the tree and through the stack — and a step reads only
// the pair it tests (64 bytes instead of 96, and no dependent load of the node before it);
// only a pop reads the popped node.
//
// Tuning override (measured in benches/NOTES.md; Aila & Laine's while-while loop was tried too
// and was 1.4–2.6× slower under naga + the NVIDIA driver, so it is gone):
// - FAST_BOX: slabs as fma(b, 1/d, -o/d) (one fma per plane instead of sub + mul, no handling
//   of origins exactly on a slab plane of an axis the ray is parallel to). Rounds differently
//   from the CPU reference, so only for the `standard` precision mode.
// STACK_SIZE is generated from Rust (naga 30 cannot size a private array with an override).

override FAST_BOX: bool = false;

// Per-ray values of the FAST_BOX slab test.
struct FastBoxPre {
    inv_dir: vec3<f32>,
    org_inv: vec3<f32>,
    neg: vec3<bool>,
}

fn fast_box_pre(pre: RayBoxPre) -> FastBoxPre {
    return FastBoxPre(pre.inv_dir, pre.origin * pre.inv_dir, pre.neg);
}

fn fast_box(pre: FastBoxPre, bmin: vec3<f32>, bmax: vec3<f32>, tmin: f32, t_far: f32) -> f32 {
    let t0 = fma(bmin, pre.inv_dir, -pre.org_inv);
    let t1 = fma(bmax, pre.inv_dir, -pre.org_inv);
    let near = select(t0, t1, pre.neg);
    let far = select(t1, t0, pre.neg);
    let tn = max(max(near.x, near.y), max(near.z, tmin));
    let tf = min(min(far.x, far.y), min(far.z, t_far));
    return select(f32_inf(), tn, tn <= tf);
}



// The ray's stack (`RayStack`, `stack_init`, `stack_push`, `stack_node`, `stack_t`) is generated
// by raypack_gpu::compose: private arrays, or (`Tuning::workgroup_stack`) a slice of workgroup
// memory per lane, which — unlike a private array — WGSL does not zero-fill for every ray (the
// pipeline turns workgroup zero-initialisation off; every entry is written before it is read).
// Entries are node indices and the ray's entry distance into the node (+inf: the ray does not
// enter it; trace_subgroup pushes for the whole packet). A first version carried each child's
// (left_or_first, count) through the stack (12-byte entries) and was 4–13 % slower on the H100.

// Per-ray values of the box and triangle tests.
struct RayPre {
    box_pre: RayBoxPre,
    fast: FastBoxPre,
    tri: WatertightPre,
}

fn ray_pre(ray: Ray) -> RayPre {
    let b = ray_box_pre(ray);
    return RayPre(b, fast_box_pre(b), watertight_pre(ray));
}

// Entry distance into node `n`'s box (+inf: missed), by the test the variant selects.
fn child_box(pre: RayPre, n: BvhNode, tmin: f32, t_far: f32) -> f32 {
    if FAST_BOX {
        return fast_box(pre.fast, n.min, n.max, tmin, t_far);
    }
    return ray_box(pre.box_pre, n.min, n.max, tmin, t_far);
}

// Tests the triangles of leaf `cur` against `best`; true when one was hit.
fn intersect_leaf(ray: Ray, pre: RayPre, cur: vec2<u32>, best: ptr<function, Hit>) -> bool {
    var found = false;
    for (var k = 0u; k < cur.y; k += 1u) {
        let tri = load_tri(cur.x + k);
        let h = ray_tri(ray, pre.tri, tri, (*best).t);
        if h.x != f32_inf() {
            *best = Hit(h.x, tri_prim(tri), h.y, h.z);
            found = true;
            if ANY_HIT {
                break;
            }
        }
    }
    return found;
}

// Pops the next node the ray still reaches before its closest hit into `cur`; false when the
// stack holds none. With STACK_DISTANCES the entry's stored distance decides; without, the
// stack holds node indices only (half the bytes WGSL zero-fills per ray) and the popped node's
// box is tested again.
fn pop_node(ray: Ray, pre: RayPre, stack: ptr<function, RayStack>, cur: ptr<function, vec2<u32>>, best_t: f32) -> bool {
    while (*stack).sp > 0u {
        (*stack).sp -= 1u;
        if STACK_DISTANCES {
            if stack_t(stack, (*stack).sp) <= best_t {
                let n = load_node(stack_node(stack, (*stack).sp));
                *cur = vec2<u32>(n.left_or_first, n.count);
                return true;
            }
        } else {
            let n = load_node(stack_node(stack, (*stack).sp));
            if child_box(pre, n, ray.tmin, best_t) != f32_inf() {
                *cur = vec2<u32>(n.left_or_first, n.count);
                return true;
            }
        }
    }
    return false;
}

// Traverses from node `cur_in` (when `alive`) and then the stack, improving `best` (its t is
// the far limit; prim INVALID_PRIM while nothing was hit).
fn traverse_single(ray: Ray, pre: RayPre, stack: ptr<function, RayStack>, cur_in: vec2<u32>, alive_in: bool, best: ptr<function, Hit>) {
    var cur = cur_in;
    var alive = alive_in;
    if !alive {
        alive = pop_node(ray, pre, stack, &cur, (*best).t);
    }
    var iterations = 0u;
    while alive {
        // Bound the loop: a corrupt BVH (a cycle) ends in an error flag, not a hang.
        iterations += 1u;
        if iterations > params.iteration_cap {
            report_error(STATUS_ITERATION_CAP);
            return;
        }
        var pop = false;
        if cur.y == 0u {
            // Inner node: test both children, go to the nearer, push the farther.
            let l = load_node(cur.x);
            let r = load_node(cur.x + 1u);
            let tl = child_box(pre, l, ray.tmin, (*best).t);
            let tr = child_box(pre, r, ray.tmin, (*best).t);
            let hit_l = tl != f32_inf();
            let hit_r = tr != f32_inf();
            if hit_l && hit_r {
                let sp = (*stack).sp;
                if sp >= STACK_SIZE {
                    report_error(STATUS_STACK_OVERFLOW);
                    return;
                }
                let left_first = tl <= tr;
                stack_push(stack, select(cur.x, cur.x + 1u, left_first), select(tl, tr, left_first));
                cur = select(vec2<u32>(r.left_or_first, r.count), vec2<u32>(l.left_or_first, l.count), left_first);
            } else if hit_l {
                cur = vec2<u32>(l.left_or_first, l.count);
            } else if hit_r {
                cur = vec2<u32>(r.left_or_first, r.count);
            } else {
                pop = true;
            }
        }
        if !pop && cur.y != 0u {
            if intersect_leaf(ray, pre, cur, best) && ANY_HIT {
                return;
            }
            pop = true;
        }
        if pop {
            alive = pop_node(ray, pre, stack, &cur, (*best).t);
        }
    }
}
