//! What the CLI test binaries share: running the `raypack` binary, scratch folders, and the
//! check that a user error is a clear message with exit code 2, never a panic.

#![allow(dead_code, reason = "each test binary uses a different subset")]

use std::path::Path;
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
}
