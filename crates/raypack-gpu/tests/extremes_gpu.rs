//! The extremes suite on the GPU: the cases of
//! `raypack_testkit::extremes` (shared with the CPU suite, same seeds), traced by the
//! single-ray and the packet kernel in every precision mode (`standard`, `watertight`,
//! `robust`), checked against the f64 ground truth of `raypack_bvh::reference64` with the
//! same classification as the CPU suite. Each failure names the case, the kernel and mode, and
//! the ray (index, origin, direction, interval) with both answers.
//!
//! Sizes fit lavapipe on 2 cores: small scenes, ≤ ~12K rays per case, one dispatch per
//! (case, kernel, mode); `cargo run --release -p raypack-bvh --example extremes` runs the
//! same cases with millions of rays on the CPU. Run with `--nocapture` to see the measured rates.
//!
//! A missing adapter FAILS these tests unless `RAYPACK_GPU_TESTS=off`, which skips them with
//! a notice (the convention of `tests/gpu.rs`).

use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use glam::Vec3;
use raypack_bvh::reference64;
use raypack_bvh::traverse::{self, TraceOptions};
use raypack_bvh::{Hit, Ray};
use raypack_gpu::{GpuContext, GpuScene, Kernel, Reduction, TraceConfig, Tracer as GpuTracer};
use raypack_testkit::extremes::{self as harness, CPU_MODES, Case, Expect, Mode, Offset, Outcome};
use raypack_testkit::gpu::gpu;

// ---------------------------------------------------------------------------------------------
// Context and tracers

/// One GPU configuration under test: a kernel in a precision mode.
struct GpuMode {
    /// `"single/robust"` etc.
    name: String,
    mode: Mode,
    tracer: GpuTracer,
}

/// Single-ray and packet (64 lanes, workgroup reduction: available everywhere) kernels ×
/// the three modes. Tracers cache their pipelines, so they are made once per test.
fn gpu_modes(ctx: &GpuContext) -> Vec<GpuMode> {
    let mut out = Vec::new();
    for (kname, cfg) in [
        ("single", TraceConfig::default()),
        ("packet", TraceConfig::packet(Reduction::Workgroup, 64)),
    ] {
        for m in CPU_MODES {
            let cfg = cfg.with_options(m.opts);
            let tracer = GpuTracer::new(ctx, cfg)
                .unwrap_or_else(|e| panic!("{kname}/{}: tracer: {e}", m.name));
            out.push(GpuMode {
                name: format!("{kname}/{}", m.name),
                mode: m,
                tracer,
            });
        }
    }
    assert!(
        out.iter()
            .any(|g| g.tracer.config().kernel == Kernel::Packet),
        "the packet kernel is part of the suite"
    );
    out
}

/// Uploads `case` (leaf-ordered triangles, original prim ids in the hits).
fn upload(ctx: &GpuContext, case: &Case) -> GpuScene {
    let gpu_tris = case.bvh.gpu_triangles(&case.tris);
    GpuScene::new(ctx, &case.bvh, &gpu_tris)
        .unwrap_or_else(|e| panic!("{}: upload: {e}", case.name))
}

/// Closest hits of `rays` on the GPU; a kernel error (iteration cap, stack overflow) fails
/// the test naming the case.
fn gpu_intersect(g: &GpuMode, scene: &GpuScene, what: &str, rays: &[Ray]) -> Vec<Hit> {
    g.tracer
        .intersect(scene, rays)
        .unwrap_or_else(|e| panic!("{what} / {}: {e}", g.name))
}

/// Runs `g` on `case` through the shared harness.
fn run_gpu(g: &GpuMode, scene: &GpuScene, case: &Case, reference: &[Hit]) -> Outcome {
    let tracer = |rays: &[Ray]| gpu_intersect(g, scene, &case.name, rays);
    harness::run_case(case, reference, &g.name, &tracer)
}

fn describe_nan(case: &Case, reference: &[Hit], o: &Outcome) -> String {
    if o.nan.is_empty() {
        return String::new();
    }
    format!(
        "\n{} / {}: {} hits with a NaN field or t outside (tmin, tmax):{}",
        case.name,
        o.tracer,
        o.nan.len(),
        o.describe(case, reference, &o.nan)
    )
}

/// Mismatches with f64 beyond f32 resolution (false hits, false misses, wrong hits).
fn beyond_resolution(o: &Outcome) -> Vec<usize> {
    o.false_hits
        .iter()
        .chain(&o.false_misses)
        .chain(&o.wrong_hits)
        .copied()
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Watertightness

/// Every case of `make` over [`harness::SCALES`] × [`harness::OFFSETS`], every kernel and mode:
/// `robust` and `watertight` must not leak (a miss that brute force over every triangle with
/// the CPU's same test hits is a box-culling leak of the slab test, printed as "+culled";
/// the watertight test implies conservative slabs, so there are none); `standard`'s leak rate
/// is printed and must stay below 10 % (a loose bound: it is measured, not a property). No
/// NaN anywhere. Failures are collected and reported together after the table.
fn watertight_cases(what: &str, make: impl Fn(f32, f64) -> Case) {
    let Some((ctx, _serial)) = gpu() else { return };
    let start = Instant::now();
    let modes = gpu_modes(ctx);
    let mut header = format!("{:<36} {:>6}", what, "rays");
    for g in &modes {
        header += &format!(" {:>18}", g.name);
    }
    println!("{header}   (leaks, % of rays; watertight: + culled by the slab test)");
    let mut failures = String::new();
    let mut totals = vec![(0usize, 0usize); modes.len()];
    for &scale in &harness::SCALES {
        for &offset in &harness::OFFSETS {
            let case = make(scale, offset);
            assert_eq!(case.expect, Expect::AllHit);
            let reference = case.reference();
            let scene = upload(ctx, &case);
            let mut line = format!("{:<36} {:>6}", case.name, case.rays.len());
            for (k, g) in modes.iter().enumerate() {
                let o = run_gpu(g, &scene, &case, &reference);
                failures += &describe_nan(&case, &reference, &o);
                let tri_leaks: Vec<usize> = o
                    .leaks
                    .iter()
                    .copied()
                    .filter(|&i| {
                        !traverse::intersect_brute_force(&case.tris, &case.rays[i], &g.mode.opts)
                            .is_hit()
                    })
                    .collect();
                let culled = o.leaks.len() - tri_leaks.len();
                let must_not_leak: &[usize] = match g.mode.name {
                    "robust" | "watertight" => &o.leaks,
                    _ => &[],
                };
                if !must_not_leak.is_empty() {
                    failures += &format!(
                        "\n{} / {}: {} of {} rays leak:{}",
                        case.name,
                        g.name,
                        must_not_leak.len(),
                        o.rays,
                        o.describe(&case, &reference, must_not_leak)
                    );
                }
                if g.mode.name == "standard" && o.rate(o.leaks.len()) > 0.1 {
                    failures += &format!(
                        "\n{} / {}: leak rate {:.2}% > 10%:{}",
                        case.name,
                        g.name,
                        100.0 * o.rate(o.leaks.len()),
                        o.describe(&case, &reference, &o.leaks)
                    );
                }
                totals[k].0 += o.leaks.len();
                totals[k].1 += o.rays;
                let cell = if g.mode.name == "watertight" {
                    format!(
                        "{}+{culled} {:.3}%",
                        tri_leaks.len(),
                        100.0 * o.rate(o.leaks.len())
                    )
                } else {
                    format!("{} {:.3}%", o.leaks.len(), 100.0 * o.rate(o.leaks.len()))
                };
                line += &format!(" {cell:>18}");
            }
            println!("{line}");
        }
    }
    let mut line = format!("{:<36} {:>6}", "all cases (leaks per million rays)", "");
    for &(leaks, rays) in &totals {
        line += &format!(" {:>18.0}", 1e6 * leaks as f64 / rays.max(1) as f64);
    }
    println!("{line}");
    println!("{what}: {:.1} s", start.elapsed().as_secs_f64());
    assert!(failures.is_empty(), "{failures}");
}

#[test]
fn gpu_watertight_sphere_at_every_scale_and_offset() {
    // Subdivision 3 (1,280 triangles, 642 vertices) and a quarter of the CPU suite's rays:
    // ~3.7K rays per case, 6 configurations, 15 cases within lavapipe's budget.
    watertight_cases("sphere", |scale, offset| {
        harness::sphere_case(scale, offset, 3, 2048, 1024, 0x5EED)
    });
}

#[test]
fn gpu_watertight_plane_at_every_scale_and_offset() {
    watertight_cases("plane", |scale, offset| {
        harness::plane_case(scale, offset, 12, 2048, 0x91A7E)
    });
}

// ---------------------------------------------------------------------------------------------
// Axis-parallel, in-plane, grazing; degenerate triangles

#[test]
fn gpu_axis_parallel_in_plane_and_grazing_rays_agree_with_f64() {
    let Some((ctx, _serial)) = gpu() else { return };
    let case = harness::axis_parallel_case(8192, 0xA71);
    let reference = case.reference();
    let scene = upload(ctx, &case);
    let mut failures = String::new();
    for g in gpu_modes(ctx) {
        let o = run_gpu(&g, &scene, &case, &reference);
        failures += &describe_nan(&case, &reference, &o);
        let bad = beyond_resolution(&o);
        println!(
            "{:<18} {} rays: {} mismatches ({} false hits, {} false misses, {} wrong t), {} ties, {} within f32 resolution",
            g.name,
            o.rays,
            o.mismatches(),
            o.false_hits.len(),
            o.false_misses.len(),
            o.wrong_hits.len(),
            o.ties,
            o.resolution_ties
        );
        if g.mode.name == "standard" {
            // Möller–Trumbore divides by det ≈ rounding noise for rays in the plane: measured,
            // bounded loosely.
            if o.rate(bad.len()) > 0.05 {
                failures += &format!(
                    "\n{}: {:.2}% mismatches > 5%:{}",
                    g.name,
                    100.0 * o.rate(bad.len()),
                    o.describe(&case, &reference, &bad)
                );
            }
        } else if !bad.is_empty() {
            failures += &format!(
                "\n{}: {} mismatches with f64 beyond f32 resolution:{}",
                g.name,
                bad.len(),
                o.describe(&case, &reference, &bad)
            );
        }
    }
    assert!(failures.is_empty(), "{failures}");
}

#[test]
fn gpu_degenerate_triangles_never_give_false_hits_or_nan() {
    let Some((ctx, _serial)) = gpu() else { return };
    let case = harness::degenerate_case(600, 12, 0xDE6);
    let reference = case.reference();
    let scene = upload(ctx, &case);
    let mut failures = String::new();
    for g in gpu_modes(ctx) {
        let o = run_gpu(&g, &scene, &case, &reference);
        failures += &describe_nan(&case, &reference, &o);
        let zero = harness::zero_area_hits(&case, &o);
        println!(
            "{:<18} {} rays: {} hits, {} on zero-area triangles, {} false hits, {} false misses, {} ties, {} within f32 resolution",
            g.name,
            o.rays,
            o.hits.iter().filter(|h| h.is_hit()).count(),
            zero.len(),
            o.false_hits.len(),
            o.false_misses.len(),
            o.ties,
            o.resolution_ties
        );
        if !o.false_hits.is_empty() {
            failures += &format!(
                "\n{}: {} hits where f64 misses (beyond f32 resolution):{}",
                g.name,
                o.false_hits.len(),
                o.describe(&case, &reference, &o.false_hits)
            );
        }
        if !zero.is_empty() {
            failures += &format!(
                "\n{}: {} hits on zero-area triangles:{}",
                g.name,
                zero.len(),
                o.describe(&case, &reference, &zero)
            );
        }
    }
    assert!(failures.is_empty(), "{failures}");
}

// ---------------------------------------------------------------------------------------------
// Invalid rays

/// NaN / inf in origin, direction or interval, zero directions, `tmin ≥ tmax`: every kernel
/// and mode reports a miss (closest and any-hit), without tripping the iteration cap and
/// within 60 s. The invalid rays are interleaved with valid ones aimed at the same triangle
/// (which must hit), so packets mix both kinds of lanes.
#[test]
fn gpu_invalid_rays_miss_without_hanging() {
    let Some((ctx, _serial)) = gpu() else { return };
    let case = harness::sphere_case(1.0, 0.0, 3, 16, 0, 1);
    let target = case.tris[0];
    let named = harness::invalid_rays(&target);
    let p = (target[0] + target[1] + target[2]) / 3.0;
    let n = (target[1] - target[0])
        .cross(target[2] - target[0])
        .normalize();
    let valid = Ray::infinite(p + n, -n);
    // 8 rounds of (every invalid ray, then a valid one): ~160 rays over 3 packets of 64.
    let mut rays = Vec::new();
    let mut what = Vec::new();
    for _ in 0..8 {
        for (w, r) in &named {
            rays.push(*r);
            what.push(Some(*w));
        }
        rays.push(valid);
        what.push(None);
    }
    let scene = Arc::new(upload(ctx, &case));
    let rays = Arc::new(rays);
    for g in gpu_modes(ctx) {
        let (tx, rx) = mpsc::channel();
        let (s, r, name) = (scene.clone(), rays.clone(), g.name.clone());
        std::thread::spawn(move || {
            let hits = g.tracer.intersect(&s, &r);
            let bits = g.tracer.occluded(&s, &r);
            let _ = tx.send((hits, bits));
        });
        let (hits, bits) = match rx.recv_timeout(Duration::from_secs(60)) {
            Ok(v) => v,
            Err(e) => panic!("{name} on invalid rays: no answer after 60 s ({e})"),
        };
        let hits = hits.unwrap_or_else(|e| panic!("{name} on invalid rays (closest): {e}"));
        let bits = bits.unwrap_or_else(|e| panic!("{name} on invalid rays (any-hit): {e}"));
        for (i, w) in what.iter().enumerate() {
            let occluded = bits[i / 32] >> (i % 32) & 1 == 1;
            let h = &hits[i];
            let nan = h.t.is_nan() || h.u.is_nan() || h.v.is_nan();
            match w {
                Some(w) => {
                    assert!(
                        !h.is_hit() && !occluded && !nan,
                        "{name} / {w}: ray {i} {:?} reported {} (occluded {occluded})",
                        rays[i],
                        harness::fmt_hit(h)
                    );
                }
                None => assert!(
                    h.is_hit() && occluded,
                    "{name}: the valid ray {i} {:?} missed ({}, occluded {occluded})",
                    rays[i],
                    harness::fmt_hit(h)
                ),
            }
        }
        println!("{name}: {} invalid rays miss", named.len() * 8);
    }
}

// ---------------------------------------------------------------------------------------------
// Self-intersection

/// Shadow rays from hit points on a sphere of radius 1 centred 1e5 radii from the origin
/// (the CPU suite's case): `robust` with the Wächter–Binder offset has 0 self-hits on both
/// kernels; the rates without an offset and with a naive 1e-4 epsilon are printed. The
/// primary hits come from the CPU (robust), so every kernel sees the same shadow rays.
#[test]
fn gpu_self_intersection_far_from_origin() {
    let Some((ctx, _serial)) = gpu() else { return };
    let case = harness::self_intersection_case(5, 4096);
    let primary = traverse::intersect(&case.bvh, &case.tris, &case.rays, &TraceOptions::robust());
    assert!(
        primary.iter().all(Hit::is_hit),
        "every primary ray aims inside the sphere"
    );
    let scene = upload(ctx, &case);
    let modes = gpu_modes(ctx);
    let mut failures = String::new();
    for offset in [Offset::None, Offset::Epsilon, Offset::WaechterBinder] {
        let (shadow, from) = harness::shadow_rays(&case, &primary, offset, 7);
        let f64_blocked = reference64::occluded_f64(&case.bvh, &case.tris, &shadow)
            .iter()
            .filter(|&&b| b)
            .count();
        for g in &modes {
            let hits = gpu_intersect(g, &scene, &case.name, &shadow);
            let self_hits: Vec<usize> = (0..shadow.len())
                .filter(|&i| hits[i].is_hit() && hits[i].prim == from[i])
                .collect();
            println!(
                "{offset:?} / {}: {} shadow rays, {} self-hits ({:.3}%), f64 occluded {f64_blocked}",
                g.name,
                shadow.len(),
                self_hits.len(),
                100.0 * self_hits.len() as f64 / shadow.len() as f64,
            );
            if offset == Offset::WaechterBinder && g.mode.name == "robust" {
                for &i in self_hits.iter().take(5) {
                    failures += &format!(
                        "\n{} + Wächter–Binder: ray {i}: origin {:?} dir {:?} from prim {} got {}",
                        g.name,
                        shadow[i].origin,
                        shadow[i].dir,
                        from[i],
                        harness::fmt_hit(&hits[i])
                    );
                }
                if self_hits.len() > 5 {
                    failures += &format!("\n  ... {} self-hits in all", self_hits.len());
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "robust must have 0 self-hits:{failures}"
    );
}

/// The harness's box is closed, and a ray from inside hits it on every kernel and mode (a
/// smoke test of the wiring: prim ids in original order, t in ray units).
#[test]
fn gpu_harness_wiring() {
    let Some((ctx, _serial)) = gpu() else { return };
    let tris = harness::box_tris(Vec3::splat(-1.0), Vec3::splat(1.0));
    let case = Case::new(
        "box".into(),
        tris,
        vec![Ray::infinite(Vec3::ZERO, Vec3::new(0.3, -0.2, 0.9))],
        Expect::AllHit,
    );
    let reference = case.reference();
    let scene = upload(ctx, &case);
    for g in gpu_modes(ctx) {
        let o = run_gpu(&g, &scene, &case, &reference);
        assert!(
            o.leaks.is_empty() && o.mismatches() == 0 && o.nan.is_empty(),
            "{}: {o:?}",
            g.name
        );
        assert_eq!(o.hits[0].prim, reference[0].prim, "{}", g.name);
    }
}

// ---------------------------------------------------------------------------------------------
// Beyond 1e±12; the shared threshold

/// Beyond 1e±12 the f32 watertight test over- or underflows; `robust` rescales it per ray by
/// a power of two from the root box (`watertight_pre` in `shaders/ray_tri.wgsl`, twin of
/// `raypack_bvh::robust::ray_scale`) and must not leak on either kernel, at 1e-15 and 1e15
/// (offsets 0, 1e3 and 2e5 radii) and at 1e-20 and 1e18; `standard` and `watertight` are
/// printed.
#[test]
fn gpu_robust_rescales_beyond_f32_range() {
    let Some((ctx, _serial)) = gpu() else { return };
    let modes = gpu_modes(ctx);
    let mut cases = Vec::new();
    for &scale in &[1e-15f32, 1e15] {
        for &offset in &harness::OFFSETS {
            cases.push(harness::sphere_case(scale, offset, 3, 2048, 1024, 0xB17));
        }
        cases.push(harness::plane_case(scale, 1e3, 16, 2048, 0xB18));
    }
    for &scale in &[1e-20f32, 1e18] {
        cases.push(harness::sphere_case(scale, 0.0, 3, 2048, 1024, 0xB16));
    }
    let mut failures = String::new();
    for case in &cases {
        let reference = case.reference();
        let scene = upload(ctx, case);
        let mut line = format!("{:<36} {:>6}", case.name, case.rays.len());
        for g in &modes {
            let o = run_gpu(g, &scene, case, &reference);
            failures += &describe_nan(case, &reference, &o);
            if g.mode.name == "robust" && !o.leaks.is_empty() {
                failures += &format!(
                    "\n{} / {}: {} of {} rays leak:{}",
                    case.name,
                    g.name,
                    o.leaks.len(),
                    o.rays,
                    o.describe(case, &reference, &o.leaks)
                );
            }
            line += &format!(" {}={:.2}%", g.name, 100.0 * o.rate(o.leaks.len()));
        }
        println!("{line}");
    }
    assert!(failures.is_empty(), "{failures}");
}

/// `DET_EPS` in `shaders/ray_tri.wgsl` is `raypack_bvh::traverse::WATERTIGHT_DET_EPS`, bit
/// for bit (the WGSL literal is the shortest decimal that reads back as the same f32).
#[test]
fn wgsl_det_eps_matches_the_cpu() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shaders/ray_tri.wgsl");
    let src = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let line = src
        .lines()
        .find(|l| l.starts_with("const DET_EPS: f32 = "))
        .unwrap_or_else(|| panic!("{path}: no `const DET_EPS: f32 = ...;` line"));
    let lit = line
        .trim_start_matches("const DET_EPS: f32 = ")
        .trim_end_matches(';');
    let v: f32 = lit
        .parse()
        .unwrap_or_else(|e| panic!("{path}: DET_EPS literal {lit:?}: {e}"));
    assert_eq!(
        v.to_bits(),
        traverse::WATERTIGHT_DET_EPS.to_bits(),
        "{path}: DET_EPS = {v:e}, CPU WATERTIGHT_DET_EPS = {:e}",
        traverse::WATERTIGHT_DET_EPS
    );
}
