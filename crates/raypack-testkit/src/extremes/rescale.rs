//! Power-of-two rescaling of a case (exact: how a robust mode handles 1e±12 and beyond), and
//! hits on exactly zero-area triangles.

use glam::{DVec3, Vec3};
use raypack_bvh::traverse;
use raypack_bvh::{BuildConfig, Hit, Ray, TraceOptions, build_triangles};

use super::{Case, Outcome};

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
