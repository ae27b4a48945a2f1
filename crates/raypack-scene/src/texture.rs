//! Textures: RGBA8 images decoded with `image` (PNG, JPEG), sampled bilinearly at full
//! resolution with glTF's wrap modes, sRGB-decoded per texel before filtering (as a GPU's
//! `*Srgb` formats do, so that filtering happens in linear light). The GPU kernels'
//! `shaders/texture_bilinear.wgsl` is the twin of [`Texture::sample`].

use glam::{Vec2, Vec4};

/// A sampler's wrap mode along one axis (glTF `wrapS` / `wrapT`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Wrap {
    #[default]
    Repeat,
    ClampToEdge,
    MirroredRepeat,
}

impl Wrap {
    /// The WGSL twin's code.
    pub fn code(self) -> u32 {
        match self {
            Wrap::Repeat => 0,
            Wrap::ClampToEdge => 1,
            Wrap::MirroredRepeat => 2,
        }
    }

    /// Texel index `i` of an axis of `n` texels brought inside `0..n`.
    #[inline]
    pub fn apply(self, i: i32, n: u32) -> u32 {
        let n = n as i32;
        let j = match self {
            Wrap::Repeat => i.rem_euclid(n),
            Wrap::ClampToEdge => i.clamp(0, n - 1),
            Wrap::MirroredRepeat => {
                let p = i.rem_euclid(2 * n);
                if p < n { p } else { 2 * n - 1 - p }
            }
        };
        j as u32
    }
}

/// An RGBA8 image, rows from the top (the first row is `v = 0`, as glTF's UVs have it).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Texture {
    pub name: String,
    pub width: u32,
    pub height: u32,
    /// `width × height` texels, row-major, as stored (colour channels sRGB-encoded where the
    /// material says so).
    pub texels: Vec<[u8; 4]>,
}

/// The IEC 61966-2-1 sRGB decoding of an 8-bit value, to linear [0, 1].
#[inline]
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

impl Texture {
    /// Decodes a PNG or JPEG (any format `image` was built with, told apart by its bytes).
    pub fn decode(name: &str, bytes: &[u8]) -> Result<Self, String> {
        let img = image::load_from_memory(bytes).map_err(|e| e.to_string())?;
        let rgba = img.to_rgba8();
        let (width, height) = rgba.dimensions();
        if width == 0 || height == 0 {
            return Err("the image is empty".into());
        }
        let texels = rgba.pixels().map(|p| p.0).collect();
        Ok(Self {
            name: name.into(),
            width,
            height,
            texels,
        })
    }

    /// A texture from texels (tests and generated scenes); `texels.len()` must be
    /// `width × height`.
    pub fn from_texels(name: &str, width: u32, height: u32, texels: Vec<[u8; 4]>) -> Self {
        assert_eq!(texels.len(), (width * height) as usize, "texel count");
        Self {
            name: name.into(),
            width,
            height,
            texels,
        }
    }

    /// One texel, as [0, 1] floats, colour sRGB-decoded when `srgb`.
    #[inline]
    pub fn texel(&self, x: u32, y: u32, srgb: bool) -> Vec4 {
        let t = self.texels[(y * self.width + x) as usize];
        let f = |c: u8| f32::from(c) / 255.0;
        let c = |c: u8| if srgb { srgb_to_linear(f(c)) } else { f(c) };
        Vec4::new(c(t[0]), c(t[1]), c(t[2]), f(t[3]))
    }

    /// Bilinear sample at `uv` (texel centres at half-integers, as GPU samplers place them)
    /// with wrap modes `wrap` (u, v); colour sRGB-decoded before filtering when `srgb`,
    /// alpha always linear. A non-finite coordinate samples at 0.
    pub fn sample(&self, uv: Vec2, wrap: [Wrap; 2], srgb: bool) -> Vec4 {
        let clean = |x: f32| if x.is_finite() { x } else { 0.0 };
        let x = clean(uv.x) * self.width as f32 - 0.5;
        let y = clean(uv.y) * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        // Far outside [0, 1] the integer part saturates; wrapping it keeps it in range.
        let (ix, iy) = (x0 as i32, y0 as i32);
        let xs = [
            wrap[0].apply(ix, self.width),
            wrap[0].apply(ix.saturating_add(1), self.width),
        ];
        let ys = [
            wrap[1].apply(iy, self.height),
            wrap[1].apply(iy.saturating_add(1), self.height),
        ];
        let top = self.texel(xs[0], ys[0], srgb) * (1.0 - fx) + self.texel(xs[1], ys[0], srgb) * fx;
        let bottom =
            self.texel(xs[0], ys[1], srgb) * (1.0 - fx) + self.texel(xs[1], ys[1], srgb) * fx;
        top * (1.0 - fy) + bottom * fy
    }

    /// Halves the texture (2×2 box filter, odd edges clamped) until it has at most `max_side`
    /// texels on a side; returns the number of halvings.
    pub fn fit(&mut self, max_side: u32) -> u32 {
        let mut halvings = 0;
        while self.width > max_side.max(1) || self.height > max_side.max(1) {
            let (w, h) = (self.width.div_ceil(2), self.height.div_ceil(2));
            let mut out = Vec::with_capacity((w * h) as usize);
            for y in 0..h {
                for x in 0..w {
                    let mut acc = [0u32; 4];
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        let sx = (2 * x + dx).min(self.width - 1);
                        let sy = (2 * y + dy).min(self.height - 1);
                        let t = self.texels[(sy * self.width + sx) as usize];
                        for c in 0..4 {
                            acc[c] += u32::from(t[c]);
                        }
                    }
                    out.push(acc.map(|a| ((a + 2) / 4) as u8));
                }
            }
            (self.width, self.height, self.texels) = (w, h, out);
            halvings += 1;
        }
        halvings
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker() -> Texture {
        // 2×2: red, green / blue, white (alpha 0 on blue).
        Texture::from_texels(
            "checker",
            2,
            2,
            vec![[255, 0, 0, 255], [0, 255, 0, 255], [0, 0, 255, 0], [255; 4]],
        )
    }

    #[test]
    fn texel_centres_sample_exactly_and_wrap_modes_differ_outside() {
        let t = checker();
        let at = |u, v, w| t.sample(Vec2::new(u, v), [w, w], false);
        assert_eq!(at(0.25, 0.25, Wrap::Repeat), Vec4::new(1.0, 0.0, 0.0, 1.0));
        assert_eq!(at(0.75, 0.75, Wrap::Repeat), Vec4::ONE);
        // Half-way between red and green.
        assert_eq!(
            at(0.5, 0.25, Wrap::ClampToEdge),
            Vec4::new(0.5, 0.5, 0.0, 1.0)
        );
        // u = 0 lies between the last texel (wrapped) and the first.
        assert_eq!(at(0.0, 0.25, Wrap::Repeat), Vec4::new(0.5, 0.5, 0.0, 1.0));
        assert_eq!(
            at(0.0, 0.25, Wrap::ClampToEdge),
            Vec4::new(1.0, 0.0, 0.0, 1.0)
        );
        assert_eq!(at(1.25, 0.25, Wrap::Repeat), at(0.25, 0.25, Wrap::Repeat));
        assert_eq!(
            at(1.25, 0.25, Wrap::MirroredRepeat),
            at(0.75, 0.25, Wrap::Repeat)
        );
        assert_eq!(at(-7.0e9, 0.25, Wrap::Repeat).w, 1.0);
    }

    #[test]
    fn srgb_is_decoded_before_filtering() {
        let t = Texture::from_texels("g", 2, 1, vec![[0, 0, 0, 255], [255, 255, 255, 255]]);
        let mid = t.sample(Vec2::new(0.5, 0.5), [Wrap::ClampToEdge; 2], true);
        assert!((mid.x - 0.5).abs() < 1e-6, "{mid}");
        assert!((srgb_to_linear(188.0 / 255.0) - 0.5).abs() < 0.01);
    }

    #[test]
    fn fit_halves_until_the_limit() {
        let mut t = Texture::from_texels("big", 5, 3, vec![[200, 100, 50, 255]; 15]);
        assert_eq!(t.fit(2), 2);
        assert_eq!((t.width, t.height), (2, 1));
        assert!(t.texels.iter().all(|&p| p == [200, 100, 50, 255]));
    }
}
