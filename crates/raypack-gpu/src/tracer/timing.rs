//! GPU timing of a traversal: warm-up to a steady clock, then the median of timed repeats
//! (GPU timestamps where the device has them, else the wall clock).

use std::time::Instant;

use raypack_bvh::{Hit, Ray};

use super::{Source, Tracer};
use crate::{CameraParams, GpuContext, GpuError, GpuScene, Query, Result};

/// Where a timing came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimingSource {
    /// GPU timestamp queries around the compute pass.
    Timestamps,
    /// Wall clock around submit + wait (the device has no `TIMESTAMP_QUERY`).
    WallClock,
}

/// The result of [`Tracer::trace_timed`].
#[derive(Clone, Debug)]
pub struct TimedRun {
    /// Median over the repeats, in milliseconds.
    pub median_ms: f64,
    /// Every repeat, in milliseconds, in run order.
    pub runs_ms: Vec<f64>,
    pub source: TimingSource,
    /// Rays traced per repeat.
    pub rays: u64,
    /// The answers of the last repeat: hits (closest) or occlusion bits as `prim != MISS`
    /// hits with `t = 0` (any-hit).
    pub hits: Vec<Hit>,
}

impl TimedRun {
    /// Million rays per second at the median time.
    pub fn mrays_per_s(&self) -> f64 {
        if self.median_ms > 0.0 {
            self.rays as f64 / (self.median_ms * 1e3)
        } else {
            0.0
        }
    }
}

/// Least wall time [`Tracer::trace_timed`] warms the GPU up for before timing: the peers'
/// rule (`benches/peers/warp.py`), so both sides of a ratio are timed alike
/// (benches/NOTES.md, "One warm-up rule").
pub const WARMUP_MIN: std::time::Duration = std::time::Duration::from_millis(500);
/// Most warm-up runs (bounds the warm-up of very short dispatches on slow devices).
const MAX_WARMUP_RUNS: u32 = 10_000;

/// What [`Tracer::trace_timed`] traces.
#[derive(Clone, Copy, Debug)]
pub enum TimedWork<'a> {
    Rays(&'a [Ray]),
    Camera(CameraParams),
}

impl Tracer {
    /// GPU time of tracing `work`: `warmup` untimed runs, then `repeats` timed ones (GPU
    /// timestamps around the compute pass when the device has `TIMESTAMP_QUERY`, else the
    /// wall clock around submit + wait); the median is reported.
    pub fn trace_timed(
        &self,
        scene: &GpuScene,
        query: Query,
        work: TimedWork<'_>,
        warmup: u32,
        repeats: u32,
    ) -> Result<TimedRun> {
        let repeats = repeats.max(1);
        let ray_buf;
        let source = match work {
            TimedWork::Rays(rays) => {
                let count = u32::try_from(rays.len())
                    .ok()
                    .filter(|&c| u64::from(c) <= self.max_batch());
                let Some(count) = count else {
                    return Err(GpuError::InvalidConfig {
                        reason: format!(
                            "{} rays exceed one dispatch ({}); time smaller batches",
                            rays.len(),
                            self.max_batch()
                        ),
                    });
                };
                ray_buf = self.upload_rays(rays)?;
                Source::Rays {
                    buffer: &ray_buf,
                    count,
                }
            }
            TimedWork::Camera(c) => Source::Camera(c),
        };
        let n = source.rays();
        let bytes = match query {
            Query::Closest => n * 16,
            Query::Any => n.div_ceil(32) * 4,
        };
        let out = self.output_buffer(bytes)?;
        let (runs, median_ms, source) =
            time_dispatch(&self.ctx, warmup, repeats, |enc, timed, qs| {
                if timed && query == Query::Any {
                    enc.clear_buffer(&out, 0, None);
                }
                self.encode(scene, query, &source, &out, enc, qs, None)
            })?;
        self.check_status(scene)?;
        let data = self.ctx.read_buffer(&out, bytes.next_multiple_of(4))?;
        let hits = match query {
            Query::Closest => bytemuck::pod_collect_to_vec(&data[..bytes as usize]),
            Query::Any => occlusion_hits(
                &bytemuck::pod_collect_to_vec(&data[..bytes as usize]),
                n as usize,
            ),
        };
        Ok(TimedRun {
            median_ms,
            runs_ms: runs,
            source,
            rays: n,
            hits,
        })
    }
}

/// Times one dispatch as [`Tracer::trace_timed`] does: `encode(encoder, timed, timestamps)`
/// records it (`timed`: a timed repeat, whose output is read; `timestamps`: the query set
/// to write at the pass's start and end, when the device has them), run `warmup` times and
/// for at least [`WARMUP_MIN`], then `repeats` times. Returns every repeat's milliseconds,
/// their median and where the times came from.
pub(crate) fn time_dispatch(
    ctx: &GpuContext,
    warmup: u32,
    repeats: u32,
    mut encode: impl FnMut(&mut wgpu::CommandEncoder, bool, Option<&wgpu::QuerySet>) -> Result<()>,
) -> Result<(Vec<f64>, f64, TimingSource)> {
    let repeats = repeats.max(1);
    let device = &ctx.device;
    let ts = ctx.has_timestamps();
    let (query_set, resolve) = if ts {
        let qs = device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("raypack timing"),
            ty: wgpu::QueryType::Timestamp,
            count: 2,
        });
        let rb = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("raypack timing resolve"),
            size: 16,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        (Some(qs), Some(rb))
    } else {
        (None, None)
    };
    let period_ns = f64::from(ctx.queue.get_timestamp_period());
    let mut runs = Vec::with_capacity(repeats as usize);
    // Warm up for at least `warmup` runs and WARMUP_MIN of wall time: a GPU idling between
    // short dispatches sits at a low clock (seen: 375 MHz of 1,980 on the H100), and a
    // sub-millisecond kernel timed right after a pause measures the clock ramp.
    let warm_start = Instant::now();
    let mut warm = 0u32;
    while warm < warmup || (warm < MAX_WARMUP_RUNS && warm_start.elapsed() < WARMUP_MIN) {
        let mut enc = device.create_command_encoder(&Default::default());
        encode(&mut enc, false, None)?;
        ctx.submit(enc.finish())?;
        ctx.wait()?;
        warm += 1;
    }
    for _ in 0..repeats {
        let mut enc = device.create_command_encoder(&Default::default());
        encode(&mut enc, true, query_set.as_ref())?;
        if let (Some(qs), Some(rb)) = (&query_set, &resolve) {
            enc.resolve_query_set(qs, 0..2, rb, 0);
        }
        let t0 = Instant::now();
        ctx.submit(enc.finish())?;
        ctx.wait()?;
        let wall_ms = t0.elapsed().as_secs_f64() * 1e3;
        let ms = match &resolve {
            Some(rb) => {
                let t: Vec<u64> = bytemuck::pod_collect_to_vec(&ctx.read_buffer(rb, 16)?);
                t[1].saturating_sub(t[0]) as f64 * period_ns / 1e6
            }
            None => wall_ms,
        };
        runs.push(ms);
    }
    let mut sorted = runs.clone();
    sorted.sort_by(f64::total_cmp);
    let median_ms = if sorted.len() % 2 == 1 {
        sorted[sorted.len() / 2]
    } else {
        0.5 * (sorted[sorted.len() / 2 - 1] + sorted[sorted.len() / 2])
    };
    let source = if ts {
        TimingSource::Timestamps
    } else {
        TimingSource::WallClock
    };
    Ok((runs, median_ms, source))
}

/// The first `count` bits of an occlusion bitset as the timed runs report them
/// ([`occlusion_as_hits`]).
pub(crate) fn occlusion_hits(words: &[u32], count: usize) -> Vec<Hit> {
    occlusion_as_hits(crate::accel::occlusion_bools(words, count))
}

/// Occlusion answers as a [`TimedRun`] holds them: a hit with `t = 0` per occluded ray,
/// [`Hit::MISS`] otherwise.
pub fn occlusion_as_hits(occluded: impl IntoIterator<Item = bool>) -> Vec<Hit> {
    occluded
        .into_iter()
        .map(|b| {
            if b {
                Hit {
                    t: 0.0,
                    prim: 0,
                    u: 0.0,
                    v: 0.0,
                }
            } else {
                Hit::MISS
            }
        })
        .collect()
}
