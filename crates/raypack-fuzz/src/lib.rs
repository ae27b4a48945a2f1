//! What one fuzz input exercises, shared by the cargo-fuzz targets in `fuzz_targets/` and by
//! the corpus replay test `tests/tests/fuzz_corpus.rs` (which includes this file with
//! `#[path]`, so the replay runs exactly these code paths without depending on libFuzzer).
//!
//! Every function here takes arbitrary bytes and must return normally: a panic (including a
//! failed `assert!` below, which states a documented property of the code under test) or a
//! hang is a finding. Only `std`, `glam`, `raypack_scene` and `raypack_bvh` are used.
//!
//! - [`obj_loader`]: bytes → a temporary `.obj` file → `raypack_scene::load` (tobj, face arity,
//!   finiteness, [`Scene::check`](raypack_scene::Scene::check)) → on success a BVH over the
//!   scene that must validate.
//! - [`gltf_loader`]: bytes → a temporary `.glb` (when they start with the GLB magic `glTF`)
//!   or `.gltf` file → `raypack_scene::load` and `raypack_scene::AnimatedScene::load` (posed at
//!   the start, middle and end of its first animation) → BVH + validate as above.
//! - [`bvh_builder`]: bytes → a builder config, rays and primitives (boxes with centroids, or
//!   triangles) whose coordinates are drawn to be NaN, ±inf, huge, tiny, denormal or on a small
//!   grid (many equal values) → every selected strategy → `validate()` must pass against the
//!   boxes the builder documents it accepts (a non-finite or inverted box, or a triangle with a
//!   non-finite vertex, is kept as a zero-area primitive that any box contains) → traversal
//!   invariants on the tree, and optionally on a corrupted copy of it (which `validate()` may
//!   reject but which must never make validation or traversal panic or hang).

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use glam::Vec3;
use raypack_bvh::traverse::{self, TraceOptions, TriangleTest};
use raypack_bvh::{Aabb, BuildConfig, Bvh, Ray, Strategy};

/// Largest triangle count for which a loaded scene is also built into a BVH (keeps one fuzz
/// iteration fast on a huge-but-valid input).
pub const MAX_BUILD_TRIS: usize = 200_000;

/// The trace settings every tree is queried with: standard, watertight, robust.
pub const MODES: [TraceOptions; 3] = [
    TraceOptions {
        test: TriangleTest::Standard,
        conservative_slabs: false,
    },
    TraceOptions {
        test: TriangleTest::Watertight,
        conservative_slabs: false,
    },
    TraceOptions {
        test: TriangleTest::Watertight,
        conservative_slabs: true,
    },
];

// ---------------------------------------------------------------------------------------------
// Loaders

/// A fresh temporary path `<tmp>/raypack-fuzz-<pid>/<n>.<ext>`; unique per call so that
/// parallel test threads never share a file.
fn temp_path(ext: &str) -> Option<PathBuf> {
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!("raypack-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).ok()?;
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    Some(dir.join(format!("input-{n}.{ext}")))
}

/// Writes `data` to a temporary file with extension `ext`, runs `f` on its path, removes it.
fn with_temp_file(data: &[u8], ext: &str, f: impl FnOnce(&str)) {
    // The temp directory is not what is under test: if it cannot be written, do nothing.
    let Some(path) = temp_path(ext) else { return };
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Some(s) = path.to_str() {
        f(s);
    }
    let _ = std::fs::remove_file(&path);
}

/// Builds and validates a BVH over a loaded (hence checked) scene.
fn check_loaded_scene(scene: &raypack_scene::Scene) {
    if scene.triangle_count() > MAX_BUILD_TRIS {
        return;
    }
    let tris = scene.triangles();
    let bvh = raypack_bvh::build_triangles(&tris, &BuildConfig::balanced().with_threads(1));
    let boxes = raypack_bvh::refit::triangle_boxes(&tris);
    if let Err(e) = bvh.validate(&boxes) {
        panic!("BVH over a loaded scene of {} triangles: {e}", tris.len());
    }
}

/// OBJ loader target. See the module docs.
pub fn obj_loader(data: &[u8]) {
    with_temp_file(data, "obj", |path| {
        if let Ok(scene) = raypack_scene::load(path) {
            check_loaded_scene(&scene);
        }
    });
}

/// glTF loader target (JSON `.gltf` or binary `.glb`). See the module docs.
pub fn gltf_loader(data: &[u8]) {
    let ext = if data.starts_with(b"glTF") {
        "glb"
    } else {
        "gltf"
    };
    with_temp_file(data, ext, |path| {
        if let Ok(scene) = raypack_scene::load(path) {
            check_loaded_scene(&scene);
        }
        if let Ok(anim) = raypack_scene::AnimatedScene::load(path)
            && anim.triangle_count() <= MAX_BUILD_TRIS
        {
            let mut posed = anim.scene();
            if let Some(&(index, _, duration)) = anim.animations().first() {
                for t in [0.0, 0.5 * duration, duration] {
                    anim.pose_at(index, t, &mut posed);
                }
            }
        }
    });
}

// ---------------------------------------------------------------------------------------------
// BVH builder

/// Reads bytes front to back; past the end every read gives zeros.
#[derive(Debug)]
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn u8(&mut self) -> u8 {
        match self.0.split_first() {
            Some((&b, rest)) => {
                self.0 = rest;
                b
            }
            None => 0,
        }
    }

    fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }

    fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }

    /// A coordinate, by the top 3 bits of a `u32`: half the time a value on a 1/64 grid in
    /// ±512 (many equal coordinates and zero-extent boxes), else any `f32` bit pattern, a
    /// special value (NaN, ±inf, ±MAX, ±MIN_POSITIVE, a denormal, ±0, ±1e30, ...), or a grid
    /// value times 10^k for k in −32..=31.
    fn f32(&mut self) -> f32 {
        const SPECIAL: [f32; 16] = [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            1e-45,
            0.0,
            -0.0,
            1e30,
            -1e30,
            1e20,
            1.0,
            -1.0,
            3e38,
        ];
        let bits = self.u32();
        let grid = f32::from(bits as u16 as i16) / 64.0;
        match bits >> 29 {
            0..=3 => grid,
            4 => f32::from_bits(bits),
            5 => SPECIAL[(bits & 15) as usize],
            _ => grid * 10f32.powi(((bits >> 16) & 0x3F) as i32 - 32),
        }
    }

    fn vec3(&mut self) -> Vec3 {
        Vec3::new(self.f32(), self.f32(), self.f32())
    }

    fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// The box a primitive must be contained in after a build, per the builder's documented
/// handling of degenerate input: a finite, non-inverted box as given; anything else is kept
/// as a zero-area point, which [`Aabb::EMPTY`] stands for in `validate()` (contained by any
/// box).
fn accepted_box(b: &Aabb) -> Aabb {
    if b.min.is_finite() && b.max.is_finite() && b.min.cmple(b.max).all() {
        *b
    } else {
        Aabb::EMPTY
    }
}

/// The box a triangle must be contained in: its vertices' box when all are finite, else
/// [`Aabb::EMPTY`] (a triangle with a non-finite vertex can never be hit).
fn accepted_triangle_box(t: &[Vec3; 3]) -> Aabb {
    if t.iter().all(|v| v.is_finite()) {
        Aabb::from_points(t)
    } else {
        Aabb::EMPTY
    }
}

/// Traversal invariants of one ray on one tree: a hit is in range, on a triangle with finite
/// vertices, inside `(tmin, tmax)`, with finite barycentrics; any-hit agrees with closest-hit
/// (both walk the same path up to the first hit); original-order and leaf-ordered triangle
/// sources give the same answer bit for bit.
fn check_rays(bvh: &Bvh, tris: &[[Vec3; 3]], rays: &[Ray], validated: bool) {
    let gpu_tris = if validated {
        Some(bvh.gpu_triangles(tris))
    } else {
        None
    };
    for opts in &MODES {
        let batch = traverse::intersect(bvh, tris, rays, opts);
        let any = traverse::intersect(bvh, tris, rays, &traverse::AnyHit(*opts));
        for (i, ray) in rays.iter().enumerate() {
            let h = traverse::intersect(bvh, tris, std::slice::from_ref(ray), opts)[0];
            assert_eq!(
                h.to_bits(),
                batch[i].to_bits(),
                "ray {i} {ray:?} ({opts:?}): batched and single-ray answers differ"
            );
            assert_eq!(
                h.is_hit(),
                any[i],
                "ray {i} {ray:?} ({opts:?}): closest-hit {h:?} but occluded = {}",
                any[i]
            );
            if !h.is_hit() {
                continue;
            }
            let tri = tris.get(h.prim as usize);
            assert!(
                tri.is_some_and(|t| t.iter().all(|v| v.is_finite())),
                "ray {i} {ray:?} ({opts:?}): hit {h:?} names a missing or non-finite triangle"
            );
            assert!(
                h.t > ray.tmin && h.t < ray.tmax && h.u.is_finite() && h.v.is_finite(),
                "ray {i} {ray:?} ({opts:?}): hit {h:?} outside the ray interval or NaN"
            );
            if let Some(g) = &gpu_tris {
                let hl = traverse::intersect(bvh, g, std::slice::from_ref(ray), opts)[0];
                assert_eq!(
                    h.to_bits(),
                    hl.to_bits(),
                    "ray {i} {ray:?} ({opts:?}): original-order {h:?} vs leaf-ordered {hl:?}"
                );
            }
        }
    }
}

/// Bit patterns of a hit, so that NaN compares equal to itself.
trait ToBits {
    fn to_bits(&self) -> [u32; 4];
}

impl ToBits for raypack_bvh::Hit {
    fn to_bits(&self) -> [u32; 4] {
        [
            self.t.to_bits(),
            self.prim,
            self.u.to_bits(),
            self.v.to_bits(),
        ]
    }
}

/// Overwrites words of the tree (node words first, then `prim_indices`) as `edits` say.
fn corrupt(bvh: &Bvh, edits: &[(u16, u32)]) -> Bvh {
    let mut out = bvh.clone();
    let node_words = out.nodes.len() * 8;
    let total = node_words + out.prim_indices.len();
    if total == 0 {
        return out;
    }
    for &(pos, value) in edits {
        let pos = pos as usize % total;
        if pos < node_words {
            set_node_word(&mut out.nodes[pos / 8], pos % 8, value);
        } else {
            out.prim_indices[pos - node_words] = value;
        }
    }
    out
}

/// Word `k` of a node in its `repr(C)` order: `min`, `left_or_first`, `max`, `count`.
fn set_node_word(n: &mut raypack_bvh::BvhNode, k: usize, value: u32) {
    match k {
        0..=2 => n.min[k] = f32::from_bits(value),
        3 => n.left_or_first = value,
        4..=6 => n.max[k - 4] = f32::from_bits(value),
        _ => n.count = value,
    }
}

/// BVH builder target. Input layout (missing bytes read as zero):
///
/// | bytes | meaning |
/// |---|---|
/// | 1 | flags: bits 0–1 strategy (0 sweep, 1 binned 1D, 2 binned 3D, 3 all), bit 2 triangles (else boxes + centroids), bit 3 also corrupt the tree, bit 4 ambient rayon pool (else one thread) |
/// | 1, 1, 1 | bins, max leaf size, min leaf size (raw: out-of-range values are the builder's to clamp) |
/// | 1 | ray count (mod 9); then 8 coordinates per ray: origin, direction, tmin, tmax |
/// | 1 | corruption edits (mod 8), when bit 3 is set; then 6 bytes per edit: `u16` word, `u32` value |
/// | rest | primitives: 9 coordinates each (box min, max, centroid; or three vertices) |
pub fn bvh_builder(data: &[u8]) {
    let mut b = Bytes(data);
    let flags = b.u8();
    let strategies: &[Strategy] = match flags & 3 {
        0 => &[Strategy::SweepSah],
        1 => &[Strategy::Binned1d],
        2 => &[Strategy::Binned3d],
        _ => &Strategy::ALL,
    };
    let triangles = flags & 4 != 0;
    let corrupt_tree = flags & 8 != 0;
    let threads = if flags & 16 != 0 { 0 } else { 1 };
    let mut config = BuildConfig::balanced().with_threads(threads);
    config.bins = u32::from(b.u8());
    config.max_leaf_size = u32::from(b.u8());
    config.min_leaf_size = u32::from(b.u8());

    let nrays = b.u8() % 9;
    let rays: Vec<Ray> = (0..nrays)
        .map(|_| {
            let o = b.vec3();
            let d = b.vec3();
            Ray::new(o, d, b.f32(), b.f32())
        })
        .collect();
    let edits: Vec<(u16, u32)> = if corrupt_tree {
        (0..b.u8() % 8).map(|_| (b.u16(), b.u32())).collect()
    } else {
        Vec::new()
    };

    let mut prims: Vec<[Vec3; 3]> = Vec::new();
    while !b.is_empty() && prims.len() < 4096 {
        prims.push([b.vec3(), b.vec3(), b.vec3()]);
    }

    for &strategy in strategies {
        let config = config.clone().with_strategy(strategy);
        if triangles {
            let bvh = raypack_bvh::build_triangles(&prims, &config);
            let accepted: Vec<Aabb> = prims.iter().map(accepted_triangle_box).collect();
            if let Err(e) = bvh.validate(&accepted) {
                panic!(
                    "{strategy} over {} triangles ({config:?}): {e}\ntriangles: {prims:?}",
                    prims.len()
                );
            }
            check_rays(&bvh, &prims, &rays, true);
            if corrupt_tree {
                let bad = corrupt(&bvh, &edits);
                let ok = bad.validate(&accepted).is_ok();
                check_rays(&bad, &prims, &rays, ok);
            }
        } else {
            let boxes: Vec<Aabb> = prims.iter().map(|p| Aabb::new(p[0], p[1])).collect();
            let centroids: Vec<Vec3> = prims.iter().map(|p| p[2]).collect();
            let bvh = raypack_bvh::build(&boxes, &centroids, &config);
            let accepted: Vec<Aabb> = boxes.iter().map(accepted_box).collect();
            if let Err(e) = bvh.validate(&accepted) {
                panic!(
                    "{strategy} over {} boxes ({config:?}): {e}\nboxes: {boxes:?}\ncentroids: {centroids:?}",
                    boxes.len()
                );
            }
            if corrupt_tree {
                let _ = corrupt(&bvh, &edits).validate(&accepted);
            }
        }
    }
}
