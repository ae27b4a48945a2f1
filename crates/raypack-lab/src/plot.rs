//! Small PNG charts: line and scatter panels stacked vertically in one image.
//!
//! Built on `plotters`' bitmap backend, drawn into an RGB buffer and encoded with the
//! workspace's `image` crate. Text uses DejaVu Sans, shipped in `assets/fonts/` (licence
//! beside it) and compiled in, so a chart looks the same on every machine and needs no
//! system fonts.
//!
//! Data handling, stated once:
//! - non-finite points (NaN, ±inf in either coordinate) are skipped;
//! - on a log axis, points with a non-positive coordinate on that axis are skipped
//!   (a log axis cannot place them); callers that want zero-error points shown should
//!   clamp them to a floor they document (as `raypack tradeoff` does);
//! - a panel left with no points after that is an error ([`Error::NoData`]), not an
//!   empty picture.
//!
//! Writes are atomic like [`raypack::output`]: the PNG goes to a temporary file beside the
//! target and is renamed over it only when complete.
//!
//! ```no_run
//! use raypack_lab::plot::{Mark, Panel, Series, write_png};
//! let panel = Panel {
//!     title: "SAH cost per frame".into(),
//!     x_label: "frame".into(),
//!     y_label: "SAH cost".into(),
//!     log_x: false,
//!     log_y: false,
//!     series: vec![Series::new("refit", vec![(0.0, 10.0), (1.0, 12.0)], Mark::LineAndPoints)],
//! };
//! write_png("sah.png".as_ref(), 800, 400, &[panel])?;
//! # Ok::<(), raypack_lab::Error>(())
//! ```

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::Error;

/// Font family name the shipped font is registered under.
const FONT_FAMILY: &str = "sans-serif";
/// DejaVu Sans (Bitstream Vera licence, see `assets/fonts/LICENSE`).
const FONT_BYTES: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
/// Width of the legend column at the right of a panel, in pixels.
const LEGEND_WIDTH: u32 = 170;
/// Largest image side accepted, in pixels (a guard against a typo allocating gigabytes).
pub const MAX_SIDE: u32 = 16_384;

/// How a series is drawn.
#[derive(Clone, Debug, PartialEq)]
pub enum Mark {
    /// A polyline through the points in the given order.
    Line,
    /// A filled dot per point.
    Points,
    /// A polyline plus a dot per point.
    LineAndPoints,
    /// A highlighted subset, e.g. a Pareto front: a thick polyline and large rings drawn over
    /// whatever lies below (give it after the series it highlights).
    Front,
    /// A dot per point with a text label beside it; `labels[i]` belongs to `points[i]`
    /// (the counts must match).
    Labelled(Vec<String>),
}

/// One data series. An empty `label` keeps the series out of the legend.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub mark: Mark,
}

impl Series {
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, mark: Mark) -> Self {
        Self {
            label: label.into(),
            points,
            mark,
        }
    }
}

/// One chart: axes, titles and its series.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub log_x: bool,
    pub log_y: bool,
    pub series: Vec<Series>,
}

/// Panels stacked vertically in one PNG; errors (not panics) on IO or empty data.
pub fn write_png(path: &Path, width: u32, height: u32, panels: &[Panel]) -> Result<(), Error> {
    write_png_except(path, width, height, panels, &[])
}

/// [`write_png`], refusing a `path` that names one of `inputs`.
pub fn write_png_except(
    path: &Path,
    width: u32,
    height: u32,
    panels: &[Panel],
    inputs: &[PathBuf],
) -> Result<(), Error> {
    let rgb = render_rgb(width, height, panels)?;
    raypack::output::check_not_input(path, inputs).map_err(|_| Error::OutputIsInput {
        path: path.to_owned(),
    })?;
    write_atomic(path, &rgb, width, height)
}

/// Draws the panels into an RGB8 buffer (`width * height * 3` bytes, row-major).
pub fn render_rgb(width: u32, height: u32, panels: &[Panel]) -> Result<Vec<u8>, Error> {
    if panels.is_empty() {
        return Err(Error::NoPanels);
    }
    let n = panels.len();
    let bad_size = || Error::InvalidSize {
        width,
        height,
        panels: n,
    };
    if !(80..=MAX_SIDE).contains(&width) || height > MAX_SIDE || (height as usize) < 80 * n {
        return Err(bad_size());
    }
    register_font()?;
    // Check every panel before drawing anything, so a bad panel never yields half a picture.
    let prepared = panels
        .iter()
        .map(prepare_panel)
        .collect::<Result<Vec<_>, _>>()?;

    let mut buf = vec![255u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let areas = root.split_evenly((n, 1));
        for (area, panel) in areas.iter().zip(&prepared) {
            draw_panel(area, panel)?;
        }
        root.present().map_err(draw_err)?;
    }
    Ok(buf)
}

fn draw_err<E: std::fmt::Display>(e: E) -> Error {
    Error::Draw(e.to_string())
}

fn register_font() -> Result<(), Error> {
    // Register once per process; plotters keeps fonts in a global table.
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok { Ok(()) } else { Err(Error::Font) }
}

/// A series with its drawable points (axis space) and their labels (`Mark::Labelled` only).
type PreparedSeries<'a> = (&'a Series, Vec<(f64, f64)>, Vec<&'a str>);

/// A panel with its points filtered and mapped to axis space (log10 on log axes).
struct PreparedPanel<'a> {
    panel: &'a Panel,
    series: Vec<PreparedSeries<'a>>,
    x: Range<f64>,
    y: Range<f64>,
}

fn prepare_panel(panel: &Panel) -> Result<PreparedPanel<'_>, Error> {
    let map = |v: f64, log: bool| -> Option<f64> {
        if !v.is_finite() {
            None
        } else if log {
            (v > 0.0).then(|| v.log10())
        } else {
            Some(v)
        }
    };
    let mut skipped = 0;
    let mut series = Vec::with_capacity(panel.series.len());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for s in &panel.series {
        if let Mark::Labelled(labels) = &s.mark
            && labels.len() != s.points.len()
        {
            return Err(Error::LabelCount {
                series: s.label.clone(),
                points: s.points.len(),
                labels: labels.len(),
            });
        }
        let mut pts = Vec::with_capacity(s.points.len());
        let mut lbl = Vec::new();
        for (i, &(x, y)) in s.points.iter().enumerate() {
            match (map(x, panel.log_x), map(y, panel.log_y)) {
                (Some(x), Some(y)) => {
                    pts.push((x, y));
                    x0 = x0.min(x);
                    x1 = x1.max(x);
                    y0 = y0.min(y);
                    y1 = y1.max(y);
                    if let Mark::Labelled(labels) = &s.mark {
                        lbl.push(labels[i].as_str());
                    }
                }
                _ => skipped += 1,
            }
        }
        series.push((s, pts, lbl));
    }
    if series.iter().all(|(_, p, _)| p.is_empty()) {
        return Err(Error::NoData {
            panel: panel.title.clone(),
            skipped,
        });
    }
    let labelled = panel
        .series
        .iter()
        .any(|s| matches!(s.mark, Mark::Labelled(_)));
    let mut x = padded(x0, x1, panel.log_x);
    if labelled {
        // Room for the text right of the rightmost points.
        x.end += 0.2 * (x.end - x.start);
    }
    Ok(PreparedPanel {
        panel,
        series,
        x,
        y: padded(y0, y1, panel.log_y),
    })
}

/// Widens `[lo, hi]` by 5 % each side (half a decade on log axes when it is a single value).
fn padded(lo: f64, hi: f64, log: bool) -> Range<f64> {
    let span = hi - lo;
    if span <= f64::EPSILON * hi.abs().max(1.0) {
        let d = if log { 0.5 } else { lo.abs().max(1.0) * 0.1 };
        return (lo - d)..(hi + d);
    }
    (lo - 0.05 * span)..(hi + 0.05 * span)
}

fn tick_label(v: f64, log: bool) -> String {
    if log {
        // Whole decades as `1e-4`; ticks between decades (short ranges) with two digits.
        let p = 10f64.powf(v);
        if (v - v.round()).abs() < 1e-6 {
            format!("{p:.0e}")
        } else {
            format!("{p:.1e}")
        }
    } else if v != 0.0 && (v.abs() >= 1e5 || v.abs() < 1e-2) {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    }
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    p: &PreparedPanel<'_>,
) -> Result<(), Error> {
    let font = |size: u32| (FONT_FAMILY, size).into_font();
    let log_x = p.panel.log_x;
    let log_y = p.panel.log_y;
    let x_fmt = move |v: &f64| tick_label(*v, log_x);
    let y_fmt = move |v: &f64| tick_label(*v, log_y);
    let axis_name = |name: &str, log: bool| {
        if log {
            format!("{name} (log scale)")
        } else {
            name.to_owned()
        }
    };

    // The legend gets a column of its own at the right, so it never hides data.
    let has_legend = p
        .series
        .iter()
        .any(|(s, pts, _)| !s.label.is_empty() && !pts.is_empty());
    let (w, _) = area.dim_in_pixel();
    let legend_w = if has_legend {
        LEGEND_WIDTH.min(w / 3)
    } else {
        0
    };
    let (plot_area, legend_area) = area.split_horizontally(w - legend_w);
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(&p.panel.title, font(20))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(72)
        .build_cartesian_2d(p.x.clone(), p.y.clone())
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_desc(axis_name(&p.panel.x_label, log_x))
        .y_desc(axis_name(&p.panel.y_label, log_y))
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style(font(13))
        .axis_desc_style(font(15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(draw_err)?;

    let mut entries: Vec<(&str, RGBColor)> = Vec::new();
    let mut colour_index = 0;
    for (s, pts, labels) in &p.series {
        if pts.is_empty() {
            continue;
        }
        let colour = match s.mark {
            Mark::Front => RGBColor(200, 30, 30),
            _ => {
                let c = Palette99::pick(colour_index).to_rgba();
                colour_index += 1;
                RGBColor(c.0, c.1, c.2)
            }
        };
        let line = matches!(s.mark, Mark::Line | Mark::LineAndPoints | Mark::Front);
        let dots = matches!(
            s.mark,
            Mark::Points | Mark::LineAndPoints | Mark::Labelled(_)
        );
        let width = if s.mark == Mark::Front { 3 } else { 2 };
        if !s.label.is_empty() {
            entries.push((s.label.as_str(), colour));
        }
        if line {
            chart
                .draw_series(LineSeries::new(
                    pts.iter().copied(),
                    colour.stroke_width(width),
                ))
                .map_err(draw_err)?;
        }
        if dots {
            chart
                .draw_series(pts.iter().map(|&pt| Circle::new(pt, 4, colour.filled())))
                .map_err(draw_err)?;
        }
        if s.mark == Mark::Front {
            chart
                .draw_series(
                    pts.iter()
                        .map(|&pt| Circle::new(pt, 8, colour.stroke_width(2))),
                )
                .map_err(draw_err)?;
        }
        if let Mark::Labelled(_) = s.mark {
            let style = font(12).color(&BLACK);
            chart
                .draw_series(pts.iter().zip(labels).map(|(&pt, l)| {
                    EmptyElement::at(pt) + Text::new(l.to_string(), (7, -6), style.clone())
                }))
                .map_err(draw_err)?;
        }
    }
    for (k, (label, colour)) in entries.iter().enumerate() {
        let y = 48 + 20 * k as i32;
        let colour = *colour;
        legend_area
            .draw(&PathElement::new([(6, y), (26, y)], colour.stroke_width(3)))
            .map_err(draw_err)?;
        legend_area
            .draw(&Text::new(
                label.to_string(),
                (32, y - 7),
                font(13).color(&BLACK),
            ))
            .map_err(draw_err)?;
    }
    Ok(())
}

fn write_atomic(path: &Path, rgb: &[u8], width: u32, height: u32) -> Result<(), Error> {
    raypack::output::write_rgb8_png_atomically(path, rgb, width, height).map_err(|reason| {
        Error::Output {
            path: path.to_owned(),
            reason,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("raypack-plot-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("temp dir");
        d
    }

    fn panel(log_x: bool, log_y: bool, series: Vec<Series>) -> Panel {
        Panel {
            title: "test".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            log_x,
            log_y,
            series,
        }
    }

    /// Counts pixels that are not the white background.
    fn ink(img: &image::RgbImage) -> usize {
        img.pixels().filter(|p| p.0 != [255, 255, 255]).count()
    }

    #[test]
    fn writes_a_png_with_ink_of_the_requested_size() {
        let dir = tmp_dir("basic");
        let path = dir.join("chart.png");
        let panels = [
            panel(
                false,
                false,
                vec![
                    Series::new("a", vec![(0.0, 1.0), (1.0, 3.0), (2.0, 2.0)], Mark::Line),
                    Series::new("b", vec![(0.5, 1.5), (1.5, 2.5)], Mark::Points),
                ],
            ),
            panel(
                true,
                true,
                vec![
                    Series::new("c", vec![(1e-6, 10.0), (1e-3, 100.0)], Mark::LineAndPoints),
                    Series::new("front", vec![(1e-6, 10.0)], Mark::Front),
                    Series::new(
                        "",
                        vec![(1e-3, 100.0)],
                        Mark::Labelled(vec!["label".into()]),
                    ),
                ],
            ),
        ];
        write_png(&path, 400, 500, &panels).expect("write");
        let img = image::open(&path).expect("read back").to_rgb8();
        assert_eq!(img.dimensions(), (400, 500));
        let n = ink(&img);
        assert!(n > 2_000, "only {n} non-background pixels");
        // Both halves are drawn.
        let top = img
            .enumerate_pixels()
            .filter(|(_, y, p)| *y < 250 && p.0 != [255; 3])
            .count();
        assert!(top > 500 && n - top > 500, "top {top}, bottom {}", n - top);
        // No temporary file is left beside the output.
        let leftovers: Vec<_> = std::fs::read_dir(&dir)
            .expect("list")
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(leftovers.is_empty(), "{leftovers:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn skips_non_finite_and_non_positive_log_points() {
        let p = panel(
            false,
            true,
            vec![Series::new(
                "s",
                vec![
                    (f64::NAN, 1.0),
                    (1.0, f64::INFINITY),
                    (2.0, 0.0),
                    (3.0, -1.0),
                    (4.0, 10.0),
                    (5.0, 100.0),
                ],
                Mark::Points,
            )],
        );
        let prepared = prepare_panel(&p).expect("two points remain");
        assert_eq!(prepared.series[0].1, vec![(4.0, 1.0), (5.0, 2.0)]);
        // The skipped points do not stretch the axes.
        assert!(
            prepared.x.start > 3.0 && prepared.x.end < 6.0,
            "{:?}",
            prepared.x
        );
        render_rgb(300, 200, &[p]).expect("renders");
    }

    #[test]
    fn empty_or_unplottable_data_is_an_error() {
        assert!(matches!(render_rgb(300, 200, &[]), Err(Error::NoPanels)));
        let empty = panel(false, false, vec![Series::new("s", vec![], Mark::Line)]);
        assert!(matches!(
            render_rgb(300, 200, &[empty]),
            Err(Error::NoData { .. })
        ));
        let all_zero_on_log = panel(
            true,
            false,
            vec![Series::new(
                "s",
                vec![(0.0, 1.0), (-1.0, 2.0)],
                Mark::Points,
            )],
        );
        match render_rgb(300, 200, &[all_zero_on_log]) {
            Err(Error::NoData { skipped, .. }) => assert_eq!(skipped, 2),
            other => panic!("expected NoData, got {other:?}"),
        }
        let bad_labels = panel(
            false,
            false,
            vec![Series::new("s", vec![(0.0, 1.0)], Mark::Labelled(vec![]))],
        );
        assert!(matches!(
            render_rgb(300, 200, &[bad_labels]),
            Err(Error::LabelCount { .. })
        ));
        let ok = panel(
            false,
            false,
            vec![Series::new("s", vec![(0.0, 1.0)], Mark::Points)],
        );
        assert!(matches!(
            render_rgb(0, 200, std::slice::from_ref(&ok)),
            Err(Error::InvalidSize { .. })
        ));
        assert!(matches!(
            render_rgb(300, 100, &[ok.clone(), ok]),
            Err(Error::InvalidSize { .. })
        ));
    }

    #[test]
    fn io_errors_and_input_files_are_refused() {
        let ok = panel(
            false,
            false,
            vec![Series::new("s", vec![(0.0, 1.0)], Mark::Points)],
        );
        let missing = std::env::temp_dir().join("raypack-no-such-dir-xyz/a.png");
        assert!(matches!(
            write_png(&missing, 300, 200, std::slice::from_ref(&ok)),
            Err(Error::Output { .. })
        ));
        let dir = tmp_dir("input");
        let input = dir.join("scene.obj");
        std::fs::write(&input, "v 0 0 0\n").expect("write input");
        let r = write_png_except(&input, 300, 200, &[ok], std::slice::from_ref(&input));
        assert!(matches!(r, Err(Error::OutputIsInput { .. })), "{r:?}");
        assert_eq!(std::fs::read_to_string(&input).expect("read"), "v 0 0 0\n");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
