//! Measuring: the shared ray set and its f64 reference, every variant built and traced, the
//! error counts and the Pareto marks.

use std::collections::HashMap;
use std::time::Instant;

use glam::Vec3;
use raypack::output::Image;
use raypack::render::{
    BACKGROUND, Prepared, RenderOptions, Shading, cosine_direction, hash2, render_cpu, surface,
};
use raypack::{CameraOverrides, GpuRenderer, PinholeCamera};
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::compare::{Agreement, classify};
use raypack_bvh::reference64::intersect_f64;
use raypack_bvh::traverse::intersect;
use raypack_bvh::{Aabb, Bvh, Hit, Ray};
use raypack_gpu::{GpuScene, Query, TimedWork, TraceConfig, Tracer};
use raypack_scene::Scene;

use super::head::{RunHead, Timing};
use super::{
    Backend, Measure, Progress, Report, Row, T_REL_DIFF, TradeoffOptions, pareto_front, variants,
};
use crate::{Error, median};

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
                    ..RenderOptions::default()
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
                let render = |samples: u32| -> Result<Image, raypack::Error> {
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

    let timing = Timing {
        timestamps: "GPU timestamps around the trace pass, median of runs (AO rows: wall clock per frame)",
        wall: "wall clock around submit + wait, median of runs",
        cpu: "wall clock of the CPU traversal over all rays, median of runs",
    };
    let cpu = format!("CPU, {} rayon threads", rayon::current_num_threads());
    Ok(Report {
        head: RunHead::new(p, backend, (opts.width, opts.height), cpu, &timing),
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

#[cfg(test)]
mod tests {
    use super::*;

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
