//! A loaded instanced scene as a two-level structure: one tree per mesh, a top level over the
//! placements.

use raypack_bvh::build::BuildConfig;
use raypack_bvh::tlas::{Blas, Instance, InstanceError, InstancedBvh, Transform3x4};
use raypack_scene::gltf_instances::InstancedScene;

/// The two-level structure of `s`, each mesh's tree (and the top level) built with `config`.
pub fn two_level(s: &InstancedScene, config: &BuildConfig) -> Result<InstancedBvh, InstanceError> {
    let meshes = s
        .meshes
        .iter()
        .map(|m| Blas::new(m.tris.clone(), config))
        .collect();
    let instances = s
        .instances
        .iter()
        .map(|i| Instance {
            transform: Transform3x4::from_mat4(&i.world),
            mesh: i.mesh,
        })
        .collect();
    InstancedBvh::new(meshes, instances, config)
}
