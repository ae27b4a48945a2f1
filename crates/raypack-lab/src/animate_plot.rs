//! The dynamic-scene chart's panels: SAH cost and frame time over frames, one line per update
//! policy, drawn by [`crate::plot`].

use raypack::animate::{FrameTiming, StageFn};
use raypack_bvh::refit::UpdateKind;

use crate::plot::{Mark, Panel, Series};

/// The dynamic-scene plot: SAH cost over frames (with the frames the `auto` run rebuilt
/// marked) and frame time over frames, one line per run. `runs` = (label, frames); a run
/// labelled starting with `auto` gets its rebuilds marked. The time axis is logarithmic when
/// the slowest frame is more than 10× the fastest. `title` heads both panels.
pub fn comparison_panels(title: &str, runs: &[(String, &[FrameTiming])]) -> Vec<Panel> {
    let line = |label: &str, frames: &[FrameTiming], y: StageFn| {
        Series::new(
            label,
            frames.iter().map(|f| (f.frame as f64, y(f))).collect(),
            Mark::Line,
        )
    };
    let mut sah = Panel {
        title: format!("{title}: SAH cost over frames"),
        x_label: "frame".into(),
        y_label: "SAH cost (C_trav = C_isect = 1)".into(),
        ..Default::default()
    };
    let mut time = Panel {
        title: format!("{title}: frame time over frames"),
        x_label: "frame".into(),
        y_label: "ms per frame".into(),
        ..Default::default()
    };
    for (label, frames) in runs {
        sah.series
            .push(line(label, frames, |f| f64::from(f.sah_cost)));
        time.series.push(line(label, frames, FrameTiming::total_ms));
    }
    for (label, frames) in runs.iter().filter(|(l, _)| l.starts_with("auto")) {
        let rebuilt: Vec<(f64, f64)> = frames
            .iter()
            .filter(|f| f.kind == UpdateKind::Rebuilt)
            .map(|f| (f.frame as f64, f64::from(f.sah_cost)))
            .collect();
        if !rebuilt.is_empty() {
            sah.series.push(Series::new(
                format!("{label}: rebuilt frames"),
                rebuilt,
                Mark::Points,
            ));
        }
    }
    let times = runs
        .iter()
        .flat_map(|(_, f)| f.iter().map(FrameTiming::total_ms))
        .filter(|t| t.is_finite() && *t > 0.0);
    let (lo, hi) = times.fold((f64::INFINITY, 0.0f64), |(lo, hi), t| {
        (lo.min(t), hi.max(t))
    });
    time.log_y = hi > 10.0 * lo;
    vec![sah, time]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(i: usize, sah: f32, kind: UpdateKind, total_ms: f64) -> FrameTiming {
        FrameTiming {
            frame: i,
            time_s: i as f32 / 30.0,
            sample_ms: 0.0,
            update_bvh_ms: total_ms,
            upload_ms: 0.0,
            trace_shade_ms: 0.0,
            write_ms: 0.0,
            kind,
            sah_cost: sah,
            gpu_recreated: false,
        }
    }

    #[test]
    fn panels_of_three_runs() {
        use UpdateKind::{Rebuilt, Refit};
        let refit = [frame(0, 10.0, Refit, 2.0), frame(1, 13.0, Refit, 4.0)];
        let rebuild = [frame(0, 10.0, Rebuilt, 10.0), frame(1, 10.0, Rebuilt, 12.0)];
        let auto = [frame(0, 10.0, Refit, 2.0), frame(1, 10.0, Rebuilt, 12.0)];
        let runs: Vec<(String, &[FrameTiming])> = vec![
            ("refit".into(), &refit[..]),
            ("rebuild".into(), &rebuild[..]),
            ("auto:0.2".into(), &auto[..]),
        ];
        let panels = comparison_panels("t", &runs);
        assert_eq!(panels.len(), 2);
        // Three lines plus the auto run's rebuilt frame on the SAH panel.
        assert_eq!(panels[0].series.len(), 4);
        assert_eq!(panels[0].series[3].points, [(1.0, 10.0)]);
        assert_eq!(panels[1].series[1].points, [(0.0, 10.0), (1.0, 12.0)]);
        // 2 ms to 12 ms: within 10x, a linear time axis.
        assert!(!panels[1].log_y);
    }
}
