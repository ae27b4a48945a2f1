//! Path tracing: unidirectional paths over glTF metallic-roughness surfaces ([`bsdf`]; plain
//! Lambertian for materials without a specular lobe), textured ([`material`]), with
//! next-event estimation to the scene's lights and environment map ([`env`](mod@env)), combined with BSDF sampling by multiple importance sampling (Veach &
//! Guibas, "Optimally Combining Sampling Techniques for Monte Carlo Rendering", SIGGRAPH 1995:
//! the power heuristic), and Russian roulette after [`RR_START`] bounces.
//!
//! Units as in pbrt and Mitsuba: emission is radiance (an emitter of radiance L seen head-on
//! gives the pixel value L), the Lambertian reflectance is the base colour, punctual lights
//! carry intensity (point, spot) or irradiance (directional), and `env` is the constant
//! radiance of every ray that leaves the scene. Emitters emit on the side their geometric
//! normal points to unless their material is double-sided; surfaces reflect on both sides.
//!
//! Both backends run the same wavefront, stage for stage ([`cpu`] mirrors
//! `shaders/path_*.wgsl`, function for function): `path_raygen` makes one camera ray per
//! lane (a lane is one sample of one pixel), then per bounce the closest-hit kernel traces the
//! path rays, `path_shade` adds emission, writes one shadow ray (next-event estimation) and the
//! next path ray, and the any-hit kernel traces the shadow rays, whose verdict the next
//! `path_shade` applies; `path_accumulate` sums each pixel's lanes. Wavefront rather than one
//! megakernel: the traversal stays in the existing, measured kernels.
//!
//! Randomness is a hash of (pixel, sample, dimension, seed) ([`sampling::sample4`]), so an
//! image depends on the seed and the sample count only, and the first `n` samples of a longer
//! render are exactly an `n`-sample render (progressive refinement).

pub mod alpha;
pub mod bsdf;
pub mod compose;
pub mod cpu;
pub mod env;
pub mod gpu;
pub mod lights;
pub mod material;
pub mod sampling;
pub mod tonemap;

use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use raypack_gpu::CameraParams;

use crate::Error;
use crate::camera::PinholeCamera;
use crate::output::Image;
use crate::render::{Prepared, RenderOptions};

/// Bounces before Russian roulette may end a path (pbrt-v4 starts at 1, Mitsuba at 5; 3
/// keeps the first indirect bounces, which carry most of the colour bleeding, noise-free of it).
pub const RR_START: u32 = 3;
/// The most bounces a path may take: each is one pass of the wavefront on the GPU.
pub const MAX_BOUNCES: u32 = 1024;
/// Lanes (pixel samples in flight) per pass: enough to fill a large GPU; small images run
/// several samples of every pixel in one pass.
pub const TARGET_LANES: u64 = 1 << 20;

/// What a path-traced frame needs beyond the shared [`crate::RenderOptions`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathOptions {
    /// Samples (paths) per pixel.
    pub spp: u32,
    /// Scattering events per path: 0 shows emitters only, 1 is direct lighting.
    pub max_bounces: u32,
    /// Seed of the sampler: the same seed gives the same image.
    pub seed: u32,
    /// Constant environment radiance, linear RGB.
    pub env: Vec3,
}

impl Default for PathOptions {
    fn default() -> Self {
        Self {
            spp: 64,
            max_bounces: 16,
            seed: 0,
            env: Vec3::ZERO,
        }
    }
}

impl PathOptions {
    /// Rejects values no render can use.
    pub fn check(&self) -> Result<(), Error> {
        if self.spp == 0 {
            return Err(Error::InvalidOption(
                "samples per pixel must be at least 1".into(),
            ));
        }
        if self.max_bounces > MAX_BOUNCES {
            return Err(Error::InvalidOption(format!(
                "at most {MAX_BOUNCES} bounces, got {}",
                self.max_bounces
            )));
        }
        if !(self.env.is_finite() && self.env.min_element() >= 0.0) {
            return Err(Error::InvalidOption(format!(
                "the environment radiance must be finite and non-negative, got {}",
                self.env
            )));
        }
        Ok(())
    }
}

/// Called after each pass with (samples done, samples in total).
pub type Progress<'a> = &'a (dyn Fn(u32, u32) + Sync);

/// The state of one lane between stages. `repr(C)`, `Pod`, 80 bytes. WGSL twin: `PathState`
/// in `shaders/path_common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PathState {
    /// Path throughput: BSDF · cos / pdf, over Russian-roulette survival, so far.
    pub throughput: [f32; 3],
    /// Solid-angle pdf of the BSDF sample that made the current ray; 0 for a camera ray
    /// (whose emitter hits take no MIS weight).
    pub pdf: f32,
    /// Radiance gathered so far.
    pub radiance: [f32; 3],
    /// Surface hits shaded so far.
    pub depth: u32,
    /// Contribution of the pending shadow ray, added if it is unoccluded.
    pub nee: [f32; 3],
    /// 1 while the lane's ray continues the path.
    pub alive: u32,
    /// Base colour at the first hit (AOV).
    pub albedo: [f32; 3],
    /// Distance to the first hit, `+inf` on a miss (AOV).
    pub hit_t: f32,
    /// Shading normal at the first hit, facing the camera (AOV).
    pub normal: [f32; 3],
    /// Rays this lane has traced: its camera ray, then each path and shadow ray it cast.
    pub rays: u32,
}
const _: () = assert!(size_of::<PathState>() == 80);

/// Per-pass constants. `repr(C)`, `Pod`, 64 bytes. WGSL twin: `PathParams`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PathParams {
    pub width: u32,
    pub height: u32,
    pub pixels: u32,
    /// Lanes of this pass: `pixels × samples`.
    pub lanes: u32,
    /// Index of the pass's first sample.
    pub sample_base: u32,
    /// Samples of every pixel this pass traces.
    pub samples: u32,
    pub max_bounces: u32,
    pub seed: u32,
    pub env: [f32; 3],
    pub light_count: u32,
    /// Index in the whole image of this frame's first pixel (a band of rows starts past 0):
    /// the sampler hashes whole-image indices, so a band is bit for bit those rows of the
    /// whole image.
    pub first_pixel: u32,
    /// The environment map's size (0 without one) and its light's selection probability.
    pub env_width: u32,
    pub env_height: u32,
    pub env_select: f32,
}
const _: () = assert!(size_of::<PathParams>() == 64);

/// One pixel's sums over its samples. `repr(C)`, `Pod`, 48 bytes. WGSL twin: `PathPixel`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PathPixel {
    pub color: [f32; 3],
    /// First-hit distance of sample 0.
    pub depth: f32,
    pub albedo: [f32; 3],
    pub pad0: f32,
    pub normal: [f32; 3],
    pub pad1: f32,
}
const _: () = assert!(size_of::<PathPixel>() == 48);

/// Samples of every pixel per pass so that a pass holds about [`TARGET_LANES`] lanes.
pub fn samples_per_pass(pixels: u64, spp: u32) -> u32 {
    let k = TARGET_LANES.div_ceil(pixels.max(1));
    k.clamp(1, u64::from(spp.max(1))) as u32
}

/// The passes of an `spp`-sample frame: (first sample, samples) each.
pub fn passes(pixels: u64, spp: u32) -> Vec<(u32, u32)> {
    let k = samples_per_pass(pixels, spp);
    (0..spp.div_ceil(k))
        .map(|i| (i * k, k.min(spp - i * k)))
        .collect()
}

/// The constants of one pass over `camera`'s pixels (a whole image or a band of it).
pub fn pass_params(
    camera: &CameraParams,
    opts: &PathOptions,
    lights: &lights::LightInfo,
    (sample_base, samples): (u32, u32),
) -> PathParams {
    let lights::LightInfo {
        light_count,
        env_width,
        env_height,
        env_select,
    } = *lights;
    let (width, height) = (camera.width, camera.height);
    let pixels = width * height;
    PathParams {
        width,
        height,
        pixels,
        lanes: pixels * samples,
        sample_base,
        samples,
        max_bounces: opts.max_bounces,
        seed: opts.seed,
        env: opts.env.to_array(),
        light_count,
        first_pixel: camera.first_row * width,
        env_width,
        env_height,
        env_select,
    }
}

/// The image from the per-pixel sums of `spp` samples: means of colour and albedo, the
/// normalised mean normal, the depth of sample 0.
pub fn resolve(sums: &[PathPixel], width: u32, height: u32, spp: u32) -> Image {
    let inv = 1.0 / spp.max(1) as f32;
    let scale = |v: [f32; 3]| (Vec3::from_array(v) * inv).to_array();
    let mut image = Image::new(width, height);
    image.albedo = vec![[0.0; 3]; image.color.len()];
    for (i, s) in sums.iter().enumerate() {
        image.color[i] = scale(s.color);
        image.depth[i] = s.depth;
        image.normal[i] = Vec3::from_array(s.normal).normalize_or_zero().to_array();
        image.albedo[i] = scale(s.albedo);
    }
    image
}

/// The camera of rows `rows` of the frame `opts`, after checking the options; its pixel
/// count fits lane indices (32-bit) and whole-image pixel indices do too.
pub(crate) fn frame_camera(
    p: &Prepared,
    opts: &RenderOptions,
    rows: std::ops::Range<u32>,
) -> Result<(CameraParams, u32), Error> {
    opts.check()?;
    opts.path.check()?;
    crate::tile::check_rows(&rows, opts.height)?;
    let camera = PinholeCamera::for_prepared(p, &opts.camera)
        .params(opts.width, opts.height)
        .band(rows.start, rows.len() as u32);
    let (width, height) = (opts.width, opts.height);
    let n = u64::from(width) * u64::from(height);
    // A pass holds fewer than `pixels + TARGET_LANES` lanes, all indexed in 32 bits.
    u32::try_from(n + TARGET_LANES)
        .map_err(|_| Error::InvalidOption(format!("{width}x{height} has too many pixels")))?;
    Ok((camera, camera.width * camera.height))
}
