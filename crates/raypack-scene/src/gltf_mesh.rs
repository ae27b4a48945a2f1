//! The one glTF mesh reader: each triangle primitive of a mesh in its local space (positions,
//! normals, `TEXCOORD_0`, triangles, material) and the checked accessor reads
//! both loaders build on. The static loader ([`crate::gltf_load`]) places what it reads in
//! world space; the animation loader ([`crate::anim`]) adds morph targets and skin influences.
//!
//! - **Primitives**: `Triangles`, and `TriangleStrip` / `TriangleFan` converted to triangles
//!   (glTF 2.0 §3.7.2.1), their degenerate restart triangles dropped. `Points` and `Line*`
//!   primitives come back as [`SkippedPrimitive`]s (raypack traces triangles); each loader
//!   decides what to do with them. Non-indexed primitives use vertices 0, 1, 2, …
//! - **Accessors**: every one is checked ([`check_accessor`]: component type, dimensions,
//!   count, byte range inside its buffer view and buffer) before the `gltf` reader touches it,
//!   and every index value is checked against the vertex count, so a broken file is a
//!   [`SceneError::Malformed`] naming the file, mesh and primitive — never a panic inside the
//!   reader (which asserts on mismatched types).

use glam::{Vec2, Vec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::Mode;

use crate::SceneError;
use crate::gltf_file::GltfFile;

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

/// `mesh 3 'name'` (or `mesh 3` when unnamed), as error messages name a mesh.
pub fn mesh_label(mesh: &gltf::Mesh<'_>) -> String {
    match mesh.name() {
        Some(name) => format!("mesh {} '{name}'", mesh.index()),
        None => format!("mesh {}", mesh.index()),
    }
}

/// `mesh 3 'name' primitive 1`, as error messages name a primitive.
pub fn primitive_label(mesh: &gltf::Mesh<'_>, prim: &gltf::Primitive<'_>) -> String {
    format!("{} primitive {}", mesh_label(mesh), prim.index())
}

/// Reads one primitive into local-space triangles (see [`read_mesh`]).
pub fn read_primitive(
    file: &GltfFile,
    mesh: &gltf::Mesh<'_>,
    prim: &gltf::Primitive<'_>,
) -> Result<Result<PrimitiveData, SkippedPrimitive>, SceneError> {
    let label = primitive_label(mesh, prim);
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
        Dimensions::Vec3,
        &[DataType::F32],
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
            check_accessor(file, &acc, "NORMAL", Dimensions::Vec3, &[DataType::F32])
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
            let allowed = [DataType::F32, DataType::U8, DataType::U16];
            check_accessor(file, &acc, "TEXCOORD_0", Dimensions::Vec2, &allowed).map_err(&err)?;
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
            let allowed = [DataType::U8, DataType::U16, DataType::U32];
            check_accessor(file, &acc, "indices", Dimensions::Scalar, &allowed).map_err(&err)?;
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

/// Checks an accessor before `gltf`'s reader uses it: `dims` with one of the component
/// `types`, at least one element, some data (a buffer view or sparse values), and every byte it
/// reads inside its view and buffer. The reason names `what` and the accessor.
pub fn check_accessor(
    file: &GltfFile,
    acc: &gltf::Accessor<'_>,
    what: &str,
    dims: Dimensions,
    types: &[DataType],
) -> Result<(), String> {
    let i = acc.index();
    if acc.dimensions() != dims || !types.contains(&acc.data_type()) {
        return Err(format!(
            "{what} accessor {i} is {:?} {:?}; expected {dims:?} of {types:?}",
            acc.dimensions(),
            acc.data_type()
        ));
    }
    if acc.count() == 0 {
        return Err(format!("{what} accessor {i} has no elements"));
    }
    if acc.view().is_none() && acc.sparse().is_none() {
        return Err(format!(
            "{what} accessor {i} has no data (no buffer view, no sparse values)"
        ));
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
            "{what} accessor {i} lies outside its buffer: it reads past the end of its buffer \
             view or buffer"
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

/// Every element of an accessor that passed [`check_accessor`], as `T` (which must match its
/// type and dimensions); exactly `count` of them.
pub fn read_items<T: gltf::accessor::Item>(
    file: &GltfFile,
    acc: &gltf::Accessor<'_>,
    what: &str,
) -> Result<Vec<T>, String> {
    let i = acc.index();
    let items = gltf::accessor::Iter::<T>::new(acc.clone(), |b| file.buffer_data(b))
        .ok_or_else(|| format!("{what} accessor {i} lies outside its buffer"))?;
    let v: Vec<T> = items.collect();
    if v.len() != acc.count() {
        return Err(format!(
            "{what} accessor {i} has {} of {} items in its buffer",
            v.len(),
            acc.count()
        ));
    }
    Ok(v)
}

/// Finite VEC3 floats of an F32 accessor, checked.
pub fn read_vec3s(
    file: &GltfFile,
    acc: &gltf::Accessor<'_>,
    what: &str,
) -> Result<Vec<Vec3>, String> {
    check_accessor(file, acc, what, Dimensions::Vec3, &[DataType::F32])?;
    let v: Vec<[f32; 3]> = read_items(file, acc, what)?;
    if v.iter().flatten().any(|x| !x.is_finite()) {
        return Err(format!(
            "{what} accessor {} has non-finite values",
            acc.index()
        ));
    }
    Ok(v.into_iter().map(Vec3::from_array).collect())
}

/// The components of an accessor with dimensions `dims` (SCALAR, VEC3 or VEC4), flattened and
/// finite. VEC3 must be F32; SCALAR and VEC4 may also be (normalised) integers, mapped to
/// [0, 1] / [-1, 1] as glTF §3.11 defines for rotations and weights.
pub fn read_floats(
    file: &GltfFile,
    acc: &gltf::Accessor<'_>,
    dims: Dimensions,
    what: &str,
) -> Result<Vec<f32>, String> {
    use DataType::{F32, I8, I16, U8, U16};
    let types: &[DataType] = if dims == Dimensions::Vec3 {
        &[F32]
    } else {
        &[F32, I8, U8, I16, U16]
    };
    check_accessor(file, acc, what, dims, types)?;
    let norm = acc.normalized() || acc.data_type() != F32;
    let v: Vec<f32> = match (dims, acc.data_type()) {
        (Dimensions::Scalar, F32) => read_items::<f32>(file, acc, what)?,
        (Dimensions::Scalar, I8) => map_norm(read_items::<i8>(file, acc, what)?, norm),
        (Dimensions::Scalar, U8) => map_norm(read_items::<u8>(file, acc, what)?, norm),
        (Dimensions::Scalar, I16) => map_norm(read_items::<i16>(file, acc, what)?, norm),
        (Dimensions::Scalar, U16) => map_norm(read_items::<u16>(file, acc, what)?, norm),
        (Dimensions::Vec3, _) => read_items::<[f32; 3]>(file, acc, what)?.concat(),
        (Dimensions::Vec4, F32) => read_items::<[f32; 4]>(file, acc, what)?.concat(),
        (Dimensions::Vec4, I8) => map_norm(read_items::<[i8; 4]>(file, acc, what)?.concat(), norm),
        (Dimensions::Vec4, U8) => map_norm(read_items::<[u8; 4]>(file, acc, what)?.concat(), norm),
        (Dimensions::Vec4, I16) => {
            map_norm(read_items::<[i16; 4]>(file, acc, what)?.concat(), norm)
        }
        (Dimensions::Vec4, U16) => {
            map_norm(read_items::<[u16; 4]>(file, acc, what)?.concat(), norm)
        }
        _ => return Err(format!("{what} accessor {} is unsupported", acc.index())),
    };
    if v.iter().any(|x| !x.is_finite()) {
        return Err(format!(
            "{what} accessor {} has non-finite values",
            acc.index()
        ));
    }
    Ok(v)
}

fn map_norm<T: Copy + Into<f64> + NormMax>(v: Vec<T>, norm: bool) -> Vec<f32> {
    v.into_iter()
        .map(|x| {
            let f: f64 = x.into();
            if norm {
                (f / T::MAX_F).max(-1.0) as f32
            } else {
                f as f32
            }
        })
        .collect()
}

/// The divisor of glTF's normalised integers (§3.11: `f = max(c / MAX, -1)`).
trait NormMax {
    const MAX_F: f64;
}
impl NormMax for i8 {
    const MAX_F: f64 = 127.0;
}
impl NormMax for u8 {
    const MAX_F: f64 = 255.0;
}
impl NormMax for i16 {
    const MAX_F: f64 = 32767.0;
}
impl NormMax for u16 {
    const MAX_F: f64 = 65535.0;
}
