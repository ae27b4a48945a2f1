//! `raypack bench`'s report: its rows, as JSON or a table on stdout, and a line on stderr for
//! each result past its precision's tolerance.

use anyhow::Result;
use serde::Serialize;

use crate::bench_stats;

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
    pub kernel: String,
    pub ray_type: String,
    pub rays: u64,
    pub mrays_per_s: f64,
    pub gpu_ms: f64,
    pub runs_ms: Vec<f64>,
    pub hits: u64,
    pub sum_t: f64,
    /// Rays whose GPU answer is a mismatch (not a tie) against the CPU reference.
    pub mismatches_vs_cpu: usize,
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
    pub device: String,
    pub driver: String,
    pub date: String,
    pub command: String,
    pub scene: String,
    pub triangles: usize,
    pub width: u32,
    pub height: u32,
    pub build_ms: f64,
    pub gpu_bytes: u64,
    pub bytes_per_triangle: f64,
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
            report.scene,
            report.triangles,
            report.width,
            report.height,
            report.device,
            report.timing
        );
        println!(
            "{:<22} {:<8} {:>9} {:>11} {:>9} {:>9} {:>14} {:>6}",
            "kernel", "rays", "count", "Mrays/s", "ms", "hits", "sum t", "bad"
        );
        for r in &report.results {
            println!(
                "{:<22} {:<8} {:>9} {:>11.1} {:>9.3} {:>9} {:>14.3} {:>6}",
                r.kernel,
                r.ray_type,
                r.rays,
                r.mrays_per_s,
                r.gpu_ms,
                r.hits,
                r.sum_t,
                r.mismatches_vs_cpu
            );
            if let (Some(w), Some(c)) = (&r.work, &r.cpu_work) {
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
        for r in report.results.iter().filter(|r| !r.pass) {
            eprintln!(
                "{} / {}: {} of {} rays differ from the CPU reference (rate {:.2e} > {}, \
                 the tolerance of {})",
                r.kernel,
                r.ray_type,
                r.mismatches_vs_cpu,
                r.rays,
                r.mismatch_rate,
                report.max_mismatch_rate,
                report.precision
            );
        }
    }
    Ok(())
}
