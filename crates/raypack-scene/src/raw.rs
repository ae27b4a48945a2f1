//! `raw:DIR` — the raw little-endian `f32` dumps written by `shared/peers/scene.py`
//! (`dump()`), the exact inputs the peer figures were measured on:
//!
//! - `DIR/tris.f32`: 9 × f32 per triangle (triangle, corner, xyz), required;
//! - `DIR/ray_origins.f32` and `DIR/ray_dirs.f32`: 3 × f32 per ray, both or neither;
//! - `DIR/meta.json`: optional; its `width` and `height` (the camera image size) are kept
//!   when they multiply to the ray count.
//!
//! Vertices are not deduplicated: triangle `t` is vertices `3t, 3t+1, 3t+2`, so the scene's
//! triangles are bit-for-bit the dumped ones in the dumped order. Files are read straight into
//! the final `Vec<Vec3>` (one copy, no parsing), so a 100M-triangle dump (3.6 GB) needs no
//! more memory than the scene itself.

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use glam::Vec3;
use rayon::prelude::*;

use crate::{RayDump, Scene, SceneError};

/// Bytes of one dumped triangle (9 × f32).
const TRIANGLE_BYTES: u64 = 36;
/// Bytes of one dumped ray origin or direction (3 × f32).
const VEC3_BYTES: u64 = 12;

/// Loads `raw:DIR`. See the module docs for the layout.
pub fn load(dir: &Path) -> Result<Scene, SceneError> {
    if !dir.is_dir() {
        return Err(SceneError::Io {
            path: dir.to_path_buf(),
            error: std::io::Error::new(std::io::ErrorKind::NotFound, "no such directory"),
        });
    }
    let tris_path = dir.join("tris.f32");
    let positions = read_vec3s(&tris_path, TRIANGLE_BYTES, "9 floats per triangle")?;
    let tri_count = positions.len() / 3;
    // Index 3t+2 must fit a u32.
    if positions.len() > u32::MAX as usize {
        return Err(SceneError::Unsupported {
            path: tris_path,
            reason: format!(
                "{tri_count} triangles: at most {} fit 32-bit indices",
                u32::MAX / 3
            ),
        });
    }
    let indices: Vec<[u32; 3]> = (0..tri_count as u32)
        .into_par_iter()
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();

    let rays = read_rays(dir)?;
    let name = dir.file_name().map_or_else(
        || dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    log::info!(
        "{}: {tri_count} triangles, {} rays",
        dir.display(),
        rays.as_ref().map_or(0, |r| r.origins.len())
    );
    Ok(Scene {
        name,
        source: vec![tris_path],
        positions,
        indices,
        rays,
        ..Scene::default()
    })
}

/// Reads the optional ray files and meta.json.
fn read_rays(dir: &Path) -> Result<Option<RayDump>, SceneError> {
    let o_path = dir.join("ray_origins.f32");
    let d_path = dir.join("ray_dirs.f32");
    let (origins, dirs) = match (o_path.exists(), d_path.exists()) {
        (false, false) => return Ok(None),
        (true, false) => {
            return Err(malformed(
                &d_path,
                "missing, but ray_origins.f32 is present".into(),
            ));
        }
        (false, true) => {
            return Err(malformed(
                &o_path,
                "missing, but ray_dirs.f32 is present".into(),
            ));
        }
        (true, true) => (
            read_vec3s(&o_path, VEC3_BYTES, "3 floats per ray")?,
            read_vec3s(&d_path, VEC3_BYTES, "3 floats per ray")?,
        ),
    };
    if origins.len() != dirs.len() {
        return Err(malformed(
            &d_path,
            format!(
                "{} ray directions but {} ray origins",
                dirs.len(),
                origins.len()
            ),
        ));
    }
    let (mut width, mut height) = (None, None);
    let meta_path = dir.join("meta.json");
    if meta_path.exists() {
        let text = std::fs::read_to_string(&meta_path).map_err(|error| SceneError::Io {
            path: meta_path.clone(),
            error,
        })?;
        let meta: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| malformed(&meta_path, format!("not valid JSON: {e}")))?;
        let dim = |key: &str| {
            meta.get(key)
                .and_then(serde_json::Value::as_u64)
                .and_then(|v| u32::try_from(v).ok())
        };
        match (dim("width"), dim("height")) {
            (Some(w), Some(h)) if u64::from(w) * u64::from(h) == origins.len() as u64 => {
                width = Some(w);
                height = Some(h);
            }
            (Some(w), Some(h)) => log::warn!(
                "{}: width {w} × height {h} is not the ray count {}; image size ignored",
                meta_path.display(),
                origins.len()
            ),
            _ => {}
        }
    }
    Ok(Some(RayDump {
        origins,
        dirs,
        width,
        height,
    }))
}

/// Reads a whole file of little-endian f32 triples straight into a `Vec<Vec3>`;
/// its length must be a multiple of `unit` bytes (`what` says why in the error).
fn read_vec3s(path: &Path, unit: u64, what: &str) -> Result<Vec<Vec3>, SceneError> {
    let io = |error| SceneError::Io {
        path: path.to_path_buf(),
        error,
    };
    let mut file = File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    if len % unit != 0 {
        return Err(malformed(
            path,
            format!("{len} bytes is not a multiple of {unit} ({what}): truncated or not a dump"),
        ));
    }
    let count = usize::try_from(len / VEC3_BYTES).map_err(|_| {
        malformed(
            path,
            format!("{len} bytes does not fit this machine's address space"),
        )
    })?;
    let mut out = vec![Vec3::ZERO; count];
    file.read_exact(bytemuck::cast_slice_mut::<Vec3, u8>(&mut out))
        .map_err(io)?;
    // The dump is little-endian; swap on a big-endian host.
    #[cfg(target_endian = "big")]
    for v in &mut out {
        *v = Vec3::new(
            f32::from_bits(v.x.to_bits().swap_bytes()),
            f32::from_bits(v.y.to_bits().swap_bytes()),
            f32::from_bits(v.z.to_bits().swap_bytes()),
        );
    }
    Ok(out)
}

fn malformed(path: &Path, reason: String) -> SceneError {
    SceneError::Malformed {
        path: PathBuf::from(path),
        reason,
    }
}
