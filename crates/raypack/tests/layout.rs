//! The GPU renderer's Rust structs have the size and member offsets of their WGSL twins in
//! `shaders/shade.wgsl`, as naga lays them out (a test, not a comment, keeps the layouts equal).

use std::mem::{offset_of, size_of};

use naga::{Module, TypeInner};
use raypack::gpu_render::{GpuMaterial, GpuPixel, ShadeParams, ShadeTri, shade_constants};
use raypack::shade_compose::compose_shade;

fn module(smooth: bool) -> Module {
    let src = compose_shade(&shade_constants(), smooth);
    naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{}", e.emit_to_string(&src)))
}

fn check(m: &Module, wgsl: &str, rust_size: usize, rust: &[(&str, usize)]) {
    let (span, members) = m
        .types
        .iter()
        .find_map(|(_, ty)| match &ty.inner {
            TypeInner::Struct { members, span } if ty.name.as_deref() == Some(wgsl) => Some((
                *span,
                members
                    .iter()
                    .map(|mb| (mb.name.clone().unwrap_or_default(), mb.offset))
                    .collect::<Vec<_>>(),
            )),
            _ => None,
        })
        .unwrap_or_else(|| panic!("struct {wgsl} not found in the composed WGSL"));
    assert_eq!(
        span as usize, rust_size,
        "{wgsl}: WGSL size {span}, Rust size {rust_size}"
    );
    let names: Vec<(String, usize)> = members
        .iter()
        .map(|(n, o)| (n.clone(), *o as usize))
        .collect();
    let want: Vec<(String, usize)> = rust.iter().map(|(n, o)| ((*n).to_owned(), *o)).collect();
    assert_eq!(
        names, want,
        "{wgsl}: (member, offset) differ between WGSL and Rust"
    );
}

#[test]
fn shade_structs_match_their_wgsl_twins() {
    for smooth in [false, true] {
        let m = module(smooth);
        check(
            &m,
            "ShadeParams",
            size_of::<ShadeParams>(),
            &[
                ("light_pos", offset_of!(ShadeParams, light_pos)),
                ("mode", offset_of!(ShadeParams, mode)),
                ("light_color", offset_of!(ShadeParams, light_color)),
                ("directional", offset_of!(ShadeParams, directional)),
                ("ao_len", offset_of!(ShadeParams, ao_len)),
                ("sample", offset_of!(ShadeParams, sample)),
                ("samples", offset_of!(ShadeParams, samples)),
                ("pad0", offset_of!(ShadeParams, pad0)),
                ("pad1", offset_of!(ShadeParams, pad1)),
            ],
        );
        check(
            &m,
            "ShadeTri",
            size_of::<ShadeTri>(),
            &[
                ("ng", offset_of!(ShadeTri, ng)),
                ("material", offset_of!(ShadeTri, material)),
            ],
        );
        check(
            &m,
            "Material",
            size_of::<GpuMaterial>(),
            &[
                ("base_color", offset_of!(GpuMaterial, base_color)),
                ("emission", offset_of!(GpuMaterial, emission)),
            ],
        );
        check(
            &m,
            "Pixel",
            size_of::<GpuPixel>(),
            &[
                ("color", offset_of!(GpuPixel, color)),
                ("depth", offset_of!(GpuPixel, depth)),
                ("normal", offset_of!(GpuPixel, normal)),
                ("pad", offset_of!(GpuPixel, pad)),
            ],
        );
    }
}
