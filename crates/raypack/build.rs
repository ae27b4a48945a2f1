//! Validates the GPU renderer's composed WGSL with naga, so a broken shading shader fails
//! `cargo build` with `line: message`.

#[path = "src/shade_compose.rs"]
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
        let src = shade_compose::compose_shade(&c, smooth);
        let result = naga::front::wgsl::parse_str(&src)
            .map_err(|e| e.emit_to_string(&src))
            .and_then(|m| {
                Validator::new(ValidationFlags::all(), Capabilities::empty())
                    .validate(&m)
                    .map(|_| ())
                    .map_err(|e| e.emit_to_string(&src))
            });
        if let Err(e) = result {
            eprintln!("shade variant smooth={smooth}:\n{e}");
            println!("cargo:warning=shading WGSL (smooth={smooth}) failed naga validation");
            failed = true;
        }
    }
    if failed {
        std::process::exit(1);
    }
}
