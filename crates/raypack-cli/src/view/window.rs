//! The window: winit's event loop, a wgpu surface on an adapter that can present to it (the
//! same device then traces), mouse and keys, and the frames with their screenshots.
//!
//! A screenshot is read from the presented image. Where the surface allows `COPY_SRC` it is
//! the surface texture itself, copied to a buffer in the frame's submission before it is
//! presented; otherwise the frame is drawn into an offscreen texture that is copied onto the
//! surface texture (`COPY_DST`) and read; failing both, drawn twice. The log names the way.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use raypack::gpu::GpuContext;
use winit::application::ApplicationHandler;
use winit::dpi::{PhysicalPosition, PhysicalSize};
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::PhysicalKey;
use winit::window::{Window, WindowId};

use super::ViewArgs;
use super::keys::{self, HeldKeys};
use super::present::{self, Readback};
use super::state::{Request, Viewer, prepare};

/// How the presented pixels reach a screenshot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ShotSource {
    /// The surface texture (`COPY_SRC`).
    Surface,
    /// An offscreen texture, copied onto the surface texture (`COPY_DST`) every frame.
    Copied,
    /// An offscreen texture the frame is drawn into a second time.
    Redrawn,
}

/// Title bar refreshes at most this often.
const TITLE_EVERY: Duration = Duration::from_millis(250);
/// Longest time step the held keys move by (a stalled frame does not jump the camera).
const MAX_STEP: f32 = 0.1;

pub fn run(args: &ViewArgs) -> Result<i32> {
    let event_loop = EventLoop::new().map_err(|e| {
        anyhow!(
            "cannot open a window: {e} (no display: set DISPLAY or WAYLAND_DISPLAY, run under \
             xvfb-run, or use `raypack view --offscreen --frames N`)"
        )
    })?;
    let prepared = prepare(args)?;
    let mut app = App {
        args,
        prepared: Some(prepared),
        state: None,
        error: None,
    };
    event_loop
        .run_app(&mut app)
        .map_err(|e| anyhow!("the window's event loop failed: {e}"))?;
    if let Some(e) = app.error {
        return Err(e);
    }
    if let Some(s) = &app.state {
        let size = (s.config.width, s.config.height);
        println!("{}", s.viewer.render_command(size));
    }
    Ok(0)
}

struct App<'a> {
    args: &'a ViewArgs,
    prepared: Option<raypack::Prepared>,
    state: Option<Running>,
    error: Option<anyhow::Error>,
}

struct Running {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    viewer: Viewer,
    source: ShotSource,
    /// The offscreen texture of [`ShotSource::Copied`] and [`ShotSource::Redrawn`].
    offscreen: Option<wgpu::Texture>,
    held: HeldKeys,
    cursor: Option<PhysicalPosition<f64>>,
    /// Left button (turn) and right or middle button (pan) held.
    turning: bool,
    panning: bool,
    frames: u64,
    last: Instant,
    titled: Instant,
    shot_wanted: bool,
}

impl App<'_> {
    fn open(&mut self, el: &ActiveEventLoop) -> Result<Running> {
        let (w, h) = self.args.size();
        let attrs = Window::default_attributes()
            .with_title("raypack view")
            .with_inner_size(PhysicalSize::new(w, h))
            .with_resizable(true);
        let window = Arc::new(el.create_window(attrs).context("cannot open a window")?);
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::VULKAN,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let surface = instance
            .create_surface(window.clone())
            .context("cannot make a Vulkan surface for the window")?;
        let adapter = choose_adapter(&instance, &surface, self.args.adapter.as_deref())?;
        let ctx = GpuContext::from_adapter(adapter)?;
        let Some(adapter) = ctx.adapter() else {
            unreachable!("from_adapter keeps the adapter")
        };
        let caps = surface.get_capabilities(adapter);
        let Some(format) = present::FORMATS
            .into_iter()
            .find(|f| caps.formats.contains(f))
        else {
            bail!(
                "the window's surface offers {:?}; the viewer presents {:?}",
                caps.formats,
                present::FORMATS
            );
        };
        let (source, extra) = if caps.usages.contains(wgpu::TextureUsages::COPY_SRC) {
            (ShotSource::Surface, wgpu::TextureUsages::COPY_SRC)
        } else if caps.usages.contains(wgpu::TextureUsages::COPY_DST) {
            (ShotSource::Copied, wgpu::TextureUsages::COPY_DST)
        } else {
            (ShotSource::Redrawn, wgpu::TextureUsages::empty())
        };
        log::info!(
            "presenting {format:?} on {}; screenshots from {}",
            ctx.name(),
            match source {
                ShotSource::Surface => "the surface texture",
                ShotSource::Copied => "an offscreen texture copied onto the surface texture",
                ShotSource::Redrawn => "an offscreen texture drawn alongside the surface texture",
            }
        );
        let size = window.inner_size();
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | extra,
            format,
            color_space: Default::default(),
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode: if self.args.no_vsync {
                wgpu::PresentMode::AutoNoVsync
            } else {
                wgpu::PresentMode::AutoVsync
            },
            desired_maximum_frame_latency: 2,
            alpha_mode: caps.alpha_modes.first().copied().unwrap_or_default(),
            view_formats: vec![],
        };
        surface.configure(ctx.device(), &config);
        let prepared = self.prepared.take().context("the window opened twice")?;
        let viewer = Viewer::new(&ctx, prepared, self.args, format)?;
        if self.args.frames.is_none() {
            eprintln!("{}", super::after_help());
        }
        let now = Instant::now();
        Ok(Running {
            window,
            surface,
            config,
            viewer,
            source,
            offscreen: None,
            held: HeldKeys::default(),
            cursor: None,
            turning: false,
            panning: false,
            frames: 0,
            last: now,
            titled: now - TITLE_EVERY,
            shot_wanted: false,
        })
    }
}

/// The adapter for `surface`: one that can present to it, named like `wanted` (or
/// `RAYPACK_ADAPTER`) if given, a hardware one before a CPU one.
fn choose_adapter(
    instance: &wgpu::Instance,
    surface: &wgpu::Surface<'_>,
    wanted: Option<&str>,
) -> Result<wgpu::Adapter> {
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
    let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
    let wanted = wanted.map(str::to_owned).or_else(|| {
        std::env::var("RAYPACK_ADAPTER")
            .ok()
            .filter(|s| !s.is_empty())
    });
    let mut ok: Vec<wgpu::Adapter> = adapters
        .into_iter()
        .filter(|a| a.is_surface_supported(surface))
        .filter(|a| {
            wanted
                .as_ref()
                .is_none_or(|w| a.get_info().name.to_lowercase().contains(&w.to_lowercase()))
        })
        .collect();
    ok.sort_by_key(|a| a.get_info().device_type == wgpu::DeviceType::Cpu);
    ok.into_iter().next().ok_or_else(|| {
        let which = wanted.map_or_else(String::new, |w| format!(" named like '{w}'"));
        anyhow!(
            "no Vulkan adapter{which} can present to this window (adapters: {})",
            if names.is_empty() {
                "none".into()
            } else {
                names.join(", ")
            }
        )
    })
}

impl Running {
    fn size(&self) -> (u32, u32) {
        (self.config.width, self.config.height)
    }

    fn resize(&mut self, size: PhysicalSize<u32>) {
        if size.width == 0 || size.height == 0 {
            return;
        }
        self.config.width = size.width;
        self.config.height = size.height;
        self.surface
            .configure(self.viewer.tracer.context().device(), &self.config);
        self.offscreen = None;
        self.window.request_redraw();
    }

    /// True while frames have work: samples to add, a key held, frames or a screenshot due.
    fn busy(&self, limit: Option<u64>) -> bool {
        !self.viewer.acc.idle()
            || self.held.moving()
            || self.shot_wanted
            || limit.is_some_and(|n| self.frames < n)
    }

    /// One frame: move by the held keys, trace, draw, present, and the screenshot if due.
    /// Returns true once the last of `--frames` was presented.
    fn frame(&mut self, args: &ViewArgs) -> Result<bool> {
        let now = Instant::now();
        let dt = now.duration_since(self.last).as_secs_f32().min(MAX_STEP);
        self.last = now;
        let (mv, (yaw, pitch)) = self.held.motion();
        if mv != glam::Vec3::ZERO {
            let speed = self.viewer.camera.speed;
            self.viewer.camera.translate(mv * speed * dt);
        }
        if yaw != 0.0 || pitch != 0.0 {
            self.viewer.camera.turn(yaw * dt, pitch * dt);
        }
        let size = self.size();
        // The surface texture first: a frame that cannot be shown traces nothing either, so
        // that N presented frames hold N samples.
        let texture = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => {
                return Ok(false);
            }
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.resize(self.window.inner_size());
                return Ok(false);
            }
            wgpu::CurrentSurfaceTexture::Validation => bail!("the surface texture is invalid"),
        };
        let rays = self.viewer.advance(size)?;
        let last = args.frames.is_some_and(|n| self.frames + 1 >= n);
        let shot = self.shot_wanted || (last && args.screenshot.is_some());
        let ctx = self.viewer.tracer.context().clone();
        let device = ctx.device();
        if self.source != ShotSource::Surface && self.offscreen.is_none() {
            let t = present::offscreen_texture(device, self.config.format, size);
            self.offscreen = Some(t);
        }
        let mut enc = device.create_command_encoder(&Default::default());
        let view = texture.texture.create_view(&Default::default());
        let readback = match (&self.offscreen, self.source) {
            (Some(off), ShotSource::Copied) => {
                self.viewer
                    .draw(&mut enc, &off.create_view(&Default::default()), size);
                enc.copy_texture_to_texture(
                    off.as_image_copy(),
                    texture.texture.as_image_copy(),
                    off.size(),
                );
                shot.then(|| Readback::record(device, &mut enc, off))
            }
            (Some(off), ShotSource::Redrawn) => {
                self.viewer.draw(&mut enc, &view, size);
                shot.then(|| {
                    self.viewer
                        .draw(&mut enc, &off.create_view(&Default::default()), size);
                    Readback::record(device, &mut enc, off)
                })
            }
            _ => {
                self.viewer.draw(&mut enc, &view, size);
                shot.then(|| Readback::record(device, &mut enc, &texture.texture))
            }
        };
        ctx.queue().submit([enc.finish()]);
        self.window.pre_present_notify();
        ctx.queue().present(texture);
        if let Some(r) = readback {
            self.shot_wanted = false;
            let path = self.viewer.screenshot_path();
            self.viewer.save(&r, &path)?;
        }
        self.frames += 1;
        if rays > 0 {
            // Frames that only show the finished image again say nothing of the rate.
            self.viewer.meter.frame(Instant::now(), rays);
        }
        if now.duration_since(self.titled) >= TITLE_EVERY || self.viewer.acc.idle() {
            self.titled = now;
            self.window.set_title(&self.viewer.title());
        }
        Ok(last)
    }

    fn mouse_moved(&mut self, to: PhysicalPosition<f64>) {
        let Some(from) = self.cursor.replace(to) else {
            return;
        };
        let h = f64::from(self.config.height.max(1));
        let (dx, dy) = (((to.x - from.x) / h) as f32, ((to.y - from.y) / h) as f32);
        if self.turning {
            // A drag across the window's height turns half a circle.
            let k = std::f32::consts::PI;
            self.viewer.camera.turn(dx * k, -dy * k);
        } else if self.panning {
            self.viewer.camera.pan(dx, dy);
        } else {
            return;
        }
        self.window.request_redraw();
    }
}

impl ApplicationHandler for App<'_> {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.state.is_some() || self.error.is_some() {
            return;
        }
        match self.open(el) {
            Ok(s) => {
                s.window.request_redraw();
                self.state = Some(s);
            }
            Err(e) => {
                self.error = Some(e);
                el.exit();
            }
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        let Some(s) = self.state.as_mut() else {
            return;
        };
        match event {
            WindowEvent::CloseRequested => el.exit(),
            WindowEvent::Resized(size) => s.resize(size),
            WindowEvent::Focused(false) => s.held.clear(),
            WindowEvent::KeyboardInput { event, .. } => {
                let PhysicalKey::Code(code) = event.physical_key else {
                    return;
                };
                match event.state {
                    ElementState::Released => s.held.release(code),
                    ElementState::Pressed if keys::held(code).is_some() => s.held.press(code),
                    ElementState::Pressed if !event.repeat => {
                        let Some(action) = keys::action(code) else {
                            return;
                        };
                        match s.viewer.act(action, s.size()) {
                            Some(Request::Quit) => el.exit(),
                            Some(Request::Screenshot) => s.shot_wanted = true,
                            None => {}
                        }
                    }
                    ElementState::Pressed => {}
                }
                s.window.request_redraw();
            }
            WindowEvent::MouseInput { state, button, .. } => {
                let down = state == ElementState::Pressed;
                match button {
                    MouseButton::Left => s.turning = down,
                    MouseButton::Right | MouseButton::Middle => s.panning = down,
                    _ => {}
                }
            }
            WindowEvent::CursorMoved { position, .. } => s.mouse_moved(position),
            WindowEvent::CursorLeft { .. } => s.cursor = None,
            WindowEvent::MouseWheel { delta, .. } => {
                let steps = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => (p.y / 40.0) as f32,
                };
                s.viewer.camera.zoom(steps);
                s.window.request_redraw();
            }
            WindowEvent::RedrawRequested => match s.frame(self.args) {
                Ok(true) => el.exit(),
                Ok(false) => {}
                Err(e) => {
                    self.error = Some(e);
                    el.exit();
                }
            },
            _ => {}
        }
    }

    fn about_to_wait(&mut self, el: &ActiveEventLoop) {
        match &self.state {
            Some(s) if s.busy(self.args.frames) => {
                s.window.request_redraw();
                el.set_control_flow(ControlFlow::Poll);
            }
            _ => el.set_control_flow(ControlFlow::Wait),
        }
    }
}
