//! Refit and the update policy on synthetic moving triangles: the refitted tree passes
//! `validate()` and holds every moved triangle; refit equals a post-order reference (also for a
//! tree whose children come before their parents); the parallel refit equals the serial one;
//! `BvhUpdater` follows its policy.

use glam::Vec3;
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::refit::{BvhUpdater, UpdateKind, UpdatePolicy, triangle_boxes};
use raypack_bvh::{Aabb, Bvh, BvhNode};
use raypack_testkit::Rng;

/// A soup of `n` triangles of size up to 0.3 with centres in `[-10, 10]³`.
fn soup(n: usize, seed: u64) -> Vec<[Vec3; 3]> {
    raypack_testkit::soup(n, 0.03, &mut Rng::new(seed))
        .into_iter()
        .map(|t| t.map(|v| v * 10.0))
        .collect()
}

/// Every triangle moved: a swirl whose strength grows with `t` plus per-triangle noise.
fn animate(tris: &[[Vec3; 3]], t: f32, seed: u64) -> Vec<[Vec3; 3]> {
    let mut r = Rng::new(seed);
    tris.iter()
        .map(|tri| {
            let j = r.vec3(-1.0, 1.0) * t;
            tri.map(|p| {
                let a = t * 0.3 * p.y;
                Vec3::new(
                    p.x * a.cos() - p.z * a.sin(),
                    p.y,
                    p.x * a.sin() + p.z * a.cos(),
                ) + j
            })
        })
        .collect()
}

fn build(tris: &[[Vec3; 3]]) -> Bvh {
    build_triangles(tris, &BuildConfig::balanced().with_threads(1))
}

/// Reference: each node's box recomputed recursively from the primitives below it.
fn reference_box(bvh: &Bvh, tris: &[[Vec3; 3]], i: usize) -> Aabb {
    let n = bvh.nodes[i];
    if n.is_leaf() {
        let f = n.left_or_first as usize;
        bvh.prim_indices[f..f + n.count as usize]
            .iter()
            .fold(Aabb::EMPTY, |b, &p| {
                b.union(Aabb::from_points(&tris[p as usize]))
            })
    } else {
        let c = n.left_or_first as usize;
        reference_box(bvh, tris, c).union(reference_box(bvh, tris, c + 1))
    }
}

fn assert_tight(bvh: &Bvh, tris: &[[Vec3; 3]], what: &str) {
    for i in 0..bvh.nodes.len() {
        let want = reference_box(bvh, tris, i);
        assert_eq!(
            bvh.nodes[i].aabb(),
            want,
            "{what}: node {i} box is not the tight box"
        );
    }
}

#[test]
fn refit_is_valid_and_tight_at_every_frame() {
    let rest = soup(3000, 1);
    let mut bvh = build(&rest);
    bvh.validate(&triangle_boxes(&rest))
        .expect("built tree valid");
    assert!(
        bvh.children_after_parents(),
        "builder layout: children after parents"
    );
    let topo: Vec<(u32, u32)> = bvh
        .nodes
        .iter()
        .map(|n| (n.left_or_first, n.count))
        .collect();
    for (f, t) in [0.0f32, 0.5, 1.0, 3.0].into_iter().enumerate() {
        let tris = animate(&rest, t, 9);
        bvh.refit(&tris);
        bvh.validate(&triangle_boxes(&tris))
            .unwrap_or_else(|e| panic!("frame {f}: {e}"));
        assert_tight(&bvh, &tris, &format!("frame {f}"));
        let now: Vec<(u32, u32)> = bvh
            .nodes
            .iter()
            .map(|n| (n.left_or_first, n.count))
            .collect();
        assert_eq!(now, topo, "refit changed the topology");
    }
    // A refit of the rest pose gives back the built boxes exactly.
    let built = build(&rest);
    bvh.refit(&rest);
    assert_eq!(bvh, built);
}

#[test]
fn parallel_refit_equals_serial() {
    let rest = soup(40_000, 2);
    let mut a = build(&rest);
    assert!(
        a.nodes.len() >= 1 << 15,
        "big enough for the parallel path ({} nodes)",
        a.nodes.len()
    );
    let mut b = a.clone();
    let tris = animate(&rest, 1.5, 3);
    a.refit(&tris);
    b.refit_par(&tris);
    assert_eq!(a, b);
    b.validate(&triangle_boxes(&tris)).expect("valid");
}

#[test]
fn indexed_refit_equals_triangle_refit() {
    // An indexed grid mesh (shared vertices), deformed.
    let n = 60usize;
    let mut pos: Vec<Vec3> = (0..n * n)
        .map(|i| Vec3::new((i % n) as f32, (i / n) as f32, 0.0))
        .collect();
    let mut idx = Vec::new();
    for y in 0..n - 1 {
        for x in 0..n - 1 {
            let v = (y * n + x) as u32;
            let n32 = n as u32;
            idx.push([v, v + 1, v + n32]);
            idx.push([v + 1, v + n32 + 1, v + n32]);
        }
    }
    let tris = |pos: &[Vec3]| -> Vec<[Vec3; 3]> {
        idx.iter().map(|t| t.map(|i| pos[i as usize])).collect()
    };
    let built = build(&tris(&pos));
    for p in &mut pos {
        p.z = (p.x * 0.3).sin() * (p.y * 0.2).cos() * 5.0;
    }
    let (mut a, mut b) = (built.clone(), built.clone());
    a.refit(&tris(&pos));
    b.refit_indexed(&pos, &idx);
    assert_eq!(a, b);
    b.validate(&triangle_boxes(&tris(&pos))).expect("valid");
    let mut rev = reversed_layout(&built);
    rev.refit_indexed(&pos, &idx);
    assert_tight(&rev, &tris(&pos), "indexed, reversed layout");
}

/// The same tree with its nodes renumbered so that children come before parents.
fn reversed_layout(bvh: &Bvh) -> Bvh {
    // Keep sibling pairs adjacent: reverse the order of the pairs, root stays at 0.
    let n = bvh.nodes.len();
    let pairs = (n - 1) / 2;
    let map = |i: usize| {
        if i == 0 {
            0
        } else {
            let p = (i - 1) / 2;
            let s = (i - 1) % 2;
            1 + 2 * (pairs - 1 - p) + s
        }
    };
    let mut nodes = vec![
        BvhNode {
            min: [0.0; 3],
            left_or_first: 0,
            max: [0.0; 3],
            count: 0
        };
        n
    ];
    for (i, node) in bvh.nodes.iter().enumerate() {
        let mut m = *node;
        if !m.is_leaf() {
            m.left_or_first = map(m.left_or_first as usize) as u32;
        }
        nodes[map(i)] = m;
    }
    Bvh {
        nodes,
        prim_indices: bvh.prim_indices.clone(),
    }
}

#[test]
fn refit_falls_back_to_post_order() {
    let rest = soup(500, 4);
    let built = build(&rest);
    // Pairs must start at odd indices for the renumbering above.
    assert!(
        built
            .nodes
            .iter()
            .all(|n| n.is_leaf() || n.left_or_first % 2 == 1)
    );
    let mut rev = reversed_layout(&built);
    assert!(!rev.children_after_parents());
    let tris = animate(&rest, 2.0, 5);
    rev.refit(&tris);
    assert_tight(&rev, &tris, "reversed layout");
    let mut fwd = built.clone();
    fwd.refit(&tris);
    assert_eq!(rev.bounds(), fwd.bounds());
    let mut rev2 = reversed_layout(&built);
    rev2.refit_par(&tris);
    assert_eq!(rev2, rev);
}

#[test]
fn refit_of_empty_and_single_leaf() {
    let mut e = Bvh::default();
    e.refit(&[]);
    assert!(e.is_empty());
    let one = vec![[Vec3::ZERO, Vec3::X, Vec3::Y]];
    let mut b = build(&one);
    let moved = vec![[Vec3::Z, Vec3::X + Vec3::Z, Vec3::Y * 3.0]];
    b.refit(&moved);
    assert_eq!(b.bounds(), Aabb::from_points(&moved[0]));
}

#[test]
fn updater_follows_its_policy() {
    let rest = soup(2000, 6);
    let frames: Vec<Vec<[Vec3; 3]>> = (0..8).map(|f| animate(&rest, f as f32 * 0.6, 7)).collect();

    let mut refit = BvhUpdater::new(UpdatePolicy::Refit, &rest, build);
    let mut rebuild = BvhUpdater::new(UpdatePolicy::Rebuild, &rest, build);
    let mut auto = BvhUpdater::new(UpdatePolicy::Auto { threshold: 0.15 }, &rest, build);
    let mut kinds = Vec::new();
    for tris in &frames {
        assert_eq!(refit.update(tris, build), UpdateKind::Refit);
        assert_eq!(rebuild.update(tris, build), UpdateKind::Rebuilt);
        let k = auto.update(tris, build);
        kinds.push(k);
        let limit = 1.15 * auto.stats().rebuild_cost;
        assert!(
            auto.stats().cost <= limit * 1.0001,
            "auto kept a tree above its threshold"
        );
        for u in [&refit, &rebuild, &auto] {
            u.bvh()
                .validate(&triangle_boxes(tris))
                .expect("valid after update");
        }
        // Rebuilding gives the same tree as building directly.
        assert_eq!(rebuild.bvh(), &build(tris));
    }
    assert_eq!(refit.stats().refits, 8);
    assert_eq!(rebuild.stats().rebuilds, 8);
    // The swirl degrades the refitted tree a lot: auto must have rebuilt at least once, and
    // refitted at least once (frame 0 is the rest pose).
    assert_eq!(kinds[0], UpdateKind::Refit);
    assert!(kinds.contains(&UpdateKind::Rebuilt), "kinds {kinds:?}");
    assert!(
        refit.stats().cost > 1.15 * rebuild.stats().cost,
        "refit drifted: {} vs {}",
        refit.stats().cost,
        rebuild.stats().cost
    );
    // A changed triangle count forces a rebuild.
    assert_eq!(refit.update(&rest[..100], build), UpdateKind::Rebuilt);
}

#[test]
fn policy_parses() {
    assert_eq!(UpdatePolicy::parse("refit"), Some(UpdatePolicy::Refit));
    assert_eq!(UpdatePolicy::parse("rebuild"), Some(UpdatePolicy::Rebuild));
    assert_eq!(UpdatePolicy::parse("auto"), Some(UpdatePolicy::AUTO));
    assert_eq!(
        UpdatePolicy::parse("auto:0.5"),
        Some(UpdatePolicy::Auto { threshold: 0.5 })
    );
    assert_eq!(UpdatePolicy::parse("auto:-1"), None);
    assert_eq!(UpdatePolicy::parse("fast"), None);
}
