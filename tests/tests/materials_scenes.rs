//! Alpha masks and the shared scenes' textures, path-traced on the CPU:
//!
//! - an alpha-masked quad (a checkerboard of holes) over a floor: its shadow has the holes
//!   (about half the shadow is lit, at the floor's unshadowed radiance), and the camera sees
//!   the floor through them; the same quad made opaque casts a solid shadow and hides the
//!   floor, so the test fails a traversal without the filter in either query;
//! - the GPU (the masked variants of the single, subgroup, packet and wide kernels) traces the
//!   same holes, pixel for pixel, and the compressed wide BVH's kernel the same shadow and
//!   camera rays; a kernel without the filter refuses a masked scene rather than ignore its
//!   mask;
//! - an OBJ's `map_Kd` (a PNG written here) shows the right way up (OBJ's v grows upwards);
//! - CesiumMilkTruck (PNG), CesiumMan (JPEG) and Fox (PNG inside the GLB) render with their
//!   textures: one sample per pixel shows more base colours than the same scene without its
//!   textures, which shows no more than one per material.

use glam::{Vec2, Vec3};
use raypack::bvh::build::BuildConfig;
use raypack::gpu::{Kernel, TraceOptions};
use raypack::path::PathOptions;
use raypack::scene::{AlphaMode, Light, LightKind, Material, Scene, Texture, TextureRef, Wrap};
use raypack::{CameraOverrides, GpuRenderer, Image, Prepared, RenderOptions, Shading};

fn options(
    size: u32,
    spp: u32,
    max_bounces: u32,
    env: f32,
    camera: CameraOverrides,
) -> RenderOptions {
    RenderOptions {
        width: size,
        height: size,
        shading: Shading::Path,
        path: PathOptions {
            spp,
            max_bounces,
            seed: 3,
            env: Vec3::splat(env),
        },
        camera,
        ..Default::default()
    }
}

fn looking_down(eye: Vec3, fov_deg: f32) -> CameraOverrides {
    CameraOverrides {
        eye: Some(eye),
        look_at: Some(Vec3::new(eye.x, 0.0, eye.z)),
        up: Some(Vec3::Z),
        fov_deg: Some(fov_deg),
        fill: false,
    }
}

/// Direction of travel of the light: down and towards −x, so the quad's shadow falls 2.5
/// units to its −x side.
const LIGHT_TRAVEL: Vec3 = Vec3::new(-2.5, -1.0, 0.0);

/// A grey floor y = 0 and a red quad at y = 1 over x in [2, 4], z in [−1, 1], whose alpha is a
/// 4 × 4 checkerboard (MASK at 0.5, or opaque), under a directional light of irradiance 1.
fn masked_quad(masked: bool) -> Prepared {
    let floor = [
        [-20.0, 0.0, -20.0],
        [-20.0, 0.0, 20.0],
        [20.0, 0.0, 20.0],
        [20.0, 0.0, -20.0],
    ];
    let quad = [
        [2.0, 1.0, -1.0],
        [2.0, 1.0, 1.0],
        [4.0, 1.0, 1.0],
        [4.0, 1.0, -1.0],
    ];
    let positions: Vec<Vec3> = floor
        .iter()
        .chain(&quad)
        .map(|&v| Vec3::from_array(v))
        .collect();
    let uvs = [[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]];
    let uvs: Vec<Vec2> = uvs
        .iter()
        .chain(&uvs)
        .map(|&v| Vec2::from_array(v))
        .collect();
    let texels = (0..16)
        .map(|i| {
            let a = if (i % 4 + i / 4) % 2 == 0 { 255 } else { 0 };
            [255, 255, 255, a]
        })
        .collect();
    let cutout = Material {
        name: "cut-out".into(),
        base_color: Vec3::new(0.8, 0.1, 0.1),
        alpha_mode: if masked {
            AlphaMode::Mask(0.5)
        } else {
            AlphaMode::Opaque
        },
        base_color_texture: Some(TextureRef {
            texture: 0,
            wrap: [Wrap::ClampToEdge; 2],
        }),
        ..Material::default()
    };
    let floor_material = Material {
        name: "floor".into(),
        base_color: Vec3::splat(0.5),
        ..Material::default()
    };
    let scene = Scene {
        name: "masked quad".into(),
        positions,
        indices: vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]],
        uvs: Some(uvs),
        material_ids: Some(vec![0, 0, 1, 1]),
        materials: vec![floor_material, cutout],
        textures: vec![Texture::from_texels("checker", 4, 4, texels)],
        lights: vec![Light {
            kind: LightKind::Directional,
            position: Vec3::ZERO,
            direction: LIGHT_TRAVEL.normalize(),
            color: Vec3::ONE,
            inner_cone: 0.0,
            outer_cone: 0.0,
            stand_in: false,
        }],
        ..Scene::default()
    };
    Prepared::new(scene, &BuildConfig::balanced())
}

fn grey(c: &[f32; 3]) -> f32 {
    (c[0] + c[1] + c[2]) / 3.0
}

/// The fraction of `img`'s pixels whose grey value exceeds half of `lit`, and their mean.
fn lit_fraction(img: &Image, lit: f32) -> (f64, f64) {
    let v: Vec<f32> = img
        .color
        .iter()
        .map(grey)
        .filter(|&g| g > 0.5 * lit)
        .collect();
    let mean = v.iter().map(|&g| f64::from(g)).sum::<f64>() / v.len().max(1) as f64;
    (v.len() as f64 / img.color.len() as f64, mean)
}

#[test]
fn an_alpha_masked_quad_casts_a_shadow_with_holes_and_is_seen_through() {
    // The floor's unshadowed radiance: ρ/π · E · cos θ.
    let lit = 0.5 / std::f32::consts::PI * (-LIGHT_TRAVEL.normalize().y);
    // The camera under the quad's height sees only the floor where the shadow falls.
    let shadow_view = options(32, 16, 1, 0.0, looking_down(Vec3::new(0.5, 0.9, 0.0), 90.0));
    let masked = masked_quad(true);
    let (frac, mean) = lit_fraction(
        &raypack::render_cpu(&masked, &shadow_view).expect("render"),
        lit,
    );
    assert!(
        (0.3..0.7).contains(&frac),
        "{:.0} % of the masked quad's shadow is lit; its holes are half of it",
        100.0 * frac
    );
    assert!(
        (mean - f64::from(lit)).abs() < 0.1 * f64::from(lit),
        "lit at {mean}, not {lit}"
    );
    let opaque = masked_quad(false);
    let (frac, _) = lit_fraction(
        &raypack::render_cpu(&opaque, &shadow_view).expect("render"),
        lit,
    );
    assert!(
        frac < 0.05,
        "{:.0} % of the opaque quad's shadow is lit",
        100.0 * frac
    );

    // From above the quad: the floor shows through the holes (closest hits filtered too).
    let top_view = options(24, 4, 0, 0.0, looking_down(Vec3::new(3.0, 3.0, 0.0), 30.0));
    let red = |p: &Prepared| {
        let img = raypack::render_cpu(p, &top_view).expect("render");
        img.albedo.iter().filter(|a| a[0] > 0.7).count() as f64 / img.albedo.len() as f64
    };
    let (through, solid) = (red(&masked), red(&opaque));
    assert!(
        (0.3..0.7).contains(&through),
        "{:.0} % of the view is the quad",
        100.0 * through
    );
    assert!(
        solid > 0.95,
        "the opaque quad covers {:.0} %",
        100.0 * solid
    );
}

#[test]
fn the_gpu_traces_alpha_masks_as_the_cpu_does() {
    let Some((ctx, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    let p = masked_quad(true);
    let lit = 0.5 / std::f32::consts::PI * (-LIGHT_TRAVEL.normalize().y);
    let o = options(32, 16, 1, 0.0, looking_down(Vec3::new(0.5, 0.9, 0.0), 90.0));
    let c = raypack::render_cpu(&p, &o).expect("CPU render");
    for kernel in [
        Kernel::Single,
        Kernel::Subgroup,
        Kernel::Packet,
        Kernel::Wide,
    ] {
        if kernel == Kernel::Subgroup && !ctx.has_subgroups() {
            continue;
        }
        masked_render_matches(ctx, &p, &o, &c, kernel, lit);
    }
    masked_cwbvh_matches(ctx, &p);
    // Kernels without the filter refuse a masked scene rather than ignore its mask.
    let err = GpuRenderer::new(ctx, &p, Kernel::Plain, TraceOptions::default())
        .and_then(|r| r.render(&p, &o))
        .expect_err("the plain kernel has no alpha filter");
    assert!(err.to_string().contains("alpha"), "{err}");
}

fn masked_render_matches(
    ctx: &raypack::gpu::GpuContext,
    p: &Prepared,
    o: &RenderOptions,
    c: &Image,
    kernel: Kernel,
    lit: f32,
) {
    let r = GpuRenderer::new(ctx, p, kernel, TraceOptions::default()).expect("renderer");
    let g = r.render(p, o).expect("GPU render of a masked scene");
    let (gf, cf) = (lit_fraction(&g, lit).0, lit_fraction(c, lit).0);
    assert!(
        (0.3..0.7).contains(&gf),
        "GPU {kernel:?}: {:.0} % of the shadow is lit",
        100.0 * gf
    );
    // Pixel for pixel, lit or dark alike (the hole edges may round differently).
    let differ = g
        .color
        .iter()
        .zip(&c.color)
        .filter(|(a, b)| (grey(a) > 0.5 * lit) != (grey(b) > 0.5 * lit))
        .count();
    assert!(
        differ <= g.color.len() / 50,
        "{kernel:?}: {differ} pixels differ; lit {gf} vs {cf}"
    );
}

/// The compressed wide BVH's kernel (48-byte and indexed triangles) on the masked quad: shadow
/// rays from the floor under it are occluded where the CPU's filtered traversal says, and
/// rays from above hit the quad or, through its holes, the floor, as on the CPU.
fn masked_cwbvh_matches(ctx: &raypack::gpu::GpuContext, p: &Prepared) {
    use raypack::bvh::traverse::{AnyHit, intersect_filtered};
    use raypack::gpu::{GpuScene, SceneOptions, TraceConfig, Tracer};
    let mask = raypack::path::alpha::AlphaMask::new(p).expect("a masked scene");
    let filter = |prim: u32, u: f32, v: f32| mask.passes(p, prim, u, v);
    let n = 48;
    let grid = |f: &dyn Fn(f32, f32) -> raypack::Ray| -> Vec<raypack::Ray> {
        (0..n * n)
            .map(|i| {
                let (a, b) = ((i % n) as f32 + 0.5, (i / n) as f32 + 0.5);
                f(a / n as f32, b / n as f32)
            })
            .collect()
    };
    let to_light = -LIGHT_TRAVEL.normalize();
    // The shadow spans x in [−0.5, 1.5], z in [−1, 1] on the floor.
    let shadow = grid(&|a, b| {
        raypack::Ray::infinite(Vec3::new(-0.5 + 2.0 * a, 1e-3, -1.0 + 2.0 * b), to_light)
    });
    let down = grid(&|a, b| {
        raypack::Ray::infinite(Vec3::new(2.0 + 2.0 * a, 3.0, -1.0 + 2.0 * b), -Vec3::Y)
    });
    let opts = TraceOptions::default();
    let cpu_occluded = intersect_filtered(&p.bvh, &p.tris, &shadow, &AnyHit(opts), &filter);
    let cpu_down = intersect_filtered(&p.bvh, &p.tris, &down, &opts, &filter);
    let frac = cpu_occluded.iter().filter(|&&o| o).count() as f64 / shadow.len() as f64;
    assert!(
        (0.3..0.7).contains(&frac),
        "CPU: {frac} of the shadow rays occluded"
    );

    let cw = raypack::bvh::CwBvh::from_binary(&p.bvh, &p.tris);
    let positions: Vec<[f32; 3]> = p.scene.positions.iter().map(|v| v.to_array()).collect();
    let so = SceneOptions::default();
    let soup = GpuScene::new_cwbvh(ctx, &cw, &cw.gpu_triangles(&p.tris), &so).expect("upload");
    let indexed =
        GpuScene::new_cwbvh_indexed(ctx, &cw, &positions, &p.scene.indices, &so).expect("upload");
    let config = TraceConfig::for_kernel(Kernel::Cwbvh, ctx).with_options(opts);
    let tracer = Tracer::new(ctx, config).expect("tracer");
    for (name, mut scene) in [("48-byte", soup), ("indexed", indexed)] {
        raypack::path::alpha::upload(ctx, p, &mut scene).expect("alpha upload");
        assert!(scene.has_alpha_mask());
        let bits = tracer.occluded(&scene, &shadow).expect("occluded");
        let differ = (0..shadow.len())
            .filter(|&i| ((bits[i / 32] >> (i % 32)) & 1 == 1) != cpu_occluded[i])
            .count();
        // The holes' edges may round differently (bilinear alpha at the cutoff).
        assert!(
            differ <= shadow.len() / 50,
            "cwbvh {name}: {differ} shadow rays differ"
        );
        let hits = tracer.intersect(&scene, &down).expect("intersect");
        let differ = hits
            .iter()
            .zip(&cpu_down)
            .filter(|(g, c)| g.prim != c.prim)
            .count();
        assert!(
            differ <= down.len() / 50,
            "cwbvh {name}: {differ} hits differ"
        );
    }
}

/// Distinct base colours (quantised to 1/64) of the pixels that hit something.
fn base_colours(p: &Prepared) -> usize {
    let o = options(48, 1, 0, 1.0, CameraOverrides::default());
    let img = raypack::render_cpu(p, &o).expect("render");
    let mut seen: Vec<[u8; 3]> = img
        .albedo
        .iter()
        .zip(&img.depth)
        .filter(|(_, d)| d.is_finite())
        .map(|(a, _)| a.map(|c| (c * 64.0).round().clamp(0.0, 255.0) as u8))
        .collect();
    seen.sort_unstable();
    seen.dedup();
    seen.len()
}

#[test]
fn shared_scenes_render_with_their_png_and_jpeg_textures() {
    // Fox's texture is a palette of a few flat colours.
    for (rel, more) in [
        ("cesium_milk_truck/CesiumMilkTruck.gltf", 20),
        ("cesium_man/CesiumMan.gltf", 20),
        ("fox/Fox.glb", 2),
    ] {
        let file = raypack_testkit::shared_scene(rel);
        let scene = raypack::scene::load(&file.to_string_lossy()).expect("loads");
        assert!(
            !scene.textures.is_empty() && scene.materials.iter().any(Material::is_textured),
            "{rel}: no textures read"
        );
        let materials = scene.materials.len();
        let mut plain = scene.clone();
        for m in &mut plain.materials {
            m.base_color_texture = None;
        }
        let textured = base_colours(&Prepared::new(scene, &BuildConfig::balanced()));
        let untextured = base_colours(&Prepared::new(plain, &BuildConfig::balanced()));
        assert!(
            untextured <= materials,
            "{rel}: {untextured} colours from {materials} materials"
        );
        assert!(
            textured > untextured + more,
            "{rel}: {textured} base colours with textures, {untextured} without"
        );
    }
}

#[test]
fn an_obj_map_kd_texture_shows_the_right_way_up() {
    let dir = raypack_testkit::TempDir::new("materials-obj");
    // 2 × 2: red, green over blue, white (row 0 is the image's top).
    let png = image::RgbaImage::from_raw(
        2,
        2,
        [
            [255, 0, 0, 255],
            [0, 255, 0, 255],
            [0, 0, 255, 255],
            [255; 4],
        ]
        .concat(),
    )
    .expect("size");
    png.save(dir.path().join("grid.png")).expect("write png");
    dir.write("quad.mtl", "newmtl grid\nKd 1 1 1\nmap_Kd grid.png\n");
    let obj = dir.write(
        "quad.obj",
        "mtllib quad.mtl\nv -1 1 0\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\n\
         vt 0 1\nvt 0 0\nvt 1 0\nvt 1 1\nusemtl grid\nf 1/1 2/2 3/3 4/4\n",
    );
    let scene = raypack::scene::load(&obj.to_string_lossy()).expect("loads");
    assert_eq!(scene.textures.len(), 1, "map_Kd not read");
    let p = Prepared::new(scene, &BuildConfig::balanced());
    let cam = CameraOverrides {
        eye: Some(Vec3::new(0.0, 0.0, 1.0)),
        look_at: Some(Vec3::ZERO),
        up: Some(Vec3::Y),
        fov_deg: Some(90.0),
        fill: false,
    };
    let img = raypack::render_cpu(&p, &options(16, 1, 0, 0.0, cam)).expect("render");
    // Near the texel centres (pixels 4 and 11 of 16; OBJ textures repeat, so the edges
    // blend with the opposite side): red, green over blue.
    let at = |x: usize, y: usize| img.albedo[y * 16 + x];
    // Each corner's texel dominates its quarter (within the bilinear blend and the jitter).
    for (x, y, c, what) in [(4, 4, 0, "red"), (11, 4, 1, "green"), (4, 11, 2, "blue")] {
        let a = at(x, y);
        let others = (0..3).filter(|&k| k != c).map(|k| a[k]).fold(0.0, f32::max);
        assert!(
            a[c] > 0.8 && others < 0.2,
            "pixel ({x}, {y}) is {a:?}, not {what}"
        );
    }
}
