//! glTF scenes as instances: every mesh that the scene places more than once becomes one
//! mesh in its own space with one instance per placing node (its world transform); meshes
//! placed once are baked into world space together, as one more mesh under the identity,
//! so a scene without reuse is a single instance. The traversal's two-level structure
//! (`raypack_bvh::tlas`) is built from this; [`crate::gltf_load::load`] gives the same
//! triangles flattened, and [`InstancedScene::flat_prim`] maps one onto the other.
//!
//! Nodes, primitives (points and lines skipped) and transforms are read exactly as
//! [`crate::gltf_load`] reads them, in the same order: a mesh's triangles are its triangle
//! primitives' in order, and a baked triangle is the vertex-for-vertex copy of the
//! flattened one (the same `Mat4::transform_point3`, the same winding flip under a mirror).

use std::collections::HashMap;
use std::path::Path;

use glam::{Mat3, Mat4, Vec3};

use crate::SceneError;
use crate::gltf_file::open;
use crate::gltf_load::{local_transform, node_world_transforms};
use crate::gltf_mesh::read_mesh;

/// One mesh of an [`InstancedScene`], in the space its instances place it from.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneMesh {
    /// `mesh 3 'name'`, or `baked` for the meshes placed once.
    pub name: String,
    pub tris: Vec<[Vec3; 3]>,
    /// For the baked mesh: the flattened index of each triangle; empty for a placed mesh
    /// (whose triangle `p` is flattened triangle `first_flat + p` of each instance).
    pub flat_index: Vec<u32>,
}

/// One placement: a mesh, its object-to-world transform, the glTF node placing it (`None`
/// for the baked mesh) and the flattened index of its first triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneInstance {
    pub mesh: u32,
    pub world: Mat4,
    pub node: Option<usize>,
    pub first_flat: u32,
}

/// A scene as meshes and instances; see the module docs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct InstancedScene {
    pub name: String,
    pub meshes: Vec<SceneMesh>,
    pub instances: Vec<SceneInstance>,
}

impl InstancedScene {
    /// Triangles placed (what the flattened scene holds).
    pub fn placed_triangles(&self) -> usize {
        self.instances
            .iter()
            .map(|i| self.meshes[i.mesh as usize].tris.len())
            .sum()
    }

    /// Triangles stored (each mesh once).
    pub fn unique_triangles(&self) -> usize {
        self.meshes.iter().map(|m| m.tris.len()).sum()
    }

    /// The index in the flattened scene of triangle `prim` of instance `instance`.
    pub fn flat_prim(&self, instance: usize, prim: u32) -> u32 {
        let inst = &self.instances[instance];
        let mesh = &self.meshes[inst.mesh as usize];
        match mesh.flat_index.get(prim as usize) {
            Some(&f) => f,
            None => inst.first_flat + prim,
        }
    }

    /// True when some mesh is placed more than once.
    pub fn reuses_meshes(&self) -> bool {
        self.meshes.len() < self.instances.len()
    }
}

/// Loads a `.gltf` / `.glb` as instances (see the module docs).
pub fn load_instanced(path: &Path) -> Result<InstancedScene, SceneError> {
    let file = open(path)?;
    let worlds = node_world_transforms(&file, local_transform)?;
    let doc = &file.document;
    let nodes: Vec<gltf::Node<'_>> = doc.nodes().collect();
    let meshes: Vec<gltf::Mesh<'_>> = doc.meshes().collect();
    let mut placements: HashMap<usize, usize> = HashMap::new();
    for nw in &worlds {
        if let Some(m) = nodes[nw.node].mesh() {
            *placements.entry(m.index()).or_default() += 1;
        }
    }
    // Each placed mesh's triangles in its own space (triangle primitives in order).
    let mut local: HashMap<usize, Vec<[Vec3; 3]>> = HashMap::new();
    for &m in placements.keys() {
        let prims = read_mesh(&file, &meshes[m])?;
        let tris = prims
            .iter()
            .filter_map(|p| p.as_ref().ok())
            .flat_map(|p| {
                p.triangles
                    .iter()
                    .map(|t| t.map(|i| p.positions[i as usize]))
            })
            .collect();
        local.insert(m, tris);
    }
    let mut out = InstancedScene {
        name: file.stem(),
        ..InstancedScene::default()
    };
    let mut baked = SceneMesh {
        name: "baked".into(),
        ..SceneMesh::default()
    };
    let mut mesh_of: HashMap<usize, u32> = HashMap::new();
    let mut flat = 0u32;
    for nw in &worlds {
        let Some(m) = nodes[nw.node].mesh().map(|m| m.index()) else {
            continue;
        };
        let tris = &local[&m];
        if placements[&m] > 1 {
            let id = *mesh_of.entry(m).or_insert_with(|| {
                out.meshes.push(SceneMesh {
                    name: crate::gltf_mesh::mesh_label(&meshes[m]),
                    tris: tris.clone(),
                    flat_index: Vec::new(),
                });
                (out.meshes.len() - 1) as u32
            });
            out.instances.push(SceneInstance {
                mesh: id,
                world: nw.world,
                node: Some(nw.node),
                first_flat: flat,
            });
        } else {
            let mirrored = Mat3::from_mat4(nw.world).determinant() < 0.0;
            for (k, t) in tris.iter().enumerate() {
                let [a, b, c] = t.map(|v| nw.world.transform_point3(v));
                baked
                    .tris
                    .push(if mirrored { [a, c, b] } else { [a, b, c] });
                baked.flat_index.push(flat + k as u32);
            }
        }
        flat += tris.len() as u32;
    }
    if !baked.tris.is_empty() {
        out.meshes.push(baked);
        out.instances.push(SceneInstance {
            mesh: (out.meshes.len() - 1) as u32,
            world: Mat4::IDENTITY,
            node: None,
            first_flat: 0,
        });
    }
    if out.instances.is_empty() {
        return Err(SceneError::Empty {
            name: path.display().to_string(),
        });
    }
    log::info!(
        "{}: {} meshes, {} instances, {} triangles stored for {} placed",
        path.display(),
        out.meshes.len(),
        out.instances.len(),
        out.unique_triangles(),
        out.placed_triangles()
    );
    Ok(out)
}
