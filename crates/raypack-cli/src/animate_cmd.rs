//! `raypack animate`: a PNG sequence of an animated glTF with a per-frame time breakdown.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use raypack::animate::{
    AnimateOptions, FrameTiming, UpdateComparison, animate, comparison_panels, summarize,
};
use raypack::bvh::build::BuildConfig;
use raypack::bvh::refit::{UpdateKind, UpdatePolicy};
use raypack::scene::AnimatedScene;
use raypack::{CameraOverrides, RenderOptions, Shading};
use serde_json::json;

use crate::common;
use crate::render_cmd::{Backend, KernelArg, Precision, ShadingArg};

#[derive(Args, Debug, Clone)]
pub struct AnimateArgs {
    /// An animated .gltf or .glb.
    pub scene: PathBuf,
    /// Output folder for 0000.png, 0001.png, ... (created if missing).
    #[arg(short, long, default_value = "frames")]
    pub output: PathBuf,
    /// Frames per second of animation time.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
    /// Seconds of animation to render (default: the animation's duration).
    #[arg(long, conflicts_with = "frames")]
    pub seconds: Option<f32>,
    /// Number of frames to render (frame i shows time i / fps).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Animation by name or index (default: the first).
    #[arg(long)]
    pub animation: Option<String>,
    /// BVH update per frame: refit, rebuild, auto or auto:THRESHOLD (rebuild when the
    /// refitted SAH cost exceeds (1 + THRESHOLD) x the cost at the last rebuild; default 0.2).
    #[arg(long, default_value = "auto", value_parser = parse_policy)]
    pub update: UpdatePolicy,
    /// Image size, WxH or N.
    #[arg(long, default_value = "512x512", value_parser = common::parse_size)]
    pub size: (u32, u32),
    #[arg(long, value_enum, default_value_t = ShadingArg::Eyelight)]
    pub shading: ShadingArg,
    /// Ambient-occlusion rays per pixel (with --shading ao).
    #[arg(long, default_value_t = 4)]
    pub ao_samples: u32,
    #[arg(long, value_enum, default_value_t = Precision::Standard)]
    pub precision: Precision,
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub backend: Backend,
    /// GPU traversal kernel.
    #[arg(long, value_enum, default_value_t = KernelArg::Single)]
    pub kernel: KernelArg,
    /// Use the first GPU adapter whose name contains this (also env RAYPACK_ADAPTER).
    #[arg(long)]
    pub adapter: Option<String>,
    /// Write every frame's timings (and a summary) as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Replace the scene by N copies on a grid, each at its own animation phase (a large
    /// animated scene: e.g. 17 copies of brain_stem are 1.05M triangles).
    #[arg(long, default_value_t = 1)]
    pub copies: usize,
    /// Seed of the copies' phases.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Run the same frames three times: refit, rebuild and auto (the --update threshold when
    /// it is auto, else 0.2); frames go to OUTPUT/refit/, OUTPUT/rebuild/, OUTPUT/auto/, the
    /// JSON holds all three runs and their comparison (SAH drift of refit vs rebuild).
    #[arg(long)]
    pub compare_updates: bool,
    /// Write a PNG plot of SAH cost and frame time over the frames (all three runs with
    /// --compare-updates).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Skip tracing, shading and the PNG sequence: time only posing and the BVH update.
    #[arg(long)]
    pub no_render: bool,
}

fn parse_policy(s: &str) -> Result<UpdatePolicy, String> {
    UpdatePolicy::parse(s).ok_or_else(|| {
        format!("unknown update policy '{s}': use refit, rebuild, auto or auto:THRESHOLD (>= 0)")
    })
}

fn policy_name(p: UpdatePolicy) -> String {
    match p {
        UpdatePolicy::Refit => "refit".into(),
        UpdatePolicy::Rebuild => "rebuild".into(),
        UpdatePolicy::Auto { threshold } => format!("auto:{threshold}"),
    }
}

fn kind_name(k: UpdateKind) -> &'static str {
    match k {
        UpdateKind::Refit => "refit",
        UpdateKind::Rebuilt => "rebuild",
    }
}

/// Refuses an output folder that is a file (in particular the input scene) before any work.
fn check_output_dir(out: &Path, scene: &Path) -> Result<()> {
    if out.exists() && !out.is_dir() {
        let same = std::fs::canonicalize(out)
            .ok()
            .zip(std::fs::canonicalize(scene).ok())
            .is_some_and(|(a, b)| a == b);
        if same {
            bail!(
                "refusing to use {} as the output folder: it is the input scene",
                out.display()
            );
        }
        bail!("output folder {} exists and is not a folder", out.display());
    }
    Ok(())
}

pub fn run(args: &AnimateArgs) -> Result<i32> {
    // Validate cheap things before loading anything.
    let ext = args
        .scene
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("gltf" | "glb")) {
        bail!(
            "{}: animate needs a .gltf or .glb file",
            args.scene.display()
        );
    }
    if !(args.fps.is_finite() && args.fps > 0.0) {
        bail!("--fps must be a positive number, got {}", args.fps);
    }
    if let Some(s) = args.seconds
        && !(s.is_finite() && s >= 0.0)
    {
        bail!("--seconds must be a non-negative number, got {s}");
    }
    if args.frames == Some(0) {
        bail!("--frames must be at least 1");
    }
    if args.copies == 0 {
        bail!("--copies must be at least 1");
    }
    if let Some(j) = &args.json
        && j.is_dir()
    {
        bail!("--json {} is a folder", j.display());
    }
    if let Some(p) = &args.plot {
        if p.is_dir() {
            bail!("--plot {} is a folder", p.display());
        }
        if !p
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
        {
            bail!("--plot {} must end in .png", p.display());
        }
    }
    if !args.no_render {
        check_output_dir(&args.output, &args.scene)?;
    }

    let pb = common::spinner(&format!("loading {}", args.scene.display()));
    let loaded = AnimatedScene::load(&args.scene);
    pb.finish_and_clear();
    let mut anim =
        loaded.with_context(|| format!("cannot load scene '{}'", args.scene.display()))?;
    let index = match &args.animation {
        Some(a) => anim.select(a)?,
        None if anim.animations.is_empty() => {
            bail!("{} has no animations", args.scene.display())
        }
        None => 0,
    };
    if !args.no_render {
        std::fs::create_dir_all(&args.output)
            .with_context(|| format!("cannot create output folder {}", args.output.display()))?;
    }
    if args.copies > 1 {
        anim = anim.copies(args.copies, args.seed);
    }
    let duration = anim.duration(index);
    let frames = match (args.frames, args.seconds) {
        (Some(n), _) => n,
        (None, Some(s)) => ((s * args.fps).round() as usize).max(1),
        (None, None) => ((duration * args.fps).round() as usize).max(1),
    };

    let ctx = common::gpu_context(
        args.backend == Backend::Gpu,
        args.backend == Backend::Cpu,
        args.adapter.as_deref(),
    )?;
    let base = AnimateOptions {
        animation: index,
        fps: args.fps,
        frames,
        policy: args.update,
        build: BuildConfig::balanced(),
        render: RenderOptions {
            width: args.size.0,
            height: args.size.1,
            shading: match args.shading {
                ShadingArg::Eyelight => Shading::EyeLight,
                ShadingArg::Lambert => Shading::Lambert,
                ShadingArg::Ao => Shading::Ao,
            },
            ao_samples: args.ao_samples,
            camera: CameraOverrides::default(),
            trace: args.precision.trace_options(),
        },
        kernel: args.kernel.kernel(),
        render_frames: !args.no_render,
    };
    let backend = if args.no_render {
        "none (render skipped)".to_owned()
    } else {
        ctx.as_ref()
            .map_or("CPU".to_owned(), |c| c.name().to_owned())
    };
    let policies = if args.compare_updates {
        let auto = match args.update {
            a @ UpdatePolicy::Auto { .. } => a,
            _ => UpdatePolicy::AUTO,
        };
        vec![UpdatePolicy::Refit, UpdatePolicy::Rebuild, auto]
    } else {
        vec![args.update]
    };
    let inputs = vec![args.scene.clone()];
    let mut runs: Vec<(AnimateOptions, Vec<FrameTiming>)> = Vec::new();
    for &policy in &policies {
        let opts = AnimateOptions {
            policy,
            ..base.clone()
        };
        let folder = if args.compare_updates {
            let f = args.output.join(short_policy_name(policy));
            if !args.no_render {
                std::fs::create_dir_all(&f)
                    .with_context(|| format!("cannot create output folder {}", f.display()))?;
            }
            f
        } else {
            args.output.clone()
        };
        // Without rendering the sink is never called: a spinner then, not a bar.
        let bar = if args.no_render {
            common::spinner(&format!("animate ({}, no render)", policy_name(policy)))
        } else {
            common::bar(frames as u64, &format!("animate ({})", policy_name(policy)))
        };
        let timings = animate(&anim, &opts, ctx.as_ref(), |i, image| {
            let path = folder.join(format!("{i:04}.png"));
            raypack::output::write_image(image, &path, &inputs)?;
            bar.inc(1);
            Ok(())
        });
        bar.finish_and_clear();
        let timings = timings?;
        let shown = if args.no_render {
            Path::new("(no images)")
        } else {
            folder.as_path()
        };
        print_summary(&anim, index, &opts, &backend, &timings, shown);
        runs.push((opts, timings));
    }

    let comparison = match runs.as_slice() {
        [(_, refit), (_, rebuild), (_, auto)] if args.compare_updates => {
            let c = UpdateComparison::of(refit, rebuild, auto);
            println!(
                "refit vs rebuild vs {}: mean frame {:.2} / {:.2} / {:.2} ms, mean BVH update {:.2} / {:.2} / {:.2} ms; \
                 refit SAH drift over rebuild: max {:.1} %, mean {:.1} %; auto rebuilt {} of {} frames",
                policy_name(policies[2]),
                c.mean_frame_ms[0],
                c.mean_frame_ms[1],
                c.mean_frame_ms[2],
                c.mean_update_ms[0],
                c.mean_update_ms[1],
                c.mean_update_ms[2],
                c.sah_drift_max_pct,
                c.sah_drift_mean_pct,
                c.auto_rebuilds,
                auto.len()
            );
            Some(c)
        }
        _ => None,
    };

    if let Some(path) = &args.plot {
        let title = format!(
            "{} ({} tris{})",
            anim.name,
            anim.triangle_count(),
            if args.copies > 1 {
                format!(", {} copies", args.copies)
            } else {
                String::new()
            }
        );
        let labelled: Vec<(String, &[FrameTiming])> = runs
            .iter()
            .map(|(o, t)| (policy_name(o.policy), t.as_slice()))
            .collect();
        let panels = comparison_panels(&title, &labelled);
        raypack::plot::write_png_except(path, 1200, 900, &panels, &inputs)
            .with_context(|| format!("cannot write the plot {}", path.display()))?;
    }
    if let Some(path) = &args.json {
        let doc = if args.compare_updates {
            let mut doc = header_json(&anim, index, &base, &backend);
            doc["runs"] = runs
                .iter()
                .map(|(o, t)| run_json(o, t))
                .collect::<Vec<_>>()
                .into();
            if let Some(c) = &comparison {
                doc["comparison"] = json!({
                    "mean_frame_ms": { "refit": c.mean_frame_ms[0], "rebuild": c.mean_frame_ms[1], "auto": c.mean_frame_ms[2] },
                    "mean_update_bvh_ms": { "refit": c.mean_update_ms[0], "rebuild": c.mean_update_ms[1], "auto": c.mean_update_ms[2] },
                    "sah_drift_max_pct": c.sah_drift_max_pct,
                    "sah_drift_mean_pct": c.sah_drift_mean_pct,
                    "auto_rebuilds": c.auto_rebuilds,
                    "auto_policy": policy_name(policies[2]),
                });
            }
            doc
        } else {
            let (o, t) = &runs[0];
            to_json(&anim, index, o, &backend, t)
        };
        let text = serde_json::to_string_pretty(&doc)?;
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(0)
}

/// `refit`, `rebuild` or `auto` (the folder name of a --compare-updates run).
fn short_policy_name(p: UpdatePolicy) -> &'static str {
    match p {
        UpdatePolicy::Refit => "refit",
        UpdatePolicy::Rebuild => "rebuild",
        UpdatePolicy::Auto { .. } => "auto",
    }
}

fn print_summary(
    anim: &AnimatedScene,
    index: usize,
    opts: &AnimateOptions,
    backend: &str,
    frames: &[FrameTiming],
    out: &Path,
) {
    let rebuilds = frames
        .iter()
        .filter(|f| f.kind == UpdateKind::Rebuilt)
        .count();
    println!(
        "{} animation {index}: {} triangles, {} frames at {} fps, {}x{}, update {}, on {backend} -> {}",
        anim.name,
        anim.triangle_count(),
        frames.len(),
        opts.fps,
        opts.render.width,
        opts.render.height,
        policy_name(opts.policy),
        out.display()
    );
    println!(
        "BVH: {} refits, {rebuilds} rebuilds; SAH cost first {:.2}, last {:.2}, max {:.2}",
        frames.len() - rebuilds,
        frames.first().map_or(f32::NAN, |f| f.sah_cost),
        frames.last().map_or(f32::NAN, |f| f.sah_cost),
        frames.iter().map(|f| f.sah_cost).fold(f32::NAN, f32::max)
    );
    println!("{:<12} {:>10} {:>10}", "stage", "mean ms", "median ms");
    for (name, s) in summarize(frames) {
        println!("{name:<12} {:>10.2} {:>10.2}", s.mean_ms, s.median_ms);
    }
}

fn header_json(
    anim: &AnimatedScene,
    index: usize,
    opts: &AnimateOptions,
    backend: &str,
) -> serde_json::Value {
    json!({
        "scene": anim.name,
        "source": anim.source,
        "animation": index,
        "triangles": anim.triangle_count(),
        "fps": opts.fps,
        "frames_per_run": opts.frames,
        "width": opts.render.width,
        "height": opts.render.height,
        "rendered": opts.render_frames,
        "backend": backend,
        "builder": opts.build.strategy.name(),
        "machine": crate::bvh_cmd::machine_description(),
        "date": crate::bvh_cmd::today(),
    })
}

/// One run's policy, per-stage summary and frames.
fn run_json(opts: &AnimateOptions, frames: &[FrameTiming]) -> serde_json::Value {
    let summary: serde_json::Map<String, serde_json::Value> = summarize(frames)
        .into_iter()
        .map(|(name, s)| {
            (
                format!("{name}_ms"),
                json!({ "mean": s.mean_ms, "median": s.median_ms }),
            )
        })
        .collect();
    json!({
        "update": policy_name(opts.policy),
        "summary": summary,
        "frames": frames.iter().map(|f| json!({
            "frame": f.frame,
            "time_s": f.time_s,
            "sample_ms": f.sample_ms,
            "update_bvh_ms": f.update_bvh_ms,
            "upload_ms": f.upload_ms,
            "trace_shade_ms": f.trace_shade_ms,
            "write_ms": f.write_ms,
            "total_ms": f.total_ms(),
            "kind": kind_name(f.kind),
            "sah_cost": f.sah_cost,
            "gpu_recreated": f.gpu_recreated,
        })).collect::<Vec<_>>(),
    })
}

/// The single-run document: the header plus the run's fields at the top level.
fn to_json(
    anim: &AnimatedScene,
    index: usize,
    opts: &AnimateOptions,
    backend: &str,
    frames: &[FrameTiming],
) -> serde_json::Value {
    let mut doc = header_json(anim, index, opts, backend);
    if let (Some(d), serde_json::Value::Object(run)) = (doc.as_object_mut(), run_json(opts, frames))
    {
        d.extend(run);
    }
    doc
}
