//! Reading an animated glTF into an [`AnimatedScene`]: the node hierarchy with its rest
//! transforms, skins, animation channels, and the placement of every mesh primitive in the
//! flat scene. Every accessor is checked before the `gltf` crate's readers see it.

use glam::{Mat4, Quat, Vec3};
use gltf::accessor::{DataType, Dimensions};

use super::{
    AnimNode, AnimatedScene, Animation, Channel, Interpolation, Mesh, MeshInstance, Placement,
    Result, Sampler, Skin, TargetPath, Trs,
};
use crate::gltf_file::GltfFile;
use crate::gltf_mesh::{check_accessor, read_floats, read_items};
use crate::{Material, SceneError};

/// Reads one opened file into an [`AnimatedScene`].
pub(super) struct Loader<'a> {
    pub(super) file: &'a GltfFile,
}

impl Loader<'_> {
    /// A [`SceneError::Malformed`] naming the file.
    pub(super) fn bad(&self, reason: impl Into<String>) -> SceneError {
        self.file.malformed(reason)
    }

    /// [`read_floats`], its reason as a [`SceneError::Malformed`].
    pub(super) fn floats(
        &self,
        acc: &gltf::Accessor<'_>,
        dims: Dimensions,
        what: &str,
    ) -> Result<Vec<f32>> {
        read_floats(self.file, acc, dims, what).map_err(|e| self.bad(e))
    }

    pub(super) fn load(&self) -> Result<AnimatedScene> {
        let name = self.file.stem();
        let doc = &self.file.document;
        let nodes = self.nodes()?;
        let order = self.order(&nodes)?;
        // Every primitive has a material: the file's, or the default one appended here.
        let (mut materials, textures) = crate::gltf_material::materials(self.file);
        materials.push(Material::default());
        let default_material = (materials.len() - 1) as u32;
        let meshes = doc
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
        let roots: Vec<usize> = self.file.scene_roots().iter().map(|n| n.index()).collect();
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
            source: self.file.path.clone(),
            nodes,
            order,
            meshes,
            skins,
            animations,
            instances,
            materials,
            textures,
            environment: None,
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
            .file
            .document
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

    fn skins(&self) -> Result<Vec<Skin>> {
        self.file
            .document
            .skins()
            .map(|s| {
                let joints: Vec<usize> = s.joints().map(|j| j.index()).collect();
                let inverse_bind = match s.inverse_bind_matrices() {
                    Some(a) => {
                        let what = format!("skin {} inverseBindMatrices", s.index());
                        check_accessor(self.file, &a, &what, Dimensions::Mat4, &[DataType::F32])
                            .map_err(|e| self.bad(e))?;
                        let m: Vec<[[f32; 4]; 4]> =
                            read_items(self.file, &a, &what).map_err(|e| self.bad(e))?;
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
        for a in self.file.document.animations() {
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
