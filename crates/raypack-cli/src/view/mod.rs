//! `raypack view`: the scene in a window, path-traced progressively on the GPU that presents
//! it: one pass of samples per frame, accumulated while the camera stands still and started
//! over when anything that decides the pixels changes. `--offscreen` runs the same loop into
//! a texture, for machines without a window system, and reports the frame rate.
//!
//! By concern: [`camera`] (orbit, fly, glTF cameras, the camera as `render` flags), [`keys`]
//! (the key map), [`accum`] (what a frame traces, the frame rate), [`trace`] (the library's
//! tracers on the shared device), [`present`] (tone mapping into a texture, screenshots),
//! [`state`] (all of it for one frame), [`window`] (winit and the surface), [`offscreen`].

mod accum;
mod camera;
mod keys;
mod offscreen;
mod present;
mod state;
mod trace;
mod window;

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;

use crate::common;
use crate::render_cmd::{KernelArg, Precision, RenderArgs, ShadingArg};

/// Window size when `--size` is not given.
pub const WINDOW_SIZE: (u32, u32) = (960, 720);
/// Offscreen target size when `--size` is not given: the paper's 1024².
pub const OFFSCREEN_SIZE: (u32, u32) = (1024, 1024);

pub fn after_help() -> String {
    format!(
        "Keys and mouse:\n{}\nWith --frames N the viewer presents N frames and exits \
         (--screenshot saves the last one); under Xvfb: xvfb-run raypack view SCENE --frames N \
         --screenshot out.png.",
        keys::key_map_text()
    )
}

#[derive(Args, Debug, Clone)]
#[command(mut_arg("spp", |a| a.help(
    "Path tracing: the cap on the samples per pixel accumulated while the camera stands \
     still [default: 256, as `render` on a GPU]"
)))]
pub struct ViewArgs {
    /// The scene (see `raypack --help`); default: the built-in Cornell box.
    pub scene: Option<String>,
    /// Window (or offscreen target) size in pixels, WxH or N [default: 960x720; --offscreen:
    /// 1024x1024]. The image is traced at the window's size.
    #[arg(long, value_parser = common::parse_size)]
    pub size: Option<(u32, u32)>,
    /// Use the first GPU adapter whose name contains this (also env RAYPACK_ADAPTER).
    #[arg(long)]
    pub adapter: Option<String>,
    /// Traversal kernel to start with (K switches).
    #[arg(long, value_enum, default_value_t = KernelArg::Single)]
    pub kernel: KernelArg,
    /// Shading to start with (L switches).
    #[arg(long, value_enum, default_value_t = ShadingArg::Path)]
    pub shading: ShadingArg,
    /// Precision to start with (T switches).
    #[arg(long, value_enum, default_value_t = Precision::Standard)]
    pub precision: Precision,
    #[command(flatten)]
    pub path: crate::path_args::PathArgs,
    /// Ambient-occlusion rays per pixel (with --shading ao).
    #[arg(long, default_value_t = 8)]
    pub ao_samples: u32,
    #[command(flatten)]
    pub framing: common::CameraArgs,
    /// Start from the scene's glTF camera N (0 is the first; C cycles through them).
    #[arg(long)]
    pub camera: Option<usize>,
    /// Present this many frames, then exit (with --screenshot: save the last one).
    #[arg(long)]
    pub frames: Option<u64>,
    /// Where screenshots go: with --frames, the last frame; otherwise the P key's output
    /// [default: raypack-view-N.png, the first N not taken].
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// No window: run the same loop into an offscreen texture and print the frame rate
    /// (frames past the --spp cap start the accumulation over, so that every frame traces).
    #[arg(long)]
    pub offscreen: bool,
    /// Present as fast as frames are ready instead of at the display's refresh rate.
    #[arg(long)]
    pub no_vsync: bool,
}

impl ViewArgs {
    /// The size of the traced image.
    pub fn size(&self) -> (u32, u32) {
        self.size.unwrap_or(if self.offscreen {
            OFFSCREEN_SIZE
        } else {
            WINDOW_SIZE
        })
    }

    /// The same frame as `render` options, through `render`'s own parsing of them (so that
    /// the two commands agree on every default).
    pub fn render_args(&self) -> RenderArgs {
        RenderArgs {
            scene: self.scene.clone(),
            size: Some(self.size()),
            shading: self.shading,
            path: self.path.clone(),
            ao_samples: Some(self.ao_samples).filter(|_| self.shading == ShadingArg::Ao),
            precision: self.precision,
            framing: self.framing.clone(),
            ..RenderArgs::default()
        }
    }

    /// Refuses flags no frame can use, before a window opens.
    pub fn check(&self) -> Result<()> {
        if self.ao_samples == 0 {
            bail!("--ao-samples must be at least 1");
        }
        if self.path.spp == Some(0) {
            bail!("--spp must be at least 1");
        }
        if self.frames == Some(0) {
            bail!("--frames must be at least 1");
        }
        if let Some(p) = &self.screenshot {
            present::check_screenshot_path(p)?;
        }
        if self.offscreen && self.frames.is_none() {
            bail!("--offscreen needs --frames N (how many frames to time)");
        }
        Ok(())
    }
}

pub fn run(args: &ViewArgs) -> Result<i32> {
    args.check()?;
    if args.offscreen {
        offscreen::run(args)
    } else {
        window::run(args)
    }
}
