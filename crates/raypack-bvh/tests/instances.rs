//! Two-level scenes against their flattened twins on the CPU: the same instance and primitive
//! for every primary, shadow and diffuse ray (except at edges), `t` within 1e-5, in the
//! standard and robust precisions; any-hit against closest-hit; moving instances through a
//! refit and a rebuild of the top level only; the shared glTF scenes that reuse meshes.

use glam::{Mat4, Vec3};
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::tlas::{Blas, InstancedBvh, Transform3x4, compare_flattened};
use raypack_bvh::traverse::{self, TraceOptions, intersect_instances, occluded_instances};
use raypack_bvh::{Aabb, Ray};
use raypack_testkit::instances::{from_scene, scattered, secondary_rays, shared_instanced};
use raypack_testkit::{Rng, camera_rays, icosphere};

/// Checks `scene` against its flattening for primary, shadow and diffuse rays; `flat_of`
/// maps a two-level hit to the flattened triangle, `flat` are the flattened triangles.
fn check_equal(
    what: &str,
    scene: &InstancedBvh,
    flat: &[[Vec3; 3]],
    flat_of: &dyn Fn(u32, u32) -> u32,
    size: usize,
) {
    let bvh = build_triangles(flat, &BuildConfig::default());
    let b = bvh.bounds();
    for opts in [TraceOptions::standard(), TraceOptions::robust()] {
        let primary = camera_rays(b, size, size);
        let hits = traverse::intersect(&bvh, flat, &primary, &opts);
        let (shadow, diffuse) = secondary_rays(flat, &primary, &hits, b, 7);
        for (kind, rays) in [
            ("primary", &primary),
            ("shadow", &shadow),
            ("diffuse", &diffuse),
        ] {
            let f = traverse::intersect(&bvh, flat, rays, &opts);
            let i = intersect_instances(scene, rays, &opts);
            let cmp = compare_flattened(rays, &i, &f, flat, flat_of);
            println!("{what} {kind} {opts:?}: {cmp}");
            assert!(cmp.is_equal(), "{what} {kind} {opts:?}: {cmp}");
            assert!(cmp.hits > 0 || kind != "primary", "{what}: nothing hit");
            // Any-hit finds a hit exactly where closest-hit does.
            let occ = occluded_instances(scene, rays, &opts);
            let bad: Vec<usize> = (0..rays.len())
                .filter(|&k| occ[k] != i[k].is_hit())
                .collect();
            assert!(
                bad.is_empty(),
                "{what} {kind}: any-hit differs on rays {bad:?}"
            );
        }
    }
}

fn flat_of_instances(first: Vec<u32>) -> impl Fn(u32, u32) -> u32 {
    move |inst, prim| first[inst as usize] + prim
}

#[test]
fn generated_instances_equal_their_flattening() {
    let cfg = BuildConfig::default();
    let bunny = raypack_testkit::bunny();
    let meshes = vec![Blas::new(bunny, &cfg), Blas::new(icosphere(3), &cfg)];
    let scene = scattered(meshes, 20, 11);
    assert_eq!(scene.instances().len(), 20);
    let (flat, first) = scene.flatten();
    assert_eq!(flat.len(), scene.placed_triangles());
    check_equal("generated", &scene, &flat, &flat_of_instances(first), 96);
}

#[test]
fn moving_instances_update_only_the_top_level() {
    let cfg = BuildConfig::default();
    let meshes = vec![Blas::new(icosphere(2), &cfg), Blas::new(icosphere(1), &cfg)];
    let mut scene = scattered(meshes, 60, 3);
    let meshes_before = scene.meshes.clone();
    let mut rng = Rng::new(5);
    let moved: Vec<Transform3x4> = scene
        .instances()
        .iter()
        .map(|i| {
            let m = i.transform.to_mat4();
            let step = Mat4::from_translation(rng.vec3(-0.5, 0.5))
                * Mat4::from_rotation_y(rng.range(-0.3, 0.3));
            Transform3x4::from_mat4(&(step * m))
        })
        .collect();
    scene.set_transforms(&moved).expect("same count");
    scene.refit();
    let (flat, first) = scene.flatten();
    check_equal(
        "refitted",
        &scene,
        &flat,
        &flat_of_instances(first.clone()),
        48,
    );
    // The refitted top level bounds every moved instance.
    for (k, n) in scene
        .top
        .nodes
        .iter()
        .enumerate()
        .filter(|(_, n)| n.is_leaf())
    {
        let inst = scene.top.prim_indices[n.left_or_first as usize] as usize;
        let b = scene.instance_boxes()[inst];
        assert!(
            n.aabb().union(b) == n.aabb(),
            "leaf {k} does not bound instance {inst}"
        );
    }
    scene.rebuild();
    check_equal("rebuilt", &scene, &flat, &flat_of_instances(first), 48);
    assert!(
        scene.meshes == meshes_before,
        "moving instances changed a mesh"
    );
    assert!(scene.top.nodes.len() < 2 * scene.instances().len());
    assert!(scene.set_transforms(&moved[1..]).is_err());
}

#[test]
fn transforms_invert_and_bound_their_boxes() {
    let mut rng = Rng::new(2);
    for _ in 0..200 {
        let t = raypack_testkit::instances::random_transform(&mut rng, 100.0);
        let inv = t.inverse().expect("invertible");
        let p = rng.vec3(-10.0, 10.0);
        let back = inv.transform_point(t.transform_point(p));
        assert!((back - p).abs().max_element() < 1e-3, "{p} -> {back}");
        let b = Aabb::new(Vec3::splat(-1.0), Vec3::new(2.0, 0.5, 3.0));
        let tb = t.transform_box(&b);
        for k in 0..8 {
            let c = Vec3::new(
                if k & 1 == 0 { b.min.x } else { b.max.x },
                if k & 2 == 0 { b.min.y } else { b.max.y },
                if k & 4 == 0 { b.min.z } else { b.max.z },
            );
            let q = t.transform_point(c);
            assert!(
                q.cmpge(tb.min).all() && q.cmple(tb.max).all(),
                "{q} outside {tb:?}"
            );
        }
    }
    let singular = Transform3x4::from_mat4(&Mat4::from_scale(Vec3::new(1.0, 0.0, 1.0)));
    assert!(singular.inverse().is_none());
    let cfg = BuildConfig::default();
    let bad = raypack_bvh::tlas::Instance {
        transform: singular,
        mesh: 0,
    };
    assert!(InstancedBvh::new(vec![Blas::new(icosphere(0), &cfg)], vec![bad], &cfg).is_err());
    let none = raypack_bvh::tlas::Instance {
        transform: Transform3x4::IDENTITY,
        mesh: 1,
    };
    assert!(InstancedBvh::new(vec![Blas::new(icosphere(0), &cfg)], vec![none], &cfg).is_err());
}

#[test]
fn two_cylinder_engine_equals_its_flattening() {
    let (s, flat) = shared_instanced("2cylinder_engine/2CylinderEngine.glb");
    assert!(s.reuses_meshes());
    assert!(s.unique_triangles() < s.placed_triangles());
    println!(
        "2CylinderEngine: {} meshes, {} instances, {} of {} triangles stored",
        s.meshes.len(),
        s.instances.len(),
        s.unique_triangles(),
        s.placed_triangles()
    );
    let scene = from_scene(&s, &BuildConfig::default());
    let flat_of = |i: u32, p: u32| s.flat_prim(i as usize, p);
    check_equal("2CylinderEngine", &scene, &flat, &flat_of, 96);
}

#[test]
fn milk_truck_wheels_are_one_mesh_placed_twice() {
    let (s, flat) = shared_instanced("cesium_milk_truck/CesiumMilkTruck.gltf");
    let placed = s.instances.iter().filter(|i| i.node.is_some()).count();
    assert_eq!(placed, 2, "{:?}", s.instances);
    let scene = from_scene(&s, &BuildConfig::default());
    let flat_of = |i: u32, p: u32| s.flat_prim(i as usize, p);
    check_equal("CesiumMilkTruck", &scene, &flat, &flat_of, 64);
}

#[test]
fn a_ray_missing_every_instance_misses() {
    let cfg = BuildConfig::default();
    let scene = scattered(vec![Blas::new(icosphere(1), &cfg)], 8, 1);
    let far = Ray::infinite(Vec3::splat(1e6), Vec3::X);
    let h = intersect_instances(&scene, &[far], &TraceOptions::default());
    assert!(!h[0].is_hit() && h[0].instance == u32::MAX);
}
