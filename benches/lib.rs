//! Shared helpers for raypack's criterion benches: locating the shared scenes.

use std::path::PathBuf;

/// `RAYPACK_SHARED`, else `<workspace>/../shared`.
pub fn shared_dir() -> PathBuf {
    std::env::var_os("RAYPACK_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared"))
}

/// A shared scene's path (e.g. `stanford_bunny/stanford-bunny.obj`).
pub fn shared_scene(rel: &str) -> String {
    shared_dir()
        .join("scenes")
        .join(rel)
        .to_string_lossy()
        .into_owned()
}

/// Loads a scene spec, panicking with the reason (benches only).
pub fn load(spec: &str) -> raypack::scene::Scene {
    raypack::scene::load(spec).unwrap_or_else(|e| panic!("bench scene {spec}: {e}"))
}
