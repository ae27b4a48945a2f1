//! Exact power-of-two rescaling for the `robust` precision mode: the watertight
//! triangle test (Woop, Benthin & Wald, JCGT 2013) multiplies ray-space coordinates up to the
//! third power (`t·det = Σ u·z`), so in f32 it over- or underflows beyond about 1e±12.
//! Multiplying every coordinate by a power of two `2^k` is exact (no rounding while nothing
//! leaves f32's normal range), commutes with every rounded operation of the test, leaves the
//! hit triangle and barycentrics unchanged and scales `t` by exactly `2^k`, so dividing it
//! back is exact too: the answer is bit-identical to the one for the same scene placed where
//! f32 has room.
//!
//! Two ways to apply it:
//! - **per ray, inside the triangle test** ([`ray_scale`]; what `traverse` does in robust
//!   mode, [`crate::TraceOptions::is_robust`], and what `shaders/ray_tri.wgsl`'s
//!   `watertight_pre` does on the GPU, from the root box it reads through `load_node(0)`):
//!   the sheared coordinates are multiplied by `s` after the (linear) subtraction and shear,
//!   so the scene and the rays stay as they are and nothing is copied. `s` balances the cubic
//!   term for the scene's extent `e` seen from the ray origin at distance `D`:
//!   `s ≈ (e²·D)^(-1/3)`. The box test is linear in the coordinates and needs no rescaling;
//! - **on the data** ([`scale_for_precision`] + [`scale_triangles`], [`scale_bvh`],
//!   [`scale_rays`], [`unscale_hits`]): for callers that keep their own copies (a renderer that
//!   uploads once), or for scenes whose coordinates themselves approach f32's limits.

use glam::Vec3;

use crate::{Aabb, Bvh, BvhError, Hit, Ray};

/// `2^k` for `k` in `-126..=127` (clamped), built from its bits (exact, no `powi`).
#[inline]
pub fn pow2(k: i32) -> f32 {
    f32::from_bits(((k.clamp(-126, 127) + 127) as u32) << 23)
}

/// The binary exponent of `x`'s magnitude: `floor(log2 |x|)` for a normal `x`; `-127` for 0
/// and subnormals, `128` for inf and NaN (the raw exponent field minus the bias).
#[inline]
pub fn exponent(x: f32) -> i32 {
    ((x.to_bits() >> 23) & 0xff) as i32 - 127
}

/// The per-ray scale of the robust triangle test: `2^k` with
/// `k = -(2·E(extent) + E(dist)) / 3` (integer division truncating toward zero, as WGSL's),
/// where `extent` is the largest side of the root box `[bmin, bmax]`, `dist` the largest
/// `|corner − origin|` component, and `E` their binary exponents ([`exponent`]); a zero-size
/// box uses `dist` for both. Then the test's terms are `≈ 1` in magnitude for a triangle the
/// size of the scene at the distance of its farthest corner: quadratic terms stay within
/// `2^±84` and cubic ones within `2^±126` for any scene whose `extent² · dist` lies in
/// about `2^±378`. Exactly `1.0` for scenes of unit size seen from nearby.
///
/// WGSL twin: `ray_scale` in `shaders/ray_tri.wgsl` (the same integer operations).
#[inline]
pub fn ray_scale(origin: Vec3, bmin: Vec3, bmax: Vec3) -> f32 {
    let dist = (bmin - origin)
        .abs()
        .max((bmax - origin).abs())
        .max_element();
    let ext = (bmax - bmin).max_element();
    let ed = exponent(dist);
    let ee = if ext > 0.0 { exponent(ext) } else { ed };
    pow2(-(2 * ee + ed) / 3)
}

/// The power of two `2^k` that brings the largest coordinate magnitude of `bounds` into
/// `[1, 2)` — the scene-level rescaling for callers that scale their own data (see the module
/// docs) — or an error when rescaling cannot help: the box is empty or not finite, or its
/// extent is below f32's resolution at its position (a scene that f32 cannot represent at any
/// scale: relative precision does not change with a power-of-two scale).
pub fn scale_for_precision(bounds: &Aabb) -> Result<f32, BvhError> {
    let (lo, hi) = (bounds.min, bounds.max);
    if !(lo.is_finite() && hi.is_finite()) || bounds.is_empty() {
        return Err(BvhError::Unrepresentable {
            reason: format!("scene bounds {lo:?}..{hi:?} are empty or not finite"),
        });
    }
    let m = lo.abs().max(hi.abs()).max_element();
    let ext = (hi - lo).max_element();
    if m > 0.0 && ext > 0.0 && ext < m * f32::EPSILON {
        return Err(BvhError::Unrepresentable {
            reason: format!(
                "scene extent {ext:e} is below f32's resolution {:e} at its position {m:e}",
                m * f32::EPSILON
            ),
        });
    }
    if m == 0.0 {
        return Ok(1.0);
    }
    Ok(pow2(-exponent(m)))
}

/// Multiplies every vertex by `s` (a power of two from [`scale_for_precision`]).
pub fn scale_triangles(tris: &mut [[Vec3; 3]], s: f32) {
    for t in tris {
        *t = t.map(|v| v * s);
    }
}

/// Multiplies every node box by `s`: the tree of the scaled triangles, without a rebuild
/// (exact for a power of two, so containment still holds bit for bit).
pub fn scale_bvh(bvh: &mut Bvh, s: f32) {
    for n in &mut bvh.nodes {
        n.min = (Vec3::from_array(n.min) * s).to_array();
        n.max = (Vec3::from_array(n.max) * s).to_array();
    }
}

/// The rays for the scene scaled by `s`: origins and `tmin`/`tmax` times `s`, directions
/// unchanged (so `t` scales by `s`).
pub fn scale_rays(rays: &[Ray], s: f32) -> Vec<Ray> {
    rays.iter()
        .map(|r| Ray::new(r.o() * s, r.d(), r.tmin * s, r.tmax * s))
        .collect()
}

/// Divides the distances of the hits of [`scale_rays`]'s rays by `s` (exact).
pub fn unscale_hits(hits: &mut [Hit], s: f32) {
    for h in hits.iter_mut().filter(|h| h.is_hit()) {
        h.t /= s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pow2_and_exponent_are_exact() {
        for k in -126..=127 {
            assert_eq!(pow2(k), 2f32.powi(k), "2^{k}");
            assert_eq!(exponent(pow2(k)), k);
        }
        assert_eq!(exponent(3.0), 1);
        assert_eq!(exponent(0.75), -1);
        assert_eq!(exponent(0.0), -127);
        assert_eq!(exponent(f32::INFINITY), 128);
        assert_eq!(pow2(-500), pow2(-126));
    }

    #[test]
    fn ray_scale_is_one_near_unit_size_and_balances_extremes() {
        let one = ray_scale(Vec3::ZERO, Vec3::splat(-1.0), Vec3::splat(1.0));
        assert_eq!(one, 1.0);
        for &s in &[1e-20f32, 1e-15, 1e15, 1e20] {
            let k = ray_scale(Vec3::splat(0.1 * s), Vec3::splat(-s), Vec3::splat(s));
            let scaled = s * k;
            assert!(
                (0.25..=4.0).contains(&scaled),
                "scale {s:e}: factor {k:e} gives {scaled:e}"
            );
        }
        // A unit scene seen from 1e30: extent² · dist ≈ 1e30 → 2^-33.
        let far = ray_scale(Vec3::splat(1e30), Vec3::ZERO, Vec3::ONE);
        assert_eq!(far, pow2(-(2 * exponent(1.0) + exponent(1e30)) / 3));
    }

    #[test]
    fn scale_for_precision_reports_what_it_cannot_fix() {
        let b = Aabb::new(Vec3::splat(1e15), Vec3::splat(3e15));
        let s = scale_for_precision(&b).expect("fixable");
        assert!((1.0..2.0).contains(&(3e15 * s)));
        assert!(scale_for_precision(&Aabb::new(Vec3::ZERO, Vec3::splat(f32::INFINITY))).is_err());
        // One ulp (0.0625) wide at 1e6: below f32's resolution there (1e6 · ε ≈ 0.12).
        let thin = Aabb::new(Vec3::splat(1e6), Vec3::new(1e6 + 0.0625, 1e6, 1e6));
        assert!(scale_for_precision(&thin).is_err());
        assert_eq!(
            scale_for_precision(&Aabb::new(Vec3::ZERO, Vec3::ZERO)).ok(),
            Some(1.0)
        );
    }
}
