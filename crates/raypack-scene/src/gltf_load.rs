//! glTF 2.0 (`.gltf` + `.bin`, or `.glb`) through the `gltf` crate, flattened to world space.
//!
//! What is read, and the choices made:
//! - **Nodes**: the default scene (else scene 0, else every node that is nobody's child),
//!   walked from its roots with world = parent · local (TRS or matrix). A mesh referenced by
//!   several nodes appears once per node (instancing). A node reached twice (a cycle, or a
//!   node with two parents, which the spec forbids) is [`SceneError::Malformed`].
//! - **Primitives**: `Triangles`, and `TriangleStrip` / `TriangleFan` converted to triangles
//!   (their degenerate restart triangles dropped). `Points` and `Line*` primitives are skipped
//!   with a `log::warn` — raypack traces triangles — unless nothing else is left: a scene whose
//!   only primitives are points or lines is [`SceneError::Unsupported`], naming the first one.
//!   Non-indexed primitives use vertices 0, 1, 2, …
//! - **Rest pose**: skinned meshes keep their bind-pose positions with their node's transform
//!   applied (no joint matrices), and morph targets are not applied — the pose
//!   `shared/scenes/SOURCES.md` (trimesh) reports. Animation lives in [`crate::anim`], which
//!   reuses [`open`], [`node_world_transforms`], [`read_mesh`] and [`flatten`].
//! - **Attributes**: normals (by the inverse-transpose of the world matrix, renormalised) and
//!   `TEXCOORD_0`. When only some primitives have them, the rest are filled as the OBJ loader
//!   does: area-weighted vertex normals, UV (0, 0). A node whose world matrix has a negative
//!   determinant (a mirror) gets its triangles' winding flipped, as the spec asks, so
//!   counter-clockwise stays the front face.
//! - **Materials**: `baseColorFactor` (RGB) → `base_color`, `emissiveFactor` → `emission`;
//!   textures are ignored (and image files never read). Primitives without a material get an
//!   appended default one. No materials in the file → `material_ids` is `None`.
//! - **Cameras**: perspective ones, from their node's world transform (looking down −Z, up +Y);
//!   orthographic ones are skipped with a warning. **Lights**: `KHR_lights_punctual`, colour ×
//!   intensity (the extension's units: candela for point and spot, lux for directional).
//!
//! Every accessor is checked (component type, dimensions, count, byte range inside its buffer
//! view and buffer) before the `gltf` reader touches it, and every index value is checked
//! against the vertex count, so a broken file is a [`SceneError::Malformed`] naming the file,
//! mesh and primitive — never a panic inside the reader.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::{Mat3, Mat4, Vec2, Vec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::Mode;

use crate::{Camera, Light, LightKind, Material, Scene, SceneError};

/// A glTF document with its buffers loaded (images are never read).
#[derive(Debug)]
pub struct GltfFile {
    /// The .gltf or .glb file.
    pub path: PathBuf,
    pub document: gltf::Document,
    /// One byte vector per `document.buffers()`, in order.
    pub buffers: Vec<Vec<u8>>,
}

impl GltfFile {
    fn malformed(&self, reason: String) -> SceneError {
        SceneError::Malformed {
            path: self.path.clone(),
            reason,
        }
    }

    /// The data of one buffer, for `gltf`'s readers.
    pub fn buffer_data(&self, buffer: gltf::Buffer<'_>) -> Option<&[u8]> {
        self.buffers.get(buffer.index()).map(Vec::as_slice)
    }
}

/// One placed node: its index in `document.nodes()` and its world transform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeWorld {
    pub node: usize,
    pub world: Mat4,
}

/// One primitive's data in its mesh's local space, as triangles.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PrimitiveData {
    pub positions: Vec<Vec3>,
    pub normals: Option<Vec<Vec3>>,
    pub uvs: Option<Vec<Vec2>>,
    /// Indices into `positions`, already checked to be in range.
    pub triangles: Vec<[u32; 3]>,
    /// Index into `document.materials()`; `None` for the default material.
    pub material: Option<usize>,
}

/// A primitive that is not triangles, as [`read_mesh`] reports it.
#[derive(Clone, Debug, PartialEq)]
pub struct SkippedPrimitive {
    pub mesh: String,
    pub primitive: usize,
    pub mode: Mode,
}

/// Loads a .gltf or .glb into one flat scene in its rest pose. See the module docs.
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    let file = open(path)?;
    let worlds = node_world_transforms(&file, local_transform)?;
    let mut cache = HashMap::new();
    let scene = flatten(&file, &worlds, &mut cache)?;
    log::info!(
        "{}: {} nodes placed, {} triangles, {} vertices, normals {}, uvs {}, {} materials, \
         {} cameras, {} lights",
        path.display(),
        worlds.len(),
        scene.indices.len(),
        scene.positions.len(),
        scene.normals.is_some(),
        scene.uvs.is_some(),
        scene.materials.len(),
        scene.cameras.len(),
        scene.lights.len()
    );
    Ok(scene)
}

/// Reads and validates the document and loads its buffers (a `.bin` next to a `.gltf`, the
/// GLB's BIN chunk, or a `data:` URI). A missing buffer file is [`SceneError::Io`] naming that
/// file; a buffer shorter than its declared `byteLength` is [`SceneError::Malformed`].
pub fn open(path: &Path) -> Result<GltfFile, SceneError> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let malformed = |reason: String| SceneError::Malformed {
        path: path.to_path_buf(),
        reason,
    };
    if let Some(reason) = gltf_precheck(&bytes) {
        return Err(malformed(reason));
    }
    let gltf = gltf::Gltf::from_slice(&bytes).map_err(|e| {
        malformed(match e {
            gltf::Error::Deserialize(e) => format!("invalid glTF JSON: {e}"),
            gltf::Error::Binary(e) => format!("invalid GLB container: {e}"),
            other => other.to_string(),
        })
    })?;
    let gltf::Gltf { document, mut blob } = gltf;
    let base = path.parent().unwrap_or(Path::new(""));
    let mut buffers = Vec::with_capacity(document.buffers().len());
    for buffer in document.buffers() {
        let data = match buffer.source() {
            gltf::buffer::Source::Bin => blob.take().ok_or_else(|| {
                malformed(format!(
                    "buffer {} refers to a GLB BIN chunk that is missing",
                    buffer.index()
                ))
            })?,
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                gltf::buffer::Data::from_source(buffer.source(), None)
                    .map_err(|e| {
                        malformed(format!("buffer {}: bad data URI: {e}", buffer.index()))
                    })?
                    .0
            }
            gltf::buffer::Source::Uri(uri) => {
                let relative = uri
                    .strip_prefix("file://")
                    .or_else(|| uri.strip_prefix("file:"));
                let decoded = percent_decode(relative.unwrap_or(uri)).ok_or_else(|| {
                    malformed(format!(
                        "buffer {}: URI '{uri}' is not valid percent-encoded UTF-8",
                        buffer.index()
                    ))
                })?;
                if relative.is_none() && uri.contains(':') {
                    return Err(SceneError::Unsupported {
                        path: path.to_path_buf(),
                        reason: format!("buffer {}: URI scheme of '{uri}'", buffer.index()),
                    });
                }
                let bin = base.join(decoded);
                std::fs::read(&bin).map_err(|source| SceneError::Io {
                    path: bin.clone(),
                    source,
                })?
            }
        };
        if data.len() < buffer.length() {
            return Err(malformed(format!(
                "buffer {} has {} bytes but declares byteLength {} (truncated .bin?)",
                buffer.index(),
                data.len(),
                buffer.length()
            )));
        }
        buffers.push(data);
    }
    Ok(GltfFile {
        path: path.to_path_buf(),
        document,
        buffers,
    })
}

/// What would make gltf 1.4.1 panic on these bytes, as a reason; `None` otherwise (also when
/// the bytes do not parse: `Gltf::from_slice` reports that). Runs before every
/// `Gltf::from_slice`. Both cases were found by the `gltf_loader` fuzz target (reproducers in
/// `assets/fuzz-corpus/gltf_loader/crash-*`):
/// - a GLB header whose total `length` is below the 12-byte header: `gltf::binary` computes
///   `length - 12` unchecked (an overflow panic with overflow checks, as in debug builds);
/// - a mesh primitive whose `POSITION` attribute names an accessor that does not exist:
///   gltf-json's validation indexes `accessors[POSITION]` without a bounds check;
/// - an animation channel whose target path is not a known property, or whose target node
///   does not exist: gltf-json leaves targets unvalidated and `gltf` unwraps them.
pub(crate) fn gltf_precheck(bytes: &[u8]) -> Option<String> {
    if let Some(len) = bytes.get(8..12)
        && bytes.starts_with(b"glTF")
    {
        let length = u32::from_le_bytes([len[0], len[1], len[2], len[3]]);
        if length < 12 {
            return Some(format!(
                "invalid GLB container: total length {length} is shorter than its 12-byte header"
            ));
        }
    }
    let gltf = gltf::Gltf::from_slice_without_validation(bytes).ok()?;
    let json = gltf.document.as_json();
    let positions = gltf::json::validation::Checked::Valid(gltf::Semantic::Positions);
    for (m, mesh) in json.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if let Some(index) = prim.attributes.get(&positions)
                && index.value() >= json.accessors.len()
            {
                return Some(format!(
                    "mesh {m} primitive {p}: POSITION accessor {} does not exist ({} accessors)",
                    index.value(),
                    json.accessors.len()
                ));
            }
        }
    }
    // gltf-json does not validate animation channel targets; `Target::property` and
    // `Target::node` unwrap them.
    for (a, anim) in json.animations.iter().enumerate() {
        for (c, ch) in anim.channels.iter().enumerate() {
            if ch.target.path == gltf::json::validation::Checked::Invalid {
                return Some(format!("animation {a} channel {c}: invalid target path"));
            }
            if ch.target.node.value() >= json.nodes.len() {
                return Some(format!(
                    "animation {a} channel {c}: target node {} does not exist ({} nodes)",
                    ch.target.node.value(),
                    json.nodes.len()
                ));
            }
        }
    }
    None
}

/// `%XX` decoding of a relative URI; `None` when the result is not UTF-8 or an escape is bad.
fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// A node's own transform (TRS composed, or its matrix).
pub fn local_transform(node: &gltf::Node<'_>) -> Mat4 {
    Mat4::from_cols_array_2d(&node.transform().matrix())
}

/// The nodes of the default scene (else scene 0, else all nodes that are nobody's child), each
/// with its world transform: the product of `local` along the path from its root. `local` is
/// [`local_transform`] for the rest pose; an animation passes sampled transforms instead.
/// Returned in depth-first order, parents before children.
pub fn node_world_transforms(
    file: &GltfFile,
    local: impl Fn(&gltf::Node<'_>) -> Mat4,
) -> Result<Vec<NodeWorld>, SceneError> {
    let doc = &file.document;
    let roots: Vec<gltf::Node<'_>> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(scene) => scene.nodes().collect(),
        None => {
            let mut is_child = vec![false; doc.nodes().len()];
            for node in doc.nodes() {
                for child in node.children() {
                    is_child[child.index()] = true;
                }
            }
            doc.nodes().filter(|n| !is_child[n.index()]).collect()
        }
    };
    let mut visited = vec![false; doc.nodes().len()];
    let mut out = Vec::new();
    // Explicit stack: a deep hierarchy must not overflow the call stack.
    let mut stack: Vec<(gltf::Node<'_>, Mat4)> = roots
        .into_iter()
        .rev()
        .map(|n| (n, Mat4::IDENTITY))
        .collect();
    while let Some((node, parent)) = stack.pop() {
        let i = node.index();
        if std::mem::replace(&mut visited[i], true) {
            return Err(file.malformed(format!(
                "node {i} is reached twice from the scene's roots (a cycle, or two parents)"
            )));
        }
        let world = parent * local(&node);
        out.push(NodeWorld { node: i, world });
        let children: Vec<gltf::Node<'_>> = node.children().collect();
        stack.extend(children.into_iter().rev().map(|c| (c, world)));
    }
    Ok(out)
}

/// Reads every primitive of `mesh`: `Ok(data)` for triangle primitives, `Err(skipped)` for
/// points and lines. Data errors are [`SceneError::Malformed`] naming mesh and primitive.
pub fn read_mesh(
    file: &GltfFile,
    mesh: &gltf::Mesh<'_>,
) -> Result<Vec<Result<PrimitiveData, SkippedPrimitive>>, SceneError> {
    mesh.primitives()
        .map(|prim| read_primitive(file, mesh, &prim))
        .collect()
}

fn mesh_label(mesh: &gltf::Mesh<'_>) -> String {
    match mesh.name() {
        Some(name) => format!("mesh {} '{name}'", mesh.index()),
        None => format!("mesh {}", mesh.index()),
    }
}

/// Reads one primitive into local-space triangles (see [`read_mesh`]).
pub fn read_primitive(
    file: &GltfFile,
    mesh: &gltf::Mesh<'_>,
    prim: &gltf::Primitive<'_>,
) -> Result<Result<PrimitiveData, SkippedPrimitive>, SceneError> {
    let label = format!("{} primitive {}", mesh_label(mesh), prim.index());
    let err = |reason: String| file.malformed(format!("{label}: {reason}"));
    let mode = prim.mode();
    if !matches!(
        mode,
        Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
    ) {
        return Ok(Err(SkippedPrimitive {
            mesh: mesh_label(mesh),
            primitive: prim.index(),
            mode,
        }));
    }
    let reader = prim.reader(|b| file.buffer_data(b));

    let pos_acc = prim
        .get(&gltf::Semantic::Positions)
        .ok_or_else(|| err("no POSITION attribute".into()))?;
    check_accessor(
        file,
        &pos_acc,
        "POSITION",
        &[(DataType::F32, Dimensions::Vec3)],
    )
    .map_err(&err)?;
    let positions: Vec<Vec3> = reader
        .read_positions()
        .ok_or_else(|| err("POSITION data is outside its buffer".into()))?
        .map(Vec3::from_array)
        .collect();
    let nv = positions.len();
    if nv != pos_acc.count() {
        return Err(err(format!(
            "POSITION has {nv} of its {} vertices",
            pos_acc.count()
        )));
    }

    let normals = match prim.get(&gltf::Semantic::Normals) {
        None => None,
        Some(acc) => {
            check_accessor(file, &acc, "NORMAL", &[(DataType::F32, Dimensions::Vec3)])
                .map_err(&err)?;
            let n: Vec<Vec3> = reader
                .read_normals()
                .ok_or_else(|| err("NORMAL data is outside its buffer".into()))?
                .map(Vec3::from_array)
                .collect();
            if n.len() != nv {
                return Err(err(format!("{} normals for {nv} vertices", n.len())));
            }
            Some(n)
        }
    };
    let uvs = match prim.get(&gltf::Semantic::TexCoords(0)) {
        None => None,
        Some(acc) => {
            let allowed =
                [DataType::F32, DataType::U8, DataType::U16].map(|t| (t, Dimensions::Vec2));
            check_accessor(file, &acc, "TEXCOORD_0", &allowed).map_err(&err)?;
            let uv: Vec<Vec2> = reader
                .read_tex_coords(0)
                .ok_or_else(|| err("TEXCOORD_0 data is outside its buffer".into()))?
                .into_f32()
                .map(Vec2::from_array)
                .collect();
            if uv.len() != nv {
                return Err(err(format!(
                    "{} texture coordinates for {nv} vertices",
                    uv.len()
                )));
            }
            Some(uv)
        }
    };

    let order: Vec<u32> = match prim.indices() {
        None => (0..nv as u32).collect(),
        Some(acc) => {
            let allowed =
                [DataType::U8, DataType::U16, DataType::U32].map(|t| (t, Dimensions::Scalar));
            check_accessor(file, &acc, "indices", &allowed).map_err(&err)?;
            let idx: Vec<u32> = reader
                .read_indices()
                .ok_or_else(|| err("index data is outside its buffer".into()))?
                .into_u32()
                .collect();
            if let Some(k) = idx.iter().position(|&i| i as usize >= nv) {
                return Err(err(format!(
                    "index {k} is {}, but there are only {nv} vertices",
                    idx[k]
                )));
            }
            idx
        }
    };
    let triangles = assemble_triangles(mode, &order);
    if mode == Mode::Triangles && !order.len().is_multiple_of(3) {
        log::warn!(
            "{}: {label}: {} indices is not a multiple of 3; the last {} ignored",
            file.path.display(),
            order.len(),
            order.len() % 3
        );
    }
    Ok(Ok(PrimitiveData {
        positions,
        normals,
        uvs,
        triangles,
        material: prim.material().index(),
    }))
}

/// Triangles from a primitive's vertex order (glTF 2.0 spec §3.7.2.1 "Topology Types").
fn assemble_triangles(mode: Mode, order: &[u32]) -> Vec<[u32; 3]> {
    let n = order.len();
    match mode {
        Mode::Triangles => order.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        // Strip: {v_i, v_{i+1+i%2}, v_{i+2-i%2}}, which keeps every triangle's winding.
        Mode::TriangleStrip => (0..n.saturating_sub(2))
            .map(|i| [order[i], order[i + 1 + i % 2], order[i + 2 - i % 2]])
            .filter(|&[a, b, c]| a != b && b != c && a != c)
            .collect(),
        // Fan: {v_{i+1}, v_{i+2}, v_0}.
        Mode::TriangleFan => (0..n.saturating_sub(2))
            .map(|i| [order[i + 1], order[i + 2], order[0]])
            .filter(|&[a, b, c]| a != b && b != c && a != c)
            .collect(),
        _ => Vec::new(),
    }
}

/// Checks an accessor before `gltf`'s reader uses it: an expected (component type,
/// dimensions), at least one element, and every byte it reads inside its view and buffer.
fn check_accessor(
    file: &GltfFile,
    acc: &gltf::Accessor<'_>,
    what: &str,
    allowed: &[(DataType, Dimensions)],
) -> Result<(), String> {
    let i = acc.index();
    let kind = (acc.data_type(), acc.dimensions());
    if !allowed.contains(&kind) {
        return Err(format!(
            "{what} accessor {i} is {:?} {:?}; expected one of {allowed:?}",
            kind.0, kind.1
        ));
    }
    if acc.count() == 0 {
        return Err(format!("{what} accessor {i} has no elements"));
    }
    let elem = acc.size();
    let range_ok = |view: &gltf::buffer::View<'_>, offset: usize, count: usize, elem: usize| {
        let stride = view.stride().unwrap_or(elem);
        let end = (count - 1)
            .checked_mul(stride)
            .and_then(|v| v.checked_add(offset))
            .and_then(|v| v.checked_add(elem));
        let view_end = view.offset().checked_add(view.length());
        let buffer_len = file.buffers.get(view.buffer().index()).map_or(0, Vec::len);
        stride >= elem
            && end.is_some_and(|e| e <= view.length())
            && view_end.is_some_and(|e| e <= buffer_len)
    };
    if let Some(view) = acc.view()
        && !range_ok(&view, acc.offset(), acc.count(), elem)
    {
        return Err(format!(
            "{what} accessor {i} reads past the end of its buffer view or buffer"
        ));
    }
    if let Some(sparse) = acc.sparse() {
        let n = sparse.count();
        let index_size = sparse.indices().index_type().size();
        if n == 0
            || n > acc.count()
            || !range_ok(
                &sparse.indices().view(),
                sparse.indices().offset(),
                n,
                index_size,
            )
            || !range_ok(&sparse.values().view(), sparse.values().offset(), n, elem)
        {
            return Err(format!("{what} accessor {i} has a broken sparse section"));
        }
    }
    Ok(())
}

/// Places every primitive of every placed node into one world-space scene, with cameras and
/// lights; `cache` keeps read meshes (by mesh index) so instances and repeated calls (an
/// animation's frames) read each mesh once.
pub fn flatten(
    file: &GltfFile,
    worlds: &[NodeWorld],
    cache: &mut HashMap<usize, Vec<Result<PrimitiveData, SkippedPrimitive>>>,
) -> Result<Scene, SceneError> {
    let doc = &file.document;
    let nodes: Vec<gltf::Node<'_>> = doc.nodes().collect();
    let meshes: Vec<gltf::Mesh<'_>> = doc.meshes().collect();

    // Read each placed mesh once; decide which attributes the scene carries.
    for nw in worlds {
        if let Some(mesh) = nodes[nw.node].mesh()
            && !cache.contains_key(&mesh.index())
        {
            cache.insert(mesh.index(), read_mesh(file, &meshes[mesh.index()])?);
        }
    }
    let placed = || {
        worlds.iter().filter_map(|nw| {
            let mesh = nodes[nw.node].mesh()?;
            Some((nw, cache.get(&mesh.index())?))
        })
    };
    let mut skipped: Vec<&SkippedPrimitive> = Vec::new();
    let (mut any_normals, mut any_uvs, mut all_normals, mut all_uvs) = (false, false, true, true);
    let (mut total_v, mut total_t) = (0usize, 0usize);
    for (_, prims) in placed() {
        for p in prims {
            match p {
                Ok(p) => {
                    any_normals |= p.normals.is_some();
                    all_normals &= p.normals.is_some();
                    any_uvs |= p.uvs.is_some();
                    all_uvs &= p.uvs.is_some();
                    total_v += p.positions.len();
                    total_t += p.triangles.len();
                }
                Err(s) => {
                    if !skipped.contains(&s) {
                        skipped.push(s);
                    }
                }
            }
        }
    }
    for s in &skipped {
        log::warn!(
            "{}: {} primitive {}: mode {:?} is not triangles; skipped",
            file.path.display(),
            s.mesh,
            s.primitive,
            s.mode
        );
    }
    if total_t == 0
        && let Some(s) = skipped.first()
    {
        return Err(SceneError::Unsupported {
            path: file.path.clone(),
            reason: format!(
                "no triangles: {} primitive {} is {:?} (raypack traces triangles only)",
                s.mesh, s.primitive, s.mode
            ),
        });
    }
    if total_v > u32::MAX as usize {
        return Err(file.malformed(format!(
            "{total_v} vertices: more than 32-bit indices address"
        )));
    }
    if any_normals && !all_normals {
        log::warn!(
            "{}: some primitives have no normals; vertex normals computed",
            file.path.display()
        );
    }
    if any_uvs && !all_uvs {
        log::warn!(
            "{}: some primitives have no TEXCOORD_0; (0, 0) used",
            file.path.display()
        );
    }

    let has_materials = doc.materials().len() > 0;
    let mut materials: Vec<Material> = doc
        .materials()
        .map(|m| {
            let [r, g, b, _] = m.pbr_metallic_roughness().base_color_factor();
            Material {
                name: m.name().map_or_else(
                    || format!("material {}", m.index().unwrap_or(0)),
                    str::to_owned,
                ),
                base_color: Vec3::new(r, g, b),
                emission: Vec3::from_array(m.emissive_factor()),
            }
        })
        .collect();
    let mut default_material: Option<u32> = None;

    let mut positions = Vec::with_capacity(total_v);
    let mut indices = Vec::with_capacity(total_t);
    let mut normals = any_normals.then(|| Vec::with_capacity(total_v));
    let mut uvs = any_uvs.then(|| Vec::with_capacity(total_v));
    let mut material_ids = has_materials.then(|| Vec::with_capacity(total_t));
    for (nw, prims) in placed() {
        let world = nw.world;
        let normal_matrix = Mat3::from_mat4(world).inverse().transpose();
        let mirrored = Mat3::from_mat4(world).determinant() < 0.0;
        for p in prims.iter().filter_map(|p| p.as_ref().ok()) {
            let base = positions.len() as u32;
            positions.extend(p.positions.iter().map(|&v| world.transform_point3(v)));
            if let Some(out) = &mut normals {
                match &p.normals {
                    Some(n) => {
                        out.extend(n.iter().map(|&v| (normal_matrix * v).normalize_or_zero()))
                    }
                    None => {
                        let world_pos = &positions[base as usize..];
                        out.extend(crate::obj::vertex_normals(world_pos, &p.triangles));
                    }
                }
            }
            if let Some(out) = &mut uvs {
                match &p.uvs {
                    Some(uv) => out.extend_from_slice(uv),
                    None => out.extend(std::iter::repeat_n(Vec2::ZERO, p.positions.len())),
                }
            }
            indices.extend(p.triangles.iter().map(|&[a, b, c]| {
                if mirrored {
                    [a + base, c + base, b + base]
                } else {
                    [a + base, b + base, c + base]
                }
            }));
            if let Some(ids) = &mut material_ids {
                let id = match p.material {
                    Some(m) => m as u32,
                    None => *default_material.get_or_insert_with(|| {
                        materials.push(Material::default());
                        (materials.len() - 1) as u32
                    }),
                };
                ids.extend(std::iter::repeat_n(id, p.triangles.len()));
            }
        }
    }

    let mut cameras = Vec::new();
    let mut lights = Vec::new();
    for nw in worlds {
        let node = &nodes[nw.node];
        let eye = nw.world.transform_point3(Vec3::ZERO);
        let forward = nw.world.transform_vector3(Vec3::NEG_Z).normalize_or_zero();
        if let Some(camera) = node.camera() {
            match camera.projection() {
                gltf::camera::Projection::Perspective(p) => cameras.push(Camera {
                    eye,
                    target: eye + forward,
                    up: nw.world.transform_vector3(Vec3::Y).normalize_or_zero(),
                    yfov: p.yfov(),
                    aspect: p.aspect_ratio(),
                }),
                gltf::camera::Projection::Orthographic(_) => log::warn!(
                    "{}: node {}: orthographic camera skipped (raypack cameras are pinholes)",
                    file.path.display(),
                    nw.node
                ),
            }
        }
        if let Some(light) = node.light() {
            let kind = match light.kind() {
                gltf::khr_lights_punctual::Kind::Directional => LightKind::Directional,
                gltf::khr_lights_punctual::Kind::Point => LightKind::Point,
                gltf::khr_lights_punctual::Kind::Spot { .. } => LightKind::Spot,
            };
            lights.push(Light {
                kind,
                position: eye,
                direction: forward,
                color: Vec3::from_array(light.color()) * light.intensity(),
            });
        }
    }

    let name = file
        .path
        .file_stem()
        .map_or_else(|| "gltf".into(), |s| s.to_string_lossy().into_owned());
    Ok(Scene {
        name,
        source: vec![file.path.clone()],
        positions,
        indices,
        normals,
        uvs,
        material_ids,
        materials,
        cameras,
        lights,
        rays: None,
    })
}
