//! Shared helpers for raypack's criterion benches: the shared scenes, loaded.

/// A shared scene's spec (e.g. `stanford_bunny/stanford-bunny.obj` below `scenes/`).
pub fn shared_scene(rel: &str) -> String {
    raypack_testkit::shared_scene(rel)
        .to_string_lossy()
        .into_owned()
}

/// Loads a scene spec, panicking with the reason (benches only).
pub fn load(spec: &str) -> raypack::scene::Scene {
    raypack::scene::load(spec).unwrap_or_else(|e| panic!("bench scene {spec}: {e}"))
}
