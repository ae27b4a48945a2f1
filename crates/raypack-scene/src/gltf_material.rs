//! glTF materials with their textures: `pbrMetallicRoughness` (base colour, metallic and
//! roughness factors and textures), the emissive factor and texture, `alphaMode` and
//! `alphaCutoff`, `doubleSided`; the images the textures use, decoded once each.
//!
//! - **Images** come from a buffer view (`.glb`), a `data:` URI or a file next to the `.gltf`;
//!   PNG and JPEG. One that cannot be read or decoded is a warning and its textures are left
//!   out (the factors remain): the geometry is still good.
//! - **Samplers**: the wrap modes; filtering is always bilinear at full resolution.
//! - **Alpha**: `MASK` with its cutoff; `BLEND` is loaded as `MASK` at 0.5 with a log line
//!   (raypack traces no transparency).
//! - **Not read** (each named once in the log): normal, occlusion textures, texture sets other
//!   than `TEXCOORD_0`.

use std::collections::HashMap;

use glam::Vec3;
use gltf::texture::WrappingMode;

use crate::gltf_file::GltfFile;
use crate::{AlphaMode, Material, Texture, TextureRef, Wrap};

/// The name of a material index for messages and unnamed materials.
fn material_name(m: &gltf::Material<'_>) -> String {
    m.name().map_or_else(
        || format!("material {}", m.index().unwrap_or(0)),
        str::to_owned,
    )
}

/// A material's factors, its textures left out ([`materials`] adds them).
pub fn factors(m: &gltf::Material<'_>) -> Material {
    let pbr = m.pbr_metallic_roughness();
    let [r, g, b, a] = pbr.base_color_factor();
    let alpha_mode = match m.alpha_mode() {
        gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
        gltf::material::AlphaMode::Mask => AlphaMode::Mask(m.alpha_cutoff().unwrap_or(0.5)),
        gltf::material::AlphaMode::Blend => AlphaMode::Mask(0.5),
    };
    Material {
        name: material_name(m),
        base_color: Vec3::new(r, g, b),
        emission: Vec3::from_array(m.emissive_factor()),
        double_sided: m.double_sided(),
        metallic: pbr.metallic_factor(),
        roughness: pbr.roughness_factor(),
        specular: 1.0,
        alpha: a,
        alpha_mode,
        ..Material::default()
    }
}

fn wrap(mode: WrappingMode) -> Wrap {
    match mode {
        WrappingMode::Repeat => Wrap::Repeat,
        WrappingMode::ClampToEdge => Wrap::ClampToEdge,
        WrappingMode::MirroredRepeat => Wrap::MirroredRepeat,
    }
}

/// The encoded bytes of an image.
fn image_bytes(file: &GltfFile, image: &gltf::Image<'_>) -> Result<Vec<u8>, String> {
    match image.source() {
        gltf::image::Source::View { view, .. } => {
            let buffer = file
                .buffers
                .get(view.buffer().index())
                .ok_or("its buffer is missing")?;
            let end = view.offset().checked_add(view.length());
            end.and_then(|end| buffer.get(view.offset()..end))
                .map(<[u8]>::to_vec)
                .ok_or_else(|| "its buffer view lies outside its buffer".into())
        }
        gltf::image::Source::Uri { uri, .. } if uri.starts_with("data:") => {
            gltf::buffer::Data::from_source(gltf::buffer::Source::Uri(uri), None)
                .map(|d| d.0)
                .map_err(|e| format!("bad data URI: {e}"))
        }
        gltf::image::Source::Uri { uri, .. } => {
            let decoded = crate::gltf_file::percent_decode(uri)
                .ok_or_else(|| format!("URI '{uri}' is not valid percent-encoded UTF-8"))?;
            let base = file.path.parent().unwrap_or(std::path::Path::new(""));
            let path = base.join(decoded);
            std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))
        }
    }
}

/// The document's materials (with their textures) and the decoded images those textures
/// use, which [`TextureRef::texture`] indexes.
pub fn materials(file: &GltfFile) -> (Vec<Material>, Vec<Texture>) {
    let doc = &file.document;
    let path = file.path.display();
    let mut textures: Vec<Texture> = Vec::new();
    // glTF image index → index in `textures`, or None when it could not be read.
    let mut images: HashMap<usize, Option<u32>> = HashMap::new();
    let mut ignored: Vec<&str> = Vec::new();
    let mut note = |what: &'static str| {
        if !ignored.contains(&what) {
            ignored.push(what);
        }
    };
    let mut texture_ref = |info: gltf::texture::Texture<'_>, set: u32| -> Option<TextureRef> {
        if set != 0 {
            log::warn!(
                "{path}: texture {} uses TEXCOORD_{set}; TEXCOORD_0 used",
                info.index()
            );
        }
        let image = info.source();
        let slot = images.entry(image.index()).or_insert_with(|| {
            let name = image
                .name()
                .map_or_else(|| format!("image {}", image.index()), str::to_owned);
            match image_bytes(file, &image).and_then(|b| Texture::decode(&name, &b)) {
                Ok(t) => {
                    log::info!("{path}: {name}: {}x{} texels", t.width, t.height);
                    textures.push(t);
                    Some((textures.len() - 1) as u32)
                }
                Err(e) => {
                    log::warn!("{path}: {name}: {e}; its textures are left out");
                    None
                }
            }
        });
        let slot = (*slot)?;
        let s = info.sampler();
        Some(TextureRef {
            texture: slot,
            wrap: [wrap(s.wrap_s()), wrap(s.wrap_t())],
        })
    };
    let materials = doc
        .materials()
        .map(|m| {
            let pbr = m.pbr_metallic_roughness();
            let mut out = factors(&m);
            if m.alpha_mode() == gltf::material::AlphaMode::Blend {
                log::info!(
                    "{path}: material '{}': alphaMode BLEND rendered as MASK at 0.5",
                    out.name
                );
            }
            out.base_color_texture = pbr
                .base_color_texture()
                .and_then(|t| texture_ref(t.texture(), t.tex_coord()));
            out.metallic_roughness_texture = pbr
                .metallic_roughness_texture()
                .and_then(|t| texture_ref(t.texture(), t.tex_coord()));
            out.emissive_texture = m
                .emissive_texture()
                .and_then(|t| texture_ref(t.texture(), t.tex_coord()));
            if m.normal_texture().is_some() {
                note("normal textures");
            }
            if m.occlusion_texture().is_some() {
                note("occlusion textures");
            }
            out
        })
        .collect();
    for what in ignored {
        log::info!("{path}: {what} are not applied");
    }
    (materials, textures)
}
