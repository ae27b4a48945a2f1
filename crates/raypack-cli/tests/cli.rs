//! The `raypack` binary end to end: the no-argument default, bad input giving a clear message
//! and a non-zero exit (never a panic), outputs that would replace inputs refused.

use std::process::Command;

mod common;
use common::{assert_user_error, raypack, stderr, temp};

#[test]
fn no_arguments_renders_the_cornell_box() {
    let dir = temp("default");
    let o = raypack(&dir, &[]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let img = dir.join("raypack.png");
    assert!(img.is_file(), "raypack.png was not written");
    assert!(std::fs::metadata(&img).expect("png").len() > 1000);
}

#[test]
fn bad_inputs_give_clear_errors() {
    let dir = temp("bad");
    assert_user_error(&raypack(&dir, &["render", "nope.obj"]), "nope.obj");
    assert_user_error(&raypack(&dir, &["render", "gen:nosuch"]), "nosuch");
    assert_user_error(
        &raypack(&dir, &["render", "gen:sphere:subdiv=banana"]),
        "subdiv",
    );
    std::fs::write(dir.join("broken.gltf"), "{ not json").expect("write");
    assert_user_error(&raypack(&dir, &["render", "broken.gltf"]), "broken.gltf");
    std::fs::write(dir.join("empty.obj"), "# nothing here\n").expect("write");
    assert_user_error(&raypack(&dir, &["info", "empty.obj"]), "empty.obj");
    assert_user_error(
        &raypack(
            &dir,
            &["render", "gen:cornell", "--size", "16x16", "-o", "out.bmp"],
        ),
        "out.bmp",
    );
    assert_user_error(
        &raypack(
            &dir,
            &[
                "render",
                "gen:cornell",
                "--size",
                "16x16",
                "-o",
                "no/such/dir/x.png",
            ],
        ),
        "x.png",
    );
}

#[test]
fn an_output_never_replaces_an_input() {
    let dir = temp("input");
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    std::fs::write(dir.join("tri.obj"), obj).expect("write");
    // Same file under its own name and under a different spelling of the path.
    for out in ["tri.obj", "./tri.obj"] {
        let o = raypack(&dir, &["render", "tri.obj", "--size", "8x8", "-o", out]);
        assert_ne!(
            o.status.code(),
            Some(0),
            "rendering over the input succeeded"
        );
        assert_eq!(
            std::fs::read_to_string(dir.join("tri.obj")).expect("read"),
            obj
        );
    }
}

#[test]
fn bvh_compare_json_has_every_builder() {
    let dir = temp("bvh");
    let o = raypack(
        &dir,
        &[
            "bvh",
            "gen:sphere:subdiv=4",
            "--compare",
            "--json",
            "--repeats",
            "1",
        ],
    );
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    assert_eq!(v["triangles"], 5120);
    let names: Vec<&str> = v["builders"]
        .as_array()
        .expect("builders")
        .iter()
        .filter_map(|b| b["name"].as_str())
        .collect();
    for n in [
        "sweep-sah",
        "binned-1d",
        "binned-3d",
        "binned-3d-sweep",
        "obvhs-ploc-fastest",
        "obvhs-ploc-medium",
    ] {
        assert!(names.contains(&n), "missing builder {n} in {names:?}");
    }
    for b in v["builders"].as_array().expect("builders") {
        for k in [
            "threads",
            "build_ms",
            "build_ms_min",
            "sah_cost",
            "quality_pct",
            "nodes",
            "depth",
            "bytes",
        ] {
            assert!(b[k].is_number(), "{k} missing in {b}");
        }
    }
}

/// `bvh --layouts --json` on the bunny: every layout's closest hits equal the binary tree's,
/// the compressed tree with indexed triangles stays within 45 bytes a triangle, and the
/// CWBVH collapse, validation and refit are timed.
#[test]
fn bvh_layouts_json_keeps_every_hit_and_the_memory_bound() {
    let dir = temp("layouts");
    let bunny = raypack_testkit::shared_scene("stanford_bunny/stanford-bunny.obj");
    let bunny = bunny.to_string_lossy();
    let o = raypack(
        &dir,
        &["bvh", &bunny, "--layouts", "--layout-size", "24", "--json"],
    );
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    let b = v["cwbvh_indexed_bytes_per_tri"]
        .as_f64()
        .expect("bytes per triangle");
    assert!(
        b > 16.0 && b <= 45.0,
        "CWBVH + indexed triangles: {b} B/triangle"
    );
    for k in ["cwbvh_collapse_ms", "cwbvh_validate_ms", "cwbvh_refit_ms"] {
        assert!(v[k].as_f64().is_some_and(|t| t > 0.0), "{k} in {v}");
    }
    let sets = v["sets"].as_array().expect("ray sets");
    assert_eq!(sets.len(), 3, "camera, random and diffuse rays");
    for set in sets {
        for l in set["layouts"].as_array().expect("layouts") {
            assert_eq!(l["differs_from_binary"], 0, "{l}");
            assert!(l["bytes_per_ray"].as_f64().is_some_and(|b| b > 0.0), "{l}");
        }
    }
}

#[test]
fn verify_passes_on_a_generated_scene() {
    let dir = temp("verify");
    let o = raypack(
        &dir,
        &["verify", "gen:soup:n=3000,seed=2", "--rays", "20000"],
    );
    assert!(
        o.status.success(),
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&o.stdout),
        stderr(&o)
    );
}

#[test]
fn verify_compares_both_gpu_kernels_when_an_adapter_exists() {
    if raypack_testkit::gpu_tests_off() {
        eprintln!("RAYPACK_GPU_TESTS=off: skipping");
        return;
    }
    let dir = temp("verify-gpu");
    let o = Command::new(env!("CARGO_BIN_EXE_raypack"))
        .args(["verify", "gen:sphere:subdiv=4", "--rays", "8000"])
        .current_dir(&dir)
        .output()
        .expect("run raypack");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "stdout: {out}\nstderr: {}", stderr(&o));
    for k in ["GPU single", "GPU packet/workgroup"] {
        assert!(
            out.contains(&format!("{k} on")),
            "no '{k}' comparison in: {out}"
        );
    }
}

#[test]
fn backend_gpu_without_a_usable_adapter_is_a_clear_error() {
    let dir = temp("no-adapter");
    let o = Command::new(env!("CARGO_BIN_EXE_raypack"))
        .args(["render", "gen:cornell", "--size", "8x8", "--backend", "gpu"])
        .env("RAYPACK_ADAPTER", "no-such-adapter-anywhere")
        .current_dir(&dir)
        .output()
        .expect("run raypack");
    assert_user_error(&o, "--backend gpu");
    assert!(
        !dir.join("raypack.png").exists(),
        "an image was written anyway"
    );
}

#[test]
fn info_splits_gpu_bytes_and_models_only_present_attributes() {
    let dir = temp("info");
    // A triangle soup has no vertex normals, so no normal buffers are counted.
    let o = raypack(&dir, &["info", "gen:soup:n=500,seed=1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    let line = out
        .lines()
        .find(|l| l.starts_with("GPU bytes"))
        .unwrap_or_else(|| panic!("no GPU bytes line in:\n{out}"));
    // 48-byte triangles and 32-byte nodes (about one node per triangle or more).
    assert!(line.contains("(48.0 B/tri)"), "{line}");
    let total: f64 = line
        .rsplit("= ")
        .next()
        .and_then(|s| s.trim_end_matches(" B/tri").parse().ok())
        .unwrap_or_else(|| panic!("no total in {line}"));
    assert!(total > 48.0 && total < 48.0 + 2.0 * 32.0, "{line}");
    assert!(out.contains("(none: flat shading)"), "{out}");
}

/// The mean of a PNG's RGB channels, 0–255.
fn mean_rgb(path: &std::path::Path) -> f64 {
    let img = image::open(path).expect("decode png").to_rgb8();
    let sum: u64 = img.as_raw().iter().map(|&v| u64::from(v)).sum();
    sum as f64 / img.as_raw().len() as f64
}

#[test]
fn a_mesh_without_emitters_is_lit_by_the_default_sky() {
    let dir = temp("sky");
    let render = |extra: &[&str], out: &str| {
        let mut a = vec![
            "render",
            "gen:sphere:subdiv=3",
            "--backend",
            "cpu",
            "--size",
            "24x24",
            "--spp",
            "2",
            "-o",
            out,
        ];
        a.extend_from_slice(extra);
        let o = raypack(&dir, &a);
        assert!(o.status.success(), "stderr: {}", stderr(&o));
        o
    };
    let lit = render(&[], "lit.png");
    assert!(
        stderr(&lit).contains("--env 1,1,1"),
        "no warning: {}",
        stderr(&lit)
    );
    let dark = render(&["--env", "0,0,0"], "dark.png");
    assert!(!stderr(&dark).contains("white sky"));
    assert!(mean_rgb(&dir.join("lit.png")) > 100.0);
    assert_eq!(mean_rgb(&dir.join("dark.png")), 0.0);
}

#[test]
fn a_headless_gpu_run_prints_no_wayland_noise() {
    // Mesa's device-select layer would make libwayland print an "error:" line when there is
    // no `XDG_RUNTIME_DIR`; the messages must be raypack's only.
    let dir = temp("headless");
    let o = Command::new(env!("CARGO_BIN_EXE_raypack"))
        .args(["info", "gen:soup:n=50,seed=1"])
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("NODEVICE_SELECT")
        .env_remove("MESA_VK_DEVICE_SELECT")
        .current_dir(&dir)
        .output()
        .expect("run raypack");
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("XDG_RUNTIME_DIR"), "{err}");
}
