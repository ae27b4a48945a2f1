//! `raypack render`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use raypack::bvh::build::BuildConfig;
use raypack::bvh::traverse::{TraceOptions, TriangleTest};
use raypack::{Prepared, RenderOptions, Shading};

use crate::common::{self, DEFAULT_SCENE};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum Backend {
    /// The GPU when an adapter exists, else the CPU (with a notice).
    #[default]
    Auto,
    Cpu,
    Gpu,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum ShadingArg {
    /// Path tracing: the scene's emitters and lights, soft shadows, colour bleeding.
    #[default]
    Path,
    /// |N·V| (eye light).
    Eyelight,
    /// Lambert, one point light, hard shadows.
    Lambert,
    /// Ambient occlusion.
    Ao,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum Precision {
    /// Möller–Trumbore, plain slabs.
    #[default]
    Standard,
    /// Woop et al. 2013 watertight triangle test.
    Watertight,
    /// Watertight + conservative slabs (Ize 2013).
    Robust,
}

impl Precision {
    pub fn trace_options(self) -> TraceOptions {
        match self {
            Self::Standard => TraceOptions {
                test: TriangleTest::Standard,
                conservative_slabs: false,
            },
            Self::Watertight => TraceOptions {
                test: TriangleTest::Watertight,
                conservative_slabs: false,
            },
            Self::Robust => TraceOptions {
                test: TriangleTest::Watertight,
                conservative_slabs: true,
            },
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum KernelArg {
    /// One ray per invocation, private stack.
    #[default]
    Single,
    /// The paper's PRAM packet traversal (a workgroup = a packet, shared stack).
    Packet,
    /// Packets of one subgroup that split into single rays when they diverge.
    Subgroup,
    /// The unoptimised single-ray baseline.
    Plain,
}

impl KernelArg {
    pub fn kernel(self) -> raypack::gpu::Kernel {
        match self {
            Self::Single => raypack::gpu::Kernel::Single,
            Self::Packet => raypack::gpu::Kernel::Packet,
            Self::Subgroup => raypack::gpu::Kernel::Subgroup,
            Self::Plain => raypack::gpu::Kernel::Plain,
        }
    }
}

/// Where rays are traced: the options `render` and `animate` share.
#[derive(Args, Debug, Clone, Default)]
pub struct DeviceArgs {
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub backend: Backend,
    /// GPU traversal kernel.
    #[arg(long, value_enum, default_value_t = KernelArg::Single)]
    pub kernel: KernelArg,
    /// Use the first GPU adapter whose name contains this (also env RAYPACK_ADAPTER).
    #[arg(long)]
    pub adapter: Option<String>,
}

impl DeviceArgs {
    /// The GPU context these options ask for (`None`: trace on the CPU).
    pub fn context(&self) -> Result<Option<raypack::gpu::GpuContext>> {
        common::gpu_context(
            self.backend == Backend::Gpu,
            self.backend == Backend::Cpu,
            self.adapter.as_deref(),
        )
    }
}

#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    /// The scene (see `raypack --help`); default: the built-in Cornell box.
    pub scene: Option<String>,
    /// Output image, .png or .exr (EXR adds depth Z and normal N.X/N.Y/N.Z channels).
    #[arg(short, long, default_value = "raypack.png")]
    pub output: PathBuf,
    /// Image size, WxH or N [default: 1024x1024; path tracing without a GPU: 512x512].
    #[arg(long, value_parser = common::parse_size)]
    pub size: Option<(u32, u32)>,
    #[command(flatten)]
    pub device: DeviceArgs,
    #[arg(long, value_enum, default_value_t = ShadingArg::Path)]
    pub shading: ShadingArg,
    #[command(flatten)]
    pub path: crate::path_args::PathArgs,
    /// Ambient-occlusion rays per pixel (implies --shading ao when given).
    #[arg(long)]
    pub ao_samples: Option<u32>,
    #[arg(long, value_enum, default_value_t = Precision::Standard)]
    pub precision: Precision,
    #[command(flatten)]
    pub framing: common::CameraArgs,
    #[command(flatten)]
    pub tile: crate::tile::TileArgs,
}

impl Default for RenderArgs {
    fn default() -> Self {
        Self {
            scene: None,
            output: PathBuf::from("raypack.png"),
            size: None,
            device: DeviceArgs::default(),
            shading: ShadingArg::Path,
            path: crate::path_args::PathArgs::default(),
            ao_samples: None,
            precision: Precision::Standard,
            framing: common::CameraArgs::default(),
            tile: Default::default(),
        }
    }
}

impl RenderArgs {
    pub fn render_options(&self) -> Result<RenderOptions> {
        let shading = match (self.ao_samples, self.shading) {
            (Some(_), _) | (None, ShadingArg::Ao) => Shading::Ao,
            (None, ShadingArg::Lambert) => Shading::Lambert,
            (None, ShadingArg::Eyelight) => Shading::EyeLight,
            (None, ShadingArg::Path) => Shading::Path,
        };
        if self.ao_samples == Some(0) {
            bail!("--ao-samples must be at least 1");
        }
        if let Some(f) = self.framing.fov
            && !(f > 0.0 && f < 180.0)
        {
            bail!("--fov must be between 0 and 180 degrees, got {f}");
        }
        Ok(RenderOptions {
            width: self.size.map_or(1024, |s| s.0),
            height: self.size.map_or(1024, |s| s.1),
            shading,
            ao_samples: self.ao_samples.unwrap_or(8),
            camera: self.framing.overrides(),
            trace: self.precision.trace_options(),
            ..RenderOptions::default()
        })
    }
}

pub fn run(args: &RenderArgs) -> Result<i32> {
    let mut opts = args.render_options()?;
    let path = opts.shading == Shading::Path;
    // Refuse a bad scene, or an output that would replace an input, before any work.
    let spec = args.scene.as_deref().unwrap_or(DEFAULT_SCENE);
    raypack::output::Format::from_path(&args.output)?;
    let mut scene = common::load_scene(spec)?;
    if let Some((env, file)) = args.path.environment()? {
        if !path {
            log::warn!("--env applies to --shading path only; ignored");
        }
        scene.environment = Some(env);
        scene.source.push(file);
    }
    raypack::output::check_not_input(&args.output, &scene.source)?;
    let gpu = args.device.context()?.filter(|c| {
        !path || args.device.backend == Backend::Gpu || !crate::path_args::prefer_cpu(c)
    });
    if path {
        args.path
            .configure(&mut opts, args.size.is_some(), gpu.is_some());
    }
    let rows = args.tile.rows(opts.height)?;
    args.path.light_bare_scene(&scene, &mut opts);
    let prepared = Prepared::new(scene, &BuildConfig::balanced());
    let t0 = Instant::now();
    let image = match &gpu {
        Some(ctx) => {
            log::info!("rendering on {}", ctx.name());
            let r =
                raypack::GpuRenderer::new(ctx, &prepared, args.device.kernel.kernel(), opts.trace)?;
            if path {
                crate::path_args::render(Some(&r), &prepared, &opts, rows)?
            } else {
                r.render_rows(&prepared, &opts, rows)?
            }
        }
        None if path => crate::path_args::render(None, &prepared, &opts, rows)?,
        None => raypack::render::render_cpu_rows(&prepared, &opts, rows)?,
    };
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let image = match raypack::output::Format::from_path(&args.output)? {
        raypack::output::Format::Png => args.path.tone_map(opts.shading).apply(&image),
        raypack::output::Format::Exr => image,
    };
    // What decides the written pixels besides `opts`: the bands of one image must share it.
    let tone = args.path.tone_map(opts.shading);
    let extra = format!("kernel {:?}, {tone:?}", args.device.kernel.kernel());
    args.tile
        .write(&image, &args.output, &prepared, &opts, gpu.as_ref(), &extra)?;
    let spp = if path {
        format!(" at {} spp", opts.path.spp)
    } else {
        String::new()
    };
    println!(
        "{}: {} triangles, {}x{}{spp} in {ms:.1} ms -> {}",
        prepared.scene.name,
        prepared.tris.len(),
        opts.width,
        opts.height,
        args.output.display()
    );
    Ok(0)
}
