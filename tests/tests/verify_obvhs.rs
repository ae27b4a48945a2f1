//! Our CPU reference traversal agrees with obvhs on every shared scene:
//! ≥ 100K rays each (camera + random), 0 mismatches that are not ties at shared edges.

use raypack::bvh::build::BuildConfig;
use raypack::bvh::compare::compare_hits;
use raypack::bvh::traverse::{TraceOptions, intersect};
use raypack::bvh::{Aabb, Ray};
use raypack::{CameraOverrides, PinholeCamera, Prepared};
use raypack_lab::reference::{ObvhsPreset, ObvhsReference};
use raypack_testkit::shared_scene_files;

const RAYS: usize = 100_000;

fn rays_for(p: &Prepared) -> Vec<Ray> {
    let cam = PinholeCamera::for_scene(&p.scene, &CameraOverrides::default());
    let mut rays = cam.rays(224, 224); // 50,176 camera rays
    let (lo, hi) = p.scene.bounds().expect("non-empty scene");
    rays.extend(raypack::rays::random_rays(lo, hi, RAYS - rays.len(), 11));
    rays
}

#[test]
fn cpu_reference_agrees_with_obvhs_on_every_shared_scene() {
    let mut failures = Vec::new();
    for (name, path) in shared_scene_files() {
        let scene =
            raypack::scene::load(&path.to_string_lossy()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let p = Prepared::new(scene, &BuildConfig::balanced());
        let boxes: Vec<Aabb> = p.tris.iter().map(|t| Aabb::from_points(t)).collect();
        p.bvh
            .validate(&boxes)
            .unwrap_or_else(|e| panic!("{name}: invalid BVH: {e}"));
        let rays = rays_for(&p);
        assert!(rays.len() >= RAYS);
        let ours = intersect(&p.bvh, &p.tris, &rays, &TraceOptions::default());
        let theirs = ObvhsReference::build(&p.tris, ObvhsPreset::Fast).intersect(&rays);
        let cmp = compare_hits(&rays, &ours, &theirs, &p.tris);
        println!("{name}: {} tris: {cmp}", p.tris.len());
        assert!(
            cmp.hits_a > 0,
            "{name}: no ray hit anything — the rays are not testing much"
        );
        if cmp.mismatches > 0 {
            failures.push(format!("{name}: {cmp}"));
        }
    }
    assert!(
        failures.is_empty(),
        "mismatches against obvhs:\n{}",
        failures.join("\n")
    );
}
