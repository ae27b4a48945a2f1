//! Secondary rays made on the CPU from the CPU reference's primary hits (shadow, AO, diffuse),
//! the one recipe `raypack bench` traces and `--dump-rays` writes in the PEERS format
//! (`benches/peers/scene.py`'s files plus a per-ray `ray_tmax.f32`).

use std::path::Path;

use anyhow::{Context, Result, bail};
use raypack::Prepared;
use raypack::bvh::{Hit, Ray};
use raypack::render::{AO_RADIUS, ShadingLight, cosine_direction, hash2, shadow_ray, surface};

/// The `kind` rays (`shadow`, `ao` or `diffuse`) of every primary ray that hit, in ray order:
/// AO rays end at `AO_RADIUS` scene diagonals, diffuse rays are unbounded.
pub fn secondary_rays(
    p: &Prepared,
    kind: &str,
    primary: &[Ray],
    hits: &[Hit],
    light: &ShadingLight,
) -> Vec<Ray> {
    let ao_len = AO_RADIUS * p.diagonal();
    primary
        .iter()
        .zip(hits)
        .enumerate()
        .filter(|(_, (_, h))| h.is_hit())
        .map(|(i, (r, h))| {
            let s = surface(p, r, h);
            let (u1, u2) = hash2(i as u32, 0);
            match kind {
                "shadow" => shadow_ray(&s, light),
                "ao" => Ray::new(s.position, cosine_direction(s.ns, u1, u2), 0.0, ao_len),
                _ => Ray::infinite(s.position, cosine_direction(s.ns, u1, u2)),
            }
        })
        .collect()
}

fn write_f32s(path: &Path, values: impl Iterator<Item = f32>) -> Result<()> {
    let bytes: Vec<u8> = values.flat_map(f32::to_le_bytes).collect();
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// Writes `rays` over `p`'s triangles as a PEERS dump in `dir` (created; an existing dump
/// there is replaced, never the scene itself): `tris.f32`, `ray_origins.f32`, `ray_dirs.f32`,
/// `ray_tmax.f32` (`+inf` written as 1e30, the peers' unbounded) and `meta.json`. Every ray
/// starts at `tmin = 0`, which the peers assume.
pub fn write_dump(dir: &Path, p: &Prepared, rays: &[Ray], kind: &str) -> Result<()> {
    if rays.iter().any(|r| r.tmin != 0.0) {
        bail!("a PEERS dump has no tmin: every ray must start at 0");
    }
    let tris_path = dir.join("tris.f32");
    if p.scene.source.iter().any(|s| s == &tris_path) {
        bail!("{} is the scene being read: dump elsewhere", dir.display());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write_f32s(
        &tris_path,
        p.tris
            .iter()
            .flat_map(|t| t.iter().flat_map(|v| v.to_array())),
    )?;
    write_f32s(
        &dir.join("ray_origins.f32"),
        rays.iter().flat_map(|r| r.origin),
    )?;
    write_f32s(&dir.join("ray_dirs.f32"), rays.iter().flat_map(|r| r.dir))?;
    write_f32s(
        &dir.join("ray_tmax.f32"),
        rays.iter()
            .map(|r| if r.tmax.is_finite() { r.tmax } else { 1e30 }),
    )?;
    let meta = serde_json::json!({
        "scene": p.scene.name,
        "rays_kind": kind,
        "triangles": p.tris.len(),
        "rays": rays.len(),
        "width": rays.len(),
        "height": 1,
    });
    std::fs::write(dir.join("meta.json"), serde_json::to_string_pretty(&meta)?)
        .with_context(|| format!("writing {}/meta.json", dir.display()))
}

/// The per-ray `ray_tmax.f32` of a `raw:` dump (beside its `tris.f32`), when present: 1e30
/// and above read as unbounded.
pub fn dump_tmax(p: &Prepared, rays: usize) -> Result<Option<Vec<f32>>> {
    let Some(dir) = p
        .scene
        .source
        .iter()
        .find(|s| s.file_name().is_some_and(|n| n == "tris.f32"))
        .and_then(|s| s.parent())
    else {
        return Ok(None);
    };
    let path = dir.join("ray_tmax.f32");
    if !path.exists() {
        return Ok(None);
    }
    let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    if bytes.len() != rays * 4 {
        bail!(
            "{}: {} bytes for {rays} rays (4 each)",
            path.display(),
            bytes.len()
        );
    }
    Ok(Some(
        bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .map(|t| if t >= 1e30 { f32::INFINITY } else { t })
            .collect(),
    ))
}
