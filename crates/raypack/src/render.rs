//! The CPU reference renderer, in wavefront form (primary rays → hits → shading rays →
//! occlusion → colour) so that the GPU renderer can mirror it stage for stage.
//!
//! Shading (identical on both backends):
//! - `eyelight`: `albedo · |N·V|`;
//! - `lambert`: one point light (the scene's first punctual light, else a light above and to
//!   the right of the eye), `albedo · light · (AMBIENT + (1 − AMBIENT) · max(0, N·L) · visible)`,
//!   with `visible` from an any-hit shadow ray; no distance falloff (lights are normalised so
//!   their brightest channel is 1);
//! - `ao`: ambient occlusion, `albedo · unoccluded fraction` of N cosine-distributed rays of
//!   length [`AO_RADIUS`] × the scene's bounding-box diagonal.
//!
//! Secondary rays start at the hit point pushed off the surface by the integer-ULP method of
//! Wächter & Binder ([`raypack_bvh::offset_ray_origin`]).

use std::time::Instant;

use glam::Vec3;
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::traverse::{AnyHit, TraceOptions, intersect};
use raypack_bvh::{Bvh, Hit, Ray, offset_ray_origin};
use raypack_scene::{LightKind, Scene};

use crate::Error;
use crate::camera::{CameraOverrides, PinholeCamera};
use crate::output::Image;

/// Ambient term of Lambert shading, so that shadowed surfaces stay visible.
pub const AMBIENT: f32 = 0.1;
/// Ambient-occlusion ray length, in bounding-box diagonals.
pub const AO_RADIUS: f32 = 0.1;
/// Colour of pixels whose primary ray misses.
pub const BACKGROUND: [f32; 3] = [0.05, 0.05, 0.06];
/// Albedo of triangles without a material.
pub const DEFAULT_ALBEDO: f32 = 0.8;

/// How pixels are shaded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Shading {
    #[default]
    EyeLight,
    Lambert,
    Ao,
    /// Path tracing ([`crate::path`]): area and punctual lights, soft shadows, interreflection.
    Path,
}

impl std::str::FromStr for Shading {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        match s {
            "eyelight" => Ok(Self::EyeLight),
            "lambert" => Ok(Self::Lambert),
            "ao" => Ok(Self::Ao),
            "path" => Ok(Self::Path),
            _ => Err(Error::InvalidOption(format!(
                "unknown shading '{s}': use eyelight, lambert, ao or path"
            ))),
        }
    }
}

/// Everything that decides what a frame looks like.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    pub width: u32,
    pub height: u32,
    pub shading: Shading,
    /// Ambient-occlusion rays per pixel (with [`Shading::Ao`]).
    pub ao_samples: u32,
    pub camera: CameraOverrides,
    pub trace: TraceOptions,
    /// Samples, bounces, seed and environment (with [`Shading::Path`]).
    pub path: crate::path::PathOptions,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            width: 1024,
            height: 1024,
            shading: Shading::EyeLight,
            ao_samples: 8,
            camera: CameraOverrides::default(),
            trace: TraceOptions::default(),
            path: crate::path::PathOptions::default(),
        }
    }
}

impl RenderOptions {
    /// Rejects options no renderer can draw: an empty image, or AO with no samples.
    pub fn check(&self) -> Result<(), Error> {
        if self.width == 0 || self.height == 0 {
            return Err(Error::InvalidOption(
                "image size must be at least 1x1".into(),
            ));
        }
        if self.shading == Shading::Ao && self.ao_samples == 0 {
            return Err(Error::InvalidOption(
                "ambient occlusion needs at least 1 sample per pixel".into(),
            ));
        }
        Ok(())
    }
}

/// A scene with its triangles gathered and its BVH built: what every backend traces.
#[derive(Clone, Debug)]
pub struct Prepared {
    pub scene: Scene,
    pub tris: Vec<[Vec3; 3]>,
    pub bvh: Bvh,
    pub build_ms: f64,
}

impl Prepared {
    pub fn new(scene: Scene, config: &BuildConfig) -> Self {
        let tris = scene.triangles();
        let t0 = Instant::now();
        let bvh = build_triangles(&tris, config);
        let build_ms = t0.elapsed().as_secs_f64() * 1e3;
        log::info!(
            "{}: built BVH over {} triangles in {build_ms:.1} ms ({} nodes)",
            scene.name,
            tris.len(),
            bvh.nodes.len()
        );
        Self {
            scene,
            tris,
            bvh,
            build_ms,
        }
    }

    /// Bounding-box diagonal of the scene (1 for an empty one).
    pub fn diagonal(&self) -> f32 {
        self.bounds().map_or(1.0, |(lo, hi)| (hi - lo).length())
    }

    /// The scene's bounds, from the BVH's root box (O(1); refit and rebuild keep it current),
    /// or from the vertices when the tree is empty. Per-frame code uses this instead of
    /// [`Scene::bounds`], which walks every triangle.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        match self.bvh.nodes.first() {
            Some(root) if root.min.iter().zip(&root.max).all(|(a, b)| a <= b) => {
                Some((Vec3::from(root.min), Vec3::from(root.max)))
            }
            _ => self.scene.bounds(),
        }
    }
}

/// The light used by Lambert shading: a position (or, for directional lights, a far point
/// along the reverse direction) and a colour normalised to a brightest channel of 1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadingLight {
    pub position: Vec3,
    pub directional: bool,
    pub color: Vec3,
}

impl ShadingLight {
    pub fn for_scene(p: &Prepared, cam: &PinholeCamera) -> Self {
        let diag = p.diagonal();
        match p.scene.lights.first() {
            Some(l) => {
                let m = l.color.max_element();
                let color = if m > 0.0 { l.color / m } else { Vec3::ONE };
                match l.kind {
                    LightKind::Directional => Self {
                        position: -l.direction.normalize_or(Vec3::NEG_Y),
                        directional: true,
                        color,
                    },
                    LightKind::Point | LightKind::Spot => Self {
                        position: l.position,
                        directional: false,
                        color,
                    },
                }
            }
            None => Self {
                position: cam.eye + (cam.up + cam.right * 0.5) * (0.5 * diag),
                directional: false,
                color: Vec3::ONE,
            },
        }
    }
}

/// Per-hit surface data for shading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Surface {
    pub position: Vec3,
    /// Geometric normal, facing the incoming ray.
    pub ng: Vec3,
    /// Shading normal (interpolated vertex normal when the scene has them), facing the ray.
    pub ns: Vec3,
    pub albedo: Vec3,
    pub emission: Vec3,
}

/// The surface at a hit: position, normals facing the ray, material.
pub fn surface(p: &Prepared, ray: &Ray, hit: &Hit) -> Surface {
    let prim = hit.prim as usize;
    let [v0, v1, v2] = p.tris[prim];
    let d = ray.d();
    let mut ng = (v1 - v0).cross(v2 - v0).normalize_or_zero();
    if ng.dot(d) > 0.0 {
        ng = -ng;
    }
    let mut ns = ng;
    if let Some(normals) = &p.scene.normals {
        let [a, b, c] = p.scene.indices[prim];
        let w = 1.0 - hit.u - hit.v;
        let n = normals[a as usize] * w + normals[b as usize] * hit.u + normals[c as usize] * hit.v;
        let n = n.normalize_or_zero();
        if n != Vec3::ZERO {
            ns = if n.dot(d) > 0.0 { -n } else { n };
        }
    }
    let (albedo, emission) = match (&p.scene.material_ids, p.scene.materials.is_empty()) {
        (Some(ids), false) => {
            let m = &p.scene.materials[(ids[prim] as usize).min(p.scene.materials.len() - 1)];
            (m.base_color, m.emission)
        }
        _ => (Vec3::splat(DEFAULT_ALBEDO), Vec3::ZERO),
    };
    // Pushed off along the geometric normal on the side the ray came from.
    let position = offset_ray_origin(ray.at(hit.t), ng);
    Surface {
        position,
        ng,
        ns,
        albedo,
        emission,
    }
}

/// A deterministic hash of (pixel, sample) to two uniform numbers in [0, 1): PCG-style
/// integer hashing, identical to `hash2` in the WGSL shading kernel.
#[inline]
pub fn hash2(pixel: u32, sample: u32) -> (f32, f32) {
    let pcg = |v: u32| {
        let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
        let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
        (word >> 22) ^ word
    };
    let a = pcg(pixel ^ pcg(sample));
    let b = pcg(a);
    (
        (a >> 8) as f32 / 16_777_216.0,
        (b >> 8) as f32 / 16_777_216.0,
    )
}

/// Two unit vectors completing `n` (unit) to an orthonormal basis: Duff et al., "Building an
/// Orthonormal Basis, Revisited" (JCGT 2017). Identical to `orthonormal_pair` in WGSL.
#[inline]
pub fn orthonormal_pair(n: Vec3) -> (Vec3, Vec3) {
    let sign = if n.z >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

/// A cosine-distributed direction around `n` from two uniform numbers.
#[inline]
pub fn cosine_direction(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    let (t, b) = orthonormal_pair(n);
    let r = u1.sqrt();
    let phi = std::f32::consts::TAU * u2;
    let d = t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt();
    let len = d.length();
    if len > 0.0 { d / len } else { n }
}

/// Renders one frame on the CPU (all cores).
pub fn render_cpu(p: &Prepared, opts: &RenderOptions) -> Result<Image, Error> {
    render_cpu_rows(p, opts, 0..opts.height)
}

/// Renders image rows `rows` of the frame `opts` describes, on the CPU: an image of
/// `rows.len()` rows equal to those rows of [`render_cpu`]'s (same rays, same per-pixel
/// seeds; see [`crate::tile`]).
pub fn render_cpu_rows(
    p: &Prepared,
    opts: &RenderOptions,
    rows: std::ops::Range<u32>,
) -> Result<Image, Error> {
    opts.check()?;
    crate::tile::check_rows(&rows, opts.height)?;
    if opts.shading == Shading::Path {
        return crate::path::cpu::render_rows(p, opts, rows, &|_, _| {});
    }
    let cam = PinholeCamera::for_prepared(p, &opts.camera);
    let camera = cam
        .params(opts.width, opts.height)
        .band(rows.start, rows.len() as u32);
    let rays = camera.rays();
    let first_pixel = rows.start * opts.width;
    let hits = intersect(&p.bvh, &p.tris, &rays, &opts.trace);
    let mut image = Image::new(opts.width, camera.height);
    let surfaces: Vec<Option<Surface>> = rays
        .iter()
        .zip(&hits)
        .map(|(r, h)| h.is_hit().then(|| surface(p, r, h)))
        .collect();

    // Secondary rays: one shadow ray, or `ao_samples` AO rays, per hit pixel.
    // (Path tracing returned above.)
    let per_pixel = match opts.shading {
        Shading::EyeLight | Shading::Path => 0,
        Shading::Lambert => 1,
        Shading::Ao => opts.ao_samples as usize,
    };
    let light = ShadingLight::for_scene(p, &cam);
    let ao_len = AO_RADIUS * p.diagonal();
    let mut secondary = Vec::new();
    for (pix, s) in surfaces.iter().enumerate() {
        let Some(s) = s else { continue };
        for k in 0..per_pixel {
            secondary.push(match opts.shading {
                Shading::Lambert => shadow_ray(s, &light),
                _ => {
                    let (u1, u2) = hash2(first_pixel + pix as u32, k as u32);
                    Ray::new(s.position, cosine_direction(s.ns, u1, u2), 0.0, ao_len)
                }
            });
        }
    }
    let blocked = if secondary.is_empty() {
        Vec::new()
    } else {
        intersect(&p.bvh, &p.tris, &secondary, &AnyHit(opts.trace))
    };

    let mut next = 0;
    for (pix, (s, (ray, hit))) in surfaces.iter().zip(rays.iter().zip(&hits)).enumerate() {
        let Some(s) = s else {
            image.color[pix] = BACKGROUND;
            continue;
        };
        let vis = &blocked[next..next + per_pixel];
        next += per_pixel;
        let c = match opts.shading {
            Shading::EyeLight | Shading::Path => s.albedo * s.ns.dot(-ray.d().normalize()).abs(),
            Shading::Lambert => {
                let l = light_dir(s, &light);
                let lit = if vis[0] { 0.0 } else { s.ns.dot(l).max(0.0) };
                s.albedo * light.color * (AMBIENT + (1.0 - AMBIENT) * lit)
            }
            Shading::Ao => {
                let open = vis.iter().filter(|&&b| !b).count() as f32;
                s.albedo * (open / per_pixel as f32)
            }
        } + s.emission;
        image.color[pix] = c.to_array();
        image.depth[pix] = hit.t * ray.d().length();
        image.normal[pix] = s.ns.to_array();
    }
    Ok(image)
}

/// Unit direction from the surface to the light.
#[inline]
pub fn light_dir(s: &Surface, light: &ShadingLight) -> Vec3 {
    if light.directional {
        light.position
    } else {
        (light.position - s.position).normalize_or_zero()
    }
}

/// The shadow ray from a surface to the light: for a point light the direction is the full
/// vector to the light and `tmax = 1`, so that nothing behind the light counts.
#[inline]
pub fn shadow_ray(s: &Surface, light: &ShadingLight) -> Ray {
    if light.directional {
        Ray::new(s.position, light.position, 0.0, f32::INFINITY)
    } else {
        Ray::new(s.position, light.position - s.position, 0.0, 1.0)
    }
}
