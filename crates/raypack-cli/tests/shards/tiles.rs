//! `raypack render --tile I/N` and `raypack merge`: four bands (of uneven heights, with
//! per-pixel seeds: ambient occlusion and path tracing) merge into the very file one render
//! writes — PNG and EXR, on the CPU and on the GPU — and bands that do not fit together are
//! refused.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use crate::common::{assert_user_error, raypack, stderr, temp};

/// 23 rows: bands of 5, 6, 6 and 6.
const SIZE: &str = "24x23";

/// The shadings whose pixels draw random numbers.
const AO: &[&str] = &["--shading", "ao", "--ao-samples", "3"];
const PATH: &[&str] = &["--shading", "path", "--spp", "3", "--max-bounces", "3"];

fn render_args(out: &Path, extra: &[&str]) -> Vec<String> {
    let out = out.to_str().expect("utf-8 path");
    ["render", "gen:cornell", "--size", SIZE, "-o", out]
        .iter()
        .chain(extra)
        .map(|s| (*s).to_owned())
        .collect()
}

fn spawn(dir: &Path, gpu: bool, args: &[String]) -> Child {
    let mut c = Command::new(env!("CARGO_BIN_EXE_raypack"));
    c.args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if !gpu {
        c.env("RAYPACK_GPU", "off");
    }
    c.spawn().expect("start raypack")
}

/// Runs every command at once; panics naming the one that failed.
fn run_all(dir: &Path, gpu: bool, commands: &[Vec<String>]) {
    let children: Vec<Child> = commands.iter().map(|a| spawn(dir, gpu, a)).collect();
    for (c, a) in children.into_iter().zip(commands) {
        let o = c.wait_with_output().expect("wait");
        assert!(
            o.status.success(),
            "raypack {}: {}",
            a.join(" "),
            stderr(&o)
        );
    }
}

fn merge(dir: &Path, bands: &[PathBuf], out: &Path) -> std::process::Output {
    let mut args = vec!["merge".to_owned()];
    args.extend(bands.iter().map(|b| b.to_string_lossy().into_owned()));
    args.extend(["-o".to_owned(), out.to_string_lossy().into_owned()]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    raypack(dir, &args)
}

fn assert_same_bytes(a: &Path, b: &Path) {
    let (x, y) = (
        std::fs::read(a).expect("read"),
        std::fs::read(b).expect("read"),
    );
    assert!(
        x == y,
        "{} and {} differ ({} vs {} bytes)",
        a.display(),
        b.display(),
        x.len(),
        y.len()
    );
}

/// Four bands in `ext`, in reverse order on the command line.
fn bands(dir: &Path, ext: &str) -> Vec<PathBuf> {
    (0..4)
        .rev()
        .map(|i| dir.join(format!("band_{i}.{ext}")))
        .collect()
}

fn tiled(dir: &Path, ext: &str, extra: &[&str]) -> Vec<Vec<String>> {
    (0..4)
        .map(|i| {
            let tile = format!("{i}/4");
            let mut more = vec!["--tile", &tile];
            more.extend(extra);
            render_args(&dir.join(format!("band_{i}.{ext}")), &more)
        })
        .collect()
}

#[test]
fn four_cpu_bands_merge_into_the_file_of_one_render() {
    for (name, shading) in [("ao", AO), ("path", PATH)] {
        let dir = temp(&format!("tiles-cpu-{name}"));
        let mut commands = vec![
            render_args(&dir.join("whole.png"), shading),
            render_args(&dir.join("whole.exr"), shading),
        ];
        commands.extend(tiled(&dir, "png", shading));
        commands.extend(tiled(&dir, "exr", shading));
        run_all(&dir, false, &commands);
        for ext in ["png", "exr"] {
            let out = dir.join(format!("merged.{ext}"));
            let o = merge(&dir, &bands(&dir, ext), &out);
            assert!(o.status.success(), "{name}: merge .{ext}: {}", stderr(&o));
            assert_same_bytes(&out, &dir.join(format!("whole.{ext}")));
        }
        let meta = std::fs::read_to_string(dir.join("band_2.exr.json")).expect("band metadata");
        let meta: serde_json::Value = serde_json::from_str(&meta).expect("JSON");
        let band: Vec<Option<u64>> = ["band", "bands", "first_row", "rows"]
            .map(|k| meta[k].as_u64())
            .to_vec();
        assert_eq!(band, [Some(2), Some(4), Some(11), Some(6)], "{meta}");
    }
}

#[test]
fn four_gpu_bands_merge_into_the_file_of_one_render() {
    if raypack_testkit::gpu_tests_off() {
        eprintln!("RAYPACK_GPU_TESTS=off: skipping the GPU bands");
        return;
    }
    for (name, shading) in [("ao", AO), ("path", PATH)] {
        let dir = temp(&format!("tiles-gpu-{name}"));
        let on_gpu = [shading, &["--backend", "gpu"]].concat();
        let mut commands = vec![render_args(&dir.join("whole.exr"), &on_gpu)];
        commands.extend(tiled(&dir, "exr", &on_gpu));
        run_all(&dir, true, &commands);
        let out = dir.join("merged.exr");
        let o = merge(&dir, &bands(&dir, "exr"), &out);
        assert!(o.status.success(), "{name}: merge: {}", stderr(&o));
        assert_same_bytes(&out, &dir.join("whole.exr"));
    }
}

#[test]
fn merge_refuses_bands_that_do_not_fit() {
    let dir = temp("tiles-refused");
    let band = |name: &str| dir.join(name);
    let mut commands = tiled(&dir, "png", AO);
    // Band 1/4 (or 1/3) with the word after `flag` (the scene after `render`) set to `value`.
    let odd = |name: &str, tile: &str, changed: Option<(&str, &str)>| {
        let mut args = render_args(&band(name), &[AO, &["--tile", tile]].concat());
        if let Some((flag, value)) = changed {
            let at = args.iter().position(|a| a == flag).expect("the argument") + 1;
            args[at] = value.to_owned();
        }
        args
    };
    commands.push(odd("size.png", "1/4", Some(("--size", "24x24"))));
    commands.push(odd("opts.png", "1/4", Some(("--ao-samples", "2"))));
    commands.push(odd("count.png", "1/3", None));
    commands.push(odd(
        "scene.png",
        "1/4",
        Some(("render", "gen:soup:n=40,seed=3")),
    ));
    run_all(&dir, false, &commands);
    std::fs::copy(band("band_1.png"), band("bare.png")).expect("copy a band without metadata");

    let good = |swap: Option<&str>| -> Vec<PathBuf> {
        (0..4)
            .map(|i| match swap {
                Some(name) if i == 1 => band(name),
                _ => band(&format!("band_{i}.png")),
            })
            .collect()
    };
    let out = band("merged.png");
    let cases: [(Vec<PathBuf>, &Path, &str); 9] = [
        (good(Some("size.png")), &out, "image size"),
        (good(Some("opts.png")), &out, "options"),
        (good(Some("count.png")), &out, "band count"),
        (good(Some("scene.png")), &out, "scene"),
        (good(Some("bare.png")), &out, "no band metadata"),
        (good(None)[..3].to_vec(), &out, "band 3/4 is missing"),
        (
            [good(None), vec![band("band_0.png")]].concat(),
            &out,
            "are both band 0/4",
        ),
        (
            good(None),
            &band("merged.exr"),
            "png bands merge into a .png file",
        ),
        (good(None), &band("band_2.png"), "is one of the bands"),
    ];
    for (bands, out, needle) in &cases {
        assert_user_error(&merge(&dir, bands, out), needle);
    }
    assert!(!out.exists(), "a refused merge wrote {}", out.display());
    let o = merge(&dir, &good(None), &out);
    assert!(o.status.success(), "the fitting bands: {}", stderr(&o));
}
