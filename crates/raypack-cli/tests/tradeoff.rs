//! `raypack tradeoff` end to end: a `--quick` run on the CPU writes the three report files and
//! valid JSON; bad input (a missing scene, an output folder that is an input file or cannot
//! be written) exits 2 with a clear message, writes nothing and never panics.

mod common;
use common::{assert_user_error as user_error, raypack, temp};

const TRIANGLE_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

#[test]
fn quick_cpu_run_writes_md_png_json() {
    let dir = temp("ok");
    let o = raypack(
        &dir,
        &[
            "tradeoff",
            "gen:sphere:subdiv=2",
            "-o",
            "out",
            "--quick",
            "--backend",
            "cpu",
            "--json",
        ],
    );
    assert!(
        o.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON on stdout");
    assert_eq!(v["backend"], "cpu");
    let rows = v["rows"].as_array().expect("rows");
    assert!(rows.len() > 20, "{} rows", rows.len());
    assert!(rows.iter().any(|r| r["pareto"] == true));
    for f in ["tradeoff.md", "tradeoff.png", "tradeoff.json"] {
        let p = dir.join("out").join(f);
        assert!(
            std::fs::metadata(&p).is_ok_and(|m| m.len() > 100),
            "{} missing or empty",
            p.display()
        );
    }
    let file: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("out/tradeoff.json")).expect("json"),
    )
    .expect("tradeoff.json parses");
    assert_eq!(file["rows"], v["rows"]);
    assert!(file["date"].as_str().is_some_and(|d| d.len() == 10));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_exits_2_with_a_message() {
    let dir = temp("bad");
    // A missing scene.
    let o = raypack(
        &dir,
        &["tradeoff", "no-such-scene.obj", "-o", "out", "--quick"],
    );
    user_error(&o, "cannot load scene");
    assert!(
        !dir.join("out").exists(),
        "created the output for a failed load"
    );

    // The output folder is the scene file itself.
    std::fs::write(dir.join("tri.obj"), TRIANGLE_OBJ).expect("obj");
    let o = raypack(&dir, &["tradeoff", "tri.obj", "-o", "tri.obj", "--quick"]);
    user_error(&o, "input files");
    assert_eq!(
        std::fs::read_to_string(dir.join("tri.obj")).expect("obj"),
        TRIANGLE_OBJ
    );

    // An output folder that cannot be created (below a regular file).
    std::fs::write(dir.join("file"), "x").expect("file");
    let o = raypack(&dir, &["tradeoff", "tri.obj", "-o", "file/out", "--quick"]);
    user_error(&o, "file/out");

    // An output path that is an existing file, not a folder.
    let o = raypack(&dir, &["tradeoff", "tri.obj", "-o", "file", "--quick"]);
    user_error(&o, "not a directory");
    assert_eq!(
        std::fs::read_to_string(dir.join("file")).expect("file"),
        "x"
    );

    let _ = std::fs::remove_dir_all(&dir);
}
