//! Speed ↔ accuracy: one knob at a time around the defaults (issue 5, items 3–4).
//!
//! [`run`] builds and traces the same rays under each [`Variant`] and measures, per row:
//! build time, throughput, SAH cost, the hit mismatch rate against the double-precision
//! reference ([`raypack_bvh::reference64`]), the share of rays whose `t` differs from the f64
//! `t` by more than [`T_REL_DIFF`] relative, and an image error. [`write_report`] writes
//! `tradeoff.md`, `tradeoff.png` and `tradeoff.json`.
//!
//! # Rays
//! Camera rays of a `width × height` image, plus [`TradeoffOptions::secondary_rays`]
//! cosine-distributed diffuse rays (closest hit, unbounded) from the f64 reference's primary
//! hit points, pushed off the surface by the integer-ULP method of Wächter & Binder
//! (*Ray Tracing Gems* ch. 6) — incoherent rays that start on a surface, where precision
//! matters most. Every variant traces the identical ray set, so the errors are comparable.
//!
//! # Error measures
//! - **mismatch rate**: rays classified *mismatch* by [`raypack_bvh::compare::classify`] —
//!   the classification `raypack verify` uses: ties (same `t`, another triangle at a shared
//!   edge; or a hit within `1e-5` barycentric of an edge against a miss) are not mismatches.
//! - **t > 1e-6 rel**: rays where exactly one side hits, or both hit with
//!   `|t − t₆₄| > 1e-6 · t₆₄`. Stricter than the mismatch test's `1e-5` with its ulp floor:
//!   it shows the plain f32 rounding of `t`, which differs between triangle tests.
//! - **image RMSE**: for the tracing knobs, the RMSE (linear units, all channels) of the
//!   eye-light image shaded from the variant's primary hits against the same image shaded from
//!   the f64 hits — it sees only primary-hit differences. For the samples-per-pixel knob, the
//!   RMSE of an ambient-occlusion render with *n* spp against a
//!   [`TradeoffOptions::reference_spp`] render (the same tracer; Monte-Carlo noise).
//!
//! Knobs that select nothing the active backend runs (GPU kernels and wgpu bounds checks on
//! the CPU backend) still get their row, measured with the CPU traversal and marked
//! `applies = false`; they are left out of the plot and the Pareto front.
//!
//! # Pareto front
//! Among the rows that apply, a row is on the front when no other row is at least as fast
//! *and* at most as wrong, with one of the two strictly better ([`pareto_front`]): speed is
//! Mrays/s, error is the mismatch rate (the spp rows: AO image RMSE, a front of their own).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::Vec3;
use raypack_bvh::build::{BuildConfig, Strategy, build_triangles};
use raypack_bvh::compare::{Agreement, classify};
use raypack_bvh::reference64::intersect_f64;
use raypack_bvh::traverse::{TraceOptions, TriangleTest, intersect};
use raypack_bvh::{Aabb, Bvh, Hit, Ray};
use raypack_gpu::{GpuContext, GpuScene, Kernel, Query, TimedWork, TraceConfig, Tracer};
use raypack_scene::Scene;
use serde::Serialize;

use crate::camera::{CameraOverrides, PinholeCamera};
use crate::output::{Image, check_not_input};
use crate::plot::{self, Mark, Panel, Series};
use crate::render::{
    BACKGROUND, Prepared, RenderOptions, Shading, cosine_direction, hash2, render_cpu, surface,
};
use crate::{Error, GpuRenderer};

/// The relative `t` threshold of the "t > 1e-6 rel" column.
pub const T_REL_DIFF: f64 = 1e-6;

/// Where an AO image RMSE of zero (or below this) sits on the plot's log axis (a flat,
/// unoccluded scene renders the same at every spp).
pub const RMSE_FLOOR: f64 = 1e-6;

/// Sizes of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct TradeoffOptions {
    /// Camera image (primary rays, the eye-light and AO images).
    pub width: u32,
    pub height: u32,
    /// Diffuse rays from primary hit points (cycling over the hit pixels).
    pub secondary_rays: usize,
    /// Samples per pixel of the spp knob's AO renders.
    pub spp: Vec<u32>,
    /// Samples per pixel of the AO reference image.
    pub reference_spp: u32,
    /// Untimed runs before the timed ones.
    pub warmup: u32,
    /// Timed runs; the median is reported.
    pub repeats: u32,
    /// Builds timed per BVH; the median is reported.
    pub build_repeats: u32,
}

impl Default for TradeoffOptions {
    /// 512×512 camera rays, 262,144 diffuse rays, spp 1…16 against 256.
    fn default() -> Self {
        Self {
            width: 512,
            height: 512,
            secondary_rays: 262_144,
            spp: vec![1, 2, 4, 8, 16],
            reference_spp: 256,
            warmup: 1,
            repeats: 5,
            build_repeats: 3,
        }
    }
}

impl TradeoffOptions {
    /// Tiny sizes for tests: 48×48 camera rays, 2,048 diffuse rays, spp 1…16 against 64,
    /// one warm-up and one timed run.
    pub fn quick() -> Self {
        Self {
            width: 48,
            height: 48,
            secondary_rays: 2048,
            spp: vec![1, 2, 4, 8, 16],
            reference_spp: 64,
            // One warm-up: the first dispatch of a new pipeline includes the driver's compile.
            warmup: 1,
            repeats: 1,
            build_repeats: 1,
        }
    }
}

/// Which backend traces.
#[derive(Clone, Copy, Debug)]
pub enum Backend<'a> {
    /// The CPU reference traversal on all cores of the ambient rayon pool.
    Cpu,
    /// The GPU kernels of this context.
    Gpu(&'a GpuContext),
}

/// What a variant changes, beyond the BVH build and the tracer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Measure {
    /// Trace the ray set, compare with the f64 reference.
    Hits,
    /// Render ambient occlusion with this many samples per pixel, compare with the reference.
    AoSpp(u32),
}

/// One configuration to measure.
#[derive(Clone, Debug)]
pub struct Variant {
    /// The knob varied (`builder`, `bins`, …, or `combination`).
    pub knob: &'static str,
    /// Its value, as shown.
    pub value: String,
    pub build: BuildConfig,
    /// GPU tracer settings; the CPU backend uses only `trace.options`.
    pub trace: TraceConfig,
    /// False when the knob selects nothing the backend runs (the row is measured with the
    /// backend's one tracer and kept out of the plot).
    pub applies: bool,
    pub measure: Measure,
    pub note: String,
}

/// The precision modes by name, as `--precision` maps them.
pub fn precision_modes() -> [(&'static str, TraceOptions); 3] {
    [
        ("standard", TraceOptions::default()),
        (
            "watertight",
            TraceOptions {
                test: TriangleTest::Watertight,
                conservative_slabs: false,
            },
        ),
        ("robust", TraceOptions::robust()),
    ]
}

/// The GPU kernels that exist (and this device runs), with their usual configuration.
pub fn kernels(ctx: Option<&GpuContext>) -> Vec<(&'static str, TraceConfig)> {
    let Some(ctx) = ctx else {
        return vec![("single", TraceConfig::default())];
    };
    let mut v = vec![
        ("plain", TraceConfig::for_kernel(Kernel::Plain, ctx)),
        ("single", TraceConfig::for_kernel(Kernel::Single, ctx)),
        ("packet", TraceConfig::for_kernel(Kernel::Packet, ctx)),
    ];
    if ctx.has_subgroups() {
        v.push(("subgroup", TraceConfig::for_kernel(Kernel::Subgroup, ctx)));
    }
    v
}

/// The variants: defaults, then one knob at a time, then the named combinations.
pub fn variants(backend: Backend<'_>, opts: &TradeoffOptions) -> Vec<Variant> {
    let gpu = matches!(backend, Backend::Gpu(_));
    let ctx = match backend {
        Backend::Gpu(c) => Some(c),
        Backend::Cpu => None,
    };
    let base_build = BuildConfig::balanced();
    let base_trace = TraceConfig::default();
    let v = |knob, value: String, build: BuildConfig, trace: TraceConfig| Variant {
        knob,
        value,
        build,
        trace,
        applies: true,
        measure: Measure::Hits,
        note: String::new(),
    };
    let mut out = vec![v(
        "default",
        format!(
            "{}, leaf {}, standard, single, bounds checks on",
            base_build.strategy, base_build.max_leaf_size
        ),
        base_build.clone(),
        base_trace,
    )];
    for s in Strategy::ALL {
        out.push(v(
            "builder",
            s.name().into(),
            base_build.clone().with_strategy(s),
            base_trace,
        ));
    }
    for bins in [4, 8, 16, 32, 64] {
        let mut row = v(
            "bins",
            bins.to_string(),
            base_build
                .clone()
                .with_strategy(Strategy::Binned3d)
                .with_bins(bins),
            base_trace,
        );
        row.note = "plain binned_3d (fixed bin count)".into();
        out.push(row);
    }
    for leaf in [1, 2, 4, 8, 16] {
        let mut b = base_build.clone();
        b.max_leaf_size = leaf;
        out.push(v("max leaf size", leaf.to_string(), b, base_trace));
    }
    for (name, o) in precision_modes() {
        out.push(v(
            "precision",
            name.into(),
            base_build.clone(),
            base_trace.with_options(o),
        ));
    }
    for (name, k) in kernels(ctx) {
        let mut row = v("kernel", name.into(), base_build.clone(), k);
        if !gpu {
            row.applies = false;
            row.value = "cpu reference".into();
            row.note = "GPU kernels need an adapter; the CPU has one traversal".into();
        }
        out.push(row);
    }
    let mut node = v(
        "node precision",
        "f32".into(),
        base_build.clone(),
        base_trace,
    );
    node.note = "only f32 child bounds exist (no quantised/f16 layout yet)".into();
    out.push(node);
    for on in [true, false] {
        let mut row = v(
            "bounds checks",
            if on { "on" } else { "off" }.into(),
            base_build.clone(),
            TraceConfig {
                bounds_checks: on,
                ..base_trace
            },
        );
        if !gpu {
            row.applies = false;
            row.note = "a wgpu shader setting; no effect on the CPU".into();
        }
        out.push(row);
    }
    for &spp in &opts.spp {
        let mut row = v("ao spp", spp.to_string(), base_build.clone(), base_trace);
        row.measure = Measure::AoSpp(spp);
        row.note = format!("vs {} spp", opts.reference_spp);
        out.push(row);
    }
    let mut fastest = base_build.clone().with_strategy(Strategy::Binned1d);
    fastest.max_leaf_size = 8;
    let mut row = v(
        "combination",
        "fastest".into(),
        fastest,
        TraceConfig {
            bounds_checks: false,
            ..base_trace
        },
    );
    row.note = "binned_1d + standard + leaf 8 + bounds checks off".into();
    out.push(row);
    let mut row = v(
        "combination",
        "most accurate".into(),
        BuildConfig::quality(),
        base_trace.with_options(TraceOptions::robust()),
    );
    row.note = "sweep_sah + robust".into();
    out.push(row);
    out.push(v("combination", "default".into(), base_build, base_trace));
    out
}

/// One measured row.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub knob: String,
    pub value: String,
    /// `gpu` or `cpu`.
    pub backend: String,
    pub applies: bool,
    pub build_ms: f64,
    pub mrays_per_s: f64,
    /// Rays traced per timed run.
    pub rays: u64,
    pub sah_cost: f64,
    /// Mismatches / rays (tracing knobs only).
    pub mismatch_rate: Option<f64>,
    pub mismatches: Option<usize>,
    pub ties: Option<usize>,
    /// Share of rays with a hit/miss disagreement or `|Δt| > 1e-6·t` (tracing knobs only).
    pub t_diff_rate: Option<f64>,
    pub rmse: f64,
    /// What the RMSE compares.
    pub rmse_vs: String,
    pub pareto: bool,
    /// Rows with the same configuration share one measurement (this index, in row order of
    /// first appearance), judged once for the Pareto front.
    pub measurement: usize,
    pub note: String,
}

/// A finished run.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub scene: String,
    pub triangles: usize,
    /// `gpu` or `cpu`.
    pub backend: String,
    /// The adapter (GPU backend) or the CPU and its thread count.
    pub device: String,
    /// How throughput was timed.
    pub timing: String,
    /// Filled in by the caller (the library has no calendar).
    pub date: String,
    pub command: String,
    pub width: u32,
    pub height: u32,
    pub primary_rays: usize,
    pub secondary_rays: usize,
    pub reference_spp: u32,
    /// Where zero-error rows sit on the plot's log axis: half of one mismatch in the ray set.
    pub zero_error_floor: f64,
    pub rows: Vec<Row>,
}

/// Progress: `(done, total, what is being measured now)`.
pub type Progress<'a> = &'a mut dyn FnMut(usize, usize, &str);

/// Indices of the non-dominated points among `(speed, error)` pairs: higher speed and lower
/// error are better; NaN points are never on the front. Equal points are all kept.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let ok = |p: &(f64, f64)| !(p.0.is_nan() || p.1.is_nan());
    (0..points.len())
        .filter(|&i| {
            let a = points[i];
            ok(&a)
                && !points
                    .iter()
                    .any(|b| ok(b) && b.0 >= a.0 && b.1 <= a.1 && (b.0 > a.0 || b.1 < a.1))
        })
        .collect()
}

/// Everything measured once and shared by the rows.
struct Fixture {
    prepared: Prepared,
    boxes: Vec<Aabb>,
    primary: Vec<Ray>,
    secondary: Vec<Ray>,
    all: Vec<Ray>,
    reference: Vec<Hit>,
    reference_image: Image,
}

impl Fixture {
    fn new(scene: Scene, opts: &TradeoffOptions) -> Self {
        let prepared = Prepared::new(scene, &BuildConfig::balanced());
        let boxes = prepared.tris.iter().map(|t| Aabb::from_points(t)).collect();
        let cam = PinholeCamera::for_scene(&prepared.scene, &CameraOverrides::default());
        let primary = cam.rays(opts.width, opts.height);
        let p = &prepared;
        let ref_primary = intersect_f64(&p.bvh, &p.tris, &primary);
        // Diffuse rays from the f64 hit points, cycling over the hit pixels.
        let hit_pixels: Vec<usize> = (0..primary.len())
            .filter(|&i| ref_primary[i].is_hit())
            .collect();
        let secondary: Vec<Ray> = if hit_pixels.is_empty() {
            Vec::new()
        } else {
            (0..opts.secondary_rays)
                .map(|k| {
                    let pix = hit_pixels[k % hit_pixels.len()];
                    let s = surface(p, &primary[pix], &ref_primary[pix]);
                    let (u1, u2) = hash2(pix as u32, (k / hit_pixels.len()) as u32 + 1_000);
                    Ray::infinite(s.position, cosine_direction(s.ns, u1, u2))
                })
                .collect()
        };
        let ref_secondary = intersect_f64(&p.bvh, &p.tris, &secondary);
        let reference_image = eyelight(p, &primary, &ref_primary, opts.width, opts.height);
        let all = [primary.as_slice(), secondary.as_slice()].concat();
        let reference = [ref_primary, ref_secondary].concat();
        Self {
            prepared,
            boxes,
            primary,
            secondary,
            all,
            reference,
            reference_image,
        }
    }
}

/// Eye-light shading (`albedo · |N·V|`, as `render`'s eyelight mode) of given primary hits.
fn eyelight(p: &Prepared, rays: &[Ray], hits: &[Hit], width: u32, height: u32) -> Image {
    let mut image = Image::new(width, height);
    for (pix, (ray, hit)) in rays.iter().zip(hits).enumerate() {
        image.color[pix] = if hit.is_hit() && (hit.prim as usize) < p.tris.len() {
            let s = surface(p, ray, hit);
            (s.albedo * s.ns.dot(-ray.d().normalize()).abs() + s.emission).to_array()
        } else {
            BACKGROUND
        };
    }
    image
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// A built tree (with its GPU copy, made on first use).
struct Built {
    bvh: Bvh,
    build_ms: f64,
    gpu: Option<GpuScene>,
}

/// Measures every variant of [`variants`] on `scene`.
pub fn run(
    scene: Scene,
    opts: &TradeoffOptions,
    backend: Backend<'_>,
    progress: Progress<'_>,
) -> Result<Report, Error> {
    if opts.width == 0 || opts.height == 0 {
        return Err(Error::InvalidOption(
            "image size must be at least 1x1".into(),
        ));
    }
    if opts.spp.contains(&0) || opts.reference_spp == 0 {
        return Err(Error::InvalidOption(
            "samples per pixel must be at least 1".into(),
        ));
    }
    let list = variants(backend, opts);
    let total = list.len() + 1;
    progress(0, total, "f64 reference");
    let fx = Fixture::new(scene, opts);
    let p = &fx.prepared;
    if p.tris.is_empty() {
        return Err(Error::InvalidOption(format!(
            "scene '{}' has no triangles",
            p.scene.name
        )));
    }

    let mut built: HashMap<String, Built> = HashMap::new();
    let mut tracers: HashMap<TraceConfig, Tracer> = HashMap::new();
    let mut measured: HashMap<String, Row> = HashMap::new();
    let mut ao_reference: Option<Image> = None;
    let mut gpu_renderer: Option<GpuRenderer> = None;
    let mut rows = Vec::with_capacity(list.len());
    let mut spp_measurements = 0;
    for (i, var) in list.iter().enumerate() {
        progress(i + 1, total, &format!("{} = {}", var.knob, var.value));
        // The tree: built once per build config.
        let bkey = format!("{:?}", var.build);
        if !built.contains_key(&bkey) {
            let mut times = Vec::new();
            let mut bvh = Bvh::default();
            for _ in 0..opts.build_repeats.max(1) {
                let t0 = Instant::now();
                bvh = build_triangles(&p.tris, &var.build);
                times.push(t0.elapsed().as_secs_f64() * 1e3);
            }
            bvh.validate(&fx.boxes)?;
            built.insert(
                bkey.clone(),
                Built {
                    bvh,
                    build_ms: median(times),
                    gpu: None,
                },
            );
        }
        let b = built
            .get_mut(&bkey)
            .ok_or_else(|| Error::InvalidOption("internal: tree cache".into()))?;
        let sah_cost = f64::from(b.bvh.sah_cost_default());

        let row = match var.measure {
            Measure::Hits => {
                let gpu_applies = matches!(backend, Backend::Gpu(_)) && var.applies;
                let mkey = if gpu_applies {
                    format!("{bkey}|{:?}", var.trace)
                } else {
                    format!("{bkey}|{:?}", var.trace.options)
                };
                if let Some(r) = measured.get(&mkey) {
                    Row {
                        knob: var.knob.into(),
                        value: var.value.clone(),
                        applies: var.applies,
                        note: var.note.clone(),
                        ..r.clone()
                    }
                } else {
                    let (hits, ms, name) = match backend {
                        Backend::Gpu(ctx) => {
                            if b.gpu.is_none() {
                                b.gpu = Some(GpuScene::new(
                                    ctx,
                                    &b.bvh,
                                    &b.bvh.gpu_triangles(&p.tris),
                                )?);
                            }
                            let gscene = b.gpu.as_ref().ok_or_else(|| {
                                Error::InvalidOption("internal: GPU scene cache".into())
                            })?;
                            let tracer = match tracers.entry(var.trace) {
                                std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                                std::collections::hash_map::Entry::Vacant(e) => {
                                    e.insert(Tracer::new(ctx, var.trace)?)
                                }
                            };
                            let (mut hits, mut ms) = (Vec::new(), 0.0);
                            for rays in [&fx.primary, &fx.secondary] {
                                if rays.is_empty() {
                                    continue;
                                }
                                let run = tracer.trace_timed(
                                    gscene,
                                    Query::Closest,
                                    TimedWork::Rays(rays),
                                    opts.warmup,
                                    opts.repeats,
                                )?;
                                ms += run.median_ms;
                                hits.extend(run.hits);
                            }
                            (hits, ms, "gpu")
                        }
                        Backend::Cpu => {
                            let o = var.trace.options;
                            for _ in 0..opts.warmup {
                                let _ = intersect(&b.bvh, &p.tris, &fx.all, &o);
                            }
                            let mut times = Vec::new();
                            let mut hits = Vec::new();
                            for _ in 0..opts.repeats.max(1) {
                                let t0 = Instant::now();
                                hits = intersect(&b.bvh, &p.tris, &fx.all, &o);
                                times.push(t0.elapsed().as_secs_f64() * 1e3);
                            }
                            (hits, median(times), "cpu")
                        }
                    };
                    let (mismatches, ties, t_diff) = errors(&fx.all, &hits, &fx.reference, &p.tris);
                    let n = fx.all.len().max(1) as f64;
                    let np = fx.primary.len().min(hits.len());
                    let image =
                        eyelight(p, &fx.primary[..np], &hits[..np], opts.width, opts.height);
                    let rmse = image.rmse(&fx.reference_image).unwrap_or(f64::NAN);
                    let r = Row {
                        knob: var.knob.into(),
                        value: var.value.clone(),
                        backend: name.into(),
                        applies: var.applies,
                        build_ms: b.build_ms,
                        mrays_per_s: fx.all.len() as f64 / (ms * 1e-3) / 1e6,
                        rays: fx.all.len() as u64,
                        sah_cost,
                        mismatch_rate: Some(mismatches as f64 / n),
                        mismatches: Some(mismatches),
                        ties: Some(ties),
                        t_diff_rate: Some(t_diff as f64 / n),
                        rmse,
                        rmse_vs: "eye-light image from f64 hits".into(),
                        pareto: false,
                        measurement: measured.len() + spp_measurements,
                        note: var.note.clone(),
                    };
                    measured.insert(mkey, r.clone());
                    r
                }
            }
            Measure::AoSpp(spp) => {
                let ro = |samples: u32| RenderOptions {
                    width: opts.width,
                    height: opts.height,
                    shading: Shading::Ao,
                    ao_samples: samples,
                    camera: CameraOverrides::default(),
                    trace: var.trace.options,
                };
                if let Backend::Gpu(ctx) = backend
                    && gpu_renderer.is_none()
                {
                    gpu_renderer = Some(GpuRenderer::new(
                        ctx,
                        p,
                        var.trace.kernel,
                        var.trace.options,
                    )?);
                }
                let render = |samples: u32| -> Result<Image, Error> {
                    match &gpu_renderer {
                        Some(g) => g.render(p, &ro(samples)),
                        None => render_cpu(p, &ro(samples)),
                    }
                };
                if ao_reference.is_none() {
                    ao_reference = Some(render(opts.reference_spp)?);
                }
                for _ in 0..opts.warmup {
                    render(spp)?;
                }
                spp_measurements += 1;
                let mut times = Vec::new();
                let mut image = Image::default();
                for _ in 0..opts.repeats.max(1) {
                    let t0 = Instant::now();
                    image = render(spp)?;
                    times.push(t0.elapsed().as_secs_f64() * 1e3);
                }
                let ms = median(times);
                let hit_pixels = image.depth.iter().filter(|d| d.is_finite()).count();
                let rays = image.depth.len() + hit_pixels * spp as usize;
                let rmse = ao_reference
                    .as_ref()
                    .and_then(|r| image.rmse(r))
                    .unwrap_or(f64::NAN);
                Row {
                    knob: var.knob.into(),
                    value: var.value.clone(),
                    backend: if gpu_renderer.is_some() { "gpu" } else { "cpu" }.into(),
                    applies: true,
                    build_ms: b.build_ms,
                    mrays_per_s: rays as f64 / (ms * 1e-3) / 1e6,
                    rays: rays as u64,
                    sah_cost,
                    mismatch_rate: None,
                    mismatches: None,
                    ties: None,
                    t_diff_rate: None,
                    rmse,
                    rmse_vs: format!("AO image at {} spp", opts.reference_spp),
                    pareto: false,
                    measurement: measured.len() + spp_measurements - 1,
                    note: format!("{} (wall clock, whole frame)", var.note),
                }
            }
        };
        rows.push(row);
    }
    progress(total, total, "done");
    mark_fronts(&mut rows);

    let (backend_name, device, timing) = match backend {
        Backend::Gpu(ctx) => (
            "gpu",
            {
                let info = ctx.info();
                format!(
                    "{} ({} {}, {})",
                    info.name, info.driver, info.driver_info, info.backend
                )
            },
            if ctx.has_timestamps() {
                "GPU timestamps around the trace pass, median of runs (AO rows: wall clock per frame)"
            } else {
                "wall clock around submit + wait, median of runs"
            },
        ),
        Backend::Cpu => (
            "cpu",
            format!("CPU, {} rayon threads", rayon::current_num_threads()),
            "wall clock of the CPU traversal over all rays, median of runs",
        ),
    };
    Ok(Report {
        scene: p.scene.name.clone(),
        triangles: p.tris.len(),
        backend: backend_name.into(),
        device,
        timing: timing.into(),
        date: String::new(),
        command: String::new(),
        width: opts.width,
        height: opts.height,
        primary_rays: fx.primary.len(),
        secondary_rays: fx.secondary.len(),
        reference_spp: opts.reference_spp,
        zero_error_floor: 0.5 / fx.all.len().max(1) as f64,
        rows,
    })
}

/// (mismatches, ties, rays with a hit/miss disagreement or `|Δt| > T_REL_DIFF·t`).
fn errors(
    rays: &[Ray],
    hits: &[Hit],
    reference: &[Hit],
    tris: &[[Vec3; 3]],
) -> (usize, usize, usize) {
    let n = rays.len().min(hits.len()).min(reference.len());
    // A short answer buffer counts its missing rays as mismatches.
    let missing = rays.len() - n;
    let (mut mismatches, mut ties, mut t_diff) = (missing, 0, missing);
    for i in 0..n {
        let (a, r) = (&hits[i], &reference[i]);
        match classify(&rays[i], a, r, tris) {
            Agreement::Agree => {}
            Agreement::Tie => ties += 1,
            Agreement::Mismatch => mismatches += 1,
        }
        let differs = match (a.is_hit(), r.is_hit()) {
            (false, false) => false,
            (true, true) => {
                let (ta, tr) = (f64::from(a.t), f64::from(r.t));
                (ta - tr).abs() > T_REL_DIFF * tr.abs()
            }
            _ => true,
        };
        t_diff += usize::from(differs);
    }
    (mismatches, ties, t_diff)
}

/// Marks the Pareto fronts: tracing rows (speed vs mismatch rate) and spp rows (speed vs
/// RMSE), each among the rows that apply. Duplicate configurations (the same measurement under
/// two names) are judged once, by their first row that applies.
fn mark_fronts(rows: &mut [Row]) {
    let first = |rows: &[Row], i: usize| {
        rows[..i]
            .iter()
            .all(|r| !(r.applies && r.measurement == rows[i].measurement))
    };
    let hit_rows: Vec<usize> = (0..rows.len())
        .filter(|&i| rows[i].applies && rows[i].mismatch_rate.is_some() && first(rows, i))
        .collect();
    let pts: Vec<(f64, f64)> = hit_rows
        .iter()
        .map(|&i| {
            (
                rows[i].mrays_per_s,
                rows[i].mismatch_rate.unwrap_or(f64::NAN),
            )
        })
        .collect();
    for k in pareto_front(&pts) {
        rows[hit_rows[k]].pareto = true;
    }
    let spp_rows: Vec<usize> = (0..rows.len())
        .filter(|&i| rows[i].applies && rows[i].mismatch_rate.is_none())
        .collect();
    let pts: Vec<(f64, f64)> = spp_rows
        .iter()
        .map(|&i| (rows[i].mrays_per_s, rows[i].rmse))
        .collect();
    for k in pareto_front(&pts) {
        rows[spp_rows[k]].pareto = true;
    }
    // Duplicates share their first row's verdict.
    for i in 0..rows.len() {
        if let Some(j) =
            (0..i).find(|&j| rows[j].applies && rows[j].measurement == rows[i].measurement)
        {
            rows[i].pareto = rows[j].pareto && rows[i].applies;
        }
    }
}

/// The files [`write_report`] wrote.
#[derive(Clone, Debug)]
pub struct ReportFiles {
    pub markdown: PathBuf,
    pub png: PathBuf,
    pub json: PathBuf,
}

/// Writes `dir/tradeoff.md`, `dir/tradeoff.png` and `dir/tradeoff.json` (creating `dir`),
/// each atomically, refusing a `dir` or target that is one of `inputs`.
pub fn write_report(report: &Report, dir: &Path, inputs: &[PathBuf]) -> Result<ReportFiles, Error> {
    prepare_dir(dir, inputs)?;
    let files = ReportFiles {
        markdown: dir.join("tradeoff.md"),
        png: dir.join("tradeoff.png"),
        json: dir.join("tradeoff.json"),
    };
    for f in [&files.markdown, &files.png, &files.json] {
        check_not_input(f, inputs)?;
    }
    let json = serde_json::to_string_pretty(report).map_err(|e| Error::Output {
        path: files.json.clone(),
        reason: e.to_string(),
    })?;
    let panels = plot_panels(report);
    plot::write_png_except(&files.png, 1000, 500 * panels.len() as u32, &panels, inputs).map_err(
        |e| Error::Output {
            path: files.png.clone(),
            reason: e.to_string(),
        },
    )?;
    write_text_atomic(&files.markdown, &markdown(report))?;
    write_text_atomic(&files.json, &(json + "\n"))?;
    Ok(files)
}

/// Checks that `dir` can take the report before any work is done: not one of `inputs`, not an
/// existing file, creatable, and writable (a probe file is created and removed).
pub fn prepare_dir(dir: &Path, inputs: &[PathBuf]) -> Result<(), Error> {
    check_not_input(dir, inputs)?;
    let err = |reason: String| Error::Output {
        path: dir.to_owned(),
        reason,
    };
    if dir.exists() && !dir.is_dir() {
        return Err(err("exists and is not a directory".into()));
    }
    std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
    let probe = dir.join(format!(".tradeoff-probe.{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(|e| err(format!("not writable: {e}")))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

fn write_text_atomic(path: &Path, text: &str) -> Result<(), Error> {
    let err = |reason: String| Error::Output {
        path: path.to_owned(),
        reason,
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| err("no file name".into()))?;
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = std::fs::write(&tmp, text).and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(err(e.to_string()));
    }
    Ok(())
}

/// The plot: speed against mismatch rate (one series per knob, Pareto front marked), and, when
/// there are spp rows, speed against AO image RMSE.
pub fn plot_panels(report: &Report) -> Vec<Panel> {
    let floor = report.zero_error_floor;
    let mut knobs: Vec<&str> = Vec::new();
    for r in &report.rows {
        if r.applies && r.mismatch_rate.is_some() && !knobs.contains(&r.knob.as_str()) {
            knobs.push(&r.knob);
        }
    }
    let point = |r: &Row| {
        (
            r.mismatch_rate.unwrap_or(f64::NAN).max(floor),
            r.mrays_per_s,
        )
    };
    let mut series: Vec<Series> = knobs
        .iter()
        .map(|k| {
            Series::new(
                *k,
                report
                    .rows
                    .iter()
                    .filter(|r| r.applies && r.mismatch_rate.is_some() && r.knob == *k)
                    .map(point)
                    .collect(),
                Mark::Points,
            )
        })
        .collect();
    let front = |spp: bool| {
        let mut f: Vec<&Row> = report
            .rows
            .iter()
            .filter(|r| r.pareto && r.mismatch_rate.is_none() == spp)
            .collect();
        // One point per measurement.
        let mut seen = Vec::new();
        f.retain(|r| {
            let new = !seen.contains(&r.measurement);
            seen.push(r.measurement);
            new
        });
        f.sort_by(|a, b| b.mrays_per_s.total_cmp(&a.mrays_per_s));
        f
    };
    let hit_front = front(false);
    series.push(Series::new(
        "Pareto front",
        hit_front.iter().map(|r| point(r)).collect(),
        Mark::Front,
    ));
    series.push(Series::new(
        "",
        hit_front.iter().map(|r| point(r)).collect(),
        Mark::Labelled(hit_front.iter().map(|r| label(r)).collect()),
    ));
    let mut panels = vec![Panel {
        title: format!(
            "{}: speed vs hit error ({}; {} + {} rays; zero-error rows at {:.1e})",
            report.scene, report.backend, report.primary_rays, report.secondary_rays, floor
        ),
        x_label: "hit mismatch rate vs f64 reference".into(),
        y_label: "Mrays/s".into(),
        log_x: true,
        log_y: false,
        series,
    }];
    let spp: Vec<&Row> = report
        .rows
        .iter()
        .filter(|r| r.applies && r.mismatch_rate.is_none())
        .collect();
    if !spp.is_empty() {
        let pt = |r: &Row| (r.rmse.max(RMSE_FLOOR), r.mrays_per_s);
        let spp_front = front(true);
        panels.push(Panel {
            title: format!(
                "ambient occlusion: speed vs image RMSE against {} spp",
                report.reference_spp
            ),
            x_label: "AO image RMSE (linear)".into(),
            y_label: "Mrays/s (whole frame)".into(),
            log_x: true,
            log_y: false,
            series: vec![
                Series::new(
                    "",
                    spp.iter().map(|r| pt(r)).collect(),
                    Mark::Labelled(spp.iter().map(|r| format!("{} spp", r.value)).collect()),
                ),
                Series::new(
                    "Pareto front",
                    spp_front.iter().map(|r| pt(r)).collect(),
                    Mark::Front,
                ),
            ],
        });
    }
    panels
}

/// A short plot label: `knob=value`, or the name alone for defaults and combinations.
fn label(r: &Row) -> String {
    match r.knob.as_str() {
        "default" => "default".into(),
        "combination" => r.value.clone(),
        k => format!("{k}={}", r.value),
    }
}

fn fmt_rate(v: Option<f64>) -> String {
    match v {
        None => "—".into(),
        Some(0.0) => "0".into(),
        Some(x) => format!("{x:.2e}"),
    }
}

/// The Markdown report: header, table, legend.
pub fn markdown(r: &Report) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "# Speed ↔ accuracy: {}\n", r.scene);
    let _ = writeln!(s, "- scene: `{}`, {} triangles", r.scene, r.triangles);
    let _ = writeln!(s, "- backend: **{}** — {}", r.backend, r.device);
    let _ = writeln!(s, "- timing: {}", r.timing);
    if !r.date.is_empty() {
        let _ = writeln!(s, "- date: {}", r.date);
    }
    if !r.command.is_empty() {
        let _ = writeln!(s, "- command: `{}`", r.command);
    }
    let _ = writeln!(
        s,
        "- rays per tracing row: {} camera rays ({}×{}) + {} diffuse rays from the f64 primary hit points = {}",
        r.primary_rays,
        r.width,
        r.height,
        r.secondary_rays,
        r.primary_rays + r.secondary_rays
    );
    let _ = writeln!(
        s,
        "- AO rows: {}×{} ambient-occlusion frames against a {}-spp frame\n",
        r.width, r.height, r.reference_spp
    );
    let _ = writeln!(
        s,
        "| knob | value | backend | build ms | Mrays/s | SAH cost | mismatch rate | ties | t > 1e-6 rel | image RMSE | RMSE vs | Pareto | note |"
    );
    let _ = writeln!(s, "|---|---|---|--:|--:|--:|--:|--:|--:|--:|---|:-:|---|");
    for row in &r.rows {
        let _ = writeln!(
            s,
            "| {} | {} | {}{} | {:.2} | {:.2} | {:.2} | {} | {} | {} | {:.3e} | {} | {} | {} |",
            row.knob,
            row.value,
            row.backend,
            if row.applies { "" } else { " (n/a)" },
            row.build_ms,
            row.mrays_per_s,
            row.sah_cost,
            fmt_rate(row.mismatch_rate),
            row.ties.map_or("—".into(), |t| t.to_string()),
            fmt_rate(row.t_diff_rate),
            row.rmse,
            row.rmse_vs,
            if row.pareto { "★" } else { "" },
            row.note
        );
    }
    let _ = writeln!(
        s,
        "\n![speed vs error](tradeoff.png)\n\n## Legend\n\n\
- **knob / value**: the one setting changed from the defaults (binned 3D SAH, 16 bins, leaves of ≤ 8, standard precision, single-ray kernel, bounds checks on); `combination` rows change several.\n\
- **backend**: what traced the row; `(n/a)` marks a knob the backend does not have (measured with its one tracer, left out of the plot and the front).\n\
- **build ms**: BVH build wall time (median), boxes and centroids included.\n\
- **Mrays/s**: rays traced per second over the row's ray set (millions); AO rows: (camera rays + AO rays) per second of a whole frame, wall clock.\n\
- **SAH cost**: the tree's surface-area cost with C_trav = C_isect = 1 (lower is a better tree).\n\
- **mismatch rate**: share of rays whose closest hit disagrees with the double-precision reference (`raypack_bvh::reference64`), classified as `raypack verify` does: ties at shared edges or vertices are not mismatches. `—`: not a tracing row.\n\
- **ties**: rays whose answer differs only by a tie.\n\
- **t > 1e-6 rel**: share of rays where exactly one side hits, or both hit with |t − t₆₄| > 1e-6·t₆₄.\n\
- **image RMSE** (linear units, all channels): tracing rows, the eye-light image shaded from the row's camera-ray hits against the same image from the f64 hits (0 when every primary hit agrees); AO rows, the n-spp AO frame against the {}-spp frame.\n\
- **Pareto**: ★ when no other row is both at least as fast and at most as wrong (tracing rows: mismatch rate; AO rows: RMSE; one front each).\n\
- On the plot, rows with zero mismatches sit at {:.1e} (half of one mismatch in the ray set) on the log axis, and AO RMSEs below {:.0e} at {:.0e}.",
        r.reference_spp, r.zero_error_floor, RMSE_FLOOR, RMSE_FLOOR
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pareto_front_keeps_only_non_dominated_points() {
        let pts = [
            (10.0, 0.1), // 0: fast, wrong
            (5.0, 0.0),  // 1: slow, exact
            (4.0, 0.0),  // 2: dominated by 1
            (10.0, 0.2), // 3: dominated by 0
            (7.0, 0.05), // 4: on the front
            (f64::NAN, 0.0),
            (5.0, 0.0), // 6: equal to 1, kept
        ];
        assert_eq!(pareto_front(&pts), vec![0, 1, 4, 6]);
        assert!(pareto_front(&[]).is_empty());
    }

    #[test]
    fn errors_count_mismatches_ties_and_t_differences() {
        let tri = [
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let ray = Ray::infinite(Vec3::new(0.0, 0.0, -1.0), Vec3::Z);
        let hit = |t: f32| Hit {
            t,
            prim: 0,
            u: 0.25,
            v: 0.25,
        };
        let rays = [ray; 4];
        let a = [hit(1.0), hit(1.0 + 3e-6), Hit::MISS, hit(1.5)];
        let r = [hit(1.0), hit(1.0), Hit::MISS, hit(1.0)];
        let (m, t, d) = errors(&rays, &a, &r, &[tri]);
        assert_eq!((m, t, d), (1, 0, 2));
        // A short answer buffer counts the missing rays.
        let (m, _, d) = errors(&rays, &a[..2], &r, &[tri]);
        assert_eq!((m, d), (2, 3));
    }
}
