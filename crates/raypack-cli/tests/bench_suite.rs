//! The benchmark entry point end to end: `benches/run.sh --suite paper --quick` with this
//! crate's `raypack` on whatever GPU there is (lavapipe in CI) writes one record per scene and
//! regenerates tables whose numbers are its records'; and every table committed in README.md
//! and benches/RESULTS.md is what its records give.
//!
//! A missing adapter fails the suite test unless `RAYPACK_GPU_TESTS=off`, which skips it.

use std::path::PathBuf;
use std::process::{Command, Output};
use std::time::Instant;

use serde_json::Value;

mod common;

fn text(o: &Output) -> String {
    format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `x` rounded and grouped by thousands, as the summariser writes it (`f"{x:,.0f}"`).
fn grouped(x: f64) -> String {
    let digits = format!("{:.0}", x.abs());
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    if x < 0.0 && digits != "0" {
        out.insert(0, '-');
    }
    out
}

/// A rate (FPS, Mrays/s) as the summariser writes it: grouped whole numbers from 100 up, else
/// one or two decimals.
fn rate(x: f64) -> String {
    if x.abs() >= 100.0 {
        grouped(x)
    } else if x.abs() >= 10.0 {
        format!("{x:.1}")
    } else {
        format!("{x:.2}")
    }
}

/// The lines between a suite's opening and closing marker.
fn region<'a>(doc: &'a str, suite: &str) -> &'a str {
    let open = format!("<!-- suite:{suite} ");
    let start = doc
        .find(&open)
        .unwrap_or_else(|| panic!("no suite:{suite} region"));
    let end = doc[start..]
        .find(&format!("<!-- /suite:{suite} -->"))
        .unwrap_or_else(|| panic!("suite:{suite} region not closed"));
    &doc[start..start + end]
}

fn frame_fps(frames: &[Value], kernel: &str, shading: &str) -> f64 {
    let f = frames
        .iter()
        .find(|f| f["kernel"] == kernel && f["shading"] == shading)
        .unwrap_or_else(|| panic!("no {kernel} {shading} frame"));
    f["fps_gpu"]
        .as_f64()
        .or_else(|| f["fps_wall"].as_f64())
        .expect("a frame rate")
}

#[test]
fn paper_quick_suite_runs_and_its_tables_are_its_records() {
    if std::env::var("RAYPACK_GPU_TESTS").is_ok_and(|v| v == "off") {
        eprintln!("RAYPACK_GPU_TESTS=off: skipping the paper suite (it traces on the GPU)");
        return;
    }
    let root = common::root();
    let dir = common::temp("bench-suite");
    let (readme, results) = (dir.join("README.md"), dir.join("RESULTS.md"));
    std::fs::copy(root.join("README.md"), &readme).expect("copy README.md");
    std::fs::copy(root.join("benches/RESULTS.md"), &results).expect("copy RESULTS.md");
    let out = dir.join("results");
    let t0 = Instant::now();
    let docs = format!("{},{}", readme.display(), results.display());
    let o = common::bench_suite("paper", &out, &docs);
    let secs = t0.elapsed().as_secs_f64();
    eprintln!("benches/run.sh --suite paper --quick: {secs:.1} s");
    assert!(o.status.success(), "run.sh failed: {}", text(&o));

    // One run folder, named <date>-<card>-quick, with a record per scene.
    let runs: Vec<PathBuf> = std::fs::read_dir(&out)
        .expect("results folder")
        .map(|e| e.expect("entry").path())
        .collect();
    assert_eq!(
        runs.len(),
        1,
        "expected one run folder in {}: {runs:?}",
        out.display()
    );
    let run = &runs[0];
    let name = run
        .file_name()
        .expect("name")
        .to_string_lossy()
        .into_owned();
    assert!(
        name.ends_with("-quick"),
        "run folder {name} should end in -quick"
    );
    let mut records: Vec<Value> = std::fs::read_dir(run)
        .expect("run folder")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .map(|p| serde_json::from_str(&std::fs::read_to_string(&p).expect("read")).expect("JSON"))
        .collect();
    records.sort_by_key(|r| r["params"]["order"].as_str().unwrap_or("").to_owned());
    assert_eq!(records.len(), 2, "the quick paper suite has two scenes");

    let readme = std::fs::read_to_string(&readme).expect("README copy");
    let results = std::fs::read_to_string(&results).expect("RESULTS copy");
    let summary = region(&readme, "paper");
    let full = region(&results, "paper");
    assert!(
        summary.contains(&format!("from:results/{name}/ -->")),
        "the README region should name the run folder results/{name}/:\n{summary}"
    );
    for r in &records {
        assert_eq!(r["exit_code"], 0, "{r}");
        let command = r["command"].as_str().expect("command");
        assert!(
            command.starts_with("raypack bench ") && command.contains("--frames"),
            "the record keeps the exact command: {command}"
        );
        let label = r["params"]["label"].as_str().expect("label");
        let tris = r["output"]["triangles"].as_f64().expect("triangles");
        let frames = r["output"]["frames"].as_array().expect("frames");
        assert!(!frames.is_empty(), "{label}: no frames timed");
        for table in [summary, full] {
            let row = table
                .lines()
                .find(|l| l.starts_with(&format!("| {label} |")))
                .unwrap_or_else(|| panic!("no row for {label} in:\n{table}"));
            assert!(
                row.contains(&format!("| {} |", grouped(tris))),
                "{label}: triangles in {row}"
            );
            for f in frames {
                let k = f["kernel"].as_str().expect("kernel");
                let cell = format!(
                    "{} / {}",
                    rate(frame_fps(frames, k, "primary")),
                    rate(frame_fps(frames, k, "shaded"))
                );
                assert!(row.contains(&cell), "{label} `{k}`: {cell} not in {row}");
            }
        }
    }

    // The summariser agrees that the regenerated tables are their records.
    let o = Command::new("python3")
        .arg(root.join("benches/summarize.py"))
        .args(["check", "--suite", "paper"])
        .arg(dir.join("README.md"))
        .arg(dir.join("RESULTS.md"))
        .output()
        .expect("run python3");
    assert!(o.status.success(), "summarize.py check: {}", text(&o));
    assert!(
        secs < 180.0,
        "the quick paper suite took {secs:.0} s (CI allows it about 60 s)"
    );
}

#[test]
fn committed_tables_are_what_their_records_give() {
    let root = common::root();
    let o = Command::new("python3")
        .arg(root.join("benches/summarize.py"))
        .arg("check")
        .arg(root.join("README.md"))
        .arg(root.join("benches/RESULTS.md"))
        .output()
        .expect("run python3");
    assert!(o.status.success(), "summarize.py check: {}", text(&o));
}
