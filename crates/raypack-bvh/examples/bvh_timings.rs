//! Build and traversal timings of the builder crate on the shared scenes.
//!
//! ```text
//! cargo run --release -p raypack-bvh --example bvh_timings [-- --reps 7 --size 1024 --quick]
//! ```
//! Single-thread numbers run with `threads = 1` (builds) and inside a 1-thread rayon pool
//! (traversal). Build time = triangles in memory → finished tree (boxes included), median of
//! `--reps` runs. Traversal: the peers' 1024² camera (`shared/peers/scene.py`).

use std::time::{Duration, Instant};

use glam::Vec3;
use raypack_bvh::traverse::{self, AnyHit, Counted, TraceOptions, TriangleTest};
use raypack_bvh::{BuildConfig, Bvh, Strategy, build_triangles, quality_pct};
use raypack_testkit as kit;

/// The median wall time of `reps` runs of `f`, in ms.
fn median_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    kit::median(
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str, default: usize| -> usize {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|s| s.parse().ok())
            .unwrap_or(default)
    };
    let reps = arg("--reps", 5).max(1);
    let size = arg("--size", 1024).max(1);
    let quick = args.iter().any(|a| a == "--quick");

    // `--scale N...`: binned 3D (balanced) and sweep build times on random soups of N triangles,
    // 1 and 2 threads.
    if let Some(i) = args.iter().position(|a| a == "--scale") {
        for n in args[i + 1..].iter().filter_map(|s| s.parse::<usize>().ok()) {
            let mut rng = kit::Rng::new(7);
            let tris = kit::soup(n, 2.0 / (n as f32).cbrt(), &mut rng);
            for cfg in [BuildConfig::balanced(), BuildConfig::quality()] {
                for threads in [1, 2] {
                    let c = cfg.clone().with_threads(threads);
                    let t = Instant::now();
                    let bvh = build_triangles(&tris, &c);
                    let ms = t.elapsed().as_secs_f64() * 1e3;
                    println!(
                        "soup {n:>9} {:<10} threads {threads}: {ms:>9.1} ms  SAH {:.3}  depth {}",
                        c.strategy.name(),
                        bvh.sah_cost_default(),
                        bvh.depth()
                    );
                }
            }
        }
        return;
    }
    // `--quality-all`: SAH quality of the binned builders on every shared scene.
    if args.iter().any(|a| a == "--quality-all") {
        for (name, tris) in kit::readable_shared_meshes() {
            let exact = build_triangles(&tris, &BuildConfig::quality()).sah_cost_default();
            let mut line = format!("{:<28} {:>8} tris  exact {exact:>8.3}", name, tris.len());
            for (s, bins) in [
                (Strategy::Binned1d, 16),
                (Strategy::Binned3d, 8),
                (Strategy::Binned3d, 16),
                (Strategy::Binned3d, 32),
            ] {
                let c = build_triangles(
                    &tris,
                    &BuildConfig::balanced().with_strategy(s).with_bins(bins),
                )
                .sah_cost_default();
                line += &format!(
                    "  {}/{bins} {:.2}%",
                    if s == Strategy::Binned1d { "1d" } else { "3d" },
                    quality_pct(exact, c)
                );
            }
            println!("{line}");
        }
        return;
    }
    let mut scenes: Vec<(&str, Vec<[Vec3; 3]>)> = vec![("stanford_bunny", kit::bunny())];
    match kit::load_gltf(&kit::shared_scene("flight_helmet/FlightHelmet.gltf")) {
        Ok(t) => scenes.push(("flight_helmet", t)),
        Err(e) => eprintln!("flight_helmet skipped: {e}"),
    }
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("1-thread pool");

    for (name, tris) in &scenes {
        println!("\n== {name}: {} triangles", tris.len());
        println!(
            "{:<22} {:>7} {:>9} {:>10} {:>9} {:>7} {:>6}",
            "builder", "threads", "build_ms", "sah", "quality", "nodes", "depth"
        );
        let row = |label: &str, threads: usize, ms: f64, bvh: &Bvh, exact: f32| {
            let sah = bvh.sah_cost_default();
            println!(
                "{label:<22} {threads:>7} {ms:>9.2} {sah:>10.3} {:>8.2}% {:>7} {:>6}",
                quality_pct(exact, sah),
                bvh.nodes.len(),
                bvh.depth()
            );
        };
        let boxes = kit::boxes_of(tris);
        let time_build = |cfg: &BuildConfig| -> (f64, Bvh) {
            let mut bvh = Bvh::default();
            let ms = median_ms(reps, || bvh = build_triangles(tris, cfg));
            if let Err(e) = bvh.validate(&boxes) {
                panic!("{} produced an invalid tree: {e}", cfg.strategy);
            }
            (ms, bvh)
        };

        let q = BuildConfig::quality().with_threads(1);
        let (ms, exact_bvh) = time_build(&q);
        let exact = exact_bvh.sah_cost_default();
        row("sweep_sah", 1, ms, &exact_bvh, exact);
        let (ms2, b2) = time_build(&q.clone().with_threads(2));
        row("sweep_sah", 2, ms2, &b2, exact);
        assert_eq!(b2, exact_bvh, "thread count changed the tree");

        let bin_counts: &[u32] = if quick {
            &[8, 16]
        } else {
            &[4, 8, 12, 16, 24, 32, 64]
        };
        for strategy in [Strategy::Binned1d, Strategy::Binned3d] {
            for &bins in bin_counts {
                let cfg = BuildConfig::balanced()
                    .with_strategy(strategy)
                    .with_bins(bins)
                    .with_threads(1);
                let (ms, bvh) = time_build(&cfg);
                row(&format!("{strategy} {bins} bins"), 1, ms, &bvh, exact);
            }
        }
        let (ms, bvh) = time_build(&BuildConfig::balanced().with_threads(2));
        row("binned_3d 16 bins", 2, ms, &bvh, exact);

        // obvhs PLOC (single thread: obvhs is built without its `parallel` feature).
        let otris = kit::obvhs_triangles(tris);
        let mut obvhs_medium = None;
        for (label, params) in [
            ("obvhs ploc fastest", obvhs::BvhBuildParams::fastest_build()),
            ("obvhs ploc medium", obvhs::BvhBuildParams::medium_build()),
        ] {
            let mut b = obvhs::bvh2::Bvh2::default();
            let ms = median_ms(reps, || {
                let mut d = Duration::ZERO;
                b = obvhs::bvh2::builder::build_bvh2_from_tris(&otris, params, &mut d);
            });
            let conv = Bvh::from_obvhs_bvh2(&b);
            match conv.validate(&boxes) {
                Ok(_) => {}
                Err(e) => println!("  ({label}: converted tree fails validate: {e})"),
            }
            row(label, 1, ms, &conv, exact);
            obvhs_medium = Some(b);
        }

        // Traversal, single thread, peers' camera.
        let rays = kit::camera_rays(kit::bounds(tris), size, size);
        let bvh = build_triangles(tris, &BuildConfig::balanced().with_threads(1));
        let gpu = bvh.gpu_triangles(tris);
        println!("traversal, {size}x{size} camera rays, 1 thread (binned_3d 16 bins tree):");
        let mrays = |ms: f64| rays.len() as f64 / ms / 1e3;
        for (label, opts) in [
            ("standard", TraceOptions::default()),
            (
                "watertight",
                TraceOptions {
                    test: TriangleTest::Watertight,
                    conservative_slabs: false,
                },
            ),
            ("watertight+conservative", TraceOptions::robust()),
        ] {
            let mut hits = Vec::new();
            let ms_orig = one.install(|| {
                median_ms(reps, || {
                    hits = traverse::intersect(&bvh, tris, &rays, &opts)
                })
            });
            let nh = hits.iter().filter(|h| h.is_hit()).count();
            let ms_leaf = one.install(|| {
                median_ms(reps, || {
                    hits = traverse::intersect(&bvh, &gpu, &rays, &opts)
                })
            });
            println!(
                "  {label:<24} original order {:>6.2} Mrays/s   leaf-ordered {:>6.2} Mrays/s   ({nh} hits)",
                mrays(ms_orig),
                mrays(ms_leaf)
            );
        }
        let (_, st) = one
            .install(|| traverse::intersect(&bvh, tris, &rays, &Counted(TraceOptions::default())));
        println!(
            "  per ray: {:.2} nodes visited, {:.2} boxes, {:.2} triangles",
            st.nodes_visited as f64 / st.rays as f64,
            st.boxes_tested as f64 / st.rays as f64,
            st.tris_tested as f64 / st.rays as f64
        );
        let mut occl = Vec::new();
        let ms = one.install(|| {
            median_ms(reps, || {
                occl = traverse::intersect(&bvh, tris, &rays, &AnyHit(TraceOptions::default()))
            })
        });
        println!(
            "  any-hit (standard)       original order {:>6.2} Mrays/s",
            mrays(ms)
        );

        // obvhs reference traversal on its own medium tree, same rays, same thread.
        if let Some(ob) = obvhs_medium {
            let ordered: Vec<obvhs::triangle::Triangle> = ob
                .primitive_indices
                .iter()
                .map(|&p| otris[p as usize])
                .collect();
            let mut n = 0usize;
            let ms = median_ms(reps, || {
                n = 0;
                for r in &rays {
                    let mut hit = obvhs::ray::RayHit::none();
                    if ob.ray_traverse(kit::obvhs_ray(r), &mut hit, |ray, id| {
                        ordered[id].intersect(ray)
                    }) {
                        n += 1;
                    }
                }
            });
            println!(
                "  obvhs ray_traverse (its medium PLOC tree)   {:>6.2} Mrays/s   ({n} hits)",
                mrays(ms)
            );
        }
    }
}
