//! The path tracer's materials: the table both backends read, and for textured scenes the
//! per-triangle UVs and the textures packed into one buffer of RGBA8 words (sampled in the
//! shader by `shaders/texture_bilinear.wgsl`, the twin of `raypack_scene::Texture::sample`).
//! Packed words rather than a texture array: the kernels are compute shaders that already
//! filter by hand, so the CPU reference and the GPU filter the same texels the same way, and
//! textures of any size share one binding. An untextured scene uploads none of it and its
//! kernels compose `shaders/path_untextured.wgsl`, which reads the factors only.

use bytemuck::{Pod, Zeroable};
use glam::{Vec2, Vec3};
use raypack_scene::{AlphaMode, Material, SurfacePoint, Texture, TextureRef};

use crate::render::{DEFAULT_ALBEDO, Prepared};

/// `PathMaterial`'s texture slot when it has no texture.
pub const NO_TEXTURE: u32 = u32::MAX;
/// Words of one texture's header in the packed buffer: offset, width, height, wrap modes.
pub const TEXTURE_HEADER_WORDS: usize = 4;

/// A material as the path tracer reads it. `repr(C)`, `Pod`, 64 bytes. WGSL twin: `Material`
/// in `shaders/path_common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PathMaterial {
    pub base_color: [f32; 3],
    /// 1: emits on both sides.
    pub double_sided: u32,
    pub emission: [f32; 3],
    /// Light-sampling density per unit area of its emissive triangles (their selection
    /// probability over area: the same for every triangle of the material, as lights are
    /// sampled by power); 0 when it does not emit.
    pub light_density: f32,
    pub metallic: f32,
    pub roughness: f32,
    pub specular: f32,
    pub alpha: f32,
    /// Texture slots ([`NO_TEXTURE`] when none): base colour, emissive, metallic-roughness.
    pub base_texture: u32,
    pub emissive_texture: u32,
    pub mr_texture: u32,
    /// The alpha-mask cutoff; negative when opaque.
    pub alpha_cutoff: f32,
}
const _: () = assert!(size_of::<PathMaterial>() == 64);

/// The materials of `p` and, when some material samples a texture, the texture slots (one per
/// (texture, wrap modes) pair) the table's slots index.
pub fn material_table(p: &Prepared) -> (Vec<PathMaterial>, Vec<TextureRef>) {
    let scene = &p.scene;
    if scene.materials.is_empty() {
        let m = Material {
            base_color: Vec3::splat(DEFAULT_ALBEDO),
            ..Material::default()
        };
        return (vec![to_path(&m, &mut Vec::new())], Vec::new());
    }
    let mut slots = Vec::new();
    let table = scene
        .materials
        .iter()
        .map(|m| to_path(m, &mut slots))
        .collect();
    (table, slots)
}

fn to_path(m: &Material, slots: &mut Vec<TextureRef>) -> PathMaterial {
    let mut slot = |r: Option<TextureRef>| match r {
        None => NO_TEXTURE,
        Some(r) => match slots.iter().position(|s| *s == r) {
            Some(i) => i as u32,
            None => {
                slots.push(r);
                (slots.len() - 1) as u32
            }
        },
    };
    PathMaterial {
        base_color: m.base_color.to_array(),
        double_sided: u32::from(m.double_sided),
        emission: m.emission.to_array(),
        light_density: 0.0,
        metallic: m.metallic.clamp(0.0, 1.0),
        roughness: m.roughness.clamp(0.0, 1.0),
        specular: m.specular.max(0.0),
        alpha: m.alpha,
        base_texture: slot(m.base_color_texture),
        emissive_texture: slot(m.emissive_texture),
        mr_texture: slot(m.metallic_roughness_texture),
        alpha_cutoff: match m.alpha_mode {
            AlphaMode::Opaque => -1.0,
            AlphaMode::Mask(c) => c,
        },
    }
}

/// The texture coordinates of triangle `prim` at barycentrics (`b1`, `b2`) of its second and
/// third vertices; (0, 0) without UVs.
#[inline]
pub fn uv_at(p: &Prepared, prim: usize, b1: f32, b2: f32) -> Vec2 {
    match &p.scene.uvs {
        Some(uvs) => {
            let [a, b, c] = p.scene.indices[prim].map(|i| uvs[i as usize]);
            a * (1.0 - b1 - b2) + b * b1 + c * b2
        }
        None => Vec2::ZERO,
    }
}

/// Per triangle, its three UVs (6 floats; zeros without UVs): what textured kernels bind.
pub fn triangle_uvs(p: &Prepared) -> Vec<[f32; 6]> {
    (0..p.scene.indices.len())
        .map(|t| match &p.scene.uvs {
            Some(uvs) => {
                let [a, b, c] = p.scene.indices[t].map(|i| uvs[i as usize]);
                [a.x, a.y, b.x, b.y, c.x, c.y]
            }
            None => [0.0; 6],
        })
        .collect()
}

/// Material `m` of the table at `uv`: the factors times the textures, the same arithmetic as
/// `raypack_scene::Material::eval` on the packed slots.
pub fn eval(
    m: &PathMaterial,
    slots: &[TextureRef],
    textures: &[Texture],
    uv: Vec2,
) -> SurfacePoint {
    let sample = |slot: u32, srgb: bool| match slots.get(slot as usize) {
        Some(r) => textures[r.texture as usize].sample(uv, r.wrap, srgb),
        None => glam::Vec4::ONE,
    };
    let bc = sample(m.base_texture, true);
    let em = sample(m.emissive_texture, true);
    let mr = sample(m.mr_texture, false);
    SurfacePoint {
        base_color: Vec3::from_array(m.base_color) * bc.truncate(),
        alpha: m.alpha * bc.w,
        emission: Vec3::from_array(m.emission) * em.truncate(),
        metallic: (m.metallic * mr.z).clamp(0.0, 1.0),
        roughness: (m.roughness * mr.y).clamp(0.0, 1.0),
    }
}

/// The textures of `slots` packed for the shader: per slot a header (offset of its texels in
/// words, width, height, wrap modes u | v << 2), then each texture's texels once, one RGBA8
/// word each (R in the low byte, as `unpack4x8unorm` reads it). Textures are halved (with a
/// log line) until everything fits `max_bytes`; `None` when even 1×1 textures do not.
pub fn pack_textures(
    slots: &[TextureRef],
    textures: &[Texture],
    max_bytes: u64,
) -> Option<Vec<u32>> {
    let mut used: Vec<u32> = slots.iter().map(|s| s.texture).collect();
    used.sort_unstable();
    used.dedup();
    let mut own: Vec<Texture> = used.iter().map(|&t| textures[t as usize].clone()).collect();
    let bytes = |own: &[Texture]| {
        4 * (slots.len() * TEXTURE_HEADER_WORDS) as u64
            + own.iter().map(|t| 4 * t.texels.len() as u64).sum::<u64>()
    };
    while bytes(&own) > max_bytes {
        let (i, t) = own
            .iter_mut()
            .enumerate()
            .max_by_key(|(_, t)| t.texels.len())?;
        if t.texels.len() <= 1 {
            return None;
        }
        let side = t.width.max(t.height) / 2;
        let (w, h) = (t.width, t.height);
        t.fit(side);
        log::warn!(
            "texture {} ('{}'): {w}x{h} halved to {}x{} to fit the GPU's {max_bytes}-byte \
             storage binding",
            used[i],
            t.name,
            t.width,
            t.height
        );
    }
    let mut offsets = Vec::with_capacity(own.len());
    let mut at = (slots.len() * TEXTURE_HEADER_WORDS) as u32;
    for t in &own {
        offsets.push(at);
        at += t.texels.len() as u32;
    }
    let mut out = Vec::with_capacity(at as usize);
    for s in slots {
        let i = used.binary_search(&s.texture).unwrap_or_default();
        let wrap = s.wrap[0].code() | (s.wrap[1].code() << 2);
        out.extend([offsets[i], own[i].width, own[i].height, wrap]);
    }
    for t in &own {
        out.extend(t.texels.iter().map(|&c| u32::from_le_bytes(c)));
    }
    Some(out)
}
