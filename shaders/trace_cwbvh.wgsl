// trace_cwbvh: one ray per invocation over a compressed 8-wide BVH (`raypack_bvh::CwBvh`, after
// Ylitie, Karras & Laine, "Efficient Incoherent Ray Traversal on GPUs Through Compressed Wide
// BVHs", HPG 2017). Mirrors `raypack_bvh::traverse::intersect_cwbvh_per_ray` (its module docs
// have the loop): node groups (child base, hit bits << 24 | imask) on a stack of 8-byte
// entries, hit bits placed by the ray's octant so that the highest is the nearest child (no
// sort), hit leaves tested at once through a 24-bit triangle mask.
//
// The node array is `vec4<u32>` words here (raypack_gpu::compose): record 0 is a header whose
// first two words are the scene's bounds as a BvhNode (what `load_node` reads in this variant:
// the root test and robust mode's scale), node k of the tree is record k + 1 (five words), its
// child indices already rebased by the upload (`GpuScene::new_cwbvh`).
//
// Box tests: the standard precision computes each plane as fma(q, scale / dir, (origin - o) /
// dir), the paper's form; watertight and robust decode the planes exactly as the CPU does
// (origin + q * scale: the product is exact, so fused or not it is one rounding) and take
// ray_box, the CPU's conservative slab test.

// Byte `k` (0..3) of `w`, as f32.
fn byte_f(w: u32, k: u32) -> f32 {
    return f32((w >> (8u * k)) & 0xffu);
}

// The hit bits of slots `base .. base + 4` of a node whose planes for those slots are in the
// words `lo` (x, y, z) and `hi`, and whose meta bytes are `metas`.
fn test_half(ray: Ray, pre: RayPre, origin: vec3<f32>, scale: vec3<f32>, lo: vec3<u32>, hi: vec3<u32>, metas: u32, octinv: u32, t_far: f32) -> u32 {
    let sc = scale * pre.box_pre.inv_dir;
    let off = (origin - pre.box_pre.origin) * pre.box_pre.inv_dir;
    let neg = pre.box_pre.neg;
    var bits = 0u;
    for (var k = 0u; k < 4u; k += 1u) {
        let m = (metas >> (8u * k)) & 0xffu;
        let ql = vec3<f32>(byte_f(lo.x, k), byte_f(lo.y, k), byte_f(lo.z, k));
        let qh = vec3<f32>(byte_f(hi.x, k), byte_f(hi.y, k), byte_f(hi.z, k));
        var t = f32_inf();
        if !WATERTIGHT && !CONSERVATIVE {
            let tn3 = fma(select(ql, qh, neg), sc, off);
            let tf3 = fma(select(qh, ql, neg), sc, off);
            let tn = max(max(tn3.x, tn3.y), max(tn3.z, ray.tmin));
            let tf = min(min(tf3.x, tf3.y), min(tf3.z, t_far));
            t = select(f32_inf(), tn, tn <= tf);
        } else {
            t = ray_box(pre.box_pre, origin + ql * scale, origin + qh * scale, ray.tmin, t_far);
        }
        if m != 0u && t != f32_inf() {
            let inner = (m & 0x18u) == 0x18u;
            let at = select(m & 31u, (m ^ octinv) & 31u, inner);
            bits |= (m >> 5u) << at;
        }
    }
    return bits;
}

// The hit bits of node record `r` (inner children at 24 + (slot ^ octinv), leaf triangles at
// their offsets), its child base and its imask.
fn visit_node(ray: Ray, pre: RayPre, r: u32, octinv: u32, t_far: f32) -> vec3<u32> {
    let w0 = load_node_word(5u * r);
    let w1 = load_node_word(5u * r + 1u);
    let w2 = load_node_word(5u * r + 2u);
    let w3 = load_node_word(5u * r + 3u);
    let w4 = load_node_word(5u * r + 4u);
    let origin = bitcast<vec3<f32>>(w0.xyz);
    let e = vec3<u32>(w0.w & 0xffu, (w0.w >> 8u) & 0xffu, (w0.w >> 16u) & 0xffu);
    let scale = bitcast<vec3<f32>>(e << vec3<u32>(23u));
    // Words: w2 = qlo x (slots 0-3, 4-7), qlo y; w3 = qlo z, qhi x; w4 = qhi y, qhi z.
    let a = test_half(ray, pre, origin, scale, vec3<u32>(w2.x, w2.z, w3.x), vec3<u32>(w3.z, w4.x, w4.z), w1.z, octinv, t_far);
    let b = test_half(ray, pre, origin, scale, vec3<u32>(w2.y, w2.w, w3.y), vec3<u32>(w3.w, w4.y, w4.w), w1.w, octinv, t_far);
    // Slots 4-7 carry slot numbers 4-7 in their meta bytes, so their bits are in place.
    return vec3<u32>(a | b, w1.x, w0.w >> 24u);
}

// Improves `best` (its t is the far limit) with the closest hit below the root.
fn traverse_cwbvh(ray: Ray, pre: RayPre, best: ptr<function, Hit>) {
    var stack: array<vec2<u32>, STACK_SIZE>;
    var sp = 0u;
    let neg = pre.box_pre.neg;
    let octinv = 7u - (select(0u, 4u, neg.x) | select(0u, 2u, neg.y) | select(0u, 1u, neg.z));
    // The root is record 1; its group's imask is empty, so the relative index is 0.
    var group = vec2<u32>(1u, 0x80000000u);
    var iterations = 0u;
    loop {
        if group.y > 0x00ffffffu {
            if iteration_capped(&iterations) {
                return;
            }
            let b = firstLeadingBit(group.y);
            let slot = (b - 24u) ^ octinv;
            let rel = countOneBits(group.y & 0xffu & ((1u << slot) - 1u));
            group.y &= ~(1u << b);
            if group.y > 0x00ffffffu {
                if sp >= STACK_SIZE {
                    report_error(STATUS_STACK_OVERFLOW);
                    return;
                }
                stack[sp] = group;
                sp += 1u;
                /*stat depth(sp)*/
            }
            /*stat node*/ /*stat boxes(8u)*/
            let r = group.x + rel;
            let hits = visit_node(ray, pre, r, octinv, (*best).t);
            group = vec2<u32>(hits.y, (hits.x & 0xff000000u) | hits.z);
            let tri_base = load_node_word(5u * r + 1u).y;
            var tris = hits.x & 0x00ffffffu;
            while tris != 0u {
                let k = firstTrailingBit(tris);
                tris &= tris - 1u;
                let tri = load_tri(tri_base + k);
                /*stat tri*/
                let h = ray_tri(ray, pre.tri, tri, (*best).t);
                if h.x != f32_inf() {
                    *best = Hit(h.x, tri_prim(tri), h.y, h.z);
                    if ANY_HIT {
                        return;
                    }
                }
            }
        }
        if group.y <= 0x00ffffffu {
            if sp == 0u {
                break;
            }
            sp -= 1u;
            group = stack[sp];
        }
    }
}

// Below the root test, in a function of its own so that the stack is only set up for rays
// that enter the scene's bounds.
fn trace_cw_from_root(ray: Ray, pre: RayPre) -> Hit {
    var best = Hit(ray.tmax, INVALID_PRIM, 0.0, 0.0);
    traverse_cwbvh(ray, pre, &best);
    return best;
}

fn trace_ray(ray: Ray) -> Hit {
    if params.node_count <= 1u || !ray_valid(ray) {
        return miss_hit();
    }
    let pre = ray_pre(ray);
    let bounds = load_node(0u);
    /*stat boxes(1u)*/
    if ray_box(pre.box_pre, bounds.min, bounds.max, ray.tmin, ray.tmax) == f32_inf() {
        return miss_hit();
    }
    let best = trace_cw_from_root(ray, pre);
    if best.prim == INVALID_PRIM {
        return miss_hit();
    }
    return best;
}

// The entry point's work (shaders/trace_entry.wgsl).
fn trace_slot(slot: RaySlot) {
    store_result(slot.index, trace_ray(slot.ray));
}
