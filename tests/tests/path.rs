//! The path tracer converges to the right answer, on both backends, and its first image
//! looks ray-traced. Each test fails a biased renderer:
//!
//! - white furnace: inside a closed sphere of albedo a emitting L, every pixel is
//!   `L + L·a/(1−a)` (the reflected part `L·a/(1−a)`), and `L·Σ_{k≤B} a^k` for B bounces; a
//!   white sphere under a uniform environment disappears;
//! - direct light: a plane under an area light shows `ρ/π · E` with `E` from Lambert's
//!   polygon formula, and under punctual lights `ρ/π · I cos θ / d²`;
//! - the GPU and the CPU agree in the mean within 3 standard errors at different seeds, and a
//!   GPU render missing one bounce does not;
//! - the RMSE against a high-spp reference falls as 1/√spp (±20 %) over 4…256 spp;
//! - the default Cornell box render has contact shadows, penumbrae and colour bleeding.
//!
//! Small images keep the whole file within seconds. A missing GPU adapter fails unless
//! `RAYPACK_GPU_TESTS=off`.

use glam::Vec3;
use raypack::bvh::build::BuildConfig;
use raypack::bvh::traverse::intersect_brute_force;
use raypack::gpu::{ContextOptions, GpuContext, Kernel, TraceOptions};
use raypack::path::PathOptions;
use raypack::path::sampling::camera_ray_jittered;
use raypack::scene::{Light, LightKind, Material, Scene};
use raypack::{CameraOverrides, GpuRenderer, Image, PinholeCamera, Prepared, RenderOptions};
use raypack::{Shading, render_cpu};

fn context() -> Option<GpuContext> {
    if std::env::var("RAYPACK_GPU_TESTS").is_ok_and(|v| v == "off") {
        eprintln!("RAYPACK_GPU_TESTS=off: skipping the GPU path tests");
        return None;
    }
    match GpuContext::new(&ContextOptions::default()) {
        Ok(c) => Some(c),
        Err(e) => panic!(
            "no GPU adapter ({e}); install lavapipe (mesa-vulkan-drivers) or set RAYPACK_GPU_TESTS=off"
        ),
    }
}

fn options(size: u32, path: PathOptions, camera: CameraOverrides) -> RenderOptions {
    RenderOptions {
        width: size,
        height: size,
        shading: Shading::Path,
        path,
        camera,
        ..Default::default()
    }
}

fn cpu(p: &Prepared, o: &RenderOptions) -> Image {
    render_cpu(p, o).expect("CPU path render")
}

fn gpu(ctx: &GpuContext, p: &Prepared, o: &RenderOptions) -> Image {
    GpuRenderer::new(ctx, p, Kernel::Single, TraceOptions::default())
        .and_then(|r| r.render(p, o))
        .expect("GPU path render")
}

/// Mean and standard error of independent values.
fn mean_se(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// Per pixel, the mean of the three channels.
fn grey(image: &Image) -> Vec<f64> {
    image
        .color
        .iter()
        .map(|c| c.iter().map(|&x| f64::from(x)).sum::<f64>() / 3.0)
        .collect()
}

fn lambertian(name: &str, albedo: f32, emission: f32, double_sided: bool) -> Material {
    Material {
        name: name.into(),
        base_color: Vec3::splat(albedo),
        emission: Vec3::splat(emission),
        double_sided,
    }
}

/// A closed icosphere (flat normals: shading normals would bend the energy balance) of one
/// material, the camera at its centre.
fn furnace_sphere(albedo: f32, emission: f32) -> (Prepared, CameraOverrides) {
    let mut s = raypack::scene::generate::sphere(2, 1.0, Vec3::ZERO);
    s.normals = None;
    s.materials = vec![lambertian("furnace", albedo, emission, true)];
    s.material_ids = Some(vec![0; s.indices.len()]);
    let cam = CameraOverrides {
        eye: Some(Vec3::ZERO),
        look_at: Some(Vec3::Z),
        up: Some(Vec3::Y),
        fov_deg: Some(90.0),
        fill: false,
    };
    (Prepared::new(s, &BuildConfig::balanced()), cam)
}

/// Asserts that the image mean is `want` within 4 standard errors (pixels are independent).
fn assert_mean(image: &Image, want: f64, what: &str) {
    let (mean, se) = mean_se(&grey(image));
    assert!(
        (mean - want).abs() <= 4.0 * se + 1e-5 * want,
        "{what}: mean {mean:.5} ± {se:.5}, expected {want:.5}"
    );
}

#[test]
fn white_furnace_converges_to_the_geometric_series() {
    let (a, l) = (0.5f32, 1.0f32);
    let (p, cam) = furnace_sphere(a, l);
    let ctx = context();
    // Unlimited bounces: Russian roulette ends the paths (a^65 is below f32 resolution).
    let unlimited = |seed| PathOptions {
        spp: 32,
        max_bounces: 64,
        seed,
        env: Vec3::ZERO,
    };
    let want = f64::from(l) + f64::from(l * a / (1.0 - a));
    assert_mean(&cpu(&p, &options(16, unlimited(1), cam)), want, "CPU, unlimited");
    if let Some(ctx) = &ctx {
        let img = gpu(ctx, &p, &options(16, unlimited(2), cam));
        assert_mean(&img, want, "GPU, unlimited");
    }
    for bounces in [0u32, 1, 2, 3] {
        let o = options(
            16,
            PathOptions {
                max_bounces: bounces,
                ..unlimited(3)
            },
            cam,
        );
        let want: f64 = (0..=bounces).map(|k| f64::from(l * a.powi(k as i32))).sum();
        assert_mean(&cpu(&p, &o), want, &format!("CPU, {bounces} bounces"));
    }

    // A white sphere under a uniform sky reflects exactly the sky: it disappears.
    let mut s = raypack::scene::generate::sphere(3, 1.0, Vec3::ZERO);
    s.normals = None;
    s.materials = vec![lambertian("white", 1.0, 0.0, false)];
    s.material_ids = Some(vec![0; s.indices.len()]);
    let p = Prepared::new(s, &BuildConfig::balanced());
    let env = Vec3::new(0.3, 0.5, 0.7);
    let o = options(
        16,
        PathOptions {
            spp: 4,
            env,
            ..PathOptions::default()
        },
        CameraOverrides::default(),
    );
    let img = cpu(&p, &o);
    assert!(img.depth.iter().any(|d| d.is_finite()), "the sphere is in view");
    for (i, c) in img.color.iter().enumerate() {
        assert!(
            (Vec3::from_array(*c) - env).abs().max_element() < 1e-5,
            "pixel {i}: {c:?}, expected the environment {env}"
        );
    }
}

/// A 4 × 4 m plane at y = 0 of albedo `rho` (material 0), plus `extra` triangles of material
/// 1, with the camera between them looking straight down.
fn plane_scene(rho: f32, extra: &[[Vec3; 3]], light: Material, lights: Vec<Light>) -> Prepared {
    let mut positions = vec![
        Vec3::new(-2.0, 0.0, -2.0),
        Vec3::new(-2.0, 0.0, 2.0),
        Vec3::new(2.0, 0.0, 2.0),
        Vec3::new(2.0, 0.0, -2.0),
    ];
    let mut indices = vec![[0, 1, 2], [0, 2, 3]];
    for t in extra {
        let base = positions.len() as u32;
        positions.extend(t);
        indices.push([base, base + 1, base + 2]);
    }
    let mut material_ids = vec![0, 0];
    material_ids.resize(indices.len(), 1);
    let scene = Scene {
        name: "plane under a light".into(),
        positions,
        indices,
        material_ids: Some(material_ids),
        materials: vec![lambertian("plane", rho, 0.0, false), light],
        lights,
        ..Scene::default()
    };
    Prepared::new(scene, &BuildConfig::balanced())
}

const PLANE_CAMERA: CameraOverrides = CameraOverrides {
    eye: Some(Vec3::new(0.0, 0.25, 0.0)),
    look_at: Some(Vec3::ZERO),
    up: Some(Vec3::Z),
    fov_deg: Some(70.0),
    fill: false,
};

/// Per pixel, `f` averaged over a 4 × 4 grid of the pixel's footprint on the plane y = 0
/// (the box filter the renderer integrates).
fn expected_on_plane(p: &Prepared, size: u32, f: impl Fn(Vec3) -> f64) -> Vec<f64> {
    let cam = PinholeCamera::for_prepared(p, &PLANE_CAMERA).params(size, size);
    (0..size * size)
        .map(|px| {
            let mut s = 0.0;
            for k in 0..16 {
                let (u, v) = ((k % 4) as f32 + 0.5, (k / 4) as f32 + 0.5);
                let r = camera_ray_jittered(&cam, px % size, px / size, u / 4.0, v / 4.0);
                let x = r.o() + r.d() * (-r.o().y / r.d().y);
                s += f(x);
            }
            s / 16.0
        })
        .collect()
}

/// Irradiance at `x` (normal +y) from a uniform Lambertian polygon of radiance `le` above it:
/// Lambert's formula, `E = le/2 · Σ θ_i (n · γ_i)` over the polygon's edges.
fn polygon_irradiance(x: Vec3, poly: &[Vec3], le: f64) -> f64 {
    let u: Vec<Vec3> = poly.iter().map(|v| (*v - x).normalize()).collect();
    let mut sum = 0.0;
    for i in 0..u.len() {
        let (a, b) = (u[i], u[(i + 1) % u.len()]);
        let theta = f64::from(a.dot(b).clamp(-1.0, 1.0)).acos();
        sum += theta * f64::from(a.cross(b).normalize().y);
    }
    0.5 * le * sum.abs()
}

/// Asserts that the image matches `want` block by block (8 × 8 pixels) within 4 standard
/// errors of the block's mean difference.
fn assert_blocks(image: &Image, want: &[f64], what: &str) {
    let got = grey(image);
    let n = image.width;
    for by in 0..n / 8 {
        for bx in 0..n / 8 {
            let d: Vec<f64> = (0..64)
                .map(|k| ((by * 8 + k / 8) * n + bx * 8 + k % 8) as usize)
                .map(|i| got[i] - want[i])
                .collect();
            let (mean, se) = mean_se(&d);
            let level = want[((by * 8 + 4) * n + bx * 8 + 4) as usize];
            assert!(
                mean.abs() <= 4.0 * se + 2e-3 * level,
                "{what}: block ({bx}, {by}) differs by {mean:.5} ± {se:.5} (expected ≈ {level:.5})"
            );
        }
    }
}

#[test]
fn direct_light_matches_the_closed_forms() {
    let rho = 0.5f32;
    let size = 32;
    // A 0.3 × 0.2 m area light at y = 0.5 facing down, off the camera's axis.
    let quad = [
        Vec3::new(-0.05, 0.5, -0.05),
        Vec3::new(0.25, 0.5, -0.05),
        Vec3::new(0.25, 0.5, 0.15),
        Vec3::new(-0.05, 0.5, 0.15),
    ];
    let le = 10.0f32;
    let tris = [[quad[0], quad[1], quad[2]], [quad[0], quad[2], quad[3]]];
    let p = plane_scene(rho, &tris, lambertian("light", 0.0, le, false), Vec::new());
    let path = PathOptions {
        spp: 64,
        ..PathOptions::default()
    };
    let img = cpu(&p, &options(size, path, PLANE_CAMERA));
    let want = expected_on_plane(&p, size, |x| {
        f64::from(rho) / std::f64::consts::PI * polygon_irradiance(x, &quad, f64::from(le))
    });
    assert_blocks(&img, &want, "area light, CPU");
    if let Some(ctx) = context() {
        assert_blocks(&gpu(&ctx, &p, &options(size, path, PLANE_CAMERA)), &want, "area light, GPU");
    }

    // Punctual lights: only the pixel jitter is random.
    let at = Vec3::new(0.05, 0.5, -0.03);
    let intensity = 2.0f32;
    let light = |kind, direction| Light {
        kind,
        position: at,
        direction,
        color: Vec3::splat(intensity),
        inner_cone: 20f32.to_radians(),
        outer_cone: 30f32.to_radians(),
        stand_in: false,
    };
    let cases = [
        (light(LightKind::Point, Vec3::NEG_Y), "point"),
        (light(LightKind::Spot, Vec3::new(0.2, -1.0, 0.0).normalize()), "spot"),
        (light(LightKind::Directional, Vec3::new(0.3, -1.0, 0.2).normalize()), "directional"),
    ];
    for (l, what) in cases {
        let p = plane_scene(rho, &[], Material::default(), vec![l]);
        let img = cpu(&p, &options(size, PathOptions { spp: 16, ..path }, PLANE_CAMERA));
        let want = expected_on_plane(&p, size, |x| {
            let e = match l.kind {
                LightKind::Directional => -l.direction.y * intensity,
                _ => {
                    let to = at - x;
                    let wi = to.normalize();
                    let falloff = match l.kind {
                        LightKind::Spot => {
                            let (ci, co) = (l.inner_cone.cos(), l.outer_cone.cos());
                            ((-wi.dot(l.direction) - co) / (ci - co)).clamp(0.0, 1.0).powi(2)
                        }
                        _ => 1.0,
                    };
                    intensity * falloff * wi.y / to.length_squared()
                }
            };
            f64::from(rho * e) / std::f64::consts::PI
        });
        assert_blocks(&img, &want, what);
    }
}

fn cornell() -> Prepared {
    let scene = raypack::scene::load("gen:cornell").expect("gen:cornell");
    Prepared::new(scene, &BuildConfig::balanced())
}

/// Mean difference of two images over pixels and channels, against its standard error.
fn difference_in_se(a: &Image, b: &Image) -> (f64, f64) {
    let d: Vec<f64> = grey(a).iter().zip(grey(b)).map(|(x, y)| x - y).collect();
    mean_se(&d)
}

#[test]
fn gpu_and_cpu_agree_in_the_mean_and_each_is_deterministic() {
    let Some(ctx) = context() else { return };
    let p = cornell();
    let path = |seed, max_bounces| PathOptions {
        spp: 16,
        max_bounces,
        seed,
        env: Vec3::ZERO,
    };
    let o = |seed, b| options(32, path(seed, b), CameraOverrides::default());
    let c = cpu(&p, &o(1, 3));
    let g = gpu(&ctx, &p, &o(2, 3));
    let (mean, se) = difference_in_se(&g, &c);
    assert!(mean.abs() < 3.0 * se, "GPU − CPU = {mean:.5} ± {se:.5}");
    // The test has the power to see one bounce missing.
    let short = gpu(&ctx, &p, &o(2, 2));
    let (mean, se) = difference_in_se(&short, &c);
    assert!(
        mean.abs() > 3.0 * se,
        "a GPU render with one bounce fewer is not told apart: {mean:.5} ± {se:.5}"
    );
    // The same seed gives the same image; another seed another.
    assert_eq!(cpu(&p, &o(1, 3)), c, "CPU render is not deterministic");
    assert_eq!(gpu(&ctx, &p, &o(2, 3)), g, "GPU render is not deterministic");
    assert_ne!(cpu(&p, &o(2, 3)).color, c.color, "the seed changes nothing");
}

/// Expected RMSE against `reference` of a `spp`-sample render, estimated over `renders`
/// independent renders (path-tracing error is heavy-tailed: one render's RMSE scatters by
/// ±25 % at 24², the mean over a fixed budget of samples per level by about ±5 % at 32²).
fn expected_rmse(
    p: &Prepared,
    reference: &Image,
    spp: u32,
    renders: u32,
    o: &dyn Fn(u32, u32) -> RenderOptions,
) -> f64 {
    let mse: f64 = (0..renders)
        .map(|k| {
            let img = cpu(p, &o(spp, 1 + spp * 1000 + k));
            img.rmse(reference).expect("same size").powi(2)
        })
        .sum();
    (mse / f64::from(renders)).sqrt()
}

#[test]
fn rmse_falls_as_one_over_root_spp() {
    let p = cornell();
    let o = |spp, seed| {
        let path = PathOptions {
            spp,
            seed,
            ..PathOptions::default()
        };
        options(32, path, CameraOverrides::default())
    };
    const REFERENCE_SPP: u32 = 4096;
    // Samples per level, spent on 1024/spp renders of spp samples each.
    const BUDGET: u32 = 1024;
    let reference = cpu(&p, &o(REFERENCE_SPP, 0));
    // E[rmse²] = σ²/spp + σ²/REFERENCE_SPP: the reference's own noise is taken out.
    let rows: Vec<(u32, f64)> = [4u32, 16, 64, 256]
        .into_iter()
        .map(|spp| {
            let rmse = expected_rmse(&p, &reference, spp, BUDGET / spp, &o);
            let s = f64::from(spp);
            (spp, rmse * (s / (1.0 + s / f64::from(REFERENCE_SPP))).sqrt())
        })
        .collect();
    let mean = rows.iter().map(|r| r.1).sum::<f64>() / rows.len() as f64;
    for (spp, scaled) in &rows {
        assert!(
            (scaled / mean - 1.0).abs() <= 0.2,
            "rmse · √spp at {spp} spp is {scaled:.4}, its mean over 4…256 spp {mean:.4}: {rows:?}"
        );
    }
}

/// Where world points of the Cornell box land in an image of its camera.
struct CornellView {
    p: Prepared,
    cam: raypack::gpu::CameraParams,
}

impl CornellView {
    fn new(size: u32) -> Self {
        let p = cornell();
        let cam = PinholeCamera::for_prepared(&p, &CameraOverrides::default()).params(size, size);
        Self { p, cam }
    }

    /// The pixel that sees `x`, if the camera sees it (nothing in front of it).
    fn pixel(&self, x: Vec3) -> Option<(u32, u32)> {
        let (eye, f) = (Vec3::from_array(self.cam.eye), Vec3::from_array(self.cam.forward));
        let (r, u) = (Vec3::from_array(self.cam.right), Vec3::from_array(self.cam.up));
        let d = x - eye;
        let z = d.dot(f);
        let sx = d.dot(r) / (r.length_squared() * z);
        let sy = d.dot(u) / (u.length_squared() * z);
        let (w, h) = (self.cam.width as f32, self.cam.height as f32);
        let (i, j) = ((sx + 1.0) * 0.5 * w, (1.0 - sy) * 0.5 * h);
        let ray = raypack::bvh::Ray::new(eye, d, 0.0, 1.0 - 1e-3);
        let hidden = intersect_brute_force(&self.p.tris, &ray, &TraceOptions::default()).is_hit();
        (z > 0.0 && i >= 0.0 && j >= 0.0 && i < w && j < h && !hidden).then_some((i as u32, j as u32))
    }

    /// The fraction of the ceiling light a floor point sees (8 × 8 points on each of its
    /// triangles, uniform by area).
    fn light_visible(&self, x: Vec3) -> f64 {
        let ids = self.p.scene.material_ids.as_deref().expect("materials");
        let lights: Vec<&[Vec3; 3]> = (0..self.p.tris.len())
            .filter(|&t| self.p.scene.materials[ids[t] as usize].emission != Vec3::ZERO)
            .map(|t| &self.p.tris[t])
            .collect();
        let (mut seen, mut all) = (0, 0);
        for [a, b, c] in lights {
            for k in 0..64 {
                let (u, v) = ((k % 8) as f32 + 0.5, (k / 8) as f32 + 0.5);
                let y = raypack::path::sampling::sample_triangle(*a, *b - *a, *c - *a, u / 8.0, v / 8.0);
                let o = x + Vec3::Y * 1e-4;
                let ray = raypack::bvh::Ray::new(o, y - o, 0.0, 1.0 - 1e-4);
                all += 1;
                if !intersect_brute_force(&self.p.tris, &ray, &TraceOptions::default()).is_hit() {
                    seen += 1;
                }
            }
        }
        f64::from(seen) / f64::from(all)
    }
}

/// Linear RGB of pixel (i, j), averaged with its neighbours above and below.
fn column_mean(image: &Image, (i, j): (u32, u32)) -> Vec3 {
    let rows = j.saturating_sub(1)..(j + 2).min(image.height);
    let n = rows.len() as f32;
    rows.map(|r| Vec3::from_array(image.color[(r * image.width + i) as usize]))
        .sum::<Vec3>()
        / n
}

fn luminance(c: Vec3) -> f64 {
    f64::from(raypack::path::sampling::luminance(c))
}

/// The three looks of a path-traced Cornell box, measured on `image` (linear or tone-mapped:
/// only orders are compared): the floor in the short block's shadow against the open floor
/// (luminance), the pixels of intermediate value across the shadow's edge, and the back
/// wall's red/green ratio by the red wall against by the green wall.
struct Looks {
    umbra: f64,
    open: f64,
    penumbra_pixels: usize,
    red_side: f64,
    green_side: f64,
}

impl Looks {
    fn measure(view: &CornellView, image: &Image) -> Self {
        let at = |px: (u32, u32)| Vec3::from_array(image.color[(px.1 * image.width + px.0) as usize]);
        let floor_mean = |x0: f32, x1: f32, z0: f32, z1: f32, want: fn(f64) -> bool| {
            let v: Vec<f64> = (0..8 * 8)
                .map(|k| {
                    let (a, b) = ((k % 8) as f32 / 7.0, (k / 8) as f32 / 7.0);
                    Vec3::new(x0 + (x1 - x0) * a, 0.0, z0 + (z1 - z0) * b)
                })
                .filter(|x| want(view.light_visible(*x)))
                .filter_map(|x| view.pixel(x))
                .map(|px| luminance(at(px)))
                .collect();
            assert!(v.len() >= 8, "too few floor points qualify ({})", v.len());
            v.iter().sum::<f64>() / v.len() as f64
        };
        let umbra = floor_mean(0.09, 0.2, 0.01, 0.05, |v| v == 0.0);
        let open = floor_mean(0.32, 0.5, 0.03, 0.14, |v| v == 1.0);

        // Along z = 5 cm from the short block's umbra to the green wall, where the light is
        // whole (the scene's geometry is checked, so that the line does cross the edge).
        let (start, end) = (Vec3::new(0.11, 0.0, 0.05), Vec3::new(0.005, 0.0, 0.05));
        assert!(view.light_visible(start) == 0.0 && view.light_visible(end) > 0.95);
        let mut profile: Vec<((u32, u32), f64)> = Vec::new();
        for k in 0..=256 {
            let x = start + (end - start) * (k as f32 / 256.0);
            let Some(px) = view.pixel(x) else { continue };
            if profile.last().is_none_or(|(q, _)| *q != px) {
                profile.push((px, luminance(column_mean(image, px))));
            }
        }
        let ends = |s: &[((u32, u32), f64)]| s.iter().map(|p| p.1).sum::<f64>() / s.len() as f64;
        let (dark, lit) = (ends(&profile[..3]), ends(&profile[profile.len() - 3..]));
        let penumbra_pixels = profile
            .iter()
            .filter(|(_, l)| (0.2..=0.8).contains(&((l - dark) / (lit - dark))))
            .count();

        // The back wall (z = 0.5592) above the tall block.
        let wall = |x0: f32, x1: f32| {
            let mut sum = Vec3::ZERO;
            for k in 0..8 * 8 {
                let (a, b) = ((k % 8) as f32 / 7.0, (k / 8) as f32 / 7.0);
                let x = Vec3::new(x0 + (x1 - x0) * a, 0.36 + 0.16 * b, 0.559);
                sum += view.pixel(x).map_or(Vec3::ZERO, at);
            }
            f64::from(sum.x / sum.y)
        };
        Self {
            umbra,
            open,
            penumbra_pixels,
            red_side: wall(0.30, 0.52),
            green_side: wall(0.035, 0.255),
        }
    }

    /// What a path-traced image must show; empty when it does.
    fn failures(&self) -> Vec<String> {
        let mut f = Vec::new();
        if !(self.umbra < 0.5 * self.open) {
            f.push(format!("shadowed floor {:.4}, open floor {:.4}", self.umbra, self.open));
        }
        if self.penumbra_pixels < 5 {
            f.push(format!("a shadow edge of {} pixels", self.penumbra_pixels));
        }
        if !(self.red_side > 1.05 * self.green_side) {
            f.push(format!(
                "back wall red/green {:.4} by the red wall, {:.4} by the green",
                self.red_side, self.green_side
            ));
        }
        f
    }
}

#[test]
fn default_cornell_image_has_soft_shadows_and_colour_bleeding() {
    let view = CornellView::new(128);
    let o = options(128, PathOptions::default(), CameraOverrides::default());
    let looks = Looks::measure(&view, &cpu(&view.p, &o));
    assert!(looks.failures().is_empty(), "128² render: {:?}", looks.failures());
    // Lambert shading (one point light, no bounces) shows neither penumbra nor bleeding.
    let lambert = RenderOptions {
        shading: Shading::Lambert,
        ..o
    };
    let hard = Looks::measure(&view, &cpu(&view.p, &lambert));
    assert!(
        hard.penumbra_pixels < 5 && hard.red_side <= 1.05 * hard.green_side,
        "the checks cannot tell Lambert shading from path tracing: {} pixels of edge, \
         red/green {:.4} against {:.4}",
        hard.penumbra_pixels,
        hard.red_side,
        hard.green_side
    );
    eprintln!(
        "path: umbra {:.4} open {:.4} edge {} px red/green {:.4}/{:.4}; lambert: edge {} px {:.4}/{:.4}",
        looks.umbra, looks.open, looks.penumbra_pixels, looks.red_side, looks.green_side,
        hard.penumbra_pixels, hard.red_side, hard.green_side
    );
}
