//! Pinhole cameras: from the scene file, framed from the bounds, or overridden by the user.

use glam::Vec3;
use raypack_bvh::Ray;
use raypack_gpu::CameraParams;
use raypack_scene::Scene;

/// What the user sets of the camera; everything left `None` comes from the scene's camera or
/// the default framing.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CameraOverrides {
    pub eye: Option<Vec3>,
    pub look_at: Option<Vec3>,
    pub up: Option<Vec3>,
    /// Vertical field of view in degrees.
    pub fov_deg: Option<f32>,
    /// Frame the bounds tightly so that the object fills the image (most rays hit) instead of
    /// the peers' framing.
    pub fill: bool,
}

/// A pinhole camera, with its orthonormal frame precomputed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeCamera {
    pub eye: Vec3,
    /// Unit forward direction.
    pub forward: Vec3,
    /// Unit right direction.
    pub right: Vec3,
    /// Unit true-up direction.
    pub up: Vec3,
    /// tan(vfov / 2).
    pub tan_half_fov: f32,
}

impl PinholeCamera {
    pub fn look_at(eye: Vec3, target: Vec3, up: Vec3, vfov_deg: f32) -> Self {
        let forward = (target - eye).normalize_or(Vec3::NEG_Z);
        let mut right = forward.cross(up);
        if right.length_squared() < 1e-12 {
            // Looking along `up`: pick any perpendicular.
            right = forward.any_orthonormal_vector();
        }
        let right = right.normalize();
        let up = right.cross(forward);
        Self {
            eye,
            forward,
            right,
            up,
            tan_half_fov: (vfov_deg.to_radians() * 0.5).tan(),
        }
    }

    /// The scene's own camera if it has one, else the default framing of its bounds
    /// ([`CameraParams::FRAME_OFFSET`]); then overrides.
    pub fn for_scene(scene: &Scene, ov: &CameraOverrides) -> Self {
        Self::for_bounds(scene, scene.bounds(), ov)
    }

    /// As [`PinholeCamera::for_scene`], with the bounds from the prepared scene's BVH root
    /// (no walk over the triangles: cheap enough for every frame).
    pub fn for_prepared(p: &crate::Prepared, ov: &CameraOverrides) -> Self {
        Self::for_bounds(&p.scene, p.bounds(), ov)
    }

    /// The camera for `scene` (its first camera, or a default framing) framed on `bounds`.
    pub fn for_bounds(scene: &Scene, bounds: Option<(Vec3, Vec3)>, ov: &CameraOverrides) -> Self {
        let (lo, hi) = bounds.unwrap_or((Vec3::splat(-1.0), Vec3::splat(1.0)));
        let c = (lo + hi) * 0.5;
        let diag = (hi - lo).length().max(f32::MIN_POSITIVE);
        let (mut eye, mut target, mut up, mut fov) = match (scene.cameras.first(), ov.fill) {
            (Some(cam), false) => (cam.eye, cam.target, cam.up, cam.yfov.to_degrees()),
            _ => {
                let fov = CameraParams::FRAME_VFOV_DEG;
                // Fill: the bounding sphere (radius diag/2) just fits the vertical field of view.
                let dist = if ov.fill {
                    0.5 * diag / (fov.to_radians() * 0.5).sin() * 0.8
                } else {
                    CameraParams::FRAME_DISTANCE * diag
                };
                (CameraParams::frame_eye(c, dist), c, Vec3::Y, fov)
            }
        };
        if let Some(e) = ov.eye {
            eye = e;
        }
        if let Some(t) = ov.look_at {
            target = t;
        }
        if let Some(u) = ov.up {
            up = u;
        }
        if let Some(f) = ov.fov_deg {
            fov = f;
        }
        Self::look_at(eye, target, up, fov)
    }

    /// The camera as the GPU kernels take it (`raypack_gpu::CameraParams`): pixel-centre rays
    /// exactly like `shared/peers/scene.py`'s `camera_rays`.
    pub fn params(&self, w: u32, h: u32) -> CameraParams {
        let yfov = 2.0 * self.tan_half_fov.atan();
        CameraParams::look_at(self.eye, self.eye + self.forward, self.up, yfov, w, h)
    }

    /// All primary rays of a `w`×`h` image, row-major, top row first: the same rays, computed
    /// in the same f32 operations, as the GPU generates from [`PinholeCamera::params`].
    pub fn rays(&self, w: u32, h: u32) -> Vec<Ray> {
        self.params(w, h).rays()
    }
}
