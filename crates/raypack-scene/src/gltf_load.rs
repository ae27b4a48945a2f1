//! glTF 2.0 (`.gltf` + `.bin`, or `.glb`) through the `gltf` crate, flattened to world space.
//!
//! What is read, and the choices made:
//! - **Nodes**: the default scene (else scene 0, else every node that is nobody's child),
//!   walked from its roots with world = parent · local (TRS or matrix). A mesh referenced by
//!   several nodes appears once per node (instancing). A node reached twice (a cycle, or a
//!   node with two parents, which the spec forbids) is [`SceneError::Malformed`].
//! - **Primitives** are read by [`crate::gltf_mesh`]. `Points` and `Line*` primitives are
//!   skipped with a `log::warn` — raypack traces triangles — unless nothing else is left: a
//!   scene whose only primitives are points or lines is [`SceneError::Unsupported`], naming the
//!   first one.
//! - **Rest pose**: skinned meshes keep their bind-pose positions with their node's transform
//!   applied (no joint matrices), and morph targets are not applied — the pose
//!   `shared/scenes/SOURCES.md` (trimesh) reports. Animation lives in [`crate::anim`].
//! - **Attributes**: normals (by the inverse-transpose of the world matrix, renormalised) and
//!   `TEXCOORD_0`. When only some primitives have them, the rest are filled as the OBJ loader
//!   does: area-weighted vertex normals, UV (0, 0). A node whose world matrix has a negative
//!   determinant (a mirror) gets its triangles' winding flipped, as the spec asks, so
//!   counter-clockwise stays the front face.
//! - **Materials**: [`crate::gltf_material::materials`], with their textures. Primitives
//!   without a material get an appended default one. No materials in the file → `material_ids` is `None`.
//! - **Cameras**: perspective ones, from their node's world transform (looking down −Z, up +Y);
//!   orthographic ones are skipped with a warning. **Lights**: `KHR_lights_punctual`, colour ×
//!   intensity (the extension's units: candela for point and spot, lux for directional).

use std::collections::HashMap;
use std::path::Path;

use glam::{Mat3, Mat4, Vec2, Vec3};

use crate::gltf_file::{GltfFile, open};
use crate::gltf_mesh::{PrimitiveData, SkippedPrimitive, read_mesh};
use crate::{Camera, Light, LightKind, Material, Scene, SceneError};

/// One placed node: its index in `document.nodes()` and its world transform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeWorld {
    pub node: usize,
    pub world: Mat4,
}

/// Loads a .gltf or .glb into one flat scene in its rest pose. See the module docs.
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    let file = open(path)?;
    let worlds = node_world_transforms(&file, local_transform)?;
    let mut cache = HashMap::new();
    let scene = flatten(&file, &worlds, &mut cache)?;
    log::info!(
        "{}: {} nodes placed, {} triangles, {} vertices, normals {}, uvs {}, {} materials, \
         {} cameras, {} lights",
        path.display(),
        worlds.len(),
        scene.indices.len(),
        scene.positions.len(),
        scene.normals.is_some(),
        scene.uvs.is_some(),
        scene.materials.len(),
        scene.cameras.len(),
        scene.lights.len()
    );
    Ok(scene)
}

/// A node's own transform (TRS composed, or its matrix).
pub fn local_transform(node: &gltf::Node<'_>) -> Mat4 {
    Mat4::from_cols_array_2d(&node.transform().matrix())
}

/// The nodes of [`GltfFile::scene_roots`]' trees, each with its world transform: the product
/// of `local` along the path from its root. `local` is [`local_transform`] for the rest pose.
/// Returned in depth-first order, parents before children.
pub fn node_world_transforms(
    file: &GltfFile,
    local: impl Fn(&gltf::Node<'_>) -> Mat4,
) -> Result<Vec<NodeWorld>, SceneError> {
    let roots = file.scene_roots();
    let mut visited = vec![false; file.document.nodes().len()];
    let mut out = Vec::new();
    // Explicit stack: a deep hierarchy must not overflow the call stack.
    let mut stack: Vec<(gltf::Node<'_>, Mat4)> = roots
        .into_iter()
        .rev()
        .map(|n| (n, Mat4::IDENTITY))
        .collect();
    while let Some((node, parent)) = stack.pop() {
        let i = node.index();
        if std::mem::replace(&mut visited[i], true) {
            return Err(file.malformed(format!(
                "node {i} is reached twice from the scene's roots (a cycle, or two parents)"
            )));
        }
        let world = parent * local(&node);
        out.push(NodeWorld { node: i, world });
        let children: Vec<gltf::Node<'_>> = node.children().collect();
        stack.extend(children.into_iter().rev().map(|c| (c, world)));
    }
    Ok(out)
}

/// Places every primitive of every placed node into one world-space scene, with cameras and
/// lights; `cache` keeps read meshes (by mesh index) so instances and repeated calls (an
/// animation's frames) read each mesh once.
pub fn flatten(
    file: &GltfFile,
    worlds: &[NodeWorld],
    cache: &mut HashMap<usize, Vec<Result<PrimitiveData, SkippedPrimitive>>>,
) -> Result<Scene, SceneError> {
    let doc = &file.document;
    let nodes: Vec<gltf::Node<'_>> = doc.nodes().collect();
    let meshes: Vec<gltf::Mesh<'_>> = doc.meshes().collect();

    // Read each placed mesh once; decide which attributes the scene carries.
    for nw in worlds {
        if let Some(mesh) = nodes[nw.node].mesh()
            && !cache.contains_key(&mesh.index())
        {
            cache.insert(mesh.index(), read_mesh(file, &meshes[mesh.index()])?);
        }
    }
    let placed = || {
        worlds.iter().filter_map(|nw| {
            let mesh = nodes[nw.node].mesh()?;
            Some((nw, cache.get(&mesh.index())?))
        })
    };
    let mut skipped: Vec<&SkippedPrimitive> = Vec::new();
    let (mut any_normals, mut any_uvs, mut all_normals, mut all_uvs) = (false, false, true, true);
    let (mut total_v, mut total_t) = (0usize, 0usize);
    for (_, prims) in placed() {
        for p in prims {
            match p {
                Ok(p) => {
                    any_normals |= p.normals.is_some();
                    all_normals &= p.normals.is_some();
                    any_uvs |= p.uvs.is_some();
                    all_uvs &= p.uvs.is_some();
                    total_v += p.positions.len();
                    total_t += p.triangles.len();
                }
                Err(s) => {
                    if !skipped.contains(&s) {
                        skipped.push(s);
                    }
                }
            }
        }
    }
    for s in &skipped {
        log::warn!(
            "{}: {} primitive {}: mode {:?} is not triangles; skipped",
            file.path.display(),
            s.mesh,
            s.primitive,
            s.mode
        );
    }
    if total_t == 0
        && let Some(s) = skipped.first()
    {
        return Err(SceneError::Unsupported {
            path: file.path.clone(),
            reason: format!(
                "no triangles: {} primitive {} is {:?} (raypack traces triangles only)",
                s.mesh, s.primitive, s.mode
            ),
        });
    }
    if total_v > u32::MAX as usize {
        return Err(file.malformed(format!(
            "{total_v} vertices: more than 32-bit indices address"
        )));
    }
    if any_normals && !all_normals {
        log::warn!(
            "{}: some primitives have no normals; vertex normals computed",
            file.path.display()
        );
    }
    if any_uvs && !all_uvs {
        log::warn!(
            "{}: some primitives have no TEXCOORD_0; (0, 0) used",
            file.path.display()
        );
    }

    let has_materials = doc.materials().len() > 0;
    let (mut materials, textures) = crate::gltf_material::materials(file);
    let mut default_material: Option<u32> = None;

    let mut positions = Vec::with_capacity(total_v);
    let mut indices = Vec::with_capacity(total_t);
    let mut normals = any_normals.then(|| Vec::with_capacity(total_v));
    let mut uvs = any_uvs.then(|| Vec::with_capacity(total_v));
    let mut material_ids = has_materials.then(|| Vec::with_capacity(total_t));
    for (nw, prims) in placed() {
        let world = nw.world;
        let normal_matrix = Mat3::from_mat4(world).inverse().transpose();
        let mirrored = Mat3::from_mat4(world).determinant() < 0.0;
        for p in prims.iter().filter_map(|p| p.as_ref().ok()) {
            let base = positions.len() as u32;
            positions.extend(p.positions.iter().map(|&v| world.transform_point3(v)));
            if let Some(out) = &mut normals {
                match &p.normals {
                    Some(n) => {
                        out.extend(n.iter().map(|&v| (normal_matrix * v).normalize_or_zero()))
                    }
                    None => {
                        let world_pos = &positions[base as usize..];
                        out.extend(crate::obj::vertex_normals(world_pos, &p.triangles));
                    }
                }
            }
            if let Some(out) = &mut uvs {
                match &p.uvs {
                    Some(uv) => out.extend_from_slice(uv),
                    None => out.extend(std::iter::repeat_n(Vec2::ZERO, p.positions.len())),
                }
            }
            indices.extend(p.triangles.iter().map(|&[a, b, c]| {
                if mirrored {
                    [a + base, c + base, b + base]
                } else {
                    [a + base, b + base, c + base]
                }
            }));
            if let Some(ids) = &mut material_ids {
                let id = match p.material {
                    Some(m) => m as u32,
                    None => *default_material.get_or_insert_with(|| {
                        materials.push(Material::default());
                        (materials.len() - 1) as u32
                    }),
                };
                ids.extend(std::iter::repeat_n(id, p.triangles.len()));
            }
        }
    }

    let mut cameras = Vec::new();
    let mut lights = Vec::new();
    for nw in worlds {
        let node = &nodes[nw.node];
        let eye = nw.world.transform_point3(Vec3::ZERO);
        let forward = nw.world.transform_vector3(Vec3::NEG_Z).normalize_or_zero();
        if let Some(camera) = node.camera() {
            match camera.projection() {
                gltf::camera::Projection::Perspective(p) => cameras.push(Camera {
                    eye,
                    target: eye + forward,
                    up: nw.world.transform_vector3(Vec3::Y).normalize_or_zero(),
                    yfov: p.yfov(),
                    aspect: p.aspect_ratio(),
                }),
                gltf::camera::Projection::Orthographic(_) => log::warn!(
                    "{}: node {}: orthographic camera skipped (raypack cameras are pinholes)",
                    file.path.display(),
                    nw.node
                ),
            }
        }
        if let Some(light) = node.light() {
            let (kind, inner_cone, outer_cone) = match light.kind() {
                gltf::khr_lights_punctual::Kind::Directional => (LightKind::Directional, 0.0, 0.0),
                gltf::khr_lights_punctual::Kind::Point => (LightKind::Point, 0.0, 0.0),
                gltf::khr_lights_punctual::Kind::Spot {
                    inner_cone_angle,
                    outer_cone_angle,
                } => (LightKind::Spot, inner_cone_angle, outer_cone_angle),
            };
            lights.push(Light {
                kind,
                position: eye,
                direction: forward,
                color: Vec3::from_array(light.color()) * light.intensity(),
                inner_cone,
                outer_cone,
                stand_in: false,
            });
        }
    }

    let name = file.stem();
    Ok(Scene {
        name,
        source: vec![file.path.clone()],
        positions,
        indices,
        normals,
        uvs,
        material_ids,
        materials,
        textures,
        environment: None,
        cameras,
        lights,
        rays: None,
    })
}
