//! Helpers shared by the scene tests: tiny glTF fixtures written into scratch folders.

use std::path::{Path, PathBuf};

pub use raypack_testkit::TempDir;
use serde_json::{Value, json};

/// The spec string of a path.
pub fn spec(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

/// A one-mesh glTF: `positions` (accessor 0), optional u32 `indices` (accessor 1), primitive
/// `mode`, one node holding the mesh. Returns (JSON, bin) with the buffer at `bin_name`.
pub fn mesh_gltf(
    positions: &[[f32; 3]],
    indices: Option<&[u32]>,
    mode: u32,
    bin_name: &str,
) -> (Value, Vec<u8>) {
    let mut bin: Vec<u8> = positions
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let pos_len = bin.len();
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for p in positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    // JSON cannot hold NaN/inf: fall back to 0 for min/max (the loader must not trust them).
    let finite = |v: [f32; 3]| v.map(|x| if x.is_finite() { x } else { 0.0 });
    let mut accessors = vec![json!({
        "bufferView": 0, "componentType": 5126, "count": positions.len(), "type": "VEC3",
        "min": finite(lo), "max": finite(hi)
    })];
    let mut views = vec![json!({"buffer": 0, "byteOffset": 0, "byteLength": pos_len})];
    let mut primitive = json!({"attributes": {"POSITION": 0}, "mode": mode});
    if let Some(idx) = indices {
        bin.extend(idx.iter().flat_map(|i| i.to_le_bytes()));
        views.push(json!({"buffer": 0, "byteOffset": pos_len, "byteLength": idx.len() * 4}));
        accessors.push(
            json!({"bufferView": 1, "componentType": 5125, "count": idx.len(), "type": "SCALAR"}),
        );
        primitive["indices"] = json!(1);
    }
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"name": "fixture", "primitives": [primitive]}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"uri": bin_name, "byteLength": bin.len()}],
    });
    (doc, bin)
}

/// Writes a glTF fixture into `dir`: `name.gltf`, and `bin` under buffer 0's URI.
pub fn write_gltf(dir: &TempDir, name: &str, doc: &Value, bin: &[u8]) -> PathBuf {
    let uri = doc["buffers"][0]["uri"]
        .as_str()
        .expect("fixture buffer 0 has a URI");
    dir.write(uri, bin);
    dir.write(
        &format!("{name}.gltf"),
        serde_json::to_vec_pretty(doc).expect("json"),
    )
}

/// The unit quad as two triangles.
pub const QUAD: [[f32; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
];
pub const QUAD_INDICES: [u32; 6] = [0, 1, 2, 0, 2, 3];
