//! Per-ray work counters on the GPU: the counting variant of the tracer's kernel (its
//! `/*stat …*/` markers expanded, see `compose`), run over a batch of rays, with the counters
//! read back next to the answers. What `raypack bench --stats` prints, and, for `single`,
//! equal ray for ray to the CPU's `raypack_bvh::traverse::intersect_per_ray` (a test).

use raypack_bvh::{Hit, Ray, RayStats};

use super::{Source, Tracer};
use crate::{GpuError, GpuScene, Query, Result};

/// The answers of a counted batch: closest hits, or for any-hit queries the occlusion bits.
#[derive(Clone, Debug, PartialEq)]
pub enum CountedAnswers {
    Hits(Vec<Hit>),
    /// Bit `i % 32` of word `i / 32`: ray `i` is occluded.
    Occluded(Vec<u32>),
}

impl Tracer {
    /// Traces `rays` with the counting variant of this tracer's kernel: the answers (as
    /// [`Tracer::intersect`] / [`Tracer::occluded`] give them) and each ray's counters. For the
    /// packet kernels a ray's nodes are those its packet entered, its boxes and triangles the
    /// tests its own lane ran; the packet kernel's shared stack is not counted (depth 0).
    pub fn trace_counted(
        &self,
        scene: &GpuScene,
        rays: &[Ray],
        query: Query,
    ) -> Result<(CountedAnswers, Vec<RayStats>)> {
        if rays.is_empty() {
            let none = match query {
                Query::Closest => CountedAnswers::Hits(Vec::new()),
                Query::Any => CountedAnswers::Occluded(Vec::new()),
            };
            return Ok((none, Vec::new()));
        }
        if rays.len() as u64 > self.max_batch() {
            return Err(GpuError::InvalidConfig {
                reason: format!(
                    "{} rays exceed one counted batch ({} on this adapter)",
                    rays.len(),
                    self.max_batch()
                ),
            });
        }
        let count = rays.len() as u32;
        let out_bytes = match query {
            Query::Closest => u64::from(count) * size_of::<Hit>() as u64,
            Query::Any => u64::from(count).div_ceil(32) * 4,
        };
        let stats_bytes = u64::from(count) * size_of::<RayStats>() as u64;
        let rays_buf = self.upload_rays(rays)?;
        let out = self.output_buffer(out_bytes)?;
        let stats = self.output_buffer(stats_bytes)?;
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        let source = Source::Rays {
            buffer: &rays_buf,
            count,
        };
        self.encode(scene, query, &source, &out, &mut enc, None, Some(&stats))?;
        self.ctx.submit(enc.finish())?;
        self.check_status(scene)?;
        let bytes = self.ctx.read_buffer(&out, out_bytes)?;
        let answers = match query {
            Query::Closest => CountedAnswers::Hits(bytemuck::pod_collect_to_vec(&bytes)),
            Query::Any => CountedAnswers::Occluded(bytemuck::pod_collect_to_vec(&bytes)),
        };
        let per_ray = bytemuck::pod_collect_to_vec(&self.ctx.read_buffer(&stats, stats_bytes)?);
        Ok((answers, per_ray))
    }
}
