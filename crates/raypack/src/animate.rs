//! The dynamic-scene frame loop: pose an animated glTF on the CPU, bring the BVH up to date
//! (refit, rebuild, or the automatic policy of [`UpdatePolicy`]), upload what changed to the
//! GPU, ray trace and shade there, hand the image to the caller — the split of work of
//! Günther, Popov, Seidel & Slusallek, *Realtime Ray Tracing on GPU with BVH-based Packet
//! Traversal* (RT 2007), §dynamic scenes: geometry and tree updated on the CPU every frame,
//! traversal on the GPU. Refitting and its rebuild trigger follow Wald, Boulos & Shirley,
//! *Ray Tracing Deformable Scenes using Dynamic Bounding Volume Hierarchies* (ACM TOG 2007).
//!
//! Every frame is timed stage by stage ([`FrameTiming`]). Without a GPU the frames are
//! rendered by [`render_cpu`] and `upload_ms` is 0.
//!
//! ```no_run
//! use raypack::animate::{AnimateOptions, animate};
//! let anim = raypack::scene::AnimatedScene::load("cesium_man.glb")?;
//! let opts = AnimateOptions { frames: 10, ..Default::default() };
//! let timings = animate(&anim, &opts, None, |_i, _image| Ok(()))?;
//! assert_eq!(timings.len(), 10);
//! # Ok::<(), raypack::Error>(())
//! ```
//!
//! Around the loop: [`PngWriter`] writes frames on background threads, [`summarize`] and
//! [`UpdateComparison`] reduce the timings (`raypack_lab::animate_plot` charts them).

mod instanced;
mod png_writer;
mod summary;

pub use instanced::{AnimInstances, animate_instanced};
pub use png_writer::PngWriter;
pub use raypack_bvh::refit::sah_cost_par;
pub use summary::{STAGES, StageFn, StageSummary, UpdateComparison, sah_drift_pct, summarize};

use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;
use raypack_bvh::Bvh;
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::refit::{BvhUpdater, UpdateKind, UpdatePolicy};
use raypack_gpu::{GpuContext, Kernel, SceneUpdate};
use raypack_scene::AnimatedScene;

use crate::Error;
use crate::camera::PinholeCamera;
use crate::gpu_render::GpuRenderer;
use crate::output::Image;
use crate::render::{Prepared, RenderOptions, render_cpu};

/// What to render.
#[derive(Clone, Debug)]
pub struct AnimateOptions {
    /// Animation index (see [`AnimatedScene::select`]).
    pub animation: usize,
    /// Frames per second: frame `i` shows time `i / fps`.
    pub fps: f32,
    /// Number of frames.
    pub frames: usize,
    /// How the tree is brought up to date each frame.
    pub policy: UpdatePolicy,
    /// Builder used for the first tree and for every rebuild.
    pub build: BuildConfig,
    /// Image size, shading, trace precision. The camera is framed once, on the first frame's
    /// pose (unless given explicitly), and kept for the whole sequence.
    pub render: RenderOptions,
    /// GPU traversal kernel.
    pub kernel: Kernel,
    /// Render every frame (default). `false` measures only posing and the BVH update (and
    /// the tree's SAH cost): no GPU work, no image, the sink is never called and
    /// `upload_ms`, `trace_shade_ms` and `write_ms` are 0.
    pub render_frames: bool,
    /// Read every rendered frame back and hand it to the sink (default). `false` (GPU only)
    /// traces and shades every frame and waits for the GPU to finish it, but reads nothing
    /// back and never calls the sink (`write_ms` is 0): the frame rate of update + upload +
    /// trace + shade alone. The CPU renderer makes the image anyway and ignores this.
    pub read_back: bool,
    /// With [`UpdatePolicy::Auto`]: run a triggered rebuild on a background thread and keep
    /// refitting the current tree until the new one is ready
    /// ([`BvhUpdater::with_background_rebuild`]); the frame that swaps it in (refitted to its
    /// own pose) reports [`UpdateKind::Rebuilt`]. Off (default): the rebuild runs inside the
    /// frame.
    pub async_rebuild: bool,
    /// Render only these frames of the sequence (strictly increasing, each below `frames`);
    /// `None`: all. Each looks as it does in a run of all of them ([`crate::shard`]).
    pub only: Option<Vec<usize>>,
    /// Build the tree afresh at every multiple of this many frames (`None`: at frame 0
    /// only), which bounds what a run starting mid-sequence replays ([`crate::shard`]).
    pub rebuild_every: Option<std::num::NonZeroUsize>,
}

impl Default for AnimateOptions {
    fn default() -> Self {
        Self {
            animation: 0,
            fps: 30.0,
            frames: 30,
            policy: UpdatePolicy::AUTO,
            build: BuildConfig::balanced(),
            render: RenderOptions {
                width: 256,
                height: 256,
                ..Default::default()
            },
            kernel: Kernel::Single,
            render_frames: true,
            read_back: true,
            async_rebuild: false,
            only: None,
            rebuild_every: None,
        }
    }
}

impl AnimateOptions {
    /// Checks values a user can get wrong.
    pub fn check(&self) -> Result<(), Error> {
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(Error::InvalidOption(format!(
                "frames per second must be a positive number, got {}",
                self.fps
            )));
        }
        if self.frames == 0 {
            return Err(Error::InvalidOption("at least one frame is needed".into()));
        }
        self.check_frames()?;
        self.render.check()
    }

    /// [`Self::check`], and that `anim` has the chosen animation.
    pub(crate) fn check_for(&self, anim: &AnimatedScene) -> Result<(), Error> {
        self.check()?;
        if self.animation >= anim.animations.len() {
            return Err(Error::InvalidOption(format!(
                "animation {} out of range: {} has {} animation(s)",
                self.animation,
                anim.name,
                anim.animations.len()
            )));
        }
        Ok(())
    }
}

/// Where one frame's time went, in milliseconds of wall time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameTiming {
    pub frame: usize,
    /// Animation time of the frame, seconds.
    pub time_s: f32,
    /// Posing the scene ([`AnimatedScene::pose_at`]) and gathering its triangles (in
    /// parallel, into the array reused from the previous frame).
    pub sample_ms: f64,
    /// Refit or rebuild (for `auto`, the refit and, when triggered, the rebuild — or, with
    /// [`AnimateOptions::async_rebuild`], starting it / swapping its tree in), and the tree's
    /// SAH cost (computed in parallel).
    pub update_bvh_ms: f64,
    /// CPU side of the GPU upload: leaf-ordering the triangles, shading data, and
    /// `queue.write_buffer` staging (the copy itself runs with the frame's first submit, so
    /// it lands in `trace_shade_ms`). 0 on the CPU path.
    pub upload_ms: f64,
    /// Rendering: primary rays, shading rays and resolve, including the upload's copies (they
    /// run with the frame's first submit) and the read-back of the pixels (none with
    /// [`AnimateOptions::read_back`] off: then up to the GPU finishing the frame).
    pub trace_shade_ms: f64,
    /// The caller's sink (writing the PNG; with a [`PngWriter`] only the sRGB conversion and
    /// the hand-off to its threads, including any wait for a free queue slot).
    pub write_ms: f64,
    /// Whether the tree was refitted or rebuilt.
    pub kind: UpdateKind,
    /// SAH cost of the tree after the update ([`raypack_bvh::Bvh::sah_cost_default`]).
    pub sah_cost: f32,
    /// The GPU buffers had to be recreated this frame (a rebuilt tree outgrew them).
    pub gpu_recreated: bool,
}

impl FrameTiming {
    /// All stages together.
    pub fn total_ms(&self) -> f64 {
        self.sample_ms + self.update_bvh_ms + self.upload_ms + self.trace_shade_ms + self.write_ms
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Frame `i`'s render and, with `opts.read_back`, its hand-over to `sink`, timed:
/// `(trace_shade_ms, write_ms)`, both 0 without `opts.render_frames`. `render` gives `None`
/// for a frame left on the GPU.
fn render_timed(
    opts: &AnimateOptions,
    i: usize,
    sink: &mut impl FnMut(usize, &Image) -> Result<(), Error>,
    render: impl FnOnce() -> Result<Option<Image>, Error>,
) -> Result<(f64, f64), Error> {
    if !opts.render_frames {
        return Ok((0.0, 0.0));
    }
    let t0 = Instant::now();
    let image = render()?;
    let trace_shade_ms = ms(t0);
    let mut write_ms = 0.0;
    if let Some(image) = image.filter(|_| opts.read_back) {
        let t0 = Instant::now();
        sink(i, &image)?;
        write_ms = ms(t0);
    }
    Ok((trace_shade_ms, write_ms))
}

/// Renders `opts.frames` frames of `anim` and passes each to `sink(frame_index, image)`;
/// returns every frame's [`FrameTiming`]. `gpu`: the context to render on, or `None` for the
/// CPU renderer. The first tree is built before frame 0 (not counted in any frame); frame 0
/// then goes through the same update as every other frame.
///
/// Errors: [`Error::InvalidOption`] for bad options or an animation index out of range, GPU
/// errors, and whatever `sink` returns (which stops the loop).
pub fn animate(
    anim: &AnimatedScene,
    opts: &AnimateOptions,
    gpu: Option<&GpuContext>,
    mut sink: impl FnMut(usize, &Image) -> Result<(), Error>,
) -> Result<Vec<FrameTiming>, Error> {
    opts.check_for(anim)?;
    let build = |t: &[[Vec3; 3]]| build_triangles(t, &opts.build);

    // Pose frame 0, build the first tree, frame the camera once.
    let mut scene = anim.scene();
    anim.pose_at(opts.animation, 0.0, &mut scene);
    let tris = scene.triangles();
    let new_updater =
        |t: &[[Vec3; 3]]| BvhUpdater::new(opts.policy, t, build).with_parallel_refit(true);
    let mut updater = new_updater(&tris);
    if opts.async_rebuild {
        let config = opts.build.clone();
        updater = updater.with_background_rebuild(move |t| build_triangles(t, &config));
    }
    let mut render = opts.render.clone();
    let cam = PinholeCamera::for_scene(&scene, &render.camera);
    render.camera.eye = Some(cam.eye);
    render.camera.look_at = Some(cam.eye + cam.forward);
    render.camera.up = Some(cam.up);
    render.camera.fov_deg = Some(2.0 * cam.tan_half_fov.atan().to_degrees());
    render.camera.fill = false;
    // Between updates the tree lives in `p` (the renderers read it there) and is refitted in
    // place: the updater holds it only during `update`.
    let mut p = Prepared {
        scene,
        tris,
        bvh: Bvh::default(),
        build_ms: 0.0,
    };
    updater.exchange(&mut p.bvh);
    let mut renderer = match gpu {
        Some(ctx) if opts.render_frames => {
            Some(GpuRenderer::new(ctx, &p, opts.kernel, render.trace)?)
        }
        _ => None,
    };

    let mut out = Vec::with_capacity(opts.frames);
    let mut timeline = crate::shard::TreeTimeline::new(opts);
    for i in opts.frames_to_render() {
        let t = i as f32 / opts.fps;
        let seek = timeline.seek(i, anim, opts, &mut p, &mut updater, new_updater);

        let t0 = Instant::now();
        anim.pose_at(opts.animation, t, &mut p.scene);
        let posed_ms = ms(t0);
        gather_triangles(&p.scene, &mut p.tris);
        let sample_ms = ms(t0);
        log::debug!(
            "frame {i}: pose {posed_ms:.2} ms, gather triangles {:.2} ms",
            sample_ms - posed_ms
        );

        let t0 = Instant::now();
        updater.exchange(&mut p.bvh);
        let kind = match updater.update(&p.tris, build) {
            _ if seek.rebuilt => UpdateKind::Rebuilt,
            k => k,
        };
        updater.exchange(&mut p.bvh);
        let sah_cost = updater.stats().cost;
        let update_bvh_ms = ms(t0) + seek.ms;
        log::debug!(
            "frame {i}: BVH {kind:?} {update_bvh_ms:.2} ms ({} nodes)",
            p.bvh.nodes.len()
        );

        let t0 = Instant::now();
        let gpu_recreated = match renderer.as_mut() {
            Some(r) => r.update(&p)? == SceneUpdate::Recreated,
            None => false,
        };
        let upload_ms = if renderer.is_some() { ms(t0) } else { 0.0 };

        let (trace_shade_ms, write_ms) = render_timed(opts, i, &mut sink, || {
            Ok(match &renderer {
                Some(r) if !opts.read_back => {
                    r.render_no_readback(&p, &render)?;
                    None
                }
                Some(r) => Some(r.render(&p, &render)?),
                None => Some(render_cpu(&p, &render)?),
            })
        })?;
        out.push(FrameTiming {
            frame: i,
            time_s: t,
            sample_ms,
            update_bvh_ms,
            upload_ms,
            trace_shade_ms,
            write_ms,
            kind,
            sah_cost,
            gpu_recreated,
        });
    }
    Ok(out)
}

/// `scene`'s triangles (`[positions[i0], positions[i1], positions[i2]]` per index triple, as
/// [`raypack_scene::Scene::triangles`]) into `out`, in parallel, reusing its allocation.
///
/// # Panics
/// If an index is out of range (a scene from [`AnimatedScene::scene`] never has one).
pub fn gather_triangles(scene: &raypack_scene::Scene, out: &mut Vec<[Vec3; 3]>) {
    let pos = &scene.positions;
    scene
        .indices
        .par_iter()
        .map(|t| t.map(|i| pos[i as usize]))
        .collect_into_vec(out);
}
