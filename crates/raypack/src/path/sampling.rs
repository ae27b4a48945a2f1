//! The path tracer's sampler and sampling routines, operation for operation the twins of
//! `shaders/path_sampling.wgsl`.

use glam::Vec3;
use raypack_bvh::Ray;
use raypack_gpu::CameraParams;

/// Dimension (the third hash input) of the camera ray's pixel jitter.
pub const DIM_CAMERA: u32 = 0;

/// Dimension of the light sample (selection, two surface coordinates, Russian roulette) at
/// the `hit`-th surface hit (1-based).
#[inline]
pub fn dim_light(hit: u32) -> u32 {
    2 * hit - 1
}

/// Dimension of the BSDF sample (two direction coordinates) at the `hit`-th surface hit.
#[inline]
pub fn dim_bsdf(hit: u32) -> u32 {
    2 * hit
}

/// `pcg4d` of Jarzynski & Olano, "Hash Functions for GPU Rendering" (JCGT 2020): four
/// well-mixed 32-bit words from four inputs, a good sampler for (pixel, sample, dim, seed).
#[inline]
pub fn pcg4d(v: [u32; 4]) -> [u32; 4] {
    let mut v = v.map(|x| x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223));
    let mix = |v: &mut [u32; 4]| {
        v[0] = v[0].wrapping_add(v[1].wrapping_mul(v[3]));
        v[1] = v[1].wrapping_add(v[2].wrapping_mul(v[0]));
        v[2] = v[2].wrapping_add(v[0].wrapping_mul(v[1]));
        v[3] = v[3].wrapping_add(v[1].wrapping_mul(v[2]));
    };
    mix(&mut v);
    v = v.map(|x| x ^ (x >> 16));
    mix(&mut v);
    v
}

/// Four uniform numbers in [0, 1) (24 bits each, exact in `f32`) for sample `sample` of
/// pixel `pixel` in dimension `dim`.
#[inline]
pub fn sample4(pixel: u32, sample: u32, dim: u32, seed: u32) -> [f32; 4] {
    pcg4d([pixel, sample, dim, seed]).map(|h| (h >> 8) as f32 * (1.0 / 16_777_216.0))
}

/// The power heuristic with β = 2 (Veach & Guibas 1995): the weight of a sample drawn with
/// density `a` against a second technique of density `b`.
#[inline]
pub fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 { a2 / (a2 + b2) } else { 0.0 }
}

/// A point distributed uniformly (by area) on the triangle `p0`, `p0 + e1`, `p0 + e2`
/// (pbrt-v4's square-root parameterisation).
#[inline]
pub fn sample_triangle(p0: Vec3, e1: Vec3, e2: Vec3, u: f32, v: f32) -> Vec3 {
    let su = u.sqrt();
    p0 + e1 * (su * (1.0 - v)) + e2 * (su * v)
}

/// Rec. 709 luminance of linear RGB: what lights are weighed by when sampled by power.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// The camera ray through the point `(i + u, j + v)` of the image plane (pixel `(i, j)`
/// jittered by `(u, v)` in [0, 1)², a box filter; `j` counted from the camera's first row):
/// `CameraParams::ray` with `0.5` replaced by the jitter.
#[inline]
pub fn camera_ray_jittered(cam: &CameraParams, i: u32, j: u32, u: f32, v: f32) -> Ray {
    let sx = 2.0 * (i as f32 + u) / cam.width as f32 - 1.0;
    let sy = 1.0 - 2.0 * ((cam.first_row + j) as f32 + v) / cam.full_height as f32;
    let d = (Vec3::from_array(cam.forward)
        + sx * Vec3::from_array(cam.right)
        + sy * Vec3::from_array(cam.up))
    .normalize();
    Ray::new(Vec3::from_array(cam.eye), d, 0.0, f32::INFINITY)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_uniform_and_independent_of_neighbours() {
        // Mean and variance of U[0,1) and the correlation of neighbouring pixels, over 64k draws.
        let n = 1 << 16;
        let (mut s, mut s2, mut cross) = (0.0f64, 0.0f64, 0.0f64);
        for p in 0..n {
            let a = sample4(p, 3, 1, 7);
            let b = sample4(p + 1, 3, 1, 7);
            s += f64::from(a[0]);
            s2 += f64::from(a[0]).powi(2);
            cross += (f64::from(a[0]) - 0.5) * (f64::from(b[0]) - 0.5);
        }
        let n = f64::from(n);
        let mean = s / n;
        let var = s2 / n - mean * mean;
        assert!((mean - 0.5).abs() < 0.005, "mean {mean}");
        assert!((var - 1.0 / 12.0).abs() < 0.002, "variance {var}");
        assert!(
            (cross / n).abs() < 0.002,
            "neighbour covariance {}",
            cross / n
        );
    }

    #[test]
    fn power_heuristic_weights_sum_to_one() {
        for (a, b) in [(1.0, 2.0), (0.3, 0.0), (5.0, 5.0)] {
            let w = power_heuristic(a, b) + power_heuristic(b, a);
            assert!((w - 1.0).abs() < 1e-6, "{a} {b}: {w}");
        }
    }
}
