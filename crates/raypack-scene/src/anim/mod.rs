//! Animated glTF 2.0: node TRS channels, skinning and morph targets, sampled at any time and
//! written as world-space triangles into a [`Scene`] whose topology never changes.
//!
//! [`AnimatedScene::load`] keeps everything needed to re-pose the file: the node hierarchy with
//! its rest transforms, the triangle primitives (positions, normals, indices, morph-target
//! deltas, every `JOINTS_n`/`WEIGHTS_n` set), the skins and the animations. [`AnimatedScene::pose_at`]
//! then evaluates one animation at time `t` and overwrites the positions (and normals) of a
//! scene made by [`AnimatedScene::scene`]. Triangles keep their order from frame to frame, so a
//! BVH built over frame 0 can be refitted for every later frame (its primitive indices stay
//! valid).
//!
//! Semantics follow the glTF 2.0 specification (Khronos, 2021), §3.7 (skins), §3.11
//! (animations) and Appendix C (interpolation):
//! - LINEAR translation/scale/weights interpolate linearly; LINEAR rotation is a shortest-arc
//!   spherical linear interpolation (Shoemake, *Animating rotation with quaternion curves*,
//!   SIGGRAPH 1985); STEP holds the earlier keyframe; CUBICSPLINE is the cubic Hermite spline
//!   with in/out tangents scaled by the keyframe interval, rotations renormalised afterwards.
//! - Times before the first keyframe take the first value, after the last the last value.
//! - Skinned vertices use linear blend skinning `Σ wᵢ · world(jointᵢ) · inverseBind(jointᵢ) · p`;
//!   the skinned mesh node's own transform is ignored, as the specification requires. Normals
//!   use the inverse transpose of the blended joint matrices' 3×3 parts.
//! - Morph targets are applied before skinning: `p = base + Σ wₖ · Δpₖ` (and the same for
//!   normals when the file has normal deltas). Weights come from the animation's `weights`
//!   channel, else the node's `weights`, else the mesh's default `weights`, else zero.
//!
//! Documented normalisations of bad data (everything else that is inconsistent is a
//! [`SceneError::Malformed`], never a panic):
//! - Skin weights whose sum is not 1 are renormalised per vertex (over all influence sets).
//!   A vertex whose weights are all zero is not skinned: it follows its mesh node's world
//!   transform instead (a warning is logged once per primitive).
//! - Rotation keyframes are renormalised when read.
//!
//! Two-level structure: every [`MeshInstance`] says whether it is *rigid* (no skin and no morph
//! targets). A rigid instance's posed vertices are exactly its mesh-local positions transformed
//! by [`AnimatedScene::instance_transforms`], so a per-mesh BVH built once could be placed under
//! a top-level BVH over instances that is rebuilt each frame; only the non-rigid instances need
//! their vertices re-posed and their BVH refitted. The flat scene raypack traces is always
//! written in full.
//!
//! The file is read by `load` (the node hierarchy, skins and animations), whose meshes come
//! from `mesh` (the shared glTF primitive reader, [`crate::gltf_mesh`], plus morph targets and
//! skin influences); `sample` evaluates keyframes and `pose` morphs, skins and places the
//! vertices.

mod load;
mod mesh;
mod pose;
mod sample;

use std::path::{Path, PathBuf};

use glam::{Mat4, Quat, Vec2, Vec3};

use crate::rng::SplitMix64;
use crate::{Environment, Material, Scene, SceneError, Texture};

/// A translation, rotation and scale: a node's local transform in glTF's `T · R · S` order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trs {
    pub translation: Vec3,
    pub rotation: Quat,
    pub scale: Vec3,
}

impl Default for Trs {
    fn default() -> Self {
        Self {
            translation: Vec3::ZERO,
            rotation: Quat::IDENTITY,
            scale: Vec3::ONE,
        }
    }
}

impl Trs {
    /// The matrix `T · R · S`.
    pub fn matrix(&self) -> Mat4 {
        Mat4::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }
}

/// One node of the hierarchy as the file has it.
#[derive(Clone, Debug, PartialEq)]
pub struct AnimNode {
    pub name: Option<String>,
    /// The rest transform (animation channels replace its parts).
    pub rest: Trs,
    /// Set when the file gives a `matrix` instead of TRS. Such nodes must not be animation
    /// targets (glTF §3.7.3.2); raypack rejects channels that target them.
    pub matrix: Option<Mat4>,
    pub children: Vec<usize>,
    pub parent: Option<usize>,
    pub mesh: Option<usize>,
    pub skin: Option<usize>,
    /// The node's morph weights, overriding the mesh's defaults.
    pub weights: Option<Vec<f32>>,
}

impl AnimNode {
    fn local(&self, trs: &Trs) -> Mat4 {
        self.matrix.unwrap_or_else(|| trs.matrix())
    }
}

/// Position and normal deltas of one morph target (`None` where the target has none).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MorphTarget {
    pub positions: Option<Vec<Vec3>>,
    pub normals: Option<Vec<Vec3>>,
}

/// One triangle primitive of a mesh, in mesh-local space.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Primitive {
    pub positions: Vec<Vec3>,
    pub normals: Option<Vec<Vec3>>,
    /// `TEXCOORD_0`, when the primitive has it (texture coordinates do not animate).
    pub uvs: Option<Vec<Vec2>>,
    /// Triangles indexing `positions` (strips and fans already expanded).
    pub triangles: Vec<[u32; 3]>,
    pub targets: Vec<MorphTarget>,
    /// Skin influences per vertex: `joints[v * influences + k]`, `weights[v * influences + k]`
    /// for `k < influences`; `influences` is 4 × the number of `JOINTS_n`/`WEIGHTS_n` sets.
    /// Weights are renormalised to sum to 1 (or all zero, see the module docs).
    pub influences: usize,
    pub joints: Vec<u16>,
    pub weights: Vec<f32>,
    /// Index into the scene's materials.
    pub material: u32,
}

/// A mesh: its primitives and its default morph weights.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub name: Option<String>,
    pub primitives: Vec<Primitive>,
    pub weights: Vec<f32>,
}

/// A skin: its joint nodes and their inverse bind matrices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Skin {
    pub joints: Vec<usize>,
    pub inverse_bind: Vec<Mat4>,
    pub skeleton: Option<usize>,
}

/// How a sampler interpolates between keyframes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interpolation {
    Linear,
    Step,
    CubicSpline,
}

/// What a channel animates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TargetPath {
    Translation,
    Rotation,
    Scale,
    Weights,
}

/// Keyframes: strictly increasing `times` and `values`, `width` floats per value (3, 4, or the
/// number of morph targets); CUBICSPLINE stores `(in-tangent, value, out-tangent)` per keyframe.
#[derive(Clone, Debug, PartialEq)]
pub struct Sampler {
    pub interpolation: Interpolation,
    pub times: Vec<f32>,
    pub values: Vec<f32>,
    pub width: usize,
}

/// One animated property of one node.
#[derive(Clone, Debug, PartialEq)]
pub struct Channel {
    pub node: usize,
    pub path: TargetPath,
    pub sampler: Sampler,
}

/// An animation: its channels and its duration (the last keyframe time of any channel).
#[derive(Clone, Debug, PartialEq)]
pub struct Animation {
    pub name: Option<String>,
    pub channels: Vec<Channel>,
    pub duration: f32,
}

/// One primitive placed by one node: where its vertices and triangles sit in the posed scene
/// (for copy 0; copy `c` adds `c × vertices_per_copy` / `c × triangles_per_copy`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MeshInstance {
    pub node: usize,
    pub mesh: usize,
    pub primitive: usize,
    pub skin: Option<usize>,
    pub first_vertex: usize,
    pub vertex_count: usize,
    pub first_triangle: usize,
    pub triangle_count: usize,
    /// No skin and no morph targets: the posed vertices are the mesh-local ones times
    /// [`AnimatedScene::instance_transforms`].
    pub rigid: bool,
}

/// One copy of the whole file in a generated scene ([`AnimatedScene::copies`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// Seconds added to the animation time (wrapped into the animation's duration).
    pub phase: f32,
    /// World transform applied after the file's own transforms.
    pub transform: Mat4,
}

/// An animated glTF scene that can be posed at any time; see the module docs.
#[derive(Clone, Debug)]
pub struct AnimatedScene {
    pub name: String,
    pub source: PathBuf,
    pub nodes: Vec<AnimNode>,
    /// Nodes in an order where every parent comes before its children.
    pub order: Vec<usize>,
    pub meshes: Vec<Mesh>,
    pub skins: Vec<Skin>,
    pub animations: Vec<Animation>,
    pub instances: Vec<MeshInstance>,
    pub materials: Vec<Material>,
    /// The images the materials sample, decoded once (empty for an untextured file).
    pub textures: Vec<Texture>,
    /// The radiance of rays that leave the scene, when the caller gives an image for it (glTF
    /// has none); every [`AnimatedScene::scene`] carries it.
    pub environment: Option<Environment>,
    pub placements: Vec<Placement>,
    vertices_per_copy: usize,
    triangles_per_copy: usize,
    has_normals: bool,
}

type Result<T> = std::result::Result<T, SceneError>;

impl AnimatedScene {
    /// Load a `.gltf` or `.glb` with its buffers and the images its materials use (PNG and
    /// JPEG, decoded once; one that cannot be read is a warning and leaves its textures out).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let file = crate::gltf_file::open(path.as_ref())?;
        load::Loader { file: &file }.load()
    }

    /// `(index, name, duration in seconds)` of every animation.
    pub fn animations(&self) -> Vec<(usize, Option<String>, f32)> {
        self.animations
            .iter()
            .enumerate()
            .map(|(i, a)| (i, a.name.clone(), a.duration))
            .collect()
    }

    /// The animation named `name_or_index`, or with that index; an error lists what exists.
    pub fn select(&self, name_or_index: &str) -> Result<usize> {
        if let Some(i) = self
            .animations
            .iter()
            .position(|a| a.name.as_deref() == Some(name_or_index))
        {
            return Ok(i);
        }
        if let Ok(i) = name_or_index.parse::<usize>()
            && i < self.animations.len()
        {
            return Ok(i);
        }
        let known: Vec<String> = self
            .animations
            .iter()
            .enumerate()
            .map(|(i, a)| format!("{i} ({})", a.name.as_deref().unwrap_or("unnamed")))
            .collect();
        Err(SceneError::BadSpec {
            spec: name_or_index.into(),
            reason: if known.is_empty() {
                format!("{} has no animations", self.name)
            } else {
                format!(
                    "no such animation in {}; it has: {}",
                    self.name,
                    known.join(", ")
                )
            },
        })
    }

    /// Duration of animation `anim` (0 when out of range).
    pub fn duration(&self, anim: usize) -> f32 {
        self.animations.get(anim).map_or(0.0, |a| a.duration)
    }

    pub fn vertex_count(&self) -> usize {
        self.vertices_per_copy * self.placements.len()
    }

    pub fn triangle_count(&self) -> usize {
        self.triangles_per_copy * self.placements.len()
    }

    /// The scene in its rest pose (no animation): the topology, materials and attributes that
    /// [`pose_at`](Self::pose_at) keeps, with rest positions. `normals` is `Some` only when
    /// every primitive has normals.
    pub fn scene(&self) -> Scene {
        let mut s = Scene {
            name: self.name.clone(),
            source: vec![self.source.clone()],
            ..Scene::default()
        };
        s.indices.reserve(self.triangle_count());
        let mut ids = Vec::with_capacity(self.triangle_count());
        for c in 0..self.placements.len() {
            let vbase = c * self.vertices_per_copy;
            for inst in &self.instances {
                let prim = &self.meshes[inst.mesh].primitives[inst.primitive];
                let off = (vbase + inst.first_vertex) as u32;
                s.indices
                    .extend(prim.triangles.iter().map(|t| t.map(|i| i + off)));
                ids.extend(std::iter::repeat_n(prim.material, prim.triangles.len()));
            }
        }
        s.material_ids = Some(ids);
        s.materials = self.materials.clone();
        s.textures = self.textures.clone();
        s.environment = self.environment.clone();
        s.uvs = self.uvs();
        s.positions = vec![Vec3::ZERO; self.vertex_count()];
        if self.has_normals {
            s.normals = Some(vec![Vec3::Z; self.vertex_count()]);
        }
        self.pose_at(usize::MAX, 0.0, &mut s);
        s
    }

    /// Every vertex's `TEXCOORD_0` in the flat scene's order, `(0, 0)` for the vertices of a
    /// primitive without them; `None` when no primitive has any.
    fn uvs(&self) -> Option<Vec<Vec2>> {
        let prim = |inst: &MeshInstance| &self.meshes[inst.mesh].primitives[inst.primitive];
        if self.instances.iter().all(|i| prim(i).uvs.is_none()) {
            return None;
        }
        let mut uvs = Vec::with_capacity(self.vertex_count());
        for _ in &self.placements {
            for inst in &self.instances {
                let p = prim(inst);
                match &p.uvs {
                    Some(uv) => uvs.extend_from_slice(uv),
                    None => uvs.extend(std::iter::repeat_n(Vec2::ZERO, p.positions.len())),
                }
            }
        }
        Some(uvs)
    }

    /// A scene of `n` copies of this one on a square grid (spaced by the rest bounds), each
    /// playing the animations at its own phase, deterministic from `seed`. With brain_stem
    /// (61,666 triangles), `n = 17` gives a 1.05M-triangle animated scene.
    pub fn copies(&self, n: usize, seed: u64) -> Self {
        let n = n.max(1);
        let rest = self.scene();
        let (lo, hi) = rest.bounds().unwrap_or((Vec3::ZERO, Vec3::ONE));
        let ext = (hi - lo).max(Vec3::splat(1e-3)) * 1.2;
        let side = (n as f64).sqrt().ceil() as usize;
        let duration = self
            .animations
            .iter()
            .map(|a| a.duration)
            .fold(0.0, f32::max);
        // Seeded apart from any generator the caller seeds with `seed` itself.
        let mut rng = SplitMix64::new(seed ^ 0x9E37_79B9_7F4A_7C15);
        let mut placements = Vec::with_capacity(n * self.placements.len());
        for i in 0..n {
            let offset = Vec3::new((i % side) as f32 * ext.x, 0.0, (i / side) as f32 * ext.z);
            let phase = if i == 0 {
                0.0
            } else {
                rng.next_f32() * duration
            };
            for pl in &self.placements {
                placements.push(Placement {
                    phase: pl.phase + phase,
                    transform: Mat4::from_translation(offset) * pl.transform,
                });
            }
        }
        Self {
            name: format!("{}x{n}", self.name),
            placements,
            ..self.clone()
        }
    }
}
