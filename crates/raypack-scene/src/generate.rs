//! Procedural scenes, each deterministic from its parameters and seed (the same call gives the
//! same scene bit for bit, for any thread count):
//!
//! - [`cornell`] — the classic Cornell box, the built-in default scene;
//! - [`sphere`] — a closed, watertight icosphere;
//! - [`plane`] — an n × n quad grid; [`terrain`] — the same grid as a value-noise heightfield;
//! - [`soup`] — n small random triangles in the unit cube;
//! - [`copies`] — n randomly rotated copies of any scene's mesh on a jittered grid, the same
//!   construction as `shared/peers/scene.py` (`copies()`), to reach 1M–100M triangles from a
//!   real scan.
//!
//! Randomness comes from [`SplitMix64`]; where work runs in parallel, each item draws from its
//! own fixed position in the one stream ([`SplitMix64::at`]), so the result does not depend on
//! how rayon splits the work.

use glam::{DMat3, DVec3, Vec3};
use rayon::prelude::*;

pub use crate::rng::SplitMix64;
use crate::rng::mix64;
use crate::{Camera, Light, LightKind, Material, Scene, SceneError};

/// The most vertices (and so triangles) a generated scene may have: indices are `u32`.
const MAX_VERTICES: u64 = u32::MAX as u64;

fn too_big(what: &str, vertices: u64) -> SceneError {
    SceneError::BadSpec {
        spec: what.to_owned(),
        reason: format!("{vertices} vertices: at most {MAX_VERTICES} fit 32-bit indices"),
    }
}

// ---------------------------------------------------------------------------------------------
// Cornell box
// ---------------------------------------------------------------------------------------------

/// The classic Cornell box, from the measured data of the Cornell University Program of
/// Computer Graphics (<https://www.graphics.cornell.edu/online/box/data.html>), converted from
/// millimetres to metres: white floor, ceiling and back wall, red left wall, green right wall,
/// a short and a tall block, and the ceiling light — an emissive quad 0.1 mm below the ceiling
/// (so the two never coincide) plus a [`LightKind::Point`] light 1 mm below the quad's centre,
/// whose intensity is the quad's radiance times its area (its radiant intensity straight
/// down). The camera is Cornell's: at (0.278, 0.273, −0.8) looking +Z through the open side,
/// 35 mm focal length on a 25 mm film (vertical fov ≈ 39.3°), square.
///
/// Reflectances are the usual RGB fits of Cornell's spectra; 32 triangles, no normals or UVs.
pub fn cornell() -> Scene {
    const WHITE: u32 = 0;
    const RED: u32 = 1;
    const GREEN: u32 = 2;
    const LIGHT: u32 = 3;
    let emission = Vec3::new(17.0, 12.0, 4.0);
    // Lambertian, emitting on the front side only (Material::default()).
    let lambert = |name: &str, base_color| Material {
        name: name.into(),
        base_color,
        ..Material::default()
    };
    let materials = vec![
        lambert("white", Vec3::new(0.73, 0.73, 0.73)),
        lambert("red", Vec3::new(0.65, 0.05, 0.05)),
        lambert("green", Vec3::new(0.12, 0.45, 0.15)),
        Material {
            emission,
            ..lambert("light", Vec3::splat(0.78))
        },
    ];
    // Quads in millimetres, corners in order (Cornell's listing).
    #[rustfmt::skip]
    let quads: [([[f32; 3]; 4], u32); 16] = [
        // Light (548.8 in the data, lowered by 0.1 mm).
        ([[343.0, 548.7, 227.0], [343.0, 548.7, 332.0], [213.0, 548.7, 332.0], [213.0, 548.7, 227.0]], LIGHT),
        // Floor, ceiling, back wall.
        ([[552.8, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 559.2], [549.6, 0.0, 559.2]], WHITE),
        ([[556.0, 548.8, 0.0], [556.0, 548.8, 559.2], [0.0, 548.8, 559.2], [0.0, 548.8, 0.0]], WHITE),
        ([[549.6, 0.0, 559.2], [0.0, 0.0, 559.2], [0.0, 548.8, 559.2], [556.0, 548.8, 559.2]], WHITE),
        // Right wall (green, x = 0) and left wall (red, x ≈ 556) as seen from the camera.
        ([[0.0, 0.0, 559.2], [0.0, 0.0, 0.0], [0.0, 548.8, 0.0], [0.0, 548.8, 559.2]], GREEN),
        ([[552.8, 0.0, 0.0], [549.6, 0.0, 559.2], [556.0, 548.8, 559.2], [556.0, 548.8, 0.0]], RED),
        // Short block: top and four sides.
        ([[130.0, 165.0, 65.0], [82.0, 165.0, 225.0], [240.0, 165.0, 272.0], [290.0, 165.0, 114.0]], WHITE),
        ([[290.0, 0.0, 114.0], [290.0, 165.0, 114.0], [240.0, 165.0, 272.0], [240.0, 0.0, 272.0]], WHITE),
        ([[130.0, 0.0, 65.0], [130.0, 165.0, 65.0], [290.0, 165.0, 114.0], [290.0, 0.0, 114.0]], WHITE),
        ([[82.0, 0.0, 225.0], [82.0, 165.0, 225.0], [130.0, 165.0, 65.0], [130.0, 0.0, 65.0]], WHITE),
        ([[240.0, 0.0, 272.0], [240.0, 165.0, 272.0], [82.0, 165.0, 225.0], [82.0, 0.0, 225.0]], WHITE),
        // Tall block: top and four sides.
        ([[423.0, 330.0, 247.0], [265.0, 330.0, 296.0], [314.0, 330.0, 456.0], [472.0, 330.0, 406.0]], WHITE),
        ([[423.0, 0.0, 247.0], [423.0, 330.0, 247.0], [472.0, 330.0, 406.0], [472.0, 0.0, 406.0]], WHITE),
        ([[472.0, 0.0, 406.0], [472.0, 330.0, 406.0], [314.0, 330.0, 456.0], [314.0, 0.0, 456.0]], WHITE),
        ([[314.0, 0.0, 456.0], [314.0, 330.0, 456.0], [265.0, 330.0, 296.0], [265.0, 0.0, 296.0]], WHITE),
        ([[265.0, 0.0, 296.0], [265.0, 330.0, 296.0], [423.0, 330.0, 247.0], [423.0, 0.0, 247.0]], WHITE),
    ];
    let mut positions = Vec::new();
    let mut indices = Vec::new();
    let mut material_ids = Vec::new();
    for (corners, material) in &quads {
        let base = positions.len() as u32;
        positions.extend(corners.iter().map(|&c| Vec3::from_array(c) * 0.001));
        indices.push([base, base + 1, base + 2]);
        indices.push([base, base + 2, base + 3]);
        material_ids.extend([*material; 2]);
    }
    let light_area = 0.130 * 0.105; // m²
    let light = Light {
        kind: LightKind::Point,
        position: Vec3::new(0.278, 0.5477, 0.2795),
        direction: Vec3::NEG_Y,
        color: emission * light_area,
        inner_cone: 0.0,
        outer_cone: std::f32::consts::FRAC_PI_2,
        stand_in: true,
    };
    let camera = Camera {
        eye: Vec3::new(0.278, 0.273, -0.8),
        target: Vec3::new(0.278, 0.273, 0.0),
        up: Vec3::Y,
        yfov: 2.0 * (0.0125f32 / 0.035).atan(),
        aspect: Some(1.0),
    };
    Scene {
        name: "gen:cornell".into(),
        positions,
        indices,
        material_ids: Some(material_ids),
        materials,
        cameras: vec![camera],
        lights: vec![light],
        ..Scene::default()
    }
}

/// Centre of the short block's top in the Cornell box (m), where [`cornell_with`] stands objects.
const SHORT_BLOCK_TOP: Vec3 = Vec3::new(0.1855, 0.165, 0.169);
/// The longest horizontal side of an object on the short block (m): it fits the top.
const OBJECT_SIZE: f32 = 0.12;

/// The Cornell box ([`cornell`]) with `object` standing on the short block, in the box's
/// white: scaled to `OBJECT_SIZE` across (proportions kept), centred on the block's top.
/// The object keeps its vertex normals, and then the box's quads get their face normals;
/// its texture coordinates and materials are dropped.
pub fn cornell_with(object: &Scene) -> Scene {
    let mut s = cornell();
    let Some((lo, hi)) = object.bounds() else {
        return s;
    };
    let ext = hi - lo;
    let scale = OBJECT_SIZE / ext.x.max(ext.z).max(f32::MIN_POSITIVE);
    let foot = Vec3::new(0.5 * (lo.x + hi.x), lo.y, 0.5 * (lo.z + hi.z));
    if let Some(n) = &object.normals {
        // The box's vertices are per quad: each takes its quad's face normal.
        let mut box_normals = vec![Vec3::ZERO; s.positions.len()];
        for t in &s.indices {
            let [a, b, c] = t.map(|i| s.positions[i as usize]);
            let face = (b - a).cross(c - a).normalize_or_zero();
            for &i in t {
                box_normals[i as usize] = face;
            }
        }
        box_normals.extend_from_slice(n);
        s.normals = Some(box_normals);
    }
    let base = s.positions.len() as u32;
    let placed = object.positions.iter().map(|&p| (p - foot) * scale);
    s.positions.extend(placed.map(|p| p + SHORT_BLOCK_TOP));
    s.indices
        .extend(object.indices.iter().map(|t| t.map(|i| i + base)));
    // Material 0 is the box's white.
    s.material_ids = s
        .material_ids
        .map(|ids| [ids, vec![0; object.indices.len()]].concat());
    s
}

// ---------------------------------------------------------------------------------------------
// Icosphere
// ---------------------------------------------------------------------------------------------

/// The most subdivision levels [`sphere`] accepts (20 · 4¹⁰ ≈ 21M triangles).
pub const MAX_SPHERE_SUBDIV: u32 = 10;

/// A closed, watertight icosphere: the regular icosahedron with each triangle split into four
/// `subdiv` times, new vertices pushed out onto the sphere. Edge midpoints are shared between
/// the two triangles of an edge (one vertex per edge, found through a map), so every edge of
/// the result is used by exactly two triangles with the same two vertex indices — the mesh is
/// watertight by construction, not by tolerance. 20 · 4^subdiv triangles, 10 · 4^subdiv + 2
/// vertices, outward-facing (counter-clockwise seen from outside), with exact unit normals.
///
/// Vertex directions are computed in f64 on the unit sphere and only then scaled and moved.
/// `subdiv` above [`MAX_SPHERE_SUBDIV`] is clamped (with a warning).
pub fn sphere(subdiv: u32, radius: f32, center: Vec3) -> Scene {
    let subdiv = if subdiv > MAX_SPHERE_SUBDIV {
        log::warn!("sphere: subdiv {subdiv} clamped to {MAX_SPHERE_SUBDIV}");
        MAX_SPHERE_SUBDIV
    } else {
        subdiv
    };
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    #[rustfmt::skip]
    let mut dirs: Vec<DVec3> = [
        (-1.0, t, 0.0), (1.0, t, 0.0), (-1.0, -t, 0.0), (1.0, -t, 0.0),
        (0.0, -1.0, t), (0.0, 1.0, t), (0.0, -1.0, -t), (0.0, 1.0, -t),
        (t, 0.0, -1.0), (t, 0.0, 1.0), (-t, 0.0, -1.0), (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    #[rustfmt::skip]
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
        [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
        [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
        [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
    ];
    for _ in 0..subdiv {
        // One new vertex per edge, keyed by its (smaller, larger) endpoint pair.
        let mut midpoint = std::collections::HashMap::with_capacity(faces.len() * 3 / 2);
        let mut mid = |a: u32, b: u32, dirs: &mut Vec<DVec3>| -> u32 {
            let key = (u64::from(a.min(b)) << 32) | u64::from(a.max(b));
            *midpoint.entry(key).or_insert_with(|| {
                dirs.push((dirs[a as usize] + dirs[b as usize]).normalize());
                (dirs.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for &[a, b, c] in &faces {
            let ab = mid(a, b, &mut dirs);
            let bc = mid(b, c, &mut dirs);
            let ca = mid(c, a, &mut dirs);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    let positions = dirs
        .par_iter()
        .map(|d| (*d * f64::from(radius)).as_vec3() + center)
        .collect();
    let normals = dirs.par_iter().map(|d| d.as_vec3()).collect();
    Scene {
        name: format!("gen:sphere:subdiv={subdiv}"),
        positions,
        indices: faces,
        normals: Some(normals),
        ..Scene::default()
    }
}

// ---------------------------------------------------------------------------------------------
// Grid plane and terrain
// ---------------------------------------------------------------------------------------------

/// An `n × n` grid of quads (2n² triangles, (n+1)² shared vertices) covering
/// [−0.5, 0.5]² in the XZ plane at y = 0, facing +Y. Positions only.
pub fn plane(n: u32) -> Result<Scene, SceneError> {
    let mut scene = grid(n, "gen:plane", |_, _| 0.0)?;
    scene.name = format!("gen:plane:n={n}");
    Ok(scene)
}

/// A heightfield for scale tests: the [`plane`] grid with y = `height` · fBm(x, z), fractal
/// value noise of 6 octaves (lacunarity 2, gain ½, base frequency 4 cells across) from lattice
/// values hashed from `seed` — value noise as in Perlin, "An image synthesizer" (SIGGRAPH
/// 1985), summed as fractional Brownian motion (Musgrave, in Ebert et al., "Texturing and
/// Modeling", 1994). Heights stay within ±`height`. Positions only.
pub fn terrain(n: u32, seed: u64, height: f32) -> Result<Scene, SceneError> {
    let mut scene = grid(n, "gen:terrain", |x, z| {
        height * fbm(x + 0.5, z + 0.5, seed)
    })?;
    scene.name = format!("gen:terrain:n={n},seed={seed}");
    Ok(scene)
}

/// The grid shared by [`plane`] and [`terrain`]; `y(x, z)` gives each vertex's height.
fn grid(n: u32, what: &str, y: impl Fn(f32, f32) -> f32 + Sync) -> Result<Scene, SceneError> {
    if n == 0 {
        return Err(SceneError::BadSpec {
            spec: what.into(),
            reason: "n must be at least 1".into(),
        });
    }
    let side = u64::from(n) + 1;
    if side * side > MAX_VERTICES {
        return Err(too_big(what, side * side));
    }
    let (n, side) = (n as usize, side as usize);
    let inv = 1.0 / n as f32;
    let mut positions = vec![Vec3::ZERO; side * side];
    positions
        .par_chunks_mut(side)
        .enumerate()
        .for_each(|(j, row)| {
            let z = j as f32 * inv - 0.5;
            for (i, p) in row.iter_mut().enumerate() {
                let x = i as f32 * inv - 0.5;
                *p = Vec3::new(x, y(x, z), z);
            }
        });
    let mut indices = vec![[0u32; 3]; 2 * n * n];
    indices
        .par_chunks_mut(2 * n)
        .enumerate()
        .for_each(|(j, row)| {
            for i in 0..n {
                let a = (j * side + i) as u32;
                let (b, c) = (a + 1, a + side as u32);
                let d = c + 1;
                // (a, c, b) winds counter-clockwise seen from +Y.
                row[2 * i] = [a, c, b];
                row[2 * i + 1] = [b, c, d];
            }
        });
    Ok(Scene {
        name: what.into(),
        positions,
        indices,
        ..Scene::default()
    })
}

/// Fractal value noise in about [−1, 1] at (x, z) ∈ [0, 1]².
fn fbm(x: f32, z: f32, seed: u64) -> f32 {
    const OCTAVES: u32 = 6;
    let (mut sum, mut amp, mut freq, mut norm) = (0.0, 1.0, 4.0, 0.0);
    for octave in 0..OCTAVES {
        sum += amp * value_noise(x * freq, z * freq, seed ^ mix64(u64::from(octave) + 1));
        norm += amp;
        amp *= 0.5;
        freq *= 2.0;
    }
    sum / norm
}

/// Value noise: lattice values in [−1, 1] hashed from (ix, iz, seed), blended with the
/// smoothstep fade so the surface is C¹.
fn value_noise(x: f32, z: f32, seed: u64) -> f32 {
    let (fx, fz) = (x.floor(), z.floor());
    let (ix, iz) = (fx as i64, fz as i64);
    let lattice = |i: i64, k: i64| -> f32 {
        let h = mix64(seed ^ mix64((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (k as u64)));
        (h >> 40) as f32 / (1u64 << 23) as f32 - 1.0
    };
    let fade = |t: f32| t * t * (3.0 - 2.0 * t);
    let (u, v) = (fade(x - fx), fade(z - fz));
    let a = lattice(ix, iz) + u * (lattice(ix + 1, iz) - lattice(ix, iz));
    let b = lattice(ix, iz + 1) + u * (lattice(ix + 1, iz + 1) - lattice(ix, iz + 1));
    a + v * (b - a)
}

// ---------------------------------------------------------------------------------------------
// Triangle soup
// ---------------------------------------------------------------------------------------------

/// `n` independent random triangles in the unit cube [0, 1]³ (3n unshared vertices): each has a
/// centre uniform in the cube and corners at centre + uniform offsets in [−s, s]³, clamped to
/// the cube, with s = min(0.1, 3/√n). Shrinking s like 1/√n keeps the total area — and so the
/// number of triangles a ray crosses per unit length, about a dozen here — the same for every
/// n, so a large soup is not a solid block. Positions only.
///
/// Triangle `i` uses draws 12i..12i+12 of [`SplitMix64`]`(seed)` (3 for its centre, 9 for its
/// corners), so it is generated in
/// parallel and still deterministic.
pub fn soup(n: u32, seed: u64) -> Result<Scene, SceneError> {
    if n == 0 {
        return Err(SceneError::BadSpec {
            spec: "gen:soup".into(),
            reason: "n must be at least 1".into(),
        });
    }
    let vertices = 3 * u64::from(n);
    if vertices > MAX_VERTICES {
        return Err(too_big("gen:soup", vertices));
    }
    const DRAWS_PER_TRIANGLE: u64 = 12;
    let s = (3.0 / f64::from(n).sqrt()).min(0.1);
    let mut positions = vec![Vec3::ZERO; 3 * n as usize];
    positions
        .par_chunks_mut(3)
        .enumerate()
        .for_each(|(i, tri)| {
            let mut rng = SplitMix64::at(seed, DRAWS_PER_TRIANGLE * i as u64);
            let c = DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64());
            for p in tri.iter_mut() {
                let d = DVec3::new(rng.uniform(-s, s), rng.uniform(-s, s), rng.uniform(-s, s));
                *p = (c + d).clamp(DVec3::ZERO, DVec3::ONE).as_vec3();
            }
        });
    let indices = (0..n)
        .into_par_iter()
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();
    Ok(Scene {
        name: format!("gen:soup:n={n},seed={seed}"),
        positions,
        indices,
        ..Scene::default()
    })
}

// ---------------------------------------------------------------------------------------------
// Copies
// ---------------------------------------------------------------------------------------------

/// Spacing of the copies' grid cells (`scene.py`: `spacing`).
pub const COPIES_SPACING: f64 = 1.0;
/// Largest jitter of a copy's centre per axis, in cells (`scene.py`: `jitter`).
pub const COPIES_JITTER: f64 = 0.2;

/// `n` randomly rotated copies of `src` on a jittered 3D grid — the construction of
/// `shared/peers/scene.py` `copies()` (not bit-exact with it: the random streams differ):
///
/// - `n == 1` returns `src` unchanged;
/// - otherwise the mesh is centred on its bounding-box centre and scaled so its bounding-box
///   diagonal is 1 (each copy then fits a sphere of radius ½ about its centre, whatever its
///   rotation);
/// - g = ⌈∛n⌉; of the g³ cells (cell size 1, numbered x fastest) a uniformly random n are
///   used (a partial Fisher–Yates shuffle);
/// - copy k gets a uniform random rotation — a normalised 4D Gaussian quaternion (Shoemake,
///   "Uniform random rotations", Graphics Gems III, 1992) — and its centre at the cell
///   centre plus a uniform jitter in [−0.2, 0.2]³: p′ = R_k·p + cell_k + 0.5 + jitter_k.
///
/// All maths in f64, stored as f32; copies concatenated in order k. Vertices are shared within
/// a copy as in the source; normals are rotated, UVs and material ids repeated, and only those
/// `src` has are kept. Cameras and lights are dropped (they belong to the original placement).
/// Positions are written in parallel per copy, so 100M triangles need only the output.
pub fn copies(src: &Scene, n: usize, seed: u64) -> Result<Scene, SceneError> {
    let bad = |reason: String| SceneError::BadSpec {
        spec: format!("copies of {}", src.name),
        reason,
    };
    if n == 0 {
        return Err(bad("n must be at least 1".into()));
    }
    if n == 1 {
        return Ok(src.clone());
    }
    let (lo, hi) = src.bounds().ok_or_else(|| SceneError::Empty {
        name: src.name.clone(),
    })?;
    let (lo, hi) = (lo.as_dvec3(), hi.as_dvec3());
    let centre = 0.5 * (lo + hi);
    let diag = (hi - lo).length();
    if !(diag > 0.0 && diag.is_finite()) {
        return Err(bad(format!(
            "the source's bounding box has diagonal {diag}; cannot normalise"
        )));
    }
    let nv = src.positions.len();
    let total_vertices = nv as u64 * n as u64;
    if total_vertices > MAX_VERTICES {
        return Err(too_big(&format!("copies of {}", src.name), total_vertices));
    }

    let placements = copy_placements(n, seed);

    let base: Vec<DVec3> = src
        .positions
        .par_iter()
        .map(|p| (p.as_dvec3() - centre) / diag)
        .collect();
    const CHUNK: usize = 1 << 14;
    let mut positions = vec![Vec3::ZERO; nv * n];
    positions
        .par_chunks_mut(nv.max(1))
        .zip(&placements)
        .for_each(|(out, (r, offset))| {
            out.par_chunks_mut(CHUNK)
                .zip(base.par_chunks(CHUNK))
                .for_each(|(o, b)| {
                    for (o, b) in o.iter_mut().zip(b) {
                        *o = (*r * *b + *offset).as_vec3();
                    }
                });
        });
    drop(base);
    let nt = src.indices.len();
    let mut indices = vec![[0u32; 3]; nt * n];
    indices
        .par_chunks_mut(nt.max(1))
        .enumerate()
        .for_each(|(k, out)| {
            let shift = (k * nv) as u32;
            for (o, t) in out.iter_mut().zip(&src.indices) {
                *o = t.map(|i| i + shift);
            }
        });
    let normals = src.normals.as_ref().map(|normals| {
        let mut out = vec![Vec3::ZERO; nv * n];
        out.par_chunks_mut(nv.max(1))
            .zip(&placements)
            .for_each(|(out, (r, _))| {
                let r = r.as_mat3();
                for (o, nrm) in out.iter_mut().zip(normals) {
                    *o = r * *nrm;
                }
            });
        out
    });
    let uvs = src.uvs.as_ref().map(|uvs| repeat(uvs, n));
    let material_ids = src.material_ids.as_ref().map(|ids| repeat(ids, n));
    Ok(Scene {
        name: format!("{}×{n}", src.name),
        source: src.source.clone(),
        positions,
        indices,
        normals,
        uvs,
        material_ids,
        materials: src.materials.clone(),
        ..Scene::default()
    })
}

/// The rotation and centre of each of `n` copies, drawn in order k from `seed` as [`copies`]
/// describes (cells of a ⌈∛n⌉³ grid, uniform rotations, jittered centres).
pub fn copy_placements(n: usize, seed: u64) -> Vec<(DMat3, DVec3)> {
    // Cells: the first n of a random permutation of the g³ cells.
    let mut g = (n as f64).cbrt().ceil() as u64;
    while g.saturating_pow(3) < n as u64 {
        g += 1;
    }
    while g > 1 && (g - 1).pow(3) >= n as u64 {
        g -= 1;
    }
    let mut rng = SplitMix64::new(seed);
    let mut cells: Vec<u64> = (0..g * g * g).collect();
    for k in 0..n {
        let j = k + rng.below(cells.len() as u64 - k as u64) as usize;
        cells.swap(k, j);
    }
    // Per copy: rotation and offset, drawn in order k.
    (0..n)
        .map(|k| {
            let rotation = random_rotation(&mut rng);
            let c = cells[k];
            let cell = DVec3::new((c % g) as f64, ((c / g) % g) as f64, (c / (g * g)) as f64);
            let jitter = DVec3::new(
                rng.uniform(-COPIES_JITTER, COPIES_JITTER),
                rng.uniform(-COPIES_JITTER, COPIES_JITTER),
                rng.uniform(-COPIES_JITTER, COPIES_JITTER),
            );
            (
                rotation,
                (cell + 0.5) * COPIES_SPACING + jitter * COPIES_SPACING,
            )
        })
        .collect()
}

/// `v` concatenated `n` times, in parallel.
fn repeat<T: Copy + Send + Sync>(v: &[T], n: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(v.len() * n);
    out.par_extend((0..n).into_par_iter().flat_map_iter(|_| v.iter().copied()));
    out
}

/// A uniform random rotation from a normalised 4D Gaussian quaternion (w, x, y, z) — four
/// [`SplitMix64::normal`] draws — as a rotation matrix (`scene.py` `_random_rotation`).
pub fn random_rotation(rng: &mut SplitMix64) -> DMat3 {
    let mut q = [rng.normal(), rng.normal(), rng.normal(), rng.normal()];
    let len = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if len == 0.0 {
        // Probability zero; the identity is as good as any rotation.
        return DMat3::IDENTITY;
    }
    q.iter_mut().for_each(|v| *v /= len);
    let [w, x, y, z] = q;
    // Row-major as in scene.py, so build from rows by transposing columns.
    DMat3::from_cols(
        DVec3::new(
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y + w * z),
            2.0 * (x * z - w * y),
        ),
        DVec3::new(
            2.0 * (x * y - w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z + w * x),
        ),
        DVec3::new(
            2.0 * (x * z + w * y),
            2.0 * (y * z - w * x),
            1.0 - 2.0 * (x * x + y * y),
        ),
    )
}

/// The smallest number of copies of a `per_copy`-triangle mesh reaching at least `tris`
/// triangles (at least 1).
pub fn copies_for_triangles(per_copy: usize, tris: u64) -> usize {
    if per_copy == 0 {
        return 1;
    }
    (tris.div_ceil(per_copy as u64)).max(1) as usize
}
