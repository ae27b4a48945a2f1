//! Wavefront OBJ through `tobj` 4 (`triangulate`, `single_index`: polygons fan-triangulated
//! as (0,1,2), (0,2,3), …, and one index per corner so positions, normals and UVs line up per
//! vertex). Every object/group of the file is merged into one [`Scene`].
//!
//! Attributes, as far as the file has them:
//! - **normals / UVs**: `None` when no mesh of the file has them. When only some meshes have
//!   them, the scene keeps them and fills the rest: missing normals become area-weighted
//!   vertex normals of that mesh's own triangles (what a smooth-shaded OBJ viewer shows),
//!   missing UVs become (0, 0); a warning says which meshes were filled. A mesh whose faces
//!   give normals or UVs for only some corners counts as not having them.
//! - **materials**: from the `mtllib` files, `Kd` → `base_color`, `Ke` → `emission`, `map_Kd`
//!   → `base_color_texture` (repeating; an unreadable image is a warning). UVs are flipped to
//!   glTF's convention (v = 0 at the top row). Lambertian: no specular lobe. A missing
//!   or unreadable .mtl is a warning, not an error (the geometry is still good); the scene then
//!   has no materials. With materials, faces without a (known) `usemtl` get an appended
//!   default material.
//!
//! Errors: a file tobj cannot parse, a face with fewer than 3 vertices (typically a truncated
//! file: tobj would silently drop it) and a non-finite coordinate are
//! [`SceneError::Malformed`], naming the file and, where it can be found, the line.

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};

use crate::{Material, Scene, SceneError, Texture, TextureRef, Wrap};

/// Loads an OBJ file (and its .mtl files) into one flat scene. See the module docs.
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    let bytes = crate::read_file(path)?;
    let malformed = |reason: String| SceneError::Malformed {
        path: path.to_path_buf(),
        reason,
    };
    check_face_arity(&bytes).map_err(malformed)?;

    let options = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    let dir = path.parent().unwrap_or(Path::new(""));
    // tobj reports material errors without the file name; remember it ourselves.
    let mtl_failures: RefCell<Vec<(PathBuf, tobj::LoadError)>> = RefCell::new(Vec::new());
    let (models, materials) = tobj::load_obj_buf(&mut &bytes[..], &options, |mtl| {
        let mtl_path = dir.join(mtl);
        let result = tobj::load_mtl(&mtl_path);
        if let Err(e) = &result {
            mtl_failures.borrow_mut().push((mtl_path, *e));
        }
        result
    })
    .map_err(|e| {
        malformed(match first_bad_line(&bytes) {
            Some((line, why)) => format!("{e} (line {line}: {why})"),
            None => e.to_string(),
        })
    })?;
    for (mtl_path, e) in mtl_failures.into_inner() {
        log::warn!(
            "{}: material file {}: {e}; materials ignored",
            path.display(),
            mtl_path.display()
        );
    }
    let materials: Vec<tobj::Material> = materials.unwrap_or_else(|e| {
        log::warn!("{}: materials: {e}; materials ignored", path.display());
        Vec::new()
    });

    let mut scene = assemble(path, &models, &materials).map_err(malformed)?;
    // Name the OBJ line of a non-finite vertex (tobj's vertex order is not the file's).
    if scene.positions.iter().any(|p| !p.is_finite()) {
        return Err(malformed(match first_non_finite_vertex(&bytes) {
            Some((line, k)) => format!("line {line}: vertex {k} has a non-finite coordinate"),
            None => "a vertex has a non-finite coordinate".into(),
        }));
    }
    scene.name = path
        .file_stem()
        .map_or_else(|| "obj".into(), |s| s.to_string_lossy().into_owned());
    scene.source = vec![path.to_path_buf()];
    log::info!(
        "{}: {} meshes, {} triangles, {} vertices, normals {}, uvs {}, {} materials",
        path.display(),
        models.len(),
        scene.indices.len(),
        scene.positions.len(),
        scene.normals.is_some(),
        scene.uvs.is_some(),
        scene.materials.len()
    );
    Ok(scene)
}

/// Merges tobj's models into one scene (positions, attributes, materials; see module docs).
fn assemble(
    path: &Path,
    models: &[tobj::Model],
    materials: &[tobj::Material],
) -> Result<Scene, String> {
    let has =
        |m: &tobj::Mesh, attr: usize, per: usize| attr != 0 && attr == m.positions.len() / 3 * per;
    let with_normals = models
        .iter()
        .filter(|m| has(&m.mesh, m.mesh.normals.len(), 3))
        .count();
    let with_uvs = models
        .iter()
        .filter(|m| has(&m.mesh, m.mesh.texcoords.len(), 2))
        .count();
    let keep_normals = with_normals > 0;
    let keep_uvs = with_uvs > 0;
    if keep_normals && with_normals < models.len() {
        log::warn!(
            "{}: {} of {} meshes have no normals; smooth vertex normals computed for them",
            path.display(),
            models.len() - with_normals,
            models.len()
        );
    }
    if keep_uvs && with_uvs < models.len() {
        log::warn!(
            "{}: {} of {} meshes have no UVs; (0, 0) used for them",
            path.display(),
            models.len() - with_uvs,
            models.len()
        );
    }

    let (mut scene_materials, textures) = obj_materials(path, materials);
    let mut default_material: Option<u32> = None;

    let total_vertices: usize = models.iter().map(|m| m.mesh.positions.len() / 3).sum();
    let total_tris: usize = models.iter().map(|m| m.mesh.indices.len() / 3).sum();
    if total_vertices > u32::MAX as usize {
        return Err(format!(
            "{total_vertices} vertices: more than 32-bit indices can address"
        ));
    }
    let mut positions = Vec::with_capacity(total_vertices);
    let mut indices = Vec::with_capacity(total_tris);
    let mut normals = keep_normals.then(|| Vec::with_capacity(total_vertices));
    let mut uvs = keep_uvs.then(|| Vec::with_capacity(total_vertices));
    let mut material_ids = (!materials.is_empty()).then(|| Vec::with_capacity(total_tris));

    for model in models {
        let mesh = &model.mesh;
        if mesh.positions.len() % 3 != 0 || mesh.indices.len() % 3 != 0 {
            return Err(format!(
                "mesh '{}': incomplete vertex or triangle data",
                model.name
            ));
        }
        let base = positions.len() as u32;
        let local: Vec<Vec3> = mesh
            .positions
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect();
        let tris: Vec<[u32; 3]> = mesh
            .indices
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        if let Some(t) = tris
            .iter()
            .position(|t| t.iter().any(|&i| i as usize >= local.len()))
        {
            return Err(format!(
                "mesh '{}': triangle {t} indexes past its vertices",
                model.name
            ));
        }
        if let Some(out) = &mut normals {
            if has(mesh, mesh.normals.len(), 3) {
                out.extend(
                    mesh.normals
                        .chunks_exact(3)
                        .map(|c| Vec3::new(c[0], c[1], c[2])),
                );
            } else {
                out.extend(vertex_normals(&local, &tris));
            }
        }
        if let Some(out) = &mut uvs {
            if has(mesh, mesh.texcoords.len(), 2) {
                // OBJ's v grows upwards; glTF's (the scene's) downwards from the top row.
                out.extend(
                    mesh.texcoords
                        .chunks_exact(2)
                        .map(|c| Vec2::new(c[0], 1.0 - c[1])),
                );
            } else {
                out.extend(std::iter::repeat_n(Vec2::ZERO, local.len()));
            }
        }
        if let Some(ids) = &mut material_ids {
            let id = match mesh.material_id {
                Some(m) if m < materials.len() => m as u32,
                _ => *default_material.get_or_insert_with(|| {
                    scene_materials.push(Material::default());
                    (scene_materials.len() - 1) as u32
                }),
            };
            ids.extend(std::iter::repeat_n(id, tris.len()));
        }
        indices.extend(tris.iter().map(|t| t.map(|i| i + base)));
        positions.extend(local);
    }
    Ok(Scene {
        positions,
        indices,
        normals,
        uvs,
        material_ids,
        materials: scene_materials,
        textures,
        ..Scene::default()
    })
}

/// The scene materials of an OBJ's .mtl materials (`Kd`, `Ke`, `map_Kd`) and the textures
/// their `map_Kd` files hold, each file decoded once; an unreadable one is a warning.
fn obj_materials(path: &Path, materials: &[tobj::Material]) -> (Vec<Material>, Vec<Texture>) {
    let dir = path.parent().unwrap_or(Path::new(""));
    let mut textures = Vec::new();
    let mut files: HashMap<String, Option<u32>> = HashMap::new();
    let out = materials
        .iter()
        .map(|m| {
            let texture = m.diffuse_texture.as_ref().and_then(|file| {
                *files.entry(file.clone()).or_insert_with(|| {
                    let p = dir.join(file);
                    let decoded = std::fs::read(&p)
                        .map_err(|e| e.to_string())
                        .and_then(|b| Texture::decode(file, &b));
                    match decoded {
                        Ok(t) => {
                            textures.push(t);
                            Some((textures.len() - 1) as u32)
                        }
                        Err(e) => {
                            log::warn!(
                                "{}: material '{}': map_Kd {}: {e}; left out",
                                path.display(),
                                m.name,
                                p.display()
                            );
                            None
                        }
                    }
                })
            });
            Material {
                name: m.name.clone(),
                base_color: m
                    .diffuse
                    .map_or(Material::default().base_color, Vec3::from_array),
                emission: m.emissive.map_or(Vec3::ZERO, Vec3::from_array),
                base_color_texture: texture.map(|texture| TextureRef {
                    texture,
                    wrap: [Wrap::Repeat; 2],
                }),
                ..Material::default()
            }
        })
        .collect();
    (out, textures)
}

/// Area-weighted vertex normals (the sum of the incident triangles' unnormalised normals).
pub fn vertex_normals(positions: &[Vec3], tris: &[[u32; 3]]) -> Vec<Vec3> {
    let mut acc = vec![Vec3::ZERO; positions.len()];
    for &[a, b, c] in tris {
        let (pa, pb, pc) = (
            positions[a as usize],
            positions[b as usize],
            positions[c as usize],
        );
        let n = (pb - pa).cross(pc - pa);
        for i in [a, b, c] {
            acc[i as usize] += n;
        }
    }
    acc.into_iter().map(|n| n.normalize_or(Vec3::Z)).collect()
}

/// The whitespace-separated words of one line.
fn words(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(u8::is_ascii_whitespace)
        .filter(|w| !w.is_empty())
}

/// Rejects faces with fewer than three corners, which tobj would drop without a word.
fn check_face_arity(bytes: &[u8]) -> Result<(), String> {
    for (n, line) in bytes.split(|&b| b == b'\n').enumerate() {
        if line.first() != Some(&b'f') {
            continue;
        }
        let mut w = words(line);
        if w.next() != Some(b"f") {
            continue;
        }
        let corners = w.count();
        if corners < 3 {
            return Err(format!(
                "line {}: a face with {corners} vertices (a face needs at least 3; truncated file?)",
                n + 1
            ));
        }
    }
    Ok(())
}

/// The 1-based line and OBJ vertex number of the first `v` line with a NaN or infinity.
fn first_non_finite_vertex(bytes: &[u8]) -> Option<(usize, usize)> {
    let mut k = 0;
    for (n, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let mut w = words(line);
        if w.next() != Some(b"v") {
            continue;
        }
        k += 1;
        let bad = w
            .take(3)
            .any(|t| parse::<f32>(t).is_some_and(|v| !v.is_finite()));
        if bad {
            return Some((n + 1, k));
        }
    }
    None
}

fn parse<T: std::str::FromStr>(word: &[u8]) -> Option<T> {
    std::str::from_utf8(word).ok()?.parse().ok()
}

/// Finds the first line that breaks a rule tobj enforces, to say *where* tobj failed
/// (tobj's errors carry no line number). Checked only after tobj has failed.
fn first_bad_line(bytes: &[u8]) -> Option<(usize, String)> {
    let (mut total_v, mut total_vt, mut total_vn) = (0usize, 0usize, 0usize);
    for line in bytes.split(|&b| b == b'\n') {
        match words(line).next() {
            Some(b"v") => total_v += 1,
            Some(b"vt") => total_vt += 1,
            Some(b"vn") => total_vn += 1,
            _ => {}
        }
    }
    let (mut v, mut vt, mut vn) = (0usize, 0usize, 0usize);
    for (n, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let n = n + 1;
        if std::str::from_utf8(line).is_err() {
            return Some((n, "not UTF-8 text".into()));
        }
        let mut w = words(line);
        let Some(tag) = w.next() else { continue };
        let rest: Vec<&[u8]> = w.collect();
        let floats = |need: usize| {
            rest.iter()
                .take(need)
                .filter(|t| parse::<f32>(t).is_some())
                .count()
                == need
        };
        match tag {
            b"v" => {
                v += 1;
                if !floats(3) {
                    return Some((n, "a vertex needs 3 numbers".into()));
                }
                if !matches!(rest.len(), 3 | 4 | 6) {
                    return Some((
                        n,
                        format!("a vertex has 3, 4 or 6 numbers, not {}", rest.len()),
                    ));
                }
                if rest.len() == 4 && parse::<f32>(rest[3]) == Some(0.0) {
                    return Some((n, "vertex weight w is 0".into()));
                }
            }
            b"vt" => {
                vt += 1;
                if !floats(2) {
                    return Some((n, "a texture coordinate needs 2 numbers".into()));
                }
            }
            b"vn" => {
                vn += 1;
                if !floats(3) {
                    return Some((n, "a normal needs 3 numbers".into()));
                }
            }
            b"f" => {
                for corner in &rest {
                    let parts: Vec<&[u8]> = corner.split(|&b| b == b'/').collect();
                    if parts.len() > 3 {
                        return Some((n, "a face corner has more than v/vt/vn".into()));
                    }
                    for (slot, part) in parts.iter().enumerate() {
                        if part.is_empty() {
                            continue;
                        }
                        let Some(i) = parse::<i64>(part) else {
                            return Some((n, "a face index is not an integer".into()));
                        };
                        // Absolute indices may point forward (to vertices defined later).
                        let (have, limit, what) = match slot {
                            0 => (v, total_v, "vertex"),
                            1 => (vt, total_vt, "texture coordinate"),
                            _ => (vn, total_vn, "normal"),
                        };
                        let ok = if i > 0 {
                            (i as usize) <= limit
                        } else {
                            i < 0 && i.unsigned_abs() as usize <= have
                        };
                        if !ok {
                            return Some((n, format!("{what} index {i} out of range")));
                        }
                    }
                }
            }
            b"usemtl" if rest.is_empty() => return Some((n, "usemtl without a name".into())),
            _ => {}
        }
    }
    None
}
