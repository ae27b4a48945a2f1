//! `raypack_lab::tradeoff` at `--quick` sizes: every knob value gets a row, the
//! report files are written and readable, the Pareto front is non-empty and exactly the
//! non-dominated rows, and the precision modes order as they should against the f64 reference.
//! CPU always; the GPU (lavapipe in CI) unless `RAYPACK_GPU_TESTS=off` — a missing adapter is a
//! failure otherwise.

use raypack::bvh::build::Strategy;
use raypack::gpu::{ContextOptions, GpuContext};
use raypack_lab::tradeoff::{self, Backend, Report, Row, TradeoffOptions};
use raypack_tests::temp_dir;

/// Eight small spheres side by side: enough triangles for the builder knobs to differ, and
/// occlusion between the spheres for the AO rows.
const SCENE: &str = "gen:copies:src=(gen:sphere:subdiv=2),n=8";

fn quick(spec: &str, backend: Backend<'_>) -> Report {
    let scene = raypack::scene::load(spec).expect("scene");
    let mut seen = Vec::new();
    let mut progress = |done: usize, total: usize, _: &str| seen.push((done, total));
    let report =
        tradeoff::run(scene, &TradeoffOptions::quick(), backend, &mut progress).expect("run");
    // Progress reaches its end.
    let &(done, total) = seen.last().expect("progress was reported");
    assert_eq!(done, total);
    report
}

fn row<'a>(r: &'a Report, knob: &str, value: &str) -> &'a Row {
    r.rows
        .iter()
        .find(|x| x.knob == knob && x.value == value)
        .unwrap_or_else(|| panic!("no row {knob} = {value}; rows: {:?}", names(r)))
}

fn names(r: &Report) -> Vec<String> {
    r.rows
        .iter()
        .map(|x| format!("{}={}", x.knob, x.value))
        .collect()
}

/// Every knob value has a row, with finite, plausible measurements.
fn check_rows(r: &Report, kernels: &[&str]) {
    for s in Strategy::ALL {
        row(r, "builder", s.name());
    }
    for v in ["4", "8", "16", "32", "64"] {
        row(r, "bins", v);
    }
    for v in ["1", "2", "4", "8", "16"] {
        row(r, "max leaf size", v);
    }
    for v in ["standard", "watertight", "robust"] {
        row(r, "precision", v);
    }
    for v in kernels {
        row(r, "kernel", v);
    }
    row(r, "node precision", "f32");
    for v in ["on", "off"] {
        row(r, "bounds checks", v);
    }
    for v in ["1", "2", "4", "8", "16"] {
        let x = row(r, "ao spp", v);
        assert!(x.mismatch_rate.is_none() && x.rmse.is_finite(), "{x:?}");
    }
    for v in ["fastest", "most accurate", "default"] {
        row(r, "combination", v);
    }
    for x in &r.rows {
        assert!(
            x.mrays_per_s.is_finite() && x.mrays_per_s > 0.0,
            "{}={}: {} Mrays/s",
            x.knob,
            x.value,
            x.mrays_per_s
        );
        assert!(x.build_ms >= 0.0 && x.sah_cost > 0.0, "{x:?}");
        if let Some(m) = x.mismatch_rate {
            assert!((0.0..=1.0).contains(&m), "{x:?}");
            // The default-quality tracers agree with the f64 reference on almost every ray.
            assert!(m < 0.01, "{}={}: mismatch rate {m}", x.knob, x.value);
            assert!(x.rmse.is_finite(), "{x:?}");
        }
    }
    // A better tree has a lower SAH cost: the exact sweep is at least as good as 4 bins.
    assert!(row(r, "builder", "sweep_sah").sah_cost <= row(r, "bins", "4").sah_cost * 1.0001);
    // More AO samples approach the reference: 16 spp is closer than 1 spp.
    assert!(
        row(r, "ao spp", "16").rmse < row(r, "ao spp", "1").rmse,
        "{:?}",
        names(r)
    );
}

/// The front is non-empty and exactly the non-dominated applying rows (per family).
fn check_front(r: &Report) {
    for spp in [false, true] {
        let fam: Vec<&Row> = r
            .rows
            .iter()
            .filter(|x| x.applies && x.mismatch_rate.is_none() == spp)
            .collect();
        let err = |x: &Row| x.mismatch_rate.unwrap_or(x.rmse);
        let dominated = |a: &Row| {
            fam.iter().any(|b| {
                b.mrays_per_s >= a.mrays_per_s
                    && err(b) <= err(a)
                    && (b.mrays_per_s > a.mrays_per_s || err(b) < err(a))
            })
        };
        let front: Vec<&&Row> = fam.iter().filter(|x| x.pareto).collect();
        assert!(!front.is_empty(), "empty Pareto front (spp rows: {spp})");
        for x in &fam {
            assert_eq!(
                x.pareto,
                !dominated(x),
                "{}={} ({} Mrays/s, error {}): pareto flag wrong",
                x.knob,
                x.value,
                x.mrays_per_s,
                err(x)
            );
        }
    }
    for x in r.rows.iter().filter(|x| !x.applies) {
        assert!(!x.pareto, "{x:?} does not apply but is on the front");
    }
}

fn check_files(r: &Report, tag: &str) {
    let dir = temp_dir(tag);
    let out = dir.join("report");
    let files = tradeoff::write_report(r, &out, &[]).expect("write report");
    let md = std::fs::read_to_string(&files.markdown).expect("md");
    for x in &r.rows {
        assert!(
            md.contains(&format!("| {} | {} |", x.knob, x.value)),
            "tradeoff.md lacks the row {}={}",
            x.knob,
            x.value
        );
    }
    assert!(md.contains("## Legend") && md.contains(&r.head.device));
    let png = image::open(&files.png).expect("png").to_rgb8();
    assert_eq!(png.width(), 1000);
    assert!(png.pixels().filter(|p| p.0 != [255, 255, 255]).count() > 10_000);
    let json = std::fs::read_to_string(&files.json).expect("json");
    assert!(json.contains("\"rows\"") && json.contains("\"mismatch_rate\""));
    // The report folder refuses to be an input file.
    let input = dir.join("scene.obj");
    std::fs::write(&input, "v 0 0 0\n").expect("input");
    let e = tradeoff::write_report(r, &input, std::slice::from_ref(&input));
    assert!(e.is_err(), "wrote a report over an input file");
    assert_eq!(std::fs::read_to_string(&input).expect("input"), "v 0 0 0\n");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn cpu_quick_report() {
    let r = quick(SCENE, Backend::Cpu);
    assert_eq!(r.head.backend, "cpu");
    assert!(r.primary_rays == 48 * 48 && r.secondary_rays > 0);
    check_rows(&r, &["cpu reference"]);
    check_front(&r);
    check_files(&r, "tradeoff-cpu");
    // GPU-only knobs are marked, not silently measured as if they applied.
    assert!(!row(&r, "bounds checks", "off").applies);
}

/// A flat grid seen head-on is all shared edges and vertices: the watertight modes never
/// leave more mismatches against the f64 reference than the standard test.
#[test]
fn robust_is_no_worse_than_standard_on_edges() {
    let r = quick("gen:plane:n=16", Backend::Cpu);
    let rate = |v: &str| row(&r, "precision", v).mismatch_rate.expect("tracing row");
    let t_rate = |v: &str| row(&r, "precision", v).t_diff_rate.expect("tracing row");
    assert!(rate("robust") <= rate("standard"), "{:?}", names(&r));
    assert!(rate("watertight") <= rate("standard"), "{:?}", names(&r));
    assert!(t_rate("robust") <= t_rate("standard") + 1e-9 || rate("robust") == 0.0);
    // A flat, unoccluded scene has AO RMSE 0 at every spp: the plot still draws (at a floor).
    check_files(&r, "tradeoff-plane");
}

#[test]
fn gpu_quick_report() {
    if std::env::var("RAYPACK_GPU_TESTS").is_ok_and(|v| v == "off") {
        eprintln!("RAYPACK_GPU_TESTS=off: skipping the GPU tradeoff test");
        return;
    }
    let ctx = GpuContext::new(&ContextOptions::default()).unwrap_or_else(|e| {
        panic!("no GPU adapter ({e}); install lavapipe or set RAYPACK_GPU_TESTS=off")
    });
    let r = quick(SCENE, Backend::Gpu(&ctx));
    assert_eq!(r.head.backend, "gpu");
    let kernels: Vec<&str> = tradeoff::kernels(Some(&ctx))
        .iter()
        .map(|(n, _)| *n)
        .collect();
    check_rows(&r, &kernels);
    check_front(&r);
    check_files(&r, "tradeoff-gpu");
    assert!(r.rows.iter().all(|x| x.applies));
}
