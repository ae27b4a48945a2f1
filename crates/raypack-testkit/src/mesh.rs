//! Triangle meshes for tests: the hand-written OBJ reader that `shared/peers/scene.py` mirrors,
//! a glTF reader into world-space triangles, an icosphere, a random soup, bounds and boxes.

use std::path::Path;

use glam::{DMat4, DVec3, Vec3};
use raypack_bvh::Aabb;

use crate::Rng;

/// The `v` and `f` lines of an OBJ, faces fanned around their first vertex (as
/// `shared/peers/scene.py`'s `load_obj`).
pub fn load_obj(path: &Path) -> Result<Vec<[Vec3; 3]>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut verts: Vec<Vec3> = Vec::new();
    let mut tris = Vec::new();
    for (lineno, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.take(3).map(|s| s.parse().unwrap_or(f32::NAN)).collect();
                if c.len() < 3 {
                    return Err(format!("line {}: vertex needs 3 coordinates", lineno + 1));
                }
                verts.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let mut idx = Vec::new();
                for tok in it {
                    let s = tok.split('/').next().unwrap_or("");
                    let i: i64 = s
                        .parse()
                        .map_err(|_| format!("line {}: bad index", lineno + 1))?;
                    let i = if i > 0 { i - 1 } else { verts.len() as i64 + i };
                    if i < 0 || i as usize >= verts.len() {
                        return Err(format!("line {}: index out of range", lineno + 1));
                    }
                    idx.push(verts[i as usize]);
                }
                for k in 1..idx.len().saturating_sub(1) {
                    tris.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    Ok(tris)
}

/// Every triangle of every mesh primitive of a glTF file, in world space (node transforms
/// applied; images are not loaded).
pub fn load_gltf(path: &Path) -> Result<Vec<[Vec3; 3]>, String> {
    let gltf = gltf::Gltf::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let buffers = gltf::import_buffers(&gltf.document, Some(base), gltf.blob.clone())
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = Vec::new();
    fn visit(
        node: gltf::Node<'_>,
        parent: DMat4,
        buffers: &[gltf::buffer::Data],
        out: &mut Vec<[Vec3; 3]>,
    ) {
        let local = DMat4::from_cols_array_2d(&node.transform().matrix().map(|c| c.map(f64::from)));
        let world = parent * local;
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    continue;
                }
                let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
                let Some(pos) = reader.read_positions() else {
                    continue;
                };
                let pos: Vec<Vec3> = pos
                    .map(|p| {
                        world
                            .transform_point3(DVec3::from(p.map(f64::from)))
                            .as_vec3()
                    })
                    .collect();
                let idx: Vec<u32> = match reader.read_indices() {
                    Some(i) => i.into_u32().collect(),
                    None => (0..pos.len() as u32).collect(),
                };
                for t in idx.chunks_exact(3) {
                    if let (Some(&a), Some(&b), Some(&c)) = (
                        pos.get(t[0] as usize),
                        pos.get(t[1] as usize),
                        pos.get(t[2] as usize),
                    ) {
                        out.push([a, b, c]);
                    }
                }
            }
        }
        for child in node.children() {
            visit(child, world, buffers, out);
        }
    }
    let scene = gltf
        .document
        .default_scene()
        .or_else(|| gltf.document.scenes().next());
    let Some(scene) = scene else {
        return Err("no scene".into());
    };
    for node in scene.nodes() {
        visit(node, DMat4::IDENTITY, &buffers, &mut out);
    }
    Ok(out)
}

/// Bounds of all vertices.
pub fn bounds(tris: &[[Vec3; 3]]) -> Aabb {
    tris.iter()
        .fold(Aabb::EMPTY, |b, t| b.union(Aabb::from_points(t)))
}

/// The box of every triangle.
pub fn boxes_of(tris: &[[Vec3; 3]]) -> Vec<Aabb> {
    tris.iter().map(|t| Aabb::from_points(t)).collect()
}

/// An icosphere of radius 1 subdivided `subdiv` times: a closed mesh whose shared edges use
/// bit-identical vertices.
pub fn icosphere(subdiv: u32) -> Vec<[Vec3; 3]> {
    let t = (1.0 + 5.0f32.sqrt()) / 2.0;
    let mut v: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut f: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdiv {
        let mut mid = std::collections::HashMap::new();
        let mut nf = Vec::with_capacity(f.len() * 4);
        let mut midpoint = |a: usize, b: usize, v: &mut Vec<Vec3>| -> usize {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                v.push(((v[a] + v[b]) * 0.5).normalize());
                v.len() - 1
            })
        };
        for [a, b, c] in f {
            let ab = midpoint(a, b, &mut v);
            let bc = midpoint(b, c, &mut v);
            let ca = midpoint(c, a, &mut v);
            nf.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = nf;
    }
    f.iter().map(|&[a, b, c]| [v[a], v[b], v[c]]).collect()
}

/// A random triangle soup in the cube `[-1, 1]³` with triangle size up to `size`.
pub fn soup(n: usize, size: f32, rng: &mut Rng) -> Vec<[Vec3; 3]> {
    (0..n)
        .map(|_| {
            let c = rng.vec3(-1.0, 1.0);
            [
                c + rng.vec3(-size, size),
                c + rng.vec3(-size, size),
                c + rng.vec3(-size, size),
            ]
        })
        .collect()
}
