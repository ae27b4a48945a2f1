//! The scene's own look, path-traced, on fixtures made here: each test fails a renderer that
//! gets one piece wrong.
//!
//! - a textured quad shows its texels (sRGB-decoded, the right way up) in the albedo, on the
//!   CPU and the GPU, and a lit textured quad renders the same on both (3 standard errors);
//! - an emissive texture is what the camera sees of a panel;
//! - the glTF BSDF in a white furnace: a white plane under a uniform sky shows the BSDF's
//!   directional albedo, integrated here by quadrature. Seen at 60° from the normal it is
//!   0.976 at roughness 1, metallic 0 (the single-scattering GGX layer loses a little), 0.451
//!   for a rough white metal, and 1.025 at roughness 0.3, metallic 0: glTF's `fresnel_mix`
//!   weighs the diffuse base by 1 − F(v·h), not by what the layer reflects, and gains that;
//! - an environment map (written as .hdr and .exr and read back) lights a plane with the
//!   irradiance its texels integrate to, on the CPU and the GPU;
//! - `KHR_lights_punctual` lights in a generated glTF light a plane as the extension's units
//!   say (candela: I / d², lux: E).

use glam::{Vec2, Vec3};
use raypack::bvh::build::BuildConfig;
use raypack::gpu::{Kernel, TraceOptions};
use raypack::path::PathOptions;
use raypack::path::bsdf::Bsdf;
use raypack::scene::texture::srgb_to_linear;
use raypack::scene::{Environment, Material, Scene, Texture, TextureRef, Wrap};
use raypack::{CameraOverrides, GpuRenderer, Image, Prepared, RenderOptions, Shading};
use raypack_testkit::TempDir;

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

fn path(spp: u32, max_bounces: u32, env: f32) -> PathOptions {
    PathOptions {
        spp,
        max_bounces,
        seed: 1,
        env: Vec3::splat(env),
    }
}

fn camera(eye: Vec3, look_at: Vec3, up: Vec3, fov_deg: f32) -> CameraOverrides {
    CameraOverrides {
        eye: Some(eye),
        look_at: Some(look_at),
        up: Some(up),
        fov_deg: Some(fov_deg),
        fill: false,
    }
}

fn cpu(p: &Prepared, o: &RenderOptions) -> Image {
    raypack::render_cpu(p, o).expect("CPU path render")
}

fn gpu(p: &Prepared, o: &RenderOptions) -> Option<Image> {
    let (ctx, _lock) = raypack_testkit::gpu::gpu()?;
    let r = GpuRenderer::new(ctx, p, Kernel::Single, TraceOptions::default()).expect("renderer");
    Some(r.render(p, o).expect("GPU path render"))
}

/// Mean and standard error of the per-pixel grey differences `a − b`.
fn difference_in_se(a: &Image, b: &Image) -> (f64, f64) {
    let d: Vec<f64> = a
        .color
        .iter()
        .zip(&b.color)
        .map(|(x, y)| (0..3).map(|c| f64::from(x[c] - y[c])).sum::<f64>() / 3.0)
        .collect();
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// The quad z = 0, x, y in [−1, 1], facing +Z, UV (0, 0) at its top-left (−1, 1) corner.
fn quad(z: f32) -> (Vec<Vec3>, Vec<[u32; 3]>, Vec<Vec2>) {
    let p = vec![
        Vec3::new(-1.0, 1.0, z),
        Vec3::new(-1.0, -1.0, z),
        Vec3::new(1.0, -1.0, z),
        Vec3::new(1.0, 1.0, z),
    ];
    let uv = vec![
        Vec2::new(0.0, 0.0),
        Vec2::new(0.0, 1.0),
        Vec2::new(1.0, 1.0),
        Vec2::new(1.0, 0.0),
    ];
    (p, vec![[0, 1, 2], [0, 2, 3]], uv)
}

/// A 4 × 4 grid of distinct colours as an 8 × 8 texture (2 × 2 texels a cell, so bilinear
/// filtering returns a cell's colour exactly inside the square between its texel centres).
fn cell_colour(cx: u32, cy: u32) -> [u8; 4] {
    [
        (40 + 60 * cx) as u8,
        (30 + 70 * cy) as u8,
        (200 - 40 * cx) as u8,
        255,
    ]
}

fn grid_texture() -> Texture {
    let texels = (0..64)
        .map(|i| cell_colour((i % 8) / 2, (i / 8) / 2))
        .collect();
    Texture::from_texels("grid", 8, 8, texels)
}

fn textured_quad(emissive: bool) -> Prepared {
    let (positions, indices, uvs) = quad(0.0);
    let r = Some(TextureRef {
        texture: 0,
        wrap: [Wrap::ClampToEdge; 2],
    });
    let material = Material {
        name: "grid".into(),
        base_color: Vec3::ONE,
        base_color_texture: r,
        emission: if emissive { Vec3::ONE } else { Vec3::ZERO },
        emissive_texture: if emissive { r } else { None },
        ..Material::default()
    };
    let scene = Scene {
        name: "textured quad".into(),
        positions,
        indices,
        uvs: Some(uvs),
        material_ids: Some(vec![0, 0]),
        materials: vec![material],
        textures: vec![grid_texture()],
        ..Scene::default()
    };
    Prepared::new(scene, &BuildConfig::balanced())
}

/// The camera that sees exactly the quad: 90° at distance 1.
fn quad_camera() -> CameraOverrides {
    camera(Vec3::new(0.0, 0.0, 1.0), Vec3::ZERO, Vec3::Y, 90.0)
}

/// Asserts that `values` (albedo or colour) show each cell's sRGB-decoded colour in the
/// 4 × 4-pixel square inside each 8 × 8-pixel cell of a 32² image.
fn assert_cells(values: &[[f32; 3]], tol: f32, what: &str) {
    for cy in 0..4 {
        for cx in 0..4 {
            let c = cell_colour(cx, cy);
            let want = [0, 1, 2].map(|k| srgb_to_linear(f32::from(c[k]) / 255.0));
            for y in 8 * cy + 2..8 * cy + 6 {
                for x in 8 * cx + 2..8 * cx + 6 {
                    let got = values[(y * 32 + x) as usize];
                    let err = (0..3).map(|k| (got[k] - want[k]).abs()).fold(0.0, f32::max);
                    assert!(
                        err <= tol,
                        "{what}: pixel ({x}, {y}) of cell ({cx}, {cy}) is {got:?}, texel {want:?}"
                    );
                }
            }
        }
    }
}

#[test]
fn a_textured_quad_shows_its_texels_on_both_backends() {
    let p = textured_quad(false);
    let o = options(32, path(4, 0, 0.0), quad_camera());
    let c = cpu(&p, &o);
    assert_cells(&c.albedo, 1e-5, "CPU albedo");
    if let Some(g) = gpu(&p, &o) {
        assert_cells(&g.albedo, 1e-4, "GPU albedo");
    }
    // The emissive texture is what the camera sees (no bounce: emission alone).
    let e = textured_quad(true);
    let c = cpu(&e, &o);
    assert_cells(&c.color, 1e-5, "CPU emission");
    if let Some(g) = gpu(&e, &o) {
        assert_cells(&g.color, 1e-4, "GPU emission");
    }
}

#[test]
fn a_lit_textured_quad_renders_alike_on_the_gpu_and_the_cpu() {
    // Emissive texture (light samples read it) over a textured, shiny floor, sky above.
    let mut s = textured_quad(true).scene;
    let (fp, fi, fuv) = quad(0.0);
    let base = s.positions.len() as u32;
    // The floor: the quad turned to face the panel (x, y, z) -> (2x, −1, 2y).
    s.positions
        .extend(fp.iter().map(|v| Vec3::new(2.0 * v.x, -1.0, -2.0 * v.y)));
    s.indices.extend(fi.iter().map(|t| t.map(|i| i + base)));
    s.uvs.as_mut().expect("uvs").extend(fuv);
    s.materials.push(Material {
        name: "floor".into(),
        base_color: Vec3::ONE,
        base_color_texture: s.materials[0].base_color_texture.map(|r| TextureRef {
            wrap: [Wrap::Repeat, Wrap::MirroredRepeat],
            ..r
        }),
        roughness: 0.4,
        metallic: 0.3,
        specular: 1.0,
        ..Material::default()
    });
    s.material_ids = Some(vec![0, 0, 1, 1]);
    let p = Prepared::new(s, &BuildConfig::balanced());
    let cam = camera(
        Vec3::new(0.0, 1.0, 3.0),
        Vec3::new(0.0, -0.5, 0.0),
        Vec3::Y,
        60.0,
    );
    let o = |seed| {
        let mut o = options(32, path(16, 3, 0.2), cam);
        o.path.seed = seed;
        o
    };
    let c = cpu(&p, &o(1));
    let Some(g) = gpu(&p, &o(2)) else { return };
    let (mean, se) = difference_in_se(&g, &c);
    assert!(mean.abs() < 3.0 * se, "GPU − CPU = {mean:.5} ± {se:.5}");
    // The power to see a difference: without the floor's texture the image is darker.
    let mut plain = p.scene.clone();
    plain.materials[1].base_color_texture = None;
    plain.materials[1].base_color = Vec3::splat(0.2);
    let q = Prepared::new(plain, &BuildConfig::balanced());
    let (mean, se) = difference_in_se(&cpu(&q, &o(1)), &c);
    assert!(
        mean.abs() > 3.0 * se,
        "the floor's texture is not seen: {mean} ± {se}"
    );
}

/// ∫ f cos over the hemisphere for `wo` at `cos_o` from the normal (midpoint rule in cos θ, φ).
fn albedo(b: &Bsdf, cos_o: f32) -> f64 {
    let wo = Vec3::new((1.0 - cos_o * cos_o).sqrt(), 0.0, cos_o);
    let (nt, np) = (400, 200);
    let mut sum = 0.0f64;
    for i in 0..nt {
        let c = (i as f32 + 0.5) / nt as f32;
        let s = (1.0 - c * c).sqrt();
        for j in 0..np {
            let phi = std::f32::consts::TAU * (j as f32 + 0.5) / np as f32;
            let wi = Vec3::new(s * phi.cos(), s * phi.sin(), c);
            sum += f64::from(b.eval(Vec3::Z, wo, wi).x * c);
        }
    }
    sum * std::f64::consts::TAU / f64::from(nt * np)
}

/// A large white plane y = 0 of `m`, seen from far away at `cos_o` from its normal.
fn furnace_plane(m: Material) -> (Prepared, CameraOverrides) {
    let s = Scene {
        name: "furnace plane".into(),
        positions: vec![
            Vec3::new(-50.0, 0.0, -50.0),
            Vec3::new(-50.0, 0.0, 50.0),
            Vec3::new(50.0, 0.0, 50.0),
            Vec3::new(50.0, 0.0, -50.0),
        ],
        indices: vec![[0, 1, 2], [0, 2, 3]],
        material_ids: Some(vec![0, 0]),
        materials: vec![m],
        ..Scene::default()
    };
    (
        Prepared::new(s, &BuildConfig::balanced()),
        CameraOverrides::default(),
    )
}

#[test]
fn white_furnace_under_the_gltf_bsdf_shows_its_albedo() {
    let cos_o: f32 = 0.5;
    let eye = Vec3::new(0.0, 40.0 * cos_o, 40.0 * (1.0 - cos_o * cos_o).sqrt());
    for (metallic, roughness) in [(0.0, 1.0), (1.0, 1.0), (0.0, 0.3)] {
        let m = Material {
            name: "white".into(),
            base_color: Vec3::ONE,
            metallic,
            roughness,
            specular: 1.0,
            ..Material::default()
        };
        let b = Bsdf {
            base_color: Vec3::ONE,
            metallic,
            roughness,
            specular: 1.0,
        };
        let want = albedo(&b, cos_o);
        let (p, _) = furnace_plane(m);
        let o = options(24, path(32, 4, 1.0), camera(eye, Vec3::ZERO, Vec3::Y, 2.0));
        let img = cpu(&p, &o);
        let grey: Vec<f64> = img.color.iter().map(|c| f64::from(c[0])).collect();
        let n = grey.len() as f64;
        let mean = grey.iter().sum::<f64>() / n;
        let se = (grey.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
        assert!(
            (mean - want).abs() < 4.0 * se + 2e-3,
            "metallic {metallic}, roughness {roughness}: {mean:.4} ± {se:.4}, albedo {want:.4}"
        );
        if metallic == 0.0 && roughness == 1.0 {
            assert!(want > 0.95 && want <= 1.0, "{want}");
        }
    }
}

/// A Lambertian plane y = 0 of albedo 0.5 and the camera straight above it, narrow.
fn lit_plane(scene: Scene) -> (Prepared, RenderOptions) {
    let p = Prepared::new(scene, &BuildConfig::balanced());
    let cam = camera(Vec3::new(0.0, 1.0, 0.0), Vec3::ZERO, Vec3::Z, 10.0);
    (p, options(16, path(64, 1, 0.0), cam))
}

fn plane_scene(material: Material) -> Scene {
    let (fp, fi, _) = quad(0.0);
    Scene {
        name: "plane".into(),
        positions: fp
            .iter()
            .map(|v| Vec3::new(100.0 * v.x, 0.0, 100.0 * v.y))
            .collect(),
        indices: fi.iter().map(|&[a, b, c]| [a, c, b]).collect(),
        material_ids: Some(vec![0, 0]),
        materials: vec![material],
        ..Scene::default()
    }
}

fn mean_grey(img: &Image) -> (f64, f64) {
    let g: Vec<f64> = img
        .color
        .iter()
        .map(|c| c.iter().map(|&x| f64::from(x)).sum::<f64>() / 3.0)
        .collect();
    let n = g.len() as f64;
    let mean = g.iter().sum::<f64>() / n;
    let se = (g.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
    (mean, se)
}

/// An equirectangular map: a dim sky, a bright sun patch, a bright patch below the horizon
/// (which the plane must not see).
fn sky() -> Environment {
    let (w, h) = (32u32, 16u32);
    let mut e = Environment::constant(w, h, Vec3::new(0.2, 0.3, 0.5));
    for (x, y, l) in [(20, 3, 40.0), (21, 3, 40.0), (5, 12, 100.0)] {
        e.texels[(y * w + x) as usize] = [l; 3];
    }
    e
}

/// ρ/π ∫ L cos θ dω over the upper hemisphere of the map, exactly (per texel, the integral of
/// cos θ sin θ between its rows; the horizon is a row boundary).
fn plane_radiance(e: &Environment, rho: f64) -> f64 {
    let (w, h) = (e.width as usize, e.height as usize);
    let mut sum = 0.0;
    for j in 0..h / 2 {
        let t0 = std::f64::consts::PI * j as f64 / h as f64;
        let t1 = std::f64::consts::PI * (j + 1) as f64 / h as f64;
        let band = 0.5 * (t1.sin().powi(2) - t0.sin().powi(2)) * std::f64::consts::TAU / w as f64;
        for i in 0..w {
            let t = e.texels[j * w + i];
            sum += band * (t.iter().map(|&c| f64::from(c)).sum::<f64>() / 3.0);
        }
    }
    rho / std::f64::consts::PI * sum
}

#[test]
fn an_environment_map_lights_a_plane_with_its_integral_on_both_backends() {
    let dir = TempDir::new("materials-env");
    let env = sky();
    let img = image::Rgb32FImage::from_raw(
        env.width,
        env.height,
        env.texels.iter().flatten().copied().collect(),
    )
    .expect("size");
    for name in ["sky.hdr", "sky.exr"] {
        let file = dir.path().join(name);
        image::DynamicImage::ImageRgb32F(img.clone())
            .save(&file)
            .expect("write map");
        let back = Environment::load(&file).expect("read map back");
        assert_eq!((back.width, back.height), (env.width, env.height), "{name}");
        // Radiance RGBE keeps 8 bits of mantissa under the largest channel.
        let bad = back.texels.iter().zip(&env.texels).position(|(a, b)| {
            (0..3).any(|k| (a[k] - b[k]).abs() > 0.01 * b[0].max(b[1]).max(b[2]))
        });
        assert!(
            bad.is_none(),
            "{name} did not round-trip at texel {bad:?}: {:?} vs {:?}",
            bad.map(|i| back.texels[i]),
            bad.map(|i| env.texels[i])
        );
    }
    let mut scene = plane_scene(Material {
        base_color: Vec3::splat(0.5),
        ..Material::default()
    });
    scene.environment = Some(env.clone());
    let (p, o) = lit_plane(scene);
    let want = plane_radiance(&env, 0.5);
    let c = cpu(&p, &o);
    let (mean, se) = mean_grey(&c);
    assert!(
        (mean - want).abs() < 4.0 * se + 1e-3 * want,
        "CPU: {mean:.4} ± {se:.4}, the map integrates to {want:.4}"
    );
    if let Some(g) = gpu(&p, &o) {
        let (mean, se) = mean_grey(&g);
        assert!(
            (mean - want).abs() < 4.0 * se + 1e-3 * want,
            "GPU: {mean:.4} ± {se:.4}, the map integrates to {want:.4}"
        );
    }
}

/// A glTF file: a plane (one material, metallic 0, roughness 1) and one light node.
fn gltf_with_light(dir: &TempDir, light: &str, node: &str) -> std::path::PathBuf {
    let pos: [[f32; 3]; 4] = [
        [-100.0, 0.0, -100.0],
        [-100.0, 0.0, 100.0],
        [100.0, 0.0, 100.0],
        [100.0, 0.0, -100.0],
    ];
    let idx: [u16; 6] = [0, 1, 2, 0, 2, 3];
    let mut bin: Vec<u8> = pos.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
    bin.extend(idx.iter().flat_map(|i| i.to_le_bytes()));
    dir.write("plane.bin", &bin);
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"extensionsUsed":["KHR_lights_punctual"],
        "extensions":{{"KHR_lights_punctual":{{"lights":[{light}]}}}},
        "scene":0,"scenes":[{{"nodes":[0,1]}}],
        "nodes":[{{"mesh":0}},{node}],
        "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1,"material":0}}]}}],
        "materials":[{{"pbrMetallicRoughness":{{"baseColorFactor":[0.5,0.5,0.5,1],"metallicFactor":0}}}}],
        "buffers":[{{"uri":"plane.bin","byteLength":{}}}],
        "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":48}},{{"buffer":0,"byteOffset":48,"byteLength":12}}],
        "accessors":[{{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3","min":[-100,0,-100],"max":[100,0,100]}},
                     {{"bufferView":1,"componentType":5123,"count":6,"type":"SCALAR"}}]}}"#,
        bin.len()
    );
    dir.write("lit.gltf", json)
}

#[test]
fn punctual_lights_from_gltf_light_a_plane_in_the_extensions_units() {
    let dir = TempDir::new("materials-lights");
    let b = Bsdf {
        base_color: Vec3::splat(0.5),
        metallic: 0.0,
        roughness: 1.0,
        specular: 1.0,
    };
    // Seen and lit straight from above: L = f(up, up) · E.
    let f = f64::from(b.eval(Vec3::Y, Vec3::Y, Vec3::Y).x);
    let down = r#"{"rotation":[-0.70710677,0,0,0.70710677],"translation":[0,2,0],
        "extensions":{"KHR_lights_punctual":{"light":0}}}"#;
    let cases = [
        (r#"{"type":"point","intensity":8}"#, down, 8.0 / 4.0),
        (
            r#"{"type":"spot","intensity":8,"spot":{"innerConeAngle":0.5,"outerConeAngle":0.8}}"#,
            down,
            8.0 / 4.0,
        ),
        (
            r#"{"type":"directional","intensity":3,"color":[1,1,1]}"#,
            down,
            3.0,
        ),
    ];
    for (light, node, irradiance) in cases {
        let file = gltf_with_light(&dir, light, node);
        let scene = raypack::scene::load(&file.to_string_lossy()).expect("fixture loads");
        assert_eq!(scene.lights.len(), 1, "{light}");
        let (p, o) = lit_plane(scene);
        let (mean, se) = mean_grey(&cpu(&p, &o));
        let want = f * irradiance;
        assert!(
            (mean - want).abs() < 4.0 * se + 0.01 * want,
            "{light}: {mean:.4} ± {se:.4}, expected {want:.4}"
        );
    }
}
