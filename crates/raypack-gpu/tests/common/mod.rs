//! What the GPU test binaries share: one context per binary and a lock that runs their GPU
//! tests one at a time.

use std::sync::OnceLock;

use raypack_gpu::{ContextOptions, GpuContext};

/// The shared context and a lock that runs the GPU tests one at a time (lavapipe and the CPU
/// reference share 2 cores; interleaving them only thrashes), or `None` (with a notice) when
/// GPU tests are turned off.
pub fn gpu() -> Option<(&'static GpuContext, std::sync::MutexGuard<'static, ()>)> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let ctx = context()?;
    Some((
        ctx,
        LOCK.lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner),
    ))
}

pub fn context() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| {
        if std::env::var("RAYPACK_GPU_TESTS").is_ok_and(|v| v == "off") {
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
