//! Parses and validates every composed WGSL variant with naga (the version wgpu uses), so a
//! broken shader or variant fails `cargo build` with `file:line: message`.

#[path = "src/compose.rs"]
#[expect(
    dead_code,
    reason = "the build script uses only part of the composition API"
)]
mod compose;

use naga::valid::{Capabilities, ValidationFlags, Validator};

fn main() {
    println!("cargo:rerun-if-changed=src/compose.rs");
    println!("cargo:rerun-if-changed=../../shaders");
    for f in compose::SHADER_FILES {
        println!("cargo:rerun-if-changed=../../{f}");
    }
    let mut errors = Vec::new();
    let variants = compose::all_variants();
    for v in &variants {
        let composed = compose::compose(v);
        let module = match naga::front::wgsl::parse_str(&composed.source) {
            Ok(m) => m,
            Err(e) => {
                let at = e
                    .location(&composed.source)
                    .map(|l| composed.locate(l.line_number));
                errors.push(format!(
                    "{}: {} (variant {})\n{}",
                    at.map_or("<unknown>".into(), |(f, l)| format!("{f}:{l}")),
                    e.message(),
                    v.label(),
                    e.emit_to_string(&composed.source)
                ));
                continue;
            }
        };
        let caps = if v.uses_subgroups() {
            Capabilities::SUBGROUP | Capabilities::SUBGROUP_BARRIER
        } else {
            Capabilities::empty()
        };
        if let Err(e) = Validator::new(ValidationFlags::all(), caps).validate(&module) {
            let at = e
                .location(&composed.source)
                .map(|l| composed.locate(l.line_number));
            errors.push(format!(
                "{}: {} (variant {})\n{}",
                at.map_or("<unknown>".into(), |(f, l)| format!("{f}:{l}")),
                e,
                v.label(),
                e.emit_to_string(&composed.source)
            ));
        }
    }
    if !errors.is_empty() {
        // Deduplicate: one broken module usually breaks many variants the same way.
        let mut seen = std::collections::BTreeSet::new();
        for e in &errors {
            let first = e.lines().next().unwrap_or_default().to_string();
            let key = first
                .split(" (variant")
                .next()
                .unwrap_or_default()
                .to_string();
            if seen.insert(key) {
                println!("cargo:warning={first}");
                eprintln!("{e}");
            }
        }
        eprintln!(
            "{} of {} WGSL variants failed naga validation",
            errors.len(),
            variants.len()
        );
        std::process::exit(1);
    }
}
