//! [`Ray`] (the GPU-shared ray with its interval), [`Hit`] and the secondary-ray origin offset.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;

use crate::INVALID_PRIM;

/// A ray with its valid interval: a hit needs `tmin < t < tmax`.
///
/// `repr(C)`, `Pod`, 32 bytes. WGSL twin: `Ray` in `shaders/types.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Ray {
    pub origin: [f32; 3],
    pub tmin: f32,
    pub dir: [f32; 3],
    pub tmax: f32,
}
const _: () = assert!(size_of::<Ray>() == 32);

impl Ray {
    /// A ray over `(tmin, tmax)`; the direction need not be normalised.
    pub fn new(origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Self {
        Self {
            origin: origin.to_array(),
            tmin,
            dir: dir.to_array(),
            tmax,
        }
    }

    /// A ray over `(0, +inf)`.
    pub fn infinite(origin: Vec3, dir: Vec3) -> Self {
        Self::new(origin, dir, 0.0, f32::INFINITY)
    }

    #[inline]
    pub fn o(&self) -> Vec3 {
        Vec3::from_array(self.origin)
    }

    #[inline]
    pub fn d(&self) -> Vec3 {
        Vec3::from_array(self.dir)
    }

    /// `origin + t * dir`.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.o() + self.d() * t
    }
}

/// The closest hit of a ray: distance `t` along the (unnormalised) direction, the primitive
/// (triangle) index in the scene's original order, and barycentrics `u`, `v` of the hit
/// (the hit point is `(1 - u - v) * v0 + u * v1 + v * v2`).
///
/// `repr(C)`, `Pod`, 16 bytes. WGSL twin: `Hit` in `shaders/types.wgsl`. A miss has
/// `prim == INVALID_PRIM` and `t == +inf`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Hit {
    pub t: f32,
    pub prim: u32,
    pub u: f32,
    pub v: f32,
}
const _: () = assert!(size_of::<Hit>() == 16);

impl Hit {
    pub const MISS: Self = Self {
        t: f32::INFINITY,
        prim: INVALID_PRIM,
        u: 0.0,
        v: 0.0,
    };

    #[inline]
    pub fn is_hit(&self) -> bool {
        self.prim != INVALID_PRIM
    }
}

impl Default for Hit {
    fn default() -> Self {
        Self::MISS
    }
}

/// Below this magnitude a coordinate is offset by a float step instead of integer ULPs.
pub const OFFSET_ORIGIN: f32 = 1.0 / 32.0;
/// The float step (times the normal component) used near the origin.
pub const OFFSET_FLOAT_SCALE: f32 = 1.0 / 65536.0;
/// ULPs per unit normal component used away from the origin.
pub const OFFSET_INT_SCALE: f32 = 256.0;

/// Offsets a ray origin `p` off the surface with geometric normal `n` (pointing to the side the
/// new ray leaves from), by a few ULPs in integer space — Wächter & Binder, "A Fast and Robust
/// Method for Avoiding Self-Intersection", *Ray Tracing Gems* (2019), ch. 6. Scale-independent:
/// works at 1e-12 and at 1e12. WGSL twin: `offset_ray_origin` in `shaders/ray_offset.wgsl`.
pub fn offset_ray_origin(p: Vec3, n: Vec3) -> Vec3 {
    const ORIGIN: f32 = 1.0 / 32.0;
    const FLOAT_SCALE: f32 = 1.0 / 65536.0;
    const INT_SCALE: f32 = 256.0;
    let of_i = [
        (INT_SCALE * n.x) as i32,
        (INT_SCALE * n.y) as i32,
        (INT_SCALE * n.z) as i32,
    ];
    let pa = p.to_array();
    let na = n.to_array();
    let mut out = [0.0f32; 3];
    for k in 0..3 {
        let off = if pa[k] < 0.0 { -of_i[k] } else { of_i[k] };
        let p_i = f32::from_bits((pa[k].to_bits() as i32).wrapping_add(off) as u32);
        out[k] = if pa[k].abs() < ORIGIN {
            pa[k] + FLOAT_SCALE * na[k]
        } else {
            p_i
        };
    }
    Vec3::from_array(out)
}
