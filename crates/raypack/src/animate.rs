//! The dynamic-scene frame loop: pose an animated glTF on the CPU, bring the BVH up to date
//! (refit, rebuild, or the automatic policy of [`UpdatePolicy`]), upload what changed to the
//! GPU, ray trace and shade there, hand the image to the caller — the split of work of
//! Günther, Popov, Seidel & Slusallek, *Realtime Ray Tracing on GPU with BVH-based Packet
//! Traversal* (RT 2007), §dynamic scenes: geometry and tree updated on the CPU every frame,
//! traversal on the GPU. Refitting and its rebuild trigger follow Wald, Boulos & Shirley,
//! *Ray Tracing Deformable Scenes using Dynamic Bounding Volume Hierarchies* (ACM TOG 2007).
//!
//! Every frame is timed stage by stage ([`FrameTiming`]). Without a GPU the frames are
//! rendered by [`render_cpu`](crate::render_cpu) and `upload_ms` is 0.
//!
//! ```no_run
//! use raypack::animate::{AnimateOptions, animate};
//! let anim = raypack::scene::AnimatedScene::load("cesium_man.glb")?;
//! let opts = AnimateOptions { frames: 10, ..Default::default() };
//! let timings = animate(&anim, &opts, None, |_i, _image| Ok(()))?;
//! assert_eq!(timings.len(), 10);
//! # Ok::<(), raypack::Error>(())
//! ```

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;
use raypack_bvh::Bvh;
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::refit::{UpdateKind, UpdatePolicy};
use raypack_gpu::{GpuContext, Kernel, SceneUpdate};
use raypack_scene::AnimatedScene;

use crate::Error;
use crate::camera::PinholeCamera;
use crate::gpu_render::GpuRenderer;
use crate::output::Image;
use crate::plot::{Mark, Panel, Series};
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
    /// With [`UpdatePolicy::Auto`]: run a triggered rebuild on a background thread (over a
    /// copy of that frame's triangles) and keep refitting the current tree until the new one
    /// is ready; the frame that swaps it in (refitted to its own pose) reports
    /// [`UpdateKind::Rebuilt`]. Asynchronous BVH construction after Ize, Wald & Parker,
    /// *Asynchronous BVH Construction for Ray Tracing Dynamic Scenes on Parallel Multi-Core
    /// Architectures* (EGPGV 2007). Off (default): the rebuild runs inside the frame.
    pub async_rebuild: bool,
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
        }
    }
}

impl AnimateOptions {
    /// Checks values a user can get wrong.
    pub fn check(&self) -> Result<(), Error> {
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(Error::InvalidOption(format!(
                "--fps must be a positive number, got {}",
                self.fps
            )));
        }
        if self.frames == 0 {
            return Err(Error::InvalidOption("at least one frame is needed".into()));
        }
        if self.render.width == 0 || self.render.height == 0 {
            return Err(Error::InvalidOption(
                "image size must be at least 1x1".into(),
            ));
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
    opts.check()?;
    if opts.animation >= anim.animations.len() {
        return Err(Error::InvalidOption(format!(
            "animation {} out of range: {} has {} animation(s)",
            opts.animation,
            anim.name,
            anim.animations.len()
        )));
    }
    let build = |t: &[[Vec3; 3]]| build_triangles(t, &opts.build);

    // Pose frame 0, build the first tree, frame the camera once.
    let mut scene = anim.scene();
    anim.pose_at(opts.animation, 0.0, &mut scene);
    let tris = scene.triangles();
    // The tree stays in `p` and is refitted in place (leaves in parallel).
    let first = build(&tris);
    let mut updater = TreeUpdater::new(opts.policy, opts.async_rebuild, &first);
    let mut render = opts.render.clone();
    let cam = PinholeCamera::for_scene(&scene, &render.camera);
    render.camera.eye = Some(cam.eye);
    render.camera.look_at = Some(cam.eye + cam.forward);
    render.camera.up = Some(cam.up);
    render.camera.fov_deg = Some(2.0 * cam.tan_half_fov.atan().to_degrees());
    render.camera.fill = false;
    let mut p = Prepared {
        scene,
        tris,
        bvh: first,
        build_ms: 0.0,
    };
    let mut renderer = match gpu {
        Some(ctx) if opts.render_frames => {
            Some(GpuRenderer::new(ctx, &p, opts.kernel, render.trace)?)
        }
        _ => None,
    };

    let mut out = Vec::with_capacity(opts.frames);
    for i in 0..opts.frames {
        let t = i as f32 / opts.fps;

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
        let (kind, sah_cost) = updater.update(&mut p.bvh, &p.tris, &opts.build);
        let update_bvh_ms = ms(t0);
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

        let (mut trace_shade_ms, mut write_ms) = (0.0, 0.0);
        if opts.render_frames {
            let t0 = Instant::now();
            let image = match &renderer {
                Some(r) if !opts.read_back => {
                    r.render_no_readback(&p, &render)?;
                    None
                }
                Some(r) => Some(r.render(&p, &render)?),
                None => Some(render_cpu(&p, &render)?),
            };
            trace_shade_ms = ms(t0);

            if let Some(image) = image.filter(|_| opts.read_back) {
                let t0 = Instant::now();
                sink(i, &image)?;
                write_ms = ms(t0);
            }
        }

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

/// SAH cost of `bvh` with `C_trav = C_isect = 1`, equal to [`Bvh::sah_cost_default`] (up to
/// the order of the f64 sum) for a tree whose every node is reachable from the root, as the
/// builders make them: the sum over all nodes runs in parallel instead of walking the tree.
pub fn sah_cost_par(bvh: &Bvh) -> f32 {
    let Some(root) = bvh.nodes.first() else {
        return 0.0;
    };
    let root_area = f64::from(root.aabb().half_area());
    if root_area.is_nan() || root_area <= 0.0 {
        return 0.0;
    }
    let sum: f64 = bvh
        .nodes
        .par_iter()
        .with_min_len(4096)
        .map(|n| f64::from(n.aabb().half_area()) * f64::from(n.count.max(1)))
        .sum();
    (sum / root_area) as f32
}

/// [`Bvh::refit_par`] to `tris`, returning the refitted tree's SAH cost as [`sah_cost_par`]
/// does, summed in the refit's own pass over the nodes ([`Bvh::refit_par_area_sum`]) instead
/// of a second one.
fn refit_and_cost(bvh: &mut Bvh, tris: &[[Vec3; 3]]) -> f32 {
    let sum = bvh.refit_par_area_sum(tris);
    let Some(root) = bvh.nodes.first() else {
        return 0.0;
    };
    let root_area = f64::from(root.aabb().half_area());
    if root_area.is_nan() || root_area <= 0.0 {
        return 0.0;
    }
    (sum / root_area) as f32
}

/// The per-frame tree update of [`animate`]: [`UpdatePolicy`]'s refit / rebuild / auto with
/// the same rule as [`raypack_bvh::refit::BvhUpdater`] (rebuild when the refitted cost
/// exceeds `(1 + threshold)` × the cost right after the last rebuild), with a parallel refit
/// that sums the SAH cost in the same pass ([`refit_and_cost`]), and optionally asynchronous rebuilds
/// (see [`AnimateOptions::async_rebuild`]).
struct TreeUpdater {
    policy: UpdatePolicy,
    async_rebuild: bool,
    rebuild_cost: f32,
    /// A background rebuild in flight: its tree and that tree's SAH cost when built.
    pending: Option<Receiver<(Bvh, f32)>>,
    /// The rayon pool background rebuilds run on (half the cores), made on first use: on the
    /// global pool, the frame loop's parallel loops would queue behind the builder's tasks.
    pool: Option<Arc<rayon::ThreadPool>>,
}

impl TreeUpdater {
    fn new(policy: UpdatePolicy, async_rebuild: bool, first: &Bvh) -> Self {
        Self {
            policy,
            async_rebuild: async_rebuild && matches!(policy, UpdatePolicy::Auto { .. }),
            rebuild_cost: sah_cost_par(first),
            pending: None,
            pool: None,
        }
    }

    /// Brings `bvh` up to date with `tris`; what was done and the tree's SAH cost after it.
    fn update(
        &mut self,
        bvh: &mut Bvh,
        tris: &[[Vec3; 3]],
        config: &BuildConfig,
    ) -> (UpdateKind, f32) {
        if bvh.prim_indices.len() != tris.len() {
            self.pending = None;
            return self.rebuild(bvh, tris, config);
        }
        let threshold = match self.policy {
            UpdatePolicy::Rebuild => return self.rebuild(bvh, tris, config),
            UpdatePolicy::Refit => None,
            UpdatePolicy::Auto { threshold } => Some(threshold.max(0.0)),
        };
        // A finished background build: refit it to this frame's pose and swap it in.
        if let Some(rx) = &self.pending {
            match rx.try_recv() {
                Ok((fresh, cost)) => {
                    self.pending = None;
                    *bvh = fresh;
                    self.rebuild_cost = cost;
                    return (UpdateKind::Rebuilt, refit_and_cost(bvh, tris));
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => {}
                Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    log::warn!("background BVH rebuild ended without a tree; refitting on");
                    self.pending = None;
                }
            }
        }
        let cost = refit_and_cost(bvh, tris);
        match threshold {
            Some(t) if cost > (1.0 + t) * self.rebuild_cost => {
                if !self.async_rebuild {
                    return self.rebuild(bvh, tris, config);
                }
                if self.pending.is_none() {
                    self.spawn_rebuild(tris.to_vec(), config.clone());
                }
                (UpdateKind::Refit, cost)
            }
            _ => (UpdateKind::Refit, cost),
        }
    }

    fn rebuild(
        &mut self,
        bvh: &mut Bvh,
        tris: &[[Vec3; 3]],
        config: &BuildConfig,
    ) -> (UpdateKind, f32) {
        *bvh = build_triangles(tris, config);
        self.rebuild_cost = sah_cost_par(bvh);
        (UpdateKind::Rebuilt, self.rebuild_cost)
    }

    /// Builds over `tris` on a new thread, on a rayon pool of its own (see `pool`). The
    /// thread is detached: a build still running when the loop ends finishes on its own and
    /// its tree is dropped.
    fn spawn_rebuild(&mut self, tris: Vec<[Vec3; 3]>, config: BuildConfig) {
        if self.pool.is_none() {
            let threads = std::thread::available_parallelism().map_or(1, |n| (n.get() / 2).max(1));
            match rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(|k| format!("raypack rebuild {k}"))
                .build()
            {
                Ok(p) => self.pool = Some(Arc::new(p)),
                Err(e) => log::warn!("no rebuild pool ({e}); building on the global pool"),
            }
        }
        let pool = self.pool.clone();
        let (tx, rx) = sync_channel(1);
        let started = std::thread::Builder::new()
            .name("raypack bvh rebuild".into())
            .spawn(move || {
                let t0 = Instant::now();
                let bvh = match &pool {
                    Some(p) => p.install(|| build_triangles(&tris, &config)),
                    None => build_triangles(&tris, &config),
                };
                let cost = sah_cost_par(&bvh);
                log::debug!("background rebuild: {:.1} ms", ms(t0));
                let _ = tx.send((bvh, cost));
            });
        match started {
            Ok(_) => self.pending = Some(rx),
            Err(e) => log::warn!("cannot start a background rebuild ({e}); refitting on"),
        }
    }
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

/// One frame queued for a [`PngWriter`] thread: where, the sRGB bytes, width, height.
type PngJob = (PathBuf, Vec<u8>, u32, u32);

/// Writes PNG frames on background threads, off the frame loop's critical path: the caller
/// converts each image to sRGB bytes (in parallel) and queues it; `threads` workers encode and
/// write. The queue is bounded (`queue` frames), so a loop that renders faster than the disk
/// and encoders keep up waits in [`submit`](Self::submit) — that wait is part of the frame's
/// `write_ms`, so the measured frame rate is one the writers sustain. Every file is written
/// to a temporary name in its folder and renamed, as [`crate::output::write_image`] does.
#[derive(Debug)]
pub struct PngWriter {
    tx: Option<SyncSender<PngJob>>,
    workers: Vec<JoinHandle<()>>,
    error: Arc<Mutex<Option<Error>>>,
    inputs: Vec<PathBuf>,
}

impl PngWriter {
    /// `threads` encoder threads (at least 1) behind a queue of `queue` frames (at least 1).
    /// `inputs`: the scene's files, which no frame may replace.
    pub fn new(threads: usize, queue: usize, inputs: Vec<PathBuf>) -> Self {
        let (tx, rx) = sync_channel::<PngJob>(queue.max(1));
        let rx = Arc::new(Mutex::new(rx));
        let error = Arc::new(Mutex::new(None));
        let workers = (0..threads.max(1))
            .map(|k| {
                let (rx, error) = (Arc::clone(&rx), Arc::clone(&error));
                std::thread::Builder::new()
                    .name(format!("raypack png {k}"))
                    .spawn(move || png_worker(&rx, &error))
            })
            .filter_map(|w| match w {
                Ok(w) => Some(w),
                Err(e) => {
                    log::warn!("cannot start a PNG writer thread: {e}");
                    None
                }
            })
            .collect();
        Self {
            tx: Some(tx),
            workers,
            error,
            inputs,
        }
    }

    /// Converts `image` to sRGB bytes and queues it for `path` (waits while the queue is
    /// full). Returns the first error a writer thread met, if any, so that a failing disk
    /// stops the loop.
    pub fn submit(&self, image: &Image, path: PathBuf) -> Result<(), Error> {
        self.take_error()?;
        crate::output::check_not_input(&path, &self.inputs)?;
        let rgb: Vec<u8> = image
            .color
            .par_iter()
            .flat_map_iter(|c| c.map(crate::output::linear_to_srgb8))
            .collect();
        let job = (path, rgb, image.width, image.height);
        let sent = match (&self.tx, self.workers.is_empty()) {
            (Some(tx), false) => tx.send(job).map_err(|e| e.0),
            _ => Err(job),
        };
        if let Err((path, rgb, w, h)) = sent {
            // No writer thread: write here.
            write_png_bytes(&path, &rgb, w, h)?;
        }
        Ok(())
    }

    /// Waits until every queued frame is written; the first error any writer met.
    pub fn finish(mut self) -> Result<(), Error> {
        self.tx = None;
        for w in self.workers.drain(..) {
            if w.join().is_err() {
                return Err(Error::Output {
                    path: PathBuf::from("(PNG writer thread)"),
                    reason: "a PNG writer thread panicked".into(),
                });
            }
        }
        self.take_error()
    }

    fn take_error(&self) -> Result<(), Error> {
        let mut e = self
            .error
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        e.take().map_or(Ok(()), Err)
    }
}

impl Drop for PngWriter {
    fn drop(&mut self) {
        self.tx = None;
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

fn png_worker(rx: &Mutex<Receiver<PngJob>>, error: &Mutex<Option<Error>>) {
    loop {
        let job = {
            let rx = rx.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            rx.recv()
        };
        let Ok((path, rgb, w, h)) = job else { return };
        if let Err(e) = write_png_bytes(&path, &rgb, w, h) {
            let mut slot = error
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            slot.get_or_insert(e);
        }
    }
}

/// Encodes sRGB bytes as a PNG at `path` (via a temporary file in the same folder, renamed).
fn write_png_bytes(path: &Path, rgb: &[u8], w: u32, h: u32) -> Result<(), Error> {
    crate::output::write_rgb8_png_atomically(path, rgb, w, h).map_err(|reason| Error::Output {
        path: path.to_owned(),
        reason,
    })
}

/// Mean and median of one stage over the frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StageSummary {
    pub mean_ms: f64,
    pub median_ms: f64,
}

impl StageSummary {
    /// Summary of `values` (NaN for an empty list).
    pub fn of(values: impl IntoIterator<Item = f64>) -> Self {
        let mut v: Vec<f64> = values.into_iter().collect();
        if v.is_empty() {
            return Self {
                mean_ms: f64::NAN,
                median_ms: f64::NAN,
            };
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median_ms = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        Self {
            mean_ms: v.iter().sum::<f64>() / n as f64,
            median_ms,
        }
    }
}

/// Reads one stage's milliseconds from a [`FrameTiming`].
pub type StageFn = fn(&FrameTiming) -> f64;

/// The stages of [`FrameTiming`] by name, in order, with a function reading each.
pub const STAGES: [(&str, StageFn); 6] = [
    ("sample", |f| f.sample_ms),
    ("update_bvh", |f| f.update_bvh_ms),
    ("upload", |f| f.upload_ms),
    ("trace_shade", |f| f.trace_shade_ms),
    ("write", |f| f.write_ms),
    ("total", FrameTiming::total_ms),
];

/// Per-stage summaries of a run, in the order of [`STAGES`].
pub fn summarize(frames: &[FrameTiming]) -> Vec<(&'static str, StageSummary)> {
    STAGES
        .iter()
        .map(|(name, f)| (*name, StageSummary::of(frames.iter().map(f))))
        .collect()
}

/// Refit vs rebuild vs auto on the same frames: the numbers of the dynamic-scene table.
#[derive(Clone, Debug, PartialEq)]
pub struct UpdateComparison {
    /// Mean [`FrameTiming::total_ms`] of the refit, rebuild and auto runs.
    pub mean_frame_ms: [f64; 3],
    /// Mean [`FrameTiming::update_bvh_ms`] of the three runs.
    pub mean_update_ms: [f64; 3],
    /// Largest SAH excess of the refitted tree over the rebuilt one at the same frame, in %
    /// (`max_i (refit_i / rebuild_i - 1) · 100`).
    pub sah_drift_max_pct: f64,
    /// Mean of that excess over the frames, in %.
    pub sah_drift_mean_pct: f64,
    /// Frames the auto policy rebuilt.
    pub auto_rebuilds: usize,
}

/// Per-frame SAH excess of `refit` over `rebuild` in % (frames paired by index; the shorter
/// run sets the length).
pub fn sah_drift_pct(refit: &[FrameTiming], rebuild: &[FrameTiming]) -> Vec<f64> {
    refit
        .iter()
        .zip(rebuild)
        .map(|(a, b)| (f64::from(a.sah_cost) / f64::from(b.sah_cost) - 1.0) * 100.0)
        .collect()
}

impl UpdateComparison {
    /// The comparison of three runs of the same frames.
    pub fn of(refit: &[FrameTiming], rebuild: &[FrameTiming], auto: &[FrameTiming]) -> Self {
        let mean = |v: &[FrameTiming], f: StageFn| StageSummary::of(v.iter().map(f)).mean_ms;
        let runs = [refit, rebuild, auto];
        let drift = sah_drift_pct(refit, rebuild);
        Self {
            mean_frame_ms: runs.map(|r| mean(r, FrameTiming::total_ms)),
            mean_update_ms: runs.map(|r| mean(r, |f| f.update_bvh_ms)),
            sah_drift_max_pct: drift.iter().copied().fold(f64::NAN, f64::max),
            sah_drift_mean_pct: StageSummary::of(drift).mean_ms,
            auto_rebuilds: auto
                .iter()
                .filter(|f| f.kind == UpdateKind::Rebuilt)
                .count(),
        }
    }
}

/// The dynamic-scene plot: SAH cost over frames (with the frames the `auto` run rebuilt
/// marked) and frame time over frames, one line per run. `runs` = (label, frames); a run
/// labelled starting with `auto` gets its rebuilds marked. The time axis is logarithmic when
/// the slowest frame is more than 10× the fastest. `title` heads both panels.
pub fn comparison_panels(title: &str, runs: &[(String, &[FrameTiming])]) -> Vec<Panel> {
    let line = |label: &str, frames: &[FrameTiming], y: StageFn| {
        Series::new(
            label,
            frames.iter().map(|f| (f.frame as f64, y(f))).collect(),
            Mark::Line,
        )
    };
    let mut sah = Panel {
        title: format!("{title}: SAH cost over frames"),
        x_label: "frame".into(),
        y_label: "SAH cost (C_trav = C_isect = 1)".into(),
        ..Default::default()
    };
    let mut time = Panel {
        title: format!("{title}: frame time over frames"),
        x_label: "frame".into(),
        y_label: "ms per frame".into(),
        ..Default::default()
    };
    for (label, frames) in runs {
        sah.series
            .push(line(label, frames, |f| f64::from(f.sah_cost)));
        time.series.push(line(label, frames, FrameTiming::total_ms));
    }
    for (label, frames) in runs.iter().filter(|(l, _)| l.starts_with("auto")) {
        let rebuilt: Vec<(f64, f64)> = frames
            .iter()
            .filter(|f| f.kind == UpdateKind::Rebuilt)
            .map(|f| (f.frame as f64, f64::from(f.sah_cost)))
            .collect();
        if !rebuilt.is_empty() {
            sah.series.push(Series::new(
                format!("{label}: rebuilt frames"),
                rebuilt,
                Mark::Points,
            ));
        }
    }
    let times = runs
        .iter()
        .flat_map(|(_, f)| f.iter().map(FrameTiming::total_ms))
        .filter(|t| t.is_finite() && *t > 0.0);
    let (lo, hi) = times.fold((f64::INFINITY, 0.0f64), |(lo, hi), t| {
        (lo.min(t), hi.max(t))
    });
    time.log_y = hi > 10.0 * lo;
    vec![sah, time]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(i: usize, sah: f32, kind: UpdateKind, update_ms: f64) -> FrameTiming {
        FrameTiming {
            frame: i,
            time_s: i as f32 / 30.0,
            sample_ms: 1.0,
            update_bvh_ms: update_ms,
            upload_ms: 0.0,
            trace_shade_ms: 0.0,
            write_ms: 0.0,
            kind,
            sah_cost: sah,
            gpu_recreated: false,
        }
    }

    #[test]
    fn comparison_of_three_runs() {
        use UpdateKind::{Rebuilt, Refit};
        let refit = [frame(0, 10.0, Refit, 1.0), frame(1, 13.0, Refit, 3.0)];
        let rebuild = [frame(0, 10.0, Rebuilt, 9.0), frame(1, 10.0, Rebuilt, 11.0)];
        let auto = [frame(0, 10.0, Refit, 1.0), frame(1, 10.0, Rebuilt, 11.0)];
        let c = UpdateComparison::of(&refit, &rebuild, &auto);
        let d = sah_drift_pct(&refit, &rebuild);
        assert!(
            d.len() == 2 && d[0] == 0.0 && (d[1] - 30.0).abs() < 1e-9,
            "{d:?}"
        );
        assert!((c.sah_drift_max_pct - 30.0).abs() < 1e-4);
        assert!((c.sah_drift_mean_pct - 15.0).abs() < 1e-4);
        assert_eq!(c.mean_update_ms, [2.0, 10.0, 6.0]);
        assert_eq!(c.mean_frame_ms, [3.0, 11.0, 7.0]);
        assert_eq!(c.auto_rebuilds, 1);

        let runs: Vec<(String, &[FrameTiming])> = vec![
            ("refit".into(), &refit[..]),
            ("rebuild".into(), &rebuild[..]),
            ("auto:0.2".into(), &auto[..]),
        ];
        let panels = comparison_panels("t", &runs);
        assert_eq!(panels.len(), 2);
        // Three lines plus the auto run's rebuilt frame on the SAH panel.
        assert_eq!(panels[0].series.len(), 4);
        assert_eq!(panels[0].series[3].points, [(1.0, 10.0)]);
        assert_eq!(panels[1].series[1].points, [(0.0, 10.0), (1.0, 12.0)]);
        // 2 ms to 12 ms: within 10x, a linear time axis.
        assert!(!panels[1].log_y);
    }
}
