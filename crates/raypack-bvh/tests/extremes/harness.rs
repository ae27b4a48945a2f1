//! Cases and checks of the extremes suite (issue 5, item 5), shared by `tests/extremes.rs`
//! (CI sizes, debug build) and `examples/extremes.rs` (millions of rays, release).
//!
//! A tracer is any `Fn(&[Ray]) -> Vec<Hit>`: the CPU modes here ([`cpu_tracer`]), and later
//! the GPU kernels, run through the same [`run_case`] on the same [`Case`]s, against the same
//! f64 ground truth ([`raypack_bvh::reference64`]).

use glam::{DVec3, Vec3};
use raypack_bvh::compare::{Agreement, classify};
use raypack_bvh::traverse::{self, TraceOptions, TriangleTest};
use raypack_bvh::{BuildConfig, Bvh, Hit, Ray, build_triangles, reference64};

use crate::common::Rng;

/// Embree's watertightness test places its sphere at this point (`verify.cpp`); the offsets
/// of the suite are multiples of the radius along this direction.
pub const EMBREE_POS: [f64; 3] = [148376.0, 1234.0, -223423.0];

/// The scales of the watertightness cases.
pub const SCALES: [f32; 5] = [1e-12, 1e-6, 1.0, 1e6, 1e12];

/// Offsets of the sphere's centre from the origin, in radii.
pub const OFFSETS: [f64; 3] = [0.0, 1e3, 2e5];

/// A tracer under test: rays in, one answer per ray out.
pub type Tracer<'a> = &'a (dyn Fn(&[Ray]) -> Vec<Hit> + Sync);

/// A precision mode of the CPU traversal.
#[derive(Clone, Copy, Debug)]
pub struct Mode {
    pub name: &'static str,
    pub opts: TraceOptions,
}

/// `standard`, `watertight`, `robust` (watertight + conservative slabs).
pub const CPU_MODES: [Mode; 3] = [
    Mode {
        name: "standard",
        opts: TraceOptions {
            test: TriangleTest::Standard,
            conservative_slabs: false,
        },
    },
    Mode {
        name: "watertight",
        opts: TraceOptions {
            test: TriangleTest::Watertight,
            conservative_slabs: false,
        },
    },
    Mode {
        name: "robust",
        opts: TraceOptions {
            test: TriangleTest::Watertight,
            conservative_slabs: true,
        },
    },
];

/// What every ray of a case must do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Expect {
    /// Every ray must hit: it starts inside a closed mesh, or is aimed at a point of a plane.
    /// A miss is a leak.
    AllHit,
    /// Agree with the f64 reference (ties allowed).
    Reference,
}

/// Rays against one scene.
#[derive(Debug)]
pub struct Case {
    pub name: String,
    pub tris: Vec<[Vec3; 3]>,
    pub bvh: Bvh,
    pub rays: Vec<Ray>,
    pub expect: Expect,
}

impl Case {
    /// Builds the BVH (balanced preset) and validates it.
    pub fn new(name: String, tris: Vec<[Vec3; 3]>, rays: Vec<Ray>, expect: Expect) -> Self {
        let bvh = build_triangles(&tris, &BuildConfig::balanced());
        let boxes = raypack_bvh::refit::triangle_boxes(&tris);
        if let Err(e) = bvh.validate(&boxes) {
            panic!("{name}: BVH does not validate: {e}");
        }
        Self {
            name,
            tris,
            bvh,
            rays,
            expect,
        }
    }

    /// The f64 ground truth for every ray.
    pub fn reference(&self) -> Vec<Hit> {
        reference64::intersect_f64(&self.bvh, &self.tris, &self.rays)
    }
}

/// The CPU traversal in `opts`, as a [`Tracer`].
pub fn cpu_tracer(case: &Case, opts: TraceOptions) -> impl Fn(&[Ray]) -> Vec<Hit> + Sync + '_ {
    move |rays| traverse::intersect(&case.bvh, &case.tris, rays, &opts)
}

/// What one tracer did on one case.
#[derive(Debug, Default)]
pub struct Outcome {
    pub case: String,
    pub tracer: String,
    pub rays: usize,
    pub hits: Vec<Hit>,
    /// [`Expect::AllHit`]: rays that missed.
    pub leaks: Vec<usize>,
    /// Rays whose hit has a NaN field, or a `t` outside `(tmin, tmax)`.
    pub nan: Vec<usize>,
    /// The reference misses, the tracer hits (not a tie).
    pub false_hits: Vec<usize>,
    /// The reference hits, the tracer misses (not a tie).
    pub false_misses: Vec<usize>,
    /// Both hit, at different distances.
    pub wrong_hits: Vec<usize>,
    /// Ties with the reference (edge or vertex hits, see `raypack_bvh::compare`).
    pub ties: usize,
    /// Disagreements that are within f32's resolution of the input ([`within_resolution`]):
    /// rays in or grazing a triangle's plane, slivers narrower than an ulp.
    pub resolution_ties: usize,
}

impl Outcome {
    /// Mismatches against the reference (false hits + false misses + wrong hits).
    pub fn mismatches(&self) -> usize {
        self.false_hits.len() + self.false_misses.len() + self.wrong_hits.len()
    }

    pub fn rate(&self, n: usize) -> f64 {
        n as f64 / self.rays.max(1) as f64
    }

    /// One line per listed ray (at most 5): origin, direction, interval, both answers.
    pub fn describe(&self, case: &Case, reference: &[Hit], which: &[usize]) -> String {
        let mut s = String::new();
        for &i in which.iter().take(5) {
            let r = &case.rays[i];
            s += &format!(
                "\n  {} / {}: ray {i}: origin {:?} dir {:?} t ({:e}, {:e}): got {} | f64 {}",
                self.case,
                self.tracer,
                r.origin,
                r.dir,
                r.tmin,
                r.tmax,
                fmt_hit(&self.hits[i]),
                reference.get(i).map_or("-".into(), fmt_hit)
            );
        }
        if which.len() > 5 {
            s += &format!("\n  ... and {} more", which.len() - 5);
        }
        s
    }
}

pub fn fmt_hit(h: &Hit) -> String {
    if h.is_hit() {
        format!("prim {} t {:.9e} u {:.7} v {:.7}", h.prim, h.t, h.u, h.v)
    } else {
        "miss".into()
    }
}

/// Runs `tracer` on `case` and classifies every answer against `reference` (the f64 answers,
/// [`Case::reference`]) and against the case's [`Expect`].
pub fn run_case(case: &Case, reference: &[Hit], name: &str, tracer: Tracer<'_>) -> Outcome {
    let hits = tracer(&case.rays);
    assert_eq!(
        hits.len(),
        case.rays.len(),
        "{} / {name}: {} answers for {} rays",
        case.name,
        hits.len(),
        case.rays.len()
    );
    let mut o = Outcome {
        case: case.name.clone(),
        tracer: name.into(),
        rays: case.rays.len(),
        ..Default::default()
    };
    for (i, (h, r)) in hits.iter().zip(&case.rays).enumerate() {
        if h.is_hit() {
            let bad =
                h.t.is_nan() || h.u.is_nan() || h.v.is_nan() || !(h.t > r.tmin && h.t < r.tmax);
            if bad {
                o.nan.push(i);
            }
        } else if case.expect == Expect::AllHit {
            o.leaks.push(i);
        }
        let f = &reference[i];
        match classify(r, h, f, &case.tris) {
            Agreement::Agree => {}
            Agreement::Tie => o.ties += 1,
            Agreement::Mismatch if within_resolution(r, h, f, &case.tris) => o.resolution_ties += 1,
            Agreement::Mismatch => match (h.is_hit(), f.is_hit()) {
                (true, false) => o.false_hits.push(i),
                (false, true) => o.false_misses.push(i),
                _ => o.wrong_hits.push(i),
            },
        }
    }
    o.hits = hits;
    o
}

/// f32 resolution of the input near `tri` and the ray's origin: [`RESOLUTION_ULPS`] ulps of
/// the largest coordinate magnitude.
fn resolution(tri: &[Vec3; 3], ray: &Ray) -> f64 {
    let m = tri
        .iter()
        .chain(std::iter::once(&ray.o()))
        .map(|v| v.abs().max_element())
        .fold(0.0f32, f32::max);
    RESOLUTION_ULPS * f64::from(f32::EPSILON) * f64::from(m)
}

/// Ulps of the input's coordinates within which an answer counts as exact for a perturbed
/// input (backward error).
pub const RESOLUTION_ULPS: f64 = 16.0;

/// True when answer `h` differs from the f64 answer `f` only within f32's resolution of the
/// input — the answer is exact for a scene perturbed by at most [`RESOLUTION_ULPS`] ulps:
/// - a hit `h` that f64 does not confirm is fine if its point `o + t·d` lies within that
///   distance of its triangle (a ray in or grazing the plane, a sliver narrower than an ulp);
/// - an f64 hit that `h` misses (or answers farther away, on another triangle) is fine if the
///   ray passes within that distance of the f64 triangle's boundary;
/// - both hit the same triangle at different `t` (a grazing ray): `h`'s point must be on it.
///
/// The relative `t` tolerance of `raypack_bvh::compare` is kept for both-hit answers.
pub fn within_resolution(ray: &Ray, h: &Hit, f: &Hit, tris: &[[Vec3; 3]]) -> bool {
    let o = ray.o().as_dvec3();
    let d = ray.d().as_dvec3();
    let ok_hit = |h: &Hit| {
        tris.get(h.prim as usize).is_some_and(|t| {
            let p = o + d * f64::from(h.t);
            point_triangle_distance(p, t) <= resolution(t, ray)
        })
    };
    let ok_miss = |f: &Hit| {
        tris.get(f.prim as usize).is_some_and(|t| {
            let tol = resolution(t, ray);
            (0..3).any(|k| {
                ray_segment_distance(o, d, t[k].as_dvec3(), t[(k + 1) % 3].as_dvec3()) <= tol
            })
        })
    };
    match (h.is_hit(), f.is_hit()) {
        (true, false) => ok_hit(h),
        (false, true) => ok_miss(f),
        // Both hit: `h`'s point must be on its triangle; if it is farther than f64's hit on
        // another triangle, that one must have been missed within resolution.
        (true, true) => ok_hit(h) && (h.t <= f.t || h.prim == f.prim || ok_miss(f)),
        (false, false) => true,
    }
}

/// Distance from `p` to the triangle (closest point after Ericson, *Real-Time Collision
/// Detection*, 2005, §5.1.5), in f64.
pub fn point_triangle_distance(p: DVec3, tri: &[Vec3; 3]) -> f64 {
    let [a, b, c] = tri.map(|v| v.as_dvec3());
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + ab * v)).length();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + ac * w)).length();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).length();
    }
    let denom = 1.0 / (va + vb + vc);
    if !denom.is_finite() {
        // Degenerate triangle: the nearest of its three edges.
        return [(a, b), (b, c), (c, a)]
            .iter()
            .map(|&(s, e)| point_segment_distance(p, s, e))
            .fold(f64::INFINITY, f64::min);
    }
    let (v, w) = (vb * denom, vc * denom);
    (p - (a + ab * v + ac * w)).length()
}

fn point_segment_distance(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let l2 = ab.length_squared();
    let s = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * s)).length()
}

/// Distance between the half-line `o + t·d` (`t ≥ 0`) and the segment `ab`, in f64: the
/// closest points of the two lines, clamped to the segment and the half-line (Ericson §5.1.9).
pub fn ray_segment_distance(o: DVec3, d: DVec3, a: DVec3, b: DVec3) -> f64 {
    let (e, r) = (b - a, o - a);
    let (dd, ee, de) = (d.dot(d), e.dot(e), d.dot(e));
    let (dr, er) = (d.dot(r), e.dot(r));
    let denom = dd * ee - de * de;
    // s on the segment [0, 1], t on the ray [0, inf).
    let mut s = if denom > 0.0 {
        ((de * dr - dd * er) / -denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (de * s - dr) / dd;
    if t < 0.0 {
        t = 0.0;
        s = if ee > 0.0 {
            (er / ee).clamp(0.0, 1.0)
        } else {
            0.0
        };
    }
    ((o + d * t) - (a + e * s)).length()
}

// ---------------------------------------------------------------------------------------------
// Scenes

/// The unit direction of [`EMBREE_POS`].
pub fn embree_dir() -> DVec3 {
    DVec3::from_array(EMBREE_POS).normalize()
}

/// Sphere centre for `scale` and `offset` radii, rounded to f32.
pub fn center_at(scale: f32, offset: f64) -> Vec3 {
    (embree_dir() * offset * f64::from(scale)).as_vec3()
}

/// A point uniform in the ball of radius `r` around `c`, computed in f64 then rounded.
fn in_ball(rng: &mut Rng, c: Vec3, r: f64) -> Vec3 {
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
            *ok = if rng.next_u64() % 4 != 0 {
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

// ---------------------------------------------------------------------------------------------
// Self-intersection

/// How a secondary ray's origin leaves the surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Offset {
    /// The hit point itself, `tmin = 0`.
    None,
    /// The hit point plus `1e-4 · n` (a scene-scale epsilon), `tmin = 0`.
    Epsilon,
    /// [`raypack_bvh::offset_ray_origin`] (Wächter & Binder 2019), `tmin = 0`.
    WaechterBinder,
}

/// Shadow rays from the hit points of `primary` on a convex mesh (a sphere): origin at the
/// barycentric hit point (f32, as a renderer computes it) moved off the surface by `offset`
/// along the geometric normal facing the primary ray, direction a random unit vector at least
/// 0.1 above the tangent plane (a convex surface cannot occlude it). Returns the rays and the
/// primitive each leaves from.
pub fn shadow_rays(
    case: &Case,
    primary: &[Hit],
    offset: Offset,
    seed: u64,
) -> (Vec<Ray>, Vec<u32>) {
    let mut rng = Rng::new(seed);
    let mut rays = Vec::new();
    let mut from = Vec::new();
    for (h, r) in primary.iter().zip(&case.rays) {
        if !h.is_hit() {
            continue;
        }
        let t = case.tris[h.prim as usize];
        let p = t[0] * (1.0 - h.u - h.v) + t[1] * h.u + t[2] * h.v;
        let mut n = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
        if n.dot(r.d()) > 0.0 {
            n = -n;
        }
        let d = loop {
            let d = rng.unit();
            if d.dot(n) > 0.1 {
                break d;
            }
        };
        let o = match offset {
            Offset::None => p,
            Offset::Epsilon => p + n * 1e-4,
            Offset::WaechterBinder => raypack_bvh::offset_ray_origin(p, n),
        };
        rays.push(Ray::infinite(o, d));
        from.push(h.prim);
    }
    (rays, from)
}

// ---------------------------------------------------------------------------------------------
// Rescaling

/// The power of two `2^k` that brings the largest coordinate magnitude of the triangles and
/// ray origins near 1 (`None` when no rescaling is needed: within 1e-8 … 1e8).
pub fn rescale_factor(case: &Case) -> Option<f32> {
    let tri_max = case
        .tris
        .iter()
        .flat_map(|t| t.iter())
        .map(|v| v.abs().max_element())
        .fold(0.0f32, f32::max);
    let origin_max = case
        .rays
        .iter()
        .map(|r| r.o().abs().max_element())
        .fold(0.0f32, f32::max);
    let m = tri_max.max(origin_max);
    if !(m > 0.0) || (1e-8..=1e8).contains(&m) {
        return None;
    }
    Some(2f32.powi(-(m.log2().round() as i32)))
}

/// Traces `case` in `opts` after multiplying every vertex, origin and ray interval by the
/// power of two `s` (exact: no rounding unless it under- or overflows), then divides the
/// distances back. The answers are bit-identical to those of the same scene placed at a scale
/// where f32 neither over- nor underflows — how a robust mode can handle 1e±12 and beyond.
pub fn rescaled_tracer(
    case: &Case,
    opts: TraceOptions,
    s: f32,
) -> impl Fn(&[Ray]) -> Vec<Hit> + Sync + '_ {
    let tris: Vec<[Vec3; 3]> = case.tris.iter().map(|t| t.map(|v| v * s)).collect();
    let bvh = build_triangles(&tris, &BuildConfig::balanced());
    move |rays: &[Ray]| {
        let scaled: Vec<Ray> = rays
            .iter()
            .map(|r| Ray::new(r.o() * s, r.d(), r.tmin * s, r.tmax * s))
            .collect();
        traverse::intersect(&bvh, &tris, &scaled, &opts)
            .into_iter()
            .map(|h| {
                if h.is_hit() {
                    Hit { t: h.t / s, ..h }
                } else {
                    h
                }
            })
            .collect()
    }
}

/// Rays of `o` that hit a triangle of exactly zero area (its f64 normal is zero).
pub fn zero_area_hits(case: &Case, o: &Outcome) -> Vec<usize> {
    (0..o.hits.len())
        .filter(|&i| {
            let h = &o.hits[i];
            h.is_hit() && {
                let t = case.tris[h.prim as usize];
                (t[1] - t[0]).as_dvec3().cross((t[2] - t[0]).as_dvec3()) == DVec3::ZERO
            }
        })
        .collect()
}
