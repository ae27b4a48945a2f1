//! CPU traversal tests: brute force, obvhs, ±0.0 directions, watertightness, any-hit ⇔
//! closest-hit, invalid rays, corrupt trees.

use glam::Vec3;
use raypack_bvh::compare::{Agreement, classify, compare_hits};
use raypack_bvh::traverse::{self, AnyHit, Counted, TraceOptions, TriangleTest};
use raypack_bvh::{BuildConfig, Bvh, Hit, Ray, Strategy, build_triangles};
use raypack_testkit::{
    Rng, bounds, boxes_of, bunny, camera_rays, icosphere, obvhs_ray, random_rays, soup,
};

const ALL_OPTS: [TraceOptions; 4] = [
    TraceOptions {
        test: TriangleTest::Standard,
        conservative_slabs: false,
    },
    TraceOptions {
        test: TriangleTest::Standard,
        conservative_slabs: true,
    },
    TraceOptions {
        test: TriangleTest::Watertight,
        conservative_slabs: false,
    },
    TraceOptions {
        test: TriangleTest::Watertight,
        conservative_slabs: true,
    },
];

fn valid_bvh(tris: &[[Vec3; 3]], cfg: &BuildConfig) -> Bvh {
    let bvh = build_triangles(tris, cfg);
    bvh.validate(&boxes_of(tris))
        .unwrap_or_else(|e| panic!("{}: {e}", cfg.strategy));
    bvh
}

fn check_hit_sane(r: &Ray, h: &Hit) {
    if h.is_hit() {
        assert!(
            h.t.is_finite() && h.t > r.tmin && h.t < r.tmax,
            "bad t {h:?} for {r:?}"
        );
        assert!(h.u.is_finite() && h.v.is_finite(), "NaN barycentrics {h:?}");
    } else {
        assert_eq!(*h, Hit::MISS);
    }
}

/// BVH answers equal brute force (same triangle test) on random soups, for every strategy and
/// option; the leaf-ordered variant equals the original-order one bit for bit.
#[test]
fn agrees_with_brute_force() {
    let mut rng = Rng::new(11);
    let tris = soup(3000, 0.08, &mut rng);
    let rays = random_rays(bounds(&tris), 3000, &mut rng);
    for s in Strategy::ALL {
        let bvh = valid_bvh(&tris, &BuildConfig::balanced().with_strategy(s));
        let gpu = bvh.gpu_triangles(&tris);
        for opts in ALL_OPTS {
            let ours = traverse::intersect(&bvh, &tris, &rays, &opts);
            let brute: Vec<Hit> = rays
                .iter()
                .map(|r| traverse::intersect_brute_force(&tris, r, &opts))
                .collect();
            let c = compare_hits(&rays, &brute, &ours, &tris);
            assert!(c.ok(), "{s} {opts:?} vs brute force:\n{c}");
            assert!(
                c.hits_a > 500,
                "too few hits to mean anything: {}",
                c.hits_a
            );
            let leaf = traverse::intersect(&bvh, &gpu, &rays, &opts);
            assert_eq!(ours, leaf, "{s} {opts:?}: leaf-ordered differs");
            for (r, h) in rays.iter().zip(&ours) {
                check_hit_sane(r, h);
            }
        }
    }
}

/// Closest hit and any-hit agree on whether something is hit.
#[test]
fn any_hit_matches_closest_hit() {
    let tris = bunny();
    let bvh = valid_bvh(&tris, &BuildConfig::balanced());
    let gpu = bvh.gpu_triangles(&tris);
    let mut rng = Rng::new(5);
    let mut rays = camera_rays(bounds(&tris), 128, 128);
    rays.extend(random_rays(bounds(&tris), 20_000, &mut rng));
    // Short rays too, so tmax matters.
    for r in rays.iter_mut().skip(5000).step_by(3) {
        r.tmax = 0.02;
    }
    for opts in ALL_OPTS {
        let hits = traverse::intersect(&bvh, &tris, &rays, &opts);
        let occ = traverse::intersect(&bvh, &tris, &rays, &AnyHit(opts));
        let occ_leaf = traverse::intersect(&bvh, &gpu, &rays, &AnyHit(opts));
        for (i, ((h, &o), &ol)) in hits.iter().zip(&occ).zip(&occ_leaf).enumerate() {
            assert_eq!(
                h.is_hit(),
                o,
                "ray {i} {:?}: closest {h:?} vs occluded {o}",
                rays[i]
            );
            assert_eq!(o, ol, "ray {i}: leaf-ordered any-hit differs");
            assert_eq!(
                o,
                traverse::intersect(&bvh, &tris, &rays[i..=i], &AnyHit(opts))[0]
            );
        }
    }
}

/// Our BVH + standard test agree with obvhs's PLOC BVH2 + its own triangle test on ≥ 100K bunny
/// rays, with no non-tie mismatch.
#[test]
fn agrees_with_obvhs_on_bunny() {
    let tris = bunny();
    let b = bounds(&tris);
    let mut rays = camera_rays(b, 256, 256);
    let mut rng = Rng::new(1);
    rays.extend(random_rays(b, 40_000, &mut rng));
    assert!(rays.len() >= 100_000);

    let otris = raypack_testkit::obvhs_triangles(&tris);
    let mut d = std::time::Duration::ZERO;
    let ob = obvhs::bvh2::builder::build_bvh2_from_tris(
        &otris,
        obvhs::BvhBuildParams::medium_build(),
        &mut d,
    );
    let theirs: Vec<Hit> = rays
        .iter()
        .map(|r| {
            let mut hit = obvhs::ray::RayHit::none();
            if ob.ray_traverse(obvhs_ray(r), &mut hit, |ray, id| {
                otris[ob.primitive_indices[id] as usize].intersect(ray)
            }) {
                let prim = ob.primitive_indices[hit.primitive_id as usize];
                Hit {
                    t: hit.t,
                    prim,
                    u: 0.0,
                    v: 0.0,
                }
            } else {
                Hit::MISS
            }
        })
        .collect();

    for s in Strategy::ALL {
        let bvh = valid_bvh(&tris, &BuildConfig::balanced().with_strategy(s));
        let ours = traverse::intersect(&bvh, &tris, &rays, &TraceOptions::default());
        let c = compare_hits(&rays, &ours, &theirs, &tris);
        println!("{s} vs obvhs: {c}");
        assert!(c.ok(), "{s} vs obvhs:\n{c}");
        assert!(c.checksum_agrees(), "{s} vs obvhs checksum:\n{c}");
        assert!(c.hits_a > 20_000, "too few hits: {}", c.hits_a);
    }
}

/// Axis-parallel rays with +0.0 and -0.0 components never produce NaN and agree with brute
/// force, including rays whose origin lies exactly on box planes.
#[test]
fn signed_zero_directions() {
    let mut rng = Rng::new(21);
    let mut tris = soup(2000, 0.1, &mut rng);
    // Axis-aligned quads whose box planes pass through grid points the rays start on.
    for i in -3..=3 {
        let z = i as f32 * 0.25;
        tris.push([
            Vec3::new(-1.0, -1.0, z),
            Vec3::new(1.0, -1.0, z),
            Vec3::new(1.0, 1.0, z),
        ]);
    }
    let bvh = valid_bvh(&tris, &BuildConfig::balanced());
    let mut rays = Vec::new();
    for axis in 0..3 {
        for sign in [1.0f32, -1.0] {
            for zero in [0.0f32, -0.0] {
                let mut d = [zero; 3];
                d[axis] = sign;
                for k in 0..400 {
                    let mut o = rng.vec3(-1.2, 1.2).to_array();
                    if k % 4 == 0 {
                        // Origin on a quantised grid (on planes of the axis-aligned quads).
                        o = o.map(|x| (x * 4.0).round() / 4.0);
                    }
                    o[axis] = -2.0 * sign;
                    rays.push(Ray::new(
                        Vec3::from_array(o),
                        Vec3::from_array(d),
                        0.0,
                        f32::INFINITY,
                    ));
                }
            }
        }
    }
    for opts in ALL_OPTS {
        let ours = traverse::intersect(&bvh, &tris, &rays, &opts);
        let brute: Vec<Hit> = rays
            .iter()
            .map(|r| traverse::intersect_brute_force(&tris, r, &opts))
            .collect();
        for (r, h) in rays.iter().zip(&ours) {
            check_hit_sane(r, h);
        }
        let c = compare_hits(&rays, &brute, &ours, &tris);
        assert!(c.ok(), "{opts:?}:\n{c}");
        assert!(c.hits_a > 500, "{}", c.hits_a);
    }
}

/// Rays aimed exactly at vertices and edge points of a closed icosphere, from inside and from
/// outside (crossing the surface, not grazing it), always hit with the watertight test.
#[test]
fn watertight_never_leaks() {
    let tris = icosphere(3);
    let bvh = valid_bvh(&tris, &BuildConfig::balanced());
    let mut rng = Rng::new(8);
    let mut rays = Vec::new();
    for t in &tris {
        let targets = [
            t[0],
            t[1],
            t[2],
            (t[0] + t[1]) * 0.5,
            t[1] + (t[2] - t[1]) * rng.f32(),
            t[2] + (t[0] - t[2]) * 0.3,
        ];
        for p in targets {
            // From inside (a jittered point near the centre) and from outside.
            let inside = rng.vec3(-0.2, 0.2);
            rays.push(Ray::infinite(inside, p - inside));
            let outside = rng.unit() * 3.0;
            // Only rays that cross the surface: a grazing ray at a silhouette edge may
            // legitimately pass outside both faces, in any precision.
            if (p - outside).normalize().dot(p.normalize()) < -0.3 {
                rays.push(Ray::infinite(outside, p - outside));
            }
        }
    }
    // Watertight triangles need conservative slabs too (Ize 2013): a vertex on a leaf box's
    // boundary can be culled by a rounded slab test.
    let o = TraceOptions::robust();
    let hits = traverse::intersect(&bvh, &tris, &rays, &o);
    let leaks: Vec<usize> = (0..rays.len()).filter(|&i| !hits[i].is_hit()).collect();
    assert!(
        leaks.is_empty(),
        "{o:?}: {} of {} rays leak, first {:?}",
        leaks.len(),
        rays.len(),
        leaks.first().map(|&i| rays[i])
    );
    // Brute force (no boxes) with the watertight test never leaks either.
    let wt = TraceOptions {
        test: TriangleTest::Watertight,
        conservative_slabs: false,
    };
    for r in &rays {
        assert!(
            traverse::intersect_brute_force(&tris, r, &wt).is_hit(),
            "{r:?} leaks"
        );
    }
    let count_leaks = |o: &TraceOptions| {
        traverse::intersect(&bvh, &tris, &rays, o)
            .iter()
            .filter(|h| !h.is_hit())
            .count()
    };
    let standard_leaks = count_leaks(&TraceOptions::default());
    let plain_slab_leaks = count_leaks(&wt);
    println!(
        "{} rays at edges/vertices; leaks: standard {standard_leaks}, watertight with plain slabs {plain_slab_leaks}",
        rays.len()
    );
}

#[test]
fn invalid_rays_miss() {
    let tris = icosphere(1);
    let bvh = valid_bvh(&tris, &BuildConfig::balanced());
    let o = Vec3::new(0.0, 0.0, -3.0);
    let bad = [
        Ray::infinite(Vec3::NAN, Vec3::Z),
        Ray::infinite(o, Vec3::new(f32::NAN, 0.0, 1.0)),
        Ray::infinite(o, Vec3::ZERO),
        Ray::infinite(o, Vec3::new(0.0, f32::INFINITY, 1.0)),
        Ray::infinite(Vec3::splat(f32::INFINITY), Vec3::Z),
        Ray::new(o, Vec3::Z, 0.0, f32::NAN),
        Ray::new(o, Vec3::Z, f32::NAN, 10.0),
        Ray::new(o, Vec3::Z, 5.0, 1.0),
        Ray::new(o, Vec3::Z, 2.5, 2.5),
    ];
    for opts in ALL_OPTS {
        for r in &bad {
            assert_eq!(
                traverse::intersect(&bvh, &tris, &[*r], &opts),
                [Hit::MISS],
                "{r:?}"
            );
            assert_eq!(
                traverse::intersect(&bvh, &tris, &[*r], &AnyHit(opts)),
                [false],
                "{r:?}"
            );
        }
        // The good ray hits, at t = 2 (unit sphere), two-sided from inside too.
        let one = |r: Ray| traverse::intersect(&bvh, &tris, &[r], &opts)[0];
        let h = one(Ray::infinite(o, Vec3::Z));
        assert!(h.is_hit() && (h.t - 2.0).abs() < 0.05, "{h:?}");
        let h = one(Ray::infinite(Vec3::ZERO, -Vec3::Z));
        assert!(h.is_hit() && (h.t - 1.0).abs() < 0.05, "{h:?}");
        // tmin excludes the near side; tmax excludes both.
        let h = one(Ray::new(o, Vec3::Z, 2.5, f32::INFINITY));
        assert!(h.is_hit() && (h.t - 4.0).abs() < 0.05, "{h:?}");
        let short = [Ray::new(o, Vec3::Z, 0.0, 1.9)];
        assert_eq!(
            traverse::intersect(&bvh, &tris, &short, &AnyHit(opts)),
            [false]
        );
    }
    // Empty tree.
    let empty = Bvh::default();
    let none: &[[Vec3; 3]] = &[];
    assert_eq!(
        traverse::intersect(
            &empty,
            none,
            &[Ray::infinite(o, Vec3::Z)],
            &TraceOptions::default()
        ),
        [Hit::MISS]
    );
}

/// Barycentrics reconstruct the hit point: `(1-u-v)·v0 + u·v1 + v·v2 = origin + t·dir`.
#[test]
fn barycentrics_reconstruct_hit_point() {
    let mut rng = Rng::new(2);
    let tris = soup(500, 0.2, &mut rng);
    let bvh = valid_bvh(&tris, &BuildConfig::balanced());
    let rays = random_rays(bounds(&tris), 2000, &mut rng);
    for test in [TriangleTest::Standard, TriangleTest::Watertight] {
        let opts = TraceOptions {
            test,
            conservative_slabs: false,
        };
        let mut n = 0;
        for (r, h) in rays
            .iter()
            .zip(traverse::intersect(&bvh, &tris, &rays, &opts))
        {
            if !h.is_hit() {
                continue;
            }
            n += 1;
            let t = tris[h.prim as usize];
            let p = (1.0 - h.u - h.v) * t[0] + h.u * t[1] + h.v * t[2];
            assert!(
                (p - r.at(h.t)).length() < 1e-4,
                "{test:?}: {p} vs {}",
                r.at(h.t)
            );
        }
        assert!(n > 100);
    }
}

/// A corrupt (cyclic) tree must not hang the traversal.
#[test]
fn corrupt_tree_terminates() {
    let tris = icosphere(2);
    let mut bvh = build_triangles(
        &tris,
        &BuildConfig {
            max_leaf_size: 1,
            ..BuildConfig::balanced()
        },
    );
    let c = bvh.nodes[0].left_or_first;
    for n in bvh.nodes.iter_mut().skip(1) {
        if !n.is_leaf() {
            n.left_or_first = c; // every inner node points back at the root's children
        }
    }
    assert!(bvh.validate(&boxes_of(&tris)).is_err());
    let mut rng = Rng::new(4);
    let rays = random_rays(bounds(&tris), 500, &mut rng);
    let _ = traverse::intersect(&bvh, &tris, &rays, &TraceOptions::default());
    let _ = traverse::intersect(&bvh, &tris, &rays, &AnyHit(TraceOptions::default()));
}

#[test]
fn stats_count_work() {
    let tris = bunny();
    let bvh = valid_bvh(&tris, &BuildConfig::balanced());
    let rays = camera_rays(bounds(&tris), 64, 64);
    let (hits, st) = traverse::intersect(&bvh, &tris, &rays, &Counted(TraceOptions::default()));
    assert_eq!(
        hits,
        traverse::intersect(&bvh, &tris, &rays, &TraceOptions::default())
    );
    assert_eq!(st.rays, rays.len() as u64);
    assert!(st.nodes_visited >= st.rays / 2 && st.boxes_tested >= st.rays);
    let nhit = hits.iter().filter(|h| h.is_hit()).count() as u64;
    assert!(st.tris_tested >= nhit);
    assert!(st.max_stack >= 1 && st.max_stack < u64::from(bvh.depth()));

    // Per ray: the same hits, and counters that add up to the batch's.
    let (per_hits, per) =
        traverse::intersect_per_ray(&bvh, &tris, &rays, &TraceOptions::default(), false);
    assert_eq!(per_hits, hits);
    let sum =
        |f: fn(&raypack_bvh::RayStats) -> u32| per.iter().map(|s| u64::from(f(s))).sum::<u64>();
    assert_eq!(sum(|s| s.nodes), st.nodes_visited);
    assert_eq!(sum(|s| s.boxes), st.boxes_tested);
    assert_eq!(sum(|s| s.tris), st.tris_tested);
    assert_eq!(
        per.iter().map(|s| u64::from(s.max_stack)).max(),
        Some(st.max_stack)
    );
    // Any-hit stops early: never more work than the closest hit, the same occlusion answer.
    let (any_hits, any) =
        traverse::intersect_per_ray(&bvh, &tris, &rays, &TraceOptions::default(), true);
    let occluded = traverse::intersect(&bvh, &tris, &rays, &AnyHit(TraceOptions::default()));
    assert_eq!(
        any_hits.iter().map(Hit::is_hit).collect::<Vec<_>>(),
        occluded
    );
    assert!(
        any.iter()
            .zip(&per)
            .all(|(a, c)| a.tris <= c.tris && a.nodes <= c.nodes)
    );
    assert!(any.iter().zip(&per).any(|(a, c)| a.tris < c.tris));
}

#[test]
fn classify_rules() {
    let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
    let tris = vec![tri, tri];
    let r = Ray::infinite(Vec3::new(0.25, 0.25, -1.0), Vec3::Z);
    let hit = |prim, t| Hit {
        t,
        prim,
        u: 0.25,
        v: 0.25,
    };
    assert_eq!(
        classify(&r, &Hit::MISS, &Hit::MISS, &tris),
        Agreement::Agree
    );
    assert_eq!(
        classify(&r, &hit(0, 1.0), &hit(0, 1.0 + 5e-6), &tris),
        Agreement::Agree
    );
    assert_eq!(
        classify(&r, &hit(0, 1.0), &hit(0, 1.001), &tris),
        Agreement::Mismatch
    );
    assert_eq!(
        classify(&r, &hit(0, 1.0), &hit(1, 1.0), &tris),
        Agreement::Tie
    );
    assert_eq!(
        classify(&r, &hit(0, 1.0), &Hit::MISS, &tris),
        Agreement::Mismatch
    );
    // At an edge (x + y = 1): a one-sided miss is a tie.
    let e = Ray::infinite(Vec3::new(0.5, 0.5, -1.0), Vec3::Z);
    assert_eq!(
        classify(&e, &Hit::MISS, &hit(0, 1.0), &tris),
        Agreement::Tie
    );
    assert!(raypack_bvh::checksum_agrees(
        10_000, 10_001, 100.0, 100.0005
    ));
    assert!(!raypack_bvh::checksum_agrees(10_000, 10_002, 100.0, 100.0));
    assert!(!raypack_bvh::checksum_agrees(10_000, 10_000, 100.0, 100.01));
}

/// A subnormal direction overflows 1/dir to infinity; the box test must then reject the box
/// (entry at t = inf) instead of accepting every box in front of the ray, which made such rays
/// cost ~30,000x a normal one. Counted in node visits, not time.
#[test]
fn subnormal_directions_visit_no_boxes() {
    let tris = soup(4000, 0.05, &mut Rng::new(3));
    let bvh = build_triangles(&tris, &BuildConfig::balanced());
    let opts = TraceOptions::default();
    for dir in [Vec3::splat(1e-40), Vec3::new(1e-42, -1e-41, 1e-39)] {
        let ray = Ray::infinite(Vec3::splat(-2.0), dir);
        let (hit, stats) = traverse::intersect(&bvh, &tris, &[ray], &Counted(opts));
        let hit = hit[0];
        assert!(!hit.is_hit() || hit.t.is_finite(), "{hit:?}");
        assert!(
            stats.nodes_visited <= 1,
            "dir {dir}: visited {} nodes",
            stats.nodes_visited
        );
    }
}
