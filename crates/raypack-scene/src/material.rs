//! A surface's look: glTF 2.0's metallic-roughness material as far as raypack renders it
//! (base colour, emission, metallic, roughness, alpha mask, each a factor times an optional
//! texture), which OBJ materials map onto too.

use glam::{Vec2, Vec3, Vec4};

use crate::texture::{Texture, Wrap};

/// How a material's alpha (base-colour alpha factor × texture alpha) is used.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AlphaMode {
    /// Alpha is ignored.
    Opaque,
    /// The surface exists where alpha ≥ the cutoff and is a hole elsewhere, for camera,
    /// bounce and shadow rays alike. glTF `BLEND` is loaded as a mask at 0.5.
    Mask(f32),
}

/// One of a material's textures: which [`Texture`] of the scene, with its sampler's wrap
/// modes (u, v). Sampled at `TEXCOORD_0`, bilinearly at full resolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TextureRef {
    pub texture: u32,
    pub wrap: [Wrap; 2],
}

/// A surface's look, as far as raypack shades it.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    /// Linear RGB albedo (glTF `baseColorFactor`, OBJ `Kd`), times `base_color_texture`.
    pub base_color: Vec3,
    /// Linear RGB emitted radiance, times `emissive_texture`.
    pub emission: Vec3,
    /// Emits on both sides (glTF `doubleSided`); otherwise only on the side its geometric
    /// normal (counter-clockwise winding) points to. Surfaces reflect on both sides either way.
    pub double_sided: bool,
    /// glTF `metallicFactor` (times the blue channel of `metallic_roughness_texture`).
    pub metallic: f32,
    /// glTF `roughnessFactor` (times the green channel): GGX α = roughness².
    pub roughness: f32,
    /// Weight of the dielectric specular lobe (KHR_materials_specular's `specularFactor`):
    /// 1 for glTF, 0 for OBJ and generated scenes, whose materials are plain Lambertian.
    pub specular: f32,
    /// The base-colour alpha factor (times the texture's alpha).
    pub alpha: f32,
    pub alpha_mode: AlphaMode,
    /// sRGB-encoded RGBA.
    pub base_color_texture: Option<TextureRef>,
    /// sRGB-encoded RGB.
    pub emissive_texture: Option<TextureRef>,
    /// Linear; green = roughness, blue = metallic.
    pub metallic_roughness_texture: Option<TextureRef>,
}

impl Default for Material {
    /// A grey Lambertian surface (what a face without a material gets).
    fn default() -> Self {
        Self {
            name: "default".into(),
            base_color: Vec3::splat(0.8),
            emission: Vec3::ZERO,
            double_sided: false,
            metallic: 0.0,
            roughness: 1.0,
            specular: 0.0,
            alpha: 1.0,
            alpha_mode: AlphaMode::Opaque,
            base_color_texture: None,
            emissive_texture: None,
            metallic_roughness_texture: None,
        }
    }
}

/// A material evaluated at one surface point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    pub base_color: Vec3,
    pub alpha: f32,
    pub emission: Vec3,
    pub metallic: f32,
    pub roughness: f32,
}

impl Material {
    /// The cutoff below which the surface is a hole; `None` when opaque.
    pub fn cutoff(&self) -> Option<f32> {
        match self.alpha_mode {
            AlphaMode::Opaque => None,
            AlphaMode::Mask(c) => Some(c),
        }
    }

    /// True when some texture is sampled.
    pub fn is_textured(&self) -> bool {
        self.base_color_texture.is_some()
            || self.emissive_texture.is_some()
            || self.metallic_roughness_texture.is_some()
    }

    /// The factors times the textures at `uv` (`textures` is the scene's list).
    pub fn eval(&self, textures: &[Texture], uv: Vec2) -> SurfacePoint {
        let sample = |r: &Option<TextureRef>, srgb: bool| {
            r.and_then(|r| {
                let t = textures.get(r.texture as usize)?;
                Some(t.sample(uv, r.wrap, srgb))
            })
            .unwrap_or(Vec4::ONE)
        };
        let bc = sample(&self.base_color_texture, true);
        let em = sample(&self.emissive_texture, true);
        let mr = sample(&self.metallic_roughness_texture, false);
        SurfacePoint {
            base_color: self.base_color * bc.truncate(),
            alpha: self.alpha * bc.w,
            emission: self.emission * em.truncate(),
            metallic: (self.metallic * mr.z).clamp(0.0, 1.0),
            roughness: (self.roughness * mr.y).clamp(0.0, 1.0),
        }
    }

    /// Whether the surface exists at `uv` (always, unless alpha-masked).
    pub fn alpha_passes(&self, textures: &[Texture], uv: Vec2) -> bool {
        let Some(cutoff) = self.cutoff() else {
            return true;
        };
        let a = match self.base_color_texture {
            Some(r) => textures
                .get(r.texture as usize)
                .map_or(1.0, |t| t.sample(uv, r.wrap, true).w),
            None => 1.0,
        };
        self.alpha * a >= cutoff
    }
}
