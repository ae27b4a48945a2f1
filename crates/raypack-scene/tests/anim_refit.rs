//! Refit over real animations: a tree built over frame 0 of each shared animated scene, refitted
//! at the first, a middle and the last frame, passes `validate()` (every node box holds its
//! children and its triangles, every triangle referenced once) and holds every posed triangle;
//! the automatic policy keeps its bound.

use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::refit::{BvhUpdater, UpdatePolicy, triangle_boxes};
use raypack_bvh::{Aabb, Bvh};
use raypack_scene::AnimatedScene;
use raypack_testkit::shared_scenes_dir;

fn build(tris: &[[glam::Vec3; 3]]) -> Bvh {
    build_triangles(tris, &BuildConfig::balanced())
}

const SCENES: &[&str] = &[
    "cesium_man/CesiumMan.gltf",
    "brain_stem/BrainStem.gltf",
    "fox/Fox.glb",
    "cesium_milk_truck/CesiumMilkTruck.gltf",
    "animated_morph_sphere/AnimatedMorphSphere.gltf",
];

#[test]
fn refit_holds_every_animated_triangle() {
    let dir = shared_scenes_dir();
    for file in SCENES {
        let s = AnimatedScene::load(dir.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        for (a, _, d) in s.animations() {
            let mut sc = s.scene();
            s.pose_at(a, 0.0, &mut sc);
            let mut bvh = build(&sc.triangles());
            for t in [0.0, 0.5 * d, d] {
                s.pose_at(a, t, &mut sc);
                let tris = sc.triangles();
                bvh.refit(&tris);
                bvh.validate(&triangle_boxes(&tris))
                    .unwrap_or_else(|e| panic!("{file} animation {a} t={t}: {e}"));
                let root = bvh.bounds();
                for (i, tri) in tris.iter().enumerate() {
                    assert!(
                        root.contains(&Aabb::from_points(tri)),
                        "{file} animation {a} t={t}: triangle {i} outside the root box"
                    );
                }
            }
        }
    }
}

#[test]
fn auto_policy_on_brain_stem() {
    let s =
        AnimatedScene::load(shared_scenes_dir().join("brain_stem/BrainStem.gltf")).expect("loads");
    let d = s.duration(0);
    let mut sc = s.scene();
    s.pose_at(0, 0.0, &mut sc);
    let threshold = 0.1;
    let mut up = BvhUpdater::new(UpdatePolicy::Auto { threshold }, &sc.triangles(), build);
    for f in 1..=6 {
        s.pose_at(0, d * f as f32 / 6.0, &mut sc);
        let tris = sc.triangles();
        up.update(&tris, build);
        let st = up.stats();
        assert!(
            st.cost <= (1.0 + threshold) * st.rebuild_cost * 1.0001,
            "frame {f}: {st:?}"
        );
        up.bvh()
            .validate(&triangle_boxes(&tris))
            .unwrap_or_else(|e| panic!("frame {f}: {e}"));
    }
    assert_eq!(up.stats().refits, 6, "auto refits every frame first");
}
