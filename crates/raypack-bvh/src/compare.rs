//! What "agree" means when two tracers answer the same rays (used everywhere
//! hits are compared).
//!
//! For one ray, answers `a` and `b`:
//! - **agree**: both miss, or both hit the same primitive with `|Δt| ≤ 1e-5·t`;
//! - **tie** (the ray is at an edge or vertex): both hit different primitives with
//!   `|Δt| ≤ 1e-5·t`, or one hits with its smallest barycentric coordinate `≤ 1e-5` and the other
//!   misses;
//! - **mismatch**: anything else.
//!
//! `t` in the tolerance is the larger of the two distances. One refinement of the rule:
//! `Δt` is also accepted up to [`T_ULP_FLOOR`] f32 ulps of the coordinates involved,
//! `8·ε·(|o|∞ + |p|∞)/|d|` (o the origin, p the hit point, ε = 2⁻²³). For a ray that starts
//! within a few ulps of the surface (random origins land there, secondary rays always do) `t` is
//! itself below the f32 resolution of the scene, so two correct f32 tracers — one with fused
//! multiply-adds, one without — legitimately differ by more than `1e-5·t` there (seen: t = 2.4e-5
//! with |Δt| = 3e-9 at coordinates ~0.3, i.e. 0.03 ulp of the coordinates). The smallest barycentric of a hit is
//! recomputed from the triangle and the hit point `origin + t·dir`, so answers from tracers that
//! report no barycentrics (obvhs) are judged the same way.
//!
//! Batch checksums ([`checksum_agrees`]): hit counts within 0.01 % and `Σt` over hits within
//! `1e-5` relative.

use std::fmt;

use glam::Vec3;

use crate::{Hit, Ray};

/// Relative `t` tolerance of "same distance".
pub const T_REL_TOL: f64 = 1e-5;
/// Absolute floor of "same distance", in f32 ulps of the coordinates of origin and hit point.
pub const T_ULP_FLOOR: f64 = 8.0;
/// Barycentric threshold of "at an edge or vertex".
pub const EDGE_BARY_TOL: f64 = 1e-5;
/// Hit count tolerance of a batch checksum (0.01 %).
pub const COUNT_REL_TOL: f64 = 1e-4;
/// `Σt` tolerance of a batch checksum.
pub const SUM_T_REL_TOL: f64 = 1e-5;

/// The verdict for one ray.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Agreement {
    Agree,
    Tie,
    Mismatch,
}

/// Smallest barycentric coordinate of point `ray.at(t)` on triangle `tri`, computed in `f64`
/// from the projection onto the plane most perpendicular to the normal. `None` for a degenerate
/// triangle or a non-finite point.
pub fn min_barycentric(tri: &[Vec3; 3], ray: &Ray, t: f32) -> Option<f64> {
    let o = ray.o().as_dvec3();
    let d = ray.d().as_dvec3();
    let p = o + d * f64::from(t);
    let [a, b, c] = tri.map(|v| v.as_dvec3());
    let n = (b - a).cross(c - a);
    let area2 = n.length_squared();
    if !(area2 > 0.0) || !p.is_finite() {
        return None;
    }
    // Barycentrics by signed sub-areas along the normal: w_a = ((c - b) × (p - b))·n / |n|².
    let wa = (c - b).cross(p - b).dot(n) / area2;
    let wb = (a - c).cross(p - c).dot(n) / area2;
    let wc = (b - a).cross(p - a).dot(n) / area2;
    Some(wa.min(wb).min(wc))
}

/// The largest `|Δt|` accepted as "the same distance" at distance `t` (see the module docs).
pub fn t_tolerance(ray: &Ray, t: f64) -> f64 {
    let o = ray.o().as_dvec3();
    let d = ray.d().as_dvec3();
    let p = o + d * t;
    let dlen = d.length();
    let floor = if dlen > 0.0 && p.is_finite() {
        T_ULP_FLOOR * f64::from(f32::EPSILON) * (o.abs().max_element() + p.abs().max_element())
            / dlen
    } else {
        0.0
    };
    (T_REL_TOL * t).max(floor)
}

/// Classifies two answers for one ray (see the module docs). `tris` are in original order; a
/// hit naming a primitive outside `tris` can only agree with an identical hit.
pub fn classify(ray: &Ray, a: &Hit, b: &Hit, tris: &[[Vec3; 3]]) -> Agreement {
    match (a.is_hit(), b.is_hit()) {
        (false, false) => Agreement::Agree,
        (true, true) => {
            let (ta, tb) = (f64::from(a.t), f64::from(b.t));
            let close = (ta - tb).abs() <= t_tolerance(ray, ta.abs().max(tb.abs()));
            match (close, a.prim == b.prim) {
                (true, true) => Agreement::Agree,
                (true, false) => Agreement::Tie,
                (false, _) => Agreement::Mismatch,
            }
        }
        (true, false) | (false, true) => {
            let h = if a.is_hit() { a } else { b };
            let at_edge = tris
                .get(h.prim as usize)
                .and_then(|tri| min_barycentric(tri, ray, h.t))
                .is_some_and(|m| m <= EDGE_BARY_TOL);
            if at_edge {
                Agreement::Tie
            } else {
                Agreement::Mismatch
            }
        }
    }
}

/// Counts of a comparison of two answer buffers for the same rays.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HitComparison {
    pub rays: usize,
    pub agree: usize,
    pub ties: usize,
    pub mismatches: usize,
    /// The first (up to [`MAX_REPORTED`]) mismatches: ray index, answer a, answer b.
    pub first_mismatches: Vec<(usize, Hit, Hit)>,
    /// The rays of `first_mismatches` (same order), for printing.
    pub mismatch_rays: Vec<Ray>,
    pub hits_a: usize,
    pub hits_b: usize,
    /// `Σt` over the hits of a.
    pub sum_t_a: f64,
    /// `Σt` over the hits of b.
    pub sum_t_b: f64,
}

/// How many mismatches a [`HitComparison`] keeps for printing.
pub const MAX_REPORTED: usize = 10;

impl HitComparison {
    /// True when there is no mismatch (ties allowed).
    pub fn ok(&self) -> bool {
        self.mismatches == 0
    }

    /// [`checksum_agrees`] on this comparison's counts and sums.
    pub fn checksum_agrees(&self) -> bool {
        checksum_agrees(self.hits_a, self.hits_b, self.sum_t_a, self.sum_t_b)
    }
}

/// Compares answers `a[i]` and `b[i]` for `rays[i]` (see the module docs). If the three slices
/// differ in length only the common prefix is compared (with a `log` warning).
pub fn compare_hits(rays: &[Ray], a: &[Hit], b: &[Hit], tris: &[[Vec3; 3]]) -> HitComparison {
    let n = rays.len().min(a.len()).min(b.len());
    if rays.len() != a.len() || a.len() != b.len() {
        log::warn!(
            "compare_hits: {} rays, {} and {} answers; comparing the first {n}",
            rays.len(),
            a.len(),
            b.len()
        );
    }
    let mut c = HitComparison {
        rays: n,
        ..Default::default()
    };
    for i in 0..n {
        let (ha, hb) = (&a[i], &b[i]);
        if ha.is_hit() {
            c.hits_a += 1;
            c.sum_t_a += f64::from(ha.t);
        }
        if hb.is_hit() {
            c.hits_b += 1;
            c.sum_t_b += f64::from(hb.t);
        }
        match classify(&rays[i], ha, hb, tris) {
            Agreement::Agree => c.agree += 1,
            Agreement::Tie => c.ties += 1,
            Agreement::Mismatch => {
                c.mismatches += 1;
                if c.first_mismatches.len() < MAX_REPORTED {
                    c.first_mismatches.push((i, *ha, *hb));
                    c.mismatch_rays.push(rays[i]);
                }
            }
        }
    }
    c
}

/// Batch checksum: hit counts within 0.01 % of the larger, and `Σt` within `1e-5` relative.
pub fn checksum_agrees(hits_a: usize, hits_b: usize, sum_a: f64, sum_b: f64) -> bool {
    let (ha, hb) = (hits_a as f64, hits_b as f64);
    let count_ok = (ha - hb).abs() <= COUNT_REL_TOL * ha.max(hb);
    let sum_ok = (sum_a - sum_b).abs() <= SUM_T_REL_TOL * sum_a.abs().max(sum_b.abs());
    count_ok && sum_ok
}

struct HitFmt<'a>(&'a Hit);

impl fmt::Display for HitFmt<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let h = self.0;
        if h.is_hit() {
            write!(f, "prim {} t {:.7e} u {:.6} v {:.6}", h.prim, h.t, h.u, h.v)
        } else {
            f.write_str("miss")
        }
    }
}

impl fmt::Display for HitComparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} rays: {} agree, {} ties, {} mismatches; hits {} / {}, Σt {:.6e} / {:.6e} (checksum {})",
            self.rays,
            self.agree,
            self.ties,
            self.mismatches,
            self.hits_a,
            self.hits_b,
            self.sum_t_a,
            self.sum_t_b,
            if self.checksum_agrees() {
                "agrees"
            } else {
                "DIFFERS"
            }
        )?;
        for ((i, a, b), r) in self.first_mismatches.iter().zip(&self.mismatch_rays) {
            writeln!(
                f,
                "  ray {i}: origin {:?} dir {:?} t ({}, {})\n    a: {}\n    b: {}",
                r.origin,
                r.dir,
                r.tmin,
                r.tmax,
                HitFmt(a),
                HitFmt(b)
            )?;
        }
        Ok(())
    }
}
