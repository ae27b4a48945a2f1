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
//! their vertices re-posed and their BVH refitted. (raypack does not build that two-level tree
//! yet; the flat scene is always written in full.)

use std::path::{Path, PathBuf};

use glam::{Mat3, Mat4, Quat, Vec3};
use gltf::accessor::{DataType, Dimensions};
use rayon::prelude::*;

use crate::{Material, Scene, SceneError};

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
    pub placements: Vec<Placement>,
    vertices_per_copy: usize,
    triangles_per_copy: usize,
    has_normals: bool,
}

/// Per-node state at one time: local TRS and morph-weight overrides.
struct NodeState {
    world: Vec<Mat4>,
    weights: Vec<Option<Vec<f32>>>,
}

type Result<T> = std::result::Result<T, SceneError>;

impl AnimatedScene {
    /// Load a `.gltf` or `.glb` with its buffers (images are not decoded).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bad = |reason: String| SceneError::Malformed {
            path: path.to_path_buf(),
            reason,
        };
        let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        if let Some(reason) = crate::gltf_load::gltf_precheck(&bytes) {
            return Err(bad(reason));
        }
        let gltf = gltf::Gltf::from_slice(&bytes).map_err(|e| bad(format!("glTF: {e}")))?;
        let base = path.parent().unwrap_or(Path::new("."));
        let buffers = gltf::import_buffers(&gltf.document, Some(base), gltf.blob.clone())
            .map_err(|e| bad(format!("buffers: {e}")))?;
        let name = path
            .file_stem()
            .map_or_else(|| "gltf".into(), |s| s.to_string_lossy().into());
        Loader {
            doc: &gltf.document,
            buffers: &buffers,
            path,
        }
        .load(name)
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
        s.positions = vec![Vec3::ZERO; self.vertex_count()];
        if self.has_normals {
            s.normals = Some(vec![Vec3::Z; self.vertex_count()]);
        }
        self.pose_at(usize::MAX, 0.0, &mut s);
        s
    }

    /// Pose animation `anim` at time `t` seconds into `out`, overwriting its positions and
    /// normals. `out` should come from [`scene`](Self::scene); if its topology does not match it
    /// is replaced by that scene first. `t` is clamped to the animation's keyframes; copies with
    /// a phase wrap `t + phase` into `[0, duration)`. An `anim` out of range poses the rest pose.
    /// Vertex transforms run in parallel (rayon).
    pub fn pose_at(&self, anim: usize, t: f32, out: &mut Scene) {
        let nv = self.vertex_count();
        if out.indices.len() != self.triangle_count() || out.positions.len() != nv {
            let mut s = self.scene();
            std::mem::swap(out, &mut s);
        }
        out.positions.resize(nv, Vec3::ZERO);
        if self.has_normals {
            out.normals.get_or_insert_with(Vec::new).resize(nv, Vec3::Z);
        } else {
            out.normals = None;
        }
        let anim = self.animations.get(anim);
        // Evaluate nodes and skins per copy (cheap), then transform vertices in parallel.
        let states: Vec<NodeState> = self
            .placements
            .par_iter()
            .map(|pl| {
                let time = match anim {
                    Some(a) if pl.phase != 0.0 && a.duration > 0.0 => {
                        (t + pl.phase).rem_euclid(a.duration)
                    }
                    _ => t,
                };
                self.node_state(anim, time, pl.transform)
            })
            .collect();
        let mut jobs = Vec::with_capacity(self.instances.len() * self.placements.len());
        let mut pos_rest: &mut [Vec3] = &mut out.positions;
        let mut nrm_rest: Option<&mut [Vec3]> = out.normals.as_deref_mut();
        for state in &states {
            for inst in &self.instances {
                let (p, rest) = pos_rest.split_at_mut(inst.vertex_count);
                pos_rest = rest;
                let n = match nrm_rest.take() {
                    Some(nr) => {
                        let (n, rest) = nr.split_at_mut(inst.vertex_count);
                        nrm_rest = Some(rest);
                        Some(n)
                    }
                    None => None,
                };
                jobs.push((state, inst, p, n));
            }
        }
        jobs.into_par_iter()
            .for_each(|(state, inst, p, n)| self.pose_instance(state, inst, p, n));
    }

    /// Per copy and instance (copy-major), the world transform of the instance's node at time
    /// `t`: for rigid instances the posed vertices are this matrix times the mesh-local ones.
    pub fn instance_transforms(&self, anim: usize, t: f32) -> Vec<Mat4> {
        let anim = self.animations.get(anim);
        let mut out = Vec::with_capacity(self.instances.len() * self.placements.len());
        for pl in &self.placements {
            let time = match anim {
                Some(a) if pl.phase != 0.0 && a.duration > 0.0 => {
                    (t + pl.phase).rem_euclid(a.duration)
                }
                _ => t,
            };
            let st = self.node_state(anim, time, pl.transform);
            out.extend(self.instances.iter().map(|i| st.world[i.node]));
        }
        out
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
        let mut rng = seed ^ 0x9E37_79B9_7F4A_7C15;
        let mut next = move || {
            // splitmix64
            rng = rng.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = rng;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut placements = Vec::with_capacity(n * self.placements.len());
        for i in 0..n {
            let offset = Vec3::new((i % side) as f32 * ext.x, 0.0, (i / side) as f32 * ext.z);
            let phase = if i == 0 { 0.0 } else { next() * duration };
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

    /// World matrices and morph weights of every node for one copy at time `t`.
    fn node_state(&self, anim: Option<&Animation>, t: f32, placement: Mat4) -> NodeState {
        let mut trs: Vec<Trs> = self.nodes.iter().map(|n| n.rest).collect();
        let mut weights: Vec<Option<Vec<f32>>> =
            self.nodes.iter().map(|n| n.weights.clone()).collect();
        if let Some(a) = anim {
            let mut buf = Vec::new();
            for ch in &a.channels {
                buf.resize(ch.sampler.width, 0.0);
                ch.sampler
                    .sample(t, ch.path == TargetPath::Rotation, &mut buf);
                let node = &mut trs[ch.node];
                match ch.path {
                    TargetPath::Translation => node.translation = Vec3::from_slice(&buf),
                    TargetPath::Scale => node.scale = Vec3::from_slice(&buf),
                    TargetPath::Rotation => {
                        node.rotation = Quat::from_slice(&buf).normalize();
                    }
                    TargetPath::Weights => weights[ch.node] = Some(buf.clone()),
                }
            }
        }
        let mut world = vec![Mat4::IDENTITY; self.nodes.len()];
        for &i in &self.order {
            let local = self.nodes[i].local(&trs[i]);
            world[i] = match self.nodes[i].parent {
                Some(p) => world[p] * local,
                None => placement * local,
            };
        }
        NodeState { world, weights }
    }

    /// Morph, skin and transform one instance's vertices into `pos` (and `nrm`).
    fn pose_instance(
        &self,
        st: &NodeState,
        inst: &MeshInstance,
        pos: &mut [Vec3],
        nrm: Option<&mut [Vec3]>,
    ) {
        let mesh = &self.meshes[inst.mesh];
        let prim = &mesh.primitives[inst.primitive];
        let node_m = st.world[inst.node];
        let node_n = normal_matrix(node_m);
        // Morph weights: the node's (animated or static), else the mesh's defaults.
        let w_all: &[f32] = st.weights[inst.node].as_deref().unwrap_or(&mesh.weights);
        let morph: Vec<(usize, f32)> = w_all
            .iter()
            .copied()
            .enumerate()
            .filter(|&(k, w)| w != 0.0 && k < prim.targets.len())
            .collect();
        let joints: Option<(Vec<Mat4>, Vec<Mat3>)> = inst.skin.map(|s| {
            let skin = &self.skins[s];
            let m: Vec<Mat4> = skin
                .joints
                .iter()
                .zip(&skin.inverse_bind)
                .map(|(&j, ib)| st.world[j] * *ib)
                .collect();
            let n = m.iter().map(|&m| normal_matrix(m)).collect();
            (m, n)
        });
        const CHUNK: usize = 2048;
        let work = |(ci, p_out): (usize, &mut [Vec3]), mut n_out: Option<&mut [Vec3]>| {
            let v0 = ci * CHUNK;
            for (k, p_dst) in p_out.iter_mut().enumerate() {
                let v = v0 + k;
                let mut p = prim.positions[v];
                let mut n = prim.normals.as_ref().map_or(Vec3::Z, |ns| ns[v]);
                for &(t, w) in &morph {
                    let tg = &prim.targets[t];
                    if let Some(d) = &tg.positions {
                        p += w * d[v];
                    }
                    if let Some(d) = &tg.normals {
                        n += w * d[v];
                    }
                }
                let (m, nm) = match &joints {
                    Some((jm, jn)) => {
                        let mut m = Mat4::ZERO;
                        let mut nm = Mat3::ZERO;
                        let base = v * prim.influences;
                        for i in base..base + prim.influences {
                            let w = prim.weights[i];
                            if w != 0.0 {
                                let j = prim.joints[i] as usize;
                                m += jm[j] * w;
                                nm += jn[j] * w;
                            }
                        }
                        if m == Mat4::ZERO {
                            (node_m, node_n)
                        } else {
                            (m, nm)
                        }
                    }
                    None => (node_m, node_n),
                };
                *p_dst = m.transform_point3(p);
                if let Some(no) = n_out.as_deref_mut() {
                    no[k] = (nm * n).normalize_or_zero();
                }
            }
        };
        match nrm {
            Some(nrm) => pos
                .par_chunks_mut(CHUNK)
                .enumerate()
                .zip(nrm.par_chunks_mut(CHUNK))
                .for_each(|(pc, nc)| work(pc, Some(nc))),
            None => pos
                .par_chunks_mut(CHUNK)
                .enumerate()
                .for_each(|pc| work(pc, None)),
        }
    }
}

/// The inverse transpose of `m`'s 3×3 part (or the part itself when singular).
fn normal_matrix(m: Mat4) -> Mat3 {
    let a = Mat3::from_mat4(m);
    let d = a.determinant();
    if d.abs() > 1e-20 && d.is_finite() {
        a.inverse().transpose()
    } else {
        a
    }
}

impl Sampler {
    /// The value at time `t` into `out` (`width` floats). `rotation` selects slerp for LINEAR.
    pub fn sample(&self, t: f32, rotation: bool, out: &mut [f32]) {
        let w = self.width;
        let n = self.times.len();
        let cubic = self.interpolation == Interpolation::CubicSpline;
        // Keyframe k's value: element k (or the middle of three for CUBICSPLINE).
        let value = |k: usize| {
            let e = if cubic { 3 * k + 1 } else { k };
            &self.values[e * w..(e + 1) * w]
        };
        if n == 0 {
            return;
        }
        if n == 1 || t <= self.times[0] {
            out.copy_from_slice(value(0));
            return;
        }
        if t >= self.times[n - 1] {
            out.copy_from_slice(value(n - 1));
            return;
        }
        let k = self
            .times
            .partition_point(|&x| x <= t)
            .saturating_sub(1)
            .min(n - 2);
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let dt = t1 - t0;
        let u = if dt > 0.0 {
            ((t - t0) / dt).clamp(0.0, 1.0)
        } else {
            0.0
        };
        match self.interpolation {
            Interpolation::Step => out.copy_from_slice(value(k)),
            Interpolation::Linear if rotation && w == 4 => {
                let a = Quat::from_slice(value(k));
                let b = Quat::from_slice(value(k + 1));
                out.copy_from_slice(&slerp(a, b, u).to_array());
            }
            Interpolation::Linear => {
                let (a, b) = (value(k), value(k + 1));
                for i in 0..w {
                    out[i] = a[i] + (b[i] - a[i]) * u;
                }
            }
            Interpolation::CubicSpline => {
                // glTF 2.0 Appendix C: p(u) = (2u³−3u²+1)v_k + (u³−2u²+u)·dt·b_k
                //                           + (−2u³+3u²)v_{k+1} + (u³−u²)·dt·a_{k+1}
                let el = |e: usize| &self.values[e * w..(e + 1) * w];
                let (vk, bk) = (el(3 * k + 1), el(3 * k + 2));
                let (ak1, vk1) = (el(3 * (k + 1)), el(3 * (k + 1) + 1));
                let (u2, u3) = (u * u, u * u * u);
                let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
                let h10 = u3 - 2.0 * u2 + u;
                let h01 = -2.0 * u3 + 3.0 * u2;
                let h11 = u3 - u2;
                for i in 0..w {
                    out[i] = h00 * vk[i] + h10 * dt * bk[i] + h01 * vk1[i] + h11 * dt * ak1[i];
                }
                if rotation && w == 4 {
                    let q = Quat::from_slice(out).normalize();
                    out.copy_from_slice(&q.to_array());
                }
            }
        }
    }
}

/// Shortest-arc spherical linear interpolation of unit quaternions (Shoemake 1985), falling
/// back to normalised lerp when they are nearly parallel.
fn slerp(a: Quat, b: Quat, u: f32) -> Quat {
    let mut d = a.dot(b);
    let b = if d < 0.0 {
        d = -d;
        -b
    } else {
        b
    };
    if d > 0.9995 {
        return (a + (b - a) * u).normalize();
    }
    let theta = d.clamp(-1.0, 1.0).acos();
    let s = theta.sin();
    let (wa, wb) = (((1.0 - u) * theta).sin() / s, (u * theta).sin() / s);
    Quat::from_xyzw(
        wa * a.x + wb * b.x,
        wa * a.y + wb * b.y,
        wa * a.z + wb * b.z,
        wa * a.w + wb * b.w,
    )
    .normalize()
}

/// Reads the document into an [`AnimatedScene`], checking every accessor before the `gltf`
/// crate's readers see it (they assert on mismatched types).
struct Loader<'a> {
    doc: &'a gltf::Document,
    buffers: &'a [gltf::buffer::Data],
    path: &'a Path,
}

impl Loader<'_> {
    fn bad(&self, reason: impl Into<String>) -> SceneError {
        SceneError::Malformed {
            path: self.path.to_path_buf(),
            reason: reason.into(),
        }
    }

    /// Check an accessor's shape before reading it: dimensions, component types, a non-zero
    /// count, data present and a stride not smaller than one element.
    fn check(
        &self,
        acc: &gltf::Accessor,
        dims: Dimensions,
        types: &[DataType],
        what: &str,
    ) -> Result<()> {
        let i = acc.index();
        if acc.dimensions() != dims || !types.contains(&acc.data_type()) {
            return Err(self.bad(format!(
                "{what}: accessor {i} is {:?} {:?}, expected {dims:?} of {types:?}",
                acc.dimensions(),
                acc.data_type()
            )));
        }
        if acc.count() == 0 {
            return Err(self.bad(format!("{what}: accessor {i} has count 0")));
        }
        if acc.view().is_none() && acc.sparse().is_none() {
            return Err(self.bad(format!("{what}: accessor {i} has no buffer view (no data)")));
        }
        if let Some(v) = acc.view()
            && v.stride().is_some_and(|s| s < acc.size())
        {
            return Err(self.bad(format!("{what}: accessor {i} has a stride below its size")));
        }
        if let Some(sp) = acc.sparse()
            && sp.count() == 0
        {
            return Err(self.bad(format!("{what}: accessor {i} has an empty sparse block")));
        }
        Ok(())
    }

    /// Read an accessor checked by [`check`](Self::check), requiring exactly `count` items.
    fn read<T: gltf::accessor::Item>(&self, acc: &gltf::Accessor, what: &str) -> Result<Vec<T>> {
        let bufs = self.buffers;
        let get = |b: gltf::Buffer| bufs.get(b.index()).map(|d| &d.0[..]);
        let it = gltf::accessor::Iter::<T>::new(acc.clone(), get).ok_or_else(|| {
            self.bad(format!(
                "{what}: accessor {} lies outside its buffer",
                acc.index()
            ))
        })?;
        let v: Vec<T> = it.collect();
        if v.len() != acc.count() {
            return Err(self.bad(format!(
                "{what}: accessor {} has {} of {} items in its buffer",
                acc.index(),
                v.len(),
                acc.count()
            )));
        }
        Ok(v)
    }

    fn vec3s(&self, acc: &gltf::Accessor, what: &str) -> Result<Vec<Vec3>> {
        self.check(acc, Dimensions::Vec3, &[DataType::F32], what)?;
        let v: Vec<[f32; 3]> = self.read(acc, what)?;
        if v.iter().flatten().any(|x| !x.is_finite()) {
            return Err(self.bad(format!(
                "{what}: accessor {} has non-finite values",
                acc.index()
            )));
        }
        Ok(v.into_iter().map(Vec3::from_array).collect())
    }

    /// Scalars of any component type, normalised integers mapped to [0, 1] / [-1, 1]
    /// (glTF §3.11 for rotations and weights), floats as they are.
    fn floats(&self, acc: &gltf::Accessor, dims: Dimensions, what: &str) -> Result<Vec<f32>> {
        use DataType::*;
        let float_only = matches!(dims, Dimensions::Vec3);
        let types: &[DataType] = if float_only {
            &[F32]
        } else {
            &[F32, I8, U8, I16, U16]
        };
        self.check(acc, dims, types, what)?;
        let norm = acc.normalized() || acc.data_type() != F32;
        let v: Vec<f32> = match (dims, acc.data_type()) {
            (Dimensions::Scalar, F32) => self.read::<f32>(acc, what)?,
            (Dimensions::Scalar, I8) => map_norm(self.read::<i8>(acc, what)?, norm),
            (Dimensions::Scalar, U8) => map_norm(self.read::<u8>(acc, what)?, norm),
            (Dimensions::Scalar, I16) => map_norm(self.read::<i16>(acc, what)?, norm),
            (Dimensions::Scalar, U16) => map_norm(self.read::<u16>(acc, what)?, norm),
            (Dimensions::Vec3, _) => self.read::<[f32; 3]>(acc, what)?.concat(),
            (Dimensions::Vec4, F32) => self.read::<[f32; 4]>(acc, what)?.concat(),
            (Dimensions::Vec4, I8) => map_norm(self.read::<[i8; 4]>(acc, what)?.concat(), norm),
            (Dimensions::Vec4, U8) => map_norm(self.read::<[u8; 4]>(acc, what)?.concat(), norm),
            (Dimensions::Vec4, I16) => map_norm(self.read::<[i16; 4]>(acc, what)?.concat(), norm),
            (Dimensions::Vec4, U16) => map_norm(self.read::<[u16; 4]>(acc, what)?.concat(), norm),
            _ => return Err(self.bad(format!("{what}: unsupported accessor {}", acc.index()))),
        };
        if v.iter().any(|x| !x.is_finite()) {
            return Err(self.bad(format!(
                "{what}: accessor {} has non-finite values",
                acc.index()
            )));
        }
        Ok(v)
    }

    fn load(&self, name: String) -> Result<AnimatedScene> {
        let nodes = self.nodes()?;
        let order = self.order(&nodes)?;
        let (materials, default_material) = self.materials();
        let meshes = self
            .doc
            .meshes()
            .map(|m| self.mesh(&m, default_material))
            .collect::<Result<Vec<_>>>()?;
        let skins = self.skins()?;
        // Check every skinned mesh's joint indices against its skin.
        for (ni, n) in nodes.iter().enumerate() {
            if let (Some(s), Some(m)) = (n.skin, n.mesh) {
                let nj = skins[s].joints.len();
                for (pi, p) in meshes[m].primitives.iter().enumerate() {
                    if p.influences == 0 {
                        return Err(self.bad(format!(
                            "node {ni} has skin {s} but mesh {m} primitive {pi} has no JOINTS_0/WEIGHTS_0"
                        )));
                    }
                    if let Some(&j) = p.joints.iter().find(|&&j| j as usize >= nj) {
                        return Err(self.bad(format!(
                            "mesh {m} primitive {pi}: joint index {j} out of range for skin {s} with {nj} joints"
                        )));
                    }
                }
            }
        }
        let animations = self.animations(&nodes, &meshes)?;
        // Place the primitives of every mesh node reachable from the scene's roots.
        let roots: Vec<usize> = match self
            .doc
            .default_scene()
            .or_else(|| self.doc.scenes().next())
        {
            Some(s) => s.nodes().map(|n| n.index()).collect(),
            None => (0..nodes.len())
                .filter(|&i| nodes[i].parent.is_none())
                .collect(),
        };
        let mut instances = Vec::new();
        let (mut nv, mut nt) = (0, 0);
        let mut stack: Vec<usize> = roots.into_iter().rev().collect();
        while let Some(i) = stack.pop() {
            let n = &nodes[i];
            if let Some(m) = n.mesh {
                for (pi, p) in meshes[m].primitives.iter().enumerate() {
                    let skin = n.skin;
                    instances.push(MeshInstance {
                        node: i,
                        mesh: m,
                        primitive: pi,
                        skin,
                        first_vertex: nv,
                        vertex_count: p.positions.len(),
                        first_triangle: nt,
                        triangle_count: p.triangles.len(),
                        rigid: skin.is_none() && p.targets.is_empty(),
                    });
                    nv += p.positions.len();
                    nt += p.triangles.len();
                }
            }
            stack.extend(n.children.iter().rev());
        }
        if nt == 0 {
            return Err(SceneError::Empty { name });
        }
        let has_normals = instances
            .iter()
            .all(|i| meshes[i.mesh].primitives[i.primitive].normals.is_some());
        Ok(AnimatedScene {
            name,
            source: self.path.to_path_buf(),
            nodes,
            order,
            meshes,
            skins,
            animations,
            instances,
            materials,
            placements: vec![Placement {
                phase: 0.0,
                transform: Mat4::IDENTITY,
            }],
            vertices_per_copy: nv,
            triangles_per_copy: nt,
            has_normals,
        })
    }

    fn nodes(&self) -> Result<Vec<AnimNode>> {
        let mut nodes: Vec<AnimNode> = self
            .doc
            .nodes()
            .map(|n| {
                let (matrix, rest) = match n.transform() {
                    gltf::scene::Transform::Matrix { matrix } => {
                        (Some(Mat4::from_cols_array_2d(&matrix)), Trs::default())
                    }
                    gltf::scene::Transform::Decomposed {
                        translation,
                        rotation,
                        scale,
                    } => (
                        None,
                        Trs {
                            translation: Vec3::from_array(translation),
                            rotation: Quat::from_array(rotation).normalize(),
                            scale: Vec3::from_array(scale),
                        },
                    ),
                };
                AnimNode {
                    name: n.name().map(String::from),
                    rest,
                    matrix,
                    children: n.children().map(|c| c.index()).collect(),
                    parent: None,
                    mesh: n.mesh().map(|m| m.index()),
                    skin: n.skin().map(|s| s.index()),
                    weights: n.weights().map(<[f32]>::to_vec),
                }
            })
            .collect();
        for i in 0..nodes.len() {
            for c in nodes[i].children.clone() {
                if let Some(p) = nodes[c].parent {
                    return Err(self.bad(format!("node {c} has two parents ({p} and {i})")));
                }
                nodes[c].parent = Some(i);
            }
        }
        Ok(nodes)
    }

    /// Parents before children; a cycle is an error.
    fn order(&self, nodes: &[AnimNode]) -> Result<Vec<usize>> {
        let mut order = Vec::with_capacity(nodes.len());
        let mut stack: Vec<usize> = (0..nodes.len())
            .filter(|&i| nodes[i].parent.is_none())
            .collect();
        while let Some(i) = stack.pop() {
            order.push(i);
            stack.extend(&nodes[i].children);
        }
        if order.len() != nodes.len() {
            return Err(self.bad("the node hierarchy has a cycle"));
        }
        Ok(order)
    }

    fn materials(&self) -> (Vec<Material>, u32) {
        let mut mats: Vec<Material> = self
            .doc
            .materials()
            .enumerate()
            .map(|(i, m)| {
                let c = m.pbr_metallic_roughness().base_color_factor();
                Material {
                    name: m
                        .name()
                        .map_or_else(|| format!("material{i}"), String::from),
                    base_color: Vec3::new(c[0], c[1], c[2]),
                    emission: Vec3::from_array(m.emissive_factor()),
                }
            })
            .collect();
        mats.push(Material::default());
        let d = (mats.len() - 1) as u32;
        (mats, d)
    }

    fn mesh(&self, m: &gltf::Mesh, default_material: u32) -> Result<Mesh> {
        let mut prims = Vec::new();
        for (pi, p) in m.primitives().enumerate() {
            let what = format!("mesh {} primitive {pi}", m.index());
            let mode = p.mode();
            if !matches!(
                mode,
                gltf::mesh::Mode::Triangles
                    | gltf::mesh::Mode::TriangleStrip
                    | gltf::mesh::Mode::TriangleFan
            ) {
                log::warn!(
                    "{}: {what}: mode {mode:?} has no triangles, skipped",
                    self.path.display()
                );
                continue;
            }
            let pos_acc = p
                .get(&gltf::Semantic::Positions)
                .ok_or_else(|| self.bad(format!("{what}: no POSITION")))?;
            let positions = self.vecs3(&pos_acc, &format!("{what} POSITION"))?;
            let nv = positions.len();
            let normals = match p.get(&gltf::Semantic::Normals) {
                Some(a) => Some(self.vec3s_n(&a, nv, &format!("{what} NORMAL"))?),
                None => None,
            };
            let idx: Vec<u32> = match p.indices() {
                Some(a) => {
                    let w = format!("{what} indices");
                    self.check(
                        &a,
                        Dimensions::Scalar,
                        &[DataType::U8, DataType::U16, DataType::U32],
                        &w,
                    )?;
                    match a.data_type() {
                        DataType::U8 => self
                            .read::<u8>(&a, &w)?
                            .into_iter()
                            .map(u32::from)
                            .collect(),
                        DataType::U16 => self
                            .read::<u16>(&a, &w)?
                            .into_iter()
                            .map(u32::from)
                            .collect(),
                        _ => self.read::<u32>(&a, &w)?,
                    }
                }
                None => (0..nv as u32).collect(),
            };
            if let Some(&bad) = idx.iter().find(|&&i| i as usize >= nv) {
                return Err(self.bad(format!("{what}: index {bad} out of range ({nv} vertices)")));
            }
            let triangles = expand_triangles(&idx, mode);
            let mut targets = Vec::new();
            for (ti, t) in p.morph_targets().enumerate() {
                let positions = match t.positions() {
                    Some(a) => {
                        Some(self.vec3s_n(&a, nv, &format!("{what} target {ti} POSITION"))?)
                    }
                    None => None,
                };
                let normals = match t.normals() {
                    Some(a) => Some(self.vec3s_n(&a, nv, &format!("{what} target {ti} NORMAL"))?),
                    None => None,
                };
                targets.push(MorphTarget { positions, normals });
            }
            // Every JOINTS_n / WEIGHTS_n pair, flattened to `influences` per vertex.
            let mut sets = 0;
            while p.get(&gltf::Semantic::Joints(sets)).is_some()
                || p.get(&gltf::Semantic::Weights(sets)).is_some()
            {
                sets += 1;
            }
            let influences = 4 * sets as usize;
            let mut joints = vec![0u16; nv * influences];
            let mut weights = vec![0f32; nv * influences];
            for s in 0..sets {
                let (Some(ja), Some(wa)) = (
                    p.get(&gltf::Semantic::Joints(s)),
                    p.get(&gltf::Semantic::Weights(s)),
                ) else {
                    return Err(self.bad(format!(
                        "{what}: JOINTS_{s} and WEIGHTS_{s} must come in pairs"
                    )));
                };
                let jw = format!("{what} JOINTS_{s}");
                self.check(&ja, Dimensions::Vec4, &[DataType::U8, DataType::U16], &jw)?;
                let j: Vec<[u16; 4]> = match ja.data_type() {
                    DataType::U8 => self
                        .read::<[u8; 4]>(&ja, &jw)?
                        .into_iter()
                        .map(|a| a.map(u16::from))
                        .collect(),
                    _ => self.read::<[u16; 4]>(&ja, &jw)?,
                };
                let w = self.floats(&wa, Dimensions::Vec4, &format!("{what} WEIGHTS_{s}"))?;
                if j.len() != nv || w.len() != nv * 4 {
                    return Err(self.bad(format!(
                        "{what}: JOINTS_{s}/WEIGHTS_{s} counts differ from POSITION ({nv})"
                    )));
                }
                for v in 0..nv {
                    for k in 0..4 {
                        joints[v * influences + 4 * s as usize + k] = j[v][k];
                        weights[v * influences + 4 * s as usize + k] = w[v * 4 + k];
                    }
                }
            }
            if weights.iter().any(|&w| w < 0.0) {
                return Err(self.bad(format!("{what}: negative skin weight")));
            }
            // Renormalise skin weights per vertex (documented in the module docs).
            let mut zero = 0usize;
            if influences > 0 {
                for (vw, vj) in weights
                    .chunks_mut(influences)
                    .zip(joints.chunks_mut(influences))
                {
                    let sum: f32 = vw.iter().sum();
                    if sum > 0.0 {
                        vw.iter_mut().for_each(|w| *w /= sum);
                    } else {
                        zero += 1;
                    }
                    // Unused influences may carry any joint index; make them harmless.
                    for (w, j) in vw.iter().zip(vj.iter_mut()) {
                        if *w == 0.0 {
                            *j = 0;
                        }
                    }
                }
            }
            if zero > 0 {
                log::warn!(
                    "{}: {what}: {zero} vertices have all skin weights zero; they follow the mesh node",
                    self.path.display()
                );
            }
            let material = p.material().index().map_or(default_material, |i| i as u32);
            prims.push(Primitive {
                positions,
                normals,
                triangles,
                targets,
                influences,
                joints,
                weights,
                material,
            });
        }
        let ntargets = prims.iter().map(|p| p.targets.len()).max().unwrap_or(0);
        let mut weights = m.weights().map(<[f32]>::to_vec).unwrap_or_default();
        weights.resize(ntargets.max(weights.len()), 0.0);
        Ok(Mesh {
            name: m.name().map(String::from),
            primitives: prims,
            weights,
        })
    }

    fn vecs3(&self, acc: &gltf::Accessor, what: &str) -> Result<Vec<Vec3>> {
        self.vec3s(acc, what)
    }

    /// VEC3 floats that must number `n` (one per vertex).
    fn vec3s_n(&self, acc: &gltf::Accessor, n: usize, what: &str) -> Result<Vec<Vec3>> {
        let v = self.vec3s(acc, what)?;
        if v.len() != n {
            return Err(self.bad(format!(
                "{what}: {} items, expected {n} (one per vertex)",
                v.len()
            )));
        }
        Ok(v)
    }

    fn skins(&self) -> Result<Vec<Skin>> {
        self.doc
            .skins()
            .map(|s| {
                let joints: Vec<usize> = s.joints().map(|j| j.index()).collect();
                let inverse_bind = match s.inverse_bind_matrices() {
                    Some(a) => {
                        let what = format!("skin {} inverseBindMatrices", s.index());
                        self.check(&a, Dimensions::Mat4, &[DataType::F32], &what)?;
                        let m: Vec<[[f32; 4]; 4]> = self.read(&a, &what)?;
                        if m.len() < joints.len() {
                            return Err(self.bad(format!(
                                "{what}: {} matrices for {} joints",
                                m.len(),
                                joints.len()
                            )));
                        }
                        m.iter()
                            .take(joints.len())
                            .map(Mat4::from_cols_array_2d)
                            .collect()
                    }
                    None => vec![Mat4::IDENTITY; joints.len()],
                };
                Ok(Skin {
                    joints,
                    inverse_bind,
                    skeleton: s.skeleton().map(|n| n.index()),
                })
            })
            .collect()
    }

    fn animations(&self, nodes: &[AnimNode], meshes: &[Mesh]) -> Result<Vec<Animation>> {
        let mut out = Vec::new();
        for a in self.doc.animations() {
            let mut channels = Vec::new();
            let mut duration = 0.0f32;
            for (ci, ch) in a.channels().enumerate() {
                let what = format!("animation {} channel {ci}", a.index());
                let node = ch.target().node().index();
                let path = match ch.target().property() {
                    gltf::animation::Property::Translation => TargetPath::Translation,
                    gltf::animation::Property::Rotation => TargetPath::Rotation,
                    gltf::animation::Property::Scale => TargetPath::Scale,
                    gltf::animation::Property::MorphTargetWeights => TargetPath::Weights,
                };
                if path != TargetPath::Weights && nodes[node].matrix.is_some() {
                    return Err(
                        self.bad(format!("{what}: targets node {node}, which has a matrix"))
                    );
                }
                let width = match path {
                    TargetPath::Translation | TargetPath::Scale => 3,
                    TargetPath::Rotation => 4,
                    TargetPath::Weights => {
                        let n = nodes[node].mesh.map_or(0, |m| meshes[m].weights.len());
                        if n == 0 {
                            return Err(self.bad(format!(
                                "{what}: animates weights of node {node}, which has no morph targets"
                            )));
                        }
                        n
                    }
                };
                let sampler = ch.sampler();
                let times = self.floats(
                    &sampler.input(),
                    Dimensions::Scalar,
                    &format!("{what} input"),
                )?;
                if times.windows(2).any(|w| w[1] < w[0]) {
                    return Err(self.bad(format!("{what}: keyframe times decrease")));
                }
                let dims = match path {
                    TargetPath::Translation | TargetPath::Scale => Dimensions::Vec3,
                    TargetPath::Rotation => Dimensions::Vec4,
                    TargetPath::Weights => Dimensions::Scalar,
                };
                let values = self.floats(&sampler.output(), dims, &format!("{what} output"))?;
                let interpolation = match sampler.interpolation() {
                    gltf::animation::Interpolation::Linear => Interpolation::Linear,
                    gltf::animation::Interpolation::Step => Interpolation::Step,
                    gltf::animation::Interpolation::CubicSpline => Interpolation::CubicSpline,
                };
                let per_key = if interpolation == Interpolation::CubicSpline {
                    3
                } else {
                    1
                };
                let expected = times.len() * per_key * width;
                if values.len() != expected {
                    return Err(self.bad(format!(
                        "{what}: {} keyframe times need {} output values ({per_key} × {width} each) but the output has {}",
                        times.len(),
                        expected,
                        values.len()
                    )));
                }
                duration = duration.max(times.last().copied().unwrap_or(0.0));
                channels.push(Channel {
                    node,
                    path,
                    sampler: Sampler {
                        interpolation,
                        times,
                        values,
                        width,
                    },
                });
            }
            out.push(Animation {
                name: a.name().map(String::from),
                channels,
                duration,
            });
        }
        Ok(out)
    }
}

fn map_norm<T: Copy + Into<f64> + NormMax>(v: Vec<T>, norm: bool) -> Vec<f32> {
    v.into_iter()
        .map(|x| {
            let f: f64 = x.into();
            if norm {
                (f / T::MAX_F).max(-1.0) as f32
            } else {
                f as f32
            }
        })
        .collect()
}

/// The divisor of glTF's normalised integers (§3.11: `f = max(c / MAX, -1)`).
trait NormMax {
    const MAX_F: f64;
}
impl NormMax for i8 {
    const MAX_F: f64 = 127.0;
}
impl NormMax for u8 {
    const MAX_F: f64 = 255.0;
}
impl NormMax for i16 {
    const MAX_F: f64 = 32767.0;
}
impl NormMax for u16 {
    const MAX_F: f64 = 65535.0;
}

/// Triangles from an index list in `mode` (strips alternate winding; degenerate ones kept so
/// that counts match the file).
fn expand_triangles(idx: &[u32], mode: gltf::mesh::Mode) -> Vec<[u32; 3]> {
    match mode {
        gltf::mesh::Mode::TriangleStrip => (2..idx.len())
            .map(|i| {
                if i % 2 == 0 {
                    [idx[i - 2], idx[i - 1], idx[i]]
                } else {
                    [idx[i - 1], idx[i - 2], idx[i]]
                }
            })
            .collect(),
        gltf::mesh::Mode::TriangleFan => (2..idx.len())
            .map(|i| [idx[0], idx[i - 1], idx[i]])
            .collect(),
        _ => idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
    }
}
