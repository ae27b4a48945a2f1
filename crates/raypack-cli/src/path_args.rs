//! `raypack render`'s path-tracing options (`--spp`, `--max-bounces`, `--seed`, `--env`) and
//! the PNG tone mapping (`--exposure`, `--tonemap`), with the defaults that depend on the
//! device, and the progress bar of a path-traced render.

use std::path::PathBuf;

use anyhow::{Context as _, Result};
use clap::{Args, ValueEnum};
use glam::Vec3;
use raypack::gpu::GpuContext;
use raypack::path::PathOptions;
use raypack::path::tonemap::{Curve, ToneMap};
use raypack::scene::{Environment, Scene};
use raypack::{GpuRenderer, Image, Prepared, RenderOptions, Shading};

use crate::common;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum CurveArg {
    /// Narkowicz's fit of the ACES filmic curve.
    Aces,
    /// x / (1 + x).
    Reinhard,
    /// Clip to [0, 1].
    Clamp,
}

#[derive(Args, Debug, Clone)]
pub struct PathArgs {
    /// Path tracing: samples per pixel [default: 256 on a GPU, 48 on the CPU, which also
    /// stands in for a CPU Vulkan driver unless --backend gpu].
    #[arg(long)]
    pub spp: Option<u32>,
    /// Path tracing: the most bounces of a path (Russian roulette ends most paths sooner).
    #[arg(long, default_value_t = PathOptions::default().max_bounces)]
    pub max_bounces: u32,
    /// Path tracing: the sampler's seed (the same seed gives the same image).
    #[arg(long, default_value_t = 0)]
    pub seed: u32,
    /// Path tracing: the environment, a constant radiance R,G,B (linear) or an
    /// equirectangular map FILE.hdr or FILE.exr (top row up, centre column along -Z),
    /// importance-sampled as a light [default: 0,0,0, or 1,1,1 (a uniform white sky) for a
    /// scene that has no emitters, lights or environment of its own].
    #[arg(long, value_parser = parse_env, allow_hyphen_values = true)]
    pub env: Option<EnvArg>,
    /// PNG: exposure in stops, applied before the tone curve.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub exposure: f32,
    /// PNG: tone curve [default: aces with --shading path, else clamp].
    #[arg(long, value_enum)]
    pub tonemap: Option<CurveArg>,
}

/// `--env`: three numbers, or an image file.
#[derive(Clone, Debug, PartialEq)]
pub enum EnvArg {
    Constant(Vec3),
    Map(PathBuf),
}

/// Three comma-separated numbers are a constant radiance; anything else names a map file.
fn parse_env(s: &str) -> Result<EnvArg, String> {
    let numeric = s
        .split(',')
        .all(|t| t.trim().parse::<f32>().is_ok() || t.trim().is_empty());
    if s.contains(',') || numeric {
        return common::parse_vec3(s).map(EnvArg::Constant);
    }
    Ok(EnvArg::Map(PathBuf::from(s)))
}

impl Default for PathArgs {
    fn default() -> Self {
        Self {
            spp: None,
            max_bounces: PathOptions::default().max_bounces,
            seed: 0,
            env: None,
            exposure: 0.0,
            tonemap: None,
        }
    }
}

/// The environment radiance of a scene without emitters when `--env` is not given.
pub const DEFAULT_SKY: Vec3 = Vec3::ONE;

/// Samples per pixel of the default image where no GPU renders it: 512² at 48 spp took
/// 9.7 s on the 2-core CI machine (18.2 s of CPU time, 2026-12-17), inside the 15 s the
/// first image may take with room for a busy machine; 64 spp took 12.0 s.
pub const CPU_DEFAULT_SPP: u32 = 48;
/// Samples per pixel of the default image on a GPU.
pub const GPU_DEFAULT_SPP: u32 = 256;
/// Image size of the default render where no GPU renders it.
pub const CPU_DEFAULT_SIZE: u32 = 512;

impl PathArgs {
    /// The tone mapping of PNG output for `shading`.
    pub fn tone_map(&self, shading: Shading) -> ToneMap {
        let curve = match (self.tonemap, shading) {
            (Some(CurveArg::Aces), _) | (None, Shading::Path) => Curve::Aces,
            (Some(CurveArg::Reinhard), _) => Curve::Reinhard,
            (Some(CurveArg::Clamp), _) | (None, _) => Curve::Clamp,
        };
        ToneMap {
            exposure: self.exposure,
            curve,
        }
    }

    /// Fills `opts.path`, and the size when the user gave none: 1024² at 256 spp on a GPU,
    /// 512² at [`CPU_DEFAULT_SPP`] on the CPU (`gpu`: a GPU renders it).
    pub fn configure(&self, opts: &mut RenderOptions, size_given: bool, gpu: bool) {
        if !size_given && !gpu {
            opts.width = CPU_DEFAULT_SIZE;
            opts.height = CPU_DEFAULT_SIZE;
        }
        let default_spp = if gpu {
            GPU_DEFAULT_SPP
        } else {
            CPU_DEFAULT_SPP
        };
        opts.path = PathOptions {
            spp: self.spp.unwrap_or(default_spp),
            max_bounces: self.max_bounces,
            seed: self.seed,
            env: match self.env {
                Some(EnvArg::Constant(c)) => c,
                Some(EnvArg::Map(_)) | None => Vec3::ZERO,
            },
        };
    }

    /// Without `--env`, lights a scene that has no emitters of its own with [`DEFAULT_SKY`]
    /// (in `opts.path.env`), so that a bare mesh's first image is not black; Blender's and
    /// Cycles' default world lights an empty scene for the same reason.
    pub fn light_bare_scene(&self, scene: &Scene, opts: &mut RenderOptions) {
        if self.env.is_none() && opts.shading == Shading::Path && !scene.has_emitters() {
            log::warn!(
                "{}: no emitters, lights or environment: lit by a uniform white sky \
                 (--env 1,1,1); --env 0,0,0 leaves it unlit",
                scene.name
            );
            opts.path.env = DEFAULT_SKY;
        }
    }

    /// The environment map `--env FILE` names, read (a clear error when it cannot be).
    pub fn environment(&self) -> Result<Option<(Environment, PathBuf)>> {
        match &self.env {
            Some(EnvArg::Constant(_)) | None => Ok(None),
            Some(EnvArg::Map(path)) => {
                let env = Environment::load(path).with_context(|| {
                    format!("--env {}: cannot read the environment map", path.display())
                })?;
                log::info!(
                    "{}: {}x{} environment map",
                    path.display(),
                    env.width,
                    env.height
                );
                Ok(Some((env, path.clone())))
            }
        }
    }
}

/// Whether a path-traced render on `ctx` should run on the CPU instead: on a CPU Vulkan driver
/// the wavefront is slower than the CPU path tracer (lavapipe on 2 cores, 512² at 8 spp: 65 s
/// against 8.8 s, 2026-12-17).
pub fn prefer_cpu(ctx: &GpuContext) -> bool {
    ctx.is_cpu()
}

/// Path-traces rows `rows` of `p` on `gpu` (or the CPU), with a progress bar over the samples.
pub fn render(
    gpu: Option<&GpuRenderer>,
    p: &Prepared,
    opts: &RenderOptions,
    rows: std::ops::Range<u32>,
) -> Result<Image> {
    let bar = common::bar(u64::from(opts.path.spp), "path tracing (samples)");
    let progress = |done: u32, _total: u32| bar.set_position(u64::from(done));
    let image = match gpu {
        Some(r) => r.render_path(p, opts, rows, &progress)?,
        None => raypack::path::cpu::render_rows(p, opts, rows, &progress)?,
    };
    bar.finish_and_clear();
    Ok(image)
}
