//! The extremes suite's cases and checks, shared by `raypack-bvh`'s `tests/extremes.rs` (CI
//! sizes, debug build), its `examples/extremes.rs` (millions of rays, release) and
//! `raypack-gpu`'s `tests/extremes_gpu.rs` (the kernels).
//!
//! A tracer is any `Fn(&[Ray]) -> Vec<Hit>`: the CPU modes ([`cpu_tracer`]) and the GPU kernels
//! run through the same [`run_case`] on the same [`Case`]s, against the same f64 ground truth
//! ([`raypack_bvh::reference64`]).

mod rescale;
mod resolution;
mod scenes;
mod secondary;

use glam::Vec3;
use raypack_bvh::compare::{Agreement, classify};
use raypack_bvh::traverse::{self, TraceOptions, TriangleTest};
use raypack_bvh::{BuildConfig, Bvh, Hit, Ray, build_triangles, reference64};

pub use rescale::{rescale_factor, rescaled_tracer, zero_area_hits};
pub use resolution::{
    RESOLUTION_ULPS, point_triangle_distance, ray_segment_distance, within_resolution,
};
pub use scenes::{
    EMBREE_POS, OFFSETS, SCALES, axis_parallel_case, box_tris, center_at, degenerate_case,
    embree_dir, invalid_rays, plane_case, sphere_case,
};
pub use secondary::{Offset, self_hits, self_intersection_case, shadow_rays};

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
