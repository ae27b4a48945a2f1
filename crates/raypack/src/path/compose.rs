//! WGSL composition of the path tracer's kernels: generated constants (from their Rust
//! homes), then `types.wgsl`, `ray_offset.wgsl`, `hemisphere.wgsl`, `path_common.wgsl`, one
//! of `shade_normals_{flat,smooth}.wgsl`, `path_sampling.wgsl`, `path_lights.wgsl`, the
//! three stages, `path_pixel.wgsl`, `path_bsdf.wgsl`, `path_untextured.wgsl` or
//! `path_texture.wgsl` with `texture_bilinear.wgsl`, and one of `path_env{_constant,}.wgsl`
//! ([`PathVariant`]: a scene binds only what it has). One module; each entry point's pipeline
//! binds only what it uses.

use std::fmt::Write as _;

use super::RR_START;
use super::lights::{LIGHT_DIRECTIONAL, LIGHT_ENV, LIGHT_POINT, LIGHT_SPOT, LIGHT_TRIANGLE};
use super::sampling::DIM_CAMERA;
use crate::shade_compose;

/// Invocations per workgroup of the path kernels.
pub const PATH_WG_SIZE: u32 = 64;

/// What of a scene changes the path module's text.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct PathVariant {
    /// Vertex normals are bound and interpolated.
    pub smooth: bool,
    /// Texture slots and per-triangle UVs are bound and sampled.
    pub textured: bool,
    /// An environment map is bound and sampled as a light.
    pub env_map: bool,
}

impl PathVariant {
    /// Every variant (for validation).
    pub fn all() -> Vec<PathVariant> {
        let mut v = Vec::new();
        for smooth in [false, true] {
            for textured in [false, true] {
                for env_map in [false, true] {
                    v.push(PathVariant {
                        smooth,
                        textured,
                        env_map,
                    });
                }
            }
        }
        v
    }
}

/// The optional modules: the BSDF, then the material and environment choices.
const BSDF: (&str, &str) = (
    "shaders/path_bsdf.wgsl",
    include_str!("../../../../shaders/path_bsdf.wgsl"),
);
const UNTEXTURED: (&str, &str) = (
    "shaders/path_untextured.wgsl",
    include_str!("../../../../shaders/path_untextured.wgsl"),
);
const TEXTURED: (&str, &str) = (
    "shaders/path_texture.wgsl",
    include_str!("../../../../shaders/path_texture.wgsl"),
);
const TEXTURE_BILINEAR: (&str, &str) = (
    "shaders/texture_bilinear.wgsl",
    include_str!("../../../../shaders/texture_bilinear.wgsl"),
);
const ENV_CONSTANT: (&str, &str) = (
    "shaders/path_env_constant.wgsl",
    include_str!("../../../../shaders/path_env_constant.wgsl"),
);
const ENV_MAP: (&str, &str) = (
    "shaders/path_env.wgsl",
    include_str!("../../../../shaders/path_env.wgsl"),
);

/// The path tracer's own WGSL files, in composition order.
pub const FILES: [&str; 7] = [
    "shaders/path_common.wgsl",
    "shaders/path_sampling.wgsl",
    "shaders/path_lights.wgsl",
    "shaders/path_raygen.wgsl",
    "shaders/path_shade.wgsl",
    "shaders/path_accumulate.wgsl",
    "shaders/path_pixel.wgsl",
];
const SOURCES: [&str; 7] = [
    include_str!("../../../../shaders/path_common.wgsl"),
    include_str!("../../../../shaders/path_sampling.wgsl"),
    include_str!("../../../../shaders/path_lights.wgsl"),
    include_str!("../../../../shaders/path_raygen.wgsl"),
    include_str!("../../../../shaders/path_shade.wgsl"),
    include_str!("../../../../shaders/path_accumulate.wgsl"),
    include_str!("../../../../shaders/path_pixel.wgsl"),
];

/// Every module after the generated constants, with its file.
fn modules(variant: PathVariant) -> Vec<(&'static str, &'static str)> {
    let normals = if variant.smooth {
        (shade_compose::NORMALS_SMOOTH, shade_compose::FILES[4])
    } else {
        (shade_compose::NORMALS_FLAT, shade_compose::FILES[3])
    };
    let mut own = SOURCES.into_iter().zip(FILES);
    let mut v = vec![
        (shade_compose::TYPES, shade_compose::FILES[0]),
        (shade_compose::RAY_OFFSET, shade_compose::FILES[1]),
        (shade_compose::HEMISPHERE, shade_compose::FILES[5]),
    ];
    // The normals module binds path_common.wgsl's `Material`.
    v.extend(own.next());
    v.push(normals);
    v.extend(own);
    let pick = |on: bool, a: (&'static str, &'static str), b: (&'static str, &'static str)| {
        let (file, src) = if on { a } else { b };
        (src, file)
    };
    v.push((BSDF.1, BSDF.0));
    v.push(pick(variant.textured, TEXTURED, UNTEXTURED));
    if variant.textured {
        v.push((TEXTURE_BILINEAR.1, TEXTURE_BILINEAR.0));
    }
    v.push(pick(variant.env_map, ENV_MAP, ENV_CONSTANT));
    v
}

/// The entry points, in the order their pipelines are made.
pub const ENTRY_POINTS: [&str; 3] = ["path_raygen", "path_shade", "path_accumulate"];

/// Composes the untextured path module without an environment map; `smooth` binds and
/// interpolates vertex normals.
pub fn compose_path(smooth: bool) -> String {
    compose_variant_mapped(PathVariant {
        smooth,
        ..Default::default()
    })
    .0
}

/// [`compose_path`] plus, for each module, its file and first line in the composed source
/// (for [`shade_compose::locate`]).
pub fn compose_path_mapped(smooth: bool) -> (String, Vec<(&'static str, u32)>) {
    compose_variant_mapped(PathVariant {
        smooth,
        ..Default::default()
    })
}

/// Composes the path module of `variant`, with the map of [`compose_path_mapped`].
pub fn compose_variant_mapped(variant: PathVariant) -> (String, Vec<(&'static str, u32)>) {
    let mut s = String::from("// Generated by raypack::path::compose from Rust constants.\n");
    let consts: [(&str, u32); 9] = [
        ("INVALID_PRIM", raypack_bvh::INVALID_PRIM),
        ("PATH_WG_SIZE", PATH_WG_SIZE),
        ("RR_START", RR_START),
        ("DIM_CAMERA", DIM_CAMERA),
        ("LIGHT_TRIANGLE", LIGHT_TRIANGLE),
        ("LIGHT_POINT", LIGHT_POINT),
        ("LIGHT_SPOT", LIGHT_SPOT),
        ("LIGHT_DIRECTIONAL", LIGHT_DIRECTIONAL),
        ("LIGHT_ENV", LIGHT_ENV),
    ];
    for (name, v) in consts {
        let _ = writeln!(s, "const {name}: u32 = {v}u;");
    }
    // `{:?}` prints the shortest decimal that reads back as the same f32.
    let _ = writeln!(s, "const INV_PI: f32 = {:?};", std::f32::consts::FRAC_1_PI);
    let _ = writeln!(
        s,
        "const OFFSET_ORIGIN: f32 = {:?};",
        raypack_bvh::OFFSET_ORIGIN
    );
    let _ = writeln!(
        s,
        "const OFFSET_FLOAT_SCALE: f32 = {:?};",
        raypack_bvh::OFFSET_FLOAT_SCALE
    );
    let _ = writeln!(
        s,
        "const OFFSET_INT_SCALE: f32 = {:?};",
        raypack_bvh::OFFSET_INT_SCALE
    );
    let mut map = Vec::new();
    for (module, file) in modules(variant) {
        map.push((file, s.lines().count() as u32 + 1));
        s.push_str(module);
        if !module.ends_with('\n') {
            s.push('\n');
        }
    }
    (s, map)
}
