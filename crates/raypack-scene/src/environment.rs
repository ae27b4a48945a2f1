//! An image environment: the radiance arriving from every direction, as an equirectangular
//! (latitude–longitude) map read from Radiance `.hdr` or OpenEXR with `image`.
//!
//! Mapping: the top row looks up (+Y), the bottom row down; the image's centre column looks
//! along −Z (where a glTF camera looks), u grows with the angle from −Z towards +X:
//! `d = (sin θ sin φ, cos θ, −sin θ cos φ)` with `θ = π v`, `φ = 2π (u − ½)`.

use std::f32::consts::PI;
use std::path::Path;

use glam::{Vec2, Vec3};

use crate::SceneError;

/// Linear RGB radiance per texel, row-major from the top.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Environment {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub texels: Vec<[f32; 3]>,
}

impl Environment {
    /// Reads `path` (`.hdr`, `.exr`, or any format `image` reads, as linear values). A
    /// negative or non-finite texel is [`SceneError::Malformed`].
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let bytes = crate::read_file(path)?;
        let malformed = |reason: String| SceneError::Malformed {
            path: path.to_path_buf(),
            reason,
        };
        let img = image::load_from_memory(&bytes).map_err(|e| malformed(e.to_string()))?;
        let rgb = img.to_rgb32f();
        let (width, height) = rgb.dimensions();
        if width == 0 || height == 0 {
            return Err(malformed("the image is empty".into()));
        }
        let texels: Vec<[f32; 3]> = rgb.pixels().map(|p| p.0).collect();
        if let Some(i) = texels
            .iter()
            .position(|t| t.iter().any(|c| !(c.is_finite() && *c >= 0.0)))
        {
            return Err(malformed(format!(
                "texel ({}, {}) is {:?}: radiance must be finite and non-negative",
                i as u32 % width,
                i as u32 / width,
                texels[i]
            )));
        }
        let name = path.file_name().map_or_else(
            || "environment".into(),
            |n| n.to_string_lossy().into_owned(),
        );
        Ok(Self {
            name,
            width,
            height,
            texels,
        })
    }

    /// A map of one radiance everywhere (tests: it must render as the constant environment).
    pub fn constant(width: u32, height: u32, radiance: Vec3) -> Self {
        Self {
            name: "constant".into(),
            width,
            height,
            texels: vec![radiance.to_array(); (width * height) as usize],
        }
    }

    /// The map coordinates (u, v) in [0, 1]² of a unit direction.
    #[inline]
    pub fn uv(d: Vec3) -> Vec2 {
        let u = 0.5 + d.x.atan2(-d.z) * (0.5 / PI);
        let v = d.y.clamp(-1.0, 1.0).acos() * (1.0 / PI);
        Vec2::new(u, v)
    }

    /// The unit direction of map coordinates (u, v).
    #[inline]
    pub fn direction(uv: Vec2) -> Vec3 {
        let theta = PI * uv.y;
        let phi = 2.0 * PI * (uv.x - 0.5);
        let s = theta.sin();
        Vec3::new(s * phi.sin(), theta.cos(), -s * phi.cos())
    }

    /// The texel (column, row) that (u, v) falls in.
    #[inline]
    pub fn texel_of(&self, uv: Vec2) -> (u32, u32) {
        let clamp = |x: f32, n: u32| ((x * n as f32).max(0.0) as u32).min(n - 1);
        (clamp(uv.x, self.width), clamp(uv.y, self.height))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directions_and_coordinates_round_trip() {
        for d in [
            Vec3::new(0.3, 0.5, -0.8),
            Vec3::new(-0.9, -0.1, 0.2),
            Vec3::new(0.0, 0.2, 0.9),
        ] {
            let d = d.normalize();
            let back = Environment::direction(Environment::uv(d));
            assert!((back - d).length() < 1e-5, "{d} -> {back}");
        }
        assert!((Environment::uv(Vec3::NEG_Z) - Vec2::new(0.5, 0.5)).length() < 1e-6);
        assert!(Environment::uv(Vec3::Y).y < 1e-6);
    }
}
