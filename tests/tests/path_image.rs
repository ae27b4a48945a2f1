//! The first image looks ray-traced: on the default Cornell box render, and on the README's
//! `assets/cornell.png`, the floor in the short block's shadow is darker than the open floor,
//! the shadow's edge is a penumbra several pixels wide, and the back wall is redder by the red
//! wall than by the green one. Lambert shading (a point light, no bounces) fails the checks.

use glam::Vec3;
use raypack::bvh::build::BuildConfig;
use raypack::bvh::traverse::intersect_brute_force;
use raypack::gpu::TraceOptions;
use raypack::path::PathOptions;
use raypack::{
    CameraOverrides, Image, PinholeCamera, Prepared, RenderOptions, Shading, render_cpu,
};

fn cornell() -> Prepared {
    let scene = raypack::scene::load("gen:cornell").expect("gen:cornell");
    Prepared::new(scene, &BuildConfig::balanced())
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
        let (eye, f) = (
            Vec3::from_array(self.cam.eye),
            Vec3::from_array(self.cam.forward),
        );
        let (r, u) = (
            Vec3::from_array(self.cam.right),
            Vec3::from_array(self.cam.up),
        );
        let d = x - eye;
        let z = d.dot(f);
        let sx = d.dot(r) / (r.length_squared() * z);
        let sy = d.dot(u) / (u.length_squared() * z);
        let (w, h) = (self.cam.width as f32, self.cam.height as f32);
        let (i, j) = ((sx + 1.0) * 0.5 * w, (1.0 - sy) * 0.5 * h);
        let ray = raypack::bvh::Ray::new(eye, d, 0.0, 1.0 - 1e-3);
        let hidden = intersect_brute_force(&self.p.tris, &ray, &TraceOptions::default()).is_hit();
        (z > 0.0 && i >= 0.0 && j >= 0.0 && i < w && j < h && !hidden)
            .then_some((i as u32, j as u32))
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
                let y = raypack::path::sampling::sample_triangle(
                    *a,
                    *b - *a,
                    *c - *a,
                    u / 8.0,
                    v / 8.0,
                );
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
        let at =
            |px: (u32, u32)| Vec3::from_array(image.color[(px.1 * image.width + px.0) as usize]);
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
        // NaN fails too.
        let darker = self.umbra < 0.5 * self.open;
        if !darker {
            f.push(format!(
                "shadowed floor {:.4}, open floor {:.4}",
                self.umbra, self.open
            ));
        }
        if self.penumbra_pixels < 5 {
            f.push(format!("a shadow edge of {} pixels", self.penumbra_pixels));
        }
        let redder = self.red_side > 1.05 * self.green_side;
        if !redder {
            f.push(format!(
                "back wall red/green {:.4} by the red wall, {:.4} by the green",
                self.red_side, self.green_side
            ));
        }
        f
    }
}

/// The default path-traced frame (default samples, bounces and seed) at `size`².
fn default_frame(size: u32, shading: Shading) -> RenderOptions {
    RenderOptions {
        width: size,
        height: size,
        shading,
        path: PathOptions::default(),
        ..Default::default()
    }
}

#[test]
fn default_cornell_render_has_soft_shadows_and_colour_bleeding() {
    let view = CornellView::new(128);
    let looks = Looks::measure(
        &view,
        &render_cpu(&view.p, &default_frame(128, Shading::Path)).expect("render"),
    );
    assert!(
        looks.failures().is_empty(),
        "128² render: {:?}",
        looks.failures()
    );
    // Lambert shading (one point light, no bounces) shows neither penumbra nor bleeding.
    let lambert = render_cpu(&view.p, &default_frame(128, Shading::Lambert)).expect("render");
    let hard = Looks::measure(&view, &lambert);
    assert!(
        hard.penumbra_pixels < 5 && hard.red_side <= 1.05 * hard.green_side,
        "the checks cannot tell Lambert shading from path tracing: {} pixels of edge, \
         red/green {:.4} against {:.4}",
        hard.penumbra_pixels,
        hard.red_side,
        hard.green_side
    );
}

/// The sRGB transfer curve undone (the PNG holds tone-mapped values; orders survive both).
fn srgb_to_linear(v: u8) -> f32 {
    let s = f32::from(v) / 255.0;
    if s <= 0.04045 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

#[test]
fn readme_cornell_png_is_the_path_traced_1024_image() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/cornell.png");
    let png = image::open(path).expect("assets/cornell.png").to_rgb8();
    assert_eq!(
        png.dimensions(),
        (1024, 1024),
        "assets/cornell.png is not 1024²"
    );
    let mut image = Image::new(1024, 1024);
    for (c, p) in image.color.iter_mut().zip(png.pixels()) {
        *c = p.0.map(srgb_to_linear);
    }
    let looks = Looks::measure(&CornellView::new(1024), &image);
    assert!(
        looks.failures().is_empty(),
        "assets/cornell.png: {:?}",
        looks.failures()
    );
}

#[test]
fn cornell_with_a_bunny_stands_it_on_the_short_block() {
    let s = raypack::scene::load("gen:cornell:bunny=(gen:sphere:subdiv=2)").expect("spec");
    let box_tris = raypack::scene::generate::cornell().triangle_count();
    assert_eq!(s.triangle_count(), box_tris + 320);
    let ids = s.material_ids.as_deref().expect("materials");
    assert!(
        ids[box_tris..]
            .iter()
            .all(|&m| s.materials[m as usize].name == "white")
    );
    assert_eq!(s.normals.as_ref().map(Vec::len), Some(s.positions.len()));
    let lowest = (box_tris..s.triangle_count())
        .flat_map(|t| s.triangle(t))
        .map(|v| v.y)
        .fold(f32::INFINITY, f32::min);
    assert!(
        (lowest - 0.165).abs() < 1e-4,
        "the object's lowest point is at y = {lowest}"
    );
    assert!(raypack::scene::load("gen:cornell:bunny=nope.obj").is_err());
}
