//! Whole-frame timing on the GPU: timestamps around every pass of a frame, and the wall clock
//! from its first submit to the GPU going idle.

use super::GpuRenderer;
use crate::Error;
use crate::render::{Prepared, RenderOptions};
use crate::stats::median;

impl GpuRenderer {
    /// Times whole frames on the GPU (timestamps before the first pass and after the last; no
    /// read-back): `warmup` frames, then the median of `repeats`. Also the wall-clock time of
    /// each frame from its first submit to the GPU going idle (CPU recording included).
    pub fn time_frames(
        &self,
        p: &Prepared,
        opts: &RenderOptions,
        warmup: u32,
        repeats: u32,
    ) -> Result<FrameTiming, Error> {
        let device = self.ctx.device();
        let ts = self.ctx.has_timestamps();
        let query_set = ts.then(|| {
            device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("raypack frame timing"),
                ty: wgpu::QueryType::Timestamp,
                count: 2,
            })
        });
        let resolve = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("raypack frame timing resolve"),
            size: 16,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let period_ns = f64::from(self.ctx.queue().get_timestamp_period());
        let mut gpu_ms = Vec::new();
        let mut wall_ms = Vec::new();
        // Warm up for `warmup` frames and at least WARMUP_MIN (clocks ramp up from idle).
        let warm_start = std::time::Instant::now();
        let mut warm = 0u32;
        while warm < warmup || (warm < 10_000 && warm_start.elapsed() < raypack_gpu::WARMUP_MIN) {
            self.run_frame(p, opts, None)?;
            self.ctx.wait()?;
            warm += 1;
        }
        for i in warmup..warmup + repeats.max(1) {
            let t0 = std::time::Instant::now();
            self.run_frame(p, opts, query_set.as_ref())?;
            if let Some(qs) = &query_set {
                let mut enc = device.create_command_encoder(&Default::default());
                enc.resolve_query_set(qs, 0..2, &resolve, 0);
                self.ctx.queue().submit([enc.finish()]);
            }
            self.ctx.wait()?;
            let wall = t0.elapsed().as_secs_f64() * 1e3;
            if i < warmup {
                continue;
            }
            wall_ms.push(wall);
            if ts {
                let t: Vec<u64> =
                    bytemuck::pod_collect_to_vec(&self.ctx.read_buffer(&resolve, 16)?);
                gpu_ms.push(t[1].saturating_sub(t[0]) as f64 * period_ns / 1e6);
            }
        }
        self.tracer.check_status(&self.scene)?;
        Ok(FrameTiming {
            median_gpu_ms: (!gpu_ms.is_empty()).then(|| median(gpu_ms.clone())),
            median_wall_ms: median(wall_ms.clone()),
            gpu_ms,
            wall_ms,
        })
    }
}

impl GpuRenderer {
    /// The rays the latest path-traced frame traced (camera, path and shadow rays of live
    /// lanes, as [`crate::path::cpu::render_rows_counted`] counts them); `None` before the
    /// first path-traced frame.
    pub fn path_rays_traced(&self) -> Result<Option<u64>, Error> {
        self.path.rays_traced(&self.ctx)
    }
}

/// What [`GpuRenderer::time_frames`] measured, in milliseconds per frame.
#[derive(Clone, Debug)]
pub struct FrameTiming {
    /// Median GPU time (`None` without `TIMESTAMP_QUERY`).
    pub median_gpu_ms: Option<f64>,
    /// Median wall-clock time, submit to idle.
    pub median_wall_ms: f64,
    pub gpu_ms: Vec<f64>,
    pub wall_ms: Vec<f64>,
}

/// An empty compute pass that writes timestamp `index` of `qs` (at its start for 0, its end
/// otherwise).
pub(crate) fn timestamp_pass(enc: &mut wgpu::CommandEncoder, qs: &wgpu::QuerySet, index: u32) {
    let _ = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
        label: Some("raypack frame timestamp"),
        timestamp_writes: Some(wgpu::ComputePassTimestampWrites {
            query_set: qs,
            beginning_of_pass_write_index: (index == 0).then_some(index),
            end_of_pass_write_index: (index != 0).then_some(index),
        }),
    });
}
