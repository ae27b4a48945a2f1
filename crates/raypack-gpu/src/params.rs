//! Uniform structs shared with WGSL (twins in `shaders/types.wgsl`, pinned by
//! `tests/layout.rs`).

use bytemuck::{Pod, Zeroable};
use glam::{DVec3, Vec3};
use raypack_bvh::Ray;

/// Per-dispatch constants of the traversal kernels.
///
/// `repr(C)`, `Pod`, 32 bytes. WGSL twin: `TraceParams` in `shaders/types.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct TraceParams {
    /// Rays in the ray buffer (unused for camera rays).
    pub ray_count: u32,
    pub node_count: u32,
    /// Loop iterations after which a ray (single) or packet gives up with an error flag.
    pub iteration_cap: u32,
    /// Nodes per node-buffer chunk.
    pub node_chunk_len: u32,
    /// Triangles per triangle-buffer chunk.
    pub tri_chunk_len: u32,
    pub tri_count: u32,
    pub pad0: u32,
    pub pad1: u32,
}
const _: () = assert!(size_of::<TraceParams>() == 32);

impl TraceParams {
    /// The constants of a traversal of `ray_count` rays over `scene`.
    pub(crate) fn for_scene(scene: &crate::GpuScene, ray_count: u32) -> Self {
        Self {
            ray_count,
            node_count: scene.node_count,
            iteration_cap: scene.iteration_cap(),
            node_chunk_len: scene.node_chunk_len,
            tri_chunk_len: scene.tri_chunk_len,
            tri_count: scene.tri_count,
            pad0: 0,
            pad1: 0,
        }
    }
}

/// A pinhole camera for rays generated on the GPU, as in `shared/peers/scene.py`'s
/// `camera_rays`: pixel `(i, j)` (column, row from the top) looks along
/// `normalize(forward + sx * right + sy * up)` with `sx = 2 (i + 0.5) / width - 1` and
/// `sy = 1 - 2 (j + 0.5) / height`; `right` is scaled by `tan(fov_y / 2) * width / height` and
/// `up` by `tan(fov_y / 2)`. Ray index `j * width + i`; `tmin = 0`, `tmax = +inf`.
///
/// A camera may cover only a band of its image ([`band`](Self::band)): its `height` rows are
/// rows `first_row ..` of a `full_height`-row image, and its row `j` gets the ray of image row
/// `first_row + j` in the same `f32` operations, so a band's rays are bit for bit those rows
/// of the whole image. A whole image has `first_row = 0` and `full_height = height`.
///
/// `repr(C)`, `Pod`, 64 bytes. WGSL twin: `CameraParams` in `shaders/types.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct CameraParams {
    pub eye: [f32; 3],
    pub width: u32,
    /// Unit forward vector.
    pub forward: [f32; 3],
    pub height: u32,
    /// Unit right vector × `tan(fov_y / 2) * aspect`.
    pub right: [f32; 3],
    /// The image row this camera's row 0 is.
    pub first_row: u32,
    /// Unit true-up vector × `tan(fov_y / 2)`.
    pub up: [f32; 3],
    /// Rows of the whole image (`sy` is relative to them).
    pub full_height: u32,
}
const _: () = assert!(size_of::<CameraParams>() == 64);

impl CameraParams {
    /// The default framing of a box, the camera of `shared/peers/scene.py` (so that `raw:`
    /// peer dumps and our own framing agree): the eye in direction `FRAME_OFFSET` (normalised)
    /// from the box centre, [`FRAME_DISTANCE`](Self::FRAME_DISTANCE) box diagonals away,
    /// looking at the centre with +Y up and a [`FRAME_VFOV_DEG`](Self::FRAME_VFOV_DEG)
    /// vertical field of view ([`frame_eye`](Self::frame_eye)).
    pub const FRAME_OFFSET: Vec3 = Vec3::new(0.6, 0.4, 1.0);
    /// Eye distance of the default framing, in bounding-box diagonals.
    pub const FRAME_DISTANCE: f32 = 1.6;
    /// Vertical field of view of the default framing, in degrees.
    pub const FRAME_VFOV_DEG: f32 = 45.0;

    /// The eye of the default framing ([`FRAME_OFFSET`](Self::FRAME_OFFSET)) at `distance`
    /// from the box centre `centre`.
    pub fn frame_eye(centre: Vec3, distance: f32) -> Vec3 {
        centre + Self::FRAME_OFFSET.normalize() * distance
    }

    /// A camera at `eye` looking at `target`, `up` the approximate up vector, vertical field of
    /// view `yfov` (radians), image `width × height`. Computed in `f64`, stored in `f32`.
    pub fn look_at(eye: Vec3, target: Vec3, up: Vec3, yfov: f32, width: u32, height: u32) -> Self {
        let (eye, target, up) = (eye.as_dvec3(), target.as_dvec3(), up.as_dvec3());
        let f = (target - eye).normalize_or_zero();
        let r = f.cross(up).normalize_or_zero();
        let u = r.cross(f);
        let th = (f64::from(yfov) / 2.0).tan();
        let aspect = f64::from(width) / f64::from(height.max(1));
        Self::from_basis(eye, f, r * th * aspect, u * th, width, height)
    }

    /// The default framing ([`FRAME_OFFSET`](Self::FRAME_OFFSET)) of the box `(bmin, bmax)`:
    /// eye at `c + normalize(0.6, 0.4, 1.0) · 1.6 · diag`, looking at the centre, +Y up, 45° fov.
    pub fn peer(bmin: Vec3, bmax: Vec3, width: u32, height: u32) -> Self {
        let c = (bmin + bmax) * 0.5;
        let eye = Self::frame_eye(c, Self::FRAME_DISTANCE * (bmax - bmin).length());
        let yfov = Self::FRAME_VFOV_DEG.to_radians();
        Self::look_at(eye, c, Vec3::Y, yfov, width, height)
    }

    fn from_basis(eye: DVec3, f: DVec3, r: DVec3, u: DVec3, width: u32, height: u32) -> Self {
        Self {
            eye: eye.as_vec3().to_array(),
            width,
            forward: f.as_vec3().to_array(),
            height,
            right: r.as_vec3().to_array(),
            first_row: 0,
            up: u.as_vec3().to_array(),
            full_height: height,
        }
    }

    /// The band of `rows` image rows from `first_row` (counted in this camera's image, which
    /// may itself be a band): the same rays as those rows of the whole image. The caller keeps
    /// the band inside the image.
    pub fn band(&self, first_row: u32, rows: u32) -> Self {
        Self {
            first_row: self.first_row + first_row,
            height: rows,
            ..*self
        }
    }

    /// The ray the GPU generates for pixel `(i, j)` (`j` counted from [`first_row`](Self::first_row)),
    /// computed on the CPU in the same `f32` operations as `camera_ray` in
    /// `shaders/ray_source.wgsl` (a GPU's `normalize` may still differ by an ulp or so).
    pub fn ray(&self, i: u32, j: u32) -> Ray {
        let sx = 2.0 * (i as f32 + 0.5) / self.width as f32 - 1.0;
        let sy = 1.0 - 2.0 * ((self.first_row + j) as f32 + 0.5) / self.full_height as f32;
        let d = (Vec3::from_array(self.forward)
            + sx * Vec3::from_array(self.right)
            + sy * Vec3::from_array(self.up))
        .normalize();
        Ray::new(Vec3::from_array(self.eye), d, 0.0, f32::INFINITY)
    }

    /// All `width × height` rays, row-major from the top row ([`CameraParams::ray`]).
    pub fn rays(&self) -> Vec<Ray> {
        (0..self.height)
            .flat_map(|j| (0..self.width).map(move |i| self.ray(i, j)))
            .collect()
    }

    /// `width × height`.
    pub fn pixel_count(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }
}
