//! What the CLI test binaries share: running the `raypack` binary, scratch folders, and the
//! check that a user error is a clear message with exit code 2, never a panic.

#![allow(dead_code, reason = "each test binary uses a different subset")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs `raypack ARGS` in `dir` on the CPU backend (`RAYPACK_GPU=off`).
pub fn raypack(dir: &Path, args: &[&str]) -> Output {
    raypack_with(dir, false, args)
}

/// Runs `raypack ARGS` in `dir`; `gpu: false` sets `RAYPACK_GPU=off`.
pub fn raypack_with(dir: &Path, gpu: bool, args: &[&str]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_raypack"));
    c.args(args).current_dir(dir);
    if !gpu {
        c.env("RAYPACK_GPU", "off");
    }
    c.output().expect("run raypack")
}

/// A fresh, empty scratch folder for one test.
pub use raypack_testkit::temp_dir as temp;

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A user error: exit code 2 (1 is reserved for "verify found mismatches"), a message that
/// mentions `needle`, and no panic.
pub fn assert_user_error(o: &Output, needle: &str) {
    let err = stderr(o);
    assert_eq!(
        o.status.code(),
        Some(2),
        "expected exit 2, got {:?}; stderr: {err}",
        o.status
    );
    assert!(
        err.contains(needle),
        "stderr should mention '{needle}': {err}"
    );
    assert!(!err.contains("panicked"), "panic: {err}");
    for line in err.lines() {
        let parts: Vec<&str> = line.split(": ").collect();
        assert!(
            parts.windows(2).all(|w| w[0] != w[1]),
            "a cause is printed twice: {line}"
        );
    }
}

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("workspace root")
}

/// Runs `benches/run.sh --suite SUITE --quick` with this binary on the shared scenes, its
/// records in `out` and its tables regenerated in `docs` (comma-separated).
pub fn bench_suite(suite: &str, out: &Path, docs: &str) -> Output {
    raypack_testkit::shared_scene("stanford_bunny/stanford-bunny.obj");
    let root = root();
    Command::new("bash")
        .arg(root.join("benches/run.sh"))
        .args([
            "--suite",
            suite,
            "--quick",
            "--bin",
            env!("CARGO_BIN_EXE_raypack"),
        ])
        .arg("--out")
        .arg(out)
        .arg("--scenes")
        .arg(raypack_testkit::shared_scenes_dir())
        .arg("--docs")
        .arg(docs)
        .current_dir(&root)
        .output()
        .expect("run bash benches/run.sh")
}
