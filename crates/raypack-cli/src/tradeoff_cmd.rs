//! `raypack tradeoff`: speed against accuracy, one knob at a time around the defaults
//! (the engine is [`raypack_lab::tradeoff`]); writes `tradeoff.md`, `tradeoff.png` and
//! `tradeoff.json` into the output folder; with `--path`, the path tracer's spp and
//! max-bounces rows instead (`tradeoff_path.*`).

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use raypack::gpu::GpuContext;
use raypack::scene::Scene;
use raypack_lab::tradeoff::{self, Backend, ReportFiles, RunHead, TradeoffOptions};

use crate::bvh_cmd::today;
use crate::common::{self, DEFAULT_SCENE};
use crate::render_cmd::Backend as BackendArg;

#[derive(Args, Debug, Clone)]
pub struct TradeoffArgs {
    /// The scene (see `raypack --help`).
    pub scene: Option<String>,
    /// Output folder (created if missing).
    #[arg(short, long, default_value = "report")]
    pub output: PathBuf,
    /// Camera image size WxH or N: the primary rays and the eye-light/AO images
    /// (default 512x512; 48x48 with --quick).
    #[arg(long, value_parser = common::parse_size)]
    pub size: Option<(u32, u32)>,
    /// Diffuse rays from the primary hit points (default 262144; 2048 with --quick).
    #[arg(long)]
    pub rays: Option<usize>,
    /// Samples per pixel of the AO reference image (default 256; 64 with --quick).
    #[arg(long)]
    pub reference_spp: Option<u32>,
    /// Timed runs per row, median reported (default 5; 1 with --quick).
    #[arg(long)]
    pub repeats: Option<u32>,
    /// Tiny sizes, one timed run: for tests and a first look.
    #[arg(long)]
    pub quick: bool,
    /// Where rays are traced: the GPU when an adapter exists, else the CPU (auto).
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    pub backend: BackendArg,
    /// Use the first GPU adapter whose name contains this.
    #[arg(long)]
    pub adapter: Option<String>,
    /// Trade the path tracer's samples per pixel and bounce limit against RMSE to a high-spp
    /// reference, and time per frame, instead of the tracing knobs (default 128x128, spp
    /// 1…64, bounces 0…8 at 64 spp, against 1024 spp at 16 bounces; --size, --reference-spp
    /// and --repeats apply).
    #[arg(long)]
    pub path: bool,
    /// Also print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

impl TradeoffArgs {
    /// Both trade-offs' shared flags over the defaults `(width, height, reference_spp,
    /// repeats)`, checked once: a zero count is a user error.
    fn sizes(
        &self,
        (width, height, spp, repeats): (u32, u32, u32, u32),
    ) -> Result<(u32, u32, u32, u32)> {
        if self.reference_spp == Some(0) {
            bail!("--reference-spp must be at least 1");
        }
        if self.repeats == Some(0) {
            bail!("--repeats must be at least 1");
        }
        let (width, height) = self.size.unwrap_or((width, height));
        Ok((
            width,
            height,
            self.reference_spp.unwrap_or(spp),
            self.repeats.unwrap_or(repeats),
        ))
    }

    /// The scene and its input files, the output folder checked before minutes of measuring.
    fn scene(&self) -> Result<(Scene, Vec<PathBuf>)> {
        let scene = common::load_scene(self.scene.as_deref().unwrap_or(DEFAULT_SCENE))?;
        tradeoff::prepare_dir(&self.output, &scene.source)?;
        let inputs = scene.source.clone();
        Ok((scene, inputs))
    }

    /// The GPU context `--backend` and `--adapter` ask for; `None` for the CPU.
    fn context(&self) -> Result<Option<GpuContext>> {
        common::gpu_context(
            self.backend == BackendArg::Gpu,
            self.backend == BackendArg::Cpu,
            self.adapter.as_deref(),
        )
    }
}

fn backend(ctx: &Option<GpuContext>) -> Backend<'_> {
    match ctx {
        Some(c) => Backend::Gpu(c),
        None => Backend::Cpu,
    }
}

/// Runs `measure` under a progress bar named `name`.
fn with_bar<R>(
    name: &str,
    measure: impl FnOnce(tradeoff::Progress<'_>) -> Result<R, raypack_lab::Error>,
) -> Result<R> {
    let bar = common::bar(1, name);
    let mut progress = |done: usize, total: usize, what: &str| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(what.to_owned());
    };
    let report = measure(&mut progress)?;
    bar.finish_and_clear();
    Ok(report)
}

/// Dates a report and records the command line that made it.
fn stamp(head: &mut RunHead) {
    head.date = today();
    head.command = std::env::args().collect::<Vec<_>>().join(" ");
}

fn print_files(files: &ReportFiles) {
    println!(
        "wrote {}, {}, {}",
        files.markdown.display(),
        files.png.display(),
        files.json.display()
    );
}

pub fn run(args: &TradeoffArgs) -> Result<i32> {
    if args.path {
        return run_path(args);
    }
    let mut opts = if args.quick {
        TradeoffOptions::quick()
    } else {
        TradeoffOptions::default()
    };
    (opts.width, opts.height, opts.reference_spp, opts.repeats) =
        args.sizes((opts.width, opts.height, opts.reference_spp, opts.repeats))?;
    if let Some(n) = args.rays {
        opts.secondary_rays = n;
    }
    let (scene, inputs) = args.scene()?;
    let ctx = args.context()?;
    let mut report = with_bar("tradeoff", |progress| {
        tradeoff::run(scene, &opts, backend(&ctx), progress)
    })?;
    stamp(&mut report.head);
    let files = tradeoff::write_report(&report, &args.output, &inputs)?;

    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let h = &report.head;
        println!(
            "{}: {} triangles, {} + {} rays on {} ({})",
            h.scene, h.triangles, report.primary_rays, report.secondary_rays, h.backend, h.device
        );
        println!(
            "{:<15} {:<24} {:>9} {:>9} {:>9} {:>10} {:>10} {:>10} {:>3}",
            "knob", "value", "build ms", "Mrays/s", "SAH", "mismatch", "t>1e-6", "RMSE", "P"
        );
        let rate = |v: Option<f64>| v.map_or("—".to_owned(), |x| format!("{x:.2e}"));
        for r in &report.rows {
            let value: String = r.value.chars().take(24).collect();
            println!(
                "{:<15} {:<24} {:>9.2} {:>9.2} {:>9.2} {:>10} {:>10} {:>10.3e} {:>3}",
                r.knob,
                value,
                r.build_ms,
                r.mrays_per_s,
                r.sah_cost,
                rate(r.mismatch_rate),
                rate(r.t_diff_rate),
                r.rmse,
                if r.pareto { "*" } else { "" }
            );
        }
        print_files(&files);
    }
    Ok(0)
}

/// `--path`: the path tracer's rows.
fn run_path(args: &TradeoffArgs) -> Result<i32> {
    let mut opts = if args.quick {
        tradeoff::PathTradeOptions::quick()
    } else {
        tradeoff::PathTradeOptions::default()
    };
    (opts.width, opts.height, opts.reference_spp, opts.repeats) =
        args.sizes((opts.width, opts.height, opts.reference_spp, opts.repeats))?;
    let (scene, inputs) = args.scene()?;
    let p = raypack::Prepared::new(scene, &raypack::bvh::build::BuildConfig::balanced());
    let ctx = args.context()?;
    let mut report = with_bar("tradeoff --path", |progress| {
        tradeoff::run_path(&p, &opts, backend(&ctx), progress)
    })?;
    stamp(&mut report.head);
    let files = tradeoff::write_path_report(&report, &args.output, &inputs)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let h = &report.head;
        println!(
            "{}: {} triangles, {}x{} path-traced on {} ({}), RMSE against {} spp at {} bounces",
            h.scene,
            h.triangles,
            h.width,
            h.height,
            h.backend,
            h.device,
            report.reference_spp,
            report.reference_bounces
        );
        println!(
            "{:<12} {:>5} {:>8} {:>11} {:>12} {:>9} {:>11}",
            "knob", "spp", "bounces", "ms/frame", "rays", "Mrays/s", "RMSE"
        );
        for r in &report.rows {
            println!(
                "{:<12} {:>5} {:>8} {:>11.2} {:>12} {:>9.2} {:>11.4e}",
                r.knob, r.spp, r.max_bounces, r.ms, r.rays, r.mrays_per_s, r.rmse
            );
        }
        print_files(&files);
    }
    Ok(0)
}
