//! Posing: every node's world matrix and morph weights at one time, then each instance's
//! vertices morphed (`p = base + Σ wₖ · Δpₖ`), linear-blend skinned and written into the flat
//! scene, in parallel.

use glam::{Mat3, Mat4, Quat, Vec3};
use rayon::prelude::*;

use super::{AnimatedScene, Animation, MeshInstance, TargetPath, Trs};
use crate::Scene;

/// Per-node state of one copy at one time: world matrices and morph-weight overrides.
struct NodeState {
    world: Vec<Mat4>,
    weights: Vec<Option<Vec<f32>>>,
}

/// The time copy `phase` shows at scene time `t`: `t + phase` wrapped into the animation's
/// duration for a phased copy, `t` itself otherwise.
fn copy_time(anim: Option<&Animation>, t: f32, phase: f32) -> f32 {
    match anim {
        Some(a) if phase != 0.0 && a.duration > 0.0 => (t + phase).rem_euclid(a.duration),
        _ => t,
    }
}

impl AnimatedScene {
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
            .map(|pl| self.node_state(anim, copy_time(anim, t, pl.phase), pl.transform))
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
            let st = self.node_state(anim, copy_time(anim, t, pl.phase), pl.transform);
            out.extend(self.instances.iter().map(|i| st.world[i.node]));
        }
        out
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
