//! Shared helpers for raypack's integration tests.

use std::path::PathBuf;

/// The shared folder: `RAYPACK_SHARED`, else `<workspace>/../shared`. Panics with a clear
/// message when it is missing: tests that need the shared scenes must not pass silently.
pub fn shared_dir() -> PathBuf {
    let dir = std::env::var_os("RAYPACK_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared"));
    assert!(
        dir.join("scenes").is_dir(),
        "shared scenes not found at {} (set RAYPACK_SHARED to the folder holding scenes/)",
        dir.display()
    );
    dir
}

/// Every shared scene file: (folder name, path).
pub fn shared_scenes() -> Vec<(String, PathBuf)> {
    let root = shared_dir().join("scenes");
    let mut out = Vec::new();
    let mut dirs: Vec<_> = std::fs::read_dir(&root)
        .expect("read shared/scenes")
        .filter_map(Result::ok)
        .filter(|e| e.path().is_dir())
        .collect();
    dirs.sort_by_key(|e| e.file_name());
    for d in dirs {
        let mut files: Vec<PathBuf> = std::fs::read_dir(d.path())
            .expect("read scene folder")
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| {
                matches!(
                    p.extension()
                        .and_then(|e| e.to_str())
                        .map(str::to_ascii_lowercase)
                        .as_deref(),
                    Some("obj" | "gltf" | "glb")
                )
            })
            .collect();
        files.sort();
        if let Some(f) = files.into_iter().next() {
            out.push((d.file_name().to_string_lossy().into_owned(), f));
        }
    }
    assert!(!out.is_empty(), "no scenes found under {}", root.display());
    out
}

/// A fresh temporary directory for one test.
pub fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("raypack-it-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create temp dir");
    d
}
