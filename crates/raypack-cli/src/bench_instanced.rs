//! `raypack bench --instanced`: one scene as instances (`InstancedAccel`: a tree per mesh, a
//! top level over the instances) and flattened (one tree over every placed triangle), in one
//! process, the same rays through both with the `single` kernel: GPU bytes and Mrays/s per
//! ray type for each, every answer checked (the flattened GPU against the flattened CPU
//! reference; the instanced GPU against the same reference by `compare_flattened`'s rule for
//! closest hits, and by occlusion for any hits), then the per-frame top-level update of every
//! instance moving (refit and rebuild: new transforms, the top level, its upload, waited for).

use std::time::Instant;

use anyhow::{Context, Result, bail};
use glam::{Mat4, Vec3};
use raypack::bvh::build::{BuildConfig, build_triangles};
use raypack::bvh::tlas::compare_flattened;
use raypack::bvh::tlas::{InstanceHit, InstancedBvh, Transform3x4};
use raypack::bvh::traverse::{AnyHit, TraceOptions, intersect, intersect_instances};
use raypack::bvh::{Hit, Ray};
use raypack::gpu::{
    GpuContext, InstancedAccel, InstancedDesc, Query, SceneOptions, TimedRun, TimedWork,
    TraceConfig, Tracer, occlusion_as_hits,
};
use raypack::render::{AO_RADIUS, ShadingLight, cosine_direction, hash2, shadow_ray, surface};
use raypack::scene::Scene;
use raypack::scene::gltf_instances::InstancedScene;
use raypack::scene::rng::SplitMix64;
use raypack::{CameraOverrides, PinholeCamera, Prepared};
use serde::Serialize;

use crate::bench_cmd::{BenchArgs, max_mismatch_rate, precision_name};
use crate::bench_report::{RayRun, ReportHead, mismatches};
use crate::common;

/// One layout's build and memory.
#[derive(Serialize, Debug)]
pub struct Layout {
    pub build_ms: f64,
    pub gpu_bytes: u64,
    /// GPU bytes per placed triangle.
    pub bytes_per_placed_triangle: f64,
}

/// One layout × ray type.
#[derive(Serialize, Debug)]
pub struct InstancedResult {
    /// `flattened` or `instanced`.
    pub layout: String,
    /// Its mismatches: answers that differ from the flattened CPU reference beyond the rule.
    #[serde(flatten)]
    pub run: RayRun,
    /// Closest hits of the instanced layout that differ only at an edge or on coincident
    /// triangles (allowed).
    pub edge_or_coincident: usize,
    pub mismatch_rate: f64,
    pub pass: bool,
}

/// Per-frame times of one kind of top-level update, in milliseconds.
#[derive(Serialize, Debug)]
pub struct UpdateTimes {
    /// `refit` or `rebuild`.
    pub kind: String,
    /// Whole update: transforms in, inverses and boxes, the top level, its upload, waited for.
    pub median_ms: f64,
    pub mean_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
    /// The CPU part alone (up to the upload's submit).
    pub cpu_median_ms: f64,
    /// Top-level nodes after the last frame.
    pub top_nodes: usize,
}

#[derive(Serialize, Debug)]
pub struct UpdateReport {
    pub instances: usize,
    pub frames: u32,
    pub kinds: Vec<UpdateTimes>,
    /// Primary rays traced after the last moved frame on the GPU against the CPU's two-level
    /// traversal of the same structure, and how many differ.
    pub check_rays: usize,
    pub check_mismatches: usize,
}

#[derive(Serialize, Debug)]
pub struct InstancedReport {
    #[serde(flatten)]
    pub head: ReportHead,
    pub meshes: usize,
    pub instances: usize,
    pub unique_triangles: usize,
    pub placed_triangles: usize,
    pub width: u32,
    pub height: u32,
    pub timing: String,
    pub precision: String,
    pub max_mismatch_rate: f64,
    pub pass: bool,
    pub flattened: Layout,
    pub instanced: Layout,
    pub results: Vec<InstancedResult>,
    pub update: UpdateReport,
}

/// The scene's two-level structure, each mesh's tree built with `config`.
pub(crate) fn two_level(s: &InstancedScene, config: &BuildConfig) -> Result<InstancedBvh> {
    raypack::instances::two_level(s, config).context("the scene's instances")
}

/// Primary, shadow, ambient-occlusion and diffuse rays, as `raypack bench` makes them: the
/// secondary ones from the flattened CPU reference's primary hits.
fn ray_sets(
    kinds: &[String],
    p: &Prepared,
    cam: &PinholeCamera,
    primary: &[Ray],
    primary_ref: &[Hit],
) -> Result<Vec<(String, Query, Vec<Ray>)>> {
    let light = ShadingLight::for_scene(p, cam);
    let ao_len = AO_RADIUS * p.diagonal();
    let mut sets = Vec::new();
    for t in kinds {
        let (query, rays) = match t.as_str() {
            "primary" => (Query::Closest, primary.to_vec()),
            "shadow" | "ao" | "diffuse" => {
                let rays = primary
                    .iter()
                    .zip(primary_ref)
                    .enumerate()
                    .filter(|(_, (_, h))| h.is_hit())
                    .map(|(i, (r, h))| {
                        let s = surface(p, r, h);
                        let (u1, u2) = hash2(i as u32, 0);
                        match t.as_str() {
                            "shadow" => shadow_ray(&s, &light),
                            "ao" => {
                                Ray::new(s.position, cosine_direction(s.ns, u1, u2), 0.0, ao_len)
                            }
                            _ => Ray::infinite(s.position, cosine_direction(s.ns, u1, u2)),
                        }
                    })
                    .collect();
                let q = if t == "diffuse" {
                    Query::Closest
                } else {
                    Query::Any
                };
                (q, rays)
            }
            other => {
                bail!("--instanced: unknown ray type '{other}': use primary, shadow, ao or diffuse")
            }
        };
        sets.push((t.clone(), query, rays));
    }
    Ok(sets)
}

/// Frame `f` of the motion: every instance turned about its own box centre, about an axis and
/// at a speed of its own (deterministic), by `f` steps from `start`.
fn moved(start: &[Transform3x4], centres: &[Vec3], f: u32) -> Vec<Transform3x4> {
    let mut rng = SplitMix64::new(0x1A57);
    start
        .iter()
        .zip(centres)
        .map(|(t, &c)| {
            let axis = Vec3::new(
                rng.normal() as f32,
                rng.normal() as f32,
                rng.normal() as f32,
            )
            .normalize_or(Vec3::Y);
            let speed = rng.uniform(0.02, 0.1) as f32;
            let turn = Mat4::from_translation(c)
                * Mat4::from_axis_angle(axis, speed * f as f32)
                * Mat4::from_translation(-c);
            Transform3x4::from_mat4(&(turn * t.to_mat4()))
        })
        .collect()
}

fn summary(kind: &str, total: &[f64], cpu: &[f64], top_nodes: usize) -> UpdateTimes {
    let n = total.len().max(1) as f64;
    UpdateTimes {
        kind: kind.into(),
        median_ms: common::median(total.to_vec()),
        mean_ms: total.iter().sum::<f64>() / n,
        min_ms: total.iter().copied().fold(f64::INFINITY, f64::min),
        max_ms: total.iter().copied().fold(0.0, f64::max),
        cpu_median_ms: common::median(cpu.to_vec()),
        top_nodes,
    }
}

/// Times `frames` frames of motion per update kind on `accel` (left at the last frame).
fn time_updates(
    ctx: &GpuContext,
    accel: &mut InstancedAccel,
    frames: u32,
) -> Result<Vec<UpdateTimes>> {
    let start: Vec<Transform3x4> = accel
        .bvh()
        .instances()
        .iter()
        .map(|i| i.transform)
        .collect();
    let centres: Vec<Vec3> = accel
        .bvh()
        .instance_boxes()
        .iter()
        .map(|b| b.center())
        .collect();
    let motion: Vec<Vec<Transform3x4>> = (1..=frames.max(1))
        .map(|f| moved(&start, &centres, f))
        .collect();
    let mut out = Vec::new();
    for (kind, rebuild) in [("refit", false), ("rebuild", true)] {
        accel.set_transforms(&start, true)?;
        ctx.queue().submit([]);
        ctx.wait()?;
        let (mut total, mut cpu) = (Vec::new(), Vec::new());
        for t in &motion {
            let t0 = Instant::now();
            accel.set_transforms(t, rebuild)?;
            cpu.push(t0.elapsed().as_secs_f64() * 1e3);
            ctx.queue().submit([]);
            ctx.wait()?;
            total.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        out.push(summary(kind, &total, &cpu, accel.bvh().top.nodes.len()));
    }
    Ok(out)
}

fn result(
    layout: &str,
    ray_type: &str,
    query: Query,
    run: &TimedRun,
    mismatches: usize,
    allowed: usize,
    max_rate: f64,
) -> InstancedResult {
    let run = RayRun::of("single", ray_type, query, run, mismatches);
    let rate = run.mismatch_rate();
    InstancedResult {
        layout: layout.into(),
        run,
        edge_or_coincident: allowed,
        mismatch_rate: rate,
        pass: rate <= max_rate,
    }
}

pub fn run(args: &BenchArgs) -> Result<i32> {
    let Some(spec) = args.scene.as_deref() else {
        bail!("--instanced needs a scene: a .gltf/.glb file or gen:instances:src=SCENE,n=N");
    };
    let pb = common::spinner(&format!("loading {spec} as instances"));
    let scene = raypack::scene::instances_gen::load_instanced(spec)
        .with_context(|| format!("cannot load scene '{spec}' as instances"))?;
    pb.finish_and_clear();
    let config = BuildConfig::balanced();
    let opts: TraceOptions = args.precision.trace_options();

    let pb = common::spinner("building the two levels and the flattened tree");
    let t0 = Instant::now();
    let two = two_level(&scene, &config)?;
    let instanced_build_ms = t0.elapsed().as_secs_f64() * 1e3;
    let (tris, first) = two.flatten();
    let t0 = Instant::now();
    let bvh = build_triangles(&tris, &config);
    let flat_build_ms = t0.elapsed().as_secs_f64() * 1e3;
    pb.finish_and_clear();
    let p = Prepared {
        scene: Scene {
            name: scene.name.clone(),
            ..Scene::default()
        },
        tris,
        bvh,
        build_ms: flat_build_ms,
    };

    let ctx =
        common::gpu_context(true, false, args.adapter.as_deref())?.context("no GPU adapter")?;
    let scene_opts = SceneOptions {
        max_chunk_bytes: args.max_chunk_bytes,
        ..SceneOptions::default()
    };
    let pb = common::spinner("uploading both layouts");
    let gscene = raypack::gpu::GpuScene::with_options(
        &ctx,
        &p.bvh,
        &p.bvh.gpu_triangles(&p.tris),
        &scene_opts,
    )?;
    let desc = InstancedDesc {
        build: config.clone(),
        options: opts,
        scene: scene_opts,
    };
    let mut accel = InstancedAccel::with_bvh(Some(&ctx), two, &desc)?;
    let tracer = Tracer::new(&ctx, TraceConfig::default().with_options(opts))?;
    pb.finish_and_clear();

    let overrides = CameraOverrides {
        fill: args.fill,
        ..Default::default()
    };
    let cam = PinholeCamera::for_prepared(&p, &overrides);
    let (w, h) = args.size;
    let primary = cam.rays(w, h);
    let pb = common::spinner("CPU reference: primary rays");
    let primary_ref = intersect(&p.bvh, &p.tris, &primary, &opts);
    let sets = ray_sets(&args.rays, &p, &cam, &primary, &primary_ref)?;
    pb.finish_and_clear();

    let max_rate = max_mismatch_rate(args.precision);
    let flat_of = |i: u32, prim: u32| first[i as usize] + prim;
    let mut results = Vec::new();
    let bar = common::bar(sets.len() as u64 * 2, "benchmarking");
    for (ray_type, query, rays) in &sets {
        bar.set_message(format!("CPU reference / {ray_type}"));
        let reference: Vec<Hit> = match (ray_type.as_str(), query) {
            ("primary", _) => primary_ref.clone(),
            (_, Query::Closest) => intersect(&p.bvh, &p.tris, rays, &opts),
            (_, Query::Any) => occlusion_as_hits(intersect(&p.bvh, &p.tris, rays, &AnyHit(opts))),
        };
        bar.set_message(format!("flattened / {ray_type}"));
        let run = tracer.trace_timed(
            &gscene,
            *query,
            TimedWork::Rays(rays),
            args.warmup,
            args.repeats,
        )?;
        let bad = mismatches(*query, rays, &run.hits, &reference, &p.tris);
        results.push(result(
            "flattened",
            ray_type,
            *query,
            &run,
            bad,
            0,
            max_rate,
        ));
        bar.inc(1);
        bar.set_message(format!("instanced / {ray_type}"));
        let (run, instances) = accel.trace_timed(*query, rays, args.warmup, args.repeats)?;
        let (bad, allowed) = match query {
            Query::Closest => {
                let ih: Vec<InstanceHit> = run
                    .hits
                    .iter()
                    .zip(&instances)
                    .map(|(&hit, &instance)| InstanceHit { hit, instance })
                    .collect();
                let cmp = compare_flattened(rays, &ih, &reference, &p.tris, flat_of);
                if !cmp.is_equal() {
                    log::warn!("instanced / {ray_type}: {cmp}");
                }
                (cmp.differ.len(), cmp.edge + cmp.coincident)
            }
            Query::Any => (mismatches(*query, rays, &run.hits, &reference, &p.tris), 0),
        };
        results.push(result(
            "instanced",
            ray_type,
            *query,
            &run,
            bad,
            allowed,
            max_rate,
        ));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let instanced_bytes = accel.bytes();

    let pb = common::spinner("timing top-level updates");
    let kinds = time_updates(&ctx, &mut accel, args.update_frames)?;
    // The moved structure on the GPU against the CPU's two-level traversal of it.
    let check = &primary[..primary.len().min(65_536)];
    let gpu = accel.intersect(check)?;
    let cpu = intersect_instances(accel.bvh(), check, &opts);
    let check_mismatches = gpu
        .iter()
        .zip(&cpu)
        .filter(|(g, c)| g.instance != c.instance || g.hit.prim != c.hit.prim)
        .count();
    accel.finish()?;
    pb.finish_and_clear();

    let placed = scene.placed_triangles();
    let per = |b: u64| b as f64 / placed.max(1) as f64;
    let report = InstancedReport {
        head: ReportHead::new(&ctx, &scene.name),
        meshes: scene.meshes.len(),
        instances: scene.instances.len(),
        unique_triangles: scene.unique_triangles(),
        placed_triangles: placed,
        width: w,
        height: h,
        timing: common::timing_name(&ctx).into(),
        precision: precision_name(args.precision).into(),
        max_mismatch_rate: max_rate,
        pass: results.iter().all(|r| r.pass)
            && check_mismatches as f64 <= max_rate * check.len() as f64,
        flattened: Layout {
            build_ms: flat_build_ms,
            gpu_bytes: gscene.bytes(),
            bytes_per_placed_triangle: per(gscene.bytes()),
        },
        instanced: Layout {
            build_ms: instanced_build_ms,
            gpu_bytes: instanced_bytes,
            bytes_per_placed_triangle: per(instanced_bytes),
        },
        results,
        update: UpdateReport {
            instances: scene.instances.len(),
            frames: args.update_frames.max(1),
            kinds,
            check_rays: check.len(),
            check_mismatches,
        },
    };
    print(&report, args.json)?;
    Ok(if report.pass { 0 } else { 1 })
}

fn print(r: &InstancedReport, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(r)?);
        return Ok(());
    }
    println!(
        "{}: {} meshes, {} instances, {} triangles stored for {} placed; {}x{} on {} ({})",
        r.head.scene,
        r.meshes,
        r.instances,
        r.unique_triangles,
        r.placed_triangles,
        r.width,
        r.height,
        r.head.device,
        r.timing
    );
    for (name, l) in [("flattened", &r.flattened), ("instanced", &r.instanced)] {
        println!(
            "{name:<10} GPU {:>12} bytes ({:.2} B per placed triangle), built in {:.1} ms",
            l.gpu_bytes, l.bytes_per_placed_triangle, l.build_ms
        );
    }
    println!(
        "{:<10} {:<8} {:>9} {:>11} {:>9} {:>9} {:>14} {:>6} {:>6}",
        "layout", "rays", "count", "Mrays/s", "ms", "hits", "sum t", "bad", "edge"
    );
    for x in &r.results {
        println!(
            "{:<10} {} {:>6}",
            x.layout,
            x.run.cells(),
            x.edge_or_coincident
        );
    }
    for k in &r.update.kinds {
        println!(
            "top-level {:<7} {} instances: {:.3} ms median per frame ({:.3}–{:.3}; CPU {:.3}), {} nodes",
            k.kind,
            r.update.instances,
            k.median_ms,
            k.min_ms,
            k.max_ms,
            k.cpu_median_ms,
            k.top_nodes
        );
    }
    println!(
        "after {} moved frames: {} of {} rays differ from the CPU two-level traversal",
        r.update.frames, r.update.check_mismatches, r.update.check_rays
    );
    println!("status: {}", if r.pass { "pass" } else { "FAIL" });
    Ok(())
}
