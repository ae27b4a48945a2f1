//! Path tracing measured end to end: `benches/run.sh --suite path --quick` (`raypack bench
//! --path` on whatever GPU there is, lavapipe in CI) writes a record per scene whose kernels
//! count the same rays and fills the RESULTS.md table from them; `raypack tradeoff --path
//! --quick` on the CPU writes its rows (rays, time, RMSE against the reference) and files.
//!
//! A missing adapter fails the suite test unless `RAYPACK_GPU_TESTS=off`, which skips it.

use serde_json::Value;

mod common;

#[test]
fn path_quick_suite_records_equal_ray_counts_per_kernel() {
    if std::env::var("RAYPACK_GPU_TESTS").is_ok_and(|v| v == "off") {
        eprintln!("RAYPACK_GPU_TESTS=off: skipping the path suite (it traces on the GPU)");
        return;
    }
    let root = common::root();
    let dir = common::temp("path-suite");
    let results = dir.join("RESULTS.md");
    std::fs::copy(root.join("benches/RESULTS.md"), &results).expect("copy RESULTS.md");
    let out = dir.join("results");
    let o = common::bench_suite("path", &out, &results.to_string_lossy());
    assert!(o.status.success(), "run.sh failed: {}", common::stderr(&o));
    let run = std::fs::read_dir(&out)
        .expect("results folder")
        .next()
        .expect("a run folder")
        .expect("entry")
        .path();
    let mut labels = Vec::new();
    for e in std::fs::read_dir(&run).expect("run folder") {
        let p = e.expect("entry").path();
        if p.extension().is_none_or(|x| x != "json") {
            continue;
        }
        let r: Value =
            serde_json::from_str(&std::fs::read_to_string(&p).expect("read")).expect("JSON");
        assert_eq!(r["exit_code"], 0, "{}", p.display());
        let v = &r["output"];
        let (size, spp, bounces) = (32.0, v["spp"].as_f64().expect("spp"), 3.0);
        let rows = v["path"].as_array().expect("path rows");
        let kernels: Vec<&str> = rows
            .iter()
            .map(|x| x["kernel"].as_str().expect("kernel"))
            .collect();
        assert_eq!(kernels, ["single", "subgroup"], "{}", p.display());
        // Every kernel traces the same paths: the same rays.
        assert_eq!(rows[0]["rays"], rows[1]["rays"], "{}", p.display());
        for x in rows {
            let per = x["rays_per_sample"].as_f64().expect("rays/sample");
            assert!(
                per > 1.0 && per <= 1.0 + 2.0 * bounces,
                "{per} rays per sample"
            );
            let rays = x["rays"].as_f64().expect("rays");
            assert!((rays / (size * size * spp) - per).abs() < 1e-9);
            assert!(x["mrays_per_s"].as_f64().is_some_and(|m| m > 0.0));
        }
        labels.push(r["params"]["label"].as_str().expect("label").to_owned());
    }
    labels.sort();
    assert_eq!(labels, ["Cornell box", "Cornell box + bunny"]);
    let doc = std::fs::read_to_string(&results).expect("RESULTS copy");
    let table = &doc[doc.find("<!-- suite:path ").expect("path region")..];
    assert!(table.contains("| Cornell box + bunny | 69,"), "{table}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn tradeoff_path_quick_rows_trade_time_for_error() {
    let dir = common::temp("tradeoff-path");
    let args = [
        "tradeoff",
        "--path",
        "--quick",
        "--backend",
        "cpu",
        "--json",
        "-o",
        "out",
    ];
    let o = common::raypack(&dir, &args);
    assert!(o.status.success(), "stderr: {}", common::stderr(&o));
    let v: Value = serde_json::from_slice(&o.stdout).expect("JSON on stdout");
    let rows = v["rows"].as_array().expect("rows");
    let get = |knob: &str, key: &str| -> Vec<f64> {
        rows.iter()
            .filter(|r| r["knob"] == knob)
            .map(|r| r[key].as_f64().expect(key))
            .collect()
    };
    let (spp, bounces) = (get("spp", "spp"), get("max_bounces", "max_bounces"));
    assert_eq!((spp.len(), bounces.len()), (3, 3), "{rows:?}");
    // Zero bounces: the camera rays alone.
    let (w, h) = (
        v["width"].as_f64().expect("w"),
        v["height"].as_f64().expect("h"),
    );
    assert_eq!(
        get("max_bounces", "rays")[0],
        w * h * get("max_bounces", "spp")[0]
    );
    // More samples, more rays and less noise; more bounces, more rays and less bias.
    for knob in ["spp", "max_bounces"] {
        let (rays, rmse) = (get(knob, "rays"), get(knob, "rmse"));
        assert!(rays.windows(2).all(|p| p[0] < p[1]), "{knob}: {rays:?}");
        assert!(
            rmse.iter().all(|e| e.is_finite() && *e > 0.0),
            "{knob}: {rmse:?}"
        );
        assert!(rmse[rmse.len() - 1] < rmse[0], "{knob}: {rmse:?}");
    }
    for f in [
        "tradeoff_path.md",
        "tradeoff_path.png",
        "tradeoff_path.json",
    ] {
        let p = dir.join("out").join(f);
        assert!(
            std::fs::metadata(&p).is_ok_and(|m| m.len() > 100),
            "{} missing",
            p.display()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
