//! One image rendered as bands of rows in separate processes, and the bands joined again.
//!
//! Band `i/N` ([`band_rows`]) is rows `i·H/N .. (i+1)·H/N` of the `W×H` image. Its renderers
//! ([`render_cpu_rows`](crate::render::render_cpu_rows),
//! [`GpuRenderer::render_rows`](crate::GpuRenderer::render_rows)) trace exactly the rays of
//! those rows and seed every pixel by its index in the whole image, so a band is bit for bit
//! those rows of a whole render, and [`merge`] gives back the very file a whole render writes.
//!
//! Each band file carries its metadata in a JSON file beside it, named after it with `.json`
//! appended (`band0.png` → `band0.png.json`, [`sidecar_path`]): a sidecar works for PNG and
//! EXR alike, and is readable without an image tool. It holds a [`BandInfo`]: which band,
//! the whole image's size, a hash of the scene's content ([`scene_hash`]) and the options
//! that decide the pixels; [`merge`] refuses bands whose metadata differ or do not tile the
//! image exactly once.

use std::ops::Range;
use std::path::{Path, PathBuf};

use raypack_scene::Scene;
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::output::{Format, Image, check_not_input, write_atomically, write_image};
use crate::render::RenderOptions;
use crate::shard::Part;

/// [`BandInfo::kind`] of every band file.
pub const BAND_KIND: &str = "raypack band";

/// Refuses rows that are empty or reach past an image `height` rows high.
pub fn check_rows(rows: &Range<u32>, height: u32) -> Result<(), Error> {
    if rows.is_empty() || rows.end > height {
        return Err(Error::InvalidOption(format!(
            "rows {}..{} are not a band of an image {height} rows high",
            rows.start, rows.end
        )));
    }
    Ok(())
}

/// The rows of band `part` of an image `height` rows high; refuses more bands than rows.
pub fn band_rows(part: Part, height: u32) -> Result<Range<u32>, Error> {
    if part.count() > height {
        return Err(Error::InvalidOption(format!(
            "{} bands of an image {height} rows high: at most one band per row",
            part.count()
        )));
    }
    let r = part.range(u64::from(height));
    Ok(r.start as u32..r.end as u32)
}

/// A 64-bit FNV-1a hash of everything in `scene` that decides its pixels: vertices, indices,
/// normals, texture coordinates, materials, cameras and lights (not its name or source path,
/// so that the same scene at another path hashes alike).
pub fn scene_hash(scene: &Scene) -> u64 {
    let mut h = Fnv1a::default();
    h.field(bytemuck::cast_slice(&scene.positions));
    h.field(bytemuck::cast_slice(&scene.indices));
    h.field(
        scene
            .normals
            .as_deref()
            .map_or(&[][..], bytemuck::cast_slice),
    );
    h.field(scene.uvs.as_deref().map_or(&[][..], bytemuck::cast_slice));
    h.field(
        scene
            .material_ids
            .as_deref()
            .map_or(&[][..], bytemuck::cast_slice),
    );
    // Debug prints floats exactly (shortest round-trip form).
    let small = format!("{:?}{:?}{:?}", scene.materials, scene.cameras, scene.lights);
    h.field(small.as_bytes());
    h.0
}

/// FNV-1a, 64-bit (Fowler, Noll & Vo).
struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    /// Hashes the length, then the bytes, so that fields cannot run into each other.
    fn field(&mut self, bytes: &[u8]) {
        for &b in (bytes.len() as u64).to_le_bytes().iter().chain(bytes) {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
}

/// What a band file says about itself (its sidecar, [`sidecar_path`]).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BandInfo {
    /// Always [`BAND_KIND`].
    pub kind: String,
    /// The band's index, counted from 0, and the number of bands.
    pub band: u32,
    pub bands: u32,
    /// Size of the whole image.
    pub width: u32,
    pub height: u32,
    /// The whole image's rows this band holds.
    pub first_row: u32,
    pub rows: u32,
    /// The scene's name, for messages.
    pub scene: String,
    /// [`scene_hash`], 16 hex digits.
    pub scene_hash: String,
    /// Everything else that decides the pixels, compared verbatim: the render options and
    /// whatever the caller adds (the device kind, the kernel).
    pub options: String,
    /// What rendered it (an adapter name or the CPU): bands from different devices may
    /// differ in the last bit, so [`merge`] warns about them.
    pub device: String,
    /// The raypack version that rendered it.
    pub version: String,
}

impl BandInfo {
    /// The metadata of band `part` of the frame `opts` describes, rendered from `scene` on
    /// `device`; `extra` joins the options (settings outside [`RenderOptions`]).
    pub fn new(
        part: Part,
        opts: &RenderOptions,
        scene: &Scene,
        device: &str,
        extra: &str,
    ) -> Result<Self, Error> {
        let rows = band_rows(part, opts.height)?;
        Ok(Self {
            kind: BAND_KIND.into(),
            band: part.index(),
            bands: part.count(),
            width: opts.width,
            height: opts.height,
            first_row: rows.start,
            rows: rows.end - rows.start,
            scene: scene.name.clone(),
            scene_hash: format!("{:016x}", scene_hash(scene)),
            options: format!("{opts:?}{extra}"),
            device: device.into(),
            version: env!("CARGO_PKG_VERSION").into(),
        })
    }

    /// This band as a [`Part`].
    pub fn part(&self) -> Result<Part, Error> {
        Part::new(self.band, self.bands)
    }
}

/// Where the metadata of band file `band` lives: `band` with `.json` appended.
pub fn sidecar_path(band: &Path) -> PathBuf {
    let mut s = band.as_os_str().to_owned();
    s.push(".json");
    PathBuf::from(s)
}

/// Writes `image` (band `info`) to `path`, PNG or EXR by extension, then its sidecar; both
/// atomically, neither over one of `inputs`.
pub fn write_band(
    image: &Image,
    info: &BandInfo,
    path: &Path,
    inputs: &[PathBuf],
) -> Result<(), Error> {
    if (image.width, image.height) != (info.width, info.rows) {
        return Err(Error::InvalidOption(format!(
            "a band of {}x{} pixels is not band {}/{} of a {}x{} image ({} rows)",
            image.width, image.height, info.band, info.bands, info.width, info.height, info.rows
        )));
    }
    let sidecar = sidecar_path(path);
    check_not_input(&sidecar, inputs)?;
    write_image(image, path, inputs)?;
    let text = serde_json::to_string_pretty(info).map_err(|e| Error::Output {
        path: sidecar.clone(),
        reason: e.to_string(),
    })?;
    write_atomically(&sidecar, |tmp| {
        std::fs::write(tmp, text + "\n").map_err(|e| e.to_string())
    })
    .map_err(|reason| Error::Output {
        path: sidecar,
        reason,
    })
}

/// Reads the sidecar of band file `band`.
pub fn read_band_info(band: &Path) -> Result<BandInfo, Error> {
    let sidecar = sidecar_path(band);
    let text = std::fs::read_to_string(&sidecar).map_err(|e| {
        Error::Merge(format!(
            "{}: no band metadata at {} ({e}); bands are written by a tiled render",
            band.display(),
            sidecar.display()
        ))
    })?;
    let info: BandInfo = serde_json::from_str(&text)
        .map_err(|e| Error::Merge(format!("{}: {e}", sidecar.display())))?;
    if info.kind != BAND_KIND {
        return Err(Error::Merge(format!(
            "{}: not band metadata (kind '{}')",
            sidecar.display(),
            info.kind
        )));
    }
    Ok(info)
}

/// What [`merge`] joined.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Merged {
    pub width: u32,
    pub height: u32,
    pub bands: u32,
    pub scene: String,
}

/// Joins the band files `bands` (any order) into the whole image `out`, of the bands' own
/// format (PNG or EXR): converting would need what the render did between the two (8-bit
/// PNG colour holds no EXR channels, and a path-traced PNG is tone mapped). Refuses bands
/// that do not fit together — another size, scene, option set, band count or raypack
/// version, a band missing, repeated or not the size its metadata says, a mix of formats.
/// The file is byte for byte what a whole render writes, and never replaces a band.
pub fn merge(bands: &[PathBuf], out: &Path) -> Result<Merged, Error> {
    let out_format = Format::from_path(out)?;
    let infos = bands
        .iter()
        .map(|b| read_band_info(b))
        .collect::<Result<Vec<_>, _>>()?;
    let order = check_fit(bands, &infos)?;
    let inputs: Vec<PathBuf> = bands
        .iter()
        .flat_map(|b| [b.clone(), sidecar_path(b)])
        .collect();
    check_not_input(out, &inputs).map_err(|_| {
        Error::Merge(format!(
            "{} is one of the bands or their metadata",
            out.display()
        ))
    })?;
    let first = &infos[0];
    let merged = Merged {
        width: first.width,
        height: first.height,
        bands: first.bands,
        scene: first.scene.clone(),
    };
    let ext = |f: Format| if f == Format::Png { "png" } else { "exr" };
    match (Format::from_path(&bands[0])?, out_format) {
        (band, whole) if band != whole => {
            return Err(Error::Merge(format!(
                "{} bands merge into a .{0} file, not a .{}: render the bands as .{1} instead",
                ext(band),
                ext(whole)
            )));
        }
        (Format::Png, _) => {
            let mut rgb = Vec::with_capacity(3 * first.width as usize * first.height as usize);
            for &k in &order {
                rgb.extend(read_png_band(&bands[k], &infos[k])?);
            }
            crate::output::write_rgb8_png_atomically(out, &rgb, first.width, first.height)
                .map_err(|reason| Error::Output {
                    path: out.to_owned(),
                    reason,
                })?;
        }
        (Format::Exr, _) => {
            let mut whole = Image {
                width: first.width,
                height: first.height,
                ..Default::default()
            };
            for &k in &order {
                let band = read_exr_band(&bands[k], &infos[k])?;
                if k != order[0] && band.albedo.is_empty() != whole.albedo.is_empty() {
                    return Err(Error::Merge(format!(
                        "{}: albedo channels in some bands only",
                        bands[k].display()
                    )));
                }
                whole.color.extend(band.color);
                whole.depth.extend(band.depth);
                whole.normal.extend(band.normal);
                whole.albedo.extend(band.albedo);
            }
            write_image(&whole, out, &inputs)?;
        }
    }
    Ok(merged)
}

/// Checks that `infos` (of `bands`) are the bands of one image, each once; their indices in
/// band order.
fn check_fit(bands: &[PathBuf], infos: &[BandInfo]) -> Result<Vec<usize>, Error> {
    let (Some(b0), Some(first)) = (bands.first(), infos.first()) else {
        return Err(Error::Merge("no bands given".into()));
    };
    let format = Format::from_path(b0)?;
    for (b, info) in bands.iter().zip(infos) {
        let differs = |what: &str, a: &dyn std::fmt::Display, z: &dyn std::fmt::Display| {
            Error::Merge(format!(
                "{} does not fit {}: {what} {a} vs {z}",
                b.display(),
                b0.display()
            ))
        };
        let size = |i: &BandInfo| format!("{}x{}", i.width, i.height);
        if (info.width, info.height) != (first.width, first.height) {
            return Err(differs("image size", &size(info), &size(first)));
        }
        if info.bands != first.bands {
            return Err(differs("band count", &info.bands, &first.bands));
        }
        if info.scene_hash != first.scene_hash {
            let (a, z) = (
                format!("{} ({})", info.scene, info.scene_hash),
                format!("{} ({})", first.scene, first.scene_hash),
            );
            return Err(differs("scene", &a, &z));
        }
        if info.options != first.options {
            return Err(differs("options", &info.options, &first.options));
        }
        if info.version != first.version {
            return Err(differs("raypack version", &info.version, &first.version));
        }
        if Format::from_path(b)? != format {
            return Err(Error::Merge(format!(
                "{} and {} are of different formats",
                b.display(),
                b0.display()
            )));
        }
        let rows = band_rows(info.part()?, info.height)?;
        if (info.first_row, info.rows) != (rows.start, rows.end - rows.start) {
            return Err(Error::Merge(format!(
                "{}: rows {}+{} are not band {}/{} of {} rows",
                b.display(),
                info.first_row,
                info.rows,
                info.band,
                info.bands,
                info.height
            )));
        }
        if info.device != first.device {
            log::warn!(
                "{} was rendered on {}, {} on {}: the bands may differ in the last bit",
                b.display(),
                info.device,
                b0.display(),
                first.device
            );
        }
    }
    let mut order: Vec<Option<usize>> = vec![None; first.bands as usize];
    for (k, info) in infos.iter().enumerate() {
        if let Some(j) = order[info.band as usize].replace(k) {
            return Err(Error::Merge(format!(
                "{} and {} are both band {}/{}",
                bands[j].display(),
                bands[k].display(),
                info.band,
                info.bands
            )));
        }
    }
    order
        .iter()
        .enumerate()
        .map(|(i, k)| k.ok_or_else(|| Error::Merge(format!("band {i}/{} is missing", first.bands))))
        .collect()
}

/// Refuses a band file whose pixels are not the size its metadata says.
fn check_band_size(path: &Path, info: &BandInfo, width: usize, height: usize) -> Result<(), Error> {
    if (width, height) != (info.width as usize, info.rows as usize) {
        return Err(Error::Merge(format!(
            "{}: {width}x{height} pixels, but its metadata says {}x{}",
            path.display(),
            info.width,
            info.rows
        )));
    }
    Ok(())
}

/// The 8-bit RGB pixels of a PNG band.
fn read_png_band(path: &Path, info: &BandInfo) -> Result<Vec<u8>, Error> {
    let unreadable = |e: &dyn std::fmt::Display| Error::Merge(format!("{}: {e}", path.display()));
    let img = image::open(path).map_err(|e| unreadable(&e))?;
    let image::DynamicImage::ImageRgb8(rgb) = img else {
        return Err(unreadable(&"not an 8-bit RGB PNG"));
    };
    check_band_size(path, info, rgb.width() as usize, rgb.height() as usize)?;
    Ok(rgb.into_raw())
}

/// The channels of an EXR band, as [`crate::output::write_image`] writes them.
fn read_exr_band(path: &Path, info: &BandInfo) -> Result<Image, Error> {
    let unreadable = |e: &dyn std::fmt::Display| Error::Merge(format!("{}: {e}", path.display()));
    let exr = exr::prelude::read_first_flat_layer_from_file(path).map_err(|e| unreadable(&e))?;
    let layer = &exr.layer_data;
    check_band_size(path, info, layer.size.0, layer.size.1)?;
    let channel = |name: &str| {
        layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name == *name)
            .map(|c| match &c.sample_data {
                exr::prelude::FlatSamples::F32(v) => Ok(v.as_slice()),
                _ => Err(unreadable(&format!("channel {name} is not 32-bit float"))),
            })
    };
    let need = |name: &str| {
        channel(name).unwrap_or_else(|| Err(unreadable(&format!("no channel {name}"))))
    };
    let triple = |names: [&str; 3]| -> Result<Vec<[f32; 3]>, Error> {
        let [x, y, z] = [need(names[0])?, need(names[1])?, need(names[2])?];
        Ok(x.iter()
            .zip(y)
            .zip(z)
            .map(|((&x, &y), &z)| [x, y, z])
            .collect())
    };
    let albedo = match channel("albedo.R") {
        Some(_) => triple(["albedo.R", "albedo.G", "albedo.B"])?,
        None => Vec::new(),
    };
    Ok(Image {
        width: info.width,
        height: info.rows,
        color: triple(["R", "G", "B"])?,
        depth: need("Z")?.to_vec(),
        normal: triple(["N.X", "N.Y", "N.Z"])?,
        albedo,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bands_tile_the_rows() {
        let rows = |i, n| band_rows(Part::new(i, n).expect("part"), 10).expect("rows");
        assert_eq!([rows(0, 3), rows(1, 3), rows(2, 3)], [0..3, 3..6, 6..10]);
        assert_eq!(rows(0, 1), 0..10);
        assert!(band_rows(Part::new(0, 11).expect("part"), 10).is_err());
        assert!(check_rows(&(3..3), 10).is_err() && check_rows(&(8..11), 10).is_err());
    }

    #[test]
    fn the_scene_hash_sees_content_not_names() {
        let a = raypack_scene::load("gen:cornell").expect("cornell");
        let mut b = a.clone();
        b.name = "other".into();
        b.source.push("elsewhere.obj".into());
        assert_eq!(scene_hash(&a), scene_hash(&b));
        b.positions[0].x += 1e-6;
        assert_ne!(scene_hash(&a), scene_hash(&b));
        let mut c = a.clone();
        c.materials[0].base_color.y += 0.5;
        assert_ne!(scene_hash(&a), scene_hash(&c));
    }

    #[test]
    fn sidecars_sit_beside_their_band() {
        assert_eq!(
            sidecar_path(Path::new("out/band.2.png")),
            PathBuf::from("out/band.2.png.json")
        );
    }
}
