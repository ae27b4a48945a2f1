//! Two-level test scenes and their ray sets: a generated scene of meshes placed many times
//! under random rotations, non-uniform scales and mirrors, the shared glTF scenes that reuse
//! meshes as `raypack_bvh::tlas` structures, and primary, shadow and diffuse rays from the
//! flattened scene's hits.

use glam::{Mat4, Quat, Vec3};
use raypack_bvh::build::BuildConfig;
use raypack_bvh::tlas::{Blas, Instance, InstancedBvh, Transform3x4};
use raypack_bvh::{Aabb, Hit, Ray, offset_ray_origin};
use raypack_scene::gltf_instances::InstancedScene;

use crate::Rng;

/// A random placement: rotation, a scale of `0.5..2` per axis (one in eight mirrored) and a
/// translation in `[-spread, spread]³`.
pub fn random_transform(rng: &mut Rng, spread: f32) -> Transform3x4 {
    let axis = rng.unit();
    let rot = Quat::from_axis_angle(axis, rng.range(0.0, std::f32::consts::TAU));
    let mut scale = Vec3::new(
        rng.range(0.5, 2.0),
        rng.range(0.5, 2.0),
        rng.range(0.5, 2.0),
    );
    if rng.next_u64().is_multiple_of(8) {
        scale.x = -scale.x;
    }
    let t = rng.vec3(-spread, spread);
    Transform3x4::from_mat4(&Mat4::from_scale_rotation_translation(scale, rot, t))
}

/// `count` instances spread over the meshes in turn, each randomly placed
/// ([`random_transform`]) in a cube sized for them to overlap a little.
pub fn scattered(meshes: Vec<Blas>, count: usize, seed: u64) -> InstancedBvh {
    let mut rng = Rng::new(seed);
    let size = meshes
        .iter()
        .map(|m| m.bvh.bounds().extent().max_element())
        .fold(0.0, f32::max);
    let spread = size * (count as f32).cbrt() * 0.8;
    let n = meshes.len() as u32;
    let instances = (0..count)
        .map(|i| Instance {
            transform: random_transform(&mut rng, spread),
            mesh: i as u32 % n,
        })
        .collect();
    InstancedBvh::new(meshes, instances, &BuildConfig::default()).expect("valid instances")
}

/// [`scattered`] placements of the bunny and a subdivided icosphere, in turn: the GPU tests'
/// generated two-level scene.
pub fn bunnies_and_spheres(count: usize, seed: u64) -> InstancedBvh {
    let cfg = BuildConfig::default();
    let meshes = vec![
        Blas::new(crate::bunny(), &cfg),
        Blas::new(crate::icosphere(2), &cfg),
    ];
    scattered(meshes, count, seed)
}

/// The two-level structure of a loaded glTF scene (its meshes built with `config`).
pub fn from_scene(s: &InstancedScene, config: &BuildConfig) -> InstancedBvh {
    raypack::instances::two_level(s, config).expect("valid instances")
}

/// Shadow rays towards a point light above the scene and diffuse rays (uniform over the
/// hemisphere of the geometric normal) from every hit of `primary` (`hits`, prims indexing
/// the world-space `tris`), origins offset off the surface.
pub fn secondary_rays(
    tris: &[[Vec3; 3]],
    primary: &[Ray],
    hits: &[Hit],
    bounds: Aabb,
    seed: u64,
) -> (Vec<Ray>, Vec<Ray>) {
    let mut rng = Rng::new(seed);
    let light = bounds.center() + Vec3::Y * bounds.extent().max_element();
    let (mut shadow, mut diffuse) = (Vec::new(), Vec::new());
    for (r, h) in primary.iter().zip(hits).filter(|(_, h)| h.is_hit()) {
        let [a, b, c] = tris[h.prim as usize];
        let mut n = (b - a).cross(c - a).normalize_or_zero();
        if n.dot(r.d()) > 0.0 {
            n = -n;
        }
        let p = offset_ray_origin(r.at(h.t), n);
        shadow.push(Ray::new(p, light - p, 0.0, 1.0));
        let mut d = rng.unit();
        if d.dot(n) < 0.0 {
            d = -d;
        }
        diffuse.push(Ray::infinite(p, d));
    }
    (shadow, diffuse)
}

/// A shared glTF scene (`rel` under the shared scenes) as instances, and its triangles as
/// the static loader flattens them; panics when either load fails or their counts differ.
pub fn shared_instanced(rel: &str) -> (InstancedScene, Vec<[Vec3; 3]>) {
    let path = crate::shared_scene(rel);
    let inst = raypack_scene::gltf_instances::load_instanced(&path).expect("loads as instances");
    let flat = raypack_scene::gltf_load::load(&path).expect("loads flat");
    assert_eq!(inst.placed_triangles(), flat.triangle_count(), "{rel}");
    (inst, flat.triangles())
}
