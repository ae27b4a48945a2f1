//! The glTF 2.0 metallic-roughness BSDF (glTF spec, Appendix B): a Lambertian diffuse base
//! under a GGX specular layer for dielectrics (Fresnel-weighted by Schlick with F0 = 0.04,
//! scaled by the material's specular weight), and the GGX lobe tinted by the base colour for
//! metals, mixed by `metallic`. The GGX term is Trowbridge–Reitz D with the height-correlated
//! Smith visibility (Heitz 2014), α = roughness². Sampled by one-sample MIS over the two
//! lobes: cosine-weighted hemisphere for the diffuse lobe, D(h)·cos θh half-vectors for the
//! specular one; the density is the mixture's. Operation for operation the twin of
//! `shaders/path_bsdf.wgsl`.
//!
//! A material with metallic 0 and specular 0 (OBJ, generated scenes) is exactly Lambertian
//! and samples exactly as before: the specular lobe gets probability 0.

use std::f32::consts::{FRAC_1_PI, PI};

use glam::Vec3;

use super::sampling::luminance;
use crate::render::cosine_direction;

/// The smallest GGX α: below it the lobe's density overflows f32 on near-mirror directions.
pub const MIN_ALPHA: f32 = 1e-3;

/// A surface point's BSDF parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bsdf {
    pub base_color: Vec3,
    pub metallic: f32,
    pub roughness: f32,
    pub specular: f32,
}

/// Schlick's weight `(1 − c)⁵`.
#[inline]
pub fn schlick_weight(c: f32) -> f32 {
    let m = (1.0 - c).clamp(0.0, 1.0);
    let m2 = m * m;
    m2 * m2 * m
}

/// GGX α of a roughness.
#[inline]
pub fn alpha_of(roughness: f32) -> f32 {
    (roughness * roughness).max(MIN_ALPHA)
}

/// Trowbridge–Reitz (GGX) normal distribution.
#[inline]
pub fn ggx_d(n_h: f32, a2: f32) -> f32 {
    let t = n_h * n_h * (a2 - 1.0) + 1.0;
    a2 / (PI * t * t)
}

/// Height-correlated Smith visibility, with the 1 / (4 n·l n·v) of the microfacet BRDF
/// folded in (glTF's `V_GGX`).
#[inline]
pub fn ggx_v(n_l: f32, n_v: f32, a2: f32) -> f32 {
    let gl = n_v * (n_l * n_l * (1.0 - a2) + a2).sqrt();
    let gv = n_l * (n_v * n_v * (1.0 - a2) + a2).sqrt();
    let s = gl + gv;
    if s > 0.0 { 0.5 / s } else { 0.0 }
}

impl Bsdf {
    /// The probability of sampling the specular lobe, seen at cosine `n_v` from the normal:
    /// the lobes' Fresnel weights (Schlick at `n_v`), as luminances. 0 for a Lambertian
    /// material.
    #[inline]
    pub fn specular_probability(&self, n_v: f32) -> f32 {
        let fw = schlick_weight(n_v);
        let dielectric_f = self.specular * (0.04 + 0.96 * fw);
        let metal_f = luminance(self.base_color) * (1.0 - fw) + fw;
        let w_spec = (1.0 - self.metallic) * dielectric_f + self.metallic * metal_f;
        let w_diff = (1.0 - self.metallic) * luminance(self.base_color) * (1.0 - dielectric_f);
        if w_spec > 0.0 {
            w_spec / (w_spec + w_diff)
        } else {
            0.0
        }
    }

    /// `f(wo, wi)` about the normal `n` (all unit; `wo` towards the viewer): what a ray
    /// arriving along `-wi` sends towards `wo` per unit of cosine-weighted irradiance.
    pub fn eval(&self, n: Vec3, wo: Vec3, wi: Vec3) -> Vec3 {
        let n_l = n.dot(wi);
        let n_v = n.dot(wo).max(1e-4);
        if n_l <= 0.0 {
            return Vec3::ZERO;
        }
        let diffuse = self.base_color * FRAC_1_PI;
        let h = (wo + wi).normalize_or_zero();
        let v_h = wo.dot(h).max(0.0);
        let fw = schlick_weight(v_h);
        let dielectric_f = self.specular * (0.04 + 0.96 * fw);
        let mut spec = 0.0;
        if self.specular > 0.0 || self.metallic > 0.0 {
            let a = alpha_of(self.roughness);
            let a2 = a * a;
            spec = ggx_v(n_l, n_v, a2) * ggx_d(n.dot(h).max(0.0), a2);
        }
        let dielectric = diffuse * (1.0 - dielectric_f) + Vec3::splat(spec * dielectric_f);
        let metal = (self.base_color + (Vec3::ONE - self.base_color) * fw) * spec;
        dielectric * (1.0 - self.metallic) + metal * self.metallic
    }

    /// The solid-angle density with which [`Bsdf::sample`] picks `wi`.
    pub fn pdf(&self, n: Vec3, wo: Vec3, wi: Vec3) -> f32 {
        let n_l = n.dot(wi);
        if n_l <= 0.0 {
            return 0.0;
        }
        let n_v = n.dot(wo).max(1e-4);
        let ps = self.specular_probability(n_v);
        let mut pdf = (1.0 - ps) * n_l * FRAC_1_PI;
        if ps > 0.0 {
            let h = (wo + wi).normalize_or_zero();
            let v_h = wo.dot(h);
            if v_h > 0.0 {
                let a = alpha_of(self.roughness);
                let n_h = n.dot(h).max(0.0);
                pdf += ps * ggx_d(n_h, a * a) * n_h / (4.0 * v_h);
            }
        }
        pdf
    }

    /// A direction from three uniform numbers: `u[2]` picks the lobe, `u[0]`, `u[1]` the
    /// direction (about `n`, possibly below the surface, which the caller rejects).
    pub fn sample(&self, n: Vec3, wo: Vec3, u: [f32; 3]) -> Vec3 {
        let ps = self.specular_probability(n.dot(wo).max(1e-4));
        if u[2] >= ps {
            return cosine_direction(n, u[0], u[1]);
        }
        let a = alpha_of(self.roughness);
        let cos_h = ((1.0 - u[0]) / (1.0 + (a * a - 1.0) * u[0]))
            .max(0.0)
            .sqrt();
        let h = lobe_direction(n, cos_h, 2.0 * PI * u[1]);
        2.0 * wo.dot(h) * h - wo
    }
}

/// The unit direction at polar cosine `cos_t` and azimuth `phi` about `n`, in
/// `crate::render`'s orthonormal frame of `n`.
#[inline]
pub fn lobe_direction(n: Vec3, cos_t: f32, phi: f32) -> Vec3 {
    let (t, b) = crate::render::orthonormal_pair(n);
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    (t * (sin_t * phi.cos()) + b * (sin_t * phi.sin()) + n * cos_t).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫ f cos over the hemisphere by a midpoint rule in (cos θ, φ), for `wo` at `cos_o`.
    fn albedo_quadrature(b: &Bsdf, cos_o: f32) -> Vec3 {
        let n = Vec3::Z;
        let wo = Vec3::new((1.0 - cos_o * cos_o).sqrt(), 0.0, cos_o);
        let (nt, np) = (512, 256);
        let mut sum = Vec3::ZERO;
        for i in 0..nt {
            let c = (i as f32 + 0.5) / nt as f32;
            for j in 0..np {
                let phi = 2.0 * PI * (j as f32 + 0.5) / np as f32;
                let s = (1.0 - c * c).sqrt();
                let wi = Vec3::new(s * phi.cos(), s * phi.sin(), c);
                sum += b.eval(n, wo, wi) * c;
            }
        }
        sum * (2.0 * PI / (nt * np) as f32)
    }

    #[test]
    fn a_lambertian_material_is_lambert() {
        let b = Bsdf {
            base_color: Vec3::splat(0.5),
            metallic: 0.0,
            roughness: 1.0,
            specular: 0.0,
        };
        let f = b.eval(Vec3::Z, Vec3::new(0.6, 0.0, 0.8), Vec3::new(0.0, 0.6, 0.8));
        assert!((f - Vec3::splat(0.5 * FRAC_1_PI)).abs().max_element() < 1e-7);
        assert_eq!(b.specular_probability(0.3), 0.0);
        let a = albedo_quadrature(&b, 0.7);
        assert!((a.x - 0.5).abs() < 1e-3, "{a}");
    }

    #[test]
    fn sampling_weights_average_to_the_albedo() {
        // E[f cos / pdf] over the sampler equals the quadrature's albedo: the density is the
        // sampler's. Rough and shiny, dielectric and metal.
        for (metallic, roughness) in [(0.0, 1.0), (0.0, 0.3), (1.0, 0.5), (0.5, 0.2)] {
            let b = Bsdf {
                base_color: Vec3::new(0.9, 0.6, 0.3),
                metallic,
                roughness,
                specular: 1.0,
            };
            let n = Vec3::Z;
            let cos_o = 0.6f32;
            let wo = Vec3::new((1.0 - cos_o * cos_o).sqrt(), 0.0, cos_o);
            let m = 1 << 18;
            let mut sum = Vec3::ZERO;
            for k in 0..m {
                let u = super::super::sampling::sample4(k, 1, 2, 3);
                let wi = b.sample(n, wo, [u[0], u[1], u[2]]);
                let pdf = b.pdf(n, wo, wi);
                if wi.z > 0.0 && pdf > 0.0 {
                    sum += b.eval(n, wo, wi) * wi.z / pdf;
                }
            }
            let mc = sum / m as f32;
            let q = albedo_quadrature(&b, cos_o);
            assert!(
                (mc - q).abs().max_element() < 0.01,
                "metallic {metallic} roughness {roughness}: sampled {mc}, quadrature {q}"
            );
            assert!(q.max_element() <= 1.0, "{q}");
        }
    }
}
