//! The shared scenes: where they are (`RAYPACK_SHARED`, else `<workspace>/../shared`), their
//! files, and their meshes read into triangles.

use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::{load_gltf, load_obj};

/// The shared folder: `$RAYPACK_SHARED`, else `<workspace root>/../shared`. Panics with a clear
/// message when it holds no `scenes/`: a test that needs the shared scenes must fail, not pass
/// silently.
pub fn shared_dir() -> PathBuf {
    let dir = std::env::var_os("RAYPACK_SHARED").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"),
        PathBuf::from,
    );
    assert!(
        dir.join("scenes").is_dir(),
        "shared scenes not found at {} (set RAYPACK_SHARED to the folder holding scenes/)",
        dir.display()
    );
    dir
}

/// `shared_dir()/scenes`.
pub fn shared_scenes_dir() -> PathBuf {
    shared_dir().join("scenes")
}

/// A shared scene file (`rel` below `scenes/`, e.g. `stanford_bunny/stanford-bunny.obj`);
/// panics with a clear message when it is missing.
pub fn shared_scene(rel: &str) -> PathBuf {
    let p = shared_scenes_dir().join(rel);
    assert!(
        p.is_file(),
        "shared scene {} not found (set RAYPACK_SHARED to the folder holding scenes/)",
        p.display()
    );
    p
}

/// The first OBJ/glTF/GLB file of every folder of `scenes/`, in name order:
/// `(folder name, file)`.
pub fn shared_scene_files() -> Vec<(String, PathBuf)> {
    scene_files()
        .into_iter()
        .filter_map(|(name, mut files)| (!files.is_empty()).then(|| (name, files.remove(0))))
        .collect()
}

/// Every OBJ/glTF/GLB file of every folder of `scenes/`, in name order.
pub fn all_shared_scene_files() -> Vec<PathBuf> {
    scene_files().into_iter().flat_map(|(_, f)| f).collect()
}

/// `(folder name, its scene files in name order)` for every folder of `scenes/`.
fn scene_files() -> Vec<(String, Vec<PathBuf>)> {
    let sorted = |dir: &Path| {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .flatten()
            .map(|e| e.path())
            .collect();
        v.sort();
        v
    };
    let is_scene = |p: &PathBuf| {
        matches!(
            p.extension()
                .and_then(|e| e.to_str())
                .map(str::to_ascii_lowercase)
                .as_deref(),
            Some("obj" | "gltf" | "glb")
        )
    };
    let root = shared_scenes_dir();
    let out: Vec<(String, Vec<PathBuf>)> = sorted(&root)
        .into_iter()
        .filter(|p| p.is_dir())
        .map(|sub| {
            let name = sub
                .file_name()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            (name, sorted(&sub).into_iter().filter(is_scene).collect())
        })
        .collect();
    assert!(
        out.iter().any(|(_, f)| !f.is_empty()),
        "no scenes found under {}",
        root.display()
    );
    out
}

/// One shared scene read into triangles: `(folder name, file, triangles or the reader's error)`.
pub type SharedMesh = (String, PathBuf, Result<Vec<[Vec3; 3]>, String>);

/// [`shared_scene_files`] read into triangles with [`load_obj`] or [`load_gltf`].
pub fn shared_scene_meshes() -> Vec<SharedMesh> {
    shared_scene_files()
        .into_iter()
        .map(|(name, f)| {
            let tris = if f.extension().is_some_and(|e| e.eq_ignore_ascii_case("obj")) {
                load_obj(&f)
            } else {
                load_gltf(&f)
            };
            (name, f, tris)
        })
        .collect()
}

/// The [`shared_scene_meshes`] that read into at least one triangle, as `(folder name,
/// triangles)`; the files that do not read are named on stderr and left out.
pub fn readable_shared_meshes() -> Vec<(String, Vec<[Vec3; 3]>)> {
    let mut out = Vec::new();
    for (name, f, tris) in shared_scene_meshes() {
        match tris {
            Ok(t) if !t.is_empty() => out.push((name, t)),
            Ok(_) => {}
            Err(e) => eprintln!("{}: {e}", f.display()),
        }
    }
    out
}

/// The Stanford bunny from the shared scenes (69,451 triangles).
pub fn bunny() -> Vec<[Vec3; 3]> {
    let p = shared_scene("stanford_bunny/stanford-bunny.obj");
    load_obj(&p).unwrap_or_else(|e| panic!("cannot read the bunny: {e}"))
}
