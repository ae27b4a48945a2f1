//! Rendered images and writing them: PNG (8-bit sRGB colour) and OpenEXR (linear RGB plus
//! depth `Z`, normal `N.X`, `N.Y`, `N.Z` and, when rendered, albedo `albedo.R`, `albedo.G`,
//! `albedo.B` channels, 32-bit float: what denoisers take).
//!
//! Writes are atomic: the image goes to a temporary file beside the target and is renamed
//! over it only when complete, so a failure never leaves a half-written output; and a target
//! that is one of the scene's input files is refused.

use std::path::{Path, PathBuf};

use crate::Error;

/// A rendered frame: linear RGB colour, hit distance (`+inf` on a miss) and world-space
/// shading normal (zero on a miss), row-major, top row first.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub color: Vec<[f32; 3]>,
    pub depth: Vec<f32>,
    pub normal: Vec<[f32; 3]>,
    /// Base colour at the first hit, averaged over the pixel's samples (path tracing); empty
    /// when the renderer does not produce it.
    pub albedo: Vec<[f32; 3]>,
}

impl Image {
    pub fn new(width: u32, height: u32) -> Self {
        let n = (width * height) as usize;
        Self {
            width,
            height,
            color: vec![[0.0; 3]; n],
            depth: vec![f32::INFINITY; n],
            normal: vec![[0.0; 3]; n],
            albedo: Vec::new(),
        }
    }

    /// 8-bit sRGB-encoded RGB bytes.
    pub fn to_srgb8(&self) -> Vec<u8> {
        self.color
            .iter()
            .flat_map(|c| c.map(linear_to_srgb8))
            .collect()
    }

    /// Root-mean-square difference of the colour channels against another image of the same
    /// size (in linear units); `None` when the sizes differ.
    pub fn rmse(&self, other: &Image) -> Option<f64> {
        if self.width != other.width || self.height != other.height {
            return None;
        }
        let s: f64 = self
            .color
            .iter()
            .zip(&other.color)
            .flat_map(|(a, b)| (0..3).map(move |k| (a[k] as f64 - b[k] as f64).powi(2)))
            .sum();
        Some((s / (3.0 * self.color.len().max(1) as f64)).sqrt())
    }
}

/// Linear [0, 1] to the sRGB transfer curve, 8 bits.
pub fn linear_to_srgb8(x: f32) -> u8 {
    let x = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
    let s = if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

/// The output formats, chosen by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Png,
    Exr,
}

impl Format {
    pub fn from_path(path: &Path) -> Result<Self, Error> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("png") => Ok(Self::Png),
            Some("exr") => Ok(Self::Exr),
            _ => Err(Error::Output {
                path: path.to_owned(),
                reason: "unknown image format: use a .png or .exr file name".into(),
            }),
        }
    }
}

/// Refuses `path` if it names one of `inputs` (compared after canonicalisation when both exist).
pub fn check_not_input(path: &Path, inputs: &[PathBuf]) -> Result<(), Error> {
    let canon = |p: &Path| std::fs::canonicalize(p).ok();
    let target = canon(path);
    for input in inputs {
        let same = match (&target, canon(input)) {
            (Some(a), Some(b)) => *a == b,
            _ => path == input,
        };
        if same {
            return Err(Error::OutputIsInput {
                path: path.to_owned(),
            });
        }
    }
    Ok(())
}

/// Writes `image` to `path` (format from the extension), never replacing one of `inputs`.
pub fn write_image(image: &Image, path: &Path, inputs: &[PathBuf]) -> Result<(), Error> {
    check_not_input(path, inputs)?;
    let format = Format::from_path(path)?;
    write_atomically(path, |tmp| match format {
        Format::Png => write_png(image, tmp),
        Format::Exr => write_exr(image, tmp),
    })
    .map_err(|reason| Error::Output {
        path: path.to_owned(),
        reason,
    })
}

/// Writes `path` through `write(tmp)` on a temporary file in the same directory, renamed into
/// place once complete: a failed or interrupted write never leaves a half-written `path` (the
/// temporary is removed on error). The error is the reason, for the caller's error type.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<(), String> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        return Err(format!("directory {} does not exist", dir.display()));
    }
    let file_name = path.file_name().ok_or_else(|| "no file name".to_string())?;
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        file_name.to_string_lossy(),
        std::process::id()
    ));
    let result = write(&tmp).and_then(|()| std::fs::rename(&tmp, path).map_err(|e| e.to_string()));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Encodes 8-bit RGB pixels as a PNG at `path`, atomically ([`write_atomically`]).
pub fn write_rgb8_png_atomically(
    path: &Path,
    rgb: &[u8],
    width: u32,
    height: u32,
) -> Result<(), String> {
    write_atomically(path, |tmp| {
        image::save_buffer_with_format(
            tmp,
            rgb,
            width,
            height,
            image::ExtendedColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .map_err(|e| e.to_string())
    })
}

fn write_png(image: &Image, path: &Path) -> Result<(), String> {
    image::save_buffer_with_format(
        path,
        &image.to_srgb8(),
        image.width,
        image.height,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .map_err(|e| e.to_string())
}

fn write_exr(image: &Image, path: &Path) -> Result<(), String> {
    use exr::prelude::*;
    let size = (image.width as usize, image.height as usize);
    let chan = |name: &str, v: Vec<f32>| AnyChannel::new(name, FlatSamples::F32(v));
    let col = |k: usize| image.color.iter().map(|c| c[k]).collect::<Vec<_>>();
    let nor = |k: usize| image.normal.iter().map(|c| c[k]).collect::<Vec<_>>();
    let mut channels = vec![
        chan("R", col(0)),
        chan("G", col(1)),
        chan("B", col(2)),
        chan("Z", image.depth.clone()),
        chan("N.X", nor(0)),
        chan("N.Y", nor(1)),
        chan("N.Z", nor(2)),
    ];
    if image.albedo.len() == image.color.len() {
        let alb = |k: usize| image.albedo.iter().map(|c| c[k]).collect::<Vec<_>>();
        channels.extend([
            chan("albedo.R", alb(0)),
            chan("albedo.G", alb(1)),
            chan("albedo.B", alb(2)),
        ]);
    }
    let layer = Layer::new(
        size,
        LayerAttributes::named("raypack"),
        Encoding::FAST_LOSSLESS,
        AnyChannels::sort(channels.into()),
    );
    Image::from_layer(layer)
        .write()
        .to_file(path)
        .map_err(|e| e.to_string())
}
