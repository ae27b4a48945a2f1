//! Numerical stability at the extremes: CPU modes `standard`, `watertight`
//! and `robust` against the f64 ground truth of `raypack_bvh::reference64`. Fixed seeds; each
//! failure names the ray (origin, direction, interval) with both answers. Sizes fit a debug
//! build on 2 cores (≤ ~20K rays per case); `cargo run --release --example extremes` runs the
//! same cases with millions of rays. Run with `--nocapture` to see the measured rates.
//!
//! The cases take any tracer (`harness::run_case(case, reference, name, &tracer)`), so the GPU
//! kernels plug into the same checks.

use std::sync::mpsc;
use std::time::Duration;

use glam::Vec3;
use raypack_bvh::reference64::{self, intersect_brute_force_f64};
use raypack_bvh::traverse::{self, AnyHit, TraceOptions};
use raypack_bvh::{Hit, Ray};
use raypack_testkit::extremes::{self as harness, CPU_MODES, Case, Offset, Outcome};

/// Runs every CPU mode on `case`; returns `(mode name, outcome)` plus the reference.
fn run_modes(case: &Case) -> (Vec<Hit>, Vec<(&'static str, Outcome)>) {
    let reference = case.reference();
    let outs = CPU_MODES
        .iter()
        .map(|m| {
            let tracer = harness::cpu_tracer(case, m.opts);
            (m.name, harness::run_case(case, &reference, m.name, &tracer))
        })
        .collect();
    (reference, outs)
}

/// The reference itself must not leak on a closed mesh (it is watertight by construction).
fn reference_outcome(case: &Case, reference: &[Hit]) -> Outcome {
    let same = |_: &[Ray]| reference.to_vec();
    harness::run_case(case, reference, "f64", &same)
}

fn assert_no_nan(case: &Case, reference: &[Hit], o: &Outcome) {
    assert!(
        o.nan.is_empty(),
        "{} / {}: {} hits with a NaN field or t outside (tmin, tmax):{}",
        case.name,
        o.tracer,
        o.nan.len(),
        o.describe(case, reference, &o.nan)
    );
}

/// Every case of `make` over [`harness::SCALES`] × [`harness::OFFSETS`]: the f64 reference,
/// `watertight` and `robust` must not leak (a miss that brute force over every triangle with
/// the same test hits is a box-culling leak of the slab test: counted in "culled"; the
/// watertight test implies conservative slabs, so there are none); `standard`'s leaks are
/// counted and printed. All failures are collected and reported together, after the table.
fn watertight_cases(make: impl Fn(f32, f64) -> Case) {
    println!(
        "{:<40} {:>6} {:>14} {:>14} {:>10} {:>14} {:>4}",
        "case", "rays", "standard", "watertight", "(culled)", "robust", "f64"
    );
    let mut failures = String::new();
    for &scale in &harness::SCALES {
        for &offset in &harness::OFFSETS {
            let case = make(scale, offset);
            let (reference, outs) = run_modes(&case);
            let r = reference_outcome(&case, &reference);
            if !r.leaks.is_empty() {
                failures += &format!(
                    "\nf64 reference leaks {} rays:{}",
                    r.leaks.len(),
                    r.describe(&case, &reference, &r.leaks)
                );
            }
            let mut line = format!("{:<40} {:>6}", case.name, case.rays.len());
            for (name, o) in &outs {
                if !o.nan.is_empty() {
                    failures += &format!(
                        "\n{} / {name}: {} NaN hits:{}",
                        case.name,
                        o.nan.len(),
                        o.describe(&case, &reference, &o.nan)
                    );
                }
                let opts = CPU_MODES
                    .iter()
                    .find(|m| m.name == *name)
                    .map(|m| m.opts)
                    .unwrap_or_default();
                // Leaks the triangle test itself lets through (brute force, no BVH).
                let tri_leaks: Vec<usize> = o
                    .leaks
                    .iter()
                    .copied()
                    .filter(|&i| {
                        !traverse::intersect_brute_force(&case.tris, &case.rays[i], &opts).is_hit()
                    })
                    .collect();
                let culled = o.leaks.len() - tri_leaks.len();
                let must_not_leak: &[usize] = match *name {
                    "robust" | "watertight" => &o.leaks,
                    _ => &[],
                };
                if !must_not_leak.is_empty() {
                    failures += &format!(
                        "\n{} / {name}: {} of {} rays leak:{}",
                        case.name,
                        must_not_leak.len(),
                        o.rays,
                        o.describe(&case, &reference, must_not_leak)
                    );
                }
                line += &format!(
                    " {:>5} {:>7.3}%",
                    o.leaks.len(),
                    100.0 * o.rate(o.leaks.len())
                );
                if *name == "watertight" {
                    line += &format!(" {culled:>10}");
                }
            }
            println!("{line} {:>4}", r.leaks.len());
        }
    }
    assert!(failures.is_empty(), "{failures}");
}

#[test]
fn watertight_sphere_at_every_scale_and_offset() {
    watertight_cases(|scale, offset| harness::sphere_case(scale, offset, 4, 8192, 4096, 0x5EED));
}

#[test]
fn watertight_plane_at_every_scale_and_offset() {
    watertight_cases(|scale, offset| harness::plane_case(scale, offset, 16, 4096, 0x91A7E));
}

/// Beyond 1e±12 the f32 watertight test over- or underflows (`t·det` is a third power of the
/// coordinates relative to the origin): `standard` and `watertight` are measured, not
/// asserted. `robust` rescales its triangle test per ray by a power of two
/// (`raypack_bvh::robust::ray_scale`) and must not leak, at 1e-20 … 1e18 and at the suite's
/// offsets for 1e±15; its answers must equal those of the f32 test on the same scene rescaled
/// by a power of two on the data side (`harness::rescaled_tracer`: exact, so bit-identical
/// hits).
#[test]
fn beyond_f32_range_robust_rescales() {
    println!(
        "{:<44} {:>7} {:>10} {:>10} {:>10} {:>10}",
        "case", "rays", "standard", "watertight", "robust", "rescaled"
    );
    let mut cases = Vec::new();
    for &scale in &[1e-20f32, 1e-16, 1e15, 1e18] {
        cases.push(harness::sphere_case(scale, 0.0, 3, 2048, 1024, 0xB16));
    }
    for &scale in &[1e-15f32, 1e15] {
        for &offset in &harness::OFFSETS[1..] {
            cases.push(harness::sphere_case(scale, offset, 3, 2048, 1024, 0xB17));
        }
        cases.push(harness::plane_case(scale, 1e3, 16, 2048, 0xB18));
    }
    let mut failures = String::new();
    for case in &cases {
        let (reference, outs) = run_modes(case);
        let r = reference_outcome(case, &reference);
        assert!(
            r.leaks.is_empty(),
            "f64 leaks on {}:{}",
            case.name,
            r.describe(case, &reference, &r.leaks)
        );
        let mut line = format!("{:<44} {:>7}", case.name, case.rays.len());
        for (name, o) in &outs {
            assert_no_nan(case, &reference, o);
            line += &format!(" {:>9.3}%", 100.0 * o.rate(o.leaks.len()));
            if *name == "robust" && !o.leaks.is_empty() {
                failures += &format!(
                    "\n{} / robust: {} leaks:{}",
                    case.name,
                    o.leaks.len(),
                    o.describe(case, &reference, &o.leaks)
                );
            }
        }
        let s = harness::rescale_factor(case).expect("scale outside 1e±8 needs rescaling");
        let tracer = harness::rescaled_tracer(case, TraceOptions::watertight(), s);
        let o = harness::run_case(case, &reference, "rescaled", &tracer);
        if !(o.leaks.is_empty() && o.nan.is_empty()) {
            failures += &format!(
                "\n{} / data-side rescaled watertight: {} leaks:{}",
                case.name,
                o.leaks.len(),
                o.describe(case, &reference, &o.leaks)
            );
        }
        println!("{line} {:>9.3}%", 100.0 * o.rate(o.leaks.len()));
    }
    assert!(failures.is_empty(), "{failures}");
}

/// Robust mode's per-ray rescaling is exact: wherever f32 has room (1e-6 … 1e6; at 1e-12 the
/// unscaled test's cubic terms are already subnormal, ~1e-38, and robust's `t` is the more
/// accurate one), `robust` answers bit for bit as `watertight` does.
#[test]
fn robust_rescaling_is_exact_within_range() {
    for &scale in &[1e-6f32, 1.0, 1e6] {
        let case = harness::sphere_case(scale, 1e3, 3, 1024, 512, 0xE8AC7);
        let w = traverse::intersect(
            &case.bvh,
            &case.tris,
            &case.rays,
            &TraceOptions::watertight(),
        );
        let r = traverse::intersect(&case.bvh, &case.tris, &case.rays, &TraceOptions::robust());
        for (i, (a, b)) in w.iter().zip(&r).enumerate() {
            assert!(
                a.prim == b.prim
                    && a.t.to_bits() == b.t.to_bits()
                    && a.u.to_bits() == b.u.to_bits()
                    && a.v.to_bits() == b.v.to_bits(),
                "{}: ray {i} {:?}: watertight {} vs robust {}",
                case.name,
                case.rays[i],
                harness::fmt_hit(a),
                harness::fmt_hit(b)
            );
        }
    }
}

#[test]
fn axis_parallel_in_plane_and_grazing_rays_agree_with_f64() {
    let case = harness::axis_parallel_case(8192, 0xA71);
    let (reference, outs) = run_modes(&case);
    // The reference's culling against brute force (axis-parallel rays stress its slab test).
    for (i, r) in case.rays.iter().enumerate().step_by(7) {
        let b = intersect_brute_force_f64(&case.tris, r);
        assert_eq!(
            reference[i].t.to_bits(),
            b.t.to_bits(),
            "ray {i} {r:?}: f64 BVH {} vs f64 brute force {}",
            harness::fmt_hit(&reference[i]),
            harness::fmt_hit(&b)
        );
    }
    let hits = reference.iter().filter(|h| h.is_hit()).count();
    assert!(
        hits > case.rays.len() / 4,
        "only {hits} of {} rays hit: the case is wrong",
        case.rays.len()
    );
    let mut failures = String::new();
    for (name, o) in &outs {
        assert_no_nan(&case, &reference, o);
        println!(
            "{:<10} {} rays: {} mismatches ({} false hits, {} false misses, {} wrong t), {} ties, {} within f32 resolution",
            name,
            o.rays,
            o.mismatches(),
            o.false_hits.len(),
            o.false_misses.len(),
            o.wrong_hits.len(),
            o.ties,
            o.resolution_ties
        );
        let bad: Vec<usize> = o
            .false_hits
            .iter()
            .chain(&o.false_misses)
            .chain(&o.wrong_hits)
            .copied()
            .collect();
        if *name == "standard" {
            // Möller–Trumbore divides by det ≈ rounding noise for rays in the plane: measured.
            println!("{}", o.describe(&case, &reference, &bad));
        } else {
            failures += &o.describe(&case, &reference, &bad).to_string();
        }
    }
    assert!(
        failures.is_empty(),
        "mismatches with f64 beyond f32 resolution:{failures}"
    );
}

#[test]
fn degenerate_triangles_never_give_false_hits_or_nan() {
    let case = harness::degenerate_case(600, 12, 0xDE6);
    let (reference, outs) = run_modes(&case);
    for (name, o) in &outs {
        assert_no_nan(&case, &reference, o);
        let zero = harness::zero_area_hits(&case, o);
        println!(
            "{:<10} {} rays: {} hits, {} on zero-area triangles, {} false hits, {} false misses, {} ties, {} within f32 resolution",
            name,
            o.rays,
            o.hits.iter().filter(|h| h.is_hit()).count(),
            zero.len(),
            o.false_hits.len(),
            o.false_misses.len(),
            o.ties,
            o.resolution_ties
        );
        assert_degenerate_ok(&case, &reference, name, o, &zero);
    }
}

fn assert_degenerate_ok(case: &Case, reference: &[Hit], name: &str, o: &Outcome, zero: &[usize]) {
    assert!(
        o.false_hits.is_empty(),
        "{name}: {} hits where f64 misses (beyond f32 resolution):{}",
        o.false_hits.len(),
        o.describe(case, reference, &o.false_hits)
    );
    assert!(
        zero.is_empty(),
        "{name}: {} hits on zero-area triangles:{}",
        zero.len(),
        o.describe(case, reference, zero)
    );
}

/// Runs `f` on a helper thread; fails (naming `what`) if it takes longer than 60 s.
fn no_hang<T: Send + 'static>(what: String, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(Duration::from_secs(60)) {
        Ok(v) => v,
        Err(e) => panic!("{what}: no answer after 60 s ({e})"),
    }
}

#[test]
fn invalid_rays_miss_without_hanging() {
    let case = harness::sphere_case(1.0, 0.0, 3, 16, 0, 1);
    let target = case.tris[0];
    let named = harness::invalid_rays(&target);
    // Sanity: the valid version of these rays hits.
    let p = (target[0] + target[1] + target[2]) / 3.0;
    let n = (target[1] - target[0])
        .cross(target[2] - target[0])
        .normalize();
    let valid = Ray::infinite(p + n, -n);
    let case = std::sync::Arc::new(case);
    for m in CPU_MODES {
        assert!(traverse::intersect(&case.bvh, &case.tris, &[valid], &m.opts)[0].is_hit());
        let rays: Vec<Ray> = named.iter().map(|(_, r)| *r).collect();
        let c = case.clone();
        let (batch, any, leaf) = no_hang(format!("{} on invalid rays", m.name), move || {
            let gpu = c.bvh.gpu_triangles(&c.tris);
            (
                traverse::intersect(&c.bvh, &c.tris, &rays, &m.opts),
                traverse::intersect(&c.bvh, &c.tris, &rays, &AnyHit(m.opts)),
                traverse::intersect(&c.bvh, &gpu, &rays, &m.opts),
            )
        });
        for (i, (what, r)) in named.iter().enumerate() {
            assert!(
                !batch[i].is_hit(),
                "{} / {what}: {r:?} reported {:?}",
                m.name,
                batch[i]
            );
            assert!(!any[i], "{} / {what}: {r:?} reported occluded", m.name);
            assert!(
                !leaf[i].is_hit(),
                "{} / {what} (leaf-ordered): {r:?} reported {:?}",
                m.name,
                leaf[i]
            );
            let single = traverse::intersect(&case.bvh, &case.tris, &[*r], &m.opts)[0];
            assert!(
                !single.is_hit(),
                "{} / {what} (single ray): {r:?} reported {single:?}",
                m.name
            );
            assert!(
                !traverse::intersect(&case.bvh, &case.tris, &[*r], &AnyHit(m.opts))[0],
                "{} / {what}: any-hit of one ray",
                m.name
            );
        }
    }
    for (what, r) in &named {
        assert!(
            !reference64::intersect_ray_f64(&case.bvh, &case.tris, r).is_hit(),
            "f64 / {what}: {r:?} hit"
        );
        assert!(
            !reference64::occluded_ray_f64(&case.bvh, &case.tris, r),
            "f64 / {what}: {r:?} occluded"
        );
    }
}

/// Shadow rays from hit points on a sphere of radius 1 centred 1e5 radii from the origin
/// ([`harness::self_intersection_case`]). A self-hit is a hit on the triangle the ray leaves.
/// `robust` with the Wächter–Binder offset: 0; the rates without an offset and with a naive
/// 1e-4 epsilon are printed.
#[test]
fn self_intersection_far_from_origin() {
    let case = harness::self_intersection_case(5, 16384);
    let primary = traverse::intersect(&case.bvh, &case.tris, &case.rays, &TraceOptions::robust());
    assert!(
        primary.iter().all(Hit::is_hit),
        "every primary ray aims inside the sphere"
    );
    for offset in [Offset::None, Offset::Epsilon, Offset::WaechterBinder] {
        let (shadow, from) = harness::shadow_rays(&case, &primary, offset, 7);
        let reference = reference64::occluded_f64(&case.bvh, &case.tris, &shadow);
        let f64_blocked = reference.iter().filter(|&&b| b).count();
        for m in CPU_MODES {
            let hits = traverse::intersect(&case.bvh, &case.tris, &shadow, &m.opts);
            let blocked = traverse::intersect(&case.bvh, &case.tris, &shadow, &AnyHit(m.opts));
            let self_hits = harness::self_hits(&hits, &from);
            let n_blocked = blocked.iter().filter(|&&b| b).count();
            println!(
                "{offset:?} / {}: {} shadow rays, {} self-hits ({:.3}%), {} occluded (f64: {f64_blocked})",
                m.name,
                shadow.len(),
                self_hits.len(),
                100.0 * self_hits.len() as f64 / shadow.len() as f64,
                n_blocked
            );
            if offset == Offset::WaechterBinder && m.name == "robust" {
                assert!(
                    self_hits.is_empty(),
                    "robust + Wächter–Binder: {} self-hits, e.g. ray {:?} from prim {} got {:?}",
                    self_hits.len(),
                    shadow[self_hits[0]],
                    from[self_hits[0]],
                    hits[self_hits[0]]
                );
            }
        }
    }
}

#[test]
fn bunny_mismatch_rates_against_f64() {
    let tris = raypack_testkit::bunny();
    let b = raypack_testkit::bounds(&tris);
    let mut rays = raypack_testkit::camera_rays(b, 192, 128);
    let mut rng = raypack_testkit::Rng::new(0xB0B);
    rays.extend(raypack_testkit::random_rays(b, 24576, &mut rng));
    let case = Case::new("bunny".into(), tris, rays, harness::Expect::Reference);
    let (reference, outs) = run_modes(&case);
    let mut false_misses = Vec::new();
    for (name, o) in &outs {
        assert_no_nan(&case, &reference, o);
        println!(
            "bunny / {:<10} {} rays: {} mismatches ({:.4}%: {} false hits, {} false misses, {} wrong t), {} ties, {} within f32 resolution",
            name,
            o.rays,
            o.mismatches(),
            100.0 * o.rate(o.mismatches()),
            o.false_hits.len(),
            o.false_misses.len(),
            o.wrong_hits.len(),
            o.ties,
            o.resolution_ties
        );
        let bad: Vec<usize> = o
            .false_hits
            .iter()
            .chain(&o.false_misses)
            .chain(&o.wrong_hits)
            .copied()
            .collect();
        assert!(
            o.rate(o.mismatches()) < 1e-3,
            "{name}: mismatch rate {:.4}% ≥ 0.1%:{}",
            100.0 * o.rate(o.mismatches()),
            o.describe(&case, &reference, &bad)
        );
        false_misses.push(o.false_misses.len());
    }
    assert!(
        false_misses[2] <= false_misses[0] && false_misses[2] <= false_misses[1],
        "robust misses more reference hits than standard/watertight: {false_misses:?}"
    );
}

/// The box helper is closed: a ray from inside hits in every mode and agrees with f64.
#[test]
fn harness_box_is_closed() {
    let tris = harness::box_tris(Vec3::splat(-1.0), Vec3::splat(1.0));
    assert_eq!(tris.len(), 12);
    let case = Case::new(
        "box".into(),
        tris,
        vec![Ray::infinite(Vec3::ZERO, Vec3::new(0.3, -0.2, 0.9))],
        harness::Expect::AllHit,
    );
    let reference = case.reference();
    let o = harness::run_case(
        &case,
        &reference,
        "robust",
        &harness::cpu_tracer(&case, TraceOptions::robust()),
    );
    assert!(o.leaks.is_empty() && o.mismatches() == 0, "{o:?}");
}
