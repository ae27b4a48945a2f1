//! The report files: `tradeoff.md` (table and legend), `tradeoff.png` (speed against error,
//! Pareto fronts marked) and `tradeoff.json`.

use std::path::{Path, PathBuf};

use raypack::output::{check_not_input, write_atomically};
use serde::Serialize;

use super::{RMSE_FLOOR, Report, Row};
use crate::Error;
use crate::plot::{self, Mark, Panel, Series};

/// The files [`write_report`] wrote.
#[derive(Clone, Debug)]
pub struct ReportFiles {
    pub markdown: PathBuf,
    pub png: PathBuf,
    pub json: PathBuf,
}

/// Writes `dir/tradeoff.md`, `dir/tradeoff.png` and `dir/tradeoff.json` (creating `dir`),
/// each atomically, refusing a `dir` or target that is one of `inputs`.
pub fn write_report(report: &Report, dir: &Path, inputs: &[PathBuf]) -> Result<ReportFiles, Error> {
    let panels = plot_panels(report);
    let text = markdown(report);
    write_files(
        report,
        (dir, "tradeoff"),
        inputs,
        &text,
        (&panels, 500 * panels.len() as u32),
    )
}

/// Writes `dir/{stem}.md` (`text`), `.png` (`panels`, 1000 pixels wide and `height` tall) and
/// `.json` (`report`), creating `dir`, each atomically, refusing a `dir` or target that is one
/// of `inputs`.
pub(super) fn write_files(
    report: &impl Serialize,
    (dir, stem): (&Path, &str),
    inputs: &[PathBuf],
    text: &str,
    (panels, height): (&[Panel], u32),
) -> Result<ReportFiles, Error> {
    prepare_dir(dir, inputs)?;
    let files = ReportFiles {
        markdown: dir.join(format!("{stem}.md")),
        png: dir.join(format!("{stem}.png")),
        json: dir.join(format!("{stem}.json")),
    };
    for f in [&files.markdown, &files.png, &files.json] {
        check_not_input(f, inputs)?;
    }
    let json = serde_json::to_string_pretty(report).map_err(|e| Error::Output {
        path: files.json.clone(),
        reason: e.to_string(),
    })?;
    plot::write_png_except(&files.png, 1000, height, panels, inputs).map_err(|e| {
        Error::Output {
            path: files.png.clone(),
            reason: e.to_string(),
        }
    })?;
    write_text_atomic(&files.markdown, text)?;
    write_text_atomic(&files.json, &(json + "\n"))?;
    Ok(files)
}

/// Checks that `dir` can take the report before any work is done: not one of `inputs`, not an
/// existing file, creatable, and writable (a probe file is created and removed).
pub fn prepare_dir(dir: &Path, inputs: &[PathBuf]) -> Result<(), Error> {
    check_not_input(dir, inputs)?;
    let err = |reason: String| Error::Output {
        path: dir.to_owned(),
        reason,
    };
    if dir.exists() && !dir.is_dir() {
        return Err(err("exists and is not a directory".into()));
    }
    std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
    let probe = dir.join(format!(".tradeoff-probe.{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(|e| err(format!("not writable: {e}")))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Writes `text` to `path` atomically ([`write_atomically`]).
pub(super) fn write_text_atomic(path: &Path, text: &str) -> Result<(), Error> {
    write_atomically(path, |tmp| {
        std::fs::write(tmp, text).map_err(|e| e.to_string())
    })
    .map_err(|reason| Error::Output {
        path: path.to_owned(),
        reason,
    })
}

/// The plot: speed against mismatch rate (one series per knob, Pareto front marked), and, when
/// there are spp rows, speed against AO image RMSE.
pub fn plot_panels(report: &Report) -> Vec<Panel> {
    let floor = report.zero_error_floor;
    let mut knobs: Vec<&str> = Vec::new();
    for r in &report.rows {
        if r.applies && r.mismatch_rate.is_some() && !knobs.contains(&r.knob.as_str()) {
            knobs.push(&r.knob);
        }
    }
    let point = |r: &Row| {
        (
            r.mismatch_rate.unwrap_or(f64::NAN).max(floor),
            r.mrays_per_s,
        )
    };
    let mut series: Vec<Series> = knobs
        .iter()
        .map(|k| {
            Series::new(
                *k,
                report
                    .rows
                    .iter()
                    .filter(|r| r.applies && r.mismatch_rate.is_some() && r.knob == *k)
                    .map(point)
                    .collect(),
                Mark::Points,
            )
        })
        .collect();
    let front = |spp: bool| {
        let mut f: Vec<&Row> = report
            .rows
            .iter()
            .filter(|r| r.pareto && r.mismatch_rate.is_none() == spp)
            .collect();
        // One point per measurement.
        let mut seen = Vec::new();
        f.retain(|r| {
            let new = !seen.contains(&r.measurement);
            seen.push(r.measurement);
            new
        });
        f.sort_by(|a, b| b.mrays_per_s.total_cmp(&a.mrays_per_s));
        f
    };
    let hit_front = front(false);
    series.push(Series::new(
        "Pareto front",
        hit_front.iter().map(|r| point(r)).collect(),
        Mark::Front,
    ));
    series.push(Series::new(
        "",
        hit_front.iter().map(|r| point(r)).collect(),
        Mark::Labelled(hit_front.iter().map(|r| label(r)).collect()),
    ));
    let mut panels = vec![Panel {
        title: format!(
            "{}: speed vs hit error ({}; {} + {} rays; zero-error rows at {:.1e})",
            report.head.scene,
            report.head.backend,
            report.primary_rays,
            report.secondary_rays,
            floor
        ),
        x_label: "hit mismatch rate vs f64 reference".into(),
        y_label: "Mrays/s".into(),
        log_x: true,
        log_y: false,
        series,
    }];
    let spp: Vec<&Row> = report
        .rows
        .iter()
        .filter(|r| r.applies && r.mismatch_rate.is_none())
        .collect();
    if !spp.is_empty() {
        let pt = |r: &Row| (r.rmse.max(RMSE_FLOOR), r.mrays_per_s);
        let spp_front = front(true);
        panels.push(Panel {
            title: format!(
                "ambient occlusion: speed vs image RMSE against {} spp",
                report.reference_spp
            ),
            x_label: "AO image RMSE (linear)".into(),
            y_label: "Mrays/s (whole frame)".into(),
            log_x: true,
            log_y: false,
            series: vec![
                Series::new(
                    "",
                    spp.iter().map(|r| pt(r)).collect(),
                    Mark::Labelled(spp.iter().map(|r| format!("{} spp", r.value)).collect()),
                ),
                Series::new(
                    "Pareto front",
                    spp_front.iter().map(|r| pt(r)).collect(),
                    Mark::Front,
                ),
            ],
        });
    }
    panels
}

/// A short plot label: `knob=value`, or the name alone for defaults and combinations.
fn label(r: &Row) -> String {
    match r.knob.as_str() {
        "default" => "default".into(),
        "combination" => r.value.clone(),
        k => format!("{k}={}", r.value),
    }
}

fn fmt_rate(v: Option<f64>) -> String {
    match v {
        None => "—".into(),
        Some(0.0) => "0".into(),
        Some(x) => format!("{x:.2e}"),
    }
}

/// The Markdown report: header, table, legend.
pub fn markdown(r: &Report) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "# Speed ↔ accuracy: {}\n", r.head.scene);
    let _ = writeln!(
        s,
        "- scene: `{}`, {} triangles",
        r.head.scene, r.head.triangles
    );
    let _ = writeln!(s, "- backend: **{}** — {}", r.head.backend, r.head.device);
    let _ = writeln!(s, "- timing: {}", r.head.timing);
    if !r.head.date.is_empty() {
        let _ = writeln!(s, "- date: {}", r.head.date);
    }
    if !r.head.command.is_empty() {
        let _ = writeln!(s, "- command: `{}`", r.head.command);
    }
    let _ = writeln!(
        s,
        "- rays per tracing row: {} camera rays ({}×{}) + {} diffuse rays from the f64 primary hit points = {}",
        r.primary_rays,
        r.head.width,
        r.head.height,
        r.secondary_rays,
        r.primary_rays + r.secondary_rays
    );
    let _ = writeln!(
        s,
        "- AO rows: {}×{} ambient-occlusion frames against a {}-spp frame\n",
        r.head.width, r.head.height, r.reference_spp
    );
    let _ = writeln!(
        s,
        "| knob | value | backend | build ms | Mrays/s | SAH cost | mismatch rate | ties | t > 1e-6 rel | image RMSE | RMSE vs | Pareto | note |"
    );
    let _ = writeln!(s, "|---|---|---|--:|--:|--:|--:|--:|--:|--:|---|:-:|---|");
    for row in &r.rows {
        let _ = writeln!(
            s,
            "| {} | {} | {}{} | {:.2} | {:.2} | {:.2} | {} | {} | {} | {:.3e} | {} | {} | {} |",
            row.knob,
            row.value,
            row.backend,
            if row.applies { "" } else { " (n/a)" },
            row.build_ms,
            row.mrays_per_s,
            row.sah_cost,
            fmt_rate(row.mismatch_rate),
            row.ties.map_or("—".into(), |t| t.to_string()),
            fmt_rate(row.t_diff_rate),
            row.rmse,
            row.rmse_vs,
            if row.pareto { "★" } else { "" },
            row.note
        );
    }
    let _ = writeln!(
        s,
        "\n![speed vs error](tradeoff.png)\n\n## Legend\n\n\
- **knob / value**: the one setting changed from the defaults (binned 3D SAH, 16 bins, leaves of ≤ 8, standard precision, single-ray kernel, bounds checks on); `combination` rows change several.\n\
- **backend**: what traced the row; `(n/a)` marks a knob the backend does not have (measured with its one tracer, left out of the plot and the front).\n\
- **build ms**: BVH build wall time (median), boxes and centroids included.\n\
- **Mrays/s**: rays traced per second over the row's ray set (millions); AO rows: (camera rays + AO rays) per second of a whole frame, wall clock.\n\
- **SAH cost**: the tree's surface-area cost with C_trav = C_isect = 1 (lower is a better tree).\n\
- **mismatch rate**: share of rays whose closest hit disagrees with the double-precision reference (`raypack_bvh::reference64`), classified as `raypack verify` does: ties at shared edges or vertices are not mismatches. `—`: not a tracing row.\n\
- **ties**: rays whose answer differs only by a tie.\n\
- **t > 1e-6 rel**: share of rays where exactly one side hits, or both hit with |t − t₆₄| > 1e-6·t₆₄.\n\
- **image RMSE** (linear units, all channels): tracing rows, the eye-light image shaded from the row's camera-ray hits against the same image from the f64 hits (0 when every primary hit agrees); AO rows, the n-spp AO frame against the {}-spp frame.\n\
- **Pareto**: ★ when no other row is both at least as fast and at most as wrong (tracing rows: mismatch rate; AO rows: RMSE; one front each).\n\
- On the plot, rows with zero mismatches sit at {:.1e} (half of one mismatch in the ray set) on the log axis, and AO RMSEs below {:.0e} at {:.0e}.",
        r.reference_spp, r.zero_error_floor, RMSE_FLOOR, RMSE_FLOOR
    );
    s
}
