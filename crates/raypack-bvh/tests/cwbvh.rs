//! The compressed 8-wide BVH: collapse and quantisation validated (every triangle in one leaf,
//! every quantised box around the exact one), corruption caught, and its CPU traversal equal
//! to the binary reference in the three precisions (robust: the same t, bit for bit).

use glam::Vec3;
use raypack_bvh::compare::compare_hits;
use raypack_bvh::cwbvh::{CW_WIDTH, CwBvhError};
use raypack_bvh::traverse::{
    AnyHit, TraceOptions, intersect, intersect_cwbvh, intersect_cwbvh_per_ray,
};
use raypack_bvh::{Aabb, BuildConfig, Bvh, CwBvh, build_triangles};
use raypack_testkit::{Rng, bounds, boxes_of, camera_rays, random_rays, soup};

fn built(tris: &[[Vec3; 3]]) -> (Bvh, CwBvh) {
    let bvh = build_triangles(tris, &BuildConfig::balanced());
    let cw = CwBvh::from_binary(&bvh, tris);
    (bvh, cw)
}

#[test]
fn collapse_validates_on_soups_and_fills_nodes() {
    for n in [1, 2, 3, 4, 9, 100, 5000] {
        let tris = soup(n, 0.03, &mut Rng::new(7 + n as u64));
        let (_, cw) = built(&tris);
        let s = cw
            .validate(&boxes_of(&tris))
            .unwrap_or_else(|e| panic!("n={n}: {e}"));
        assert_eq!(cw.bounds, bounds(&tris));
        if n >= 100 {
            // A collapse that absorbed nothing would give 2 children a node (measured 4.3–4.6).
            assert!(s.children_per_node >= 4.0, "n={n}: {s:?}");
        }
    }
    let empty = CwBvh::from_binary(&Bvh::default(), &[]);
    assert!(empty.nodes.is_empty());
    assert!(empty.validate(&[]).is_ok());
}

#[test]
fn validate_catches_corruption() {
    let tris = soup(2000, 0.03, &mut Rng::new(3));
    let (_, cw) = built(&tris);
    let boxes = boxes_of(&tris);
    // A quantised plane moved inwards.
    let mut bad = cw.clone();
    let (node, slot) = bad
        .nodes
        .iter()
        .enumerate()
        .find_map(|(i, n)| (0..CW_WIDTH).find(|&s| n.qhi[0][s] > 1).map(|s| (i, s)))
        .expect("a slot with a wide box");
    bad.nodes[node].qhi[0][slot] -= 1;
    bad.nodes[node].qlo[0][slot] = bad.nodes[node].qlo[0][slot].min(bad.nodes[node].qhi[0][slot]);
    assert!(matches!(
        bad.validate(&boxes),
        Err(CwBvhError::NotConservative { .. })
    ));
    // A leaf pointing at its neighbour's triangles.
    let mut bad = cw.clone();
    let (node, slot) = bad
        .nodes
        .iter()
        .enumerate()
        .find_map(|(i, n)| {
            (0..CW_WIDTH)
                .find(|&s| n.leaf(s).1 > 0 && n.leaf(s).0 > 0)
                .map(|s| (i, s))
        })
        .expect("a leaf at an offset");
    bad.nodes[node].meta[slot] -= 1;
    assert!(bad.validate(&boxes).is_err());
    // An inner child pointing outside the array.
    let mut bad = cw.clone();
    bad.nodes[0].child_base = bad.nodes.len() as u32;
    assert!(matches!(
        bad.validate(&boxes),
        Err(CwBvhError::ChildOutOfRange { .. })
    ));
    // A permutation with a repeat.
    let mut bad = cw;
    bad.prim_indices[1] = bad.prim_indices[0];
    assert!(bad.validate(&boxes).is_err());
}

/// Closest and any hits equal the binary reference on the bunny's camera and random rays.
#[test]
fn traversal_equals_the_binary_reference_on_the_bunny() {
    let tris = raypack_testkit::bunny();
    let (bvh, cw) = built(&tris);
    let stats = cw.validate(&boxes_of(&tris)).expect("valid");
    assert!(stats.children_per_node > 4.0, "{stats:?}");
    let b = bounds(&tris);
    let mut rays = camera_rays(b, 96, 96);
    rays.extend(random_rays(b, 12_000, &mut Rng::new(11)));
    for opts in [
        TraceOptions::standard(),
        TraceOptions::watertight(),
        TraceOptions::robust(),
    ] {
        let reference = intersect(&bvh, &tris, &rays, &opts);
        let got = intersect_cwbvh(&cw, &tris, &rays, &opts);
        let c = compare_hits(&rays, &got, &reference, &tris);
        assert_eq!(c.mismatches, 0, "{opts:?}: {:?}", c.first_mismatches);
        assert!(c.hits_a > rays.len() / 5, "{opts:?}: {} hits", c.hits_a);
        if opts.is_robust() {
            let differ = got
                .iter()
                .zip(&reference)
                .filter(|(a, b)| a.prim == b.prim && a.t.to_bits() != b.t.to_bits())
                .count();
            assert_eq!(differ, 0, "robust t must be bit-identical");
        }
        let any_ref = intersect(&bvh, &tris, &rays, &AnyHit(opts));
        let (any, _) = intersect_cwbvh_per_ray(&cw, &tris, &rays, &opts, true);
        let any: Vec<bool> = any.iter().map(|h| h.is_hit()).collect();
        assert_eq!(any, any_ref, "{opts:?}: any hits");
    }
    // The leaf-ordered triangles answer as the original ones do.
    let gpu_tris = cw.gpu_triangles(&tris);
    let opts = TraceOptions::robust();
    let a = intersect_cwbvh_per_ray(&cw, &gpu_tris, &rays, &opts, false);
    let b = intersect_cwbvh_per_ray(&cw, &tris, &rays, &opts, false);
    assert_eq!(a, b);
    // Far fewer node visits than the binary tree's (inner and leaf; measured 2.4×).
    let nodes: u64 = b.1.iter().map(|s| u64::from(s.nodes)).sum();
    let (_, bin) = raypack_bvh::traverse::intersect_per_ray(&bvh, &tris, &rays, &opts, false);
    let bin_nodes: u64 = bin.iter().map(|s| u64::from(s.nodes)).sum();
    assert!(
        nodes * 2 < bin_nodes,
        "{nodes} CWBVH vs {bin_nodes} binary visits"
    );
}

/// Quantisation stays conservative at extreme scales and for flat boxes.
#[test]
fn quantisation_is_conservative_at_any_scale() {
    for scale in [1e-30f32, 1e-12, 1.0, 1e12, 1e30] {
        let mut tris = soup(500, 0.05, &mut Rng::new(5));
        for t in &mut tris {
            for v in t.iter_mut() {
                *v = *v * scale + Vec3::splat(3.0 * scale);
            }
        }
        // Flat triangles in the plane y = const.
        tris.push([Vec3::ZERO, Vec3::X * scale, Vec3::Z * scale].map(|v| v + Vec3::Y * scale));
        let (_, cw) = built(&tris);
        cw.validate(&boxes_of(&tris))
            .unwrap_or_else(|e| panic!("scale {scale}: {e}"));
        let b: Aabb = bounds(&tris);
        let rays = random_rays(b, 2000, &mut Rng::new(9));
        let opts = TraceOptions::robust();
        let (bvh, _) = built(&tris);
        let c = compare_hits(
            &rays,
            &intersect_cwbvh(&cw, &tris, &rays, &opts),
            &intersect(&bvh, &tris, &rays, &opts),
            &tris,
        );
        assert_eq!(c.mismatches, 0, "scale {scale}");
    }
}

/// An in-place refit: at the build's positions it reproduces the built tree bit for bit; after
/// every vertex moves, the tree validates around the new boxes and traces as the binary tree
/// refitted to the same positions (robust: every hit the same).
#[test]
fn refit_in_place_requantises_around_the_moved_triangles() {
    let tris = soup(3000, 0.1, &mut Rng::new(41));
    let (mut bvh, cw) = built(&tris);
    let mut same = cw.clone();
    same.refit(&tris);
    assert_eq!(same, cw, "a refit at the built positions changes nothing");
    let moved: Vec<[Vec3; 3]> = tris
        .iter()
        .enumerate()
        .map(|(i, t)| t.map(|v| v * 1.3 + Vec3::new(0.01 * (i % 13) as f32, -0.2, 0.05 * v.x)))
        .collect();
    let mut cw = cw;
    cw.refit(&moved);
    cw.validate(&boxes_of(&moved))
        .unwrap_or_else(|e| panic!("refitted: {e}"));
    assert_eq!(cw.bounds, bounds(&moved));
    bvh.refit(&moved);
    let b: Aabb = bounds(&moved);
    let mut rays = camera_rays(b, 40, 40);
    rays.extend(random_rays(b, 3000, &mut Rng::new(42)));
    let opts = TraceOptions::robust();
    let c = compare_hits(
        &rays,
        &intersect_cwbvh(&cw, &moved, &rays, &opts),
        &intersect(&bvh, &moved, &rays, &opts),
        &moved,
    );
    assert!(c.hits_a > rays.len() / 20, "{c:?}");
    assert_eq!(c.mismatches, 0, "{:?}", c.first_mismatches);
}
