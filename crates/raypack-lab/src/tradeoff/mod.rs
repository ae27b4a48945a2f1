//! Speed ↔ accuracy: one knob at a time around the defaults.
//!
//! [`run`] builds and traces the same rays under each [`Variant`] and measures, per row:
//! build time, throughput, SAH cost, the hit mismatch rate against the double-precision
//! reference ([`raypack_bvh::reference64`]), the share of rays whose `t` differs from the f64
//! `t` by more than [`T_REL_DIFF`] relative, and an image error. [`write_report`] writes
//! `tradeoff.md`, `tradeoff.png` and `tradeoff.json`.
//!
//! # Rays
//! Camera rays of a `width × height` image, plus [`TradeoffOptions::secondary_rays`]
//! cosine-distributed diffuse rays (closest hit, unbounded) from the f64 reference's primary
//! hit points, pushed off the surface by the integer-ULP method of Wächter & Binder
//! (*Ray Tracing Gems* ch. 6) — incoherent rays that start on a surface, where precision
//! matters most. Every variant traces the identical ray set, so the errors are comparable.
//!
//! # Error measures
//! - **mismatch rate**: rays classified *mismatch* by [`raypack_bvh::compare::classify`] —
//!   the classification `raypack verify` uses: ties (same `t`, another triangle at a shared
//!   edge; or a hit within `1e-5` barycentric of an edge against a miss) are not mismatches.
//! - **t > 1e-6 rel**: rays where exactly one side hits, or both hit with
//!   `|t − t₆₄| > 1e-6 · t₆₄`. Stricter than the mismatch test's `1e-5` with its ulp floor:
//!   it shows the plain f32 rounding of `t`, which differs between triangle tests.
//! - **image RMSE**: for the tracing knobs, the RMSE (linear units, all channels) of the
//!   eye-light image shaded from the variant's primary hits against the same image shaded from
//!   the f64 hits — it sees only primary-hit differences. For the samples-per-pixel knob, the
//!   RMSE of an ambient-occlusion render with *n* spp against a
//!   [`TradeoffOptions::reference_spp`] render (the same tracer; Monte-Carlo noise).
//!
//! Knobs that select nothing the active backend runs (GPU kernels and wgpu bounds checks on
//! the CPU backend) still get their row, measured with the CPU traversal and marked
//! `applies = false`; they are left out of the plot and the Pareto front.
//!
//! # Pareto front
//! Among the rows that apply, a row is on the front when no other row is at least as fast
//! *and* at most as wrong, with one of the two strictly better ([`pareto_front`]): speed is
//! Mrays/s, error is the mismatch rate (the spp rows: AO image RMSE, a front of their own).
//!
//! # Path tracing
//! [`run_path`] trades the path tracer's samples per pixel and bounce limit against RMSE to a
//! high-spp reference, and time per frame ([`write_path_report`]: `tradeoff_path.*`).

mod head;
mod path;
mod report;
mod run;
mod variants;

use raypack_bvh::build::BuildConfig;
use raypack_gpu::{GpuContext, TraceConfig};
use serde::Serialize;

pub use head::RunHead;
pub use path::{
    PathRow, PathTradeOptions, PathTradeReport, path_markdown, path_panel, run_path,
    write_path_report,
};
pub use report::{ReportFiles, markdown, plot_panels, prepare_dir, write_report};
pub use run::run;
pub use variants::{kernels, precision_modes, variants};

/// The relative `t` threshold of the "t > 1e-6 rel" column.
pub const T_REL_DIFF: f64 = 1e-6;

/// Where an AO image RMSE of zero (or below this) sits on the plot's log axis (a flat,
/// unoccluded scene renders the same at every spp).
pub const RMSE_FLOOR: f64 = 1e-6;

/// Sizes of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct TradeoffOptions {
    /// Camera image (primary rays, the eye-light and AO images).
    pub width: u32,
    pub height: u32,
    /// Diffuse rays from primary hit points (cycling over the hit pixels).
    pub secondary_rays: usize,
    /// Samples per pixel of the spp knob's AO renders.
    pub spp: Vec<u32>,
    /// Samples per pixel of the AO reference image.
    pub reference_spp: u32,
    /// Untimed runs before the timed ones.
    pub warmup: u32,
    /// Timed runs; the median is reported.
    pub repeats: u32,
    /// Builds timed per BVH; the median is reported.
    pub build_repeats: u32,
}

impl Default for TradeoffOptions {
    /// 512×512 camera rays, 262,144 diffuse rays, spp 1…16 against 256.
    fn default() -> Self {
        Self {
            width: 512,
            height: 512,
            secondary_rays: 262_144,
            spp: vec![1, 2, 4, 8, 16],
            reference_spp: 256,
            warmup: 1,
            repeats: 5,
            build_repeats: 3,
        }
    }
}

impl TradeoffOptions {
    /// Tiny sizes for tests: 48×48 camera rays, 2,048 diffuse rays, spp 1…16 against 64,
    /// one warm-up and one timed run.
    pub fn quick() -> Self {
        Self {
            width: 48,
            height: 48,
            secondary_rays: 2048,
            spp: vec![1, 2, 4, 8, 16],
            reference_spp: 64,
            // One warm-up: the first dispatch of a new pipeline includes the driver's compile.
            warmup: 1,
            repeats: 1,
            build_repeats: 1,
        }
    }
}

/// Which backend traces.
#[derive(Clone, Copy, Debug)]
pub enum Backend<'a> {
    /// The CPU reference traversal on all cores of the ambient rayon pool.
    Cpu,
    /// The GPU kernels of this context.
    Gpu(&'a GpuContext),
}

/// What a variant changes, beyond the BVH build and the tracer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Measure {
    /// Trace the ray set, compare with the f64 reference.
    Hits,
    /// Render ambient occlusion with this many samples per pixel, compare with the reference.
    AoSpp(u32),
}

/// One configuration to measure.
#[derive(Clone, Debug)]
pub struct Variant {
    /// The knob varied (`builder`, `bins`, …, or `combination`).
    pub knob: &'static str,
    /// Its value, as shown.
    pub value: String,
    pub build: BuildConfig,
    /// GPU tracer settings; the CPU backend uses only `trace.options`.
    pub trace: TraceConfig,
    /// False when the knob selects nothing the backend runs (the row is measured with the
    /// backend's one tracer and kept out of the plot).
    pub applies: bool,
    pub measure: Measure,
    pub note: String,
}

/// One measured row.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub knob: String,
    pub value: String,
    /// `gpu` or `cpu`.
    pub backend: String,
    pub applies: bool,
    pub build_ms: f64,
    pub mrays_per_s: f64,
    /// Rays traced per timed run.
    pub rays: u64,
    pub sah_cost: f64,
    /// Mismatches / rays (tracing knobs only).
    pub mismatch_rate: Option<f64>,
    pub mismatches: Option<usize>,
    pub ties: Option<usize>,
    /// Share of rays with a hit/miss disagreement or `|Δt| > 1e-6·t` (tracing knobs only).
    pub t_diff_rate: Option<f64>,
    pub rmse: f64,
    /// What the RMSE compares.
    pub rmse_vs: String,
    pub pareto: bool,
    /// Rows with the same configuration share one measurement (this index, in row order of
    /// first appearance), judged once for the Pareto front.
    pub measurement: usize,
    pub note: String,
}

/// A finished run.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// The scene, where and how throughput was timed, the camera image's size.
    #[serde(flatten)]
    pub head: RunHead,
    pub primary_rays: usize,
    pub secondary_rays: usize,
    pub reference_spp: u32,
    /// Where zero-error rows sit on the plot's log axis: half of one mismatch in the ray set.
    pub zero_error_floor: f64,
    pub rows: Vec<Row>,
}

/// Progress: `(done, total, what is being measured now)`.
pub type Progress<'a> = &'a mut dyn FnMut(usize, usize, &str);

/// Indices of the non-dominated points among `(speed, error)` pairs: higher speed and lower
/// error are better; NaN points are never on the front. Equal points are all kept.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let ok = |p: &(f64, f64)| !(p.0.is_nan() || p.1.is_nan());
    (0..points.len())
        .filter(|&i| {
            let a = points[i];
            ok(&a)
                && !points
                    .iter()
                    .any(|b| ok(b) && b.0 >= a.0 && b.1 <= a.1 && (b.0 > a.0 || b.1 < a.1))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pareto_front_keeps_only_non_dominated_points() {
        let pts = [
            (10.0, 0.1), // 0: fast, wrong
            (5.0, 0.0),  // 1: slow, exact
            (4.0, 0.0),  // 2: dominated by 1
            (10.0, 0.2), // 3: dominated by 0
            (7.0, 0.05), // 4: on the front
            (f64::NAN, 0.0),
            (5.0, 0.0), // 6: equal to 1, kept
        ];
        assert_eq!(pareto_front(&pts), vec![0, 1, 4, 6]);
        assert!(pareto_front(&[]).is_empty());
    }
}
