//! Validates the GPU renderer's composed WGSL with naga, so a broken shading shader fails
//! `cargo build` with `shaders/file.wgsl:line: message`.

#[path = "src/shade_compose.rs"]
#[expect(
    dead_code,
    reason = "the build script uses only part of the composition API"
)]
mod shade_compose;

use naga::valid::{Capabilities, ValidationFlags, Validator};

fn main() {
    println!("cargo:rerun-if-changed=src/shade_compose.rs");
    for f in shade_compose::FILES {
        println!("cargo:rerun-if-changed=../../{f}");
    }
    // Any finite values validate the same way; the runtime passes the real ones.
    let c = shade_compose::ShadeConstants {
        invalid_prim: u32::MAX,
        ambient: 0.1,
        background: [0.0; 3],
        offset_origin: 1.0 / 32.0,
        offset_float_scale: 1.0 / 65536.0,
        offset_int_scale: 256.0,
    };
    let mut failed = false;
    for smooth in [false, true] {
        let (src, map) = shade_compose::compose_shade_mapped(&c, smooth);
        let at = |line: Option<u32>| {
            line.map_or_else(
                || "<unknown>".to_owned(),
                |l| {
                    let (file, line) = shade_compose::locate(&map, l);
                    format!("{file}:{line}")
                },
            )
        };
        let result = match naga::front::wgsl::parse_str(&src) {
            Err(e) => Err((
                at(e.location(&src).map(|l| l.line_number)),
                e.message().to_owned(),
                e.emit_to_string(&src),
            )),
            Ok(m) => Validator::new(ValidationFlags::all(), Capabilities::empty())
                .validate(&m)
                .map(|_| ())
                .map_err(|e| {
                    (
                        at(e.location(&src).map(|l| l.line_number)),
                        e.to_string(),
                        e.emit_to_string(&src),
                    )
                }),
        };
        if let Err((place, msg, full)) = result {
            eprintln!("{place}: {msg} (shade variant smooth={smooth})\n{full}");
            println!("cargo:warning={place}: {msg} (shade variant smooth={smooth})");
            failed = true;
        }
    }
    if failed {
        std::process::exit(1);
    }
}
