//! The GPU context a test binary shares, and the lock that runs its GPU tests one at a time.
//! A missing adapter fails the tests unless `RAYPACK_GPU_TESTS=off`, which skips them with a
//! notice.

use std::sync::{Mutex, MutexGuard, OnceLock, PoisonError};

use raypack_gpu::{ContextOptions, GpuContext};

/// The shared context and a lock that runs the GPU tests one at a time (lavapipe and the CPU
/// reference share the cores; interleaving them only thrashes), or `None` (with a notice) when
/// GPU tests are turned off.
pub fn gpu() -> Option<(&'static GpuContext, MutexGuard<'static, ()>)> {
    static LOCK: Mutex<()> = Mutex::new(());
    let ctx = context()?;
    Some((ctx, LOCK.lock().unwrap_or_else(PoisonError::into_inner)))
}

/// The shared context, or `None` (with a notice) when `RAYPACK_GPU_TESTS=off`; panics with
/// what to install when there is no adapter.
pub fn context() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| {
        if crate::gpu_tests_off() {
            // Written past the test harness's capture so the skip is visible in every run.
            use std::io::Write as _;
            let _ = writeln!(
                std::io::stderr(),
                "RAYPACK_GPU_TESTS=off: skipping the GPU tests"
            );
            return None;
        }
        match GpuContext::new(&ContextOptions::default()) {
            Ok(c) => Some(c),
            Err(e) => panic!(
                "no GPU adapter ({e}); install a Vulkan driver (Debian: mesa-vulkan-drivers) or \
                 set RAYPACK_GPU_TESTS=off to skip the GPU tests"
            ),
        }
    })
    .as_ref()
}
