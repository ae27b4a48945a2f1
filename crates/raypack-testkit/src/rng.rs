//! [`Rng`]: the f32 test-data draws of the one generator, `raypack_scene::rng::SplitMix64`.

use glam::Vec3;
use raypack_scene::rng::SplitMix64;

/// Seeded test data from [`SplitMix64`] (Steele, Lea & Flood 2014): uniform `f32`s, points and
/// unit vectors. A seed gives the same stream on every machine.
#[derive(Clone, Debug)]
pub struct Rng(SplitMix64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(SplitMix64::new(seed))
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in `[0, 1)`, 24 random bits.
    pub fn f32(&mut self) -> f32 {
        self.0.next_f32()
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }

    /// A point uniform in the cube `[lo, hi)³`.
    pub fn vec3(&mut self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
    }

    /// A uniformly distributed unit vector (rejection from the cube `[-1, 1)³`).
    pub fn unit(&mut self) -> Vec3 {
        loop {
            let v = self.vec3(-1.0, 1.0);
            let l = v.length_squared();
            if l > 1e-4 && l <= 1.0 {
                return v / l.sqrt();
            }
        }
    }
}
