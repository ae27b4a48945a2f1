// trace_instanced: one ray per invocation through a two-level structure (raypack_bvh::tlas):
// the ordered loop of traverse.wgsl over the top level, whose leaves are instances; at each
// instance the ray is taken to object space and traced through the instance's mesh by
// traverse_single itself, its interval ending at the closest hit so far. Mirrors
// `raypack_bvh::traverse::intersect_instances` (shaders/traverse.wgsl has the loop's notes).
//
// Everything lives in the scene's node array (so the chunked bindings, and the user module,
// are the single-level ones): the top level's nodes from 0, whose leaves point at instance
// records (two node slots each: the 3x4 world-to-object rows, then the mesh's root slot and
// the instance id, `raypack_gpu::GpuInstance`), and every mesh's nodes, their indices rebased
// onto the shared node and triangle arrays.

// Twin of `raypack_bvh::tlas::InstanceHit` (20 bytes): a miss has instance == INVALID_PRIM.
struct InstanceHit {
    hit: Hit,
    instance: u32,
}

// The instance whose mesh is being traced: what the WGSL module's filter hook
// (`ModuleOptions::filter`) hands the caller's rp_filter_instance. Unread elsewhere.
var<private> hit_instance: u32;

struct InstanceRecord {
    w0: vec4<f32>,
    w1: vec4<f32>,
    w2: vec4<f32>,
    blas_root: u32,
    instance: u32,
}

fn load_instance(slot: u32) -> InstanceRecord {
    let a = load_node(slot);
    let b = load_node(slot + 1u);
    return InstanceRecord(
        vec4<f32>(a.min, bitcast<f32>(a.left_or_first)),
        vec4<f32>(a.max, bitcast<f32>(a.count)),
        vec4<f32>(b.min, bitcast<f32>(b.left_or_first)),
        bitcast<u32>(b.max.x),
        bitcast<u32>(b.max.y),
    );
}

// ((w.x * p.x + w.y * p.y) + w.z * p.z) + w.w: `Transform3x4::transform_point`'s order.
fn affine_row(w: vec4<f32>, p: vec3<f32>, one: f32) -> f32 {
    return ((w.x * p.x + w.y * p.y) + w.z * p.z) + w.w * one;
}

fn object_ray(ray: Ray, m: InstanceRecord, tmax: f32) -> Ray {
    let o = vec3<f32>(affine_row(m.w0, ray.origin, 1.0), affine_row(m.w1, ray.origin, 1.0), affine_row(m.w2, ray.origin, 1.0));
    let d = vec3<f32>(affine_row(m.w0, ray.dir, 0.0), affine_row(m.w1, ray.dir, 0.0), affine_row(m.w2, ray.dir, 0.0));
    return Ray(o, ray.tmin, d, tmax);
}

// Traces instance `m`'s mesh in object space; true when it improved `best`.
fn trace_instance(ray: Ray, m: InstanceRecord, stack: ptr<function, RayStack>, best: ptr<function, InstanceHit>) -> bool {
    let oray = object_ray(ray, m, (*best).hit.t);
    if !ray_valid(oray) {
        return false;
    }
    var pre = ray_pre(oray);
    let root = load_node(m.blas_root);
    // Robust mode's scale is the mesh's: its root box seen from the object-space origin.
    if WATERTIGHT && CONSERVATIVE {
        pre.tri.scale = ray_scale(oray.origin, root.min, root.max);
        pre.tri.inv_scale = 1.0 / pre.tri.scale;
    }
    /*stat boxes(1u)*/
    if child_box(pre, root, oray.tmin, oray.tmax) == f32_inf() {
        return false;
    }
    var h = Hit(oray.tmax, INVALID_PRIM, 0.0, 0.0);
    hit_instance = m.instance;
    stack_init(stack);
    traverse_single(oray, pre, stack, vec2<u32>(root.left_or_first, root.count), true, &h);
    if h.prim == INVALID_PRIM {
        return false;
    }
    *best = InstanceHit(h, m.instance);
    return true;
}

// The top-level loop below the root (its own function: the two stacks are set up only for
// rays that enter the root box, as in trace_single).
fn trace_top(ray: Ray, pre: RayPre, root: BvhNode) -> InstanceHit {
    var best = InstanceHit(Hit(ray.tmax, INVALID_PRIM, 0.0, 0.0), INVALID_PRIM);
    var top: RayStack;
    var bottom: RayStack;
    stack_init(&top);
    var cur = vec2<u32>(root.left_or_first, root.count);
    var alive = true;
    var iterations = 0u;
    while alive && !iteration_capped(&iterations) {
        var pop = false;
        if cur.y == 0u {
            let step = inner_step(ray, pre, &top, &cur, best.hit.t);
            if step == STEP_OVERFLOW {
                return best;
            }
            pop = step == STEP_POP;
        }
        if !pop && cur.y != 0u {
            /*stat node*/
            for (var k = 0u; k < cur.y; k += 1u) {
                let m = load_instance(cur.x + 2u * k);
                if trace_instance(ray, m, &bottom, &best) && ANY_HIT {
                    return best;
                }
            }
            pop = true;
        }
        if pop {
            alive = pop_node(&top, &cur, best.hit.t);
        }
    }
    return best;
}

fn trace_instanced_ray(ray: Ray) -> InstanceHit {
    let miss = InstanceHit(miss_hit(), INVALID_PRIM);
    if params.node_count == 0u || !ray_valid(ray) {
        return miss;
    }
    let pre = ray_pre(ray);
    let root = load_node(0u);
    /*stat boxes(1u)*/
    if child_box(pre, root, ray.tmin, ray.tmax) == f32_inf() {
        return miss;
    }
    let best = trace_top(ray, pre, root);
    if best.hit.prim == INVALID_PRIM {
        return miss;
    }
    return best;
}

// The instance of each closest hit (the hits themselves go to out_hits, 16 bytes as for every
// kernel).
@group(0) @binding(6) var<storage, read_write> out_instances: array<u32>;

// The entry point's work (shaders/trace_entry.wgsl).
fn trace_slot(slot: RaySlot) {
    let h = trace_instanced_ray(slot.ray);
    store_result(slot.index, h.hit);
    if !ANY_HIT {
        out_instances[slot.index] = h.instance;
    }
}
