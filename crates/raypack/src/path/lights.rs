//! The lights of a path-traced scene, in one table sampled by power with a CDF: every
//! emissive triangle (an area light of its material's radiance; an emissive texture scales
//! what a sample finds, not the triangle's share), every punctual light of the scene (point,
//! spot, directional) except stand-ins for emissive geometry, and the environment map. The CPU side
//! of `shaders/path_lights.wgsl`: the same table, the same sampling and densities.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use rayon::prelude::*;
use raypack_bvh::{Ray, offset_ray_origin};
use raypack_scene::{Light, LightKind};

use raypack_scene::TextureRef;

use super::env::EnvTable;
use super::material::material_table;
use super::sampling::{luminance, sample_triangle};
use crate::render::Prepared;

/// Values of `PathLight::kind`.
pub const LIGHT_TRIANGLE: u32 = 0;
pub const LIGHT_POINT: u32 = 1;
pub const LIGHT_SPOT: u32 = 2;
pub const LIGHT_DIRECTIONAL: u32 = 3;
pub const LIGHT_ENV: u32 = 4;

/// One light. `repr(C)`, `Pod`, 80 bytes. WGSL twin: `PathLight` in
/// `shaders/path_common.wgsl`.
///
/// Triangles: vertex `p0`, edges `e1`, `e2`, radiance `emission`, `pdf` = selection
/// probability over area. Point and spot lights: position `p0`, intensity `emission`, `pdf` =
/// selection probability; spots shine along `e1` (unit), full inside `cos_inner`, none outside
/// `cos_outer`. Directional lights: direction of travel `e1` (unit), irradiance `emission`.
/// The environment map: `pdf` = selection probability, the rest unused.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PathLight {
    pub p0: [f32; 3],
    pub kind: u32,
    pub e1: [f32; 3],
    pub pdf: f32,
    pub e2: [f32; 3],
    /// The CDF up to and including this light; 1 for the last.
    pub cdf: f32,
    pub emission: [f32; 3],
    pub cos_outer: f32,
    pub cos_inner: f32,
    pub double_sided: u32,
    /// Triangles: the triangle (scene order) and its material, for emissive textures.
    pub prim: u32,
    pub material: u32,
}
const _: () = assert!(size_of::<PathLight>() == 80);

pub use super::material::PathMaterial;

/// Every light of a scene and the materials, with the sampling densities filled in.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LightTable {
    pub lights: Vec<PathLight>,
    pub materials: Vec<PathMaterial>,
    /// The texture slots the materials index ([`material_table`]).
    pub texture_slots: Vec<TextureRef>,
    /// The environment map's tables, when the scene has a map that is not black.
    pub env: Option<EnvTable>,
    /// The environment light's selection probability (0 without a map).
    pub env_select: f32,
    /// Total luminous power the CDF is normalised by (0 without lights).
    pub total_power: f64,
}

/// What the per-pass constants need of a [`LightTable`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LightInfo {
    pub light_count: u32,
    pub env_width: u32,
    pub env_height: u32,
    pub env_select: f32,
}

/// One light sample seen from a shading point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSample {
    /// Unit direction from the shading point to the light.
    pub wi: Vec3,
    /// Radiance (area lights) or irradiance at normal incidence (punctual lights) arriving.
    pub li: Vec3,
    /// Solid-angle density (area lights) or selection probability (punctual lights).
    pub pdf: f32,
    /// A punctual light: no BSDF sample can hit it, so it takes no MIS weight.
    pub delta: bool,
    /// The shadow ray (to the light, stopping short of it).
    pub shadow: Ray,
    /// The light's index in the table, and for triangles the barycentrics (of its second and
    /// third vertices) of the point sampled.
    pub light: u32,
    pub bary: [f32; 2],
}

/// The material index of triangle `i` ([`crate::gpu_render::shade_tris`] uses the same rule).
#[inline]
pub fn material_of(p: &Prepared, i: usize) -> usize {
    match &p.scene.material_ids {
        Some(ids) if !p.scene.materials.is_empty() => {
            (ids[i] as usize).min(p.scene.materials.len() - 1)
        }
        _ => 0,
    }
}

/// Power per unit area of an emitter of radiance `emission`: π · luminance, twice that when it
/// emits on both sides.
fn power_density(emission: Vec3, double_sided: bool) -> f64 {
    let sides = if double_sided { 2.0 } else { 1.0 };
    std::f64::consts::PI * f64::from(luminance(emission).max(0.0)) * sides
}

/// The power of a punctual light, weighing it against the others: a point light's 4π I, a
/// spot's cone (pbrt-v4's `SpotLight::Phi`), a directional light's irradiance over a disc as
/// wide as the scene.
fn punctual_power(l: &Light, scene_radius: f32) -> f64 {
    let lum = f64::from(luminance(l.color).max(0.0));
    let pi = std::f64::consts::PI;
    match l.kind {
        LightKind::Point => 4.0 * pi * lum,
        LightKind::Spot => {
            let (ci, co) = spot_cosines(l);
            2.0 * pi * lum * ((1.0 - f64::from(ci)) + f64::from(ci - co) / 2.0)
        }
        LightKind::Directional => pi * f64::from(scene_radius).powi(2) * lum,
    }
}

/// A spot light's (inner, outer) cone cosines, the inner one no wider than the outer.
fn spot_cosines(l: &Light) -> (f32, f32) {
    let outer = l.outer_cone.clamp(0.0, std::f32::consts::FRAC_PI_2);
    let inner = l.inner_cone.clamp(0.0, outer);
    (inner.cos(), outer.cos())
}

impl LightTable {
    /// The table of `p`'s lights: emissive triangles and punctual lights that are not
    /// [`Light::stand_in`]s.
    pub fn new(p: &Prepared) -> Self {
        let scene = &p.scene;
        let (mut materials, texture_slots) = material_table(p);
        let density: Vec<f64> = materials
            .iter()
            .map(|m| power_density(Vec3::from_array(m.emission), m.double_sided != 0))
            .collect();
        // Emissive triangles, in triangle order (found in parallel: scenes reach 100M).
        let tri_lights: Vec<(PathLight, f64)> = (0..p.tris.len())
            .into_par_iter()
            .filter_map(|i| {
                let m = material_of(p, i);
                let [v0, v1, v2] = p.tris[i];
                let area = 0.5 * f64::from((v1 - v0).cross(v2 - v0).length());
                let power = density[m] * area;
                (power > 0.0).then(|| {
                    let light = PathLight {
                        p0: v0.to_array(),
                        kind: LIGHT_TRIANGLE,
                        e1: (v1 - v0).to_array(),
                        e2: (v2 - v0).to_array(),
                        emission: materials[m].emission,
                        double_sided: materials[m].double_sided,
                        prim: i as u32,
                        material: m as u32,
                        ..Default::default()
                    };
                    (light, power)
                })
            })
            .collect();
        let radius = 0.5 * p.diagonal();
        let punctual = scene.lights.iter().filter(|l| !l.stand_in).map(|l| {
            let (cos_inner, cos_outer) = spot_cosines(l);
            let light = match l.kind {
                LightKind::Directional => PathLight {
                    kind: LIGHT_DIRECTIONAL,
                    e1: l.direction.normalize_or(Vec3::NEG_Y).to_array(),
                    ..Default::default()
                },
                LightKind::Point | LightKind::Spot => PathLight {
                    p0: l.position.to_array(),
                    kind: if l.kind == LightKind::Spot {
                        LIGHT_SPOT
                    } else {
                        LIGHT_POINT
                    },
                    e1: l.direction.normalize_or(Vec3::NEG_Y).to_array(),
                    cos_inner,
                    cos_outer,
                    ..Default::default()
                },
            };
            let light = PathLight {
                emission: l.color.to_array(),
                ..light
            };
            (light, punctual_power(l, radius))
        });
        let env = scene.environment.as_ref().and_then(EnvTable::new);
        let env_light = env.as_ref().map(|e| {
            let light = PathLight {
                kind: LIGHT_ENV,
                ..Default::default()
            };
            let r = f64::from(radius.max(f32::MIN_POSITIVE));
            (light, std::f64::consts::PI * r * r * e.integral)
        });
        let all: Vec<(PathLight, f64)> = tri_lights
            .into_iter()
            .chain(punctual)
            .chain(env_light)
            .filter(|(_, power)| *power > 0.0)
            .collect();
        let total_power: f64 = all.iter().map(|(_, w)| w).sum();
        let mut lights = Vec::with_capacity(all.len());
        let mut running = 0.0f64;
        for (mut light, power) in all {
            running += power;
            light.cdf = (running / total_power) as f32;
            light.pdf = if light.kind == LIGHT_TRIANGLE {
                (density_of(&light) / total_power) as f32
            } else {
                (power / total_power) as f32
            };
            lights.push(light);
        }
        if let Some(last) = lights.last_mut() {
            last.cdf = 1.0;
        }
        if total_power > 0.0 {
            for (m, d) in materials.iter_mut().zip(&density) {
                m.light_density = (d / total_power) as f32;
            }
        }
        let env_select = lights
            .iter()
            .find(|l| l.kind == LIGHT_ENV)
            .map_or(0.0, |l| l.pdf);
        Self {
            lights,
            materials,
            texture_slots,
            env,
            env_select,
            total_power,
        }
    }

    /// The table's sizes and the environment's selection probability.
    pub fn info(&self) -> LightInfo {
        let (env_width, env_height) = self.env.as_ref().map_or((0, 0), |e| (e.width, e.height));
        LightInfo {
            light_count: self.lights.len() as u32,
            env_width,
            env_height,
            env_select: self.env_select,
        }
    }

    /// The index of the light whose CDF interval holds `u` (binary search; `lights` is not
    /// empty).
    pub fn pick(&self, u: f32) -> usize {
        let (mut lo, mut hi) = (0usize, self.lights.len() - 1);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if u < self.lights[mid].cdf {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        lo
    }

    /// One light sample for the shading point `x` from three uniform numbers (light choice,
    /// two surface coordinates); `None` when the chosen light sends nothing towards `x`.
    pub fn sample(&self, x: Vec3, u: [f32; 3]) -> Option<LightSample> {
        if self.lights.is_empty() {
            return None;
        }
        let index = self.pick(u[0]);
        let l = &self.lights[index];
        let light = index as u32;
        let p0 = Vec3::from_array(l.p0);
        let e1 = Vec3::from_array(l.e1);
        let emission = Vec3::from_array(l.emission);
        if l.kind == LIGHT_TRIANGLE {
            let e2 = Vec3::from_array(l.e2);
            let y = sample_triangle(p0, e1, e2, u[1], u[2]);
            let su = u[1].sqrt();
            let bary = [su * (1.0 - u[2]), su * u[2]];
            let n = e1.cross(e2).normalize_or_zero();
            let to = y - x;
            let d2 = to.dot(to);
            if d2 <= 0.0 {
                return None;
            }
            let wi = to / d2.sqrt();
            let mut cos_l = -n.dot(wi);
            if l.double_sided != 0 {
                cos_l = cos_l.abs();
            }
            if cos_l <= 0.0 {
                return None;
            }
            // Both ends pushed off their surfaces: the ray stops short of the light.
            let facing = if n.dot(to) > 0.0 { -n } else { n };
            let target = offset_ray_origin(y, facing);
            return Some(LightSample {
                wi,
                li: emission,
                pdf: l.pdf * d2 / cos_l,
                delta: false,
                shadow: Ray::new(x, target - x, 0.0, 1.0),
                light,
                bary,
            });
        }
        if l.kind == LIGHT_ENV {
            let env = self.env.as_ref()?;
            let (wi, li, pdf) = env.sample([u[1], u[2]]);
            return Some(LightSample {
                wi,
                li,
                pdf: l.pdf * pdf,
                delta: false,
                shadow: Ray::new(x, wi, 0.0, f32::INFINITY),
                light,
                bary: [0.0; 2],
            });
        }
        if l.kind == LIGHT_DIRECTIONAL {
            let wi = -e1;
            return Some(LightSample {
                wi,
                li: emission,
                pdf: l.pdf,
                delta: true,
                shadow: Ray::new(x, wi, 0.0, f32::INFINITY),
                light,
                bary: [0.0; 2],
            });
        }
        let to = p0 - x;
        let d2 = to.dot(to);
        if d2 <= 0.0 {
            return None;
        }
        let wi = to / d2.sqrt();
        let falloff = if l.kind == LIGHT_SPOT {
            spot_falloff(-wi.dot(e1), l.cos_inner, l.cos_outer)
        } else {
            1.0
        };
        Some(LightSample {
            wi,
            li: emission * (falloff / d2),
            pdf: l.pdf,
            delta: true,
            shadow: Ray::new(x, to, 0.0, 1.0),
            light,
            bary: [0.0; 2],
        })
    }
}

/// glTF's `KHR_lights_punctual` spot falloff: the square of a linear ramp in the cosine from
/// the outer cone (0) to the inner one (1).
#[inline]
pub fn spot_falloff(cos_theta: f32, cos_inner: f32, cos_outer: f32) -> f32 {
    let scale = 1.0 / (cos_inner - cos_outer).max(1e-4);
    let t = ((cos_theta - cos_outer) * scale).clamp(0.0, 1.0);
    t * t
}

/// Solid-angle density with which light sampling picks the direction to a point of an
/// emissive triangle at distance `dist`, seen at cosine `cos_l` from its normal, for a
/// material of light-sampling density `light_density` (per unit area).
#[inline]
pub fn light_pdf(light_density: f32, dist: f32, cos_l: f32) -> f32 {
    if cos_l > 0.0 {
        light_density * dist * dist / cos_l
    } else {
        0.0
    }
}

/// The light-sampling density per unit area of a triangle light: its material's power
/// density (so that triangle and material agree bit for bit).
fn density_of(l: &PathLight) -> f64 {
    power_density(Vec3::from_array(l.emission), l.double_sided != 0)
}
