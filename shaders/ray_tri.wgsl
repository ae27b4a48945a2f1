// Ray/triangle tests, two-sided (no culling); a hit needs tmin < t < tmax. Both return
// (t, u, v) with the hit point (1 - u - v) * v0 + u * v1 + v * v2, or t = +inf on a miss.
// Mirrors `raypack_bvh::traverse::TriangleTest::{Standard, Watertight}` operation for
// operation (the CPU's f64 fallback for exactly-zero edge functions aside: WGSL has no f64).

// Degenerate-triangle threshold of both tests: `raypack_bvh::traverse::WATERTIGHT_DET_EPS`
// (4 * f32::EPSILON; pinned by raypack-gpu/tests/extremes_gpu.rs).
const DET_EPS: f32 = 4.7683716e-7;

fn l1_norm(x: vec3<f32>) -> f32 {
    let a = abs(x);
    return a.x + a.y + a.z;
}

// Möller & Trumbore, "Fast, Minimum Storage Ray/Triangle Intersection" (JGT 1997), in the
// arrangement of the CPU reference (madmann91's, as obvhs: the normal n = (v0 - v1) x
// (v2 - v0) and Cramer's rule). A hit whose |det| is within rounding of zero relative to the
// edges is rejected (a zero-area or collinear triangle: with fused multiply-adds the cross
// product of parallel edges is rounding noise, not 0).
fn ray_tri_standard(ray: Ray, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>, tmax: f32) -> vec3<f32> {
    let miss = vec3<f32>(f32_inf(), 0.0, 0.0);
    let e1 = a - b;
    let e2 = c - a;
    let n = cross(e1, e2);
    let co = a - ray.origin;
    let rc = cross(ray.dir, co);
    let det = dot(n, ray.dir);
    if det == 0.0 {
        return miss;
    }
    let inv_det = 1.0 / det;
    let u = dot(rc, e2) * inv_det;
    let v = dot(rc, e1) * inv_det;
    let w = 1.0 - u - v;
    // Written so that any NaN fails, like the CPU reference.
    if !(u >= 0.0 && v >= 0.0 && w >= 0.0) {
        return miss;
    }
    if !(abs(det) > DET_EPS * (l1_norm(e1) * l1_norm(e2)) * l1_norm(ray.dir)) {
        return miss;
    }
    let t = dot(n, co) * inv_det;
    if !(t > ray.tmin && t < tmax) {
        return miss;
    }
    return vec3<f32>(t, u, v);
}

// 2^k for k in -126..=127 (clamped), from its bits.
fn pow2_f32(k: i32) -> f32 {
    return bitcast<f32>(u32(clamp(k, -126, 127) + 127) << 23u);
}

// floor(log2 |x|) for normal x; -127 for 0 and subnormals, 128 for inf / NaN.
fn exponent_f32(x: f32) -> i32 {
    return i32((bitcast<u32>(x) >> 23u) & 0xffu) - 127;
}

// Robust mode's per-ray power-of-two scale of the watertight test, from the root box:
// `raypack_bvh::robust::ray_scale` (the same integer operations).
fn ray_scale(origin: vec3<f32>, bmin: vec3<f32>, bmax: vec3<f32>) -> f32 {
    let dv = max(abs(bmin - origin), abs(bmax - origin));
    let dist = max(max(dv.x, dv.y), dv.z);
    let ev = bmax - bmin;
    let ext = max(max(ev.x, ev.y), ev.z);
    let ed = exponent_f32(dist);
    let ee = select(ed, exponent_f32(ext), ext > 0.0);
    return pow2_f32(-(2 * ee + ed) / 3);
}

// Per-ray values of the watertight test: the axis permutation (kz = largest |dir| component,
// kx, ky swapped when dir[kz] < 0 to keep the winding), the shear, |Sx| + |Sy| (for the
// degenerate bound), and robust mode's scale (1 otherwise) with its inverse.
struct WatertightPre {
    perm: vec3<u32>,
    shear: vec3<f32>,
    sxy: f32,
    scale: f32,
    inv_scale: f32,
}

fn watertight_pre(ray: Ray) -> WatertightPre {
    let ad = abs(ray.dir);
    var kz = 0u;
    if ad.y > ad.x {
        kz = 1u;
    }
    if ad.z > max(ad.x, ad.y) {
        kz = 2u;
    }
    var kx = (kz + 1u) % 3u;
    var ky = (kx + 1u) % 3u;
    if ray.dir[kz] < 0.0 {
        let tmp = kx;
        kx = ky;
        ky = tmp;
    }
    let dz = ray.dir[kz];
    let shear = vec3<f32>(ray.dir[kx] / dz, ray.dir[ky] / dz, 1.0 / dz);
    // Robust (WATERTIGHT && CONSERVATIVE): the scale for the scene's root box.
    var scale = 1.0;
    if WATERTIGHT && CONSERVATIVE && params.node_count > 0u {
        let root = load_node(0u);
        scale = ray_scale(ray.origin, root.min, root.max);
    }
    return WatertightPre(vec3<u32>(kx, ky, kz), shear, abs(shear.x) + abs(shear.y), scale, 1.0 / scale);
}

// Woop, Benthin & Wald, "Watertight Ray/Triangle Intersection" (JCGT 2013). WGSL has no f64,
// so the paper's double-precision fallback for edge functions that are exactly zero is not
// taken: such rays (exactly through an edge in the sheared space) count the edge as inside.
// Sheared coordinates are multiplied by robust mode's power-of-two scale (exact; see
// `raypack_bvh::robust`), and a hit whose det is within the rounding error of the edge
// functions is rejected (`raypack_bvh::traverse::WATERTIGHT_DET_EPS`).
fn ray_tri_watertight(ray: Ray, pre: WatertightPre, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>, tmax: f32) -> vec3<f32> {
    let miss = vec3<f32>(f32_inf(), 0.0, 0.0);
    let pa = a - ray.origin;
    let pb = b - ray.origin;
    let pc = c - ray.origin;
    let k = pre.scale;
    let ax = (pa[pre.perm.x] - pre.shear.x * pa[pre.perm.z]) * k;
    let ay = (pa[pre.perm.y] - pre.shear.y * pa[pre.perm.z]) * k;
    let bx = (pb[pre.perm.x] - pre.shear.x * pb[pre.perm.z]) * k;
    let by = (pb[pre.perm.y] - pre.shear.y * pb[pre.perm.z]) * k;
    let cx = (pc[pre.perm.x] - pre.shear.x * pc[pre.perm.z]) * k;
    let cy = (pc[pre.perm.y] - pre.shear.y * pc[pre.perm.z]) * k;
    let eu = cx * by - cy * bx;
    let ev = ax * cy - ay * cx;
    let ew = bx * ay - by * ax;
    if (eu < 0.0 || ev < 0.0 || ew < 0.0) && (eu > 0.0 || ev > 0.0 || ew > 0.0) {
        return miss;
    }
    let det = eu + ev + ew;
    let ma = ((abs(pa[pre.perm.x]) + abs(pa[pre.perm.y])) + abs(pa[pre.perm.z]) * pre.sxy) * k;
    let mb = ((abs(pb[pre.perm.x]) + abs(pb[pre.perm.y])) + abs(pb[pre.perm.z]) * pre.sxy) * k;
    let mc = ((abs(pc[pre.perm.x]) + abs(pc[pre.perm.y])) + abs(pc[pre.perm.z]) * pre.sxy) * k;
    let na = abs(ax) + abs(ay);
    let nb = abs(bx) + abs(by);
    let nc = abs(cx) + abs(cy);
    let err = (ma * (nb + nc) + mb * (na + nc)) + mc * (na + nb);
    // Zero, NaN, or within rounding of zero: degenerate as seen along the ray.
    if !(abs(det) > DET_EPS * err) {
        return miss;
    }
    let az = pre.shear.z * pa[pre.perm.z] * k;
    let bz = pre.shear.z * pb[pre.perm.z] * k;
    let cz = pre.shear.z * pc[pre.perm.z] * k;
    let t_scaled = eu * az + ev * bz + ew * cz;
    let inv_det = 1.0 / det;
    let t = t_scaled * inv_det * pre.inv_scale;
    if !(t > ray.tmin && t < tmax) {
        return miss;
    }
    return vec3<f32>(t, ev * inv_det, ew * inv_det);
}

// The test the variant selects (override WATERTIGHT).
fn ray_tri(ray: Ray, pre: WatertightPre, tri: Triangle, tmax: f32) -> vec3<f32> {
    if WATERTIGHT {
        return ray_tri_watertight(ray, pre, tri.v0.xyz, tri.v1.xyz, tri.v2.xyz, tmax);
    }
    return ray_tri_standard(ray, tri.v0.xyz, tri.v1.xyz, tri.v2.xyz, tmax);
}

fn tri_prim(tri: Triangle) -> u32 {
    return bitcast<u32>(tri.v0.w);
}
