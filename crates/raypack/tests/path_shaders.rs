//! The path tracer's WGSL: every variant parses and validates with naga (errors named by
//! `shaders/file.wgsl:line`), and its structs have the size and member offsets of their Rust
//! twins.

use std::mem::{offset_of, size_of};

use naga::valid::{Capabilities, ValidationFlags, Validator};
use naga::{Module, TypeInner};
use raypack::gpu_render::ShadeTri;
use raypack::path::compose::{ENTRY_POINTS, PathVariant, compose_variant_mapped};
use raypack::path::lights::{PathLight, PathMaterial};
use raypack::path::{PathParams, PathPixel, PathState};
use raypack::shade_compose::locate;

fn module(variant: PathVariant) -> Module {
    let (src, map) = compose_variant_mapped(variant);
    let at = |line: Option<u32>| {
        line.map_or_else(
            || "<unknown>".to_owned(),
            |l| {
                let (file, line) = locate(&map, l);
                format!("{file}:{line}")
            },
        )
    };
    let m = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| {
        panic!(
            "{}: {}\n{}",
            at(e.location(&src).map(|l| l.line_number)),
            e.message(),
            e.emit_to_string(&src)
        )
    });
    if let Err(e) = Validator::new(ValidationFlags::all(), Capabilities::empty()).validate(&m) {
        panic!(
            "{} ({variant:?}): {}",
            at(e.location(&src).map(|l| l.line_number)),
            e.emit_to_string(&src)
        );
    }
    m
}

#[test]
fn path_wgsl_validates_with_every_entry_point() {
    for variant in PathVariant::all() {
        let m = module(variant);
        for entry in ENTRY_POINTS {
            assert!(
                m.entry_points.iter().any(|e| e.name == entry),
                "entry point {entry} missing ({variant:?})"
            );
        }
    }
}

fn check(m: &Module, wgsl: &str, rust_size: usize, rust: &[(&str, usize)]) {
    let (span, members) = m
        .types
        .iter()
        .find_map(|(_, ty)| match &ty.inner {
            TypeInner::Struct { members, span } if ty.name.as_deref() == Some(wgsl) => Some((
                *span as usize,
                members
                    .iter()
                    .map(|mb| (mb.name.clone().unwrap_or_default(), mb.offset as usize))
                    .collect::<Vec<_>>(),
            )),
            _ => None,
        })
        .unwrap_or_else(|| panic!("struct {wgsl} not found in the composed WGSL"));
    assert_eq!(
        span, rust_size,
        "{wgsl}: WGSL size {span}, Rust size {rust_size}"
    );
    let want: Vec<(String, usize)> = rust.iter().map(|(n, o)| ((*n).to_owned(), *o)).collect();
    assert_eq!(
        members, want,
        "{wgsl}: (member, offset) differ between WGSL and Rust"
    );
}

macro_rules! fields {
    ($t:ty: $($f:ident),*) => {
        &[$((stringify!($f), offset_of!($t, $f))),*]
    };
}

#[test]
fn path_structs_match_their_wgsl_twins() {
    let m = module(PathVariant {
        smooth: true,
        textured: true,
        env_map: true,
    });
    check(
        &m,
        "PathParams",
        size_of::<PathParams>(),
        fields!(PathParams: width, height, pixels, lanes, sample_base, samples, max_bounces,
            seed, env, light_count, first_pixel, env_width, env_height, env_select),
    );
    check(
        &m,
        "PathState",
        size_of::<PathState>(),
        fields!(PathState: throughput, pdf, radiance, depth, nee, alive, albedo, hit_t, normal,
            rays),
    );
    check(
        &m,
        "PathPixel",
        size_of::<PathPixel>(),
        fields!(PathPixel: color, depth, albedo, pad0, normal, pad1),
    );
    check(
        &m,
        "Material",
        size_of::<PathMaterial>(),
        fields!(PathMaterial: base_color, double_sided, emission, light_density, metallic,
            roughness, specular, alpha, base_texture, emissive_texture, mr_texture,
            alpha_cutoff),
    );
    check(
        &m,
        "PathLight",
        size_of::<PathLight>(),
        fields!(PathLight: p0, kind, e1, pdf, e2, cdf, emission, cos_outer, cos_inner,
            double_sided, prim, material),
    );
    check(
        &m,
        "ShadeTri",
        size_of::<ShadeTri>(),
        fields!(ShadeTri: ng, material),
    );
}
