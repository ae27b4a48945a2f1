//! Replays the committed, minimised fuzz corpus (`assets/fuzz-corpus/<target>/`) through the
//! very code the cargo-fuzz targets run (`crates/raypack-fuzz/src/lib.rs`, included here so CI
//! needs no libFuzzer). Every `crash-*` file there is a crash the fuzzer found and that was
//! fixed: a regression test. A panic names the file.

// The fuzz crate is its own workspace (sanitizer flags, its own lock file, libFuzzer), so it
// cannot be a dependency of this one: its library is compiled in here as a module instead.
#[path = "../../crates/raypack-fuzz/src/lib.rs"]
mod fuzz;

use std::path::{Path, PathBuf};

use raypack_testkit::TempDir;

fn corpus_dir(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../assets/fuzz-corpus")
        .join(target)
}

/// Runs `f` on every file of the target's corpus; fails naming each file that panics.
fn replay(target: &str, f: fn(&[u8])) {
    let dir = corpus_dir(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("fuzz corpus {} missing: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "fuzz corpus {} is empty", dir.display());
    let mut failed = Vec::new();
    for path in &files {
        let data = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        if std::panic::catch_unwind(|| f(&data)).is_err() {
            failed.push(path.display().to_string());
        }
    }
    assert!(
        failed.is_empty(),
        "{target}: {} of {} corpus files panicked (reproduce with `cargo fuzz run --fuzz-dir \
         crates/raypack-fuzz {target} FILE`):\n  {}",
        failed.len(),
        files.len(),
        failed.join("\n  ")
    );
    println!("{target}: {} files replayed", files.len());
}

#[test]
fn obj_loader_corpus() {
    replay("obj_loader", fuzz::obj_loader);
}

#[test]
fn gltf_loader_corpus() {
    replay("gltf_loader", fuzz::gltf_loader);
}

#[test]
fn bvh_builder_corpus() {
    replay("bvh_builder", fuzz::bvh_builder);
}

/// The first crash the `gltf_loader` target found: a primitive whose POSITION accessor index
/// is out of range made gltf-json 1.4.1's validation panic. It must now be a typed error.
#[test]
fn gltf_position_accessor_out_of_range_is_malformed() {
    let src = corpus_dir("gltf_loader").join("crash-6aa58ff0f36377d19e7f739578f838fb532f9ff3");
    let dir = TempDir::new("fuzz-regression");
    let path = dir.path().join("crash.gltf");
    std::fs::copy(&src, &path).unwrap_or_else(|e| panic!("{}: {e}", src.display()));
    let spec = path.to_str().expect("utf-8 temp path");
    match raypack_scene::load(spec) {
        Err(raypack_scene::SceneError::Malformed { reason, .. }) => {
            assert!(
                reason.contains("POSITION accessor"),
                "unexpected reason: {reason}"
            );
        }
        other => panic!("expected a Malformed error, got {other:?}"),
    }
    assert!(raypack_scene::AnimatedScene::load(&path).is_err());
}

/// The second crash of the `gltf_loader` target (minimised to its first 64 bytes): a GLB
/// header whose total length (2) is shorter than the header made gltf 1.4.1 subtract with
/// overflow. It must now be a typed error, in debug builds too.
#[test]
fn glb_length_shorter_than_header_is_malformed() {
    let src = corpus_dir("gltf_loader").join("crash-c35e0a7c1d5e612b107cf17a159fa9aa4a1b07ce-min");
    let dir = TempDir::new("fuzz-regression-glb");
    let path = dir.path().join("crash.glb");
    std::fs::copy(&src, &path).unwrap_or_else(|e| panic!("{}: {e}", src.display()));
    let spec = path.to_str().expect("utf-8 temp path");
    match raypack_scene::load(spec) {
        Err(raypack_scene::SceneError::Malformed { reason, .. }) => {
            assert!(reason.contains("GLB"), "unexpected reason: {reason}");
        }
        other => panic!("expected a Malformed error, got {other:?}"),
    }
    assert!(raypack_scene::AnimatedScene::load(&path).is_err());
}

/// The third crash of the `gltf_loader` target (fuzz artifact `crash-e9e64c2f…`, a 162 KB
/// mutated GLB; committed as a hand-reduced .gltf): an animation channel whose target path is
/// not a known property. gltf-json does not validate channel targets and `gltf`'s
/// `Target::property` unwraps it. It must now be a typed error.
#[test]
fn animation_channel_with_invalid_target_path_is_malformed() {
    let src = corpus_dir("gltf_loader").join("crash-e9e64c2f-animation-target-path.gltf");
    let dir = TempDir::new("fuzz-regression-anim");
    let path = dir.path().join("crash.gltf");
    std::fs::copy(&src, &path).unwrap_or_else(|e| panic!("{}: {e}", src.display()));
    match raypack_scene::AnimatedScene::load(&path) {
        Err(raypack_scene::SceneError::Malformed { reason, .. }) => {
            assert!(
                reason.contains("target path"),
                "unexpected reason: {reason}"
            );
        }
        Err(other) => panic!("expected a Malformed error, got {other:?}"),
        Ok(_) => panic!("expected a Malformed error, got a scene"),
    }
    assert!(raypack_scene::load(path.to_str().expect("utf-8 temp path")).is_err());
}
