//! Alpha masks: glTF `MASK` (and `BLEND`, loaded as a mask) surfaces are holes where
//! alpha = factor × base-colour texture alpha falls below the cutoff. The test runs on every
//! ray/triangle hit inside the traversal ([`raypack_bvh::traverse::intersect_filtered`]), so
//! closest hits (camera and bounce rays) and any hits (shadow rays) both pass through the
//! holes. Only a scene with a material that can cut (a texture, or a factor below its cutoff)
//! gets a mask; every other scene traces unfiltered.

use glam::Vec2;
use raypack_scene::{AlphaMode, Material, TextureRef};

use raypack_gpu::{GpuContext, GpuError, GpuScene};

use super::material::pack_textures;
use crate::Error;
use crate::render::Prepared;

/// Per triangle (scene order): its UVs, the cutoff the texture's alpha must reach (the
/// material's cutoff over its alpha factor; −1 for triangles that never cut, +∞ for ones
/// that always do) and the base-colour texture slot ([`u32::MAX`]: none, alpha 1).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AlphaMask {
    pub records: Vec<[f32; 8]>,
    /// The texture slots records name (base-colour textures of masked materials).
    pub slots: Vec<TextureRef>,
}

/// Whether `m` can cut holes at all.
fn cuts(m: &Material) -> bool {
    match m.alpha_mode {
        AlphaMode::Opaque => false,
        AlphaMode::Mask(c) => m.base_color_texture.is_some() || m.alpha < c,
    }
}

impl AlphaMask {
    /// The mask of `p`; `None` when no material of it can cut.
    pub fn new(p: &Prepared) -> Option<Self> {
        let scene = &p.scene;
        let ids = scene.material_ids.as_ref()?;
        if !scene.materials.iter().any(cuts) {
            return None;
        }
        let mut slots: Vec<TextureRef> = Vec::new();
        let per_material: Vec<(f32, u32)> = scene
            .materials
            .iter()
            .map(|m| {
                let AlphaMode::Mask(cutoff) = m.alpha_mode else {
                    return (-1.0, u32::MAX);
                };
                if !cuts(m) {
                    return (-1.0, u32::MAX);
                }
                let threshold = if m.alpha > 0.0 {
                    cutoff / m.alpha
                } else if cutoff <= 0.0 {
                    -1.0
                } else {
                    f32::INFINITY
                };
                let slot = m.base_color_texture.map_or(u32::MAX, |r| {
                    let i = slots.iter().position(|s| *s == r).unwrap_or_else(|| {
                        slots.push(r);
                        slots.len() - 1
                    });
                    i as u32
                });
                (threshold, slot)
            })
            .collect();
        let records = (0..scene.indices.len())
            .map(|t| {
                let m = (ids[t] as usize).min(per_material.len() - 1);
                let (threshold, slot) = per_material[m];
                let uv = match &scene.uvs {
                    Some(uvs) => scene.indices[t].map(|i| uvs[i as usize]),
                    None => [Vec2::ZERO; 3],
                };
                [
                    uv[0].x,
                    uv[0].y,
                    uv[1].x,
                    uv[1].y,
                    uv[2].x,
                    uv[2].y,
                    threshold,
                    f32::from_bits(slot),
                ]
            })
            .collect();
        Some(Self { records, slots })
    }

    /// Whether a hit of triangle `prim` at barycentrics (`u`, `v`) lands on the surface.
    #[inline]
    pub fn passes(&self, p: &Prepared, prim: u32, u: f32, v: f32) -> bool {
        let r = &self.records[prim as usize];
        let threshold = r[6];
        if threshold <= 0.0 {
            return true;
        }
        let a = match self.slots.get(r[7].to_bits() as usize) {
            None => 1.0,
            Some(s) => {
                let uv = Vec2::new(r[0], r[1]) * (1.0 - u - v)
                    + Vec2::new(r[2], r[3]) * u
                    + Vec2::new(r[4], r[5]) * v;
                p.scene.textures[s.texture as usize]
                    .sample(uv, s.wrap, false)
                    .w
            }
        };
        a >= threshold
    }
}

/// Gives `scene` (the GPU copy of `p`) `p`'s alpha mask, when it has one: the traversal then
/// runs the masked kernel variant, whose filter is [`AlphaMask::passes`]'s twin.
pub fn upload(ctx: &GpuContext, p: &Prepared, scene: &mut GpuScene) -> Result<(), Error> {
    let Some(mask) = AlphaMask::new(p) else {
        return Ok(());
    };
    let max = ctx.device().limits().max_storage_buffer_binding_size;
    let texels = pack_textures(&mask.slots, &p.scene.textures, max).ok_or_else(|| {
        GpuError::InvalidConfig {
            reason: format!(
                "the alpha-mask textures do not fit '{}'s {max}-byte binding",
                ctx.name()
            ),
        }
    })?;
    let records: Vec<[f32; 4]> = mask
        .records
        .iter()
        .flat_map(|r| [[r[0], r[1], r[2], r[3]], [r[4], r[5], r[6], r[7]]])
        .collect();
    scene.set_alpha_mask(ctx, &records, &texels)?;
    Ok(())
}
