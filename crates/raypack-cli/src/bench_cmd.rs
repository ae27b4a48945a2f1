//! `raypack bench`: GPU traversal throughput per kernel × ray type, from GPU timestamps
//! (warm-up, then the median of repeats), with obvhs's CPU traversal of the same primary rays
//! on all cores as the same-run baseline. Every answer is checked against the CPU reference;
//! the exit status is 1 only when a result's mismatch rate exceeds its precision's tolerance
//! (`max_mismatch_rate`).

use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use raypack::bvh::build::BuildConfig;
use raypack::bvh::traverse::{TraceOptions, intersect};
use raypack::bvh::{Hit, Ray};
use raypack::gpu::{
    GpuContext, GpuScene, Kernel, Query, Reduction, SceneOptions, TimedWork, TraceConfig, Tracer,
    occlusion_as_hits,
};
use raypack::gpu_render::GpuRenderer;
use raypack::render::{RenderOptions, Shading, ShadingLight};
use raypack::{CameraOverrides, PinholeCamera, Prepared};
use raypack_lab::reference::{ObvhsPreset, ObvhsReference};

use crate::bench_cwbvh;
use crate::bench_report;
use crate::bench_report::{
    Baseline, BenchReport, BenchResult, FrameResult, RayRun, ReportHead, mismatches,
};
use crate::bench_stats;
use crate::common::{self, DEFAULT_SCENE};
use crate::render_cmd::Precision;
use crate::secondary;

#[derive(Args, Debug, Clone)]
pub struct BenchArgs {
    /// The scene (see `raypack --help`); a raw: dump's own rays are the primary rays.
    pub scene: Option<String>,
    /// Kernels, comma-separated: plain (the unoptimised baseline), single, subgroup (packets of
    /// one subgroup, splitting on divergence), packet (the paper's workgroup packets, subgroup
    /// reduction when available), packet-wg (workgroup-memory reduction), wide (a 4-wide BVH),
    /// cwbvh (a compressed 8-wide BVH of 80-byte nodes; takes --indexed).
    /// Each may carry suffixes: +unchecked (no wgpu runtime bounds checks), +wg=N (workgroup
    /// size; the packet size of the packet kernels), e.g. `single+unchecked`.
    #[arg(
        long,
        default_value = "plain,single,subgroup,packet",
        value_delimiter = ','
    )]
    pub kernel: Vec<String>,
    /// Ray types, comma-separated: primary, shadow, ao, diffuse, invalid (the primary rays
    /// with NaN/inf/zero components or empty intervals: must all miss, at most 2× the cost).
    #[arg(
        long,
        default_value = "primary,shadow,ao,diffuse",
        value_delimiter = ','
    )]
    pub rays: Vec<String>,
    /// Image size for generated camera rays, WxH or N.
    #[arg(long, default_value = "1024x1024", value_parser = common::parse_size)]
    pub size: (u32, u32),
    /// Frame the scene to fill the image (most primary rays hit).
    #[arg(long)]
    pub fill: bool,
    /// Packet size (workgroup size) of the packet kernels.
    #[arg(long, default_value_t = 64)]
    pub packet_size: u32,
    /// Triangle test and slabs. Also the tolerance of the exit status: at most 2e-5 of the
    /// rays may differ from the CPU reference in standard (fused multiply-adds on the GPU),
    /// none in watertight and robust.
    #[arg(long, value_enum, default_value_t = Precision::Standard)]
    pub precision: Precision,
    #[arg(long, default_value_t = 3)]
    pub warmup: u32,
    #[arg(long, default_value_t = 10)]
    pub repeats: u32,
    /// Skip the obvhs CPU baseline.
    #[arg(long)]
    pub no_baseline: bool,
    /// Use the first GPU adapter whose name contains this.
    #[arg(long)]
    pub adapter: Option<String>,
    /// Also time whole rendered frames per kernel at --size (GPU timestamps around every pass,
    /// no read-back): eye-light shading (primary rays only) and Lambert with one hard shadow
    /// ray per pixel — the paper's results table.
    #[arg(long)]
    pub frames: bool,
    /// Upload the compact layout (`GpuScene::new_indexed`: shared vertices + 16-byte index
    /// quads, ~50–60 B/triangle with the BVH) instead of 48-byte triangles.
    #[arg(long)]
    pub indexed: bool,
    /// Split the scene's node and triangle arrays into storage bindings of at most N bytes
    /// (default: the adapter's binding limit), e.g. to time the chunked loaders. Applies to the
    /// traversal rows; `--frames` renders from its own upload.
    #[arg(long, value_name = "N")]
    pub max_chunk_bytes: Option<u64>,
    /// Also run each kernel's counting variant and report per ray the mean and max node
    /// visits, box tests, triangle tests and stack depth (untimed), with the CPU reference's
    /// counts for the same rays (`single` counts as the CPU does)
    #[arg(long)]
    pub stats: bool,
    /// Trace the scene as instances (a .gltf/.glb, or gen:instances:src=SCENE,n=N) and as its
    /// flattening: the same rays through both with the `single` kernel, bytes and Mrays/s of
    /// each, and the per-frame top-level update of the instances moving (refit and rebuild,
    /// upload included). --kernel, --frames, --indexed and --stats do not apply.
    #[arg(long)]
    pub instanced: bool,
    /// With --instanced: frames of moving instances timed for each of refit and rebuild.
    #[arg(long, default_value_t = 30, requires = "instanced")]
    pub update_frames: u32,
    /// Write the secondary ray sets of --rays (ao, diffuse, shadow) as PEERS dumps
    /// (`DIR/<type>/`: the scene's triangles, the rays and their `ray_tmax.f32`) for
    /// `raypack bench raw:DIR/<type>` and `benches/peers/warp.py`, then stop.
    #[arg(long, value_name = "DIR")]
    pub dump_rays: Option<std::path::PathBuf>,
    /// Time whole path-traced frames instead, per --kernel (GPU timestamps, no read-back):
    /// samples per second and Mrays/s over all bounces (camera, path and shadow rays, counted
    /// on the GPU), at --size, --spp and --max-bounces. --rays, --frames and --stats do not
    /// apply.
    #[arg(long)]
    pub path: bool,
    /// With --path: samples per pixel of each frame.
    #[arg(long, default_value_t = 64, requires = "path")]
    pub spp: u32,
    /// With --path: scattering events per path at most.
    #[arg(long, default_value_t = 16, requires = "path")]
    pub max_bounces: u32,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// How many of `hits` hit, and the sum of their `t`.
pub(crate) fn stats(hits: &[Hit]) -> (u64, f64) {
    hits.iter()
        .filter(|h| h.is_hit())
        .fold((0, 0.0), |(n, s), h| (n + 1, s + f64::from(h.t)))
}

/// A `--kernel` entry: a kernel name and its `+` suffixes.
pub(crate) fn kernel_spec(spec: &str, ctx: &GpuContext, packet_size: u32) -> Result<TraceConfig> {
    let mut parts = spec.split('+');
    let base = parts.next().unwrap_or_default();
    let mut config = match base {
        "plain" => TraceConfig::for_kernel(Kernel::Plain, ctx),
        "single" => TraceConfig::for_kernel(Kernel::Single, ctx),
        "subgroup" => TraceConfig::for_kernel(Kernel::Subgroup, ctx),
        "wide" => TraceConfig::for_kernel(Kernel::Wide, ctx),
        "cwbvh" => TraceConfig::for_kernel(Kernel::Cwbvh, ctx),
        "packet" => TraceConfig::packet(Reduction::best(ctx), packet_size),
        "packet-wg" => TraceConfig::packet(Reduction::Workgroup, packet_size),
        other => bail!(
            "unknown kernel '{other}': use plain, single, subgroup, packet, packet-wg, wide or cwbvh"
        ),
    };
    for m in parts {
        match m.split_once('=') {
            None if m == "unchecked" => config.bounds_checks = false,
            Some(("wg", v)) => {
                let n: u32 = v
                    .parse()
                    .with_context(|| format!("'{spec}': wg=N needs a size"))?;
                config.workgroup_size = n;
                config.tile_width = 8.min(n);
            }
            _ => bail!("unknown kernel suffix '+{m}' in '{spec}': use +unchecked or +wg=N"),
        }
    }
    Ok(config)
}

/// Largest share of rays whose GPU answer may differ from the CPU reference's (not a tie) in
/// `precision`. `standard`'s Möller–Trumbore test runs with fused multiply-adds on the GPU and
/// differs on up to 11 rays per million on the PEERS inputs (benches/NOTES.md 2026-12-13);
/// `watertight` and `robust` compute what the CPU computes and must match every ray.
pub(crate) fn max_mismatch_rate(precision: Precision) -> f64 {
    match precision {
        Precision::Standard => 2e-5,
        Precision::Watertight | Precision::Robust => 0.0,
    }
}

/// The `--precision` value naming `precision`.
pub(crate) fn precision_name(precision: Precision) -> &'static str {
    match precision {
        Precision::Standard => "standard",
        Precision::Watertight => "watertight",
        Precision::Robust => "robust",
    }
}

pub fn run(args: &BenchArgs) -> Result<i32> {
    if args.instanced {
        return crate::bench_instanced::run(args);
    }
    if args.path {
        return crate::bench_path::run(args);
    }
    let spec = args.scene.as_deref().unwrap_or(DEFAULT_SCENE);
    let scene = common::load_scene(spec)?;
    let p = Prepared::new(scene, &BuildConfig::balanced());
    let ctx =
        common::gpu_context(true, false, args.adapter.as_deref())?.context("no GPU adapter")?;
    let scene_opts = SceneOptions {
        max_chunk_bytes: args.max_chunk_bytes,
        ..SceneOptions::default()
    };
    let gscene = if args.indexed {
        let positions: Vec<[f32; 3]> = p.scene.positions.iter().map(|v| v.to_array()).collect();
        GpuScene::new_indexed(&ctx, &p.bvh, &positions, &p.scene.indices, &scene_opts)?
    } else {
        GpuScene::with_options(&ctx, &p.bvh, &p.bvh.gpu_triangles(&p.tris), &scene_opts)?
    };
    let opts: TraceOptions = args.precision.trace_options();

    // Primary rays: the dump's own, else camera rays generated on the GPU.
    let overrides = CameraOverrides {
        fill: args.fill,
        ..Default::default()
    };
    let cam = PinholeCamera::for_prepared(&p, &overrides);
    let (w, h) = args.size;
    let camera = cam.params(w, h);
    let mut dump_rays = p.scene.rays.as_ref().map(raypack::rays::dump_rays);
    if let Some(rays) = &mut dump_rays
        && let Some(tmax) = secondary::dump_tmax(&p, rays.len())?
    {
        for (r, t) in rays.iter_mut().zip(tmax) {
            r.tmax = t;
        }
    }
    let (width, height) = match (&p.scene.rays, &dump_rays) {
        (Some(d), Some(r)) => (d.width.unwrap_or(r.len() as u32), d.height.unwrap_or(1)),
        _ => (w, h),
    };
    let primary_cpu: Vec<Ray> = dump_rays.clone().unwrap_or_else(|| camera.rays());

    let mut kernels = Vec::new();
    for k in &args.kernel {
        let config = kernel_spec(k, &ctx, args.packet_size)?.with_options(opts);
        let name = match (config.kernel, config.reduction) {
            (Kernel::Packet, Reduction::Subgroup) => k.replacen(
                "packet",
                &format!("packet{}-subgroup", config.workgroup_size),
                1,
            ),
            (Kernel::Packet, Reduction::Workgroup) => k.replacen(
                if k.starts_with("packet-wg") {
                    "packet-wg"
                } else {
                    "packet"
                },
                &format!("packet{}-workgroup", config.workgroup_size),
                1,
            ),
            _ => k.clone(),
        };
        kernels.push((name, Tracer::new(&ctx, config)?));
    }
    // The 4-wide kernel traces the same leaves through the collapsed tree, uploaded once.
    let wide_scene = if kernels
        .iter()
        .any(|(_, t)| t.config().kernel == Kernel::Wide)
    {
        if args.indexed {
            bail!("--kernel wide takes the 48-byte triangle layout, not --indexed");
        }
        let wide = raypack::bvh::WideBvh::from_binary(&p.bvh);
        let s = GpuScene::new_wide(&ctx, &wide, &p.bvh.gpu_triangles(&p.tris), &scene_opts)?;
        log::info!(
            "4-wide tree: {} slots ({} binary nodes), {:.1} GPU B/triangle",
            wide.nodes.len(),
            p.bvh.nodes.len(),
            s.bytes_per_triangle()
        );
        Some(s)
    } else {
        None
    };

    let cw_scene = bench_cwbvh::cwbvh_scene(
        &ctx,
        &p,
        kernels
            .iter()
            .any(|(_, t)| t.config().kernel == Kernel::Cwbvh),
        args.indexed,
        &scene_opts,
    )?;

    // The secondary ray sets are made once, on the CPU, from the CPU reference's primary hits,
    // so that every kernel traces identical rays.
    let pb = common::spinner("CPU reference: primary rays");
    let primary_ref = intersect(&p.bvh, &p.tris, &primary_cpu, &opts);
    let light = ShadingLight::for_scene(&p, &cam);
    let mut sets: Vec<(String, Query, Vec<Ray>)> = Vec::new();
    for t in &args.rays {
        let rays: Vec<Ray> = match t.as_str() {
            "primary" => {
                sets.push(("primary".into(), Query::Closest, Vec::new()));
                continue;
            }
            "shadow" | "ao" | "diffuse" => {
                secondary::secondary_rays(&p, t, &primary_cpu, &primary_ref, &light)
            }
            // The primary rays, each broken in one of five ways (NaN origin, infinite direction,
            // zero direction, NaN tmax, tmin > tmax): such a ray must cost at most 2× a normal
            // one — every kernel must report it as a miss without traversing.
            "invalid" => primary_cpu
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    let mut r = *r;
                    match i % 5 {
                        0 => r.origin[0] = f32::NAN,
                        1 => r.dir[1] = f32::INFINITY,
                        2 => r.dir = [0.0; 3],
                        3 => r.tmax = f32::NAN,
                        _ => {
                            r.tmin = 2.0;
                            r.tmax = 1.0;
                        }
                    }
                    r
                })
                .collect(),
            other => {
                bail!("unknown ray type '{other}': use primary, shadow, ao, diffuse or invalid")
            }
        };
        let query = if t == "diffuse" || t == "invalid" {
            Query::Closest
        } else {
            Query::Any
        };
        sets.push((t.clone(), query, rays));
    }
    pb.finish_and_clear();
    if let Some(dir) = &args.dump_rays {
        for (name, _, rays) in sets
            .iter()
            .filter(|(n, _, _)| n != "primary" && n != "invalid")
        {
            secondary::write_dump(&dir.join(name), &p, rays, name)?;
            println!("{}: {} {name} rays", dir.join(name).display(), rays.len());
        }
        return Ok(0);
    }

    let max_rate = max_mismatch_rate(args.precision);
    let mut results = Vec::new();
    let bar = common::bar((kernels.len() * sets.len()) as u64, "benchmarking");
    for (ray_type, query, rays) in &sets {
        // CPU reference answers for this set (checked against every kernel).
        let reference: Vec<Hit> = match (ray_type.as_str(), query) {
            ("primary", _) => primary_ref.clone(),
            (_, Query::Closest) => intersect(&p.bvh, &p.tris, rays, &opts),
            (_, Query::Any) => occlusion_as_hits(intersect(
                &p.bvh,
                &p.tris,
                rays,
                &raypack::bvh::traverse::AnyHit(opts),
            )),
        };
        let in_set = if ray_type == "primary" {
            &primary_cpu
        } else {
            rays
        };
        let cpu_counts = args
            .stats
            .then(|| bench_stats::cpu_counts(&p.bvh, &p.tris, in_set, &opts, *query));
        for (name, tracer) in &kernels {
            bar.set_message(format!("{name} / {ray_type}"));
            let work = match (ray_type.as_str(), &dump_rays) {
                ("primary", Some(r)) => TimedWork::Rays(r),
                ("primary", None) => TimedWork::Camera(camera),
                _ => TimedWork::Rays(rays),
            };
            let on = match (&wide_scene, &cw_scene, tracer.config().kernel) {
                (Some(w), _, Kernel::Wide) => w,
                (_, Some(c), Kernel::Cwbvh) => c,
                _ => &gscene,
            };
            let run = tracer.trace_timed(on, *query, work, args.warmup, args.repeats)?;
            let in_rays = if ray_type == "primary" {
                &primary_cpu
            } else {
                rays
            };
            let bad = mismatches(*query, in_rays, &run.hits, &reference, &p.tris);
            let row = RayRun::of(name, ray_type, *query, &run, bad);
            let mismatch_rate = row.mismatch_rate();
            results.push(BenchResult {
                run: row,
                mismatch_rate,
                pass: mismatch_rate <= max_rate,
                work: None,
                cpu_work: None,
                work_differs: None,
            });
            if let (Some(cpu), Some(r)) = (&cpu_counts, results.last_mut()) {
                let (work, differ) = bench_stats::count(tracer, on, in_rays, *query, cpu)?;
                r.work = Some(work);
                r.cpu_work = Some(bench_stats::RayWork::of(cpu));
                r.work_differs = Some(differ);
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();

    let mut frames = Vec::new();
    if args.frames {
        let hit_fraction = primary_ref.iter().filter(|h| h.is_hit()).count() as f64
            / primary_ref.len().max(1) as f64;
        let bar = common::bar((args.kernel.len() * 2) as u64, "timing frames");
        for k in &args.kernel {
            let config = kernel_spec(k, &ctx, args.packet_size)?.with_options(opts);
            let renderer = GpuRenderer::with_config(&ctx, &p, config)?;
            for (shading, mode) in [("primary", Shading::EyeLight), ("shaded", Shading::Lambert)] {
                bar.set_message(format!("{k} / {shading}"));
                let ropts = RenderOptions {
                    width: w,
                    height: h,
                    shading: mode,
                    camera: overrides,
                    trace: opts,
                    ..RenderOptions::default()
                };
                let t = renderer.time_frames(&p, &ropts, args.warmup, args.repeats)?;
                frames.push(FrameResult {
                    kernel: k.clone(),
                    shading: shading.into(),
                    fps_gpu: t.median_gpu_ms.map(|ms| 1e3 / ms),
                    gpu_ms: t.median_gpu_ms,
                    wall_ms: t.median_wall_ms,
                    fps_wall: 1e3 / t.median_wall_ms,
                    hit_fraction,
                });
                bar.inc(1);
            }
        }
        bar.finish_and_clear();
    }

    let baseline = if args.no_baseline {
        None
    } else {
        let pb = common::spinner("baseline: obvhs on all cores");
        let r = ObvhsReference::build(&p.tris, ObvhsPreset::Medium);
        let _ = r.intersect(&primary_cpu[..primary_cpu.len().min(65_536)]);
        let t0 = Instant::now();
        let _ = r.intersect(&primary_cpu);
        let s = t0.elapsed().as_secs_f64();
        pb.finish_and_clear();
        Some(Baseline {
            name: format!("obvhs 0.4 BVH2 ({}), CPU", ObvhsPreset::Medium.name()),
            threads: rayon::current_num_threads(),
            rays: primary_cpu.len() as u64,
            mrays_per_s: primary_cpu.len() as f64 / s / 1e6,
            build_ms: r.build_ms,
        })
    };

    let report = BenchReport {
        head: ReportHead::new(&ctx, &p.scene.name),
        triangles: p.tris.len(),
        width,
        height,
        build_ms: p.build_ms,
        gpu_bytes: gscene.bytes(),
        bytes_per_triangle: gscene.bytes_per_triangle(),
        cwbvh_gpu_bytes: cw_scene.as_ref().map(GpuScene::bytes),
        cwbvh_bytes_per_triangle: cw_scene.as_ref().map(GpuScene::bytes_per_triangle),
        timing: common::timing_name(&ctx).into(),
        precision: precision_name(args.precision).into(),
        max_mismatch_rate: max_rate,
        pass: results.iter().all(|r| r.pass),
        results,
        frames,
        baseline,
    };
    bench_report::print(&report, args.json)?;
    Ok(if report.pass { 0 } else { 1 })
}
