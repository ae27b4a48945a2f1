// Ray/box slab test (Kay & Kajiya 1986), NaN-safe as in Williams et al. 2005, optionally
// conservative after Ize, "Robust BVH Ray Traversal" (JCGT 2013): each far distance is scaled
// by 1 + 2 gamma(3) so rounding never culls a box the ray touches (with CONSERVATIVE, and always
// with WATERTIGHT). Mirrors `ray_box` in
// `raypack_bvh::traverse`, including its handling of axes the ray is parallel to.

// Per-ray values the slab test reuses.
struct RayBoxPre {
    origin: vec3<f32>,
    inv_dir: vec3<f32>,
    // inv_dir < 0 per axis (true for a -0.0 component, as 1 / -0.0 = -inf on the CPU).
    neg: vec3<bool>,
    // dir == 0 per axis (either sign).
    parallel: vec3<bool>,
}

// 1 / d with a zero component (either sign) replaced by the largest finite float of that
// sign: Vulkan leaves x / 0 undefined, where the CPU reference gets +-inf.
fn safe_inv_dir(d: vec3<f32>) -> vec3<f32> {
    let big = vec3<f32>(3.4028235e38);
    let negative = (bitcast<vec3<u32>>(d) & vec3<u32>(0x80000000u)) != vec3<u32>(0u);
    let fallback = select(big, -big, negative);
    return select(vec3<f32>(1.0) / d, fallback, d == vec3<f32>(0.0));
}

fn ray_box_pre(ray: Ray) -> RayBoxPre {
    let inv = safe_inv_dir(ray.dir);
    return RayBoxPre(ray.origin, inv, inv < vec3<f32>(0.0), ray.dir == vec3<f32>(0.0));
}

// Entry distance of the ray into the box clipped to [tmin, t_far], or +inf when it misses.
fn ray_box(pre: RayBoxPre, bmin: vec3<f32>, bmax: vec3<f32>, tmin: f32, t_far: f32) -> f32 {
    let t0 = (bmin - pre.origin) * pre.inv_dir;
    let t1 = (bmax - pre.origin) * pre.inv_dir;
    // Select near/far planes by the direction's sign (keeps empty boxes empty).
    var near = select(t0, t1, pre.neg);
    var far = select(t1, t0, pre.neg);
    // The watertight test implies conservative slabs (`TraceOptions::conservative_far`):
    // without them the BVH culls boxes a vertex lies on, and closed meshes leak.
    if CONSERVATIVE || WATERTIGHT {
        far = far * IZE_FAR_SCALE;
    }
    // Origin exactly on a slab plane of an axis the ray is parallel to: the CPU reference
    // computes 0 * inf = NaN there and lets that axis not constrain the interval; do the same.
    near = select(near, vec3<f32>(-f32_inf()), pre.parallel & (near == vec3<f32>(0.0)));
    far = select(far, vec3<f32>(f32_inf()), pre.parallel & (far == vec3<f32>(0.0)));
    let tn = max(max(near.x, near.y), max(near.z, tmin));
    let tf = min(min(far.x, far.y), min(far.z, t_far));
    return select(f32_inf(), tn, tn <= tf);
}

// The CPU reference's step 1: rays with a NaN or infinite origin or direction, a zero
// direction or an empty interval miss everything.
fn ray_valid(ray: Ray) -> bool {
    let exp_mask = vec3<u32>(0x7f800000u);
    let finite_o = all((bitcast<vec3<u32>>(ray.origin) & exp_mask) != exp_mask);
    let finite_d = all((bitcast<vec3<u32>>(ray.dir) & exp_mask) != exp_mask);
    return finite_o && finite_d && any(ray.dir != vec3<f32>(0.0)) && ray.tmin < ray.tmax;
}
