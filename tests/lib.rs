//! The workspace's integration tests are the files of `tests/`; their helpers are
//! `raypack-testkit`'s, re-exported here under the names some tests use.

pub use raypack_testkit::shared_scene_files as shared_scenes;
pub use raypack_testkit::{shared_dir, temp_dir};
