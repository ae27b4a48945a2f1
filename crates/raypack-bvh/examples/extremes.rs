//! The extremes suite at full size: millions of rays per case, in release.
//!
//! ```text
//! cargo run --release -p raypack-bvh --example extremes [-- --rays N] [--only sphere|plane|beyond|bunny|self|cost|precision]
//! ```
//!
//! Prints, per precision mode: leak rates of the watertightness cases (sphere and plane at
//! every scale × offset, and beyond the f32 range, with the power-of-two rescaling), mismatch
//! rates against the f64 reference on the bunny, self-hit rates of shadow rays far from the
//! origin, and the cost of invalid (NaN / inf / empty-interval) rays relative to valid ones.
//! Same cases as `tests/extremes.rs`, at larger sizes.

use std::time::Instant;

use raypack_bvh::traverse::{self, AnyHit, TraceOptions};
use raypack_bvh::{Hit, Ray, reference64};
use raypack_testkit::extremes::{self as harness, CPU_MODES, Case, Offset};
use raypack_testkit::{self as kit, Rng};

fn leaks(case: &Case, hits: &[Hit]) -> (usize, usize) {
    let miss = hits.iter().filter(|h| !h.is_hit()).count();
    let nan = hits
        .iter()
        .zip(&case.rays)
        .filter(|(h, r)| {
            h.is_hit()
                && (h.t.is_nan() || h.u.is_nan() || h.v.is_nan() || !(h.t > r.tmin && h.t < r.tmax))
        })
        .count();
    (miss, nan)
}

fn watertight_table(title: &str, cases: impl Iterator<Item = Case>) {
    println!("\n## {title}\n");
    println!(
        "| case | rays | standard leaks | watertight leaks | robust leaks | NaN | Mrays/s (robust) |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|");
    for case in cases {
        let mut line = format!("| {} | {} |", case.name, case.rays.len());
        let mut nan_total = 0;
        let mut mrays = 0.0;
        for m in CPU_MODES {
            let t0 = Instant::now();
            let hits = traverse::intersect(&case.bvh, &case.tris, &case.rays, &m.opts);
            let dt = t0.elapsed().as_secs_f64();
            let (miss, nan) = leaks(&case, &hits);
            nan_total += nan;
            line += &format!(
                " {miss} ({:.4}%) |",
                100.0 * miss as f64 / case.rays.len() as f64
            );
            mrays = case.rays.len() as f64 / dt / 1e6;
        }
        println!("{line} {nan_total} | {mrays:.1} |");
    }
}

fn beyond_range(n: usize) {
    println!("\n## Beyond the f32 range of the watertight test (sphere, offset 0)\n");
    println!("| scale | rays | standard | watertight | robust | robust rescaled by 2^k | f64 |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    for &scale in &[1e-20f32, 1e-16, 1e-14, 1e-13, 1e13, 1e14, 1e15, 1e18, 1e20] {
        let case = harness::sphere_case(scale, 0.0, 5, n, n / 4, 0xB16);
        let mut line = format!("| {scale:e} | {} |", case.rays.len());
        for m in CPU_MODES {
            let hits = traverse::intersect(&case.bvh, &case.tris, &case.rays, &m.opts);
            let (miss, _) = leaks(&case, &hits);
            line += &format!(" {:.3}% |", 100.0 * miss as f64 / case.rays.len() as f64);
        }
        let s = harness::rescale_factor(&case).unwrap_or(1.0);
        let tracer = harness::rescaled_tracer(&case, TraceOptions::robust(), s);
        let (miss, _) = leaks(&case, &tracer(&case.rays));
        let reference = case.reference();
        let (fmiss, _) = leaks(&case, &reference);
        println!(
            "{line} {:.3}% (s = 2^{}) | {fmiss} |",
            100.0 * miss as f64 / case.rays.len() as f64,
            s.log2() as i32
        );
    }
}

fn bunny(n_random: usize) {
    let tris = kit::bunny();
    let b = kit::bounds(&tris);
    let mut rays = kit::camera_rays(b, 1024, 768);
    let mut rng = Rng::new(0xB0B);
    rays.extend(kit::random_rays(b, n_random, &mut rng));
    let case = Case::new("bunny".into(), tris, rays, harness::Expect::Reference);
    let t0 = Instant::now();
    let reference = case.reference();
    let dt_ref = t0.elapsed().as_secs_f64();
    println!(
        "\n## Bunny vs the f64 reference ({} camera + random rays; f64: {:.2} Mrays/s)\n",
        case.rays.len(),
        case.rays.len() as f64 / dt_ref / 1e6
    );
    println!(
        "| mode | mismatches | rate | false hits | false misses | wrong t | ties | within f32 resolution | t rel. diff > 1e-6 | Mrays/s |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for m in CPU_MODES {
        let t0 = Instant::now();
        let tracer = harness::cpu_tracer(&case, m.opts);
        let o = harness::run_case(&case, &reference, m.name, &tracer);
        let dt = t0.elapsed().as_secs_f64();
        let t_diff = o
            .hits
            .iter()
            .zip(&reference)
            .filter(|(a, b)| {
                a.is_hit() && b.is_hit() && ((a.t - b.t).abs() as f64) > 1e-6 * f64::from(b.t.abs())
            })
            .count();
        println!(
            "| {} | {} | {:.5}% | {} | {} | {} | {} | {} | {:.3}% | {:.1} |",
            m.name,
            o.mismatches(),
            100.0 * o.rate(o.mismatches()),
            o.false_hits.len(),
            o.false_misses.len(),
            o.wrong_hits.len(),
            o.ties,
            o.resolution_ties,
            100.0 * t_diff as f64 / o.rays as f64,
            o.rays as f64 / dt / 1e6
        );
    }
}

fn self_hits(n: usize) {
    let case = harness::self_intersection_case(6, n);
    let primary = traverse::intersect(&case.bvh, &case.tris, &case.rays, &TraceOptions::robust());
    println!(
        "\n## Self-intersection: shadow rays from a sphere of radius 1 at 1e5 radii ({} rays)\n",
        n
    );
    println!(
        "| origin offset | standard | watertight | robust | occluded (robust) | occluded (f64) |"
    );
    println!("|---|---:|---:|---:|---:|---:|");
    for offset in [Offset::None, Offset::Epsilon, Offset::WaechterBinder] {
        let (shadow, from) = harness::shadow_rays(&case, &primary, offset, 7);
        let mut line = format!("| {offset:?} |");
        let mut occ = 0;
        for m in CPU_MODES {
            let hits = traverse::intersect(&case.bvh, &case.tris, &shadow, &m.opts);
            let sh = harness::self_hits(&hits, &from).len();
            line += &format!(" {:.3}% |", 100.0 * sh as f64 / shadow.len() as f64);
            occ = traverse::intersect(&case.bvh, &case.tris, &shadow, &AnyHit(m.opts))
                .iter()
                .filter(|&&b| b)
                .count();
        }
        let f = reference64::occluded_f64(&case.bvh, &case.tris, &shadow)
            .iter()
            .filter(|&&b| b)
            .count();
        println!("{line} {occ} | {f} |");
    }
}

/// Speed of the precision modes on the bunny, 1 thread: `n` camera rays and `n` random rays
/// (closest hit), best of 7 runs with the modes interleaved (the machine is shared). Struct
/// literals only, so the same code times older trees.
fn precision_cost(n: usize) {
    use raypack_bvh::traverse::TriangleTest;
    let tris = kit::bunny();
    let b = kit::bounds(&tris);
    let bvh = raypack_bvh::build_triangles(&tris, &raypack_bvh::BuildConfig::balanced());
    let side = (n as f64).sqrt() as usize;
    let camera = kit::camera_rays(b, side, side);
    let mut rng = Rng::new(0xC057);
    let random = kit::random_rays(b, camera.len(), &mut rng);
    let modes = [
        (
            "standard",
            TraceOptions {
                test: TriangleTest::Standard,
                conservative_slabs: false,
            },
        ),
        (
            "standard+conservative",
            TraceOptions {
                test: TriangleTest::Standard,
                conservative_slabs: true,
            },
        ),
        (
            "watertight",
            TraceOptions {
                test: TriangleTest::Watertight,
                conservative_slabs: false,
            },
        ),
        (
            "robust",
            TraceOptions {
                test: TriangleTest::Watertight,
                conservative_slabs: true,
            },
        ),
    ];
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    println!(
        "\n## Precision modes: bunny ({} triangles), 1 thread, best of 7",
        tris.len()
    );
    for (what, rays) in [("camera", &camera), ("random", &random)] {
        let mut best = [f64::INFINITY; 4];
        let mut hits = [0usize; 4];
        for _ in 0..7 {
            for (k, (_, opts)) in modes.iter().enumerate() {
                let t = Instant::now();
                let h = one.install(|| traverse::intersect(&bvh, &tris, rays, opts));
                best[k] = best[k].min(t.elapsed().as_secs_f64());
                hits[k] = h.iter().filter(|h| h.is_hit()).count();
            }
        }
        for (k, (name, _)) in modes.iter().enumerate() {
            println!(
                "{what:<7} {name:<22} {:>7.2} Mrays/s  ({:+.1}% time vs standard, {} hits of {})",
                rays.len() as f64 / best[k] / 1e6,
                100.0 * (best[k] / best[0] - 1.0),
                hits[k],
                rays.len()
            );
        }
    }
}

/// Cost of rays that must miss (rejected before traversal) and of finite-but-extreme rays,
/// relative to valid camera rays on the bunny: best of 5 runs of `n` rays each.
fn invalid_ray_cost(n: usize) {
    let tris = kit::bunny();
    let b = kit::bounds(&tris);
    let bvh = raypack_bvh::build_triangles(&tris, &raypack_bvh::BuildConfig::balanced());
    let side = (n as f64).sqrt() as usize;
    let valid = kit::camera_rays(b, side, side);
    let n = valid.len();
    let variant = |f: &dyn Fn(&Ray, usize) -> Ray| -> Vec<Ray> {
        valid.iter().enumerate().map(|(i, r)| f(r, i)).collect()
    };
    let nan = f32::NAN;
    let kinds: Vec<(&str, Vec<Ray>)> = vec![
        ("valid camera rays", valid.clone()),
        (
            "NaN origin",
            variant(&|r, _| Ray {
                origin: [nan, r.origin[1], r.origin[2]],
                ..*r
            }),
        ),
        (
            "NaN direction",
            variant(&|r, _| Ray {
                dir: [r.dir[0], nan, r.dir[2]],
                ..*r
            }),
        ),
        (
            "inf direction",
            variant(&|r, _| Ray {
                dir: [f32::INFINITY, r.dir[1], r.dir[2]],
                ..*r
            }),
        ),
        ("NaN tmax", variant(&|r, _| Ray { tmax: nan, ..*r })),
        (
            "tmin > tmax",
            variant(&|r, _| Ray {
                tmin: 2.0,
                tmax: 1.0,
                ..*r
            }),
        ),
        (
            "mixed: every 4th invalid",
            variant(&|r, i| {
                if i % 4 == 0 {
                    Ray {
                        origin: [nan; 3],
                        ..*r
                    }
                } else {
                    *r
                }
            }),
        ),
        (
            "finite, origin at 1e30",
            variant(&|r, _| Ray {
                origin: [1e30, 1e30, 1e30],
                ..*r
            }),
        ),
        (
            "finite, denormal direction (every 4096th ray)",
            variant(&|r, _| Ray {
                dir: (r.d() * 1e-40).to_array(),
                ..*r
            })
            .into_iter()
            .step_by(4096)
            .collect(),
        ),
    ];
    println!("\n## Cost of invalid and extreme rays (bunny, {n} rays each, best of 5)\n");
    println!("| rays | mode | ns/ray | ratio to valid |");
    println!("|---|---|---:|---:|");
    for m in CPU_MODES {
        let mut base = 0.0;
        for (name, rays) in &kinds {
            let mut best = f64::INFINITY;
            for _ in 0..5 {
                let t0 = Instant::now();
                let h = traverse::intersect(&bvh, &tris, rays, &m.opts);
                best = best.min(t0.elapsed().as_secs_f64());
                std::hint::black_box(h);
            }
            let ns = best * 1e9 / rays.len() as f64;
            if base == 0.0 {
                base = ns;
            }
            println!("| {name} | {} | {ns:.1} | {:.3} |", m.name, ns / base);
        }
    }
}

fn main() {
    let mut rays = 2_000_000usize;
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--rays")
        && let Some(v) = args.get(i + 1).and_then(|v| v.parse().ok())
    {
        rays = v;
    }
    let only = args
        .iter()
        .position(|a| a == "--only")
        .and_then(|i| args.get(i + 1))
        .cloned();
    let run = |name: &str| only.as_deref().is_none_or(|o| o == name);
    println!(
        "# raypack extremes (rays per watertightness case ≈ {rays}; {} rayon threads)",
        rayon::current_num_threads()
    );
    let t0 = Instant::now();
    if run("sphere") {
        watertight_table(
            "Watertightness: closed icosphere (subdiv 6, 81,920 triangles), rays from inside",
            harness::SCALES.iter().flat_map(|&s| {
                harness::OFFSETS
                    .iter()
                    .map(move |&o| harness::sphere_case(s, o, 6, rays * 3 / 4, rays / 4, 0x5EED))
            }),
        );
    }
    if run("plane") {
        watertight_table(
            "Watertightness: plane (64 × 64 quads), rays from above at interior points, vertices, edges",
            harness::SCALES.iter().flat_map(|&s| {
                harness::OFFSETS
                    .iter()
                    .map(move |&o| harness::plane_case(s, o, 64, rays, 0x91A7E))
            }),
        );
    }
    if run("beyond") {
        beyond_range(rays / 4);
    }
    if run("bunny") {
        bunny(rays / 2);
    }
    if run("self") {
        self_hits(rays / 2);
    }
    if run("cost") {
        invalid_ray_cost(1 << 20);
    }
    if run("precision") {
        precision_cost(1 << 19);
    }
    println!("\n(total {:.1} s)", t0.elapsed().as_secs_f64());
}
