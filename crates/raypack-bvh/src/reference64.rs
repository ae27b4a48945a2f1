//! Double-precision ground truth: the closest hit (and any-hit) of f32 rays against f32
//! triangles, computed in `f64` over the same f32 [`Bvh`].
//!
//! # Why this is the reference
//! The inputs are `f32` (24-bit significands) and every input converts to `f64` (53 bits)
//! exactly, so the only error is this module's own arithmetic, 2⁻²⁹ times smaller per
//! operation than the f32 tracers'. Concretely:
//! - **Vertices relative to the origin** `A = a − o` are exact whenever the exponents of `a`
//!   and `o` differ by at most 29 (true for every scene in the test suite: at an offset of
//!   2·10⁵ radii, a sphere of radius 1e-12 still spans only ~18 binary orders).
//! - **Edge functions**: the f64 version of Woop, Benthin & Wald, *Watertight Ray/Triangle
//!   Intersection* (JCGT 2013): vertices sheared into ray space (dominant axis `kz`, shear
//!   `d[kx]/d[kz]`, `d[ky]/d[kz]`), then 2D edge functions `cx·by − cy·bx`. Each vertex's
//!   sheared coordinates are computed once per ray from the vertex alone, so all triangles
//!   sharing it see the same values.
//! - **Watertight by construction**: the edge shared by two triangles is evaluated as
//!   `cx·by − cy·bx` in one and `bx·cy − by·cx` in the other, and IEEE round-to-nearest gives
//!   `fl(x − y) = −fl(y − x)`, so the two values are exact negatives — a ray through an edge's
//!   interior is inside exactly one of the two (or on the edge, value 0, inside both). At a
//!   vertex, the ray's 2D point is within rounding of the shared sheared vertex, and the edge
//!   functions around it are products of those tiny coordinates, accurate to f64 relative
//!   precision. (A first version used scalar triple products `d · (B × C)` without the shear;
//!   it leaked rays aimed exactly at vertices — `d ∥ A` makes every edge function around the
//!   vertex rounding noise of one sign — 8 to 16 of 40,962 vertex rays at some scales.) Unlike
//!   the f32 test, which multiplies coordinates to the third power (`t·det`) and over- or
//!   underflows beyond about 1e±12 relative to the origin, the third power stays inside f64's
//!   1e±308 for coordinates up to 1e±100: the reference is valid at every scale the suite uses.
//! - **Boxes never cull wrongly**: each f32 node box is widened outward by one f32 ulp and the
//!   slab distances `(b − o) / d` (two roundings, ≤ 2·2⁻⁵³ relative) are widened by 4·2⁻⁵³ of
//!   their magnitude, in the spirit of Ize, *Robust BVH Ray Traversal* (JCGT 2013). A hit point
//!   is a convex combination of the triangle's vertices, so it lies in the leaf box and in
//!   every ancestor; a zero direction component is handled by an explicit "origin inside the
//!   slab" test, never by `0 · inf`.
//!
//! # What remains
//! Ties: a ray through a vertex or exactly along an edge can hit two triangles at the same `t`
//! (which one is reported depends on traversal order), and a ray whose edge function is zero
//! to within the f64 rounding of `d · (B × C)` (about 2⁻⁵⁰ relative) may be judged inside or
//! outside. [`crate::compare::classify`] calls those ties (same `t`, different primitive; or
//! one side hits within `EDGE_BARY_TOL` of an edge while the other misses), never mismatches.
//!
//! Rays follow the f32 tracer's validity rule ([`crate::traverse`] step 1): a non-finite or
//! zero direction, a non-finite origin, or `!(tmin < tmax)` (NaN included) is a miss. A hit
//! needs `tmin < t < tmax` with `t` computed in f64; the reported [`Hit`] rounds `t`, `u`, `v`
//! to f32. Triangles are two-sided; `tris` are in original order (reached through
//! `bvh.prim_indices`), as for [`crate::traverse::intersect`].

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::{Bvh, BvhNode, Hit, Ray};

/// Relative widening of the f64 slab distances: twice the bound on their two roundings.
const SLAB_WIDEN: f64 = 4.0 * f64::EPSILON * 0.5;

/// A ray in f64, with the validity rule applied.
#[derive(Clone, Copy, Debug)]
struct Ray64 {
    o: DVec3,
    d: DVec3,
    tmin: f64,
    tmax: f64,
    /// Ray-space axes: `kz` the dominant direction axis, `kx`/`ky` swapped when `d[kz] < 0`
    /// (keeps the winding).
    kx: usize,
    ky: usize,
    kz: usize,
    /// Shear and scale: `d[kx]/d[kz]`, `d[ky]/d[kz]`, `1/d[kz]`.
    sx: f64,
    sy: f64,
    sz: f64,
}

impl Ray64 {
    fn new(ray: &Ray) -> Option<Self> {
        let o = ray.o().as_dvec3();
        let d = ray.d().as_dvec3();
        if !(o.is_finite() && d.is_finite() && ray.tmin < ray.tmax) || d == DVec3::ZERO {
            return None;
        }
        let da = d.abs();
        let kz = if da.x >= da.y && da.x >= da.z {
            0
        } else if da.y >= da.z {
            1
        } else {
            2
        };
        let (mut kx, mut ky) = ((kz + 1) % 3, (kz + 2) % 3);
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        Some(Self {
            o,
            d,
            tmin: f64::from(ray.tmin),
            tmax: f64::from(ray.tmax),
            kx,
            ky,
            kz,
            sx: d[kx] / d[kz],
            sy: d[ky] / d[kz],
            sz: 1.0 / d[kz],
        })
    }
}

/// A closest-hit candidate in full precision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit64 {
    /// Distance along the (unnormalised) direction.
    pub t: f64,
    /// Original primitive index.
    pub prim: u32,
    /// Barycentric weight of `v1`.
    pub u: f64,
    /// Barycentric weight of `v2`.
    pub v: f64,
}

impl Hit64 {
    /// Rounded to the f32 [`Hit`] layout.
    pub fn to_hit(self) -> Hit {
        Hit {
            t: self.t as f32,
            prim: self.prim,
            u: self.u as f32,
            v: self.v as f32,
        }
    }
}

/// One ray against one triangle in f64 (see the module docs): `(t, u, v)` with
/// `tmin < t < t_far`, `u`/`v` weighting `tri[1]`/`tri[2]`; `None` on a miss.
fn tri_f64(r: &Ray64, tri: &[Vec3; 3], t_far: f64) -> Option<(f64, f64, f64)> {
    // Vertices relative to the origin (exact for nearby exponents).
    let a = tri[0].as_dvec3() - r.o;
    let b = tri[1].as_dvec3() - r.o;
    let c = tri[2].as_dvec3() - r.o;
    // A zero-area triangle (repeated or collinear vertices) has nothing to hit. Its normal is
    // exactly zero in f64: edge differences of f32 vertices are exact, their products too,
    // so parallel edges give two equal products whose difference is 0.
    if (b - a).cross(c - a) == DVec3::ZERO {
        return None;
    }
    // Shear into ray space (Woop et al. 2013, §3), in f64.
    let (kx, ky, kz) = (r.kx, r.ky, r.kz);
    let (sx, sy, sz) = (r.sx, r.sy, r.sz);
    let (ax, ay) = (a[kx] - sx * a[kz], a[ky] - sy * a[kz]);
    let (bx, by) = (b[kx] - sx * b[kz], b[ky] - sy * b[kz]);
    let (cx, cy) = (c[kx] - sx * c[kz], c[ky] - sy * c[kz]);
    // 2D edge functions: the weight of each vertex from the opposite edge.
    let wa = cx * by - cy * bx;
    let wb = ax * cy - ay * cx;
    let wc = bx * ay - by * ax;
    // Two-sided, edges inclusive: all of one sign (a NaN fails both branches).
    let all_pos = wa >= 0.0 && wb >= 0.0 && wc >= 0.0;
    let all_neg = wa <= 0.0 && wb <= 0.0 && wc <= 0.0;
    if !(all_pos || all_neg) {
        return None;
    }
    let det = wa + wb + wc;
    if det == 0.0 || !det.is_finite() {
        return None; // The ray lies in the triangle's plane.
    }
    let t_scaled = wa * (sz * a[kz]) + wb * (sz * b[kz]) + wc * (sz * c[kz]);
    let inv = 1.0 / det;
    let t = t_scaled * inv;
    if t > r.tmin && t < t_far {
        Some((t, wb * inv, wc * inv))
    } else {
        None
    }
}

/// Conservative f64 slab test of `node`'s box widened by one f32 ulp: the (widened) entry
/// distance when the ray's `[tmin, t_far]` meets the box, else `None`.
fn box_f64(r: &Ray64, node: &BvhNode, t_far: f64) -> Option<f64> {
    let mut t_enter = r.tmin;
    let mut t_exit = t_far;
    for k in 0..3 {
        let lo = f64::from(node.min[k].next_down());
        let hi = f64::from(node.max[k].next_up());
        if !(lo <= hi) {
            return None; // Inverted or NaN box.
        }
        let (o, d) = (r.o[k], r.d[k]);
        if d == 0.0 {
            // Parallel to the slab: inside or out, for every t.
            if o < lo || o > hi {
                return None;
            }
            continue;
        }
        let (t0, t1) = ((lo - o) / d, (hi - o) / d);
        let (near, far) = if d > 0.0 { (t0, t1) } else { (t1, t0) };
        let near = near - near.abs() * SLAB_WIDEN;
        let far = far + far.abs() * SLAB_WIDEN;
        t_enter = t_enter.max(near);
        t_exit = t_exit.min(far);
    }
    if t_enter <= t_exit {
        Some(t_enter)
    } else {
        None
    }
}

/// Closest hit (`ANY = false`) or first hit (`ANY = true`) in f64. Ends on any tree: each node
/// is visited at most once per visit budget, and out-of-range indices are skipped.
fn trace_f64<const ANY: bool>(bvh: &Bvh, tris: &[[Vec3; 3]], ray: &Ray) -> Option<Hit64> {
    let r = Ray64::new(ray)?;
    let nodes = bvh.nodes.as_slice();
    let root = nodes.first()?;
    box_f64(&r, root, r.tmax)?;
    let mut best: Option<Hit64> = None;
    let mut t_closest = r.tmax;
    let mut stack: Vec<(usize, f64)> = Vec::with_capacity(64);
    stack.push((0, r.tmin));
    let mut budget = nodes.len();
    while let Some((i, t_entry)) = stack.pop() {
        if t_entry > t_closest {
            continue;
        }
        if budget == 0 {
            break;
        }
        budget -= 1;
        let n = &nodes[i];
        if n.is_leaf() {
            let first = n.left_or_first as usize;
            let end = first.saturating_add(n.count as usize);
            for slot in first..end {
                let Some(&prim) = bvh.prim_indices.get(slot) else {
                    break;
                };
                let Some(tri) = tris.get(prim as usize) else {
                    continue;
                };
                if let Some((t, u, v)) = tri_f64(&r, tri, t_closest) {
                    t_closest = t;
                    best = Some(Hit64 { t, prim, u, v });
                    if ANY {
                        return best;
                    }
                }
            }
        } else {
            let c = n.left_or_first as usize;
            if c == 0 || c + 1 >= nodes.len() {
                continue;
            }
            let tl = box_f64(&r, &nodes[c], t_closest);
            let tr = box_f64(&r, &nodes[c + 1], t_closest);
            // Push the farther first so the nearer is popped next.
            match (tl, tr) {
                (Some(a), Some(b)) if b < a => {
                    stack.push((c, a));
                    stack.push((c + 1, b));
                }
                (Some(a), Some(b)) => {
                    stack.push((c + 1, b));
                    stack.push((c, a));
                }
                (Some(a), None) => stack.push((c, a)),
                (None, Some(b)) => stack.push((c + 1, b)),
                (None, None) => {}
            }
        }
    }
    best
}

/// The f64 closest hit of one ray, unrounded; `None` on a miss.
pub fn intersect_ray_f64_exact(bvh: &Bvh, tris: &[[Vec3; 3]], ray: &Ray) -> Option<Hit64> {
    trace_f64::<false>(bvh, tris, ray)
}

/// The f64 closest hit of one ray, rounded to a [`Hit`] ([`Hit::MISS`] on a miss).
pub fn intersect_ray_f64(bvh: &Bvh, tris: &[[Vec3; 3]], ray: &Ray) -> Hit {
    intersect_ray_f64_exact(bvh, tris, ray).map_or(Hit::MISS, Hit64::to_hit)
}

/// True when anything lies on the ray in `(tmin, tmax)`, in f64.
pub fn occluded_ray_f64(bvh: &Bvh, tris: &[[Vec3; 3]], ray: &Ray) -> bool {
    trace_f64::<true>(bvh, tris, ray).is_some()
}

/// Rays per rayon task.
const CHUNK: usize = 256;

/// The f64 closest hits of many rays, in parallel (ambient rayon pool); `hits[i]` answers
/// `rays[i]`. The ground truth of the accuracy tests and of `raypack tradeoff`.
pub fn intersect_f64(bvh: &Bvh, tris: &[[Vec3; 3]], rays: &[Ray]) -> Vec<Hit> {
    rays.par_chunks(CHUNK)
        .flat_map_iter(|c| c.iter().map(|r| intersect_ray_f64(bvh, tris, r)))
        .collect()
}

/// The f64 any-hit answers of many rays, in parallel.
pub fn occluded_f64(bvh: &Bvh, tris: &[[Vec3; 3]], rays: &[Ray]) -> Vec<bool> {
    rays.par_chunks(CHUNK)
        .flat_map_iter(|c| c.iter().map(|r| occluded_ray_f64(bvh, tris, r)))
        .collect()
}

/// The f64 closest hit by testing every triangle (no BVH): checks [`intersect_f64`]'s culling
/// in tests. The lowest primitive index wins among equal `t`.
pub fn intersect_brute_force_f64(tris: &[[Vec3; 3]], ray: &Ray) -> Hit {
    let Some(r) = Ray64::new(ray) else {
        return Hit::MISS;
    };
    let mut best = None;
    let mut t_closest = r.tmax;
    for (p, tri) in tris.iter().enumerate() {
        if let Some((t, u, v)) = tri_f64(&r, tri, t_closest) {
            t_closest = t;
            best = Some(Hit64 {
                t,
                prim: p as u32,
                u,
                v,
            });
        }
    }
    best.map_or(Hit::MISS, Hit64::to_hit)
}

/// One ray against one triangle in f64; `None` on a miss (`prim` is 0).
pub fn intersect_triangle_f64(tri: &[Vec3; 3], ray: &Ray) -> Option<Hit64> {
    let r = Ray64::new(ray)?;
    tri_f64(&r, tri, r.tmax).map(|(t, u, v)| Hit64 { t, prim: 0, u, v })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> Vec<[Vec3; 3]> {
        vec![
            [
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(1.0, 1.0, 0.0),
            ],
            [
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
            ],
        ]
    }

    #[test]
    fn hits_with_barycentrics_and_t() {
        let tri = quad()[0];
        let ray = Ray::infinite(Vec3::new(0.75, 0.25, 2.0), Vec3::new(0.0, 0.0, -2.0));
        let h = intersect_triangle_f64(&tri, &ray).expect("hit");
        assert!((h.t - 1.0).abs() < 1e-15, "{h:?}");
        // p = 0.5·v0 + 0.25·v1 + 0.25·v2 → (0.5, 0.25).
        assert!(
            (h.u - 0.5).abs() < 1e-15 && (h.v - 0.25).abs() < 1e-15,
            "{h:?}"
        );
        let back = Ray::infinite(Vec3::new(0.75, 0.25, -2.0), Vec3::new(0.0, 0.0, 1.0));
        assert!(intersect_triangle_f64(&tri, &back).is_some(), "two-sided");
    }

    #[test]
    fn shared_diagonal_is_hit_once_or_twice_never_zero() {
        let tris = quad();
        // Points exactly on the shared diagonal x = y.
        for k in 1..64 {
            let s = k as f32 / 64.0;
            let ray = Ray::infinite(Vec3::new(s, s, 1.0), Vec3::new(0.0, 0.0, -1.0));
            let n = tris
                .iter()
                .filter(|t| intersect_triangle_f64(t, &ray).is_some())
                .count();
            assert!(n >= 1, "ray at ({s}, {s}) leaks through the diagonal");
        }
    }

    #[test]
    fn invalid_rays_miss() {
        let tris = quad();
        let bvh = crate::build_triangles(&tris, &crate::BuildConfig::balanced());
        let o = Vec3::new(0.5, 0.25, 1.0);
        let d = Vec3::new(0.0, 0.0, -1.0);
        for ray in [
            Ray::new(Vec3::NAN, d, 0.0, f32::INFINITY),
            Ray::new(o, Vec3::new(f32::INFINITY, 0.0, -1.0), 0.0, f32::INFINITY),
            Ray::new(o, Vec3::ZERO, 0.0, f32::INFINITY),
            Ray::new(o, d, 0.0, f32::NAN),
            Ray::new(o, d, f32::NAN, 2.0),
            Ray::new(o, d, 3.0, 2.0),
        ] {
            assert!(!intersect_ray_f64(&bvh, &tris, &ray).is_hit(), "{ray:?}");
            assert!(!occluded_ray_f64(&bvh, &tris, &ray), "{ray:?}");
        }
    }

    #[test]
    fn bvh_agrees_with_brute_force() {
        // A fan of triangles; rays through a grid, including axis-parallel ones.
        let mut tris = Vec::new();
        for i in 0..50 {
            let x = i as f32 * 0.1;
            tris.push([
                Vec3::new(x, 0.0, x * 0.3),
                Vec3::new(x + 0.1, 0.0, 0.0),
                Vec3::new(x, 1.0, 0.5),
            ]);
        }
        let bvh = crate::build_triangles(&tris, &crate::BuildConfig::balanced());
        let mut rays = Vec::new();
        for i in 0..40 {
            for j in 0..10 {
                let o = Vec3::new(i as f32 * 0.13, j as f32 * 0.1, -3.0);
                rays.push(Ray::infinite(o, Vec3::new(0.0, -0.0, 1.0)));
                rays.push(Ray::infinite(o, Vec3::new(0.05, 0.01, 1.0)));
            }
        }
        let hits = intersect_f64(&bvh, &tris, &rays);
        let any = occluded_f64(&bvh, &tris, &rays);
        let mut n_hit = 0;
        for (i, r) in rays.iter().enumerate() {
            let b = intersect_brute_force_f64(&tris, r);
            assert_eq!(hits[i].is_hit(), b.is_hit(), "ray {i} {r:?}");
            assert_eq!(any[i], b.is_hit(), "ray {i} {r:?}");
            if b.is_hit() {
                n_hit += 1;
                assert_eq!(hits[i].t, b.t, "ray {i} {r:?}");
            }
        }
        assert!(n_hit > 100, "only {n_hit} hits: the test scene is wrong");
    }
}
