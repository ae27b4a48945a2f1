//! `raypack animate`: a PNG sequence of an animated glTF with a per-frame time breakdown.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use raypack::animate::{
    AnimateOptions, FrameTiming, PngWriter, UpdateComparison, animate, animate_instanced, summarize,
};
use raypack::bvh::build::BuildConfig;
use raypack::bvh::refit::{UpdateKind, UpdatePolicy};
use raypack::path::tonemap::{Curve, ToneMap};
use raypack::scene::AnimatedScene;
use raypack::{CameraOverrides, RenderOptions, Shading};
use raypack_lab::animate_plot::comparison_panels;
use serde_json::json;

use crate::common;
use crate::render_cmd::{DeviceArgs, Precision, ShadingArg};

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
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Write every frame's timings (and a summary) as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Replace the scene by N copies on a grid, each at its own animation phase (a large
    /// animated scene: e.g. 17 copies of brain_stem are 1.05M triangles).
    #[arg(long, default_value_t = 1)]
    pub copies: usize,
    /// Seed of the copies' phases (--seed is the path tracer's sampler).
    #[arg(long, default_value_t = 1)]
    pub phase_seed: u64,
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
    /// Render every frame (update + upload + trace + shade, waiting for the GPU) but neither
    /// read the pixels back nor write PNGs: the frame rate of the dynamic-scene loop alone.
    #[arg(long, conflicts_with = "no_render")]
    pub no_write: bool,
    /// With --update auto: rebuild on a background thread and keep refitting until the new
    /// tree is ready (the frame that swaps it in counts as a rebuild), instead of rebuilding
    /// inside the frame.
    #[arg(long)]
    pub async_rebuild: bool,
    /// Threads encoding and writing the PNGs off the frame loop (default: a quarter of the
    /// cores, 1 to 4). The loop waits only when they fall behind by more than two frames
    /// per thread.
    #[arg(long)]
    pub png_threads: Option<usize>,
    /// Animate the scene as instances: every placed primitive an instance of its mesh (built
    /// and uploaded once), each frame only the top level refitted or rebuilt (--update) and
    /// eye-light shading of the instanced hits. For scenes whose animated parts are rigid
    /// (CesiumMilkTruck); --async-rebuild does not apply.
    #[arg(long)]
    pub instanced: bool,
    #[command(flatten)]
    pub split: crate::shard::ShardArgs,
    #[command(flatten)]
    pub path: crate::path_args::PathArgs,
}

/// What happened to the rendered frames, for the summary and the JSON.
fn write_mode(args: &AnimateArgs, threads: usize) -> String {
    if args.no_render {
        "none (not rendered)".into()
    } else if args.no_write {
        "none (rendered, not read back, no PNGs: --no-write)".into()
    } else {
        format!("read back, PNG written by {threads} background thread(s)")
    }
}

fn default_png_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| (n.get() / 4).clamp(1, 4))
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
    if args.ao_samples == 0 && matches!(args.shading, ShadingArg::Ao) {
        bail!("--ao-samples must be at least 1");
    }
    if args.png_threads == Some(0) {
        bail!("--png-threads must be at least 1");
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
    if args.instanced && args.shading != ShadingArg::Eyelight {
        bail!(
            "--instanced renders eye-light shading only; --shading {} needs the flattened \
             scene (leave out --instanced)",
            format!("{:?}", args.shading).to_lowercase()
        );
    }
    let writes = !(args.no_render || args.no_write);
    args.split.check(args.async_rebuild, writes)?;
    if writes {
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
    if writes {
        std::fs::create_dir_all(&args.output)
            .with_context(|| format!("cannot create output folder {}", args.output.display()))?;
    }
    if args.copies > 1 {
        anim = anim.copies(args.copies, args.phase_seed);
    }
    let duration = anim.duration(index);
    let frames = match (args.frames, args.seconds) {
        (Some(n), _) => n,
        (None, Some(s)) => ((s * args.fps).round() as usize).max(1),
        (None, None) => ((duration * args.fps).round() as usize).max(1),
    };

    let ctx = args.device.context()?;
    let mut base = AnimateOptions {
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
                ShadingArg::Path => Shading::Path,
            },
            ao_samples: args.ao_samples,
            camera: CameraOverrides::default(),
            trace: args.precision.trace_options(),
            ..RenderOptions::default()
        },
        kernel: args.device.kernel.kernel(),
        render_frames: !args.no_render,
        read_back: !args.no_write,
        async_rebuild: args.async_rebuild,
        only: None,
        rebuild_every: args.split.rebuild_every,
    };
    args.path.configure(&mut base.render, true, ctx.is_some());
    if let Some((env, _file)) = args.path.environment()? {
        anim.environment = Some(env);
    }
    if base.render.shading == Shading::Path {
        args.path.light_bare_scene(&anim.scene(), &mut base.render);
    }
    // PNG frames are tone-mapped as `render`'s are; the identity (clamp, no exposure) is skipped.
    let tone = args.path.tone_map(base.render.shading);
    let identity = ToneMap {
        exposure: 0.0,
        curve: Curve::Clamp,
    };
    let tone = (tone != identity).then_some(tone);
    let png_threads = args.png_threads.unwrap_or_else(default_png_threads);
    let written = write_mode(args, png_threads);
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
    let mut runs: Vec<(AnimateOptions, Vec<FrameTiming>, Wall)> = Vec::new();
    for &policy in &policies {
        let opts = AnimateOptions {
            policy,
            ..base.clone()
        };
        let folder = if args.compare_updates {
            let f = args.output.join(short_policy_name(policy));
            if writes {
                std::fs::create_dir_all(&f)
                    .with_context(|| format!("cannot create output folder {}", f.display()))?;
            }
            f
        } else {
            args.output.clone()
        };
        let Some(opts) = args.split.select(opts, &folder)? else {
            continue;
        };
        // Without rendering the sink is never called: a spinner then, not a bar.
        let bar = if writes {
            let n = opts.frames_to_render().len() as u64;
            common::bar(n, &format!("animate ({})", policy_name(policy)))
        } else {
            common::spinner(&format!("animate ({}, no images)", policy_name(policy)))
        };
        let writer = PngWriter::new(png_threads, 2 * png_threads, inputs.clone());
        let t_loop = std::time::Instant::now();
        let sink = |i, image: &raypack::Image| {
            let mapped = tone.map(|t| t.apply(image));
            let image = mapped.as_ref().unwrap_or(image);
            writer.submit(image, crate::shard::frame_path(&folder, i))?;
            bar.inc(1);
            Ok(())
        };
        let timings = if args.instanced {
            animate_instanced(&anim, &opts, ctx.as_ref(), sink)
        } else {
            animate(&anim, &opts, ctx.as_ref(), sink)
        };
        let t_drain = std::time::Instant::now();
        let finished = writer.finish();
        let wall = Wall {
            loop_s: t_loop.elapsed().as_secs_f64(),
            drain_ms: t_drain.elapsed().as_secs_f64() * 1e3,
        };
        bar.finish_and_clear();
        let timings = timings?;
        finished?;
        let shown = if writes {
            folder.as_path()
        } else {
            Path::new("(no images)")
        };
        print_summary(
            &anim, index, &opts, &backend, &timings, shown, &written, &wall,
        );
        runs.push((opts, timings, wall));
    }
    if runs.is_empty() {
        return Ok(0);
    }

    let comparison = match runs.as_slice() {
        [(_, refit, _), (_, rebuild, _), (_, auto, _)] if args.compare_updates => {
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
            .map(|(o, t, _)| (policy_name(o.policy), t.as_slice()))
            .collect();
        let panels = comparison_panels(&title, &labelled);
        raypack_lab::plot::write_png_except(path, 1200, 900, &panels, &inputs)
            .with_context(|| format!("cannot write the plot {}", path.display()))?;
    }
    if let Some(path) = &args.json {
        let doc = if args.compare_updates {
            let mut doc = header_json(&anim, index, &base, &backend, &written);
            doc["runs"] = runs
                .iter()
                .map(|(o, t, w)| run_json(o, t, w))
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
            let (o, t, w) = &runs[0];
            to_json(&anim, index, o, &backend, &written, t, w)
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

/// Wall-clock time of one run's frame loop, PNG writers drained (load and first build
/// excluded: they come before the loop).
#[derive(Clone, Copy, Debug)]
struct Wall {
    /// From the first frame's start until the last PNG is on disk.
    loop_s: f64,
    /// Of that, the wait for the PNG writers after the last frame.
    drain_ms: f64,
}

impl Wall {
    fn fps(&self, frames: usize) -> f64 {
        frames as f64 / self.loop_s.max(1e-9)
    }
}

#[expect(clippy::too_many_arguments)]
fn print_summary(
    anim: &AnimatedScene,
    index: usize,
    opts: &AnimateOptions,
    backend: &str,
    frames: &[FrameTiming],
    out: &Path,
    written: &str,
    wall: &Wall,
) {
    let rebuilds = frames
        .iter()
        .filter(|f| f.kind == UpdateKind::Rebuilt)
        .count();
    println!(
        "{} animation {index}: {} triangles, {} frames at {} fps, {}x{}, update {}{}, on {backend} -> {}",
        anim.name,
        anim.triangle_count(),
        frames.len(),
        opts.fps,
        opts.render.width,
        opts.render.height,
        policy_name(opts.policy),
        if opts.async_rebuild && matches!(opts.policy, UpdatePolicy::Auto { .. }) {
            " (async rebuild)"
        } else {
            ""
        },
        out.display()
    );
    println!(
        "BVH: {} refits, {rebuilds} rebuilds; SAH cost first {:.2}, last {:.2}, max {:.2}",
        frames.len() - rebuilds,
        frames.first().map_or(f32::NAN, |f| f.sah_cost),
        frames.last().map_or(f32::NAN, |f| f.sah_cost),
        frames.iter().map(|f| f.sah_cost).fold(f32::NAN, f32::max)
    );
    println!("frames: {written}");
    println!("{:<12} {:>10} {:>10}", "stage", "mean ms", "median ms");
    let summary = summarize(frames);
    for (name, s) in &summary {
        println!("{name:<12} {:>10.2} {:>10.2}", s.mean_ms, s.median_ms);
    }
    let median_total = summary
        .iter()
        .find(|(n, _)| *n == "total")
        .map_or(f64::NAN, |(_, s)| s.median_ms);
    println!(
        "end to end: {} frames in {:.3} s = {:.1} frames/s ({:.1} frames/s at the median \
         total; PNG drain after the last frame {:.1} ms)",
        frames.len(),
        wall.loop_s,
        wall.fps(frames.len()),
        1e3 / median_total,
        wall.drain_ms
    );
}

fn header_json(
    anim: &AnimatedScene,
    index: usize,
    opts: &AnimateOptions,
    backend: &str,
    written: &str,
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
        "read_back": opts.render_frames && opts.read_back,
        "frames_written": written,
        "backend": backend,
        "builder": opts.build.strategy.name(),
        "machine": crate::bvh_cmd::machine_description(),
        "date": crate::bvh_cmd::today(),
    })
}

/// One run's policy, per-stage summary and frames.
fn run_json(opts: &AnimateOptions, frames: &[FrameTiming], wall: &Wall) -> serde_json::Value {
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
        "async_rebuild": opts.async_rebuild && matches!(opts.policy, UpdatePolicy::Auto { .. }),
        "summary": summary,
        "wall_s": wall.loop_s,
        "end_to_end_fps": wall.fps(frames.len()),
        "png_drain_ms": wall.drain_ms,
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
    written: &str,
    frames: &[FrameTiming],
    wall: &Wall,
) -> serde_json::Value {
    let mut doc = header_json(anim, index, opts, backend, written);
    if let (Some(d), serde_json::Value::Object(run)) =
        (doc.as_object_mut(), run_json(opts, frames, wall))
    {
        d.extend(run);
    }
    doc
}
