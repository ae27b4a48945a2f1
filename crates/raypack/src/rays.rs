//! Ray sets for verification and benchmarks: camera rays and incoherent random rays through
//! a scene's bounds, deterministic from a seed.

use glam::Vec3;
use raypack_bvh::Ray;

/// SplitMix64 (Steele, Lea & Flood 2014): a tiny, fast, seedable generator.
#[derive(Clone, Debug)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// A direction uniform on the unit sphere.
    pub fn unit_vector(&mut self) -> Vec3 {
        let z = 2.0 * self.next_f32() - 1.0;
        let phi = std::f32::consts::TAU * self.next_f32();
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    }
}

/// `n` rays with origins uniform in the box `(lo, hi)` and directions uniform on the sphere.
pub fn random_rays(lo: Vec3, hi: Vec3, n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = SplitMix64(seed);
    (0..n)
        .map(|_| {
            let t = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
            Ray::infinite(lo + (hi - lo) * t, rng.unit_vector())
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
