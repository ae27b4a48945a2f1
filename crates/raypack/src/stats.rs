//! Small statistics of timed runs, and the per-ray work summary of counted traversals.

use raypack_bvh::RayStats;
use serde::Serialize;

/// The median of `v` (the mean of the two middle values for an even count); NaN when empty.
/// Values are ordered by `f64::total_cmp`.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Per-ray work over a ray set: mean and max node visits, box and triangle tests, stack depth.
#[derive(Serialize, Debug, Clone, Copy, PartialEq)]
pub struct RayWork {
    pub nodes_mean: f64,
    pub nodes_max: u32,
    pub boxes_mean: f64,
    pub tris_mean: f64,
    pub tris_max: u32,
    pub stack_mean: f64,
    pub stack_max: u32,
}

impl RayWork {
    pub fn of(stats: &[RayStats]) -> Self {
        let n = stats.len().max(1) as f64;
        let mean = |f: fn(&RayStats) -> u32| stats.iter().map(|s| f64::from(f(s))).sum::<f64>() / n;
        let max = |f: fn(&RayStats) -> u32| stats.iter().map(f).max().unwrap_or(0);
        Self {
            nodes_mean: mean(|s| s.nodes),
            nodes_max: max(|s| s.nodes),
            boxes_mean: mean(|s| s.boxes),
            tris_mean: mean(|s| s.tris),
            tris_max: max(|s| s.tris),
            stack_mean: mean(|s| s.max_stack),
            stack_max: max(|s| s.max_stack),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::median;

    #[test]
    fn median_of_odd_even_and_empty() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(vec![7.0]), 7.0);
        assert!(median(Vec::new()).is_nan());
    }
}
