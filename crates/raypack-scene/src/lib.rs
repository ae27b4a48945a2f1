//! Scenes for raypack: Wavefront OBJ, glTF 2.0, raw peer dumps and procedural generators,
//! all flattened into one [`Scene`]: world-space triangles plus only the attributes the
//! source actually has.
//!
//! Every command that takes a scene takes a *scene spec* ([`load`]):
//! - a path to `.obj`, `.gltf` or `.glb`;
//! - `raw:DIR` — `DIR/tris.f32` (9 × f32 per triangle) and, where present,
//!   `DIR/ray_origins.f32` + `DIR/ray_dirs.f32` (3 × f32 per ray), as written by
//!   `shared/peers/scene.py`;
//! - `gen:NAME[:key=value,...]` — a procedural scene, deterministic from its seed.

use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};
use rayon::prelude::*;

pub use environment::Environment;
pub use material::{AlphaMode, Material, SurfacePoint, TextureRef};
pub use spec::{GEN_HELP, load};
pub use texture::{Texture, Wrap};

/// Everything a user can get wrong about a scene.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    /// A file could not be read.
    /// (`error` is in the message, so it is not also the `source()`: a chain printed as
    /// `a: b: c` would say it twice.)
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// A file was read but its contents are not a valid scene.
    #[error("{path}: {reason}")]
    Malformed { path: PathBuf, reason: String },
    /// The file is valid but uses something raypack does not support.
    #[error("{path}: unsupported: {reason}")]
    Unsupported { path: PathBuf, reason: String },
    /// A scene spec (`gen:...`, `raw:...`, a path) could not be understood.
    #[error("bad scene spec '{spec}': {reason}")]
    BadSpec { spec: String, reason: String },
    /// The scene has no triangles.
    #[error("{name}: the scene has no triangles")]
    Empty { name: String },
}

/// A pinhole camera in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    /// Vertical field of view in radians.
    pub yfov: f32,
    /// Width / height, when the file states one.
    pub aspect: Option<f32>,
}

/// A punctual light (glTF `KHR_lights_punctual`, or the Cornell box's ceiling light).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    pub kind: LightKind,
    /// World-space position (point and spot lights).
    pub position: Vec3,
    /// World-space direction the light shines along (directional and spot lights).
    pub direction: Vec3,
    /// Linear RGB colour times intensity.
    pub color: Vec3,
    /// Spot lights: the half-angles (radians) of the cone inside which the light is full and
    /// of the one outside which it is dark (glTF `innerConeAngle`, `outerConeAngle`).
    pub inner_cone: f32,
    pub outer_cone: f32,
    /// Stands in for emissive geometry in shadings that cannot sample emitters (the Cornell
    /// box's ceiling light); path tracing skips it, so that the light is not counted twice.
    pub stand_in: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LightKind {
    Point,
    Directional,
    Spot,
}

/// Rays that came with the scene (a raw peer dump): one origin and one direction per ray.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RayDump {
    pub origins: Vec<Vec3>,
    pub dirs: Vec<Vec3>,
    /// Image size when the dump's meta.json states it (camera rays, row-major).
    pub width: Option<u32>,
    pub height: Option<u32>,
}

/// A flattened scene: world-space vertex positions, triangles indexing them, and only the
/// attributes the source has (`None` when absent, so nothing is stored or uploaded for it).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scene {
    /// A short name for messages and reports (file stem or generator spec).
    pub name: String,
    /// The file it was loaded from, if any (outputs must never replace it).
    pub source: Vec<PathBuf>,
    pub positions: Vec<Vec3>,
    pub indices: Vec<[u32; 3]>,
    /// Per-vertex world-space normals, when the source has them.
    pub normals: Option<Vec<Vec3>>,
    /// Per-vertex texture coordinates, when the source has them, in glTF's convention
    /// (v = 0 is the top row of a texture).
    pub uvs: Option<Vec<Vec2>>,
    /// Per-triangle index into `materials`, when the source has materials.
    pub material_ids: Option<Vec<u32>>,
    pub materials: Vec<Material>,
    /// The images materials sample (empty for an untextured scene).
    pub textures: Vec<Texture>,
    /// The radiance of rays that leave the scene, when an image gives it (no file format
    /// raypack loads has one: `raypack render --env FILE` sets it).
    pub environment: Option<Environment>,
    pub cameras: Vec<Camera>,
    pub lights: Vec<Light>,
    pub rays: Option<RayDump>,
}

impl Scene {
    pub fn triangle_count(&self) -> usize {
        self.indices.len()
    }

    /// Whether anything in the scene emits light for a path tracer: a material with a
    /// non-zero emission factor that some triangle uses, a punctual light
    /// that is not a [`Light::stand_in`], or an environment map.
    pub fn has_emitters(&self) -> bool {
        let emits = |m: &Material| m.emission.max_element() > 0.0;
        let used_emitter = match &self.material_ids {
            Some(ids) if !self.materials.is_empty() => {
                let last = self.materials.len() - 1;
                let emissive: Vec<bool> = self.materials.iter().map(emits).collect();
                ids.iter().any(|&i| emissive[(i as usize).min(last)])
            }
            _ => self.materials.first().is_some_and(emits),
        };
        used_emitter
            || self.environment.is_some()
            || self
                .lights
                .iter()
                .any(|l| !l.stand_in && l.color.max_element() > 0.0)
    }

    /// The three world-space vertices of triangle `i`.
    #[inline]
    pub fn triangle(&self, i: usize) -> [Vec3; 3] {
        let [a, b, c] = self.indices[i];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// All triangles as vertex triples (what the builders and traversals consume).
    pub fn triangles(&self) -> Vec<[Vec3; 3]> {
        (0..self.indices.len()).map(|i| self.triangle(i)).collect()
    }

    /// World-space bounds `(min, max)` of all referenced vertices; `None` when empty.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        if self.indices.is_empty() {
            return None;
        }
        let mut lo = Vec3::INFINITY;
        let mut hi = Vec3::NEG_INFINITY;
        for t in &self.indices {
            for &i in t {
                let p = self.positions[i as usize];
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        Some((lo, hi))
    }

    /// The path that error messages about this scene name: its first source file, or its
    /// name (a generator spec) when it has none.
    pub fn origin(&self) -> PathBuf {
        self.source
            .first()
            .cloned()
            .unwrap_or_else(|| PathBuf::from(&self.name))
    }

    /// Rejects a scene that no consumer can use safely: no triangles ([`SceneError::Empty`]),
    /// a triangle indexing past the vertices, a NaN or infinite vertex, attribute arrays whose
    /// length differs from the vertex count, material ids past `materials`, a material naming
    /// a texture past `textures`, a texture whose texel count is not its size, a camera that
    /// is not finite, looks nowhere or has a field of view outside (0, π), a non-finite light, or
    /// a ray dump whose origin and direction counts differ or that holds a non-finite ray
    /// ([`SceneError::Malformed`], naming the source and the first bad vertex, triangle,
    /// camera, light or ray).
    ///
    /// [`load`] calls this on every scene it returns; call it again after editing a scene.
    /// Every vertex is checked, referenced or not: a NaN anywhere in the file is a bad file.
    pub fn check(&self) -> Result<(), SceneError> {
        let malformed = |reason: String| SceneError::Malformed {
            path: self.origin(),
            reason,
        };
        if self.indices.is_empty() {
            return Err(SceneError::Empty {
                name: self.origin().display().to_string(),
            });
        }
        // Positions: finite. Searched in parallel: scenes reach 100M triangles.
        if let Some(v) = par_position_first(&self.positions, |p| !p.is_finite()) {
            return Err(malformed(format!(
                "vertex {v} has a non-finite position {:?}",
                self.positions[v]
            )));
        }
        let nv = self.positions.len();
        if let Some(t) = par_position_first(&self.indices, |t| t.iter().any(|&i| i as usize >= nv))
        {
            return Err(malformed(format!(
                "triangle {t} has vertex indices {:?}, but there are only {nv} vertices",
                self.indices[t]
            )));
        }
        if let Some(n) = &self.normals
            && n.len() != nv
        {
            return Err(malformed(format!("{} normals for {nv} vertices", n.len())));
        }
        if let Some(uv) = &self.uvs
            && uv.len() != nv
        {
            return Err(malformed(format!(
                "{} texture coordinates for {nv} vertices",
                uv.len()
            )));
        }
        if let Some(ids) = &self.material_ids {
            if ids.len() != self.indices.len() {
                return Err(malformed(format!(
                    "{} material ids for {} triangles",
                    ids.len(),
                    self.indices.len()
                )));
            }
            let nm = self.materials.len();
            if let Some(t) = par_position_first(ids, |&m| m as usize >= nm) {
                return Err(malformed(format!(
                    "triangle {t} uses material {}, but there are only {nm} materials",
                    ids[t]
                )));
            }
        }
        let nt = self.textures.len();
        for m in &self.materials {
            let refs = [
                m.base_color_texture,
                m.emissive_texture,
                m.metallic_roughness_texture,
            ];
            if let Some(r) = refs
                .into_iter()
                .flatten()
                .find(|r| r.texture as usize >= nt)
            {
                return Err(malformed(format!(
                    "material '{}' uses texture {}, but there are only {nt} textures",
                    m.name, r.texture
                )));
            }
        }
        if let Some(t) = self.textures.iter().find(|t| {
            t.width == 0
                || t.height == 0
                || t.texels.len() as u64 != u64::from(t.width) * u64::from(t.height)
        }) {
            return Err(malformed(format!(
                "texture '{}' has {} texels for {}x{}",
                t.name,
                t.texels.len(),
                t.width,
                t.height
            )));
        }
        for (c, cam) in self.cameras.iter().enumerate() {
            let finite = cam.eye.is_finite() && cam.target.is_finite() && cam.up.is_finite();
            if !finite
                || cam.eye == cam.target
                || !(cam.yfov > 0.0 && cam.yfov < std::f32::consts::PI)
                || cam.aspect.is_some_and(|a| !(a > 0.0 && a.is_finite()))
            {
                return Err(malformed(format!(
                    "camera {c} is degenerate or not finite: {cam:?}"
                )));
            }
        }
        if let Some(l) = self.lights.iter().position(|l| {
            !(l.position.is_finite() && l.direction.is_finite() && l.color.is_finite())
        }) {
            return Err(malformed(format!(
                "light {l} is not finite: {:?}",
                self.lights[l]
            )));
        }
        if let Some(rays) = &self.rays {
            if rays.origins.len() != rays.dirs.len() {
                return Err(malformed(format!(
                    "{} ray origins but {} ray directions",
                    rays.origins.len(),
                    rays.dirs.len()
                )));
            }
            let bad = |v: &Vec3| !v.is_finite();
            if let Some(r) = par_position_first(&rays.origins, bad)
                .into_iter()
                .chain(par_position_first(&rays.dirs, bad))
                .min()
            {
                return Err(malformed(format!(
                    "ray {r} is not finite: origin {:?}, direction {:?}",
                    rays.origins[r], rays.dirs[r]
                )));
            }
        }
        Ok(())
    }
}

/// The whole file at `path`; a failure is [`SceneError::Io`] naming it.
pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, SceneError> {
    std::fs::read(path).map_err(|error| SceneError::Io {
        path: path.to_path_buf(),
        error,
    })
}

/// The first index where `bad` holds, searched in parallel over blocks (a per-element
/// parallel search costs more in scheduling than the test itself).
fn par_position_first<T: Sync>(v: &[T], bad: impl Fn(&T) -> bool + Sync) -> Option<usize> {
    const BLOCK: usize = 1 << 16;
    let block = v.par_chunks(BLOCK).position_first(|c| c.iter().any(&bad))?;
    let start = block * BLOCK;
    v[start..].iter().position(&bad).map(|i| start + i)
}

pub mod anim;
pub mod environment;
pub use anim::AnimatedScene;
pub mod generate;
pub mod gltf_file;
pub mod gltf_instances;
pub mod gltf_load;
pub mod gltf_material;
pub mod gltf_mesh;
pub mod instances_gen;
pub mod material;
pub mod obj;
pub mod raw;
pub mod rng;
pub mod spec;
pub mod texture;
