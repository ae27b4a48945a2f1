//! `raypack animate --shard I/N` in parallel processes writes the files of one unsplit run,
//! byte for byte, with every update policy, and each frame's tree has the unsplit run's SAH
//! cost (so the rebuild decisions matched, not just the pixels); `--resume` after an
//! interrupted run finishes with the same files; split options that cannot keep that
//! promise are refused.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

use crate::common::{assert_user_error, raypack, stderr, temp};

/// A skinned glTF whose frames deform enough for `auto:0` to rebuild now and then.
fn scene() -> String {
    raypack_testkit::shared_scene("rigged_simple/RiggedSimple.gltf")
        .to_string_lossy()
        .into_owned()
}

const FRAMES: usize = 9;

/// `raypack animate` of the test sequence into `out`, timings to `json`, on the CPU.
fn animate_args(out: &Path, json: &Path, update: &str, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = [
        "animate",
        &scene(),
        "-o",
        path_str(out),
        "--json",
        path_str(json),
        "--frames",
        &FRAMES.to_string(),
        "--fps",
        "4",
        "--size",
        "12x10",
        "--update",
        update,
        "--png-threads",
        "1",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    a.extend(extra.iter().map(|s| (*s).to_owned()));
    a
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn spawn(dir: &Path, args: &[String]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_raypack"))
        .args(args)
        .current_dir(dir)
        .env("RAYPACK_GPU", "off")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start raypack")
}

fn succeeded(o: Output, what: &str) -> Output {
    assert!(o.status.success(), "{what}: {}", stderr(&o));
    o
}

/// frame -> (SAH cost, update kind) from a `--json` file.
fn tree_log(json: &Path) -> BTreeMap<u64, (f64, String)> {
    let text = std::fs::read_to_string(json).unwrap_or_else(|e| panic!("{}: {e}", json.display()));
    let doc: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
    doc["frames"]
        .as_array()
        .expect("a frames list")
        .iter()
        .map(|f| {
            let frame = f["frame"].as_u64().expect("frame");
            let cost = f["sah_cost"].as_f64().expect("sah_cost");
            (frame, (cost, f["kind"].as_str().expect("kind").to_owned()))
        })
        .collect()
}

/// The PNG frames in `dir` (and nothing else: no temporary files left behind).
fn frames_in(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(dir).expect("list frames") {
        let p = e.expect("entry").path();
        let name = p
            .file_name()
            .and_then(|n| n.to_str())
            .expect("name")
            .to_owned();
        assert!(
            name.ends_with(".png") && !name.starts_with('.'),
            "stray file {}",
            p.display()
        );
        out.insert(name, std::fs::read(&p).expect("read frame"));
    }
    out
}

fn assert_same_frames(a: &Path, b: &Path, what: &str) {
    let (fa, fb) = (frames_in(a), frames_in(b));
    assert_eq!(fa.len(), FRAMES, "{}: {:?}", a.display(), fa.keys());
    assert_eq!(
        fa.keys().collect::<Vec<_>>(),
        fb.keys().collect::<Vec<_>>(),
        "{what}"
    );
    for (name, bytes) in &fa {
        assert!(
            *bytes == fb[name],
            "{what}: {name} differs ({} vs {})",
            a.display(),
            b.display()
        );
    }
}

/// One unsplit run, then 3 shards at once; same files, same tree at every frame.
fn check_shards(dir: &Path, update: &str, extra: &[&str]) -> BTreeMap<u64, (f64, String)> {
    let tag = format!("{update}{}", extra.join("")).replace([':', '-'], "_");
    let whole = dir.join(format!("whole_{tag}"));
    let whole_json = dir.join(format!("whole_{tag}.json"));
    let o = spawn(dir, &animate_args(&whole, &whole_json, update, extra));
    succeeded(o.wait_with_output().expect("wait"), "unsplit run");
    let split = dir.join(format!("split_{tag}"));
    let children: Vec<(usize, Child)> = (0..3)
        .map(|k| {
            let json = dir.join(format!("split_{tag}_{k}.json"));
            let shard = format!("{k}/3");
            let mut more: Vec<&str> = vec!["--shard", &shard];
            more.extend(extra);
            (k, spawn(dir, &animate_args(&split, &json, update, &more)))
        })
        .collect();
    for (k, c) in children {
        succeeded(
            c.wait_with_output().expect("wait"),
            &format!("shard {k}/3 of {update}"),
        );
    }
    assert_same_frames(&whole, &split, &format!("--update {update} {extra:?}"));
    let unsplit = tree_log(&whole_json);
    for k in 0..3 {
        let part = tree_log(&dir.join(format!("split_{tag}_{k}.json")));
        let first = *part.keys().next().expect("a shard renders frames");
        assert_eq!(first, [0, 3, 6][k], "shard {k}/3 of {FRAMES} frames");
        for (frame, (cost, kind)) in &part {
            let (want_cost, want_kind) = &unsplit[frame];
            assert_eq!(
                cost, want_cost,
                "{update} {extra:?}: SAH cost at frame {frame}, shard {k}"
            );
            // A shard's first frame may build its own tree where the unsplit run refitted.
            if *frame != first {
                assert_eq!(
                    kind, want_kind,
                    "{update} {extra:?}: update at frame {frame}"
                );
            }
        }
    }
    unsplit
}

#[test]
fn three_shards_in_parallel_write_the_files_of_one_run_with_every_policy() {
    let dir = temp("shards");
    check_shards(&dir, "refit", &[]);
    let rebuilt = check_shards(&dir, "rebuild", &[]);
    assert!(rebuilt.values().all(|(_, k)| k == "rebuild"));
    let auto = check_shards(&dir, "auto:0", &[]);
    // The later shards must have replayed a rebuild decision, or nothing was tested.
    assert!(
        (1..6).any(|f| auto[&f].1 == "rebuild"),
        "auto:0 rebuilt no frame in 1..6, so the shards replayed no decision: {auto:?}"
    );
    let periodic = check_shards(&dir, "auto:0", &["--rebuild-every", "4"]);
    assert!(
        periodic[&4].1 == "rebuild" && periodic[&8].1 == "rebuild",
        "{periodic:?}"
    );
}

#[test]
fn resume_after_an_interrupted_run_finishes_with_the_same_files() {
    let dir = temp("resume");
    let (whole, resumed) = (dir.join("whole"), dir.join("resumed"));
    let json = dir.join("t.json");
    let run = |out: &Path, extra: &[&str]| {
        let o = spawn(&dir, &animate_args(out, &json, "auto:0", extra));
        succeeded(
            o.wait_with_output().expect("wait"),
            &format!("animate {extra:?}"),
        )
    };
    run(&whole, &[]);
    // Killed mid-sequence: frames 0..4 written, the write of frame 4 left a temporary file.
    run(&resumed, &["--frame-range", "0..4"]);
    std::fs::remove_file(resumed.join("0001.png")).expect("remove a frame");
    let stale = resumed.join(format!(".0004.png.{}.tmp", u32::MAX));
    std::fs::write(&stale, b"half a PNG").expect("stale temporary");
    let o = run(&resumed, &["--resume"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("6 to render, 3 already in"), "{out}");
    std::fs::remove_file(&stale).expect("remove the stale temporary");
    assert_same_frames(&whole, &resumed, "resumed run");
    // Nothing left: a resumed shard renders nothing and succeeds.
    let o = run(&resumed, &["--resume", "--shard", "2/3"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("0 to render"));
    assert_same_frames(&whole, &resumed, "second resume");
}

#[test]
fn split_options_that_cannot_match_an_unsplit_run_are_refused() {
    let dir = temp("shard-errors");
    let (out, json) = (dir.join("f"), dir.join("t.json"));
    let cases: [(&[&str], &str); 5] = [
        (&["--shard", "0/2", "--async-rebuild"], "--async-rebuild"),
        (
            &["--rebuild-every", "4", "--async-rebuild"],
            "--async-rebuild",
        ),
        (&["--frame-range", "5..20"], "--frame-range"),
        (&["--resume", "--no-write"], "--resume"),
        (&["--shard", "3/3"], "0 <= index < count"),
    ];
    for (extra, needle) in cases {
        let args = animate_args(&out, &json, "auto", extra);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        assert_user_error(&raypack(&dir, &args), needle);
    }
    let empty: PathBuf = dir.join("empty");
    let args = animate_args(&empty, &json, "auto", &["--shard", "9/20"]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = raypack(&dir, &args);
    assert!(o.status.success(), "an empty shard fails: {}", stderr(&o));
}
