//! Every scene in `shared/scenes` loads with the triangle count and rest-pose bounding box that
//! `shared/scenes/SOURCES.md` states, and with the attributes the file has.

use glam::Vec3;
use raypack_scene::{Scene, load};
use raypack_testkit::shared_scenes_dir;

struct Expected {
    file: &'static str,
    tris: usize,
    min: [f32; 3],
    max: [f32; 3],
    normals: bool,
    uvs: bool,
    materials: bool,
}

/// SOURCES.md's table (bbox rounded to 4 decimals there, so compared to 6e-5 of the diagonal
/// plus the 1e-3 relative tolerance).
const EXPECTED: &[Expected] = &[
    Expected {
        file: "stanford_bunny/stanford-bunny.obj",
        tris: 69_451,
        min: [-0.0947, 0.0330, -0.0619],
        max: [0.0610, 0.1873, 0.0588],
        normals: false,
        uvs: false,
        materials: false,
    },
    Expected {
        file: "spot/spot_triangulated.obj",
        tris: 5_856,
        min: [-0.4716, -0.7368, -0.6689],
        max: [0.4716, 0.9536, 1.0490],
        normals: false,
        uvs: true,
        materials: false,
    },
    Expected {
        file: "cesium_man/CesiumMan.gltf",
        tris: 4_672,
        min: [-0.1310, 0.0000, -0.5691],
        max: [0.1810, 1.5065, 0.5691],
        normals: true,
        uvs: true,
        materials: true,
    },
    Expected {
        file: "rigged_figure/RiggedFigure.gltf",
        tris: 256,
        min: [-0.5895, 0.0000, -0.1309],
        max: [0.5895, 1.4499, 0.1950],
        normals: true,
        uvs: false,
        materials: true,
    },
    Expected {
        file: "rigged_simple/RiggedSimple.gltf",
        tris: 188,
        min: [-1.0, -4.5751, -1.0],
        max: [1.0, 4.5751, 1.0],
        normals: true,
        uvs: false,
        materials: true,
    },
    Expected {
        file: "brain_stem/BrainStem.gltf",
        tris: 61_666,
        min: [-1.2521, -0.0005, -0.3414],
        max: [1.1625, 1.8344, 0.2557],
        normals: true,
        uvs: false,
        materials: true,
    },
    Expected {
        file: "animated_morph_cube/AnimatedMorphCube.gltf",
        tris: 12,
        min: [-1.0, -1.0, -1.0],
        max: [1.0, 1.0, 1.0],
        normals: true,
        uvs: false,
        materials: true,
    },
    Expected {
        file: "animated_morph_sphere/AnimatedMorphSphere.gltf",
        tris: 960,
        min: [-1.0, -1.0, -1.0],
        max: [1.0, 1.0, 1.0],
        normals: true,
        uvs: false,
        materials: true,
    },
    Expected {
        file: "cesium_milk_truck/CesiumMilkTruck.gltf",
        tris: 3_624,
        min: [-2.4309, 0.0015, -1.3960],
        max: [2.4380, 2.5844, 1.3960],
        normals: true,
        uvs: true,
        materials: true,
    },
    Expected {
        file: "fox/Fox.glb",
        tris: 576,
        min: [-12.59, -0.12, -88.10],
        max: [12.59, 78.91, 66.62],
        normals: false,
        uvs: true,
        materials: true,
    },
    Expected {
        file: "flight_helmet/FlightHelmet.gltf",
        tris: 94_722,
        min: [-0.2036, 0.0000, -0.1715],
        max: [0.1629, 0.7160, 0.2000],
        normals: true,
        uvs: true,
        materials: true,
    },
    Expected {
        file: "2cylinder_engine/2CylinderEngine.glb",
        tris: 121_496,
        min: [-371.69, -180.97, -140.0],
        max: [371.69, 92.04, 128.0],
        normals: true,
        uvs: false,
        materials: true,
    },
];

fn describe(s: &Scene) -> String {
    format!(
        "{}: tris {} verts {} bounds {:?} normals {} uvs {} materials {} cameras {} lights {}",
        s.name,
        s.triangle_count(),
        s.positions.len(),
        s.bounds(),
        s.normals.is_some(),
        s.uvs.is_some(),
        s.materials.len(),
        s.cameras.len(),
        s.lights.len()
    )
}

#[test]
fn every_shared_scene_matches_sources_md() {
    let dir = shared_scenes_dir();
    let mut failures = Vec::new();
    for e in EXPECTED {
        let path = dir.join(e.file);
        let scene = match load(&path.to_string_lossy()) {
            Ok(s) => s,
            Err(err) => {
                failures.push(format!("{}: failed to load: {err}", e.file));
                continue;
            }
        };
        println!("{}", describe(&scene));
        let (lo, hi) = scene.bounds().expect("a loaded scene has triangles");
        let (min, max) = (Vec3::from_array(e.min), Vec3::from_array(e.max));
        // SOURCES.md prints 4 decimals (2 for the fox): allow that rounding plus 1e-3 relative.
        let diag = (max - min).length();
        let rounding = if e.file.starts_with("fox") {
            0.005
        } else {
            0.00005
        };
        let tol = 1e-3 * diag + rounding;
        let bbox_ok =
            (lo - min).abs().max_element() <= tol && (hi - max).abs().max_element() <= tol;
        if scene.triangle_count() != e.tris {
            failures.push(format!(
                "{}: {} triangles, SOURCES.md says {}",
                e.file,
                scene.triangle_count(),
                e.tris
            ));
        }
        if !bbox_ok {
            failures.push(format!(
                "{}: bbox {lo} → {hi}, SOURCES.md says {min} → {max} (tol {tol})",
                e.file
            ));
        }
        if scene.normals.is_some() != e.normals || scene.uvs.is_some() != e.uvs {
            failures.push(format!(
                "{}: normals {} uvs {}, expected normals {} uvs {}",
                e.file,
                scene.normals.is_some(),
                scene.uvs.is_some(),
                e.normals,
                e.uvs
            ));
        }
        if scene.material_ids.is_some() != e.materials
            || (e.materials && scene.materials.is_empty())
        {
            failures.push(format!("{}: materials {:?}", e.file, scene.materials.len()));
        }
    }
    assert!(
        failures.is_empty(),
        "{} mismatches:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
