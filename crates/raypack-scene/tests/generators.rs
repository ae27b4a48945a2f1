//! Procedural scenes: determinism, shape properties (the sphere is closed), the copies
//! construction of `shared/peers/scene.py`, and the gen: specs.

use std::collections::HashMap;

use glam::Vec3;
use raypack_scene::generate::{self, SplitMix64};
use raypack_scene::{LightKind, Scene, load};

/// How many triangles use each edge (a vertex-index pair).
type EdgeUses = HashMap<(u32, u32), u32>;

/// Every undirected edge with its use count, and every directed edge with its use count.
fn edge_uses(s: &Scene) -> (EdgeUses, EdgeUses) {
    let (mut undirected, mut directed) = (HashMap::new(), HashMap::new());
    for &[a, b, c] in &s.indices {
        for (u, v) in [(a, b), (b, c), (c, a)] {
            *undirected.entry((u.min(v), u.max(v))).or_insert(0) += 1;
            *directed.entry((u, v)).or_insert(0) += 1;
        }
    }
    (undirected, directed)
}

#[test]
fn sphere_is_closed_watertight_and_outward() {
    for subdiv in 0..=4 {
        let s = generate::sphere(subdiv, 1.0, Vec3::ZERO);
        s.check().expect("valid");
        let f = 20 * 4usize.pow(subdiv);
        assert_eq!(s.triangle_count(), f);
        assert_eq!(s.positions.len(), 10 * 4usize.pow(subdiv) + 2);
        let (undirected, directed) = edge_uses(&s);
        if let Some((e, n)) = undirected.iter().find(|(_, n)| **n != 2) {
            panic!("subdiv {subdiv}: edge {e:?} is used by {n} triangles, not 2");
        }
        // Consistent orientation: each directed edge once, its reverse once.
        assert!(
            directed.values().all(|&n| n == 1),
            "subdiv {subdiv}: a directed edge repeats"
        );
        // Euler: V − E + F = 2 for a sphere.
        assert_eq!(
            s.positions.len() as i64 - undirected.len() as i64 + f as i64,
            2
        );
        for (i, p) in s.positions.iter().enumerate() {
            assert!(
                (p.length() - 1.0).abs() < 1e-6,
                "subdiv {subdiv}: vertex {i} at radius {}",
                p.length()
            );
        }
        // Outward: every face normal points away from the centre.
        for t in 0..s.triangle_count() {
            let [a, b, c] = s.triangle(t);
            assert!(
                (b - a).cross(c - a).dot(a + b + c) > 0.0,
                "subdiv {subdiv}: triangle {t} faces inward"
            );
        }
        let normals = s.normals.as_ref().expect("sphere has normals");
        assert!(
            normals
                .iter()
                .zip(&s.positions)
                .all(|(n, p)| (*n - *p).length() < 1e-6)
        );
    }
}

#[test]
fn sphere_radius_and_center_and_spec() {
    let s = load("gen:sphere:subdiv=2,radius=2.5,center=1/-2/3").expect("spec loads");
    assert_eq!(s.triangle_count(), 320);
    let c = Vec3::new(1.0, -2.0, 3.0);
    assert!(
        s.positions
            .iter()
            .all(|p| ((*p - c).length() - 2.5).abs() < 1e-5)
    );
    let (lo, hi) = s.bounds().expect("bounds");
    assert!(
        (lo - (c - 2.5)).abs().max_element() < 1e-5 && (hi - (c + 2.5)).abs().max_element() < 1e-5
    );
    assert_eq!(s.name, "gen:sphere:subdiv=2,radius=2.5,center=1/-2/3");
    let same = load("gen:sphere:subdiv=2,radius=2.5,center=(1,-2,3)").expect("parenthesised");
    assert_eq!(same.positions, s.positions);
    assert_eq!(
        load("gen:sphere").expect("default").triangle_count(),
        20 * 4usize.pow(5)
    );
}

#[test]
fn cornell_box() {
    let s = load("gen:cornell").expect("cornell");
    assert_eq!(s.triangle_count(), 32);
    assert_eq!(s.cameras.len(), 1);
    assert_eq!(s.lights.len(), 1);
    assert_eq!(s.lights[0].kind, LightKind::Point);
    let (lo, hi) = s.bounds().expect("bounds");
    assert!(lo.abs().max_element() < 1e-6, "{lo}");
    assert!(
        (hi - Vec3::new(0.556, 0.5488, 0.5592)).abs().max_element() < 1e-6,
        "{hi}"
    );
    // The light is inside the box, below the ceiling; the camera outside the open side.
    let light = s.lights[0].position;
    assert!(light.cmpgt(lo).all() && light.y < 0.5487 && light.y > 0.54);
    assert!(s.cameras[0].eye.z < 0.0 && s.cameras[0].target.z > s.cameras[0].eye.z);
    let ids = s.material_ids.as_ref().expect("materials");
    let emissive: Vec<usize> = (0..s.triangle_count())
        .filter(|&t| s.materials[ids[t] as usize].emission.max_element() > 0.0)
        .collect();
    assert_eq!(emissive.len(), 2, "one emissive quad");
    for t in emissive {
        assert!(s.triangle(t).iter().all(|v| (v.y - 0.5487).abs() < 1e-6));
    }
    let colors: Vec<Vec3> = s.materials.iter().map(|m| m.base_color).collect();
    assert!(
        colors.iter().any(|c| c.x > 2.0 * c.y) && colors.iter().any(|c| c.y > 2.0 * c.x),
        "red and green walls"
    );
}

#[test]
fn plane_and_grid() {
    let s = load("gen:plane:n=7").expect("plane");
    assert_eq!(s.triangle_count(), 2 * 49);
    assert_eq!(s.positions.len(), 64);
    let (lo, hi) = s.bounds().expect("bounds");
    assert_eq!(
        (lo, hi),
        (Vec3::new(-0.5, 0.0, -0.5), Vec3::new(0.5, 0.0, 0.5))
    );
    for t in 0..s.triangle_count() {
        let [a, b, c] = s.triangle(t);
        assert!((b - a).cross(c - a).y > 0.0, "triangle {t} faces +Y");
    }
    let g = load("gen:grid:n=7").expect("grid");
    assert_eq!(g.positions, s.positions);
    assert_eq!(load("gen:plane").expect("default").triangle_count(), 20_000);
}

#[test]
fn terrain_is_deterministic_and_bounded() {
    let a = load("gen:terrain:n=64,seed=3").expect("terrain");
    let b = load("gen:terrain:n=64,seed=3").expect("terrain");
    let c = load("gen:terrain:n=64,seed=4").expect("terrain");
    assert_eq!(a, b);
    assert_ne!(a.positions, c.positions);
    assert_eq!(a.triangle_count(), 2 * 64 * 64);
    assert!(a.positions.iter().all(|p| p.y.abs() <= 0.1 + 1e-6));
    let spread = a.positions.iter().map(|p| p.y).fold(f32::MIN, f32::max)
        - a.positions.iter().map(|p| p.y).fold(f32::MAX, f32::min);
    assert!(
        spread > 0.02,
        "the terrain is not flat: height range {spread}"
    );
    let tall = load("gen:terrain:n=64,seed=3,height=2").expect("terrain");
    assert!((tall.positions[100].y - 20.0 * a.positions[100].y).abs() < 1e-4);
}

#[test]
fn soup_is_deterministic_and_in_the_unit_cube() {
    let a = load("gen:soup:n=5000,seed=1").expect("soup");
    let b = generate::soup(5000, 1).expect("soup");
    let c = load("gen:soup:n=5000,seed=2").expect("soup");
    assert_eq!(a.positions, b.positions);
    assert_ne!(a.positions, c.positions);
    assert_eq!(a.triangle_count(), 5000);
    assert!(
        a.positions
            .iter()
            .all(|p| p.cmpge(Vec3::ZERO).all() && p.cmple(Vec3::ONE).all())
    );
    // Small triangles: every edge under 2·√3·s with s = min(0.1, 3/√n).
    let s = (3.0f32 / 5000f32.sqrt()).min(0.1);
    for t in 0..a.triangle_count() {
        let [p, q, r] = a.triangle(t);
        assert!(
            (p - q).length().max((q - r).length()).max((r - p).length())
                <= 2.0 * 3f32.sqrt() * s + 1e-6
        );
    }
    // Spread over the whole cube.
    let (lo, hi) = a.bounds().expect("bounds");
    assert!(
        lo.max_element() < 0.05 && hi.min_element() > 0.95,
        "{lo} {hi}"
    );
}

#[test]
fn splitmix_is_seekable_and_uniform() {
    let mut seq = SplitMix64::new(42);
    let draws: Vec<u64> = (0..100).map(|_| seq.next_u64()).collect();
    for k in [0u64, 1, 17, 99] {
        assert_eq!(SplitMix64::at(42, k).next_u64(), draws[k as usize]);
    }
    let mut r = SplitMix64::new(7);
    let n = 20_000;
    let mean = (0..n).map(|_| r.next_f64()).sum::<f64>() / n as f64;
    assert!((mean - 0.5).abs() < 0.01, "{mean}");
    let normals: Vec<f64> = (0..n).map(|_| r.normal()).collect();
    let m = normals.iter().sum::<f64>() / n as f64;
    let var = normals.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n as f64;
    assert!(
        m.abs() < 0.03 && (var - 1.0).abs() < 0.05,
        "mean {m} var {var}"
    );
    let mut counts = [0u32; 5];
    for _ in 0..n {
        counts[r.below(5) as usize] += 1;
    }
    assert!(
        counts
            .iter()
            .all(|&c| (c as f64 - n as f64 / 5.0).abs() < 300.0),
        "{counts:?}"
    );
}

#[test]
fn random_rotation_is_a_rotation() {
    let mut rng = SplitMix64::new(5);
    for _ in 0..100 {
        let r = generate::random_rotation(&mut rng);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        let rtr = r.transpose() * r;
        assert!(rtr.abs_diff_eq(glam::DMat3::IDENTITY, 1e-12));
    }
}

/// For the icosphere (an antipodally symmetric vertex set) each copy's centre is the mean of
/// its vertices, so the grid placement can be checked exactly.
#[test]
fn copies_follow_the_peers_construction() {
    let src = generate::sphere(1, 3.0, Vec3::new(10.0, 0.0, 0.0));
    let n = 30;
    let s = generate::copies(&src, n, 9).expect("copies");
    s.check().expect("valid");
    assert_eq!(s.triangle_count(), n * src.triangle_count());
    let again = generate::copies(&src, n, 9).expect("copies");
    assert_eq!(s, again, "same seed, same scene");
    assert_ne!(
        generate::copies(&src, n, 10).expect("copies").positions,
        s.positions
    );

    let nv = src.positions.len();
    let diag = (src.bounds().map(|(l, h)| h - l)).expect("bounds").length();
    let g = 4; // ⌈∛30⌉
    let mut centres = Vec::new();
    for k in 0..n {
        let copy = &s.positions[k * nv..(k + 1) * nv];
        let centre = copy.iter().copied().sum::<Vec3>() / nv as f32;
        // Rigid rotation plus scale 1/diag: distances to vertex 0 scale exactly.
        for i in 0..nv {
            let d_src = (src.positions[i] - src.positions[0]).length() / diag;
            let d_copy = (copy[i] - copy[0]).length();
            assert!(
                (d_src - d_copy).abs() < 1e-5,
                "copy {k} vertex {i}: {d_copy} vs {d_src}"
            );
        }
        // The centre sits within the jitter of a cell centre of the g³ grid.
        let cell = (centre - 0.5).round();
        assert!(
            cell.cmpge(Vec3::ZERO).all() && cell.cmplt(Vec3::splat(g as f32)).all(),
            "copy {k} cell {cell}"
        );
        assert!(
            (centre - (cell + 0.5)).abs().max_element() <= 0.2 + 1e-5,
            "copy {k} jitter too big"
        );
        centres.push(centre);
    }
    // Distinct cells, so centres are at least 1 − 2·0.2 apart.
    for i in 0..n {
        for j in 0..i {
            assert!(
                (centres[i] - centres[j]).length() >= 0.6 - 1e-5,
                "copies {i} and {j} share a cell"
            );
        }
    }
    // Indices of copy k point into copy k's vertices; normals are rotated and stay unit.
    assert!(
        s.indices[src.triangle_count()..2 * src.triangle_count()]
            .iter()
            .flatten()
            .all(|&i| (nv..2 * nv).contains(&(i as usize)))
    );
    let normals = s.normals.as_ref().expect("the sphere's normals are kept");
    assert!(normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-5));
    assert!(s.uvs.is_none() && s.material_ids.is_none());
}

#[test]
fn copies_of_one_is_the_source_and_tris_picks_n() {
    let src = generate::sphere(1, 1.0, Vec3::ZERO);
    assert_eq!(
        generate::copies(&src, 1, 0).expect("copies").positions,
        src.positions
    );
    // 80 triangles per sphere: tris=1000 needs 13 copies.
    let s = load("gen:copies:src=gen:sphere:subdiv=1,tris=1000,seed=2").expect("copies spec");
    assert_eq!(s.triangle_count(), 13 * 80);
    let nested = load("gen:copies:src=(gen:sphere:subdiv=1,radius=2),n=13,seed=2").expect("nested");
    assert_eq!(nested.triangle_count(), 13 * 80);
    // Normalised to diagonal 1, so the source's radius does not matter.
    for (a, b) in nested.positions.iter().zip(&s.positions) {
        assert!((*a - *b).length() < 1e-5);
    }
    // Materials are repeated with the copies.
    let boxes = load("gen:copies:src=gen:cornell,n=3").expect("cornell copies");
    let ids = boxes.material_ids.as_ref().expect("materials kept");
    assert_eq!(ids.len(), 96);
    assert_eq!(ids[..32], ids[64..]);
    assert!(boxes.cameras.is_empty() && boxes.lights.is_empty());
}

#[test]
fn every_generator_is_deterministic_through_its_spec() {
    for spec in [
        "gen:cornell",
        "gen:sphere:subdiv=3",
        "gen:plane:n=20",
        "gen:terrain:n=30,seed=1",
        "gen:soup:n=1000,seed=5",
        "gen:copies:src=gen:sphere:subdiv=2,n=8,seed=3",
    ] {
        let a = load(spec).expect(spec);
        let b = load(spec).expect(spec);
        assert_eq!(a, b, "{spec}");
        assert_eq!(a.name, spec);
        a.check().expect(spec);
    }
}

#[test]
fn gen_help_lists_every_generator_and_key() {
    for word in [
        "gen:cornell",
        "gen:sphere",
        "subdiv",
        "radius",
        "center",
        "gen:plane",
        "gen:grid",
        "gen:terrain",
        "height",
        "gen:soup",
        "seed",
        "gen:copies",
        "src=",
        "tris=",
        "raw:DIR",
    ] {
        assert!(
            raypack_scene::GEN_HELP.contains(word),
            "GEN_HELP does not mention {word}"
        );
    }
}

/// The documented stream layout of the soup: triangle i is draws 12i..12i+12 (centre, then
/// corner offsets), whatever thread made it — so consecutive triangles share no draws.
#[test]
fn soup_triangles_use_disjoint_draws() {
    let n = 10_000u32;
    let scene = generate::soup(n, 77).expect("soup");
    let s = (3.0 / f64::from(n).sqrt()).min(0.1);
    let mut rng = SplitMix64::new(77);
    for t in 0..n as usize {
        let c = glam::DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64());
        for k in 0..3 {
            let d = glam::DVec3::new(rng.uniform(-s, s), rng.uniform(-s, s), rng.uniform(-s, s));
            let p = (c + d).clamp(glam::DVec3::ZERO, glam::DVec3::ONE).as_vec3();
            assert_eq!(scene.positions[3 * t + k], p, "triangle {t} corner {k}");
        }
    }
}
