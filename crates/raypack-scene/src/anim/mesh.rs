//! An animated mesh's primitives: the shared glTF primitive reader ([`crate::gltf_mesh`]) for
//! positions, normals and triangles, plus what only animation needs — morph-target deltas and
//! every `JOINTS_n`/`WEIGHTS_n` set, with skin weights renormalised per vertex.

use glam::Vec3;
use gltf::accessor::{DataType, Dimensions};

use super::load::Loader;
use super::{Mesh, MorphTarget, Primitive, Result};
use crate::gltf_mesh::{check_accessor, primitive_label, read_items, read_primitive, read_vec3s};

impl Loader<'_> {
    /// Every triangle primitive of `m` (points and lines are skipped with a warning);
    /// primitives without a material get `default_material`.
    pub(super) fn mesh(&self, m: &gltf::Mesh<'_>, default_material: u32) -> Result<Mesh> {
        let mut prims = Vec::new();
        for p in m.primitives() {
            let what = primitive_label(m, &p);
            let data = match read_primitive(self.file, m, &p)? {
                Ok(data) => data,
                Err(skipped) => {
                    log::warn!(
                        "{}: {what}: mode {:?} has no triangles, skipped",
                        self.file.path.display(),
                        skipped.mode
                    );
                    continue;
                }
            };
            let nv = data.positions.len();
            let finite = |v: &[Vec3]| v.iter().all(|x| x.is_finite());
            if !finite(&data.positions) || !data.normals.as_deref().is_none_or(finite) {
                return Err(self.bad(format!("{what}: POSITION or NORMAL has non-finite values")));
            }
            let mut targets = Vec::new();
            for (ti, t) in p.morph_targets().enumerate() {
                let positions = match t.positions() {
                    Some(a) => {
                        Some(self.deltas(&a, nv, &format!("{what} target {ti} POSITION"))?)
                    }
                    None => None,
                };
                let normals = match t.normals() {
                    Some(a) => Some(self.deltas(&a, nv, &format!("{what} target {ti} NORMAL"))?),
                    None => None,
                };
                targets.push(MorphTarget { positions, normals });
            }
            let (influences, joints, weights) = self.skin_influences(&p, nv, &what)?;
            prims.push(Primitive {
                positions: data.positions,
                normals: data.normals,
                uvs: data.uvs,
                triangles: data.triangles,
                targets,
                influences,
                joints,
                weights,
                material: data.material.map_or(default_material, |i| i as u32),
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

    /// One morph target's VEC3 deltas, one per vertex (`n`).
    fn deltas(&self, acc: &gltf::Accessor<'_>, n: usize, what: &str) -> Result<Vec<Vec3>> {
        let v = read_vec3s(self.file, acc, what).map_err(|e| self.bad(e))?;
        if v.len() != n {
            return Err(self.bad(format!(
                "{what}: {} items, expected {n} (one per vertex)",
                v.len()
            )));
        }
        Ok(v)
    }

    /// Every `JOINTS_n` / `WEIGHTS_n` pair of `p`, flattened to `influences` (4 per set) per
    /// vertex: `(influences, joints, weights)`, the weights renormalised per vertex and unused
    /// influences pointed at joint 0.
    fn skin_influences(
        &self,
        p: &gltf::Primitive<'_>,
        nv: usize,
        what: &str,
    ) -> Result<(usize, Vec<u16>, Vec<f32>)> {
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
            check_accessor(
                self.file,
                &ja,
                &jw,
                Dimensions::Vec4,
                &[DataType::U8, DataType::U16],
            )
            .map_err(|e| self.bad(e))?;
            let j: Vec<[u16; 4]> = match ja.data_type() {
                DataType::U8 => read_items::<[u8; 4]>(self.file, &ja, &jw)
                    .map_err(|e| self.bad(e))?
                    .into_iter()
                    .map(|a| a.map(u16::from))
                    .collect(),
                _ => read_items::<[u16; 4]>(self.file, &ja, &jw).map_err(|e| self.bad(e))?,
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
                self.file.path.display()
            );
        }
        Ok((influences, joints, weights))
    }
}
