//! `raypack view` end to end on the CI's Vulkan driver: frames presented in a window under
//! Xvfb and frames drawn offscreen, each screenshot against `raypack render` of the camera
//! the viewer prints (same shading, samples and seed) within 1/255 per channel; and the clear
//! errors where no window or no adapter for it can be had.
//!
//! Small images and few samples: lavapipe path-traces 64² at about 10 frames a second.

#![cfg(feature = "view")]

use std::path::Path;
use std::process::{Command, Output};

mod common;
use common::{assert_user_error, stderr, temp};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_raypack")
}

/// False (with a notice) where GPU tests are turned off.
fn gpu_tests() -> bool {
    if std::env::var("RAYPACK_GPU_TESTS").is_ok_and(|v| v == "off") {
        eprintln!("RAYPACK_GPU_TESTS=off: skipping the viewer tests");
        return false;
    }
    true
}

/// Runs `raypack ARGS` in `dir` under `xvfb-run` (a virtual X display of its own).
fn under_xvfb(dir: &Path, args: &[&str]) -> Output {
    // `xvfb-run -a` picks the first free display number, racily: one server at a time.
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 640x480x24", bin()])
        .args(args)
        .current_dir(dir)
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run xvfb-run ({e}); install Xvfb (Debian: xvfb), as tests/run.sh does")
        })
}

fn run(dir: &Path, args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run raypack")
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "exit {:?}; stderr: {}",
        o.status,
        stderr(o)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The `raypack render` line the viewer prints on exit, as arguments after `raypack`.
fn printed_render(stdout: &str) -> Vec<String> {
    let line = stdout
        .lines()
        .find(|l| l.starts_with("raypack render "))
        .unwrap_or_else(|| panic!("no render command printed: {stdout}"));
    line.split_whitespace().skip(1).map(str::to_owned).collect()
}

/// Renders what `render_line` describes on the GPU into `dir/out` and checks that `shot`
/// equals it within one 8-bit step per channel.
fn assert_matches_render(dir: &Path, render_line: &[String], shot: &str, out: &str) {
    let mut args: Vec<&str> = render_line.iter().map(String::as_str).collect();
    let o = args
        .iter()
        .position(|a| *a == "-o")
        .expect("-o in the printed command");
    args[o + 1] = out;
    args.extend(["--backend", "gpu"]);
    ok(&run(dir, &args));
    let a = image::open(dir.join(shot)).expect(shot).to_rgb8();
    let b = image::open(dir.join(out)).expect(out).to_rgb8();
    assert_eq!(a.dimensions(), b.dimensions(), "{shot} and {out}");
    let mut worst = (0, 0, 0);
    for (i, (p, q)) in a.as_raw().iter().zip(b.as_raw()).enumerate() {
        let d = p.abs_diff(*q);
        if d > worst.0 {
            worst = (d, i / 3, i % 3);
        }
    }
    assert!(
        worst.0 <= 1,
        "{shot} differs from `raypack {}` by {} at pixel {} channel {}",
        args.join(" "),
        worst.0,
        worst.1,
        worst.2
    );
    // Not a blank image on both sides.
    let lit = a.as_raw().iter().filter(|&&v| v > 16).count();
    assert!(lit > a.as_raw().len() / 4, "{shot} is mostly dark");
}

#[test]
fn window_screenshot_equals_render() {
    if !gpu_tests() {
        return;
    }
    let dir = temp("view-window");
    // A camera of its own (which the viewer must print back unchanged), a kernel and a
    // precision other than the defaults, an image that is not square.
    let o = under_xvfb(
        &dir,
        &[
            "view",
            "gen:cornell",
            "--size",
            "48x40",
            "--frames",
            "4",
            "--spp",
            "3",
            "--seed",
            "7",
            "--eye",
            "0.3,0.25,-0.7",
            "--look-at",
            "0.27,0.3,0.1",
            "--fov",
            "42.5",
            "--kernel",
            "packet",
            "--precision",
            "watertight",
            "--screenshot",
            "window.png",
        ],
    );
    let stdout = ok(&o);
    let line = printed_render(&stdout);
    let joined = line.join(" ");
    for want in [
        "--eye 0.3,0.25,-0.7",
        "--look-at 0.27,0.3,0.1",
        "--fov 42.5",
        "--size 48x40",
        "--spp 3",
        "--seed 7",
        "--kernel packet",
        "--precision watertight",
    ] {
        assert!(joined.contains(want), "'{want}' not in {joined}");
    }
    assert!(
        stderr(&o).contains("screenshot: window.png"),
        "{}",
        stderr(&o)
    );
    assert_matches_render(&dir, &line, "window.png", "render.png");
}

#[test]
fn offscreen_frames_equal_render() {
    if !gpu_tests() {
        return;
    }
    let dir = temp("view-offscreen");
    // Path tracing from the scene's own camera, then a shading that is not progressive.
    for (shading, frames) in [("path", "2"), ("lambert", "2")] {
        let shot = format!("{shading}.png");
        let o = run(
            &dir,
            &[
                "view",
                "--offscreen",
                "--size",
                "40x32",
                "--frames",
                frames,
                "--spp",
                frames,
                "--shading",
                shading,
                "--screenshot",
                &shot,
            ],
        );
        let stdout = ok(&o);
        assert!(stdout.contains("FPS"), "{stdout}");
        let line = printed_render(&stdout);
        assert_matches_render(&dir, &line, &shot, &format!("{shading}-render.png"));
    }
}

#[test]
fn no_display_is_a_clear_error() {
    let dir = temp("view-no-display");
    let o = Command::new(bin())
        .args(["view", "gen:cornell", "--frames", "1"])
        .current_dir(&dir)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("WAYLAND_SOCKET")
        .output()
        .expect("run raypack");
    assert_user_error(&o, "no display");
    assert!(stderr(&o).contains("--offscreen"), "{}", stderr(&o));
}

#[test]
fn no_adapter_for_the_window_is_a_clear_error() {
    if !gpu_tests() {
        return;
    }
    let dir = temp("view-no-adapter");
    let o = under_xvfb(
        &dir,
        &[
            "view",
            "--frames",
            "1",
            "--adapter",
            "no-such-adapter-anywhere",
        ],
    );
    assert_user_error(&o, "can present to this window");
}

#[test]
fn bad_view_flags_are_refused_before_a_window_opens() {
    let dir = temp("view-flags");
    let v = |args: &[&str]| {
        let mut a = vec!["view"];
        a.extend(args);
        // No display: a flag error must come first.
        Command::new(bin())
            .args(a)
            .current_dir(&dir)
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .output()
            .expect("run raypack")
    };
    assert_user_error(&v(&["--offscreen"]), "--frames");
    assert_user_error(&v(&["--frames", "0"]), "--frames");
    assert_user_error(&v(&["--screenshot", "shot.exr"]), "PNG");
    assert_user_error(
        &v(&[
            "--offscreen",
            "--frames",
            "1",
            "--camera",
            "3",
            "--size",
            "8",
        ]),
        "camera",
    );
}
