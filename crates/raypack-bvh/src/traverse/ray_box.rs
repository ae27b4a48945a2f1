//! Per-ray precomputation and the NaN-safe slab test (the twin of `shaders/ray_box.wgsl`; see
//! the module docs of [`crate::traverse`] for the NaN and `±0` rules).

use glam::{BVec3A, Vec3, Vec3A, Vec4};

use super::ray_tri::Shear;
use super::{CONSERVATIVE_FAR_SCALE, TraceOptions, TriangleTest};
use crate::{BvhNode, Ray};

/// What one ray's traversal reads: the ray, its reciprocal direction and sign mask, the
/// slab scale and the triangle test's precomputation.
#[derive(Clone, Copy, Debug)]
pub(super) struct RayData {
    pub(super) o: Vec3A,
    pub(super) d: Vec3A,
    pub(super) inv: Vec3A,
    pub(super) neg: BVec3A,
    pub(super) tmin: f32,
    pub(super) tmax: f32,
    pub(super) far_scale: f32,
    pub(super) shear: Option<Shear>,
    /// Robust mode's power-of-two scale of the triangle test ([`crate::robust::ray_scale`]),
    /// `1` otherwise; `inv_scale = 1 / scale` (exact).
    pub(super) scale: f32,
    pub(super) inv_scale: f32,
}

impl RayData {
    /// `None` for a ray that cannot hit anything (see [`crate::traverse`], step 1).
    #[inline]
    pub(super) fn new(ray: &Ray, opts: &TraceOptions) -> Option<Self> {
        let o = Vec3A::from_array(ray.origin);
        let d = Vec3A::from_array(ray.dir);
        if !(o.is_finite() && d.is_finite() && ray.tmin < ray.tmax) || d == Vec3A::ZERO {
            return None;
        }
        let inv = d.recip();
        let shear = match opts.test {
            TriangleTest::Standard => None,
            TriangleTest::Watertight => Some(Shear::new(d)),
        };
        Some(Self {
            o,
            d,
            inv,
            neg: inv.cmplt(Vec3A::ZERO),
            tmin: ray.tmin,
            tmax: ray.tmax,
            far_scale: if opts.conservative_far() {
                CONSERVATIVE_FAR_SCALE
            } else {
                1.0
            },
            shear,
            scale: 1.0,
            inv_scale: 1.0,
        })
    }

    /// In robust mode, sets the triangle test's scale for the scene bounds `[bmin, bmax]`.
    #[inline]
    pub(super) fn rescale_for(&mut self, opts: &TraceOptions, bmin: Vec3, bmax: Vec3) {
        if opts.is_robust() {
            self.scale = crate::robust::ray_scale(Vec3::from(self.o), bmin, bmax);
            self.inv_scale = 1.0 / self.scale;
        }
    }
}

/// Entry distance of the ray into `node`'s box clipped to `[tmin, t_far]`, or `None` on a miss.
#[inline(always)]
pub(super) fn ray_box(r: &RayData, node: &BvhNode, t_far: f32) -> Option<f32> {
    // One 16-byte load per corner; the `w` lanes (child index / count bits) are ignored.
    let raw: &[f32; 8] = bytemuck::cast_ref(node);
    let bmin = Vec3A::from_vec4(Vec4::from_slice(&raw[0..4]));
    let bmax = Vec3A::from_vec4(Vec4::from_slice(&raw[4..8]));
    let t0 = (bmin - r.o) * r.inv;
    let t1 = (bmax - r.o) * r.inv;
    // Select near/far planes by the direction's sign (keeps empty boxes empty).
    let near = Vec3A::select(r.neg, t1, t0);
    let far = Vec3A::select(r.neg, t0, t1) * r.far_scale;
    // Merge with the ray interval; a NaN lane (0 · inf) fails the comparison and is ignored.
    let lo = Vec3A::splat(r.tmin);
    let hi = Vec3A::splat(t_far);
    let near = Vec3A::select(near.cmpgt(lo), near, lo);
    let far = Vec3A::select(far.cmplt(hi), far, hi);
    let tn = near.max_element();
    let tf = far.min_element();
    // `tn == +inf` only when 1/dir overflowed (a subnormal direction): nothing can be hit at
    // t = inf (a hit needs t < tmax), and accepting it would visit every box in front of the
    // ray (measured 30,000x the cost of a normal ray). The WGSL twin returns +inf = miss too.
    if tn <= tf && tn < f32::INFINITY {
        Some(tn)
    } else {
        None
    }
}
