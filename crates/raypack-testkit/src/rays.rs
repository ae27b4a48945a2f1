//! Ray sets for tests: the peers' pinhole camera and incoherent random rays through a box.

use glam::{DVec3, Vec3};
use raypack_bvh::{Aabb, Ray};

use crate::Rng;

/// The peers' pinhole camera (`shared/peers/scene.py`, `camera_rays`), in f64 then cast.
pub fn camera_rays(b: Aabb, width: usize, height: usize) -> Vec<Ray> {
    let (bmin, bmax) = (b.min.as_dvec3(), b.max.as_dvec3());
    let c = 0.5 * (bmin + bmax);
    let diag = (bmax - bmin).length();
    let o = DVec3::new(0.6, 0.4, 1.0).normalize();
    let eye = c + o * 1.6 * diag;
    let f = (c - eye).normalize();
    let r = f.cross(DVec3::Y).normalize();
    let u = r.cross(f);
    let th = (45.0f64.to_radians() / 2.0).tan();
    let a = width as f64 / height as f64;
    let eye32 = eye.as_vec3();
    let mut rays = Vec::with_capacity(width * height);
    for j in 0..height {
        let sy = (1.0 - 2.0 * (j as f64 + 0.5) / height as f64) * th;
        for i in 0..width {
            let sx = (2.0 * (i as f64 + 0.5) / width as f64 - 1.0) * th * a;
            let d = (f + sx * r + sy * u).normalize();
            rays.push(Ray::new(eye32, d.as_vec3(), 0.0, f32::INFINITY));
        }
    }
    rays
}

/// Incoherent rays: origins uniform in the (slightly grown) bounds, directions uniform.
pub fn random_rays(b: Aabb, n: usize, rng: &mut Rng) -> Vec<Ray> {
    let e = b.extent() * 0.05;
    (0..n)
        .map(|_| {
            let t = Vec3::new(rng.f32(), rng.f32(), rng.f32());
            let o = b.min - e + (b.extent() + 2.0 * e) * t;
            Ray::infinite(o, rng.unit())
        })
        .collect()
}
