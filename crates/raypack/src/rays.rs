//! Ray sets for verification and benchmarks: camera rays and incoherent random rays through
//! a scene's bounds, deterministic from a seed.

use glam::Vec3;
use raypack_bvh::Ray;

pub use raypack_scene::rng::SplitMix64;

/// A direction uniform on the unit sphere (two draws of `rng`).
pub fn unit_vector(rng: &mut SplitMix64) -> Vec3 {
    let z = 2.0 * rng.next_f32() - 1.0;
    let phi = std::f32::consts::TAU * rng.next_f32();
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// `n` rays with origins uniform in the box `(lo, hi)` and directions uniform on the sphere.
pub fn random_rays(lo: Vec3, hi: Vec3, n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            let t = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
            Ray::infinite(lo + (hi - lo) * t, unit_vector(&mut rng))
        })
        .collect()
}

/// Rays of a raw peer dump (origins and directions), with `tmin = 0`, `tmax = +inf`.
pub fn dump_rays(dump: &raypack_scene::RayDump) -> Vec<Ray> {
    dump.origins
        .iter()
        .zip(&dump.dirs)
        .map(|(&o, &d)| Ray::infinite(o, d))
        .collect()
}
