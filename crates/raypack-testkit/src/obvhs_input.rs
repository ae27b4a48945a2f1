//! Our data as obvhs's types, for its reference trees and traversal.

use glam::{Vec3, Vec3A};
use raypack_bvh::Ray;

/// The triangles as obvhs's type.
pub fn obvhs_triangles(tris: &[[Vec3; 3]]) -> Vec<obvhs::triangle::Triangle> {
    tris.iter()
        .map(|t| obvhs::triangle::Triangle {
            v0: t[0].into(),
            v1: t[1].into(),
            v2: t[2].into(),
        })
        .collect()
}

/// The ray as obvhs's type (same origin, direction and interval).
pub fn obvhs_ray(r: &Ray) -> obvhs::ray::Ray {
    obvhs::ray::Ray::new(
        Vec3A::from_array(r.origin),
        Vec3A::from_array(r.dir),
        r.tmin,
        r.tmax,
    )
}
