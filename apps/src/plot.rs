//! Figures as SVG and PNG: points with vertical error bars, lines for theory
//! curves, linear or logarithmic axes, and a legend beside the plot.
//!
//! Text is drawn with DejaVu Sans embedded in the program (registered with
//! plotters' `ab_glyph` font table), so the PNG renders the same on a machine
//! without system fonts.
//!
//! ```no_run
//! use shearcell_app::plot::{Figure, Series, save};
//! let fig = Figure {
//!     title: "p_yy* against nu".into(),
//!     x_label: "nu".into(),
//!     y_label: "p_yy*".into(),
//!     log_x: false,
//!     log_y: true,
//!     series: vec![Series {
//!         label: "e = 0.8".into(),
//!         points: vec![(0.1, 1.2, 0.05), (0.3, 0.64, 0.01)],
//!         line: false,
//!     }],
//! };
//! save(&fig, std::path::Path::new("out/fig")).unwrap(); // out/fig.svg, out/fig.png
//! ```

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::prelude::*;
use std::ops::Range;
use std::path::Path;
use std::sync::OnceLock;

/// One set of points (or one curve) with its legend label.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// `(x, y, y_err)`; `y_err = 0` draws no error bar. Non-finite points, and
    /// points at or below zero on a logarithmic axis, are left out.
    pub points: Vec<(f64, f64, f64)>,
    /// Join the points with a line and draw no markers (theory curves).
    ///
    /// Point series and line series take colours from the same palette, each in
    /// their own order: the k-th line series has the colour of the k-th point
    /// series (draw a fit or a theory curve with the data it belongs to). Point
    /// series cycle through four marker shapes.
    pub line: bool,
}

/// A figure: axes, their labels and the series drawn on them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Figure {
    /// Title above the plot.
    pub title: String,
    /// Label of the horizontal axis.
    pub x_label: String,
    /// Label of the vertical axis.
    pub y_label: String,
    /// Logarithmic horizontal axis.
    pub log_x: bool,
    /// Logarithmic vertical axis.
    pub log_y: bool,
    /// What is drawn, in legend order.
    pub series: Vec<Series>,
}

/// Image size in pixels (the SVG uses the same size).
const SIZE: (u32, u32) = (1100, 650);
/// Width of the legend column at the right.
const LEGEND_WIDTH: u32 = 310;
/// The font family name the embedded font is registered under.
const FONT: &str = "sans-serif";

/// Colours for successive series (Tableau 10, then darker variants).
const PALETTE: [RGBColor; 12] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 0),
    RGBColor(0, 80, 60),
];

/// Write `stem.svg` and `stem.png` (the folder is created if needed; the
/// extensions are appended, so a stem may contain dots).
pub fn save(fig: &Figure, stem: &Path) -> Result<()> {
    register_embedded_font()?;
    if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    // Appended, not `with_extension`: a stem may hold dots ("fig1-e0.8").
    let with = |ext: &str| {
        let mut name = stem.as_os_str().to_owned();
        name.push(ext);
        std::path::PathBuf::from(name)
    };
    let (svg, png) = (with(".svg"), with(".png"));
    render(&SVGBackend::new(&svg, SIZE).into_drawing_area(), fig)
        .with_context(|| format!("drawing {}", svg.display()))?;
    render(&BitMapBackend::new(&png, SIZE).into_drawing_area(), fig)
        .with_context(|| format!("drawing {}", png.display()))?;
    Ok(())
}

fn register_embedded_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
    });
    ok.then_some(())
        .ok_or_else(|| anyhow!("the embedded DejaVu Sans font could not be loaded"))
}

/// Turn a plotters error (generic over the backend) into an anyhow error.
fn drawing<T, E: std::fmt::Display>(r: std::result::Result<T, E>) -> Result<T> {
    r.map_err(|e| anyhow!("{e}"))
}

/// One axis: linear, or logarithmic by plotting `log10(v)` on a linear
/// scale with ticks at 1, 2, 5 times powers of ten labelled by their value.
#[derive(Clone, Debug)]
struct Axis {
    log: bool,
    /// Range in plotted (transformed) units.
    range: Range<f64>,
    /// Tick positions in plotted units.
    ticks: Vec<f64>,
}

impl Axis {
    /// The axis that shows every value of `values` (with a margin).
    fn covering(log: bool, values: impl Iterator<Item = f64>) -> Self {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
            let t = if log { v.log10() } else { v };
            lo = lo.min(t);
            hi = hi.max(t);
        }
        if lo > hi {
            (lo, hi) = (0.0, 1.0);
        }
        // One value: a tenth of it either side (half a decade on a log
        // axis, one unit about zero).
        let pad = match (hi > lo, log) {
            (true, _) => 0.05 * (hi - lo),
            (false, true) => 0.5,
            (false, false) if lo == 0.0 => 1.0,
            (false, false) => 0.1 * lo.abs(),
        };
        let range = lo - pad..hi + pad;
        let ticks = if log {
            log_ticks(&range)
        } else {
            linear_ticks(&range)
        };
        Self { log, range, ticks }
    }

    /// A data value in plotted units.
    fn to(&self, v: f64) -> f64 {
        if self.log { v.log10() } else { v }
    }

    /// The label of a tick at plotted position `t`.
    fn label(&self, t: f64) -> String {
        tick_label(if self.log { 10f64.powf(t) } else { t })
    }
}

/// Plotted units map linearly to pixels; the mesh lines sit at the ticks.
impl Ranged for Axis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let f = (v - self.range.start) / (self.range.end - self.range.start);
        limit.0 + (f * f64::from(limit.1 - limit.0)).round() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> Range<f64> {
        self.range.clone()
    }
}

/// About 5-10 ticks at multiples of 1, 2 or 5 times a power of ten.
fn linear_ticks(r: &Range<f64>) -> Vec<f64> {
    let raw = (r.end - r.start) / 8.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (r.start / step).ceil() as i64;
    let last = (r.end / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// Ticks at 1, 2 and 5 times powers of ten inside `r` (in log10 units); every
/// digit when that gives too few, powers of ten alone when too many.
fn log_ticks(r: &Range<f64>) -> Vec<f64> {
    let decades = r.start.floor() as i32..=r.end.ceil() as i32;
    let with = |mantissas: &[f64]| -> Vec<f64> {
        decades
            .clone()
            .flat_map(|d| mantissas.iter().map(move |m| d as f64 + m.log10()))
            .filter(|t| r.contains(t))
            .collect()
    };
    let ticks = with(&[1.0, 2.0, 5.0]);
    if ticks.len() < 3 {
        with(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
    } else if ticks.len() > 12 {
        with(&[1.0])
    } else {
        ticks
    }
}

/// A short label: plain decimals between 0.001 and 100000, else `1e-4` style.
fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a < 1e-12 {
        "0".into()
    } else if (1e-3..1e5).contains(&a) {
        let s = format!("{v:.6}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    } else {
        format!("{v:.0e}")
    }
}

/// Whether a point can be drawn on these axes.
fn drawable(fig: &Figure, &(x, y, e): &(f64, f64, f64)) -> bool {
    x.is_finite()
        && y.is_finite()
        && e.is_finite()
        && (!fig.log_x || x > 0.0)
        && (!fig.log_y || y > 0.0)
}

/// The points of a series that can be drawn.
fn drawable_points<'a>(
    fig: &'a Figure,
    s: &'a Series,
) -> impl Iterator<Item = (f64, f64, f64)> + 'a {
    s.points.iter().copied().filter(|p| drawable(fig, p))
}

/// Each series' rank among the series of its kind (points or lines): it picks
/// the colour (and, for points, the marker), so the k-th line has the colour of
/// the k-th set of points.
fn ranks(fig: &Figure) -> Vec<usize> {
    let (mut points, mut lines) = (0, 0);
    fig.series
        .iter()
        .map(|s| {
            let counter = if s.line { &mut lines } else { &mut points };
            *counter += 1;
            *counter - 1
        })
        .collect()
}

fn color(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

/// Draw marker `shape` (cycled by series) at `at` on any drawing area.
fn marker<DB: DrawingBackend, CT: plotters::coord::CoordTranslate>(
    area: &DrawingArea<DB, CT>,
    at: CT::From,
    shape: usize,
    style: ShapeStyle,
) -> Result<()> {
    const R: i32 = 5;
    let centre = EmptyElement::at(at);
    match shape % 4 {
        0 => drawing(area.draw(&(centre + Circle::new((0, 0), R, style.filled())))),
        1 => drawing(area.draw(&(centre + TriangleMarker::new((0, 0), R + 1, style.filled())))),
        2 => drawing(area.draw(&(centre + Rectangle::new([(-R, -R), (R, R)], style.filled())))),
        _ => drawing(area.draw(&(centre + Cross::new((0, 0), R, style.stroke_width(2))))),
    }
}

/// Draw the figure on `root`: the plot at the left, the legend at the right.
fn render<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> Result<()> {
    drawing(root.fill(&WHITE))?;
    let all = || fig.series.iter().flat_map(|s| drawable_points(fig, s));
    let x = Axis::covering(fig.log_x, all().map(|p| p.0));
    let y = Axis::covering(
        fig.log_y,
        all().flat_map(|(_, y, e)| [y - e.abs(), y, y + e.abs()]),
    );
    let (plot_area, legend_area) = root.split_horizontally(SIZE.0 - LEGEND_WIDTH);
    let mut chart = drawing(
        ChartBuilder::on(&plot_area)
            .caption(&fig.title, (FONT, 24))
            .margin(15)
            .x_label_area_size(55)
            .y_label_area_size(80)
            .build_cartesian_2d(x.clone(), y.clone()),
    )?;
    let (x_label, y_label) = (|t: &f64| x.label(*t), |t: &f64| y.label(*t));
    drawing(
        chart
            .configure_mesh()
            .x_desc(fig.x_label.as_str())
            .y_desc(fig.y_label.as_str())
            .x_label_formatter(&x_label)
            .y_label_formatter(&y_label)
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 18))
            .bold_line_style(RGBColor(225, 225, 225))
            .draw(),
    )?;
    let area = chart.plotting_area();
    for (s, k) in fig.series.iter().zip(ranks(fig)) {
        let style = ShapeStyle::from(color(k));
        if s.line {
            let path: Vec<(f64, f64)> = drawable_points(fig, s)
                .map(|(px, py, _)| (x.to(px), y.to(py)))
                .collect();
            drawing(area.draw(&PathElement::new(path, style.stroke_width(2))))?;
            continue;
        }
        for (px, py, e) in drawable_points(fig, s) {
            let at = (x.to(px), y.to(py));
            if e > 0.0 {
                // On a log axis a bar reaching zero or below is cut at the point.
                let low = if fig.log_y && py - e <= 0.0 {
                    py
                } else {
                    py - e
                };
                let bar = ErrorBar::new_vertical(
                    at.0,
                    y.to(low),
                    at.1,
                    y.to(py + e),
                    style.stroke_width(1),
                    8,
                );
                drawing(area.draw(&bar))?;
            }
            marker(area, at, k, style)?;
        }
    }
    legend(&legend_area, fig)?;
    drawing(root.present())
}

/// Each series' marker or line sample and its label, top to bottom.
fn legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, fig: &Figure) -> Result<()> {
    let text = TextStyle::from((FONT, 15)).color(&BLACK);
    let row = 22;
    for (n, (s, k)) in fig.series.iter().zip(ranks(fig)).enumerate() {
        let y = 60 + row * n as i32;
        let style = ShapeStyle::from(color(k));
        if s.line {
            drawing(area.draw(&PathElement::new(
                vec![(5, y), (35, y)],
                style.stroke_width(2),
            )))?;
        } else {
            marker(area, (20, y), k, style)?;
        }
        drawing(area.draw_text(&s.label, &text, (45, y - 8)))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure(log: bool) -> Figure {
        Figure {
            title: "test".into(),
            x_label: "x".into(),
            y_label: "y axis label".into(),
            log_x: log,
            log_y: log,
            series: vec![
                Series {
                    label: "points with a long label".into(),
                    points: vec![(1.0, 2.0, 0.5), (2.0, 3.0, 0.0), (f64::NAN, 1.0, 0.0)],
                    line: false,
                },
                Series {
                    label: "curve".into(),
                    points: vec![(0.0, 1.0, 0.0), (1.0, 4.0, 0.0), (3.0, 9.0, 0.0)],
                    line: true,
                },
            ],
        }
    }

    #[test]
    fn axes_cover_error_bars_and_skip_bad_points() {
        let fig = figure(false);
        let all = || fig.series.iter().flat_map(|s| drawable_points(&fig, s));
        let y = Axis::covering(false, all().flat_map(|(_, y, e)| [y - e, y + e]));
        assert!(y.range.start < 1.0 && y.range.end > 9.0, "{:?}", y.range);
        assert!(y.ticks.len() >= 4 && y.ticks.iter().all(|t| y.range.contains(t)));
        assert_eq!(y.label(2.0), "2");
        let x = Axis::covering(true, [0.0, 1.0, 3.0, f64::NAN].into_iter());
        assert!(
            x.range.start < 0.0 && x.range.end > 3f64.log10(),
            "{:?}",
            x.range
        );
        assert_eq!(x.label(2f64.log10()), "2");
        // One value: a tenth of it either side, ticks inside.
        let one = Axis::covering(false, [0.3, 0.3].into_iter());
        assert!((one.range.start - 0.27).abs() < 1e-12 && (one.range.end - 0.33).abs() < 1e-12);
        assert!(!one.ticks.is_empty() && one.ticks.iter().all(|t| one.range.contains(t)));
    }

    #[test]
    fn tick_labels_and_log_ticks() {
        assert_eq!(tick_label(0.025), "0.025");
        assert_eq!(tick_label(1e-4), "1e-4");
        assert_eq!(tick_label(2e6), "2e6");
        // Within one decade, every digit; over many decades, powers of ten.
        assert_eq!(log_ticks(&(0.1..0.9)).len(), 6);
        assert!(log_ticks(&(-6.0..6.0)).len() <= 13);
    }

    #[test]
    fn writes_svg_and_png_with_linear_and_log_axes() {
        let dir = std::env::temp_dir().join(format!("shearcell-plot-{}", std::process::id()));
        for log in [false, true] {
            // A dot in the stem stays part of the name.
            let stem = dir.join(format!("fig-{log}-e0.8"));
            save(&figure(log), &stem).expect("save");
            for ext in ["svg", "png"] {
                let path = dir.join(format!("fig-{log}-e0.8.{ext}"));
                let len = std::fs::metadata(path).expect(ext).len();
                assert!(len > 1000, "{ext}: {len} bytes");
            }
        }
        let svg = std::fs::read_to_string(dir.join("fig-false-e0.8.svg")).expect("svg");
        assert!(svg.contains("points") && svg.contains("curve"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
