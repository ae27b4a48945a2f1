//! Secondary rays: shadow rays leaving a surface with or without an origin offset, and the
//! self-hits they make.

use raypack_bvh::{Hit, Ray};

use super::{Case, Expect, center_at};
use crate::Rng;

/// How a secondary ray's origin leaves the surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Offset {
    /// The hit point itself, `tmin = 0`.
    None,
    /// The hit point plus `1e-4 · n` (a scene-scale epsilon), `tmin = 0`.
    Epsilon,
    /// [`raypack_bvh::offset_ray_origin`] (Wächter & Binder 2019), `tmin = 0`.
    WaechterBinder,
}

/// Shadow rays from the hit points of `primary` on a convex mesh (a sphere): origin at the
/// barycentric hit point (f32, as a renderer computes it) moved off the surface by `offset`
/// along the geometric normal facing the primary ray, direction a random unit vector at least
/// 0.1 above the tangent plane (a convex surface cannot occlude it). Returns the rays and the
/// primitive each leaves from.
pub fn shadow_rays(
    case: &Case,
    primary: &[Hit],
    offset: Offset,
    seed: u64,
) -> (Vec<Ray>, Vec<u32>) {
    let mut rng = Rng::new(seed);
    let mut rays = Vec::new();
    let mut from = Vec::new();
    for (h, r) in primary.iter().zip(&case.rays) {
        if !h.is_hit() {
            continue;
        }
        let t = case.tris[h.prim as usize];
        let p = t[0] * (1.0 - h.u - h.v) + t[1] * h.u + t[2] * h.v;
        let mut n = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
        if n.dot(r.d()) > 0.0 {
            n = -n;
        }
        let d = loop {
            let d = rng.unit();
            if d.dot(n) > 0.1 {
                break d;
            }
        };
        let o = match offset {
            Offset::None => p,
            Offset::Epsilon => p + n * 1e-4,
            Offset::WaechterBinder => raypack_bvh::offset_ray_origin(p, n),
        };
        rays.push(Ray::infinite(o, d));
        from.push(h.prim);
    }
    (rays, from)
}

/// Rays aimed from outside into a sphere of radius 1 centred 1e5 radii from the origin
/// (`raypack_scene::generate::sphere(subdiv)`; f32 spacing there: 2⁻⁷ ≈ 0.008 radii): the
/// primary rays of the self-intersection checks. Every ray aims inside the sphere.
pub fn self_intersection_case(subdiv: u32, n_rays: usize) -> Case {
    let c = center_at(1.0, 1e5);
    let s = raypack_scene::generate::sphere(subdiv, 1.0, c);
    let mut rng = Rng::new(0x5E1F);
    let rays: Vec<Ray> = (0..n_rays)
        .map(|_| {
            let from = c + rng.unit() * 3.0;
            let to = c + rng.unit() * 0.7;
            Ray::infinite(from, to - from)
        })
        .collect();
    Case::new(
        "sphere r 1 at 1e5".into(),
        s.triangles(),
        rays,
        Expect::Reference,
    )
}

/// The shadow rays (of [`shadow_rays`], which left primitive `from[i]`) whose hit is on the
/// primitive they leave: self-hits.
pub fn self_hits(hits: &[Hit], from: &[u32]) -> Vec<usize> {
    (0..hits.len())
        .filter(|&i| hits[i].is_hit() && hits[i].prim == from[i])
        .collect()
}
