//! The suite's scenes and their rays: a closed sphere and a plane at every scale and offset
//! (watertightness), axis-parallel, in-plane and grazing rays, degenerate triangles, and rays
//! that must miss.

use glam::{DVec3, Vec3};
use raypack_bvh::Ray;

use super::{Case, Expect};
use crate::Rng;

/// Embree's watertightness test places its sphere at this point (`verify.cpp`); the offsets
/// of the suite are multiples of the radius along this direction.
pub const EMBREE_POS: [f64; 3] = [148376.0, 1234.0, -223423.0];

/// The scales of the watertightness cases.
pub const SCALES: [f32; 5] = [1e-12, 1e-6, 1.0, 1e6, 1e12];

/// Offsets of the sphere's centre from the origin, in radii.
pub const OFFSETS: [f64; 3] = [0.0, 1e3, 2e5];

/// The unit direction of [`EMBREE_POS`].
pub fn embree_dir() -> DVec3 {
    DVec3::from_array(EMBREE_POS).normalize()
}

/// Sphere centre for `scale` and `offset` radii, rounded to f32.
pub fn center_at(scale: f32, offset: f64) -> Vec3 {
    (embree_dir() * offset * f64::from(scale)).as_vec3()
}

/// A point uniform in the ball of radius `r` around `c`, computed in f64 then rounded.
pub(super) fn in_ball(rng: &mut Rng, c: Vec3, r: f64) -> Vec3 {
    let u = rng.unit().as_dvec3() * f64::from(rng.f32()).cbrt() * r;
    (c.as_dvec3() + u).as_vec3()
}

/// Unique undirected edges of an indexed mesh.
fn edges(indices: &[[u32; 3]]) -> Vec<(u32, u32)> {
    let mut e: Vec<(u32, u32)> = indices
        .iter()
        .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)])
        .map(|(a, b)| (a.min(b), a.max(b)))
        .collect();
    e.sort_unstable();
    e.dedup();
    e
}

/// Embree-style watertightness: a closed icosphere (`raypack_scene::generate::sphere`, shared
/// vertices bit-identical) of radius `scale` centred `offset` radii from the origin. Rays:
/// `n_random` from random points within half a radius of the centre in random directions;
/// one from the (f32) centre exactly through each vertex (`dir = v − c`, exact by Sterbenz
/// where `v` and `c` are close); `n_edge` from random interior points at random points of
/// random shared edges. All start inside, so all must hit.
pub fn sphere_case(
    scale: f32,
    offset: f64,
    subdiv: u32,
    n_random: usize,
    n_edge: usize,
    seed: u64,
) -> Case {
    let c = center_at(scale, offset);
    let s = raypack_scene::generate::sphere(subdiv, scale, c);
    let tris = s.triangles();
    let mut rng = Rng::new(seed);
    let r = f64::from(scale);
    let mut rays = Vec::with_capacity(n_random + s.positions.len() + n_edge);
    for _ in 0..n_random {
        rays.push(Ray::infinite(in_ball(&mut rng, c, 0.5 * r), rng.unit()));
    }
    for &v in &s.positions {
        let d = v - c;
        if d != Vec3::ZERO {
            rays.push(Ray::infinite(c, d));
        }
    }
    let e = edges(&s.indices);
    for _ in 0..n_edge {
        let (a, b) = e[(rng.next_u64() % e.len() as u64) as usize];
        let (pa, pb) = (s.positions[a as usize], s.positions[b as usize]);
        let target = pa + (pb - pa) * rng.f32();
        let o = in_ball(&mut rng, c, 0.5 * r);
        let d = target - o;
        if d != Vec3::ZERO {
            rays.push(Ray::infinite(o, d));
        }
    }
    Case::new(
        format!("sphere scale {scale:e} offset {offset:e} r"),
        tris,
        rays,
        Expect::AllHit,
    )
}

/// A plane (`raypack_scene::generate::plane(n)`, side `2·scale`, y = centre's y exactly)
/// centred `offset` radii from the origin. Rays from above at random interior points, at every
/// interior vertex and at random points of interior edges: all must hit.
pub fn plane_case(scale: f32, offset: f64, n: u32, n_random: usize, seed: u64) -> Case {
    let c = center_at(scale, offset);
    let mut s = match raypack_scene::generate::plane(n) {
        Ok(s) => s,
        Err(e) => panic!("plane({n}): {e}"),
    };
    for p in &mut s.positions {
        *p = (p.as_dvec3() * 2.0 * f64::from(scale) + c.as_dvec3()).as_vec3();
    }
    let tris = s.triangles();
    let mut rng = Rng::new(seed);
    let lift = Vec3::new(0.0, scale, 0.0);
    let above = |rng: &mut Rng| {
        c + Vec3::new(
            rng.range(-1.0, 1.0) * scale,
            scale,
            rng.range(-1.0, 1.0) * scale,
        )
    };
    let mut rays = Vec::new();
    // Interior: |x|, |z| < 0.9 · scale (away from the plane's outer boundary).
    let interior = |p: Vec3| {
        let q = p - c;
        q.x.abs() < 0.9 * scale && q.z.abs() < 0.9 * scale
    };
    for _ in 0..n_random {
        let t = c + Vec3::new(
            rng.range(-0.9, 0.9) * scale,
            0.0,
            rng.range(-0.9, 0.9) * scale,
        );
        let t = Vec3::new(t.x, c.y, t.z);
        let o = above(&mut rng);
        rays.push(Ray::infinite(o, t - o));
    }
    for &v in s.positions.iter().filter(|&&v| interior(v)) {
        rays.push(Ray::infinite(v + lift, -lift));
        let o = above(&mut rng);
        rays.push(Ray::infinite(o, v - o));
    }
    for (a, b) in edges(&s.indices) {
        let (pa, pb) = (s.positions[a as usize], s.positions[b as usize]);
        let t = pa + (pb - pa) * rng.f32();
        let t = Vec3::new(t.x, c.y, t.z);
        if interior(t) {
            let o = above(&mut rng);
            rays.push(Ray::infinite(o, t - o));
        }
    }
    Case::new(
        format!("plane scale {scale:e} offset {offset:e} r"),
        tris,
        rays,
        Expect::AllHit,
    )
}

/// Axis-parallel rays (zero and −0.0 direction components) through a scene of axis-aligned
/// boxes, an icosphere and a tilted quad grid, from origins whose coordinates are exactly the
/// scene's vertex coordinates (so they lie on node slab planes, where `0 · inf` arises, and in
/// the planes of the axis-aligned faces); rays lying in a triangle's plane; grazing rays at
/// elevations 10⁻¹ … 10⁻⁷ over a plane.
pub fn axis_parallel_case(n: usize, seed: u64) -> Case {
    let mut rng = Rng::new(seed);
    let mut tris = Vec::new();
    // Two axis-aligned boxes.
    for (lo, hi) in [
        (Vec3::new(-1.0, -1.0, -1.0), Vec3::new(0.0, 0.5, 1.0)),
        (Vec3::new(0.25, -0.5, -0.25), Vec3::new(1.0, 1.0, 0.75)),
    ] {
        tris.extend(box_tris(lo, hi));
    }
    let sphere = raypack_scene::generate::sphere(2, 0.5, Vec3::new(0.0, 2.0, 0.0));
    tris.extend(sphere.triangles());
    // A tilted grid for in-plane and grazing rays.
    let grid = match raypack_scene::generate::plane(8) {
        Ok(s) => s,
        Err(e) => panic!("plane: {e}"),
    };
    let tilt = |p: Vec3| Vec3::new(p.x * 4.0 + 3.0, p.x * 0.7 + p.z * 0.2 - 2.0, p.z * 4.0);
    let grid_tris: Vec<[Vec3; 3]> = grid.triangles().iter().map(|t| t.map(tilt)).collect();
    tris.extend(grid_tris.iter().copied());
    let coords: Vec<[f32; 3]> = tris.iter().flat_map(|t| t.map(|v| v.to_array())).collect();
    let pick = |rng: &mut Rng, k: usize| coords[(rng.next_u64() % coords.len() as u64) as usize][k];
    let dirs = [
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(-1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, -1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(0.0, 0.0, -1.0),
        Vec3::new(1.0, -0.0, -0.0),
        Vec3::new(-0.0, -1.0, -0.0),
        Vec3::new(-0.0, -0.0, 1.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(0.0, -1.0, 1.0),
        Vec3::new(-1.0, -0.0, 1.0),
    ];
    let mut rays = Vec::new();
    for i in 0..n {
        let d = dirs[i % dirs.len()];
        // Origin: each coordinate a vertex coordinate (3/4 of the time) or random.
        let mut o = [0.0f32; 3];
        for (k, ok) in o.iter_mut().enumerate() {
            *ok = if !rng.next_u64().is_multiple_of(4) {
                pick(&mut rng, k)
            } else {
                rng.range(-3.0, 7.0)
            };
        }
        // Start outside the scene's extent along the ray so the interesting part is crossed.
        let o = Vec3::from_array(o) - d * 10.0;
        rays.push(Ray::infinite(o, d));
    }
    // In a triangle's plane: origin on the plane (outside the triangle), in-plane direction.
    for _ in 0..n / 4 {
        let t = grid_tris[(rng.next_u64() % grid_tris.len() as u64) as usize];
        let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
        let o = t[0] + e1 * rng.range(-3.0, -1.0) + e2 * rng.range(0.0, 1.0);
        let d = e1 * rng.range(0.5, 1.0) + e2 * rng.range(-0.2, 0.2);
        rays.push(Ray::infinite(o, d));
    }
    // Grazing: elevation 10^-k over the tilted grid's plane, aimed at random grid points.
    for i in 0..n / 4 {
        let t = grid_tris[(rng.next_u64() % grid_tris.len() as u64) as usize];
        let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
        let nrm = e1.cross(e2).normalize();
        let target = t[0] + e1 * 0.3 + e2 * 0.3;
        let along = (e1 * rng.range(-1.0, 1.0) + e2 * rng.range(-1.0, 1.0)).normalize();
        let elev = 10f32.powi(-((i % 7) as i32 + 1));
        let d = (along + nrm * elev).normalize();
        rays.push(Ray::infinite(target - d * 5.0, d));
    }
    Case::new(
        "axis-parallel, in-plane, grazing".into(),
        tris,
        rays,
        Expect::Reference,
    )
}

/// The 12 triangles of an axis-aligned box.
pub fn box_tris(lo: Vec3, hi: Vec3) -> Vec<[Vec3; 3]> {
    let p = |i: usize| {
        Vec3::new(
            if i & 1 != 0 { hi.x } else { lo.x },
            if i & 2 != 0 { hi.y } else { lo.y },
            if i & 4 != 0 { hi.z } else { lo.z },
        )
    };
    let quads = [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ];
    quads
        .iter()
        .flat_map(|q| [[p(q[0]), p(q[1]), p(q[2])], [p(q[0]), p(q[2]), p(q[3])]])
        .collect()
}

/// Degenerate triangles: zero area (three equal vertices), collinear (exactly, on a line with
/// power-of-two steps), repeated vertices (two equal), and slivers 1e-7 wide (relative to
/// their length, and absolute), scattered in the unit cube; rays aimed at the degenerate
/// point or segment, at sliver interiors and just beside them.
pub fn degenerate_case(n_tris: usize, rays_per_tri: usize, seed: u64) -> Case {
    let mut rng = Rng::new(seed);
    let mut tris = Vec::new();
    let mut targets = Vec::new();
    for i in 0..n_tris {
        let a = rng.vec3(0.0, 4.0);
        let b = a + rng.unit() * rng.range(0.05, 0.5);
        let e = Vec3::new(0.125, -0.25, 0.0625);
        let t = match i % 6 {
            0 => [a, a, a],
            1 => [a, a + e, a + e * 2.0],
            2 => [a, a, b],
            3 => [a, b, b],
            4 => {
                let side = (b - a).any_orthonormal_vector();
                [a, b, (a + b) * 0.5 + side * (b - a).length() * 1e-7]
            }
            _ => {
                let side = (b - a).any_orthonormal_vector();
                [a, b, (a + b) * 0.5 + side * 1e-7]
            }
        };
        for _ in 0..rays_per_tri {
            let (s, w) = (rng.f32(), rng.f32());
            targets.push(t[0] + (t[1] - t[0]) * s * (1.0 - w) + (t[2] - t[0]) * s * w);
        }
        tris.push(t);
    }
    let rays = targets
        .iter()
        .map(|&p| {
            let d = rng.unit();
            Ray::infinite(p - d * 2.0, d)
        })
        .collect();
    Case::new("degenerate triangles".into(), tris, rays, Expect::Reference)
}

/// Rays that must miss: NaN or infinite origin, direction or `tmax`; zero direction;
/// `tmin > tmax`, `tmin == tmax`, NaN `tmin`. Each aimed (where it has a direction) at the
/// middle of `target`, so that a valid version of it would hit. Named for failure messages.
pub fn invalid_rays(target: &[Vec3; 3]) -> Vec<(&'static str, Ray)> {
    let p = (target[0] + target[1] + target[2]) / 3.0;
    let n = (target[1] - target[0])
        .cross(target[2] - target[0])
        .normalize();
    let o = p + n;
    let d = -n;
    let (nan, inf) = (f32::NAN, f32::INFINITY);
    vec![
        (
            "NaN origin x",
            Ray::new(Vec3::new(nan, o.y, o.z), d, 0.0, inf),
        ),
        ("NaN origin all", Ray::new(Vec3::NAN, d, 0.0, inf)),
        (
            "+inf origin",
            Ray::new(Vec3::new(o.x, inf, o.z), d, 0.0, inf),
        ),
        (
            "-inf origin",
            Ray::new(Vec3::new(o.x, o.y, -inf), d, 0.0, inf),
        ),
        ("NaN dir x", Ray::new(o, Vec3::new(nan, d.y, d.z), 0.0, inf)),
        ("NaN dir all", Ray::new(o, Vec3::NAN, 0.0, inf)),
        ("+inf dir", Ray::new(o, Vec3::new(d.x, inf, d.z), 0.0, inf)),
        ("-inf dir", Ray::new(o, Vec3::new(-inf, d.y, d.z), 0.0, inf)),
        ("zero dir", Ray::new(o, Vec3::ZERO, 0.0, inf)),
        ("-0 dir", Ray::new(o, Vec3::splat(-0.0), 0.0, inf)),
        ("NaN tmax", Ray::new(o, d, 0.0, nan)),
        ("NaN tmin", Ray::new(o, d, nan, inf)),
        ("NaN tmin and tmax", Ray::new(o, d, nan, nan)),
        ("tmin > tmax", Ray::new(o, d, 2.0, 0.5)),
        ("tmin == tmax", Ray::new(o, d, 1.0, 1.0)),
        ("tmin = tmax = inf", Ray::new(o, d, inf, inf)),
        ("tmax = -inf", Ray::new(o, d, 0.0, -inf)),
        ("tmin = tmax = -inf", Ray::new(o, d, -inf, -inf)),
        ("everything NaN", Ray::new(Vec3::NAN, Vec3::NAN, nan, nan)),
    ]
}
