//! The image environment as a light: radiance looked up per texel (piecewise constant over
//! the equirectangular map), sampled in proportion to luminance × sin θ through a marginal
//! CDF over rows and a conditional CDF per row (pbrt's `PiecewiseConstant2D`), so that bright
//! regions (the sun) are found by next-event estimation. The CPU side of the env functions in
//! `shaders/path_env.wgsl`, which reads [`EnvTable::data`].

use std::f32::consts::PI;

use glam::{Vec2, Vec3};
use raypack_scene::Environment;

use super::sampling::luminance;

/// The sampling tables of an environment map.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EnvTable {
    pub width: u32,
    pub height: u32,
    /// Per texel: radiance (RGB) and its density over the unit (u, v) square, 4 floats each;
    /// then the marginal CDF over rows (`height` floats, the last 1), then per row its
    /// conditional CDF (`width` floats each, the last 1). The shader's `env_data`.
    pub data: Vec<f32>,
    /// ∫ luminance dω over the sphere: the light's power is π r² times this.
    pub integral: f64,
}

impl EnvTable {
    /// The tables of `env`; `None` when it is black everywhere (nothing to sample).
    pub fn new(env: &Environment) -> Option<Self> {
        let (w, h) = (env.width as usize, env.height as usize);
        let mut weights = vec![0.0f64; w * h];
        for j in 0..h {
            let sin_t = (PI * (j as f32 + 0.5) / h as f32).sin();
            for i in 0..w {
                let l = luminance(Vec3::from_array(env.texels[j * w + i])).max(0.0);
                weights[j * w + i] = f64::from(l) * f64::from(sin_t);
            }
        }
        let total: f64 = weights.iter().sum();
        if !(total > 0.0) {
            return None;
        }
        let mut data = Vec::with_capacity(4 * w * h + h + w * h);
        for (k, t) in env.texels.iter().enumerate() {
            data.extend_from_slice(t);
            data.push((weights[k] / total * (w * h) as f64) as f32);
        }
        let mut running = 0.0f64;
        for j in 0..h {
            running += weights[j * w..(j + 1) * w].iter().sum::<f64>();
            data.push(if j + 1 == h {
                1.0
            } else {
                (running / total) as f32
            });
        }
        for j in 0..h {
            let row = &weights[j * w..(j + 1) * w];
            let row_total: f64 = row.iter().sum();
            let mut running = 0.0f64;
            for (i, x) in row.iter().enumerate() {
                running += x;
                let c = if i + 1 == w || row_total <= 0.0 {
                    if i + 1 == w { 1.0 } else { 0.0 }
                } else {
                    (running / row_total) as f32
                };
                data.push(c);
            }
        }
        let texel_solid = 2.0 * std::f64::consts::PI * std::f64::consts::PI / (w * h) as f64;
        Some(Self {
            width: env.width,
            height: env.height,
            data,
            integral: total * texel_solid,
        })
    }

    fn marginal(&self) -> &[f32] {
        let n = (4 * self.width * self.height) as usize;
        &self.data[n..n + self.height as usize]
    }

    fn conditional(&self, row: u32) -> &[f32] {
        let n = (4 * self.width * self.height + self.height + row * self.width) as usize;
        &self.data[n..n + self.width as usize]
    }

    /// Radiance and density over (u, v) of the texel holding `uv`.
    fn texel(&self, uv: Vec2) -> (Vec3, f32) {
        let clamp = |x: f32, n: u32| ((x * n as f32).max(0.0) as u32).min(n - 1);
        let (i, j) = (clamp(uv.x, self.width), clamp(uv.y, self.height));
        let k = (4 * (j * self.width + i)) as usize;
        let d = &self.data[k..k + 4];
        (Vec3::new(d[0], d[1], d[2]), d[3])
    }

    /// The radiance arriving along the unit direction `-d` (a ray travelling along `d`).
    pub fn radiance(&self, d: Vec3) -> Vec3 {
        self.texel(Environment::uv(d)).0
    }

    /// The solid-angle density with which [`EnvTable::sample`] picks `d`.
    pub fn pdf(&self, d: Vec3) -> f32 {
        let uv = Environment::uv(d);
        let sin_t = (PI * uv.y).sin();
        if sin_t <= 0.0 {
            return 0.0;
        }
        self.texel(uv).1 / (2.0 * PI * PI * sin_t)
    }

    /// A direction from two uniform numbers, with its radiance and solid-angle density.
    pub fn sample(&self, u: [f32; 2]) -> (Vec3, Vec3, f32) {
        let (row, fv) = pick(self.marginal(), u[0]);
        let (col, fu) = pick(self.conditional(row), u[1]);
        let uv = Vec2::new(
            (col as f32 + fu) / self.width as f32,
            (row as f32 + fv) / self.height as f32,
        );
        let d = Environment::direction(uv);
        (d, self.radiance(d), self.pdf(d))
    }
}

/// The index of the CDF interval holding `u` and `u`'s position inside it, in [0, 1).
fn pick(cdf: &[f32], u: f32) -> (u32, f32) {
    let (mut lo, mut hi) = (0usize, cdf.len() - 1);
    while lo < hi {
        let mid = (lo + hi) / 2;
        if u < cdf[mid] {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    let below = if lo == 0 { 0.0 } else { cdf[lo - 1] };
    let width = cdf[lo] - below;
    let f = if width > 0.0 {
        ((u - below) / width).clamp(0.0, 0.99999994)
    } else {
        0.5
    };
    (lo as u32, f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_density_integrates_to_one_and_follows_the_radiance() {
        // A dark map with one bright texel: half the samples or more land on it.
        let mut env = Environment::constant(16, 8, Vec3::splat(0.1));
        env.texels[3 * 16 + 5] = [50.0; 3];
        let t = EnvTable::new(&env).expect("not black");
        let n = 1 << 16;
        let mut bright = 0;
        let mut inv_pdf = 0.0f64;
        for k in 0..n {
            let u = super::super::sampling::sample4(k, 0, 0, 1);
            let (d, l, pdf) = t.sample([u[0], u[1]]);
            assert!(pdf > 0.0 && (pdf - t.pdf(d)).abs() <= 1e-3 * pdf);
            if l.x > 1.0 {
                bright += 1;
            }
            inv_pdf += 1.0 / f64::from(pdf);
        }
        assert!(bright > n / 2, "{bright} of {n} on the bright texel");
        // E[1 / pdf] = the sphere's solid angle.
        let sphere = inv_pdf / f64::from(n);
        assert!(
            (sphere - 4.0 * std::f64::consts::PI).abs() < 0.05 * 4.0 * std::f64::consts::PI,
            "{sphere}"
        );
    }
}
