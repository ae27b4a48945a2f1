//! GPU timing of an [`InstancedAccel`]'s queries, as [`Tracer::trace_timed`](crate::Tracer)
//! times the single-level kernels (the same warm-up, timed repeats and median,
//! `tracer::timing::time_dispatch`), with the answers of the last repeat.

use raypack_bvh::{Hit, Ray};

use crate::instanced_dispatch::InstancedIo;
use crate::tracer::{occlusion_hits, time_dispatch};
use crate::{GpuError, InstancedAccel, Query, Result, TimedRun};

impl InstancedAccel {
    /// GPU time of tracing `rays` (`warmup` untimed runs, then `repeats` timed ones): the run
    /// (its hits are the closest hits, or for [`Query::Any`] a hit with `t = 0` per occluded
    /// ray) and the instance of each closest hit (empty for [`Query::Any`]). The rays must fit
    /// one dispatch.
    pub fn trace_timed(
        &self,
        query: Query,
        rays: &[Ray],
        warmup: u32,
        repeats: u32,
    ) -> Result<(TimedRun, Vec<u32>)> {
        let g = self.gpu("trace_timed")?;
        let n = rays.len() as u64;
        if rays.len() > g.batch() {
            return Err(GpuError::InvalidConfig {
                reason: format!(
                    "{n} rays exceed one dispatch ({}); time smaller batches",
                    g.batch()
                ),
            });
        }
        g.take_pending();
        let rb = g.buffer("raypack rays", 0, Some(bytemuck::cast_slice(rays)));
        let bytes = match query {
            Query::Closest => n * 16,
            Query::Any => n.div_ceil(32) * 4,
        };
        let out = g.buffer("raypack timed output", bytes, None);
        let ib = g.buffer("raypack instances", n * 4, None);
        let (runs, median_ms, source) =
            time_dispatch(&g.ctx, warmup, repeats, |enc, timed, qs| {
                let io = match query {
                    Query::Closest => InstancedIo::closest(&rb, &out, &ib, n as u32),
                    Query::Any => {
                        if timed {
                            enc.clear_buffer(&out, 0, None);
                        }
                        InstancedIo::any(&rb, &out, n as u32)
                    }
                };
                g.encode(io, enc, qs)
            })?;
        g.finish()?;
        let data = g.ctx.read_buffer(&out, bytes.next_multiple_of(4).max(4))?;
        let (hits, instances): (Vec<Hit>, Vec<u32>) = match query {
            Query::Closest => (
                bytemuck::pod_collect_to_vec(&data[..bytes as usize]),
                bytemuck::pod_collect_to_vec(&g.ctx.read_buffer(&ib, (n * 4).max(4))?)
                    .into_iter()
                    .take(rays.len())
                    .collect(),
            ),
            Query::Any => {
                let words: Vec<u32> = bytemuck::pod_collect_to_vec(&data[..bytes as usize]);
                (occlusion_hits(&words, rays.len()), Vec::new())
            }
        };
        Ok((
            TimedRun {
                median_ms,
                runs_ms: runs,
                source,
                rays: n,
                hits,
            },
            instances,
        ))
    }
}
