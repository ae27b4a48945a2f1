// Ray/triangle tests, two-sided (no culling); a hit needs tmin < t < tmax. Both return
// (t, u, v) with the hit point (1 - u - v) * v0 + u * v1 + v * v2, or t = +inf on a miss.
// Mirrors `raypack_bvh::traverse::TriangleTest::{Standard, Watertight}`.

// Möller & Trumbore, "Fast, Minimum Storage Ray/Triangle Intersection" (JGT 1997).
fn ray_tri_standard(ray: Ray, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>, tmax: f32) -> vec3<f32> {
    let miss = vec3<f32>(f32_inf(), 0.0, 0.0);
    let e1 = b - a;
    let e2 = c - a;
    let p = cross(ray.dir, e2);
    let det = dot(e1, p);
    if det == 0.0 {
        return miss;
    }
    let inv_det = 1.0 / det;
    let s = ray.origin - a;
    let u = dot(s, p) * inv_det;
    let q = cross(s, e1);
    let v = dot(ray.dir, q) * inv_det;
    let t = dot(e2, q) * inv_det;
    // Written so that any NaN fails, like the CPU reference.
    if !(u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > ray.tmin && t < tmax) {
        return miss;
    }
    return vec3<f32>(t, u, v);
}

// Per-ray values of the watertight test: the axis permutation (kz = largest |dir| component,
// kx, ky swapped when dir[kz] < 0 to keep the winding) and the shear.
struct WatertightPre {
    perm: vec3<u32>,
    shear: vec3<f32>,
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
    return WatertightPre(vec3<u32>(kx, ky, kz), vec3<f32>(ray.dir[kx] / dz, ray.dir[ky] / dz, 1.0 / dz));
}

// Woop, Benthin & Wald, "Watertight Ray/Triangle Intersection" (JCGT 2013). WGSL has no f64,
// so the paper's double-precision fallback for edge functions that are exactly zero is not
// taken: such rays (exactly through an edge in the sheared space) count the edge as inside.
fn ray_tri_watertight(ray: Ray, pre: WatertightPre, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>, tmax: f32) -> vec3<f32> {
    let miss = vec3<f32>(f32_inf(), 0.0, 0.0);
    let pa = a - ray.origin;
    let pb = b - ray.origin;
    let pc = c - ray.origin;
    let ax = pa[pre.perm.x] - pre.shear.x * pa[pre.perm.z];
    let ay = pa[pre.perm.y] - pre.shear.y * pa[pre.perm.z];
    let bx = pb[pre.perm.x] - pre.shear.x * pb[pre.perm.z];
    let by = pb[pre.perm.y] - pre.shear.y * pb[pre.perm.z];
    let cx = pc[pre.perm.x] - pre.shear.x * pc[pre.perm.z];
    let cy = pc[pre.perm.y] - pre.shear.y * pc[pre.perm.z];
    let eu = cx * by - cy * bx;
    let ev = ax * cy - ay * cx;
    let ew = bx * ay - by * ax;
    if (eu < 0.0 || ev < 0.0 || ew < 0.0) && (eu > 0.0 || ev > 0.0 || ew > 0.0) {
        return miss;
    }
    let det = eu + ev + ew;
    if det == 0.0 {
        return miss;
    }
    let az = pre.shear.z * pa[pre.perm.z];
    let bz = pre.shear.z * pb[pre.perm.z];
    let cz = pre.shear.z * pc[pre.perm.z];
    let t_scaled = eu * az + ev * bz + ew * cz;
    let inv_det = 1.0 / det;
    let t = t_scaled * inv_det;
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
