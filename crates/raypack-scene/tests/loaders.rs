//! What the loaders read from small files written here: OBJ materials, attributes and
//! merging; glTF hierarchy, instancing, topology conversion, normals, cameras, lights and
//! materials; raw dumps.

mod common;

use glam::{Mat3, Vec2, Vec3};
use raypack_scene::{LightKind, SceneError, load};
use serde_json::json;

use common::{QUAD, QUAD_INDICES, TempDir, mesh_gltf, spec, write_gltf};

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).abs().max_element() < 1e-5
}

// --- OBJ -------------------------------------------------------------------------------------

const MTL: &str = "newmtl red\nKd 0.8 0.1 0.1\n\nnewmtl lamp\nKd 1 1 1\nKe 5 4 3\n";

#[test]
fn obj_materials_objects_and_quads() {
    let dir = TempDir::new("obj-mtl");
    dir.write("box.mtl", MTL);
    let p = dir.write(
        "box.obj",
        "mtllib box.mtl\n\
         v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\n\
         o zero\nf 2 3 5\n\
         o first\nusemtl red\nf 1 2 3 4\n\
         o second\nusemtl lamp\nf 1 2 5\n",
    );
    let s = load(&spec(&p)).expect("loads");
    assert_eq!(s.triangle_count(), 4, "quad fan-triangulated + 2 triangles");
    assert_eq!(s.name, "box");
    assert_eq!(s.source, vec![p.clone()]);
    let ids = s.material_ids.as_ref().expect("materials present");
    let names: Vec<&str> = ids
        .iter()
        .map(|&i| s.materials[i as usize].name.as_str())
        .collect();
    // Faces before any usemtl get the default material; usemtl carries across `o`.
    assert_eq!(names, ["default", "red", "red", "lamp"]);
    let red = &s.materials[ids[1] as usize];
    assert!(close(red.base_color, Vec3::new(0.8, 0.1, 0.1)) && red.emission == Vec3::ZERO);
    let lamp = &s.materials[ids[3] as usize];
    assert!(close(lamp.emission, Vec3::new(5.0, 4.0, 3.0)));
    assert!(s.normals.is_none() && s.uvs.is_none());
    // Fan triangulation of the quad: (1,2,3), (1,3,4).
    let [a, b, c] = s.triangle(2);
    assert_eq!(
        [a, b, c],
        [
            Vec3::ZERO,
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0)
        ]
    );
}

#[test]
fn obj_missing_mtl_is_a_warning() {
    let dir = TempDir::new("obj-nomtl");
    let p = dir.write(
        "t.obj",
        "mtllib gone.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl red\nf 1 2 3\n",
    );
    let s = load(&spec(&p)).expect("a missing .mtl is not an error");
    assert_eq!(s.triangle_count(), 1);
    assert!(s.material_ids.is_none() && s.materials.is_empty());
}

#[test]
fn obj_normals_and_uvs_per_vertex() {
    let dir = TempDir::new("obj-attrs");
    let p = dir.write(
        "a.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvt 0.5 0.5\nvn 0 0 1\nvn 0 0 -1\n\
         f 1/1/1 2/2/1 3/3/1\nf 1/4/2 3/3/2 2/2/2\n",
    );
    let s = load(&spec(&p)).expect("loads");
    let (n, uv) = (
        s.normals.as_ref().expect("normals"),
        s.uvs.as_ref().expect("uvs"),
    );
    // single_index: a vertex per distinct (v, vt, vn), attributes aligned with positions.
    assert_eq!(s.positions.len(), 6);
    for t in 0..2 {
        let expect_n = if t == 0 { Vec3::Z } else { Vec3::NEG_Z };
        for &i in &s.indices[t] {
            assert_eq!(n[i as usize], expect_n);
        }
    }
    assert_eq!(uv[s.indices[1][0] as usize], Vec2::new(0.5, 0.5));
}

#[test]
fn obj_normals_in_only_some_meshes_are_filled() {
    let dir = TempDir::new("obj-partial");
    let p = dir.write(
        "p.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 2\nvn 1 0 0\n\
         o with\nf 1//1 2//1 3//1\n\
         o without\nf 1 2 4\n",
    );
    let s = load(&spec(&p)).expect("loads");
    let n = s.normals.as_ref().expect("kept: one mesh has normals");
    assert_eq!(n.len(), s.positions.len());
    // The second mesh (y = 0 plane, wound 1→2→4) gets its face normal, −Y.
    for &i in &s.indices[1] {
        assert!(close(n[i as usize], Vec3::NEG_Y), "{}", n[i as usize]);
    }
    for &i in &s.indices[0] {
        assert_eq!(n[i as usize], Vec3::X);
    }
}

#[test]
fn obj_extension_is_case_insensitive() {
    let dir = TempDir::new("obj-case");
    let p = dir.write("UP.OBJ", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    assert_eq!(load(&spec(&p)).expect("loads").triangle_count(), 1);
}

// --- glTF ------------------------------------------------------------------------------------

/// One quad mesh placed by three nodes: a parent translated and rotated 90° about Y with a
/// child scaled (2, 1, 1), and a third node mirrored (scale −1 in x). Plus a camera and lights.
#[test]
fn gltf_hierarchy_instancing_cameras_lights() {
    let dir = TempDir::new("gltf-nodes");
    let normals: Vec<u8> = [[0.0f32, 0.0, 1.0]; 4]
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let (mut doc, mut bin) = mesh_gltf(&QUAD, Some(&QUAD_INDICES), 4, "n.bin");
    let n_off = bin.len();
    bin.extend(&normals);
    doc["bufferViews"]
        .as_array_mut()
        .expect("views")
        .push(json!({"buffer": 0, "byteOffset": n_off, "byteLength": 48}));
    doc["accessors"]
        .as_array_mut()
        .expect("accessors")
        .push(json!({"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC3"}));
    doc["buffers"][0]["byteLength"] = json!(bin.len());
    doc["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = json!(2);
    doc["meshes"][0]["primitives"][0]["material"] = json!(0);
    doc["materials"] = json!([{"name": "glow", "pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.4, 0.6, 1.0]}, "emissiveFactor": [1.0, 0.5, 0.0]}]);
    let s = std::f32::consts::FRAC_1_SQRT_2;
    doc["nodes"] = json!([
        {"translation": [10.0, 0.0, 0.0], "rotation": [0.0, s, 0.0, s], "children": [1, 3]},
        {"mesh": 0, "scale": [2.0, 1.0, 1.0]},
        {"mesh": 0, "scale": [-1.0, 1.0, 1.0]},
        {"camera": 0, "translation": [0.0, 0.0, 5.0]},
        {"translation": [0.0, 3.0, 0.0], "extensions": {"KHR_lights_punctual": {"light": 0}}},
        {"rotation": [-s, 0.0, 0.0, s], "extensions": {"KHR_lights_punctual": {"light": 1}}}
    ]);
    doc["scenes"] = json!([{"nodes": [0, 2, 4, 5]}]);
    doc["cameras"] = json!([{"type": "perspective", "perspective": {"yfov": 0.7, "aspectRatio": 1.5, "znear": 0.1}}]);
    doc["extensionsUsed"] = json!(["KHR_lights_punctual"]);
    doc["extensions"] = json!({"KHR_lights_punctual": {"lights": [
        {"type": "point", "color": [1.0, 0.5, 0.25], "intensity": 4.0},
        {"type": "directional", "intensity": 2.0}
    ]}});
    let p = write_gltf(&dir, "nodes", &doc, &bin);
    let scene = load(&spec(&p)).expect("loads");

    assert_eq!(scene.triangle_count(), 4, "the mesh placed twice");
    assert_eq!(scene.positions.len(), 8);
    // Node 1: x scaled by 2, then rotated +90° about Y (x → −z), then moved +10 in x.
    let first = &scene.positions[..4];
    assert!(close(first[1], Vec3::new(10.0, 0.0, -2.0)), "{}", first[1]);
    assert!(close(first[2], Vec3::new(10.0, 1.0, -2.0)), "{}", first[2]);
    // Normals: +Z rotated about Y is +X (the non-uniform scale does not tilt it).
    let n = scene.normals.as_ref().expect("normals");
    assert!(n[..4].iter().all(|v| close(*v, Vec3::X)), "{:?}", &n[..4]);
    // Node 2: mirrored in x; winding flipped so the geometric normal matches the shading one.
    let mirrored = &scene.positions[4..];
    assert!(close(mirrored[1], Vec3::new(-1.0, 0.0, 0.0)));
    assert!(n[4..].iter().all(|v| close(*v, Vec3::Z)));
    for t in 2..4 {
        let [a, b, c] = scene.triangle(t);
        assert!(
            (b - a).cross(c - a).z > 0.0,
            "mirrored triangle {t} keeps facing +Z"
        );
    }
    // Materials.
    let ids = scene.material_ids.as_ref().expect("materials");
    let m = &scene.materials[ids[0] as usize];
    assert!(
        close(m.base_color, Vec3::new(0.2, 0.4, 0.6))
            && close(m.emission, Vec3::new(1.0, 0.5, 0.0))
    );
    assert_eq!(m.name, "glow");
    // Camera under the rotated parent: at (10,0,0) + R·(0,0,5) = (15, 0, 0), looking down
    // R·(−Z) = −X, up +Y.
    assert_eq!(scene.cameras.len(), 1);
    let cam = scene.cameras[0];
    assert!(close(cam.eye, Vec3::new(15.0, 0.0, 0.0)), "{}", cam.eye);
    assert!(close((cam.target - cam.eye).normalize(), Vec3::NEG_X));
    assert!(close(cam.up, Vec3::Y));
    assert_eq!((cam.yfov, cam.aspect), (0.7, Some(1.5)));
    // Lights: point at (0,3,0), colour × intensity; directional rotated −90° about X: −Z → −Y.
    assert_eq!(scene.lights.len(), 2);
    let point = scene
        .lights
        .iter()
        .find(|l| l.kind == LightKind::Point)
        .expect("point light");
    assert!(
        close(point.position, Vec3::new(0.0, 3.0, 0.0))
            && close(point.color, Vec3::new(4.0, 2.0, 1.0))
    );
    let sun = scene
        .lights
        .iter()
        .find(|l| l.kind == LightKind::Directional)
        .expect("directional");
    assert!(close(sun.direction, Vec3::NEG_Y), "{}", sun.direction);
    assert!(close(sun.color, Vec3::splat(2.0)));
}

#[test]
fn gltf_inverse_transpose_normals() {
    let dir = TempDir::new("gltf-it");
    // A 45° slope's normal under a non-uniform scale (1, 2, 1).
    let slope = [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let (mut doc, mut bin) = mesh_gltf(&slope, None, 4, "it.bin");
    let nrm = Vec3::new(1.0, -1.0, 0.0).normalize();
    let off = bin.len();
    bin.extend(
        [nrm; 3]
            .iter()
            .flat_map(|v| v.to_array())
            .flat_map(f32::to_le_bytes),
    );
    doc["bufferViews"]
        .as_array_mut()
        .expect("views")
        .push(json!({"buffer": 0, "byteOffset": off, "byteLength": 36}));
    doc["accessors"]
        .as_array_mut()
        .expect("accessors")
        .push(json!({"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"}));
    doc["buffers"][0]["byteLength"] = json!(bin.len());
    doc["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = json!(1);
    doc["nodes"][0]["scale"] = json!([1.0, 2.0, 1.0]);
    let p = write_gltf(&dir, "it", &doc, &bin);
    let s = load(&spec(&p)).expect("loads");
    let n = s.normals.as_ref().expect("normals")[0];
    let expect = (Mat3::from_diagonal(Vec3::new(1.0, 2.0, 1.0))
        .inverse()
        .transpose()
        * nrm)
        .normalize();
    assert!(close(n, expect), "{n} vs {expect}");
    // And it is perpendicular to the transformed surface.
    let [a, b, _] = s.triangle(0);
    assert!(n.dot(b - a).abs() < 1e-5);
    assert!(s.material_ids.is_none(), "no materials in the file");
}

#[test]
fn gltf_strips_fans_and_non_indexed() {
    let dir = TempDir::new("gltf-topo");
    let strip_pts = [
        [0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [2.0, 0.0, 0.0],
    ];
    // Mode 5 = TRIANGLE_STRIP, non-indexed: 3 triangles, all facing the same way.
    let (doc, bin) = mesh_gltf(&strip_pts, None, 5, "s.bin");
    let p = write_gltf(&dir, "strip", &doc, &bin);
    let s = load(&spec(&p)).expect("strip");
    // glTF 2.0 §3.7.2.1: triangle i is {v_i, v_(i+1+i%2), v_(i+2−i%2)}.
    assert_eq!(s.indices, vec![[0, 1, 2], [1, 3, 2], [2, 3, 4]]);
    let facing: Vec<f32> = (0..3)
        .map(|t| {
            let [a, b, c] = s.triangle(t);
            (b - a).cross(c - a).z
        })
        .collect();
    assert!(
        facing.iter().all(|z| z.signum() == facing[0].signum()),
        "{facing:?}"
    );
    // Mode 6 = TRIANGLE_FAN, indexed.
    let (doc, bin) = mesh_gltf(&QUAD, Some(&[0, 1, 2, 3]), 6, "f.bin");
    let p = write_gltf(&dir, "fan", &doc, &bin);
    let f = load(&spec(&p)).expect("fan");
    assert_eq!(f.indices, vec![[1, 2, 0], [2, 3, 0]]);
    // Mode 4 non-indexed.
    let (doc, bin) = mesh_gltf(&QUAD[..3], None, 4, "t.bin");
    let p = write_gltf(&dir, "tri", &doc, &bin);
    assert_eq!(load(&spec(&p)).expect("tri").indices, vec![[0, 1, 2]]);
}

#[test]
fn gltf_data_uri_and_uppercase_glb() {
    let dir = TempDir::new("gltf-datauri");
    let (mut doc, bin) = mesh_gltf(&QUAD, Some(&QUAD_INDICES), 4, "unused.bin");
    doc["buffers"][0]["uri"] = json!(format!(
        "data:application/octet-stream;base64,{}",
        base64(&bin)
    ));
    let p = dir.write("embedded.GLTF", serde_json::to_vec(&doc).expect("json"));
    assert_eq!(load(&spec(&p)).expect("data URI").triangle_count(), 2);
}

/// Minimal standard base64 (the test writes a data URI).
fn base64(data: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for chunk in data.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let v = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(T[((v >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

// --- raw -------------------------------------------------------------------------------------

#[test]
fn raw_dump_with_rays_and_meta() {
    let dir = TempDir::new("raw-ok");
    let tris: Vec<f32> = (0..18).map(|i| i as f32 * 0.5).collect();
    dir.write(
        "tris.f32",
        tris.iter()
            .flat_map(|v| v.to_le_bytes())
            .collect::<Vec<u8>>(),
    );
    let o: Vec<f32> = (0..12).map(|i| i as f32).collect();
    let d: Vec<f32> = (0..12).map(|i| -(i as f32)).collect();
    dir.write(
        "ray_origins.f32",
        o.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>(),
    );
    dir.write(
        "ray_dirs.f32",
        d.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>(),
    );
    dir.write(
        "meta.json",
        r#"{"obj": "x.obj", "width": 2, "height": 2, "triangles": 2}"#,
    );
    let s = load(&format!("raw:{}", dir.path().display())).expect("raw");
    assert_eq!(s.indices, vec![[0, 1, 2], [3, 4, 5]], "no vertex sharing");
    let flat: Vec<f32> = s.positions.iter().flat_map(|p| p.to_array()).collect();
    assert_eq!(flat, tris, "bit-for-bit");
    let rays = s.rays.as_ref().expect("rays");
    assert_eq!(rays.origins.len(), 4);
    assert_eq!(rays.dirs[3], Vec3::new(-9.0, -10.0, -11.0));
    assert_eq!((rays.width, rays.height), (Some(2), Some(2)));
    assert_eq!(s.source, vec![dir.path().join("tris.f32")]);

    // A meta.json whose size does not match the ray count: size dropped, not an error.
    dir.write("meta.json", r#"{"width": 3, "height": 2}"#);
    let s = load(&format!("raw:{}", dir.path().display())).expect("raw");
    assert_eq!(
        s.rays.as_ref().map(|r| (r.width, r.height)),
        Some((None, None))
    );

    // Triangles only.
    std::fs::remove_file(dir.path().join("ray_origins.f32")).expect("rm");
    std::fs::remove_file(dir.path().join("ray_dirs.f32")).expect("rm");
    assert!(
        load(&format!("raw:{}", dir.path().display()))
            .expect("raw")
            .rays
            .is_none()
    );
}

#[test]
fn check_rejects_inconsistent_scenes() {
    let mut s = load("gen:plane:n=2").expect("plane");
    s.check().expect("valid");
    s.indices[3][1] = 99;
    match s.check() {
        Err(SceneError::Malformed { path, reason }) => {
            assert_eq!(path.to_string_lossy(), "gen:plane:n=2");
            assert!(
                reason.contains("triangle 3") && reason.contains("only 9 vertices"),
                "{reason}"
            );
        }
        other => panic!("{other:?}"),
    }
    let mut s = load("gen:cornell").expect("cornell");
    s.material_ids.as_mut().expect("ids")[5] = 40;
    assert!(
        matches!(s.check(), Err(SceneError::Malformed { reason, .. }) if reason.contains("triangle 5 uses material 40"))
    );
    let mut s = load("gen:sphere:subdiv=1").expect("sphere");
    s.normals.as_mut().expect("normals").pop();
    assert!(
        matches!(s.check(), Err(SceneError::Malformed { reason, .. }) if reason.contains("normals for"))
    );
}
