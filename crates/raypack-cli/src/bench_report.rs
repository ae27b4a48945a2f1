//! `raypack bench`'s report: its rows, as JSON or a table on stdout, and a line on stderr for
//! each result past its precision's tolerance.

use anyhow::Result;
use raypack::bvh::compare::compare_hits;
use raypack::bvh::{Hit, Ray};
use raypack::gpu::{GpuContext, Query, TimedRun};
use serde::Serialize;

use crate::bench_cmd::stats;
use crate::bench_stats;
use crate::bvh_cmd::today;

/// Where, when, how and on what a report was made: the first fields of every `raypack bench`
/// report.
#[derive(Serialize, Debug)]
pub struct ReportHead {
    pub device: String,
    pub driver: String,
    pub date: String,
    pub command: String,
    pub scene: String,
}

impl ReportHead {
    /// Today's run of this process's command on `ctx`'s adapter.
    pub fn new(ctx: &GpuContext, scene: &str) -> Self {
        let info = ctx.info();
        Self {
            device: info.name.clone(),
            driver: format!("{} {}", info.driver, info.driver_info),
            date: today(),
            command: std::env::args().collect::<Vec<_>>().join(" "),
            scene: scene.into(),
        }
    }
}

/// One kernel's timed rays of one type and their answers.
#[derive(Serialize, Debug)]
pub struct RayRun {
    pub kernel: String,
    pub ray_type: String,
    pub rays: u64,
    pub mrays_per_s: f64,
    pub gpu_ms: f64,
    pub runs_ms: Vec<f64>,
    pub hits: u64,
    /// The sum of the closest hits' `t` (0 for occlusion rays).
    pub sum_t: f64,
    /// Rays whose answer differs from the CPU reference beyond the comparison's rule.
    pub mismatches_vs_cpu: usize,
}

impl RayRun {
    /// The row of `run` (rays of `query`), `mismatches` of them against the reference.
    pub fn of(
        kernel: &str,
        ray_type: &str,
        query: Query,
        run: &TimedRun,
        mismatches: usize,
    ) -> Self {
        let (hits, sum_t) = stats(&run.hits);
        Self {
            kernel: kernel.into(),
            ray_type: ray_type.into(),
            rays: run.rays,
            mrays_per_s: run.mrays_per_s(),
            gpu_ms: run.median_ms,
            runs_ms: run.runs_ms.clone(),
            hits,
            sum_t: if query == Query::Closest { sum_t } else { 0.0 },
            mismatches_vs_cpu: mismatches,
        }
    }

    /// The table's columns from `rays` to `bad` (the ray type, the count, Mrays/s, ms, hits,
    /// sum t, mismatches).
    pub fn cells(&self) -> String {
        format!(
            "{:<8} {:>9} {:>11.1} {:>9.3} {:>9} {:>14.3} {:>6}",
            self.ray_type,
            self.rays,
            self.mrays_per_s,
            self.gpu_ms,
            self.hits,
            self.sum_t,
            self.mismatches_vs_cpu
        )
    }

    /// `mismatches_vs_cpu / rays`.
    pub fn mismatch_rate(&self) -> f64 {
        self.mismatches_vs_cpu as f64 / self.rays.max(1) as f64
    }
}

/// Rays of `query` whose `hits` are mismatches against `reference`: closest hits by
/// [`compare_hits`] (ties allowed), occlusion by hit or miss.
pub fn mismatches(
    query: Query,
    rays: &[Ray],
    hits: &[Hit],
    reference: &[Hit],
    tris: &[[glam::Vec3; 3]],
) -> usize {
    match query {
        Query::Closest => compare_hits(rays, hits, reference, tris).mismatches,
        Query::Any => hits
            .iter()
            .zip(reference)
            .filter(|(a, b)| a.is_hit() != b.is_hit())
            .count(),
    }
}

/// One row of `--frames`.
#[derive(Serialize, Debug)]
pub struct FrameResult {
    pub kernel: String,
    /// `primary` (eye-light) or `shaded` (Lambert + one shadow ray per pixel).
    pub shading: String,
    pub fps_gpu: Option<f64>,
    pub gpu_ms: Option<f64>,
    pub wall_ms: f64,
    pub fps_wall: f64,
    /// Share of pixels whose primary ray hits (camera framing check).
    pub hit_fraction: f64,
}

#[derive(Serialize, Debug)]
pub struct BenchResult {
    /// Its mismatches: GPU answers that are mismatches (not ties) against the CPU reference.
    #[serde(flatten)]
    pub run: RayRun,
    /// `mismatches_vs_cpu / rays`.
    pub mismatch_rate: f64,
    /// The rate within the precision's tolerance (`BenchReport::max_mismatch_rate`).
    pub pass: bool,
    /// `--stats`: this kernel's per-ray work, and the CPU reference's on the same rays.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub work: Option<bench_stats::RayWork>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_work: Option<bench_stats::RayWork>,
    /// `--stats`: rays whose GPU counts differ from the CPU reference's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub work_differs: Option<usize>,
}

#[derive(Serialize, Debug)]
pub struct Baseline {
    pub name: String,
    pub threads: usize,
    pub rays: u64,
    pub mrays_per_s: f64,
    pub build_ms: f64,
}

#[derive(Serialize, Debug)]
pub struct BenchReport {
    #[serde(flatten)]
    pub head: ReportHead,
    pub triangles: usize,
    pub width: u32,
    pub height: u32,
    pub build_ms: f64,
    /// GPU bytes of the binary layout the other kernels read (48-byte or indexed triangles).
    pub gpu_bytes: u64,
    pub bytes_per_triangle: f64,
    /// The same for the compressed wide BVH's layout, when a `cwbvh` kernel ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cwbvh_gpu_bytes: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cwbvh_bytes_per_triangle: Option<f64>,
    pub timing: String,
    /// `standard`, `watertight` or `robust`.
    pub precision: String,
    /// The largest mismatch rate of a passing result in this precision.
    pub max_mismatch_rate: f64,
    /// Every result within the tolerance (the exit status is 0 exactly when this holds).
    pub pass: bool,
    pub results: Vec<BenchResult>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub frames: Vec<FrameResult>,
    pub baseline: Option<Baseline>,
}

/// Prints `report` (as JSON with `json`), then each failing result on stderr.
pub fn print(report: &BenchReport, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "{} — {} triangles, {}x{} on {} ({})",
            report.head.scene,
            report.triangles,
            report.width,
            report.height,
            report.head.device,
            report.timing
        );
        println!(
            "{:<22} {:<8} {:>9} {:>11} {:>9} {:>9} {:>14} {:>6}",
            "kernel", "rays", "count", "Mrays/s", "ms", "hits", "sum t", "bad"
        );
        for row in &report.results {
            println!("{:<22} {}", row.run.kernel, row.run.cells());
            if let (Some(w), Some(c)) = (&row.work, &row.cpu_work) {
                println!("    gpu  {}", bench_stats::line(w));
                println!("    cpu  {}", bench_stats::line(c));
            }
        }
        for f in &report.frames {
            println!(
                "frame {:<22} {:<8} {:>9.1} FPS (GPU {:.3} ms, wall {:.3} ms)",
                f.kernel,
                f.shading,
                f.fps_gpu.unwrap_or(f.fps_wall),
                f.gpu_ms.unwrap_or(f.wall_ms),
                f.wall_ms
            );
        }
        if let Some(b) = &report.baseline {
            println!(
                "baseline {}: {} threads, {:.1} Mrays/s (primary)",
                b.name, b.threads, b.mrays_per_s
            );
        }
        println!(
            "status: {} (tolerance: mismatch rate <= {} in {})",
            if report.pass { "pass" } else { "FAIL" },
            report.max_mismatch_rate,
            report.precision
        );
    }
    if !report.pass {
        for row in report.results.iter().filter(|r| !r.pass) {
            let r = &row.run;
            eprintln!(
                "{} / {}: {} of {} rays differ from the CPU reference (rate {:.2e} > {}, \
                 the tolerance of {})",
                r.kernel,
                r.ray_type,
                r.mismatches_vs_cpu,
                r.rays,
                row.mismatch_rate,
                report.max_mismatch_rate,
                report.precision
            );
        }
    }
    Ok(())
}
