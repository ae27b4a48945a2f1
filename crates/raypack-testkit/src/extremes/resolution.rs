//! What counts as exact for f32 input: an answer that differs from the f64 reference only
//! within f32's resolution of the input ([`within_resolution`]), and the f64 distances it uses.

use glam::{DVec3, Vec3};
use raypack_bvh::{Hit, Ray};

/// f32 resolution of the input near `tri` and the ray's origin: [`RESOLUTION_ULPS`] ulps of
/// the largest coordinate magnitude.
fn resolution(tri: &[Vec3; 3], ray: &Ray) -> f64 {
    let m = tri
        .iter()
        .chain(std::iter::once(&ray.o()))
        .map(|v| v.abs().max_element())
        .fold(0.0f32, f32::max);
    RESOLUTION_ULPS * f64::from(f32::EPSILON) * f64::from(m)
}

/// Ulps of the input's coordinates within which an answer counts as exact for a perturbed
/// input (backward error).
pub const RESOLUTION_ULPS: f64 = 16.0;

/// True when answer `h` differs from the f64 answer `f` only within f32's resolution of the
/// input — the answer is exact for a scene perturbed by at most [`RESOLUTION_ULPS`] ulps:
/// - a hit `h` that f64 does not confirm is fine if its point `o + t·d` lies within that
///   distance of its triangle (a ray in or grazing the plane, a sliver narrower than an ulp);
/// - an f64 hit that `h` misses (or answers farther away, on another triangle) is fine if the
///   ray passes within that distance of the f64 triangle's boundary;
/// - both hit the same triangle at different `t` (a grazing ray): `h`'s point must be on it.
///
/// The relative `t` tolerance of `raypack_bvh::compare` is kept for both-hit answers.
pub fn within_resolution(ray: &Ray, h: &Hit, f: &Hit, tris: &[[Vec3; 3]]) -> bool {
    let o = ray.o().as_dvec3();
    let d = ray.d().as_dvec3();
    let ok_hit = |h: &Hit| {
        tris.get(h.prim as usize).is_some_and(|t| {
            let p = o + d * f64::from(h.t);
            point_triangle_distance(p, t) <= resolution(t, ray)
        })
    };
    let ok_miss = |f: &Hit| {
        tris.get(f.prim as usize).is_some_and(|t| {
            let tol = resolution(t, ray);
            (0..3).any(|k| {
                ray_segment_distance(o, d, t[k].as_dvec3(), t[(k + 1) % 3].as_dvec3()) <= tol
            })
        })
    };
    match (h.is_hit(), f.is_hit()) {
        (true, false) => ok_hit(h),
        (false, true) => ok_miss(f),
        // Both hit: `h`'s point must be on its triangle; if it is farther than f64's hit on
        // another triangle, that one must have been missed within resolution.
        (true, true) => ok_hit(h) && (h.t <= f.t || h.prim == f.prim || ok_miss(f)),
        (false, false) => true,
    }
}

/// Distance from `p` to the triangle (closest point after Ericson, *Real-Time Collision
/// Detection*, 2005, §5.1.5), in f64.
pub fn point_triangle_distance(p: DVec3, tri: &[Vec3; 3]) -> f64 {
    let [a, b, c] = tri.map(|v| v.as_dvec3());
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + ab * v)).length();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + ac * w)).length();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).length();
    }
    let denom = 1.0 / (va + vb + vc);
    if !denom.is_finite() {
        // Degenerate triangle: the nearest of its three edges.
        return [(a, b), (b, c), (c, a)]
            .iter()
            .map(|&(s, e)| point_segment_distance(p, s, e))
            .fold(f64::INFINITY, f64::min);
    }
    let (v, w) = (vb * denom, vc * denom);
    (p - (a + ab * v + ac * w)).length()
}

fn point_segment_distance(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let l2 = ab.length_squared();
    let s = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * s)).length()
}

/// Distance between the half-line `o + t·d` (`t ≥ 0`) and the segment `ab`, in f64: the
/// closest points of the two lines, clamped to the segment and the half-line (Ericson §5.1.9).
pub fn ray_segment_distance(o: DVec3, d: DVec3, a: DVec3, b: DVec3) -> f64 {
    let (e, r) = (b - a, o - a);
    let (dd, ee, de) = (d.dot(d), e.dot(e), d.dot(e));
    let (dr, er) = (d.dot(r), e.dot(r));
    let denom = dd * ee - de * de;
    // s on the segment [0, 1], t on the ray [0, inf).
    let mut s = if denom > 0.0 {
        ((de * dr - dd * er) / -denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (de * s - dr) / dd;
    if t < 0.0 {
        t = 0.0;
        s = if ee > 0.0 {
            (er / ee).clamp(0.0, 1.0)
        } else {
            0.0
        };
    }
    ((o + d * t) - (a + e * s)).length()
}
