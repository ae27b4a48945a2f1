//! Summaries of an animation run: mean and median per stage, and the refit / rebuild / auto
//! comparison of the dynamic-scene table.

use raypack_bvh::refit::UpdateKind;

use super::FrameTiming;
use crate::stats::median;

/// Mean and median of one stage over the frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StageSummary {
    pub mean_ms: f64,
    pub median_ms: f64,
}

impl StageSummary {
    /// Summary of `values` (NaN for an empty list).
    pub fn of(values: impl IntoIterator<Item = f64>) -> Self {
        let mut v: Vec<f64> = values.into_iter().collect();
        // Summed in sorted order, so the mean does not depend on the frames' order.
        v.sort_by(f64::total_cmp);
        Self {
            mean_ms: v.iter().sum::<f64>() / v.len() as f64,
            median_ms: median(v),
        }
    }
}

/// Reads one stage's milliseconds from a [`FrameTiming`].
pub type StageFn = fn(&FrameTiming) -> f64;

/// The stages of [`FrameTiming`] by name, in order, with a function reading each.
pub const STAGES: [(&str, StageFn); 6] = [
    ("sample", |f| f.sample_ms),
    ("update_bvh", |f| f.update_bvh_ms),
    ("upload", |f| f.upload_ms),
    ("trace_shade", |f| f.trace_shade_ms),
    ("write", |f| f.write_ms),
    ("total", FrameTiming::total_ms),
];

/// Per-stage summaries of a run, in the order of [`STAGES`].
pub fn summarize(frames: &[FrameTiming]) -> Vec<(&'static str, StageSummary)> {
    STAGES
        .iter()
        .map(|(name, f)| (*name, StageSummary::of(frames.iter().map(f))))
        .collect()
}

/// Refit vs rebuild vs auto on the same frames: the numbers of the dynamic-scene table.
#[derive(Clone, Debug, PartialEq)]
pub struct UpdateComparison {
    /// Mean [`FrameTiming::total_ms`] of the refit, rebuild and auto runs.
    pub mean_frame_ms: [f64; 3],
    /// Mean [`FrameTiming::update_bvh_ms`] of the three runs.
    pub mean_update_ms: [f64; 3],
    /// Largest SAH excess of the refitted tree over the rebuilt one at the same frame, in %
    /// (`max_i (refit_i / rebuild_i - 1) · 100`).
    pub sah_drift_max_pct: f64,
    /// Mean of that excess over the frames, in %.
    pub sah_drift_mean_pct: f64,
    /// Frames the auto policy rebuilt.
    pub auto_rebuilds: usize,
}

/// Per-frame SAH excess of `refit` over `rebuild` in % (frames paired by index; the shorter
/// run sets the length).
pub fn sah_drift_pct(refit: &[FrameTiming], rebuild: &[FrameTiming]) -> Vec<f64> {
    refit
        .iter()
        .zip(rebuild)
        .map(|(a, b)| (f64::from(a.sah_cost) / f64::from(b.sah_cost) - 1.0) * 100.0)
        .collect()
}

impl UpdateComparison {
    /// The comparison of three runs of the same frames.
    pub fn of(refit: &[FrameTiming], rebuild: &[FrameTiming], auto: &[FrameTiming]) -> Self {
        let mean = |v: &[FrameTiming], f: StageFn| StageSummary::of(v.iter().map(f)).mean_ms;
        let runs = [refit, rebuild, auto];
        let drift = sah_drift_pct(refit, rebuild);
        Self {
            mean_frame_ms: runs.map(|r| mean(r, FrameTiming::total_ms)),
            mean_update_ms: runs.map(|r| mean(r, |f| f.update_bvh_ms)),
            sah_drift_max_pct: drift.iter().copied().fold(f64::NAN, f64::max),
            sah_drift_mean_pct: StageSummary::of(drift).mean_ms,
            auto_rebuilds: auto
                .iter()
                .filter(|f| f.kind == UpdateKind::Rebuilt)
                .count(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(i: usize, sah: f32, kind: UpdateKind, update_ms: f64) -> FrameTiming {
        FrameTiming {
            frame: i,
            time_s: i as f32 / 30.0,
            sample_ms: 1.0,
            update_bvh_ms: update_ms,
            upload_ms: 0.0,
            trace_shade_ms: 0.0,
            write_ms: 0.0,
            kind,
            sah_cost: sah,
            gpu_recreated: false,
        }
    }

    #[test]
    fn comparison_of_three_runs() {
        use UpdateKind::{Rebuilt, Refit};
        let refit = [frame(0, 10.0, Refit, 1.0), frame(1, 13.0, Refit, 3.0)];
        let rebuild = [frame(0, 10.0, Rebuilt, 9.0), frame(1, 10.0, Rebuilt, 11.0)];
        let auto = [frame(0, 10.0, Refit, 1.0), frame(1, 10.0, Rebuilt, 11.0)];
        let c = UpdateComparison::of(&refit, &rebuild, &auto);
        let d = sah_drift_pct(&refit, &rebuild);
        assert!(
            d.len() == 2 && d[0] == 0.0 && (d[1] - 30.0).abs() < 1e-9,
            "{d:?}"
        );
        assert!((c.sah_drift_max_pct - 30.0).abs() < 1e-4);
        assert!((c.sah_drift_mean_pct - 15.0).abs() < 1e-4);
        assert_eq!(c.mean_update_ms, [2.0, 10.0, 6.0]);
        assert_eq!(c.mean_frame_ms, [3.0, 11.0, 7.0]);
        assert_eq!(c.auto_rebuilds, 1);
    }
}
