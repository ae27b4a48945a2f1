//! A glTF 2.0 document with its buffers (`.gltf` + `.bin`, `.glb`, or `data:` URIs), read
//! without letting the `gltf` crate panic on a broken file; shared by the static loader
//! ([`crate::gltf_load`]) and the animation loader ([`crate::anim`]).

use std::path::{Path, PathBuf};

use crate::SceneError;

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
    /// A [`SceneError::Malformed`] naming this file.
    pub fn malformed(&self, reason: impl Into<String>) -> SceneError {
        SceneError::Malformed {
            path: self.path.clone(),
            reason: reason.into(),
        }
    }

    /// The data of one buffer, for `gltf`'s readers.
    pub fn buffer_data(&self, buffer: gltf::Buffer<'_>) -> Option<&[u8]> {
        self.buffers.get(buffer.index()).map(Vec::as_slice)
    }

    /// The file's stem, the name of the scene made from it.
    pub fn stem(&self) -> String {
        self.path
            .file_stem()
            .map_or_else(|| "gltf".into(), |s| s.to_string_lossy().into_owned())
    }

    /// The root nodes of the default scene, else of scene 0, else every node that is nobody's
    /// child, in file order.
    pub fn scene_roots(&self) -> Vec<gltf::Node<'_>> {
        let doc = &self.document;
        match doc.default_scene().or_else(|| doc.scenes().next()) {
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
        }
    }
}

/// Reads and validates the document and loads its buffers (a `.bin` next to a `.gltf`, the
/// GLB's BIN chunk, or a `data:` URI). A missing buffer file is [`SceneError::Io`] naming that
/// file; a buffer shorter than its declared `byteLength` is [`SceneError::Malformed`].
pub fn open(path: &Path) -> Result<GltfFile, SceneError> {
    let bytes = crate::read_file(path)?;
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
                crate::read_file(&bin)?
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
/// `Gltf::from_slice`. Each case was found by the `gltf_loader` fuzz target (reproducers in
/// `assets/fuzz-corpus/gltf_loader/crash-*`):
/// - a GLB header whose total `length` is below the 12-byte header: `gltf::binary` computes
///   `length - 12` unchecked (an overflow panic with overflow checks, as in debug builds);
/// - a mesh primitive whose `POSITION` attribute names an accessor that does not exist:
///   gltf-json's validation indexes `accessors[POSITION]` without a bounds check;
/// - an animation channel whose target path is not a known property, or whose target node
///   does not exist: gltf-json leaves targets unvalidated and `gltf` unwraps them.
fn gltf_precheck(bytes: &[u8]) -> Option<String> {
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
pub(crate) fn percent_decode(s: &str) -> Option<String> {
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
