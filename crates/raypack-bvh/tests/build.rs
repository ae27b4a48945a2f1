//! Builder tests: every tree is validated; degenerate inputs; determinism across thread counts;
//! binned quality against the exact sweep; validate() rejects corrupt trees.

use glam::Vec3;
use raypack_bvh::{
    Aabb, BuildConfig, Bvh, BvhError, BvhNode, MAX_DEPTH, Strategy, build, build_triangles,
    quality_pct,
};
use raypack_testkit::{Rng, boxes_of, bunny, soup};

/// Builds with `cfg` and validates; returns the tree.
fn built(boxes: &[Aabb], centroids: &[Vec3], cfg: &BuildConfig) -> Bvh {
    let bvh = build(boxes, centroids, cfg);
    let stats = bvh.validate(boxes).unwrap_or_else(|e| {
        panic!(
            "{} built an invalid tree over {} prims: {e}",
            cfg.strategy,
            boxes.len()
        )
    });
    assert!(stats.depth <= MAX_DEPTH);
    assert!(
        stats.max_leaf_size <= cfg.max_leaf_size,
        "leaf of {} > max {}",
        stats.max_leaf_size,
        cfg.max_leaf_size
    );
    assert_eq!(stats.depth, bvh.depth());
    bvh
}

fn centroids(boxes: &[Aabb]) -> Vec<Vec3> {
    boxes.iter().map(Aabb::center).collect()
}

fn all_configs() -> Vec<BuildConfig> {
    let mut v = Vec::new();
    for s in Strategy::ALL {
        v.push(BuildConfig::balanced().with_strategy(s).with_threads(1));
        v.push(BuildConfig {
            max_leaf_size: 1,
            ..BuildConfig::fast().with_strategy(s).with_threads(1)
        });
    }
    v
}

#[test]
fn random_soups_validate() {
    for seed in 0..4u64 {
        let mut rng = Rng::new(seed);
        let n = [1, 7, 1000, 6000][seed as usize];
        let tris = soup(n, 0.05, &mut rng);
        let boxes = boxes_of(&tris);
        for cfg in all_configs() {
            let a = built(&boxes, &centroids(&boxes), &cfg);
            // The triangle helper gives the same tree as boxes + box centres.
            assert_eq!(
                a,
                build_triangles(&tris, &cfg),
                "{} seed {seed}",
                cfg.strategy
            );
        }
    }
}

#[test]
fn bunny_all_strategies_and_quality() {
    let tris = bunny();
    assert_eq!(tris.len(), 69_451);
    let boxes = boxes_of(&tris);
    let mut costs = Vec::new();
    for s in Strategy::ALL {
        let cfg = BuildConfig::balanced().with_strategy(s);
        let bvh = build_triangles(&tris, &cfg);
        let st = bvh.validate(&boxes).unwrap_or_else(|e| panic!("{s}: {e}"));
        costs.push((s, st.sah_cost));
    }
    let exact = costs[0].1;
    // The exact sweep reproduces the peers' full-sweep cost (the peers' table: 31.16).
    assert!((exact - 31.16).abs() < 0.05, "sweep SAH {exact}");
    for &(s, c) in &costs {
        let q = quality_pct(exact, c);
        println!("{s}: SAH {c:.3}, quality {q:.2} %");
        assert!(q <= 100.0 + 1e-3, "{s} beats the exact sweep: {q}");
    }
    let q3 = quality_pct(exact, costs[2].1);
    assert!(q3 >= 98.0, "binned 3D quality {q3:.2} % < 98 %");
    assert!(costs[1].1 >= costs[2].1, "1D binning should not beat 3D");
    assert_eq!(costs[3].0, Strategy::Binned3dSweep);
    let qh = quality_pct(exact, costs[3].1);
    assert!(qh >= 99.0, "hybrid quality {qh:.2} % < 99 %");
    assert!(
        costs[3].1 <= costs[2].1,
        "the hybrid should not lose to plain 3D binning"
    );
}

// ------------------------------------------------------------------------------------------
// The hybrid (binned 3D above, exact sweep below `sweep_below`)

/// A threshold covering the root hands the whole build to the exact sweep: the tree, leaf
/// order included, equals the sweep's (both break centroid ties by input position).
#[test]
fn hybrid_with_threshold_above_n_is_the_sweep() {
    let mut rng = Rng::new(11);
    for n in [2usize, 9, 300, 3000] {
        let tris = soup(n, 0.05, &mut rng);
        let boxes = boxes_of(&tris);
        let c = centroids(&boxes);
        let sweep = built(&boxes, &c, &BuildConfig::quality().with_threads(1));
        let cfg = BuildConfig {
            sweep_below: 4096,
            ..BuildConfig::balanced().with_threads(1)
        };
        assert_eq!(cfg.strategy, Strategy::Binned3dSweep);
        assert_eq!(built(&boxes, &c, &cfg), sweep, "n = {n}");
    }
}

/// The same with negative, signed-zero and heavily repeated centroids (the global sweep sorts
/// 3000 keys by radix, the hand-over by comparison: both must give the same order).
#[test]
fn hybrid_is_the_sweep_with_ties_and_negative_centroids() {
    let mut rng = Rng::new(21);
    let vals = [-3.5f32, -1.0, -0.0, 0.0, 0.25, 2.0, 1e-30, -1e30];
    let boxes: Vec<Aabb> = (0..3000)
        .map(|_| {
            let mut pick = || vals[(rng.next_u64() % vals.len() as u64) as usize];
            let c = Vec3::new(pick(), pick(), pick());
            Aabb::new(c - Vec3::splat(0.1), c + Vec3::splat(0.1))
        })
        .collect();
    let c: Vec<Vec3> = boxes
        .iter()
        .map(|b| {
            let m = b.center();
            // Keep exact -0.0 / 0.0 centroids where the box is symmetric around zero.
            Vec3::select(m.abs().cmplt(Vec3::splat(1e-6)), m * 0.0, m)
        })
        .collect();
    let sweep = built(&boxes, &c, &BuildConfig::quality().with_threads(1));
    let cfg = BuildConfig {
        sweep_below: 4096,
        ..BuildConfig::balanced().with_threads(1)
    };
    assert_eq!(built(&boxes, &c, &cfg), sweep);
}

/// With the hand-over and the adaptive bins both off the hybrid is plain 3D binning.
#[test]
fn hybrid_with_both_knobs_off_is_plain_binning() {
    let mut rng = Rng::new(12);
    let tris = soup(5000, 0.05, &mut rng);
    let boxes = boxes_of(&tris);
    let c = centroids(&boxes);
    let plain = built(
        &boxes,
        &c,
        &BuildConfig::balanced()
            .with_strategy(Strategy::Binned3d)
            .with_threads(1),
    );
    let cfg = BuildConfig {
        sweep_below: 0,
        prims_per_bin: 0,
        ..BuildConfig::balanced().with_threads(1)
    };
    assert_eq!(built(&boxes, &c, &cfg), plain);
}

/// Hand-overs below the fork threshold, forks above it: the same tree for 1, 2 and the
/// ambient threads, at several thresholds (the subtree handed over is built on one thread).
#[test]
fn hybrid_same_tree_for_any_thread_count() {
    let mut rng = Rng::new(13);
    let tris = soup(30_000, 0.02, &mut rng);
    let boxes = boxes_of(&tris);
    for (sweep_below, prims_per_bin) in [(64, 4), (256, 4), (1024, 16), (4096, 1)] {
        let cfg = BuildConfig {
            sweep_below,
            prims_per_bin,
            ..BuildConfig::balanced()
        };
        let one = build_triangles(&tris, &cfg.clone().with_threads(1));
        one.validate(&boxes).expect("valid");
        assert_eq!(one, build_triangles(&tris, &cfg.clone().with_threads(2)));
        assert_eq!(one, build_triangles(&tris, &cfg.clone().with_threads(0)));
    }
}

/// The default builder reaches ≥ 98 % of the exact sweep's SAH quality on every shared scene
/// (the builders' target; plain 16-bin binning misses it on three of them).
#[test]
fn default_quality_on_every_shared_scene() {
    let files = raypack_testkit::all_shared_scene_files();
    assert!(files.len() >= 10, "only {} shared scenes", files.len());
    for f in &files {
        let scene = raypack_scene::load(&f.to_string_lossy())
            .unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let tris = scene.triangles();
        let exact = build_triangles(&tris, &BuildConfig::quality()).sah_cost_default();
        let bvh = build_triangles(&tris, &BuildConfig::default());
        bvh.validate(&boxes_of(&tris)).expect("valid");
        let q = quality_pct(exact, bvh.sah_cost_default());
        println!("{}: {} tris, quality {q:.2} %", scene.name, tris.len());
        assert!(
            q >= 98.0,
            "{}: default quality {q:.2} % < 98 %",
            f.display()
        );
    }
}

#[test]
fn same_tree_for_any_thread_count() {
    let mut rng = Rng::new(42);
    let tris = soup(20_000, 0.02, &mut rng);
    let pool2 = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("pool");
    let pool1 = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    for s in Strategy::ALL {
        let cfg = BuildConfig::balanced().with_strategy(s);
        let serial = build_triangles(&tris, &cfg.clone().with_threads(1));
        let dedicated2 = build_triangles(&tris, &cfg.clone().with_threads(2));
        let ambient2 = pool2.install(|| build_triangles(&tris, &cfg.clone().with_threads(0)));
        let ambient1 = pool1.install(|| build_triangles(&tris, &cfg.clone().with_threads(0)));
        serial.validate(&boxes_of(&tris)).expect("valid");
        assert_eq!(serial, dedicated2, "{s}: 1 vs 2 threads");
        assert_eq!(serial, ambient2, "{s}: 1 vs ambient 2-thread pool");
        assert_eq!(serial, ambient1, "{s}: 1 vs ambient 1-thread pool");
    }
}

#[test]
fn siblings_adjacent_and_depth_first() {
    let mut rng = Rng::new(3);
    let tris = soup(3000, 0.05, &mut rng);
    for s in Strategy::ALL {
        let bvh = build_triangles(&tris, &BuildConfig::balanced().with_strategy(s));
        for (i, n) in bvh.nodes.iter().enumerate() {
            if !n.is_leaf() {
                let c = n.left_or_first as usize;
                assert!(c > i && c % 2 == 1, "{s}: node {i} children at {c}");
            }
        }
    }
}

#[test]
fn degenerate_inputs() {
    let p = Vec3::new(1.0, 2.0, 3.0);
    let unit = Aabb::new(p, p + Vec3::ONE);
    let point = Aabb::new(p, p);
    let nan = Aabb::new(Vec3::NAN, Vec3::NAN);
    let inf = Aabb::new(Vec3::NEG_INFINITY, Vec3::INFINITY);
    let mut rng = Rng::new(9);
    let mut mixed: Vec<Aabb> = (0..500)
        .map(|_| {
            let c = rng.vec3(-1.0, 1.0);
            Aabb::new(c, c + Vec3::splat(0.01))
        })
        .collect();
    for i in (0..500).step_by(7) {
        mixed[i] = if i % 2 == 0 { nan } else { inf };
    }
    mixed[3] = Aabb::EMPTY;
    let line: Vec<Aabb> = (0..200)
        .map(|i| {
            let a = Vec3::new(i as f32, 0.0, 0.0);
            Aabb::new(a, a + Vec3::X)
        })
        .collect();
    let cases: Vec<(&str, Vec<Aabb>)> = vec![
        ("one prim", vec![unit]),
        ("two prims", vec![unit, Aabb::new(p + 5.0, p + 6.0)]),
        ("all identical boxes", vec![unit; 300]),
        ("all identical points", vec![point; 300]),
        ("zero-area line", line),
        ("all NaN", vec![nan; 50]),
        ("mixed NaN / inf / empty", mixed),
    ];
    for (name, boxes) in &cases {
        for cfg in all_configs() {
            let bvh = build(boxes, &centroids(boxes), &cfg);
            bvh.validate(boxes)
                .unwrap_or_else(|e| panic!("{name}, {}: {e}", cfg.strategy));
            assert!(
                bvh.nodes
                    .iter()
                    .all(|n| !n.min.iter().chain(&n.max).any(|x| x.is_nan()))
            );
        }
    }
    // NaN centroids with valid boxes.
    let boxes = vec![unit; 40];
    let c = vec![Vec3::NAN; 40];
    for cfg in all_configs() {
        build(&boxes, &c, &cfg)
            .validate(&boxes)
            .expect("NaN centroids");
    }
    // Empty input: an empty tree.
    let empty = build(&[], &[], &BuildConfig::default());
    assert!(empty.is_empty());
    empty.validate(&[]).expect("empty tree is valid");
    // Mismatched lengths: the common prefix.
    let b = build(&[unit, unit, unit], &[p], &BuildConfig::default());
    b.validate(&[unit]).expect("prefix");
    // Triangles with NaN vertices.
    let tris = vec![
        [Vec3::NAN, Vec3::ONE, Vec3::ZERO],
        [Vec3::ZERO, Vec3::X, Vec3::Y],
        [Vec3::NAN; 3],
    ];
    for s in Strategy::ALL {
        let bvh = build_triangles(&tris, &BuildConfig::balanced().with_strategy(s));
        bvh.validate(&boxes_of(&tris)).expect("NaN vertices");
    }
}

#[test]
fn out_of_range_config_is_clamped() {
    let mut rng = Rng::new(5);
    let tris = soup(500, 0.05, &mut rng);
    let boxes = boxes_of(&tris);
    for s in Strategy::ALL {
        let cfg = BuildConfig {
            strategy: s,
            bins: 0,
            sweep_below: u32::MAX,
            prims_per_bin: 0,
            max_leaf_size: 0,
            min_leaf_size: 99,
            traversal_cost: f32::NAN,
            intersection_cost: -1.0,
            threads: 1,
        };
        let bvh = build(&boxes, &centroids(&boxes), &cfg);
        let st = bvh.validate(&boxes).expect("valid");
        assert_eq!(st.max_leaf_size, 1);
    }
}

/// Geometrically growing boxes make a greedy SAH peel one primitive per level; the depth
/// guard must keep the tree within MAX_DEPTH.
#[test]
fn depth_is_bounded() {
    let boxes: Vec<Aabb> = (-60..60)
        .map(|i| {
            let s = 2f32.powi(i);
            Aabb::new(Vec3::splat(s), Vec3::splat(s * 1.5))
        })
        .collect();
    for s in Strategy::ALL {
        let cfg = BuildConfig {
            max_leaf_size: 1,
            ..BuildConfig::balanced().with_strategy(s)
        };
        let bvh = built(&boxes, &centroids(&boxes), &cfg);
        println!("{s}: depth {}", bvh.depth());
    }
}

#[test]
fn presets() {
    assert_eq!(BuildConfig::default(), BuildConfig::balanced());
    assert_eq!(BuildConfig::quality().strategy, Strategy::SweepSah);
    assert_eq!(BuildConfig::fast().strategy, Strategy::Binned3d);
    assert_eq!(BuildConfig::balanced().strategy, Strategy::Binned3dSweep);
    for s in Strategy::ALL {
        assert_eq!(Strategy::from_name(s.name()), Some(s));
    }
    assert_eq!(Strategy::from_name("nope"), None);
    assert_eq!(BuildConfig::preset("fast"), Some(BuildConfig::fast()));
    assert_eq!(BuildConfig::preset("nope"), None);
}

#[test]
fn sah_cost_and_stats() {
    // Two unit boxes far apart: root area, two leaves.
    let a = Aabb::new(Vec3::ZERO, Vec3::ONE);
    let b = Aabb::new(Vec3::splat(9.0), Vec3::splat(10.0));
    let bvh = build(&[a, b], &[a.center(), b.center()], &BuildConfig::default());
    let st = bvh.validate(&[a, b]).expect("valid");
    assert_eq!((st.nodes, st.leaves, st.inner, st.depth), (3, 2, 1, 2));
    let root = Aabb::new(Vec3::ZERO, Vec3::splat(10.0)).half_area();
    let expect = 1.0 + 2.0 * a.half_area() / root;
    assert!(
        (bvh.sah_cost_default() - expect).abs() < 1e-6,
        "{} vs {expect}",
        bvh.sah_cost_default()
    );
    assert!((bvh.sah_cost(2.0, 3.0) - (2.0 + 6.0 * a.half_area() / root)).abs() < 1e-6);
    let ls = bvh.leaf_stats();
    assert_eq!(
        (ls.leaves, ls.inner, ls.min_prims, ls.max_prims),
        (2, 1, 1, 1)
    );
    assert!((quality_pct(30.0, 40.0) - 75.0).abs() < 1e-4);
}

#[test]
fn obvhs_tree_converts_and_validates() {
    let tris = bunny();
    let otris = raypack_testkit::obvhs_triangles(&tris);
    let mut d = std::time::Duration::ZERO;
    let ob = obvhs::bvh2::builder::build_bvh2_from_tris(
        &otris,
        obvhs::BvhBuildParams::fastest_build(),
        &mut d,
    );
    let bvh = Bvh::from_obvhs_bvh2(&ob);
    let st = bvh.validate(&boxes_of(&tris)).expect("obvhs tree valid");
    // The peers' table: obvhs PLOC fastest on the bunny costs 38.02 with our formula.
    assert!((st.sah_cost - 38.02).abs() < 0.05, "{}", st.sah_cost);
}

// ------------------------------------------------------------------------------------------
// validate() rejects corrupt trees (and never loops)

fn small_tree() -> (Bvh, Vec<Aabb>) {
    let boxes: Vec<Aabb> = (0..8)
        .map(|i| {
            Aabb::new(
                Vec3::splat(i as f32 * 2.0),
                Vec3::splat(i as f32 * 2.0 + 1.0),
            )
        })
        .collect();
    let cfg = BuildConfig {
        max_leaf_size: 1,
        ..BuildConfig::balanced()
    };
    let bvh = build(&boxes, &centroids(&boxes), &cfg);
    bvh.validate(&boxes).expect("valid");
    (bvh, boxes)
}

fn first_inner(bvh: &Bvh, from: usize) -> usize {
    (from..bvh.nodes.len())
        .find(|&i| !bvh.nodes[i].is_leaf())
        .expect("an inner node")
}

#[test]
fn validate_rejects_corruption() {
    let (good, boxes) = small_tree();
    let check = |name: &str, bvh: &Bvh, boxes: &[Aabb], want: fn(&BvhError) -> bool| match bvh
        .validate(boxes)
    {
        Ok(_) => panic!("{name}: corrupt tree accepted"),
        Err(e) => assert!(want(&e), "{name}: unexpected error {e}"),
    };

    let mut b = good.clone();
    b.nodes[0].left_or_first = b.nodes.len() as u32 - 1;
    check("child out of range", &b, &boxes, |e| {
        matches!(e, BvhError::ChildOutOfRange { .. })
    });

    let mut b = good.clone();
    b.nodes[0].left_or_first = 0;
    check("child is the root", &b, &boxes, |e| {
        matches!(e, BvhError::ChildOutOfRange { .. })
    });

    // A cycle: an inner node below the root points back at the root's children.
    let mut b = good.clone();
    let i = first_inner(&b, 1);
    b.nodes[i].left_or_first = b.nodes[0].left_or_first;
    check("cycle", &b, &boxes, |e| {
        matches!(e, BvhError::NodeReachedTwice { .. })
    });

    let mut b = good.clone();
    b.prim_indices[1] = b.prim_indices[0];
    check("prim twice", &b, &boxes, |e| {
        matches!(
            e,
            BvhError::PrimReferencedTwice { .. } | BvhError::PrimNotContained { .. }
        )
    });

    let mut b = good.clone();
    b.prim_indices[0] = 99;
    check("prim index out of range", &b, &boxes, |e| {
        matches!(e, BvhError::PrimIndexOutOfRange { .. })
    });

    let mut b = good.clone();
    b.prim_indices.pop();
    check("prim count", &b, &boxes, |e| {
        matches!(e, BvhError::PrimCountMismatch { .. })
    });

    let mut b = good.clone();
    let leaf = b.nodes.iter().position(BvhNode::is_leaf).expect("leaf");
    b.nodes[leaf].count = 50;
    check("leaf range", &b, &boxes, |e| {
        matches!(e, BvhError::LeafRangeOutOfRange { .. })
    });

    let mut b = good.clone();
    let leaf = b.nodes.iter().position(BvhNode::is_leaf).expect("leaf");
    b.nodes[leaf].max[0] -= 0.5;
    check("leaf box too small", &b, &boxes, |e| {
        matches!(e, BvhError::PrimNotContained { .. })
    });

    let mut b = good.clone();
    b.nodes[0].min[1] += 0.5;
    check("root box too small", &b, &boxes, |e| {
        matches!(e, BvhError::ChildNotContained { .. })
    });

    let mut b = good.clone();
    b.nodes[0].max[2] = f32::NAN;
    check("NaN box", &b, &boxes, |e| {
        matches!(e, BvhError::NanBounds { .. })
    });

    let mut b = good.clone();
    b.nodes.push(BvhNode {
        count: 1,
        ..b.nodes[1]
    });
    b.nodes.push(BvhNode {
        count: 1,
        ..b.nodes[1]
    });
    check("unreachable", &b, &boxes, |e| {
        matches!(e, BvhError::UnreachableNode { .. })
    });

    check("empty mismatch", &Bvh::default(), &boxes, |e| {
        matches!(e, BvhError::EmptyMismatch { .. })
    });
}

#[test]
fn validate_rejects_too_deep() {
    // A hand-made chain: each inner node has a leaf and an inner child; 70 levels.
    let levels = 70usize;
    let b = Aabb::new(Vec3::ZERO, Vec3::ONE);
    let mut nodes = vec![BvhNode {
        min: [0.0; 3],
        left_or_first: 1,
        max: [1.0; 3],
        count: 0,
    }];
    for l in 0..levels - 1 {
        let c = nodes.len() as u32;
        let last = l == levels - 2;
        nodes.push(BvhNode {
            min: [0.0; 3],
            left_or_first: l as u32,
            max: [1.0; 3],
            count: 1,
        });
        nodes.push(BvhNode {
            min: [0.0; 3],
            left_or_first: if last { (levels - 1) as u32 } else { c + 2 },
            max: [1.0; 3],
            count: u32::from(last),
        });
    }
    let bvh = Bvh {
        nodes,
        prim_indices: (0..levels as u32).collect(),
    };
    let boxes = vec![b; levels];
    match bvh.validate(&boxes) {
        Err(BvhError::TooDeep { .. }) => {}
        other => panic!("expected TooDeep, got {other:?}"),
    }
}
