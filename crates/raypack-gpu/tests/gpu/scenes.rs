//! The test scenes (a random soup, a closed icosphere, the Stanford bunny) and their rays,
//! built once per test binary.

use std::sync::OnceLock;

use glam::Vec3;
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::{Aabb, Bvh, GpuTriangle, Ray};
use raypack_gpu::CameraParams;
use raypack_testkit::{Rng, bounds, bunny, icosphere, soup};

/// Random rays: origins in the (slightly grown) bounds, random directions; every third ray is
/// a finite segment (tmax = a fraction of the diagonal, so any-hit queries end early), the
/// rest unbounded.
pub fn random_rays(b: &Aabb, n: usize, seed: u64) -> Vec<Ray> {
    let mut r = Rng::new(seed);
    let ext = b.extent();
    let diag = ext.length();
    (0..n)
        .map(|i| {
            let o = b.min - 0.1 * ext + r.vec3(0.0, 1.0) * 1.2 * ext;
            let tmax = if i % 3 == 0 {
                diag * (0.05 + 0.5 * r.f32())
            } else {
                f32::INFINITY
            };
            Ray::new(o, r.unit(), 0.0, tmax)
        })
        .collect()
}

pub struct TestScene {
    pub name: &'static str,
    pub tris: Vec<[Vec3; 3]>,
    pub bvh: Bvh,
    pub gpu_tris: Vec<GpuTriangle>,
    pub rays: Vec<Ray>,
}

pub fn make_scene(name: &'static str, tris: Vec<[Vec3; 3]>) -> TestScene {
    let bvh = build_triangles(&tris, &BuildConfig::default());
    let boxes: Vec<Aabb> = tris.iter().map(|t| Aabb::from_points(t)).collect();
    bvh.validate(&boxes)
        .unwrap_or_else(|e| panic!("{name}: BVH invalid: {e}"));
    let gpu_tris = bvh.gpu_triangles(&tris);
    let b = bounds(&tris);
    let camera = CameraParams::peer(b.min, b.max, 40, 32);
    let mut rays = camera.rays();
    rays.extend(random_rays(&b, 1500, 7));
    TestScene {
        name,
        tris,
        bvh,
        gpu_tris,
        rays,
    }
}

pub fn scenes() -> &'static [TestScene] {
    static S: OnceLock<Vec<TestScene>> = OnceLock::new();
    S.get_or_init(|| {
        vec![
            make_scene("soup", soup(3000, 0.06, &mut Rng::new(1))),
            make_scene("icosphere", icosphere(4)),
            make_scene("bunny", bunny()),
        ]
    })
}

/// Shared vertices and index triples for a triangle list (vertices with equal bits merged).
pub fn indexed(tris: &[[Vec3; 3]]) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let mut map = std::collections::HashMap::new();
    let mut positions = Vec::new();
    let indices = tris
        .iter()
        .map(|t| {
            t.map(|v| {
                *map.entry(v.to_array().map(f32::to_bits))
                    .or_insert_with(|| {
                        positions.push(v.to_array());
                        (positions.len() - 1) as u32
                    })
            })
        })
        .collect();
    (positions, indices)
}
