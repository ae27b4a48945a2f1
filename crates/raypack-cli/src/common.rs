//! Pieces shared by the subcommands: scene loading with a spinner, option parsing, progress.

use std::time::Duration;

use anyhow::{Context, Result};
use glam::Vec3;
use indicatif::{ProgressBar, ProgressStyle};
use raypack::CameraOverrides;
use raypack::scene::Scene;

pub const DEFAULT_SCENE: &str = "gen:cornell";

/// Loads a scene spec, with a spinner when it takes a while.
pub fn load_scene(spec: &str) -> Result<Scene> {
    let pb = spinner(&format!("loading {spec}"));
    let scene = raypack::scene::load(spec).with_context(|| format!("cannot load scene '{spec}'"));
    pb.finish_and_clear();
    scene
}

/// A spinner that appears only if the work takes longer than a moment (hidden when stderr is
/// not a terminal).
pub fn spinner(msg: &str) -> ProgressBar {
    let pb = ProgressBar::new_spinner();
    pb.set_style(
        ProgressStyle::with_template("{spinner} {msg} [{elapsed}]").expect("valid template"),
    );
    pb.set_message(msg.to_owned());
    pb.enable_steady_tick(Duration::from_millis(120));
    pb
}

/// A progress bar over `len` steps.
pub fn bar(len: u64, msg: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} [{elapsed}<{eta}]")
            .expect("valid template")
            .progress_chars("=> "),
    );
    pb.set_message(msg.to_owned());
    pb
}

/// Parses `x,y,z`.
pub fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|t| t.trim().parse::<f32>().map_err(|e| format!("'{t}': {e}")))
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Vec3::new(*x, *y, *z)),
        _ => Err(format!("expected three finite numbers x,y,z, got '{s}'")),
    }
}

/// Parses `WxH` (or a single `N` for a square).
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let parse = |t: &str| t.trim().parse::<u32>().map_err(|e| format!("'{t}': {e}"));
    let (w, h) = match s.split_once(['x', 'X']) {
        Some((w, h)) => (parse(w)?, parse(h)?),
        None => {
            let n = parse(s)?;
            (n, n)
        }
    };
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!(
            "image size must be between 1 and 16384 per side, got {w}x{h}"
        ));
    }
    Ok((w, h))
}

pub use raypack::stats::median;

/// Runs `f` on a rayon pool of `threads` threads (0 = all cores).
pub fn with_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> Result<T> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    Ok(pool.install(f))
}

/// The GPU context for a command: `required` (`--backend gpu`) makes a missing adapter an
/// error; `refused` (`--backend cpu`, or env `RAYPACK_GPU=off`) skips the GPU; otherwise a
/// missing adapter falls back to the CPU with a one-line notice.
pub fn gpu_context(
    required: bool,
    refused: bool,
    adapter: Option<&str>,
) -> Result<Option<raypack::gpu::GpuContext>> {
    let off = std::env::var("RAYPACK_GPU").is_ok_and(|v| v == "off" || v == "0");
    if refused || (off && !required) {
        return Ok(None);
    }
    let opts = raypack::gpu::ContextOptions {
        adapter: adapter.map(str::to_owned),
        ..Default::default()
    };
    match raypack::gpu::GpuContext::new(&opts) {
        Ok(ctx) => Ok(Some(ctx)),
        Err(e) if !required => {
            eprintln!("note: no GPU ({e}); using the CPU");
            Ok(None)
        }
        Err(e) => Err(e).context("--backend gpu"),
    }
}

/// How a command's times were taken: GPU timestamps where the adapter has them, else the
/// wall clock around each submission.
pub fn timing_name(ctx: &raypack::gpu::GpuContext) -> &'static str {
    if ctx.has_timestamps() {
        "GPU timestamps"
    } else {
        "wall clock"
    }
}

/// The camera flags of `render` and `view`: each one given replaces the scene's camera's.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct CameraArgs {
    /// Camera position x,y,z.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub eye: Option<Vec3>,
    /// Point the camera looks at (and `view` orbits about), x,y,z.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub look_at: Option<Vec3>,
    /// Camera up vector, x,y,z.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub up: Option<Vec3>,
    /// Vertical field of view, degrees.
    #[arg(long)]
    pub fov: Option<f32>,
    /// Frame the scene so it fills the image (ignores the file's camera).
    #[arg(long)]
    pub fill: bool,
}

impl CameraArgs {
    pub fn overrides(&self) -> CameraOverrides {
        CameraOverrides {
            eye: self.eye,
            look_at: self.look_at,
            up: self.up,
            fov_deg: self.fov,
            fill: self.fill,
        }
    }
}
