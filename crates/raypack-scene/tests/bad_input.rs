//! Bad input, one test per case: each gives the right typed error naming the file (or spec)
//! and the reason — never a panic.

mod common;

use std::path::Path;

use common::{QUAD, QUAD_INDICES, TempDir, mesh_gltf, spec, write_gltf};
use raypack_scene::{SceneError, load};
use serde_json::json;

/// A small valid OBJ: two triangles.
const OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n";

/// Asserts `Malformed` naming `path` with a reason containing every one of `words`.
fn assert_malformed(result: Result<raypack_scene::Scene, SceneError>, path: &Path, words: &[&str]) {
    match result {
        Err(SceneError::Malformed { path: p, reason }) => {
            assert_eq!(p, path, "error names the wrong file (reason: {reason})");
            for w in words {
                assert!(
                    reason.contains(w),
                    "reason '{reason}' does not mention '{w}'"
                );
            }
            // The Display form carries both, for the CLI.
            let shown = SceneError::Malformed {
                path: p.clone(),
                reason: reason.clone(),
            }
            .to_string();
            assert!(shown.contains(&*path.to_string_lossy()), "{shown}");
        }
        Err(other) => panic!("expected Malformed for {}, got {other:?}", path.display()),
        Ok(s) => panic!(
            "expected Malformed for {}, got a scene of {} triangles",
            path.display(),
            s.triangle_count()
        ),
    }
}

fn assert_bad_spec(s: &str, words: &[&str]) {
    match load(s) {
        Err(SceneError::BadSpec { spec, reason }) => {
            assert_eq!(spec, s);
            for w in words {
                assert!(
                    reason.contains(w),
                    "spec '{s}': reason '{reason}' does not mention '{w}'"
                );
            }
        }
        Err(other) => panic!("spec '{s}': expected BadSpec, got {other:?}"),
        Ok(_) => panic!("spec '{s}': expected BadSpec, got a scene"),
    }
}

// --- OBJ -------------------------------------------------------------------------------------

#[test]
fn obj_truncated_in_a_face() {
    let dir = TempDir::new("obj-trunc-face");
    // Cut in the middle of the last face line.
    let text = &OBJ[..OBJ.len() - 4];
    assert!(text.ends_with("f 1 "), "{text:?}");
    let p = dir.write("cut.obj", text);
    assert_malformed(
        load(&spec(&p)),
        &p,
        &["line 6", "face with 1 vertices", "truncated"],
    );
}

#[test]
fn obj_truncated_in_a_vertex() {
    let dir = TempDir::new("obj-trunc-vertex");
    let p = dir.write("cut.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1");
    assert_malformed(load(&spec(&p)), &p, &["line 4", "vertex needs 3 numbers"]);
}

#[test]
fn obj_malformed_face_index() {
    let dir = TempDir::new("obj-bad-face");
    let p = dir.write("bad.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 three\n");
    assert_malformed(load(&spec(&p)), &p, &["line 4", "not an integer"]);
}

#[test]
fn obj_out_of_range_index() {
    let dir = TempDir::new("obj-oob");
    let p = dir.write("oob.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\nf 1 2 9\n");
    assert_malformed(
        load(&spec(&p)),
        &p,
        &["out of bounds", "line 5", "vertex index 9 out of range"],
    );
}

#[test]
fn obj_not_utf8() {
    let dir = TempDir::new("obj-binary");
    let p = dir.write(
        "bin.obj",
        b"v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n\xff\xfe\x00garbage\n",
    );
    assert_malformed(load(&spec(&p)), &p, &["line 5", "not UTF-8"]);
}

#[test]
fn obj_nan_position() {
    let dir = TempDir::new("obj-nan");
    let p = dir.write("nan.obj", "v 0 0 0\nv 1 NaN 0\nv 1 1 0\nf 1 2 3\n");
    assert_malformed(load(&spec(&p)), &p, &["line 2", "vertex 2", "non-finite"]);
}

#[test]
fn obj_infinite_position() {
    let dir = TempDir::new("obj-inf");
    let p = dir.write("inf.obj", "v 0 0 0\nv 1 0 0\nv 1 1 -inf\nf 1 2 3\n");
    assert_malformed(load(&spec(&p)), &p, &["line 3", "vertex 3", "non-finite"]);
}

#[test]
fn obj_empty() {
    let dir = TempDir::new("obj-empty");
    let p = dir.write("empty.obj", "# nothing here\nv 0 0 0\n");
    match load(&spec(&p)) {
        Err(SceneError::Empty { name }) => assert!(name.contains("empty.obj"), "{name}"),
        other => panic!("expected Empty, got {other:?}"),
    }
}

#[test]
fn obj_missing_file() {
    let dir = TempDir::new("obj-missing");
    let p = dir.path().join("nope.obj");
    match load(&spec(&p)) {
        Err(SceneError::Io { path, error }) => {
            assert_eq!(path, p);
            assert_eq!(error.kind(), std::io::ErrorKind::NotFound);
        }
        other => panic!("expected Io, got {other:?}"),
    }
}

// --- glTF ------------------------------------------------------------------------------------

#[test]
fn gltf_malformed_json() {
    let dir = TempDir::new("gltf-json");
    let p = dir.write(
        "bad.gltf",
        "{ \"asset\": { \"version\": \"2.0\" }, \"nodes\": [ { \"mesh\": ",
    );
    assert_malformed(load(&spec(&p)), &p, &["invalid glTF JSON"]);
}

#[test]
fn gltf_invalid_reference() {
    let dir = TempDir::new("gltf-ref");
    let (mut doc, bin) = mesh_gltf(&QUAD, Some(&QUAD_INDICES), 4, "q.bin");
    doc["nodes"][0]["mesh"] = json!(7);
    let p = write_gltf(&dir, "q", &doc, &bin);
    assert_malformed(load(&spec(&p)), &p, &["invalid glTF", "mesh"]);
}

#[test]
fn glb_garbage() {
    let dir = TempDir::new("glb-garbage");
    let p = dir.write("bad.glb", b"glTF\x02\x00\x00\x00\x10\x00\x00\x00garbage!");
    assert_malformed(load(&spec(&p)), &p, &["GLB"]);
}

#[test]
fn gltf_missing_bin() {
    let dir = TempDir::new("gltf-nobin");
    let (doc, bin) = mesh_gltf(&QUAD, Some(&QUAD_INDICES), 4, "quad.bin");
    let p = write_gltf(&dir, "quad", &doc, &bin);
    std::fs::remove_file(dir.path().join("quad.bin")).expect("remove bin");
    match load(&spec(&p)) {
        Err(SceneError::Io { path, error }) => {
            assert_eq!(
                path,
                dir.path().join("quad.bin"),
                "the error names the missing .bin"
            );
            assert_eq!(error.kind(), std::io::ErrorKind::NotFound);
        }
        other => panic!("expected Io naming quad.bin, got {other:?}"),
    }
}

#[test]
fn gltf_truncated_bin() {
    let dir = TempDir::new("gltf-shortbin");
    let (doc, bin) = mesh_gltf(&QUAD, Some(&QUAD_INDICES), 4, "quad.bin");
    let p = write_gltf(&dir, "quad", &doc, &bin[..bin.len() - 10]);
    assert_malformed(
        load(&spec(&p)),
        &p,
        &["buffer 0", "byteLength", "truncated"],
    );
}

#[test]
fn gltf_only_lines_is_unsupported() {
    let dir = TempDir::new("gltf-lines");
    // Mode 1 = LINES.
    let (doc, bin) = mesh_gltf(&QUAD, Some(&[0, 1, 1, 2, 2, 3, 3, 0]), 1, "l.bin");
    let p = write_gltf(&dir, "lines", &doc, &bin);
    match load(&spec(&p)) {
        Err(SceneError::Unsupported { path, reason }) => {
            assert_eq!(path, p);
            assert!(
                reason.contains("mesh 0 'fixture' primitive 0") && reason.contains("Lines"),
                "{reason}"
            );
        }
        other => panic!("expected Unsupported, got {other:?}"),
    }
}

#[test]
fn gltf_points_beside_triangles_are_skipped() {
    let dir = TempDir::new("gltf-mixed");
    let (mut doc, bin) = mesh_gltf(&QUAD, Some(&QUAD_INDICES), 4, "m.bin");
    // A second primitive: the same vertices as POINTS (mode 0), non-indexed.
    doc["meshes"][0]["primitives"]
        .as_array_mut()
        .expect("primitives")
        .push(json!({"attributes": {"POSITION": 0}, "mode": 0}));
    let p = write_gltf(&dir, "mixed", &doc, &bin);
    let scene = load(&spec(&p)).expect("the triangles load; the points are skipped");
    assert_eq!(scene.triangle_count(), 2);
}

#[test]
fn gltf_out_of_range_index() {
    let dir = TempDir::new("gltf-oob");
    let (doc, bin) = mesh_gltf(&QUAD, Some(&[0, 1, 2, 0, 2, 4]), 4, "o.bin");
    let p = write_gltf(&dir, "oob", &doc, &bin);
    assert_malformed(
        load(&spec(&p)),
        &p,
        &[
            "mesh 0 'fixture' primitive 0",
            "index 5 is 4",
            "only 4 vertices",
        ],
    );
}

#[test]
fn gltf_nan_position() {
    let dir = TempDir::new("gltf-nan");
    let mut quad = QUAD;
    quad[2][1] = f32::NAN;
    let (doc, bin) = mesh_gltf(&quad, Some(&QUAD_INDICES), 4, "n.bin");
    let p = write_gltf(&dir, "nan", &doc, &bin);
    assert_malformed(load(&spec(&p)), &p, &["vertex 2", "non-finite"]);
}

#[test]
fn gltf_infinite_position() {
    let dir = TempDir::new("gltf-inf");
    let mut quad = QUAD;
    quad[3][0] = f32::INFINITY;
    let (doc, bin) = mesh_gltf(&quad, None, 4, "i.bin");
    let p = write_gltf(&dir, "inf", &doc, &bin);
    // Non-indexed: 4 vertices, one triangle (the 4th vertex is unreferenced but still checked).
    assert_malformed(load(&spec(&p)), &p, &["vertex 3", "non-finite"]);
}

#[test]
fn gltf_wrong_accessor_type() {
    let dir = TempDir::new("gltf-type");
    let (mut doc, bin) = mesh_gltf(&QUAD, Some(&QUAD_INDICES), 4, "t.bin");
    // POSITION as VEC2 would make gltf's reader misread (debug-assert) — must be an error.
    doc["accessors"][0]["type"] = json!("VEC2");
    doc["accessors"][0]["min"] = json!([0.0, 0.0, 0.0]);
    let p = write_gltf(&dir, "type", &doc, &bin);
    assert_malformed(load(&spec(&p)), &p, &["POSITION accessor 0", "Vec2"]);
}

#[test]
fn gltf_accessor_past_its_buffer() {
    let dir = TempDir::new("gltf-range");
    let (mut doc, bin) = mesh_gltf(&QUAD, Some(&QUAD_INDICES), 4, "r.bin");
    doc["accessors"][1]["count"] = json!(600);
    let p = write_gltf(&dir, "range", &doc, &bin);
    assert_malformed(load(&spec(&p)), &p, &["indices accessor 1", "past the end"]);
}

#[test]
fn gltf_empty_accessor() {
    let dir = TempDir::new("gltf-zero");
    let (mut doc, bin) = mesh_gltf(&QUAD, Some(&QUAD_INDICES), 4, "z.bin");
    doc["accessors"][1]["count"] = json!(0);
    let p = write_gltf(&dir, "zero", &doc, &bin);
    assert_malformed(load(&spec(&p)), &p, &["no elements"]);
}

#[test]
fn gltf_node_cycle() {
    let dir = TempDir::new("gltf-cycle");
    let (mut doc, bin) = mesh_gltf(&QUAD, Some(&QUAD_INDICES), 4, "c.bin");
    doc["nodes"] = json!([{"mesh": 0, "children": [1]}, {"children": [0]}]);
    let p = write_gltf(&dir, "cycle", &doc, &bin);
    assert_malformed(load(&spec(&p)), &p, &["reached twice"]);
}

#[test]
fn gltf_empty_scene() {
    let dir = TempDir::new("gltf-empty");
    let p = dir.write(
        "empty.gltf",
        r#"{"asset": {"version": "2.0"}, "scenes": [{"nodes": []}], "scene": 0}"#,
    );
    match load(&spec(&p)) {
        Err(SceneError::Empty { name }) => assert!(name.contains("empty.gltf"), "{name}"),
        other => panic!("expected Empty, got {other:?}"),
    }
}

// --- raw dumps -------------------------------------------------------------------------------

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

#[test]
fn raw_tris_not_a_multiple_of_36_bytes() {
    let dir = TempDir::new("raw-len");
    let p = dir.write("tris.f32", f32_bytes(&[0.0; 10]));
    assert_malformed(
        load(&format!("raw:{}", dir.path().display())),
        &p,
        &["40 bytes", "multiple of 36"],
    );
}

#[test]
fn raw_ray_counts_differ() {
    let dir = TempDir::new("raw-rays");
    dir.write(
        "tris.f32",
        f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
    );
    dir.write("ray_origins.f32", f32_bytes(&[0.0; 6]));
    let d = dir.write("ray_dirs.f32", f32_bytes(&[0.0; 9]));
    assert_malformed(
        load(&format!("raw:{}", dir.path().display())),
        &d,
        &["3 ray directions", "2 ray origins"],
    );
}

#[test]
fn raw_origins_without_dirs() {
    let dir = TempDir::new("raw-half");
    dir.write(
        "tris.f32",
        f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
    );
    dir.write("ray_origins.f32", f32_bytes(&[0.0; 6]));
    assert_malformed(
        load(&format!("raw:{}", dir.path().display())),
        &dir.path().join("ray_dirs.f32"),
        &["missing"],
    );
}

#[test]
fn raw_bad_meta_json() {
    let dir = TempDir::new("raw-meta");
    dir.write(
        "tris.f32",
        f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
    );
    dir.write("ray_origins.f32", f32_bytes(&[0.0; 3]));
    dir.write("ray_dirs.f32", f32_bytes(&[0.0, 0.0, 1.0]));
    let m = dir.write("meta.json", "{\"width\": 1,");
    assert_malformed(
        load(&format!("raw:{}", dir.path().display())),
        &m,
        &["not valid JSON"],
    );
}

#[test]
fn raw_nan_triangle() {
    let dir = TempDir::new("raw-nan");
    let p = dir.write(
        "tris.f32",
        f32_bytes(&[
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
            f32::NAN,
            0.0,
            0.0,
            1.0,
            0.0,
        ]),
    );
    assert_malformed(
        load(&format!("raw:{}", dir.path().display())),
        &p,
        &["vertex 4", "non-finite"],
    );
}

#[test]
fn raw_empty() {
    let dir = TempDir::new("raw-empty");
    dir.write("tris.f32", b"");
    assert!(matches!(
        load(&format!("raw:{}", dir.path().display())),
        Err(SceneError::Empty { .. })
    ));
}

#[test]
fn raw_missing_dir_and_missing_tris() {
    let dir = TempDir::new("raw-missing");
    match load(&format!("raw:{}", dir.path().display())) {
        Err(SceneError::Io { path, .. }) => assert_eq!(path, dir.path().join("tris.f32")),
        other => panic!("expected Io naming tris.f32, got {other:?}"),
    }
    let gone = dir.path().join("no-such-dir");
    match load(&format!("raw:{}", gone.display())) {
        Err(SceneError::Io { path, .. }) => assert_eq!(path, gone),
        other => panic!("expected Io naming the folder, got {other:?}"),
    }
}

// --- specs -----------------------------------------------------------------------------------

#[test]
fn bad_gen_specs() {
    assert_bad_spec("gen:", &["needs a generator name"]);
    assert_bad_spec("gen:teapot", &["unknown generator 'teapot'"]);
    assert_bad_spec(
        "gen:sphere:subdiv=3,color=red",
        &["unknown key 'color'", "gen:sphere"],
    );
    assert_bad_spec("gen:sphere:subdiv=many", &["subdiv=many", "integer"]);
    assert_bad_spec("gen:sphere:subdiv=-1", &["subdiv=-1"]);
    assert_bad_spec("gen:sphere:subdiv=11", &["at most 10"]);
    assert_bad_spec("gen:sphere:radius=0", &["radius=0 must be positive"]);
    assert_bad_spec("gen:sphere:radius=nan", &["not finite"]);
    assert_bad_spec("gen:sphere:center=1/2", &["center=1/2", "three"]);
    assert_bad_spec("gen:sphere:subdiv", &["not key=value"]);
    assert_bad_spec("gen:sphere:subdiv=1,subdiv=2", &["given twice"]);
    assert_bad_spec("gen:plane:n=0", &["n must be at least 1"]);
    assert_bad_spec("gen:plane:n=70000", &["32-bit indices"]);
    assert_bad_spec("gen:soup:n=2000000000", &["32-bit indices"]);
    assert_bad_spec("gen:cornell:n=3", &["unknown key 'n'"]);
    assert_bad_spec("gen:terrain:seed=x", &["seed=x"]);
    assert_bad_spec("gen:copies:n=4", &["needs src="]);
    assert_bad_spec("gen:copies:src=gen:cornell", &["needs n=N or tris=T"]);
    assert_bad_spec("gen:copies:src=gen:cornell,n=2,tris=100", &["not both"]);
    assert_bad_spec("gen:copies:src=gen:cornell,n=0", &["at least 1"]);
    assert_bad_spec("gen:copies:src=(gen:sphere:subdiv=1,n=2", &["unbalanced"]);
    assert_bad_spec(
        "gen:copies:src=gen:cornell,n=100000000000",
        &["32-bit indices"],
    );
    assert_bad_spec(
        "gen:copies:src=gen:copies,n=2",
        &["may not itself be gen:copies"],
    );
    // A bad source spec inside copies reports the source spec.
    match load("gen:copies:src=gen:nothing,n=2") {
        Err(SceneError::BadSpec { spec, reason }) => {
            assert_eq!(spec, "gen:nothing");
            assert!(reason.contains("unknown generator"), "{reason}");
        }
        other => panic!("expected BadSpec, got {other:?}"),
    }
}

#[test]
fn bad_paths_and_raw_specs() {
    assert_bad_spec("", &["empty"]);
    assert_bad_spec("raw:", &["needs a directory"]);
    assert_bad_spec("scene.ply", &["not a .obj, .gltf or .glb"]);
    assert_bad_spec("scene", &["not a .obj, .gltf or .glb"]);
    let dir = TempDir::new("spec-dir");
    assert_bad_spec(&spec(dir.path()), &["a directory", "raw:"]);
}

#[test]
fn gltf_bad_camera() {
    let dir = TempDir::new("gltf-cam");
    let (mut doc, bin) = mesh_gltf(&QUAD, Some(&QUAD_INDICES), 4, "cam.bin");
    doc["nodes"] = json!([{"mesh": 0}, {"camera": 0}]);
    doc["scenes"] = json!([{"nodes": [0, 1]}]);
    doc["cameras"] = json!([{"type": "perspective", "perspective": {"yfov": 4.0, "znear": 0.1}}]);
    let p = write_gltf(&dir, "cam", &doc, &bin);
    assert_malformed(load(&spec(&p)), &p, &["camera 0"]);
}

/// Truncated and corrupted copies of the real shared files: an error or a scene, never a
/// panic (glTF/GLB/.bin truncation must be an error; a cut OBJ may still parse).
#[test]
fn truncated_and_corrupted_shared_files_never_panic() {
    let scenes = raypack_testkit::shared_scenes_dir();
    let dir = TempDir::new("fuzz");
    let cases: [(&str, &[&str]); 4] = [
        ("spot", &["spot_triangulated.obj"]),
        (
            "cesium_milk_truck",
            &["CesiumMilkTruck.gltf", "CesiumMilkTruck0.bin"],
        ),
        ("fox", &["Fox.glb"]),
        ("rigged_simple", &["RiggedSimple.gltf", "RiggedSimple0.bin"]),
    ];
    for (folder, files) in cases {
        for victim in files.iter() {
            let original =
                std::fs::read(scenes.join(folder).join(victim)).expect("read shared file");
            let main = files[0];
            let variants: Vec<(String, Vec<u8>)> = (1..8)
                .map(|k| {
                    (
                        format!("cut to {k}/8"),
                        original[..original.len() * k / 8].to_vec(),
                    )
                })
                .chain((1..6).map(|k| {
                    // Overwrite a 64-byte run with 0xff (huge indices, NaN floats).
                    let mut v = original.clone();
                    let len = v.len();
                    let at = len * k / 6 - 64.min(len * k / 6);
                    v[at..(at + 64).min(len)].fill(0xff);
                    (format!("0xff at {at}"), v)
                }))
                .collect();
            for (what, bytes) in variants {
                for f in files.iter() {
                    let src = if f == victim {
                        bytes.clone()
                    } else {
                        std::fs::read(scenes.join(folder).join(f)).expect("read")
                    };
                    dir.write(f, src);
                }
                let p = dir.path().join(main);
                let result = std::panic::catch_unwind(|| load(&spec(&p)));
                match result {
                    Err(_) => panic!("{folder}/{victim} {what}: the loader panicked"),
                    Ok(Ok(_)) if what.starts_with("cut") && !victim.ends_with(".obj") => {
                        panic!("{folder}/{victim} {what}: a truncated glTF loaded without error")
                    }
                    Ok(_) => {}
                }
            }
        }
    }
}
