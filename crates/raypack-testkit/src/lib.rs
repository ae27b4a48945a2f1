//! Test support for raypack's tests, examples and benches (never a normal dependency of a
//! published crate): one seeded generator of test data, the shared scenes and their readers,
//! the peers' camera rays, the extremes suite's cases and checks, scratch folders and, with the
//! `gpu` feature, the one GPU context a test binary shares.

pub mod extremes;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod instances;
pub mod mesh;
pub mod obvhs_input;
pub mod rays;
pub mod rng;
pub mod shared;
pub mod temp;

pub use mesh::{bounds, boxes_of, icosphere, load_gltf, load_obj, soup};
pub use obvhs_input::{obvhs_ray, obvhs_triangles};
pub use raypack::stats::median;
pub use rays::{camera_rays, random_rays};
pub use rng::Rng;
pub use shared::{
    all_shared_scene_files, bunny, readable_shared_meshes, shared_dir, shared_scene,
    shared_scene_files, shared_scene_meshes, shared_scenes_dir,
};
pub use temp::{TempDir, temp_dir};

/// True when `RAYPACK_GPU_TESTS=off` asks to skip the GPU tests (a missing adapter is a failure
/// otherwise).
pub fn gpu_tests_off() -> bool {
    std::env::var("RAYPACK_GPU_TESTS").is_ok_and(|v| v == "off")
}
