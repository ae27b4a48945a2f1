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

/// The median of `v` (the mean of the two middle values for an even count); NaN when empty.
/// Values are ordered by `f64::total_cmp`.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

#[cfg(test)]
mod tests {
    use super::median;

    #[test]
    fn median_of_odd_even_and_empty() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(vec![7.0]), 7.0);
        assert!(median(Vec::new()).is_nan());
    }
}
