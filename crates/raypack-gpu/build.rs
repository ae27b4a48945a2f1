//! Parses and validates every composed WGSL variant with naga (the version wgpu uses), so a
//! broken shader or variant fails `cargo build` with `file:line: message`. The variants are
//! `variants::all_variants()`, the list the runtime picks from.

#[path = "src/compose.rs"]
#[expect(
    dead_code,
    unused_imports,
    reason = "the build script uses only part of the composition API"
)]
mod compose;
#[path = "src/variants.rs"]
#[expect(
    dead_code,
    reason = "the build script uses only part of the variant API"
)]
mod variants;

use naga::valid::{Capabilities, ValidationFlags, Validator};

/// The error of one variant, `file:line: message` first, or `None` when it validates.
fn check(v: &variants::ShaderVariant) -> Option<String> {
    let composed = compose::compose(v);
    let at = |line: Option<u32>| {
        line.map(|l| composed.locate(l))
            .map_or("<unknown>".into(), |(f, l)| format!("{f}:{l}"))
    };
    let module = match naga::front::wgsl::parse_str(&composed.source) {
        Ok(m) => m,
        Err(e) => {
            let line = e.location(&composed.source).map(|l| l.line_number);
            return Some(format!(
                "{}: {} (variant {})\n{}",
                at(line),
                e.message(),
                v.label(),
                e.emit_to_string(&composed.source)
            ));
        }
    };
    let caps = if v.uses_subgroups() {
        Capabilities::SUBGROUP | Capabilities::SUBGROUP_BARRIER
    } else {
        Capabilities::empty()
    };
    let e = Validator::new(ValidationFlags::all(), caps)
        .validate(&module)
        .err()?;
    let line = e.location(&composed.source).map(|l| l.line_number);
    Some(format!(
        "{}: {} (variant {})\n{}",
        at(line),
        e,
        v.label(),
        e.emit_to_string(&composed.source)
    ))
}

fn main() {
    println!("cargo:rerun-if-changed=src/compose.rs");
    println!("cargo:rerun-if-changed=src/variants.rs");
    println!("cargo:rerun-if-changed=../../shaders");
    for f in compose::SHADER_FILES {
        println!("cargo:rerun-if-changed=../../{f}");
    }
    let all = variants::all_variants();
    // Validation is independent per variant: split the list over the cores.
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let per = all.len().div_ceil(threads).max(1);
    let mut errors: Vec<String> = std::thread::scope(|s| {
        let jobs: Vec<_> = all
            .chunks(per)
            .map(|part| s.spawn(move || part.iter().filter_map(check).collect::<Vec<_>>()))
            .collect();
        jobs.into_iter()
            .flat_map(|j| {
                j.join()
                    .unwrap_or_else(|_| vec!["a validation thread panicked".into()])
            })
            .collect()
    });
    if !errors.is_empty() {
        errors.sort();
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
            all.len()
        );
        std::process::exit(1);
    }
}
