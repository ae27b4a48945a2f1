//! `raypack animate` end to end: a PNG sequence and valid JSON from rigged_simple; bad input
//! (not a glTF, a missing file, no animations, an unknown animation, an output folder that is
//! a file or the input itself, an uncreatable folder, bad options) gives a clear message and
//! exit 2, never a panic.

use std::path::Path;

fn scene(rel: &str) -> String {
    raypack_testkit::shared_scene(rel)
        .to_string_lossy()
        .into_owned()
}

mod common;
use common::{assert_user_error, raypack_with as raypack, stderr, temp};

/// Width and height from a PNG's IHDR chunk, after checking the signature.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        b.len() > 24 && b.starts_with(b"\x89PNG\r\n\x1a\n") && &b[12..16] == b"IHDR",
        "{} is not a PNG",
        path.display()
    );
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

fn check_sequence(dir: &Path, gpu: bool, update: &str) {
    let rigged = scene("rigged_simple/RiggedSimple.gltf");
    let frames = dir.join("frames");
    let json = dir.join("t.json");
    let o = raypack(
        dir,
        gpu,
        &[
            "animate",
            &rigged,
            "-o",
            frames.to_str().expect("utf-8 path"),
            "--frames",
            "3",
            "--size",
            "32x32",
            "--update",
            update,
            "--json",
            json.to_str().expect("utf-8 path"),
        ],
    );
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("update_bvh") && stdout.contains("trace_shade"),
        "no per-stage summary in: {stdout}"
    );
    for i in 0..3 {
        let png = frames.join(format!("{i:04}.png"));
        assert_eq!(png_size(&png), (32, 32), "{}", png.display());
    }
    assert!(
        !frames.join("0003.png").exists(),
        "a fourth frame was written"
    );
    let text = std::fs::read_to_string(&json).expect("json written");
    let v: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
    let fr = v["frames"].as_array().expect("frames array");
    assert_eq!(fr.len(), 3);
    for (i, f) in fr.iter().enumerate() {
        assert_eq!(f["frame"].as_u64(), Some(i as u64));
        for k in [
            "sample_ms",
            "update_bvh_ms",
            "upload_ms",
            "trace_shade_ms",
            "write_ms",
            "sah_cost",
        ] {
            let x = f[k]
                .as_f64()
                .unwrap_or_else(|| panic!("frame {i}: no number '{k}' in {f}"));
            assert!(x.is_finite() && x >= 0.0, "frame {i}: {k} = {x}");
        }
        let kind = f["kind"].as_str().expect("kind");
        match update {
            "refit" => assert_eq!(kind, "refit"),
            "rebuild" => assert_eq!(kind, "rebuild"),
            _ => assert!(kind == "refit" || kind == "rebuild"),
        }
    }
    assert!(v["summary"]["total_ms"]["median"].as_f64().is_some());
}

#[test]
fn animate_writes_a_png_sequence_and_json() {
    check_sequence(&temp("cpu"), false, "refit");
    // With an adapter when one exists (else the CPU, with a notice).
    check_sequence(&temp("auto"), true, "rebuild");
    check_sequence(&temp("auto2"), true, "auto:0.1");
}

/// `--compare-updates --no-render --plot --json`: three runs of the same frames (refit only
/// refits, rebuild only rebuilds), a PNG plot, the comparison in the JSON, and no images.
#[test]
fn animate_compare_updates_plot_and_json() {
    let dir = temp("cmp");
    let rigged = scene("rigged_simple/RiggedSimple.gltf");
    let frames = dir.join("frames");
    let (plot, json) = (dir.join("p.png"), dir.join("c.json"));
    let s = |p: &Path| p.to_str().expect("utf-8 path").to_owned();
    let o = raypack(
        &dir,
        false,
        &[
            "animate",
            &rigged,
            "-o",
            &s(&frames),
            "--frames",
            "6",
            "--compare-updates",
            "--update",
            "auto:0.05",
            "--no-render",
            "--plot",
            &s(&plot),
            "--json",
            &s(&json),
        ],
    );
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("SAH drift"),
        "no comparison line in: {stdout}"
    );
    assert_eq!(png_size(&plot), (1200, 900));
    assert!(!frames.exists(), "--no-render wrote a frames folder");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json written"))
            .expect("valid JSON");
    let runs = v["runs"].as_array().expect("runs array");
    let names: Vec<&str> = runs.iter().filter_map(|r| r["update"].as_str()).collect();
    assert_eq!(names, ["refit", "rebuild", "auto:0.05"]);
    let mut sah = Vec::new();
    for r in runs {
        let fr = r["frames"].as_array().expect("frames");
        assert_eq!(fr.len(), 6);
        let kinds: Vec<&str> = fr.iter().filter_map(|f| f["kind"].as_str()).collect();
        match r["update"].as_str() {
            Some("refit") => assert!(kinds.iter().all(|&k| k == "refit"), "{kinds:?}"),
            Some("rebuild") => assert!(kinds.iter().all(|&k| k == "rebuild"), "{kinds:?}"),
            _ => {}
        }
        for f in fr {
            assert_eq!(f["trace_shade_ms"].as_f64(), Some(0.0), "rendered: {f}");
            assert!(f["update_bvh_ms"].as_f64().is_some_and(|x| x > 0.0), "{f}");
        }
        sah.push(
            fr.iter()
                .map(|f| f["sah_cost"].as_f64().expect("sah"))
                .collect::<Vec<_>>(),
        );
    }
    // The drift reported is the refit run's SAH over the rebuild run's, frame by frame.
    let drift = sah[0]
        .iter()
        .zip(&sah[1])
        .map(|(a, b)| (a / b - 1.0) * 100.0)
        .fold(f64::NAN, f64::max);
    let c = &v["comparison"];
    let got = c["sah_drift_max_pct"].as_f64().expect("drift");
    assert!((got - drift).abs() < 1e-3, "drift {got} vs {drift}");
    let auto_kinds = runs[2]["frames"].as_array().expect("frames");
    let rebuilt = auto_kinds
        .iter()
        .filter(|f| f["kind"].as_str() == Some("rebuild"))
        .count();
    assert_eq!(c["auto_rebuilds"].as_u64(), Some(rebuilt as u64));
    for k in ["refit", "rebuild", "auto"] {
        assert!(
            c["mean_frame_ms"][k].as_f64().is_some_and(|x| x > 0.0),
            "{c}"
        );
    }
}

/// With rendering, --compare-updates writes each run's frames to its own folder.
#[test]
fn animate_compare_updates_renders_each_run() {
    let dir = temp("cmpr");
    let rigged = scene("rigged_simple/RiggedSimple.gltf");
    let frames = dir.join("frames");
    let o = raypack(
        &dir,
        false,
        &[
            "animate",
            &rigged,
            "-o",
            frames.to_str().expect("utf-8 path"),
            "--frames",
            "2",
            "--size",
            "16x16",
            "--compare-updates",
        ],
    );
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    for run in ["refit", "rebuild", "auto"] {
        for i in 0..2 {
            let png = frames.join(run).join(format!("{i:04}.png"));
            assert_eq!(png_size(&png), (16, 16), "{}", png.display());
        }
    }
}

#[test]
fn animate_bad_inputs_give_clear_errors() {
    let dir = temp("bad");
    let rigged = scene("rigged_simple/RiggedSimple.gltf");
    let out = dir.join("out");
    let out = out.to_str().expect("utf-8 path");
    let run = |args: &[&str]| raypack(&dir, false, args);
    let bunny = scene("stanford_bunny/stanford-bunny.obj");
    assert_user_error(&run(&["animate", &bunny, "-o", out]), ".gltf or .glb");
    assert_user_error(&run(&["animate", "nope.gltf", "-o", out]), "nope.gltf");
    let helmet = scene("flight_helmet/FlightHelmet.gltf");
    assert_user_error(&run(&["animate", &helmet, "-o", out]), "no animations");
    assert_user_error(
        &run(&["animate", &rigged, "-o", out, "--animation", "walk"]),
        "no such animation",
    );
    assert_user_error(
        &run(&["animate", &rigged, "-o", out, "--animation", "7"]),
        "no such animation",
    );
    // The output folder is the input scene itself, or some other file.
    assert_user_error(&run(&["animate", &rigged, "-o", &rigged]), "input scene");
    let file = dir.join("a-file");
    std::fs::write(&file, b"x").expect("write");
    let file_s = file.to_str().expect("utf-8 path");
    assert_user_error(&run(&["animate", &rigged, "-o", file_s]), "not a folder");
    // A folder that cannot be created (its parent is a file).
    let under = file.join("frames");
    assert_user_error(
        &run(&[
            "animate",
            &rigged,
            "-o",
            under.to_str().expect("utf-8 path"),
        ]),
        "cannot create output folder",
    );
    assert_user_error(
        &run(&["animate", &rigged, "-o", out, "--update", "sometimes"]),
        "update policy",
    );
    let truck = scene("cesium_milk_truck/CesiumMilkTruck.gltf");
    assert_user_error(
        &run(&[
            "animate",
            &truck,
            "-o",
            out,
            "--instanced",
            "--shading",
            "path",
        ]),
        "--instanced renders eye-light shading only; --shading path",
    );
    assert_user_error(
        &run(&["animate", &rigged, "-o", out, "--fps", "0"]),
        "--fps",
    );
    assert_user_error(
        &run(&["animate", &rigged, "-o", out, "--frames", "0"]),
        "--frames",
    );
    assert_user_error(
        &run(&["animate", &rigged, "-o", out, "--copies", "0"]),
        "--copies",
    );
    let not_png = dir.join("plot.jpg");
    assert_user_error(
        &run(&[
            "animate",
            &rigged,
            "-o",
            out,
            "--plot",
            not_png.to_str().expect("utf-8 path"),
        ]),
        ".png",
    );
    // A plot path naming the input scene is refused (by its extension, before anything runs).
    assert_user_error(
        &run(&["animate", &rigged, "-o", out, "--plot", &rigged]),
        ".png",
    );
    // A truncated glTF.
    let broken = dir.join("broken.gltf");
    std::fs::write(&broken, b"{\"asset\": {\"version\": \"2.0\"").expect("write");
    assert_user_error(
        &run(&["animate", broken.to_str().expect("utf-8 path"), "-o", out]),
        "broken.gltf",
    );
    assert!(
        !Path::new(out).exists(),
        "a failed run created the output folder"
    );
}

/// `--no-write`: every frame is rendered but nothing is read back or written (no output
/// folder is created), and the summary and JSON say so; `--async-rebuild` with auto runs and
/// is recorded; `--png-threads 0` is a user error.
#[test]
fn animate_no_write_and_async_rebuild() {
    let rigged = scene("rigged_simple/RiggedSimple.gltf");
    let dir = temp("nowrite");
    let frames = dir.join("frames");
    let json = dir.join("t.json");
    let o = raypack(
        &dir,
        true,
        &[
            "animate",
            &rigged,
            "-o",
            frames.to_str().expect("utf-8 path"),
            "--frames",
            "4",
            "--size",
            "24",
            "--update",
            "auto:0",
            "--async-rebuild",
            "--no-write",
            "--json",
            json.to_str().expect("utf-8 path"),
        ],
    );
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("--no-write") && stdout.contains("end to end:"),
        "summary does not say what was measured: {stdout}"
    );
    assert!(stdout.contains("(async rebuild)"), "{stdout}");
    assert!(!frames.exists(), "--no-write created {}", frames.display());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json written"))
            .expect("valid JSON");
    assert_eq!(v["read_back"].as_bool(), Some(false), "{v}");
    assert_eq!(v["async_rebuild"].as_bool(), Some(true), "{v}");
    assert!(v["end_to_end_fps"].as_f64().is_some_and(|f| f > 0.0), "{v}");
    let fr = v["frames"].as_array().expect("frames array");
    assert_eq!(fr.len(), 4);
    for f in fr {
        assert_eq!(f["write_ms"].as_f64(), Some(0.0), "{f}");
        assert!(f["trace_shade_ms"].as_f64().is_some_and(|t| t > 0.0), "{f}");
    }

    // With writing on, several PNG threads write every frame.
    let o = raypack(
        &dir,
        true,
        &[
            "animate",
            &rigged,
            "-o",
            frames.to_str().expect("utf-8 path"),
            "--frames",
            "5",
            "--size",
            "16",
            "--png-threads",
            "3",
        ],
    );
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("3 background thread(s)"));
    for i in 0..5 {
        assert_eq!(png_size(&frames.join(format!("{i:04}.png"))), (16, 16));
    }
    let left: Vec<_> = std::fs::read_dir(&frames)
        .expect("frames folder")
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");

    let o = raypack(
        &dir,
        false,
        &["animate", &rigged, "--png-threads", "0", "--frames", "1"],
    );
    assert_user_error(&o, "--png-threads");
}

/// `--shading path` on a textured, light-less glTF: frames lit by the default sky, with the
/// truck's texture colours (its blue and green logo) and the path tracer's tone curve.
#[test]
fn animate_path_traces_textured_frames_under_the_default_sky() {
    let dir = temp("path");
    let truck = scene("cesium_milk_truck/CesiumMilkTruck.gltf");
    let common = [
        "animate",
        truck.as_str(),
        "--shading",
        "path",
        "--spp",
        "4",
        "--size",
        "96",
        "--frames",
        "1",
        "--backend",
        "cpu",
        "-o",
    ];
    let colourful = |out: &Path, extra: &[&str]| {
        let mut args = common.to_vec();
        let out_s = out.to_string_lossy().into_owned();
        args.push(&out_s);
        args.extend_from_slice(extra);
        let o = raypack(&dir, false, &args);
        assert!(o.status.success(), "{}", stderr(&o));
        let img = image::open(out.join("0000.png")).expect("png").to_rgb8();
        let lit = img.pixels().filter(|p| p.0.iter().any(|&c| c > 40)).count();
        let saturated = img
            .pixels()
            .filter(|p| {
                let [r, g, b] = p.0.map(i32::from);
                b.max(g) - r > 60
            })
            .count();
        (lit, saturated)
    };
    let (lit, saturated) = colourful(&dir.join("sky"), &[]);
    assert!(
        lit > 96 * 96 / 2,
        "{lit} lit pixels: the default sky lights the frame"
    );
    assert!(
        saturated > 30,
        "{saturated} blue or green pixels: the logo's texture"
    );
    let (lit, _) = colourful(&dir.join("dark"), &["--env", "0,0,0"]);
    assert_eq!(lit, 0, "--env 0,0,0 leaves a light-less scene unlit");
}
