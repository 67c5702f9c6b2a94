//! Paper figures rendered to files with plotters: every function writes
//! `STEM.png` (bitmap) and `STEM.svg` from plain data and returns both paths.
//!
//! * [`line_chart`]: curves against one x axis, optional second y axis
//!   (paper fig. 5: axial stress and fracture degree vs axial strain).
//! * [`scatter_with_fit`]: points grouped by case plus fitted curves, optional
//!   log axes (figs. 2–4: L_p vs N_c with a·N_c^−b, α vs N_c).
//! * [`fracture_field`]: broken bonds at their contact points, shear black,
//!   tension red, specimen outline, aspect ratio preserved (fig. 6).
//! * [`root_finding`]: f(G_f) samples, bracket, iterates and root (section 4).
//!
//! Both files are rendered to temporaries in the target directory and renamed
//! only when both succeeded, so a failed render leaves nothing half-written.
//! Text uses the bundled DejaVu Sans (no system fonts needed). Non-finite
//! points (and non-positive ones on a log axis) are skipped.

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

mod legend;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::fracture::BreakMode;

/// Errors of figure rendering.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// Nothing finite to draw (or nothing positive on a log axis).
    #[error("no data to plot: {0}")]
    NoData(String),
    /// Invalid figure geometry or parameters.
    #[error("invalid figure input: {0}")]
    Invalid(String),
    /// plotters failed (font, backend, encoder).
    #[error("rendering failed: {0}")]
    Render(String),
    /// Writing or renaming the output failed.
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

pub type Result<T> = std::result::Result<T, FigureError>;

/// The two files written by a figure function.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rendered {
    pub png: PathBuf,
    pub svg: PathBuf,
}

/// An sRGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    pub const BLACK: Rgb = Rgb(0, 0, 0);
    pub const RED: Rgb = Rgb(214, 39, 40);
    pub const GREY: Rgb = Rgb(128, 128, 128);
    fn c(self) -> RGBColor {
        RGBColor(self.0, self.1, self.2)
    }
}

/// Colour-blind-friendly categorical palette (Okabe–Ito, black last).
pub const PALETTE: [Rgb; 8] = [
    Rgb(0, 114, 178),
    Rgb(213, 94, 0),
    Rgb(0, 158, 115),
    Rgb(204, 121, 167),
    Rgb(230, 159, 0),
    Rgb(86, 180, 233),
    Rgb(240, 228, 66),
    Rgb(0, 0, 0),
];

/// Point marker shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    Circle,
    Square,
    Triangle,
    Diamond,
    Cross,
}

/// Markers in the order used for groups.
pub const MARKERS: [Marker; 5] = [
    Marker::Circle,
    Marker::Square,
    Marker::Triangle,
    Marker::Diamond,
    Marker::Cross,
];

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Draw {
    /// Solid polyline.
    Line,
    /// Dashed polyline.
    Dashed,
    /// Markers only.
    Points(Marker),
    /// Polyline with markers.
    LinePoints(Marker),
}

/// Colour, drawing kind and stroke width (px) of a series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Style {
    pub color: Rgb,
    pub draw: Draw,
    pub width: u32,
}

impl Style {
    pub fn line(color: Rgb) -> Style {
        Style {
            color,
            draw: Draw::Line,
            width: 2,
        }
    }
    pub fn dashed(color: Rgb) -> Style {
        Style {
            color,
            draw: Draw::Dashed,
            width: 2,
        }
    }
    pub fn points(color: Rgb, marker: Marker) -> Style {
        Style {
            color,
            draw: Draw::Points(marker),
            width: 2,
        }
    }
    pub fn line_points(color: Rgb, marker: Marker) -> Style {
        Style {
            color,
            draw: Draw::LinePoints(marker),
            width: 2,
        }
    }
}

/// A named set of (x, y) points, drawn with `style`; the name is the
/// legend entry (empty: no legend entry).
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
}

impl Series {
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>, style: Style) -> Series {
        Series {
            name: name.into(),
            points,
            style,
        }
    }
}

/// A second y axis on the right for [`line_chart`].
#[derive(Debug, Clone, PartialEq)]
pub struct SecondaryAxis {
    /// Axis label with unit.
    pub label: String,
    pub series: Vec<Series>,
}

/// Which axes of [`scatter_with_fit`] are logarithmic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LogAxes {
    pub x: bool,
    pub y: bool,
}

/// `n` points of y = f(x) on [x0, x1], spaced logarithmically when `log`
/// (for fitted curves such as a·N_c^−b).
pub fn sample_curve(
    f: impl Fn(f64) -> f64,
    x0: f64,
    x1: f64,
    n: usize,
    log: bool,
) -> Vec<(f64, f64)> {
    let n = n.max(2);
    (0..n)
        .map(|k| {
            let t = k as f64 / (n - 1) as f64;
            let x = if log && x0 > 0.0 && x1 > 0.0 {
                (x0.ln() + t * (x1.ln() - x0.ln())).exp()
            } else {
                x0 + t * (x1 - x0)
            };
            (x, f(x))
        })
        .collect()
}

/// One broken bond for [`fracture_field`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BreakMark {
    /// Contact point (m).
    pub x: f64,
    pub y: f64,
    /// Bond normal n; the crack is drawn as a segment along the tangent
    /// (perpendicular to n). `None`: a dot.
    pub normal: Option<[f64; 2]>,
    pub mode: BreakMode,
}

/// The G_f root search of section 4 for [`root_finding`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RootSearch {
    /// Sampled (G_f, f(G_f)).
    pub samples: Vec<(f64, f64)>,
    /// Sign-change bracket [a, b].
    pub bracket: Option<(f64, f64)>,
    /// Root-finder iterates (G_f, f) in order.
    pub iterates: Vec<(f64, f64)>,
    /// The accepted root G_f.
    pub root: Option<f64>,
}

// ---------------------------------------------------------------- output

fn register_fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../data/fonts/DejaVuSans.ttf");
        // a bundled, known-good font: failure here is a build defect
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

const FONT: &str = "sans-serif";

fn with_suffix(stem: &Path, suffix: &str) -> PathBuf {
    let mut s: OsString = stem.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// A figure that can draw itself on any plotters backend.
trait Figure {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> std::result::Result<(), String>;
}

fn rerr<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Renders `fig` to temporaries next to `STEM`, then renames both into place.
fn render<F: Figure>(stem: &Path, fig: &F) -> Result<Rendered> {
    register_fonts();
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let tag = format!(".tmp-{}-{n}", std::process::id());
    let (png, svg) = (with_suffix(stem, ".png"), with_suffix(stem, ".svg"));
    // the bitmap encoder picks the format from the extension: keep ".png" last
    let (tmp_png, tmp_svg) = (
        with_suffix(stem, &format!("{tag}.png")),
        with_suffix(stem, &format!("{tag}.svg")),
    );
    let size = fig.size();
    let result = (|| -> Result<()> {
        {
            let root = BitMapBackend::new(&tmp_png, size).into_drawing_area();
            root.fill(&WHITE)
                .map_err(|e| FigureError::Render(e.to_string()))?;
            fig.draw(&root).map_err(FigureError::Render)?;
            root.present()
                .map_err(|e| FigureError::Render(format!("{}: {e}", tmp_png.display())))?;
        }
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
            root.fill(&WHITE)
                .map_err(|e| FigureError::Render(e.to_string()))?;
            fig.draw(&root).map_err(FigureError::Render)?;
            root.present()
                .map_err(|e| FigureError::Render(e.to_string()))?;
        }
        std::fs::write(&tmp_svg, text).map_err(|source| FigureError::Io {
            path: tmp_svg.clone(),
            source,
        })?;
        std::fs::rename(&tmp_png, &png).map_err(|source| FigureError::Io {
            path: png.clone(),
            source,
        })?;
        if let Err(source) = std::fs::rename(&tmp_svg, &svg) {
            // keep the pair consistent: no PNG without its SVG
            let _ = std::fs::remove_file(&png);
            return Err(FigureError::Io {
                path: svg.clone(),
                source,
            });
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp_png);
        let _ = std::fs::remove_file(&tmp_svg);
    }
    result.map(|()| Rendered { png, svg })
}

// ---------------------------------------------------------------- helpers

/// Tick label: up to 6 significant decimals, scientific outside [1e-3, 1e5).
fn fmt_num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return "0".into();
    }
    let a = v.abs();
    let trim = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.3e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        format!("{}e{e}", trim(m.to_string()))
    } else {
        trim(format!("{v:.6}"))
    }
}

/// Range of the finite values with 5 % padding (plot space).
fn padded(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return None;
    }
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.05 * span
    } else if lo != 0.0 {
        0.1 * lo.abs()
    } else {
        1.0
    };
    Some((lo - pad, hi + pad))
}

/// A linear plot-space axis with precomputed major and minor ticks.
#[derive(Debug, Clone)]
struct TickAxis {
    lo: f64,
    hi: f64,
    major: Vec<f64>,
    minor: Vec<f64>,
}

impl Ranged for TickAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;
    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        if self.hi == self.lo {
            return (limit.0 + limit.1) / 2;
        }
        let t = (v - self.lo) / (self.hi - self.lo);
        let px = limit.0 as f64 + t * (limit.1 - limit.0) as f64;
        px.round()
            .clamp(i32::MIN as f64 / 2.0, i32::MAX as f64 / 2.0) as i32
    }
    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.minor.clone()
        } else {
            self.major.clone()
        }
    }
}

/// Major ticks k·step, step ∈ {1, 2, 2.5, 5} × 10^m giving about 6 ticks,
/// and minor ticks at step/5 (step/4 for 2).
fn lin_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let raw = (hi - lo) / 6.0;
    if !(raw.is_finite() && raw > 0.0) {
        return (vec![lo], vec![]);
    }
    let mag = 10f64.powf(raw.log10().floor());
    let (mut step, mut div) = (10.0 * mag, 5.0);
    for (m, d) in [(1.0, 5.0), (2.0, 4.0), (2.5, 5.0), (5.0, 5.0)] {
        if m * mag >= raw {
            (step, div) = (m * mag, d);
            break;
        }
    }
    let at = |h: f64| -> Vec<f64> {
        let (k0, k1) = ((lo / h).ceil() as i64, (hi / h).floor() as i64);
        (k0..=k1).map(|k| k as f64 * h).collect()
    };
    (at(step), at(step / div))
}

/// Ticks of a log10 axis in plot space [lo, hi]: linear ticks under one
/// decade, 1-2-5 up to three decades, decades beyond (thinned past eight).
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let d = hi - lo;
    if !(d.is_finite() && d > 0.0) {
        return (vec![lo], vec![]);
    }
    if d < 1.0 {
        let (a, b) = lin_ticks(10f64.powf(lo), 10f64.powf(hi));
        return (
            a.into_iter().map(f64::log10).collect(),
            b.into_iter().map(f64::log10).collect(),
        );
    }
    let pick = |ms: &[f64], every: i64| -> Vec<f64> {
        let mut v = Vec::new();
        for k in (lo.floor() as i64)..=(hi.ceil() as i64) {
            if k.rem_euclid(every) != 0 {
                continue;
            }
            for &m in ms {
                let t = m.log10() + k as f64;
                if t >= lo && t <= hi {
                    v.push(t);
                }
            }
        }
        v
    };
    let all: Vec<f64> = (1..10).map(|m| m as f64).collect();
    if d <= 3.0 {
        (pick(&[1.0, 2.0, 5.0], 1), pick(&all, 1))
    } else if d <= 8.0 {
        (pick(&[1.0], 1), pick(&all, 1))
    } else {
        (pick(&[1.0], (d / 8.0).ceil() as i64), vec![])
    }
}

fn shape(style: &Style) -> ShapeStyle {
    style.color.c().stroke_width(style.width)
}

/// Draws markers of kind `$m` at `$pts` with `$method`; evaluates to the
/// series annotation. (Concrete element types per arm: plotters' dynamic
/// elements need a `'static` backend, which the bitmap backend is not.)
macro_rules! draw_markers {
    ($chart:expr, $method:ident, $pts:expr, $m:expr, $color:expr) => {{
        let fill = $color.filled();
        let pts: &[(f64, f64)] = $pts;
        match $m {
            Marker::Circle => $chart.$method(pts.iter().map(|&p| Circle::new(p, 4, fill))),
            Marker::Square => $chart.$method(
                pts.iter()
                    .map(|&p| EmptyElement::at(p) + Rectangle::new([(-4, -4), (4, 4)], fill)),
            ),
            Marker::Triangle => {
                $chart.$method(pts.iter().map(|&p| TriangleMarker::new(p, 5, fill)))
            }
            Marker::Diamond => $chart.$method(pts.iter().map(|&p| {
                EmptyElement::at(p) + Polygon::new(vec![(0, -5), (5, 0), (0, 5), (-5, 0)], fill)
            })),
            Marker::Cross => $chart.$method(
                pts.iter()
                    .map(|&p| Cross::new(p, 4, $color.stroke_width(2))),
            ),
        }
        .map_err(rerr)?
    }};
}

/// Attaches the legend sample of `$style` to the annotation `$anno`.
macro_rules! set_legend {
    ($anno:expr, $style:expr) => {{
        let style: Style = $style;
        let st = shape(&style);
        let fill = style.color.c().filled();
        let color = style.color.c();
        let anno = $anno;
        let (m, line) = match style.draw {
            Draw::Line => (None, true),
            Draw::Dashed => (None, false),
            Draw::Points(m) => (Some(m), false),
            Draw::LinePoints(m) => (Some(m), true),
        };
        let path: Vec<(i32, i32)> = if line {
            vec![(0, 0), (24, 0)]
        } else {
            vec![(0, 0), (8, 0)]
        };
        let dash: Vec<(i32, i32)> = if matches!(style.draw, Draw::Dashed) {
            vec![(16, 0), (24, 0)]
        } else {
            vec![(0, 0)]
        };
        let base = move |x: i32, y: i32| {
            EmptyElement::at((x, y))
                + PathElement::new(
                    if m.is_some() && !line {
                        vec![(12, 0)]
                    } else {
                        path.clone()
                    },
                    st,
                )
                + PathElement::new(
                    if m.is_some() {
                        vec![(12, 0)]
                    } else {
                        dash.clone()
                    },
                    st,
                )
        };
        match m {
            None => {
                anno.legend(move |(x, y)| base(x, y));
            }
            Some(Marker::Circle) => {
                anno.legend(move |(x, y)| base(x, y) + Circle::new((12, 0), 5, fill));
            }
            Some(Marker::Square) => {
                anno.legend(move |(x, y)| base(x, y) + Rectangle::new([(8, -4), (16, 4)], fill));
            }
            Some(Marker::Triangle) => {
                anno.legend(move |(x, y)| base(x, y) + TriangleMarker::new((12, 0), 6, fill));
            }
            Some(Marker::Diamond) => {
                anno.legend(move |(x, y)| {
                    base(x, y) + Polygon::new(vec![(12, -6), (18, 0), (12, 6), (6, 0)], fill)
                });
            }
            Some(Marker::Cross) => {
                anno.legend(move |(x, y)| {
                    base(x, y) + Cross::new((12, 0), 5, color.stroke_width(2))
                });
            }
        }
    }};
}

/// Draws one series with `$method` (draw_series or draw_secondary_series),
/// skipping points that fail `$ok`.
macro_rules! draw_one {
    ($chart:expr, $method:ident, $s:expr, $ok:expr) => {{
        let s: &Series = $s;
        let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| $ok(*p)).collect();
        let st = shape(&s.style);
        let color = s.style.color.c();
        let anno = match s.style.draw {
            Draw::Line => $chart.$method(LineSeries::new(pts, st)).map_err(rerr)?,
            Draw::Dashed => $chart
                .$method(DashedLineSeries::new(pts, 10, 6, st))
                .map_err(rerr)?,
            Draw::Points(m) => draw_markers!($chart, $method, &pts, m, color),
            Draw::LinePoints(m) => {
                $chart
                    .$method(LineSeries::new(pts.clone(), st))
                    .map_err(rerr)?;
                draw_markers!($chart, $method, &pts, m, color)
            }
        };
        if !s.name.is_empty() {
            set_legend!(anno.label(s.name.clone()), s.style);
        }
    }};
}

/// Vertical or horizontal reference line across the plot.
#[derive(Debug, Clone)]
struct RefLine {
    vertical: bool,
    at: f64,
    name: String,
    style: Style,
}

/// Plot-space ranges: x, y and the secondary y.
type Ranges = ((f64, f64), (f64, f64), Option<(f64, f64)>);

/// Internal description of an x–y chart.
struct XyChart {
    size: (u32, u32),
    title: String,
    x_label: String,
    y_label: String,
    series: Vec<Series>,
    secondary: Option<SecondaryAxis>,
    log: LogAxes,
    lines: Vec<RefLine>,
    /// (x, y, text) labels in data coordinates.
    notes: Vec<(f64, f64, String)>,
}

impl XyChart {
    fn new(title: &str, x_label: &str, y_label: &str, series: Vec<Series>) -> XyChart {
        XyChart {
            size: (1000, 750),
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series,
            secondary: None,
            log: LogAxes::default(),
            lines: Vec::new(),
            notes: Vec::new(),
        }
    }

    /// Data point → plot space (log10 on log axes); `None` if not drawable.
    fn to_plot(&self, p: (f64, f64)) -> Option<(f64, f64)> {
        let f = |v: f64, log: bool| {
            if !v.is_finite() || (log && v <= 0.0) {
                None
            } else if log {
                Some(v.log10())
            } else {
                Some(v)
            }
        };
        Some((f(p.0, self.log.x)?, f(p.1, self.log.y)?))
    }

    /// The series mapped to plot space, undrawable points dropped.
    fn plot_series(&self, s: &Series) -> Series {
        Series {
            points: s.points.iter().filter_map(|&p| self.to_plot(p)).collect(),
            ..s.clone()
        }
    }

    /// Plot-space ranges (x, y, secondary y).
    fn ranges(&self) -> Result<Ranges> {
        let prim: Vec<Series> = self.series.iter().map(|s| self.plot_series(s)).collect();
        let sec: Vec<(f64, f64)> = self
            .secondary
            .iter()
            .flat_map(|a| a.series.iter())
            .flat_map(|s| s.points.iter().copied())
            .filter(|p| p.1.is_finite() && p.0.is_finite())
            .filter_map(|p| Some((self.to_plot((p.0, 1.0))?.0, p.1)))
            .collect();
        let line = |l: &RefLine, vertical: bool| {
            let log = if vertical { self.log.x } else { self.log.y };
            (l.vertical == vertical && l.at.is_finite() && (!log || l.at > 0.0)).then(|| {
                if log {
                    l.at.log10()
                } else {
                    l.at
                }
            })
        };
        let xs = prim
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0))
            .chain(sec.iter().map(|p| p.0));
        let xs = xs.chain(self.lines.iter().filter_map(|l| line(l, true)));
        let xr = padded(xs)
            .ok_or_else(|| FigureError::NoData(format!("x values of '{}'", self.title)))?;
        let ys = prim.iter().flat_map(|s| s.points.iter().map(|p| p.1));
        let ys = ys.chain(self.lines.iter().filter_map(|l| line(l, false)));
        let yr = padded(ys)
            .ok_or_else(|| FigureError::NoData(format!("y values of '{}'", self.title)))?;
        let y2 = match &self.secondary {
            None => None,
            Some(_) => Some(padded(sec.iter().map(|p| p.1)).ok_or_else(|| {
                FigureError::NoData(format!("secondary y values of '{}'", self.title))
            })?),
        };
        Ok((xr, yr, y2))
    }
}

impl XyChart {
    /// The plot corner where the legend box hides the fewest drawn samples.
    fn legend_corner(
        &self,
        xr: (f64, f64),
        yr: (f64, f64),
        y2: Option<(f64, f64)>,
    ) -> SeriesLabelPosition {
        let mut samples = Vec::new();
        let mut add = |s: &Series, (a, b): (f64, f64)| {
            let unit: Vec<(f64, f64)> = s
                .points
                .iter()
                .map(|p| ((p.0 - xr.0) / (xr.1 - xr.0), (p.1 - a) / (b - a)))
                .collect();
            match s.style.draw {
                Draw::Points(_) => samples.extend(unit),
                _ => samples.extend(legend::along_lines(&unit, 40)),
            }
        };
        for s in &self.series {
            add(&self.plot_series(s), yr);
        }
        for l in &self.lines {
            let at = if l.vertical { (l.at, 1.0) } else { (1.0, l.at) };
            if let Some(p) = self.to_plot(at) {
                let pts = if l.vertical {
                    vec![(p.0, yr.0), (p.0, yr.1)]
                } else {
                    vec![(xr.0, p.1), (xr.1, p.1)]
                };
                add(&Series::new("", pts, l.style), yr);
            }
        }
        let mut names: Vec<&str> = self.series.iter().map(|s| s.name.as_str()).collect();
        names.extend(self.lines.iter().map(|l| l.name.as_str()));
        if let (Some(sec), Some(r2)) = (&self.secondary, y2) {
            for s in &sec.series {
                add(&self.plot_secondary_series(s), r2);
                names.push(s.name.as_str());
            }
        }
        names.retain(|n| !n.is_empty());
        let longest = names.iter().map(|n| n.chars().count()).max().unwrap_or(0);
        // the legend's size at label font 17 against the plot area's
        let (pw, ph) = (self.size.0 as f64 - 150.0, self.size.1 as f64 - 160.0);
        let w = (longest as f64 * 9.5 + 45.0) / pw;
        let h = (names.len() as f64 * 21.5 + 12.0) / ph;
        legend::least_covered_corner(&samples, w.min(1.0), h.min(1.0))
    }
}

/// An axis from `lo` to `hi` (in plot coordinates: log10 of the value on a
/// log axis) with its major and minor ticks.
fn tick_axis(lo: f64, hi: f64, log: bool) -> TickAxis {
    let (major, minor) = if log {
        log_ticks(lo, hi)
    } else {
        lin_ticks(lo, hi)
    };
    TickAxis {
        lo,
        hi,
        major,
        minor,
    }
}

/// The tick label of a plot coordinate: the value itself, 10^v on a log axis.
fn tick_label(log: bool) -> impl Fn(&f64) -> String {
    move |v: &f64| {
        if log {
            fmt_num(10f64.powf(*v))
        } else {
            fmt_num(*v)
        }
    }
}

impl XyChart {
    /// A series of the secondary axis in plot coordinates: x mapped like the
    /// primary axis, y linear, non-finite y dropped.
    fn plot_secondary_series(&self, s: &Series) -> Series {
        Series {
            points: s
                .points
                .iter()
                .filter(|p| p.1.is_finite())
                .filter_map(|&p| Some((self.to_plot((p.0, 1.0))?.0, p.1)))
                .collect(),
            ..s.clone()
        }
    }
}

impl Figure for XyChart {
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> std::result::Result<(), String> {
        let ((x0, x1), (y0, y1), y2) = self.ranges().map_err(rerr)?;
        let axis = tick_axis;
        let (lx, ly) = (self.log.x, self.log.y);
        let (fx, fy) = (tick_label(lx), tick_label(ly));
        let f2 = tick_label(false);
        let mut builder = ChartBuilder::on(root);
        builder
            .caption(&self.title, (FONT, 30))
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(90);
        if self.secondary.is_some() {
            builder.right_y_label_area_size(90);
        }
        let chart = builder
            .build_cartesian_2d(axis(x0, x1, lx), axis(y0, y1, ly))
            .map_err(rerr)?;
        let all = |_p: (f64, f64)| true;
        let pos = self.legend_corner((x0, x1), (y0, y1), y2);
        // primary mesh, reference lines, series and notes (after the secondary
        // coordinate is attached, so the right label area belongs to it)
        macro_rules! primary {
            ($chart:expr) => {{
                $chart
                    .configure_mesh()
                    .x_desc(&self.x_label)
                    .y_desc(&self.y_label)
                    .axis_desc_style((FONT, 22))
                    .label_style((FONT, 17))
                    .x_label_formatter(&fx)
                    .y_label_formatter(&fy)
                    .light_line_style(RGBColor(235, 235, 235))
                    .draw()
                    .map_err(rerr)?;
                for l in &self.lines {
                    let at = if l.vertical { (l.at, 1.0) } else { (1.0, l.at) };
                    let Some(p) = self.to_plot(at) else { continue };
                    let pts = if l.vertical {
                        vec![(p.0, y0), (p.0, y1)]
                    } else {
                        vec![(x0, p.1), (x1, p.1)]
                    };
                    let s = Series::new(l.name.clone(), pts, l.style);
                    draw_one!($chart, draw_series, &s, all);
                }
                for s in &self.series {
                    draw_one!($chart, draw_series, &self.plot_series(s), all);
                }
                for (x, y, t) in &self.notes {
                    if let Some(p) = self.to_plot((*x, *y)) {
                        $chart
                            .draw_series(std::iter::once(Text::new(
                                t.clone(),
                                p,
                                (FONT, 16).into_font(),
                            )))
                            .map_err(rerr)?;
                    }
                }
            }};
        }
        macro_rules! legend {
            ($chart:expr) => {
                $chart
                    .configure_series_labels()
                    .position(pos.clone())
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .label_font((FONT, 17))
                    .draw()
                    .map_err(rerr)?
            };
        }
        match (&self.secondary, y2) {
            (Some(sec), Some((a, b))) => {
                let mut dual = chart.set_secondary_coord(axis(x0, x1, lx), axis(a, b, false));
                primary!(dual);
                dual.configure_secondary_axes()
                    .y_desc(&sec.label)
                    .axis_desc_style((FONT, 22))
                    .label_style((FONT, 17))
                    .y_label_formatter(&f2)
                    .draw()
                    .map_err(rerr)?;
                for s in &sec.series {
                    let s = self.plot_secondary_series(s);
                    draw_one!(dual, draw_secondary_series, &s, all);
                }
                legend!(dual);
            }
            _ => {
                let mut chart = chart;
                primary!(chart);
                legend!(chart);
            }
        }
        Ok(())
    }
}

// ---------------------------------------------------------------- public figures

/// Curves y(x) against one x axis (paper fig. 5), with an optional second y
/// axis on the right (e.g. fracture degree D beside axial stress σ).
pub fn line_chart(
    path_stem: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    secondary: Option<&SecondaryAxis>,
) -> Result<Rendered> {
    let c = line_chart_spec(title, x_label, y_label, series, secondary);
    c.ranges()?;
    render(path_stem, &c)
}

/// The chart [`line_chart`] draws (its legend in the least covered corner).
fn line_chart_spec(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    secondary: Option<&SecondaryAxis>,
) -> XyChart {
    let mut c = XyChart::new(title, x_label, y_label, series.to_vec());
    c.secondary = secondary.cloned();
    c
}

/// Points grouped by case (one [`Series`] per group, distinct colours and
/// markers) plus fitted curves (e.g. y = a N_c^−b sampled with
/// [`sample_curve`]), with optional log axes (paper figs. 2–4).
pub fn scatter_with_fit(
    path_stem: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    groups: &[Series],
    fits: &[Series],
    log: LogAxes,
) -> Result<Rendered> {
    let mut all = groups.to_vec();
    all.extend_from_slice(fits);
    let mut c = XyChart::new(title, x_label, y_label, all);
    c.log = log;
    c.ranges()?;
    render(path_stem, &c)
}

/// The root search f(G_f) = A_1 − A_f(G_f) = 0 (section 4): samples, the
/// sign-change bracket, numbered iterates and the root.
pub fn root_finding(
    path_stem: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    search: &RootSearch,
) -> Result<Rendered> {
    let mut series = vec![Series::new(
        "f(G_f) samples",
        search.samples.clone(),
        Style::line_points(PALETTE[0], Marker::Circle),
    )];
    if !search.iterates.is_empty() {
        series.push(Series::new(
            "iterates",
            search.iterates.clone(),
            Style::points(PALETTE[2], Marker::Triangle),
        ));
    }
    if let Some(r) = search.root {
        series.push(Series::new(
            format!("root G_f = {}", fmt_num(r)),
            vec![(r, 0.0)],
            Style::points(Rgb::RED, Marker::Diamond),
        ));
    }
    let mut c = XyChart::new(title, x_label, y_label, series);
    c.lines.push(RefLine {
        vertical: false,
        at: 0.0,
        name: String::new(),
        style: Style {
            width: 1,
            ..Style::line(Rgb::GREY)
        },
    });
    if let Some((a, b)) = search.bracket {
        let st = Style::dashed(PALETTE[1]);
        c.lines.push(RefLine {
            vertical: true,
            at: a,
            name: format!("bracket [{}, {}]", fmt_num(a), fmt_num(b)),
            style: st,
        });
        c.lines.push(RefLine {
            vertical: true,
            at: b,
            name: String::new(),
            style: st,
        });
    }
    for (k, &(x, y)) in search.iterates.iter().enumerate() {
        c.notes.push((x, y, format!(" {}", k + 1)));
    }
    c.ranges()?;
    render(path_stem, &c)
}

/// Fracture field figure (paper fig. 6).
struct FieldFigure<'m> {
    title: String,
    width: f64,
    height: f64,
    marks: &'m [BreakMark],
    seg: f64,
    size: (u32, u32),
}

const FIELD_LEGEND_W: u32 = 230;
const FIELD_TITLE_H: u32 = 50;

impl Figure for FieldFigure<'_> {
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> std::result::Result<(), String> {
        // title drawn by hand so the plot area has exactly the planned size
        let (title_area, body) = root.split_vertically(FIELD_TITLE_H);
        let centre = TextStyle::from((FONT, 26).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
        title_area
            .draw(&Text::new(
                self.title.clone(),
                ((self.size.0 / 2) as i32, 12),
                centre,
            ))
            .map_err(rerr)?;
        let (chart_area, legend_area) = body.split_horizontally(self.size.0 - FIELD_LEGEND_W);
        let (w, h) = (self.width * 1e3, self.height * 1e3); // mm
        let mut chart = ChartBuilder::on(&chart_area)
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..w, 0.0..h)
            .map_err(rerr)?;
        let fx = |v: &f64| fmt_num(*v);
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x (mm)")
            .y_desc("y (mm)")
            .axis_desc_style((FONT, 20))
            .label_style((FONT, 16))
            .x_label_formatter(&fx)
            .y_label_formatter(&fx)
            .draw()
            .map_err(rerr)?;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(0.0, 0.0), (w, h)],
                BLACK.stroke_width(2),
            )))
            .map_err(rerr)?;
        let half = 0.5 * self.seg * 1e3;
        let counts = [BreakMode::Shear, BreakMode::Tension]
            .map(|m| self.marks.iter().filter(|b| b.mode == m).count());
        // shear (black) first, tension (red) on top
        for (mode, color) in [
            (BreakMode::Shear, BLACK),
            (BreakMode::Tension, Rgb::RED.c()),
        ] {
            let sel = self
                .marks
                .iter()
                .filter(|b| b.mode == mode && b.x.is_finite() && b.y.is_finite());
            let segs: Vec<_> = sel
                .clone()
                .filter_map(|b| b.normal.map(|n| (b, n)))
                .collect();
            chart
                .draw_series(segs.iter().map(|(b, n)| {
                    let (cx, cy) = (b.x * 1e3, b.y * 1e3);
                    let nn = n[0].hypot(n[1]).max(f64::MIN_POSITIVE);
                    let (tx, ty) = (-n[1] / nn * half, n[0] / nn * half);
                    PathElement::new(
                        vec![(cx - tx, cy - ty), (cx + tx, cy + ty)],
                        color.stroke_width(2),
                    )
                }))
                .map_err(rerr)?;
            chart
                .draw_series(
                    sel.filter(|b| b.normal.is_none())
                        .map(|b| Circle::new((b.x * 1e3, b.y * 1e3), 2, color.filled())),
                )
                .map_err(rerr)?;
        }
        // legend in the right strip
        let y0 = 80;
        for (k, (name, color, n)) in [
            ("shear", BLACK, counts[0]),
            ("tension", Rgb::RED.c(), counts[1]),
        ]
        .into_iter()
        .enumerate()
        {
            let y = y0 + 34 * k as i32;
            legend_area
                .draw(&PathElement::new(
                    vec![(10, y), (40, y)],
                    color.stroke_width(3),
                ))
                .map_err(rerr)?;
            legend_area
                .draw(&Text::new(
                    format!("{name} ({n})"),
                    (50, y - 9),
                    (FONT, 19).into_font(),
                ))
                .map_err(rerr)?;
        }
        legend_area
            .draw(&Text::new(
                format!("{} broken bonds", self.marks.len()),
                (10, y0 + 80),
                (FONT, 17).into_font(),
            ))
            .map_err(rerr)?;
        legend_area
            .draw(&Text::new(
                format!("specimen {} × {} mm", fmt_num(w), fmt_num(h)),
                (10, y0 + 106),
                (FONT, 17).into_font(),
            ))
            .map_err(rerr)?;
        Ok(())
    }
}

/// Broken bonds at their contact points in the specimen [0, width] ×
/// [0, height] (m, drawn in mm): a segment of length `segment_length` (m,
/// e.g. the mean particle diameter) perpendicular to the bond normal, or a
/// dot without a normal; shear black, tension red (paper fig. 6). The plot
/// keeps the specimen's aspect ratio; the legend sits in a strip on the right.
pub fn fracture_field(
    path_stem: &Path,
    title: &str,
    width: f64,
    height: f64,
    marks: &[BreakMark],
    segment_length: f64,
) -> Result<Rendered> {
    if !(width.is_finite() && height.is_finite() && width > 0.0 && height > 0.0) {
        return Err(FigureError::Invalid(format!(
            "specimen size {width} × {height}"
        )));
    }
    if !(segment_length.is_finite() && segment_length >= 0.0) {
        return Err(FigureError::Invalid(format!(
            "segment length {segment_length}"
        )));
    }
    // plot area ≤ 820 × 820 px with the specimen's aspect ratio; around it
    // the title (50), labels (80 left, 60 bottom) and 20 px margins
    let scale = 820.0 / width.max(height);
    let (pw, ph) = (
        (width * scale).round().max(100.0) as u32,
        (height * scale).round().max(100.0) as u32,
    );
    let size = (pw + 80 + 40 + FIELD_LEGEND_W, ph + 60 + 40 + FIELD_TITLE_H);
    let fig = FieldFigure {
        title: title.into(),
        width,
        height,
        marks,
        seg: segment_length,
        size,
    };
    render(path_stem, &fig)
}

#[cfg(test)]
mod tests;
