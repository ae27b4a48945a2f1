//! Helpers shared by the test binaries and the timing example: a seeded RNG, a minimal OBJ and
//! glTF reader (this crate must not depend on raypack-scene), the peers' camera, an icosphere.
#![allow(
    dead_code,
    reason = "shared by several test binaries, each using a subset"
)]

use std::path::PathBuf;

use glam::{DMat4, DVec3, Vec3};
use raypack_bvh::{Aabb, Ray};

/// SplitMix64 (Steele, Lea & Flood 2014): tiny, seeded, good enough for test data.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }

    pub fn vec3(&mut self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
    }

    /// A uniformly distributed unit vector.
    pub fn unit(&mut self) -> Vec3 {
        loop {
            let v = self.vec3(-1.0, 1.0);
            let l = v.length_squared();
            if l > 1e-4 && l <= 1.0 {
                return v / l.sqrt();
            }
        }
    }
}

/// The shared directory: `$RAYPACK_SHARED`, else `<workspace root>/../shared`.
pub fn shared_dir() -> PathBuf {
    if let Some(p) = std::env::var_os("RAYPACK_SHARED") {
        return PathBuf::from(p);
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared")
}

/// A shared scene file; panics with a clear message (failing the test) when it is missing.
pub fn shared_scene(rel: &str) -> PathBuf {
    let p = shared_dir().join("scenes").join(rel);
    assert!(
        p.is_file(),
        "shared scene {} not found (set RAYPACK_SHARED to the shared directory)",
        p.display()
    );
    p
}

/// The `v` and `f` lines of an OBJ, faces fanned around their first vertex (as
/// `shared/peers/scene.py`'s `load_obj`).
pub fn load_obj(path: &std::path::Path) -> Result<Vec<[Vec3; 3]>, String> {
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

/// The Stanford bunny from the shared scenes (69,451 triangles).
/// The first OBJ/glTF file of every folder of `../shared/scenes`, in name order, read into
/// triangles: `(folder name, file, triangles or the reader's error)`.
pub fn shared_scene_meshes() -> Vec<(String, PathBuf, Result<Vec<[Vec3; 3]>, String>)> {
    let sorted = |dir: &std::path::Path| {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
            .map(|d| d.flatten().map(|e| e.path()).collect())
            .unwrap_or_default();
        v.sort();
        v
    };
    let mut out = Vec::new();
    for sub in sorted(&shared_dir().join("scenes")) {
        if !sub.is_dir() {
            continue;
        }
        let Some(f) = sorted(&sub).into_iter().find(|p| {
            matches!(
                p.extension().and_then(|e| e.to_str()),
                Some("obj" | "gltf" | "glb")
            )
        }) else {
            continue;
        };
        let tris = if f.extension().is_some_and(|e| e == "obj") {
            load_obj(&f)
        } else {
            load_gltf(&f)
        };
        let name = sub
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        out.push((name, f, tris));
    }
    out
}

pub fn bunny() -> Vec<[Vec3; 3]> {
    let p = shared_scene("stanford_bunny/stanford-bunny.obj");
    load_obj(&p).unwrap_or_else(|e| panic!("cannot read the bunny: {e}"))
}

/// Every triangle of every mesh primitive of a glTF file, in world space (node transforms
/// applied; images are not loaded).
pub fn load_gltf(path: &std::path::Path) -> Result<Vec<[Vec3; 3]>, String> {
    let gltf = gltf::Gltf::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let base = path.parent().unwrap_or(std::path::Path::new("."));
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

pub fn boxes_of(tris: &[[Vec3; 3]]) -> Vec<Aabb> {
    tris.iter().map(|t| Aabb::from_points(t)).collect()
}

/// The peers' pinhole camera (`shared/peers/scene.py`, `camera_rays`), in f64 then cast.
pub fn camera_rays(b: Aabb, width: usize, height: usize) -> Vec<Ray> {
    let (bmin, bmax) = (b.min.as_dvec3(), b.max.as_dvec3());
    let c = 0.5 * (bmin + bmax);
    let diag = (bmax - bmin).length();
    let o = DVec3::new(0.6, 0.4, 1.0).normalize();
    let eye = c + o * 1.6 * diag;
    let f = (c - eye).normalize();
    let r = f.cross(DVec3::Y).normalize();
    let u = r.cross(f);
    let th = (45.0f64.to_radians() / 2.0).tan();
    let a = width as f64 / height as f64;
    let eye32 = eye.as_vec3();
    let mut rays = Vec::with_capacity(width * height);
    for j in 0..height {
        let sy = (1.0 - 2.0 * (j as f64 + 0.5) / height as f64) * th;
        for i in 0..width {
            let sx = (2.0 * (i as f64 + 0.5) / width as f64 - 1.0) * th * a;
            let d = (f + sx * r + sy * u).normalize();
            rays.push(Ray::new(eye32, d.as_vec3(), 0.0, f32::INFINITY));
        }
    }
    rays
}

/// Incoherent rays: origins uniform in the (slightly grown) bounds, directions uniform.
pub fn random_rays(b: Aabb, n: usize, rng: &mut Rng) -> Vec<Ray> {
    let e = b.extent() * 0.05;
    (0..n)
        .map(|_| {
            let t = Vec3::new(rng.f32(), rng.f32(), rng.f32());
            let o = b.min - e + (b.extent() + 2.0 * e) * t;
            Ray::infinite(o, rng.unit())
        })
        .collect()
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
