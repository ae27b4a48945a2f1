//! What both trade-off reports start with: the scene, the backend and device that measured
//! it, how the time was taken, and the image size.

use raypack::render::Prepared;
use serde::Serialize;

use super::Backend;

/// The first fields of a [`Report`](super::Report) or
/// [`PathTradeReport`](super::PathTradeReport).
#[derive(Clone, Debug, Serialize)]
pub struct RunHead {
    pub scene: String,
    pub triangles: usize,
    /// `gpu` or `cpu`.
    pub backend: String,
    /// The adapter (GPU backend) or the CPU and its thread count.
    pub device: String,
    /// How the time was taken.
    pub timing: String,
    /// Filled in by the caller (the library has no calendar).
    pub date: String,
    pub command: String,
    pub width: u32,
    pub height: u32,
}

/// How a run is timed: on the GPU with timestamps, on the GPU without, and on the CPU.
pub(super) struct Timing {
    pub timestamps: &'static str,
    pub wall: &'static str,
    pub cpu: &'static str,
}

impl RunHead {
    /// A `width`×`height` run on `p` measured on `backend`; `cpu_device` names the CPU
    /// backend's device.
    pub(super) fn new(
        p: &Prepared,
        backend: Backend<'_>,
        (width, height): (u32, u32),
        cpu_device: String,
        timing: &Timing,
    ) -> Self {
        let (name, device, timing) = match backend {
            Backend::Gpu(ctx) => {
                let info = ctx.info();
                (
                    "gpu",
                    format!(
                        "{} ({} {}, {})",
                        info.name, info.driver, info.driver_info, info.backend
                    ),
                    if ctx.has_timestamps() {
                        timing.timestamps
                    } else {
                        timing.wall
                    },
                )
            }
            Backend::Cpu => ("cpu", cpu_device, timing.cpu),
        };
        Self {
            scene: p.scene.name.clone(),
            triangles: p.tris.len(),
            backend: name.into(),
            device,
            timing: timing.into(),
            date: String::new(),
            command: String::new(),
            width,
            height,
        }
    }
}
