//! `raypack bvh`: build BVHs, report build time and SAH quality; `--compare` reproduces the
//! paper's build table (exact SAH vs binned 1D vs binned 3D), with obvhs's PLOC builds beside.

use std::time::Instant;

use anyhow::Result;
use clap::{Args, ValueEnum};
use raypack::bvh::build::{BuildConfig, Strategy, build_triangles};
use raypack::bvh::{Aabb, Bvh};
use raypack_lab::reference::{ObvhsPreset, ObvhsReference};
use serde::Serialize;

use crate::common::{self, DEFAULT_SCENE};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BuilderArg {
    /// Exact SAH, full sweep.
    Sweep,
    /// Binned SAH along the largest axis.
    Binned1d,
    /// Binned SAH on all three axes.
    Binned3d,
    /// The default hybrid: binned 3D with adaptive bins above, exact sweep for small nodes.
    Binned3dSweep,
}

impl BuilderArg {
    fn strategy(self) -> Strategy {
        match self {
            Self::Sweep => Strategy::SweepSah,
            Self::Binned1d => Strategy::Binned1d,
            Self::Binned3d => Strategy::Binned3d,
            Self::Binned3dSweep => Strategy::Binned3dSweep,
        }
    }
}

#[derive(Args, Debug, Clone)]
pub struct BvhArgs {
    /// The scene (see `raypack --help`).
    pub scene: Option<String>,
    /// Build with every builder and print the comparison table.
    #[arg(long)]
    pub compare: bool,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// The builder (without --compare).
    #[arg(long, value_enum, default_value_t = BuilderArg::Binned3dSweep)]
    pub builder: BuilderArg,
    /// Bins per axis for the binned builders (default: the preset's).
    #[arg(long)]
    pub bins: Option<u32>,
    /// Maximum primitives per leaf (default: the preset's).
    #[arg(long)]
    pub max_leaf: Option<u32>,
    /// Threads (0 = all cores). --compare runs 1 and all.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Timed repeats per build (the median is reported); default 5 below 1M triangles, else 1.
    #[arg(long)]
    pub repeats: Option<usize>,
    /// Also sweep the bin count (4..64) for the binned builders.
    #[arg(long)]
    pub bin_sweep: bool,
    /// Count the bytes a ray fetches in each node layout (binary, 4-wide, 4-wide quantised,
    /// CWBVH) on camera, random and diffuse rays, with the collapse and refit times.
    #[arg(long)]
    pub layouts: bool,
    /// Rays per set of --layouts: N×N.
    #[arg(long, default_value_t = 512)]
    pub layout_size: u32,
}

#[derive(Serialize, Debug, Clone)]
pub struct BuilderRow {
    pub name: String,
    pub threads: usize,
    pub build_ms: f64,
    /// The fastest of the timed repeats (the least disturbed by a loaded machine).
    pub build_ms_min: f64,
    pub sah_cost: f64,
    pub quality_pct: f64,
    pub nodes: usize,
    pub depth: u32,
    pub bytes: usize,
}

#[derive(Serialize, Debug)]
pub struct BvhReport {
    pub scene: String,
    pub triangles: usize,
    pub machine: String,
    pub date: String,
    pub builders: Vec<BuilderRow>,
}

/// Runs `f` `repeats` times: the last result, the median and the minimum time in ms.
fn timed<T>(repeats: usize, mut f: impl FnMut() -> T) -> (T, (f64, f64)) {
    let mut times = Vec::with_capacity(repeats);
    let mut last = None;
    for _ in 0..repeats.max(1) {
        let t0 = Instant::now();
        let r = f();
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        last = Some(r);
    }
    let min = times.iter().copied().fold(f64::INFINITY, f64::min);
    (
        last.expect("at least one repeat"),
        (common::median(times), min),
    )
}

fn row(
    name: String,
    threads: usize,
    (ms, ms_min): (f64, f64),
    bvh: &Bvh,
    exact: Option<f64>,
) -> BuilderRow {
    let sah = bvh.sah_cost_default() as f64;
    BuilderRow {
        name,
        threads,
        build_ms: ms,
        build_ms_min: ms_min,
        sah_cost: sah,
        quality_pct: exact.map_or(100.0, |e| e / sah * 100.0),
        nodes: bvh.nodes.len(),
        depth: bvh.depth(),
        bytes: bvh.bytes(),
    }
}

pub fn run(args: &BvhArgs) -> Result<i32> {
    if args.layouts {
        return crate::layouts_cmd::run(args);
    }
    let spec = args.scene.as_deref().unwrap_or(DEFAULT_SCENE);
    let scene = common::load_scene(spec)?;
    let tris = scene.triangles();
    let repeats = args
        .repeats
        .unwrap_or(if tris.len() < 1_000_000 { 5 } else { 1 });
    let boxes: Vec<Aabb> = tris.iter().map(|t| Aabb::from_points(t)).collect();
    let all = rayon::current_num_threads();

    // threads == 1 builds with no rayon at all; otherwise on the installed pool of that size.
    let config = |b: BuilderArg, bins: Option<u32>, threads: usize| {
        let mut c = BuildConfig {
            strategy: b.strategy(),
            threads: if threads == 1 { 1 } else { 0 },
            ..BuildConfig::balanced()
        };
        if let Some(n) = bins.or(args.bins) {
            c.bins = n;
        }
        if let Some(n) = args.max_leaf {
            c.max_leaf_size = n;
        }
        c
    };

    let mut rows = Vec::new();
    if !args.compare {
        let threads = if args.threads == 0 { all } else { args.threads };
        let c = config(args.builder, None, threads);
        let (bvh, ms) =
            common::with_threads(threads, || timed(repeats, || build_triangles(&tris, &c)))?;
        bvh.validate(&boxes)?;
        rows.push(row(
            format!("{:?}", args.builder).to_lowercase(),
            threads,
            ms,
            &bvh,
            None,
        ));
    } else {
        let mut jobs: Vec<(String, BuilderArg, Option<u32>, usize)> = Vec::new();
        let thread_counts: Vec<usize> = if all > 1 { vec![1, all] } else { vec![1] };
        for &t in &thread_counts {
            jobs.push(("sweep-sah".into(), BuilderArg::Sweep, None, t));
            jobs.push(("binned-1d".into(), BuilderArg::Binned1d, None, t));
            jobs.push(("binned-3d".into(), BuilderArg::Binned3d, None, t));
            jobs.push(("binned-3d-sweep".into(), BuilderArg::Binned3dSweep, None, t));
        }
        if args.bin_sweep {
            for bins in [4, 8, 12, 16, 24, 32, 48, 64] {
                jobs.push((
                    format!("binned-1d/{bins}"),
                    BuilderArg::Binned1d,
                    Some(bins),
                    1,
                ));
                jobs.push((
                    format!("binned-3d/{bins}"),
                    BuilderArg::Binned3d,
                    Some(bins),
                    1,
                ));
            }
        }
        let pb = common::bar(jobs.len() as u64 + 2, "building");
        let mut exact = None;
        for (name, b, bins, t) in jobs {
            pb.set_message(format!("{name} x{t}"));
            let c = config(b, bins, t);
            let (bvh, ms) =
                common::with_threads(t, || timed(repeats, || build_triangles(&tris, &c)))?;
            bvh.validate(&boxes)?;
            if b == BuilderArg::Sweep && exact.is_none() {
                exact = Some(bvh.sah_cost_default() as f64);
            }
            rows.push(row(name, t, ms, &bvh, exact));
            pb.inc(1);
        }
        for preset in [ObvhsPreset::Fastest, ObvhsPreset::Medium] {
            pb.set_message(preset.name());
            let (r, ms) = timed(repeats, || ObvhsReference::build(&tris, preset));
            let bvh = r.to_bvh();
            rows.push(row(preset.name().into(), 1, ms, &bvh, exact));
            pb.inc(1);
        }
        pb.finish_and_clear();
    }

    let report = BvhReport {
        scene: scene.name.clone(),
        triangles: tris.len(),
        machine: machine_description(),
        date: today(),
        builders: rows,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_table(&report);
    }
    Ok(0)
}

pub fn print_table(r: &BvhReport) {
    println!(
        "{} — {} triangles ({}; {})",
        r.scene, r.triangles, r.machine, r.date
    );
    println!(
        "{:<20} {:>7} {:>11} {:>10} {:>9} {:>9} {:>6} {:>11}",
        "builder", "threads", "build ms", "SAH cost", "quality", "nodes", "depth", "bytes"
    );
    for b in &r.builders {
        println!(
            "{:<20} {:>7} {:>11.2} {:>10.3} {:>8.1}% {:>9} {:>6} {:>11}",
            b.name, b.threads, b.build_ms, b.sah_cost, b.quality_pct, b.nodes, b.depth, b.bytes
        );
    }
}

/// "N cores, CPU model" of this machine (from /proc/cpuinfo where available).
pub fn machine_description() -> String {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, m)| m.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    format!("{cores} cores, {model}")
}

/// Today's date, YYYY-MM-DD (UTC), from the system clock.
pub fn today() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let days = secs.div_euclid(86_400);
    // Civil-from-days (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    format!("{:04}-{:02}-{:02}", if m <= 2 { y + 1 } else { y }, m, d)
}
