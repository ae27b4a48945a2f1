//! The CPU path tracer: the reference the GPU wavefront is tested against, with the same
//! stages (`path_raygen`, `path_shade`, `path_accumulate`), the same sampler and the same
//! constants as `shaders/path_*.wgsl`, and `raypack_bvh`'s reference traversal for the
//! closest-hit and any-hit queries between them. Lanes that have finished leave the working
//! set (the GPU traces them as empty rays, which changes nothing).

use glam::{Vec2, Vec3};
use rayon::prelude::*;
use raypack_bvh::traverse::{AnyHit, intersect, intersect_filtered};
use raypack_bvh::{Hit, Ray};
use raypack_gpu::CameraParams;

use super::alpha::AlphaMask;
use super::bsdf::Bsdf;
use super::lights::{LIGHT_TRIANGLE, LightTable, light_pdf, material_of};
use super::material::{NO_TEXTURE, PathMaterial, eval, uv_at};
use super::sampling::{
    DIM_CAMERA, camera_ray_jittered, dim_bsdf, dim_light, power_heuristic, sample4,
};
use super::{
    PathParams, PathPixel, PathState, Progress, RR_START, frame_camera, pass_params, passes,
    resolve,
};
use crate::Error;
use crate::output::Image;
use crate::render::{Prepared, RenderOptions, surface};

/// A ray that hits nothing (empty interval): what finished lanes trace.
pub const EMPTY_RAY: Ray = Ray {
    origin: [0.0; 3],
    tmin: 0.0,
    dir: [0.0, 0.0, 1.0],
    tmax: 0.0,
};

/// The pixel (in the frame) and the sample a lane traces.
#[inline]
pub fn lane_pixel_sample(params: &PathParams, lane: u32) -> (u32, u32) {
    (
        lane % params.pixels,
        params.sample_base + lane / params.pixels,
    )
}

/// The sampler's pixel index: the pixel's index in the whole image.
#[inline]
pub fn sampler_pixel(params: &PathParams, pixel: u32) -> u32 {
    params.first_pixel + pixel
}

/// Stage 1: the camera ray of a lane (its pixel jittered) and a fresh path.
pub fn path_raygen(cam: &CameraParams, params: &PathParams, lane: u32) -> (PathState, Ray) {
    let (pixel, sample) = lane_pixel_sample(params, lane);
    let u = sample4(
        sampler_pixel(params, pixel),
        sample,
        DIM_CAMERA,
        params.seed,
    );
    let ray = camera_ray_jittered(cam, pixel % params.width, pixel / params.width, u[0], u[1]);
    let state = PathState {
        throughput: [1.0; 3],
        alive: 1,
        hit_t: f32::INFINITY,
        rays: 1,
        ..Default::default()
    };
    (state, ray)
}

fn add(a: &mut [f32; 3], b: Vec3) {
    *a = (Vec3::from_array(*a) + b).to_array();
}

/// Stage 2, one lane: applies the previous shadow ray's verdict (`blocked`), then shades the
/// hit of the lane's `ray` — emission (MIS-weighted against light sampling unless the ray
/// came from the camera), one light sample (next-event estimation), one sample of the glTF
/// BSDF ([`Bsdf`]), Russian roulette — and returns the next path ray and the shadow ray (each
/// [`EMPTY_RAY`] when there is none).
#[expect(
    clippy::too_many_arguments,
    reason = "the WGSL twin's bindings, passed explicitly"
)]
pub fn path_shade(
    p: &Prepared,
    table: &LightTable,
    params: &PathParams,
    lane: u32,
    st: &mut PathState,
    ray: &Ray,
    hit: &Hit,
    blocked: bool,
) -> (Ray, Ray) {
    if !blocked {
        add(&mut st.radiance, Vec3::from_array(st.nee));
    }
    st.nee = [0.0; 3];
    if st.alive == 0 {
        return (EMPTY_RAY, EMPTY_RAY);
    }
    let beta = Vec3::from_array(st.throughput);
    if !hit.is_hit() {
        let env = match &table.env {
            Some(env) => {
                let d = ray.d().normalize();
                let w = if st.pdf > 0.0 {
                    power_heuristic(st.pdf, table.env_select * env.pdf(d))
                } else {
                    1.0
                };
                env.radiance(d) * w
            }
            None => Vec3::from_array(params.env),
        };
        add(&mut st.radiance, beta * env);
        st.alive = 0;
        return (EMPTY_RAY, EMPTY_RAY);
    }
    let (pixel, sample) = lane_pixel_sample(params, lane);
    let pixel = sampler_pixel(params, pixel);
    let s = surface(p, ray, hit);
    let prim = hit.prim as usize;
    let [v0, v1, v2] = p.tris[prim];
    let ng_raw = (v1 - v0).cross(v2 - v0).normalize_or_zero();
    let m = &table.materials[material_of(p, prim)];
    let at = |m: &PathMaterial, prim: usize, b1: f32, b2: f32| {
        let uv = if table.texture_slots.is_empty() {
            Vec2::ZERO
        } else {
            uv_at(p, prim, b1, b2)
        };
        eval(m, &table.texture_slots, &p.scene.textures, uv)
    };
    let sp = at(m, prim, hit.u, hit.v);
    let d = ray.d();
    if st.depth == 0 {
        st.albedo = sp.base_color.to_array();
        st.normal = s.ns.to_array();
        st.hit_t = hit.t * d.length();
    }

    // Emission, on the side the normal points to unless double-sided.
    let cos_e = ng_raw.dot(d);
    if sp.emission.max_element() > 0.0 && (cos_e < 0.0 || m.double_sided != 0) {
        let w = if st.pdf > 0.0 {
            power_heuristic(st.pdf, light_pdf(m.light_density, hit.t, cos_e.abs()))
        } else {
            1.0
        };
        add(&mut st.radiance, beta * sp.emission * w);
    }
    st.depth += 1;
    if st.depth > params.max_bounces {
        st.alive = 0;
        return (EMPTY_RAY, EMPTY_RAY);
    }
    let bsdf = Bsdf {
        base_color: sp.base_color,
        metallic: sp.metallic,
        roughness: sp.roughness,
        specular: m.specular,
    };
    let wo = -d.normalize();

    // Next-event estimation: one light sample, MIS-weighted against the BSDF's density.
    let ul = sample4(pixel, sample, dim_light(st.depth), params.seed);
    let mut shadow = EMPTY_RAY;
    if let Some(ls) = table.sample(s.position, [ul[0], ul[1], ul[2]]) {
        let cos = s.ns.dot(ls.wi);
        if cos > 0.0 && s.ng.dot(ls.wi) > 0.0 && ls.pdf > 0.0 {
            let l = &table.lights[ls.light as usize];
            let mut li = ls.li;
            if l.kind == LIGHT_TRIANGLE {
                let lm = &table.materials[l.material as usize];
                if lm.emissive_texture != NO_TEXTURE {
                    li = at(lm, l.prim as usize, ls.bary[0], ls.bary[1]).emission;
                }
            }
            if li.max_element() > 0.0 {
                let w = if ls.delta {
                    1.0
                } else {
                    power_heuristic(ls.pdf, bsdf.pdf(s.ns, wo, ls.wi))
                };
                let f = bsdf.eval(s.ns, wo, ls.wi);
                st.nee = (beta * f * li * (cos * w / ls.pdf)).to_array();
                shadow = ls.shadow;
                st.rays += 1;
            }
        }
    }

    // BSDF sample about the shading normal, kept above the surface.
    let ub = sample4(pixel, sample, dim_bsdf(st.depth), params.seed);
    let wi = bsdf.sample(s.ns, wo, [ub[0], ub[1], ub[2]]);
    let cos = s.ns.dot(wi);
    let pdf = bsdf.pdf(s.ns, wo, wi);
    let mut alive = cos > 0.0 && s.ng.dot(wi) > 0.0 && pdf > 0.0;
    let mut beta = if alive {
        beta * bsdf.eval(s.ns, wo, wi) * (cos / pdf)
    } else {
        Vec3::ZERO
    };
    st.pdf = pdf;
    if st.depth >= RR_START {
        let survive = beta.max_element().min(1.0);
        alive = alive && ul[3] < survive;
        if alive {
            beta /= survive;
        }
    }
    st.throughput = beta.to_array();
    st.alive = u32::from(alive);
    let next = if alive {
        st.rays += 1;
        Ray::new(s.position, wi, 0.0, f32::INFINITY)
    } else {
        EMPTY_RAY
    };
    (next, shadow)
}

/// Stage 3, one pixel: adds the pass's lanes of `pixel` to its sums (the first sample of the
/// frame starts them afresh and sets the depth).
pub fn path_accumulate(params: &PathParams, pixel: u32, states: &[PathState], sum: &mut PathPixel) {
    for k in 0..params.samples {
        let st = &states[(k * params.pixels + pixel) as usize];
        if params.sample_base + k == 0 {
            *sum = PathPixel {
                depth: st.hit_t,
                ..Default::default()
            };
        }
        add(&mut sum.color, Vec3::from_array(st.radiance));
        add(&mut sum.albedo, Vec3::from_array(st.albedo));
        add(&mut sum.normal, Vec3::from_array(st.normal));
    }
}

/// Lanes traced together: each chunk's working set stays in cache, and chunks run in
/// parallel.
pub const CPU_CHUNK: usize = 1 << 14;

/// One lane in flight on the CPU.
struct Lane {
    id: u32,
    st: PathState,
    ray: Ray,
    shadow: Ray,
    blocked: bool,
}

/// Renders a path-traced frame on the CPU (all cores), calling `progress` after each pass.
pub fn render(p: &Prepared, opts: &RenderOptions, progress: Progress<'_>) -> Result<Image, Error> {
    render_rows(p, opts, 0..opts.height, progress)
}

/// Rows `rows` of the frame [`render`] draws: the same paths, bit for bit (the sampler hashes
/// whole-image pixel indices).
pub fn render_rows(
    p: &Prepared,
    opts: &RenderOptions,
    rows: std::ops::Range<u32>,
    progress: Progress<'_>,
) -> Result<Image, Error> {
    Ok(render_rows_counted(p, opts, rows, progress)?.0)
}

/// [`render_rows`] and the rays it traced (camera, path and shadow rays; finished lanes
/// trace none), which the GPU's `path_accumulate` counts too.
pub fn render_rows_counted(
    p: &Prepared,
    opts: &RenderOptions,
    rows: std::ops::Range<u32>,
    progress: Progress<'_>,
) -> Result<(Image, u64), Error> {
    let (cam, n) = frame_camera(p, opts, rows)?;
    let path = &opts.path;
    let table = LightTable::new(p);
    let info = table.info();
    let mask = AlphaMask::new(p);
    let mut sums = vec![PathPixel::default(); n as usize];
    let mut states = Vec::new();
    let mut rays = 0u64;
    for pass in passes(u64::from(n), path.spp) {
        let params = pass_params(&cam, path, &info, pass);
        states.clear();
        states.resize(params.lanes as usize, PathState::default());
        states
            .par_chunks_mut(CPU_CHUNK)
            .enumerate()
            .for_each(|(c, out)| {
                let first = (c * CPU_CHUNK) as u32;
                trace_lanes(p, &table, mask.as_ref(), &cam, &params, opts, first, out);
            });
        sums.par_iter_mut()
            .enumerate()
            .for_each(|(px, s)| path_accumulate(&params, px as u32, &states, s));
        rays += states.iter().map(|s| u64::from(s.rays)).sum::<u64>();
        progress(pass.0 + pass.1, path.spp);
    }
    Ok((resolve(&sums, cam.width, cam.height, path.spp), rays))
}

/// Traces lanes `first..first + out.len()` of a pass to their end, bounce by bounce as the
/// GPU does (closest hits, `path_shade`, shadow rays; through the holes of `mask`), and stores their final states in
/// `out`. A lane leaves the working set once it has ended and its last shadow ray is
/// resolved.
#[expect(
    clippy::too_many_arguments,
    reason = "the scene's tables and the pass's constants, passed explicitly"
)]
fn trace_lanes(
    p: &Prepared,
    table: &LightTable,
    mask: Option<&AlphaMask>,
    cam: &CameraParams,
    params: &PathParams,
    opts: &RenderOptions,
    first: u32,
    out: &mut [PathState],
) {
    let mut work: Vec<Lane> = (first..first + out.len() as u32)
        .map(|id| {
            let (st, ray) = path_raygen(cam, params, id);
            Lane {
                id,
                st,
                ray,
                shadow: EMPTY_RAY,
                blocked: false,
            }
        })
        .collect();
    let mut rays = Vec::with_capacity(work.len());
    for bounce in 0..=params.max_bounces {
        if work.is_empty() {
            break;
        }
        rays.clear();
        rays.extend(work.iter().map(|w| w.ray));
        let hits = match mask {
            Some(m) => intersect_filtered(&p.bvh, &p.tris, &rays, &opts.trace, &|prim, u, v| {
                m.passes(p, prim, u, v)
            }),
            None => intersect(&p.bvh, &p.tris, &rays, &opts.trace),
        };
        for (w, hit) in work.iter_mut().zip(&hits) {
            let (next, shadow) =
                path_shade(p, table, params, w.id, &mut w.st, &w.ray, hit, w.blocked);
            w.ray = next;
            w.shadow = shadow;
        }
        if bounce < params.max_bounces {
            rays.clear();
            rays.extend(work.iter().map(|w| w.shadow));
            let any = AnyHit(opts.trace);
            let verdict = match mask {
                Some(m) => intersect_filtered(&p.bvh, &p.tris, &rays, &any, &|prim, u, v| {
                    m.passes(p, prim, u, v)
                }),
                None => intersect(&p.bvh, &p.tris, &rays, &any),
            };
            for (w, blocked) in work.iter_mut().zip(verdict) {
                w.blocked = blocked;
            }
        }
        work.retain(|w| {
            let pending = w.st.alive != 0 || w.st.nee != [0.0; 3];
            if !pending {
                out[(w.id - first) as usize] = w.st;
            }
            pending
        });
    }
    for w in work {
        out[(w.id - first) as usize] = w.st;
    }
}
