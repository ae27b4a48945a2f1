//! The path tracer converges to the right answer, on both backends. Each test fails a biased
//! renderer:
//!
//! - white furnace: inside a closed sphere of albedo a emitting L, every pixel is
//!   `L + L·a/(1−a)` (the reflected part `L·a/(1−a)`), and `L·Σ_{k≤B} a^k` for B bounces; a
//!   white sphere under a uniform environment disappears;
//! - direct light: a plane under an area light shows `ρ/π · E` with `E` from Lambert's
//!   polygon formula, and under punctual lights `ρ/π · I cos θ / d²`;
//! - the GPU and the CPU agree in the mean within 3 standard errors at different seeds, and a
//!   GPU render missing one bounce does not;
//! - the RMSE against a high-spp reference falls as 1/√spp (±20 %) over 4…256 spp.
//!
//! Small images keep the whole file within seconds (`path_image.rs` checks the first image). A missing GPU adapter fails unless
//! `RAYPACK_GPU_TESTS=off`.

use glam::Vec3;
use raypack::bvh::build::BuildConfig;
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
        ..Material::default()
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
    assert_mean(
        &cpu(&p, &options(16, unlimited(1), cam)),
        want,
        "CPU, unlimited",
    );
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

    // Single-sided, the sphere emits outwards only: inside, nothing is lit.
    let (mut p, cam) = furnace_sphere(a, l);
    p.scene.materials[0].double_sided = false;
    let dark = cpu(&p, &options(16, unlimited(4), cam));
    assert!(
        grey(&dark).iter().all(|&g| g == 0.0),
        "an emitter lights its back side"
    );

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
    assert!(
        img.depth.iter().any(|d| d.is_finite()),
        "the sphere is in view"
    );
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
        assert_blocks(
            &gpu(&ctx, &p, &options(size, path, PLANE_CAMERA)),
            &want,
            "area light, GPU",
        );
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
        (
            light(LightKind::Spot, Vec3::new(0.2, -1.0, 0.0).normalize()),
            "spot",
        ),
        (
            light(
                LightKind::Directional,
                Vec3::new(0.3, -1.0, 0.2).normalize(),
            ),
            "directional",
        ),
    ];
    for (l, what) in cases {
        let p = plane_scene(rho, &[], Material::default(), vec![l]);
        let img = cpu(
            &p,
            &options(size, PathOptions { spp: 16, ..path }, PLANE_CAMERA),
        );
        let want = expected_on_plane(&p, size, |x| {
            let e = match l.kind {
                LightKind::Directional => -l.direction.y * intensity,
                _ => {
                    let to = at - x;
                    let wi = to.normalize();
                    let falloff = match l.kind {
                        LightKind::Spot => {
                            let (ci, co) = (l.inner_cone.cos(), l.outer_cone.cos());
                            ((-wi.dot(l.direction) - co) / (ci - co))
                                .clamp(0.0, 1.0)
                                .powi(2)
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

#[test]
fn cornell_box_lights_are_its_ceiling_quad_alone() {
    // The stand-in point light is not sampled: the quad's two triangles are the lights.
    let table = raypack::path::lights::LightTable::new(&cornell());
    assert_eq!(table.lights.len(), 2, "{:?}", table.lights);
    assert!(
        table
            .lights
            .iter()
            .all(|l| l.kind == raypack::path::lights::LIGHT_TRIANGLE)
    );
    assert_eq!(table.lights[1].cdf, 1.0);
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
    assert_eq!(
        gpu(&ctx, &p, &o(2, 3)),
        g,
        "GPU render is not deterministic"
    );
    assert_ne!(cpu(&p, &o(2, 3)).color, c.color, "the seed changes nothing");
    // Frames without read-back (animation, timing) path-trace too.
    let r = GpuRenderer::new(&ctx, &p, Kernel::Single, TraceOptions::default()).expect("renderer");
    r.render_no_readback(&p, &o(2, 3))
        .expect("path-traced frame without read-back");
    let t = r
        .time_frames(&p, &o(2, 3), 0, 1)
        .expect("timed path-traced frames");
    assert!(t.median_wall_ms > 0.0, "{t:?}");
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
            (
                spp,
                rmse * (s / (1.0 + s / f64::from(REFERENCE_SPP))).sqrt(),
            )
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
