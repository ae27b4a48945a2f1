//! The path tracer's trade: samples per pixel and the bounce limit against the image error.
//!
//! Each row renders the scene path-traced with one knob changed — `spp` (at the reference's
//! bounce limit) or `max_bounces` (at [`PathTradeOptions::bounce_spp`]) — and measures the time
//! per frame and the RMSE (linear units, all channels) against a
//! [`PathTradeOptions::reference_spp`] render at the reference's bounce limit with another
//! seed. Fewer samples cost noise (RMSE ∝ 1/√spp); fewer bounces cost bias (missing light).
//! The reference's own noise is a floor under every row.

use std::path::{Path, PathBuf};
use std::time::Instant;

use raypack::gpu_render::GpuRenderer;
use raypack::path::PathOptions;
use raypack::render::{Prepared, RenderOptions, Shading};
use raypack_gpu::{Kernel, TraceOptions};
use serde::Serialize;

use super::Backend;
use super::head::{RunHead, Timing};
use super::report::{ReportFiles, write_files};
use crate::Error;
use crate::plot::{Mark, Panel, Series};

/// Sizes of a path-tracing trade run.
#[derive(Clone, Debug, PartialEq)]
pub struct PathTradeOptions {
    pub width: u32,
    pub height: u32,
    /// The spp rows.
    pub spp: Vec<u32>,
    /// The max-bounces rows.
    pub bounces: Vec<u32>,
    /// Samples per pixel of the max-bounces rows.
    pub bounce_spp: u32,
    /// Samples per pixel of the reference.
    pub reference_spp: u32,
    /// Bounce limit of the reference and of the spp rows.
    pub reference_bounces: u32,
    /// Timed frames per row; the median is reported.
    pub repeats: u32,
}

impl Default for PathTradeOptions {
    /// 128×128, spp 1…64 and bounces 0…8 (at 64 spp) against 1024 spp at 16 bounces.
    fn default() -> Self {
        Self {
            width: 128,
            height: 128,
            spp: vec![1, 2, 4, 8, 16, 32, 64],
            bounces: vec![0, 1, 2, 3, 4, 8],
            bounce_spp: 64,
            reference_spp: 1024,
            reference_bounces: 16,
            repeats: 3,
        }
    }
}

impl PathTradeOptions {
    /// Tiny sizes for tests: 24×24, spp 1…16 and bounces 0…4 (at 16 spp) against 128 spp.
    pub fn quick() -> Self {
        Self {
            width: 24,
            height: 24,
            spp: vec![1, 4, 16],
            bounces: vec![0, 1, 4],
            bounce_spp: 16,
            reference_spp: 128,
            reference_bounces: 16,
            repeats: 1,
        }
    }
}

/// One measured row.
#[derive(Clone, Debug, Serialize)]
pub struct PathRow {
    /// `spp` or `max_bounces`.
    pub knob: String,
    pub spp: u32,
    pub max_bounces: u32,
    /// Median time per frame.
    pub ms: f64,
    /// Rays traced per frame (camera, path and shadow rays).
    pub rays: u64,
    pub mrays_per_s: f64,
    /// Against the reference.
    pub rmse: f64,
}

/// A finished run.
#[derive(Clone, Debug, Serialize)]
pub struct PathTradeReport {
    /// The scene, where and how each frame was timed, the image's size.
    #[serde(flatten)]
    pub head: RunHead,
    pub reference_spp: u32,
    pub reference_bounces: u32,
    pub rows: Vec<PathRow>,
}

/// One frame: the image, the rays it traced, and the median time of `repeats` frames.
fn frame(
    p: &Prepared,
    o: &RenderOptions,
    gpu: Option<&GpuRenderer>,
    repeats: u32,
) -> Result<(raypack::Image, u64, f64), Error> {
    match gpu {
        Some(r) => {
            let image = r.render(p, o)?;
            let rays = r.path_rays_traced()?.unwrap_or(0);
            let t = r.time_frames(p, o, 0, repeats)?;
            Ok((image, rays, t.median_gpu_ms.unwrap_or(t.median_wall_ms)))
        }
        None => {
            let mut ms = Vec::new();
            let mut last = None;
            for _ in 0..repeats.max(1) {
                let t0 = Instant::now();
                let out = raypack::path::cpu::render_rows_counted(p, o, 0..o.height, &|_, _| {})?;
                ms.push(t0.elapsed().as_secs_f64() * 1e3);
                last = Some(out);
            }
            let (image, rays) = last.expect("at least one frame");
            Ok((image, rays, raypack::stats::median(ms)))
        }
    }
}

/// Measures the spp and max-bounces rows of `p` on `backend` (the GPU with the `single`
/// kernel); `progress(done, total, what)`.
pub fn run_path(
    p: &Prepared,
    opts: &PathTradeOptions,
    backend: Backend<'_>,
    progress: super::Progress<'_>,
) -> Result<PathTradeReport, Error> {
    if opts.spp.contains(&0) || opts.bounce_spp == 0 || opts.reference_spp == 0 {
        return Err(Error::InvalidOption(
            "samples per pixel must be at least 1".into(),
        ));
    }
    let renderer = match backend {
        Backend::Gpu(ctx) => Some(GpuRenderer::new(
            ctx,
            p,
            Kernel::Single,
            TraceOptions::default(),
        )?),
        Backend::Cpu => None,
    };
    let options = |spp, max_bounces, seed| RenderOptions {
        width: opts.width,
        height: opts.height,
        shading: Shading::Path,
        path: PathOptions {
            spp,
            max_bounces,
            seed,
            ..PathOptions::default()
        },
        ..RenderOptions::default()
    };
    let rows_in: Vec<(&str, u32, u32)> =
        (opts.spp.iter().map(|&s| ("spp", s, opts.reference_bounces)))
            .chain(
                opts.bounces
                    .iter()
                    .map(|&b| ("max_bounces", opts.bounce_spp, b)),
            )
            .collect();
    let total = rows_in.len() + 1;
    progress(0, total, "reference");
    let reference = frame(
        p,
        &options(opts.reference_spp, opts.reference_bounces, 1),
        renderer.as_ref(),
        1,
    )?
    .0;
    let mut rows = Vec::new();
    for (i, (knob, spp, max_bounces)) in rows_in.into_iter().enumerate() {
        progress(
            i + 1,
            total,
            &format!("{knob} {spp} spp, {max_bounces} bounces"),
        );
        let (image, rays, ms) = frame(
            p,
            &options(spp, max_bounces, 0),
            renderer.as_ref(),
            opts.repeats,
        )?;
        rows.push(PathRow {
            knob: knob.into(),
            spp,
            max_bounces,
            ms,
            rays,
            mrays_per_s: rays as f64 / ms / 1e3,
            rmse: image.rmse(&reference).unwrap_or(f64::NAN),
        });
    }
    progress(total, total, "done");
    let timing = Timing {
        timestamps: "GPU timestamps around the frame, median of runs",
        wall: "wall clock, submit to idle, median of runs",
        cpu: "wall clock per frame, median of runs",
    };
    let cpu = format!("CPU path tracer, {} threads", rayon::current_num_threads());
    Ok(PathTradeReport {
        head: RunHead::new(p, backend, (opts.width, opts.height), cpu, &timing),
        reference_spp: opts.reference_spp,
        reference_bounces: opts.reference_bounces,
        rows,
    })
}

/// RMSE against time per frame, log–log: the spp rows as one labelled line, the max-bounces
/// rows as another.
pub fn path_panel(report: &PathTradeReport) -> Panel {
    let series = |knob: &str, label: &str, value: fn(&PathRow) -> String| {
        let rows: Vec<&PathRow> = report.rows.iter().filter(|r| r.knob == knob).collect();
        Series::new(
            label,
            rows.iter().map(|r| (r.ms, r.rmse)).collect(),
            Mark::Labelled(rows.iter().map(|r| value(r)).collect()),
        )
    };
    let line = |knob: &str| {
        Series::new(
            "",
            report
                .rows
                .iter()
                .filter(|r| r.knob == knob)
                .map(|r| (r.ms, r.rmse))
                .collect(),
            Mark::Line,
        )
    };
    let first = |knob: &str| report.rows.iter().find(|r| r.knob == knob);
    let bounce_spp = first("max_bounces").map_or(0, |r| r.spp);
    Panel {
        title: format!(
            "{} {}x{}, {}: RMSE against {} spp at {} bounces",
            report.head.scene,
            report.head.width,
            report.head.height,
            report.head.backend,
            report.reference_spp,
            report.reference_bounces
        ),
        x_label: "ms per frame".into(),
        y_label: "RMSE (linear)".into(),
        log_x: true,
        log_y: true,
        series: vec![
            line("spp"),
            series(
                "spp",
                &format!("spp ({} bounces)", report.reference_bounces),
                |r| format!("{} spp", r.spp),
            ),
            line("max_bounces"),
            series("max_bounces", &format!("bounces ({bounce_spp} spp)"), |r| {
                format!("{} b", r.max_bounces)
            }),
        ],
    }
}

/// The markdown table of a run.
pub fn path_markdown(report: &PathTradeReport) -> String {
    let mut s = format!(
        "# Path tracing: spp and bounces against error — {}\n\n{} triangles, {}x{}, {} ({}; {}). \
         RMSE against {} spp at {} bounces (another seed). {} {}\n\n\
         | knob | spp | max bounces | ms / frame | rays / frame | Mrays/s | RMSE |\n|---|---|---|---|---|---|---|\n",
        report.head.scene,
        report.head.triangles,
        report.head.width,
        report.head.height,
        report.head.backend,
        report.head.device,
        report.head.timing,
        report.reference_spp,
        report.reference_bounces,
        report.head.date,
        report.head.command
    );
    for r in &report.rows {
        s += &format!(
            "| {} | {} | {} | {:.2} | {} | {:.2} | {:.4e} |\n",
            r.knob, r.spp, r.max_bounces, r.ms, r.rays, r.mrays_per_s, r.rmse
        );
    }
    s
}

/// Writes `dir/tradeoff_path.md`, `.png` and `.json`, refusing targets among `inputs`.
pub fn write_path_report(
    report: &PathTradeReport,
    dir: &Path,
    inputs: &[PathBuf],
) -> Result<ReportFiles, Error> {
    let text = path_markdown(report);
    write_files(
        report,
        (dir, "tradeoff_path"),
        inputs,
        &text,
        (&[path_panel(report)], 560),
    )
}
