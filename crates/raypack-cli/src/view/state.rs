//! One viewer, window or offscreen: the scene on the GPU, the camera, the switches, the
//! accumulation, and what one frame does (trace its work, then draw).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::ValueEnum;
use raypack::bvh::build::BuildConfig;
use raypack::gpu::GpuContext;
use raypack::path::tonemap::ToneMap;
use raypack::{Prepared, Shading};

use super::ViewArgs;
use super::accum::{Accumulator, FrameKey, Meter, Settings, Work, millions};
use super::camera::Controller;
use super::keys::Action;
use super::present::Presenter;
use super::trace::{FrameTracer, shading};
use crate::common::{self, DEFAULT_SCENE};
use crate::path_args::EnvArg;

/// Loads and prepares the scene of `args`, with the BVH `render` builds.
pub fn prepare(args: &ViewArgs) -> Result<Prepared> {
    let spec = args.scene.as_deref().unwrap_or(DEFAULT_SCENE);
    let mut scene = common::load_scene(spec)?;
    if let Some((env, file)) = args.path.environment()? {
        scene.environment = Some(env);
        scene.source.push(file);
    }
    if let Some(s) = &args.screenshot {
        raypack::output::check_not_input(s, &scene.source)?;
    }
    if let Some(i) = args.camera
        && i >= scene.cameras.len()
    {
        anyhow::bail!(
            "--camera {i}: the scene has {} camera(s)",
            scene.cameras.len()
        );
    }
    Ok(Prepared::new(scene, &BuildConfig::balanced()))
}

/// The name clap gives a `ValueEnum` value on the command line.
fn flag<T: ValueEnum>(v: &T) -> String {
    v.to_possible_value()
        .map_or_else(String::new, |p| p.get_name().to_owned())
}

/// What a key asks of the window beyond the viewer's own state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Request {
    Quit,
    Screenshot,
}

#[derive(Debug)]
pub struct Viewer {
    pub tracer: FrameTracer,
    pub presenter: Presenter,
    pub acc: Accumulator,
    pub settings: Settings,
    /// The last settings that traced: a switch the device refuses goes back to them.
    good: Settings,
    pub camera: Controller,
    home: Controller,
    pub meter: Meter,
    args: ViewArgs,
    /// Screenshots taken with the key so far.
    shots: u32,
}

impl Viewer {
    /// The viewer of `args` on `ctx`, presenting into `format`.
    pub fn new(
        ctx: &GpuContext,
        prepared: Prepared,
        args: &ViewArgs,
        format: wgpu::TextureFormat,
    ) -> Result<Self> {
        let mut opts = args.render_args().render_options()?;
        opts.ao_samples = args.ao_samples;
        args.path.configure(&mut opts, true, true);
        args.path.light_bare_scene(&prepared.scene, &mut opts);
        let mut camera = Controller::for_scene(&prepared, &opts.camera);
        if let Some(i) = args.camera {
            // `prepare` checked the index.
            camera.select(&prepared, i);
        }
        let settings = Settings {
            kernel: args.kernel,
            shading: args.shading,
            precision: args.precision,
            exposure: args.path.exposure,
        };
        let acc = Accumulator::new(opts.path.spp);
        let tracer = FrameTracer::new(ctx, prepared, opts)?;
        let presenter = Presenter::new(ctx.device(), format)?;
        Ok(Self {
            tracer,
            presenter,
            acc,
            settings,
            good: settings,
            home: camera.clone(),
            camera,
            meter: Meter::default(),
            args: args.clone(),
            shots: 0,
        })
    }

    pub fn key(&self, size: (u32, u32)) -> FrameKey {
        FrameKey::new(self.camera.overrides(), size, &self.settings)
    }

    /// Traces this frame's work at `size`; returns the camera rays it traced. A switch the
    /// device cannot run is reported and undone.
    pub fn advance(&mut self, size: (u32, u32)) -> Result<u64> {
        let key = self.key(size);
        let work = self.acc.plan(&key);
        match self.tracer.trace(&key, work) {
            Ok(()) => {
                self.acc.traced(work);
                self.good = self.settings;
                let pixels = u64::from(size.0) * u64::from(size.1);
                Ok(match work {
                    Work::Samples { count, .. } => pixels * u64::from(count),
                    Work::Whole => pixels,
                    Work::Nothing => 0,
                })
            }
            Err(e) if self.settings != self.good => {
                log::error!("{e:#}; back to {}", self.good.describe());
                eprintln!("cannot switch: {e:#}");
                self.settings = self.good;
                self.acc.restart();
                Ok(0)
            }
            Err(e) => Err(e),
        }
    }

    /// The tone mapping of the shown image: `render`'s for the same flags.
    pub fn tone(&self) -> ToneMap {
        let mut t = self.args.path.tone_map(shading(self.settings.shading));
        t.exposure = self.settings.exposure;
        t
    }

    /// Records the present pass of the current image into `target` (of `size`).
    pub fn draw(
        &self,
        enc: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        size: (u32, u32),
    ) {
        let key = self.key(size);
        if let Some(shown) = self.tracer.shown(&key, self.acc.spp()) {
            let ctx = self.tracer.context();
            self.presenter
                .draw(ctx, enc, target, size, &shown, self.tone());
        }
    }

    /// Does what `action` asks of the viewer; returns what it asks of the window.
    pub fn act(&mut self, action: Action, size: (u32, u32)) -> Option<Request> {
        let p = self.tracer.prepared();
        match action {
            Action::Quit => return Some(Request::Quit),
            Action::Screenshot => return Some(Request::Screenshot),
            Action::ToggleMode => eprintln!("camera: {:?}", self.camera.toggle_mode()),
            Action::NextCamera => eprintln!("camera: {}", self.camera.next_camera(p, &self.home)),
            Action::ResetCamera => {
                let (mode, speed) = (self.camera.mode, self.camera.speed);
                self.camera = Controller {
                    mode,
                    speed,
                    ..self.home.clone()
                };
            }
            Action::PrintCamera => println!("{}", self.render_command(size)),
            Action::NextKernel => self.settings.next_kernel(),
            Action::NextShading => self.settings.next_shading(),
            Action::NextPrecision => self.settings.next_precision(),
            Action::Exposure(d) => self.settings.exposure += 0.5 * f32::from(d),
            Action::Help => eprint!("{}", super::keys::key_map_text()),
        }
        if matches!(
            action,
            Action::NextKernel | Action::NextShading | Action::NextPrecision
        ) {
            eprintln!("{}", self.settings.describe());
        }
        None
    }

    /// The `raypack render` command of the current view at `size`.
    pub fn render_command(&self, (w, h): (u32, u32)) -> String {
        let s = &self.settings;
        let path = &self.args.path;
        let spec = self.args.scene.as_deref().unwrap_or(DEFAULT_SCENE);
        let mut cmd = format!(
            "raypack render {spec} --size {w}x{h} {} --shading {} --kernel {} --precision {}",
            self.camera.render_flags(),
            flag(&s.shading),
            flag(&s.kernel),
            flag(&s.precision),
        );
        if shading(s.shading) == Shading::Path {
            cmd += &format!(
                " --spp {} --max-bounces {} --seed {}",
                self.acc.cap, path.max_bounces, path.seed
            );
            match &path.env {
                Some(EnvArg::Constant(c)) => cmd += &format!(" --env {},{},{}", c.x, c.y, c.z),
                Some(EnvArg::Map(file)) => cmd += &format!(" --env {}", file.display()),
                None => {}
            }
        } else if shading(s.shading) == Shading::Ao {
            cmd += &format!(" --ao-samples {}", self.args.ao_samples);
        }
        if s.exposure != 0.0 {
            cmd += &format!(" --exposure {}", s.exposure);
        }
        if let Some(t) = path.tonemap {
            cmd += &format!(" --tonemap {}", flag(&t));
        }
        cmd + " -o view.png"
    }

    /// The title bar: rates, samples, switches.
    pub fn title(&self) -> String {
        let (fps, mrays) = self.meter.rates();
        let spp = if self.settings.shading == crate::render_cmd::ShadingArg::Path {
            format!("{}/{} spp", self.acc.spp(), self.acc.cap)
        } else {
            "1 spp".into()
        };
        format!(
            "raypack view: {} | {fps:.1} FPS, {} Mrays/s, {spp} | {}",
            self.tracer.prepared().scene.name,
            millions(mrays),
            self.settings.describe()
        )
    }

    /// Where the next screenshot goes: `--screenshot`, else the first free
    /// `raypack-view-N.png`.
    pub fn screenshot_path(&mut self) -> PathBuf {
        if let Some(p) = &self.args.screenshot {
            return p.clone();
        }
        loop {
            self.shots += 1;
            let p = PathBuf::from(format!("raypack-view-{}.png", self.shots));
            if !p.exists() {
                return p;
            }
        }
    }

    /// The scene's input files (an output never replaces them).
    pub fn inputs(&self) -> &[PathBuf] {
        &self.tracer.prepared().scene.source
    }

    /// Saves `shot` to `path`, saying where.
    pub fn save(&self, shot: &super::present::Readback, path: &Path) -> Result<()> {
        shot.save(self.tracer.context(), path, self.inputs())
            .with_context(|| format!("screenshot {}", path.display()))?;
        eprintln!("screenshot: {}", path.display());
        Ok(())
    }
}
