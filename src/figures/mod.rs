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

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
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
    Io { path: PathBuf, source: std::io::Error },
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
pub const MARKERS: [Marker; 5] = [Marker::Circle, Marker::Square, Marker::Triangle, Marker::Diamond, Marker::Cross];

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
        Style { color, draw: Draw::Line, width: 2 }
    }
    pub fn dashed(color: Rgb) -> Style {
        Style { color, draw: Draw::Dashed, width: 2 }
    }
    pub fn points(color: Rgb, marker: Marker) -> Style {
        Style { color, draw: Draw::Points(marker), width: 2 }
    }
    pub fn line_points(color: Rgb, marker: Marker) -> Style {
        Style { color, draw: Draw::LinePoints(marker), width: 2 }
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
        Series { name: name.into(), points, style }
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
pub fn sample_curve(f: impl Fn(f64) -> f64, x0: f64, x1: f64, n: usize, log: bool) -> Vec<(f64, f64)> {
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
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String>;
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
    let (tmp_png, tmp_svg) = (with_suffix(stem, &format!("{tag}.png")), with_suffix(stem, &format!("{tag}.svg")));
    let size = fig.size();
    let result = (|| -> Result<()> {
        {
            let root = BitMapBackend::new(&tmp_png, size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| FigureError::Render(e.to_string()))?;
            fig.draw(&root).map_err(FigureError::Render)?;
            root.present().map_err(|e| FigureError::Render(format!("{}: {e}", tmp_png.display())))?;
        }
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| FigureError::Render(e.to_string()))?;
            fig.draw(&root).map_err(FigureError::Render)?;
            root.present().map_err(|e| FigureError::Render(e.to_string()))?;
        }
        std::fs::write(&tmp_svg, text).map_err(|source| FigureError::Io { path: tmp_svg.clone(), source })?;
        std::fs::rename(&tmp_png, &png).map_err(|source| FigureError::Io { path: png.clone(), source })?;
        if let Err(source) = std::fs::rename(&tmp_svg, &svg) {
            // keep the pair consistent: no PNG without its SVG
            let _ = std::fs::remove_file(&png);
            return Err(FigureError::Io { path: svg.clone(), source });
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

/// Data range of the finite (and, for log, positive) values with 5 % padding.
fn range(values: impl Iterator<Item = f64>, log: bool) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return None;
    }
    if log {
        let (l, h) = (lo.log10(), hi.log10());
        let pad = if h > l { 0.05 * (h - l) } else { 0.5 };
        Some((10f64.powf(l - pad), 10f64.powf(h + pad)))
    } else {
        let span = hi - lo;
        let pad = if span > 0.0 { 0.05 * span } else if lo != 0.0 { 0.1 * lo.abs() } else { 1.0 };
        Some((lo - pad, hi + pad))
    }
}

fn shape(style: &Style) -> ShapeStyle {
    style.color.c().stroke_width(style.width)
}

/// A marker element at `c` (data or pixel coordinates), radius `s` px.
fn marker<'a, DB: DrawingBackend + 'a, C: Clone + 'a>(c: C, m: Marker, s: i32, color: RGBColor) -> DynElement<'a, DB, C> {
    let fill = color.filled();
    match m {
        Marker::Circle => (EmptyElement::at(c) + Circle::new((0, 0), s, fill)).into_dyn(),
        Marker::Square => (EmptyElement::at(c) + Rectangle::new([(-s, -s), (s, s)], fill)).into_dyn(),
        Marker::Triangle => (EmptyElement::at(c) + TriangleMarker::new((0, 0), s + 1, fill)).into_dyn(),
        Marker::Diamond => {
            let t = s + 1;
            (EmptyElement::at(c) + Polygon::new(vec![(0, -t), (t, 0), (0, t), (-t, 0)], fill)).into_dyn()
        }
        Marker::Cross => (EmptyElement::at(c) + Cross::new((0, 0), s, color.stroke_width(2))).into_dyn(),
    }
}

/// Legend sample for a style at pixel (x, y).
fn legend_elem<'a, DB: DrawingBackend + 'a>(x: i32, y: i32, style: Style) -> DynElement<'a, DB, (i32, i32)> {
    let st = shape(&style);
    match style.draw {
        Draw::Line => (EmptyElement::at((x, y)) + PathElement::new(vec![(0, 0), (24, 0)], st)).into_dyn(),
        Draw::Dashed => (EmptyElement::at((x, y))
            + PathElement::new(vec![(0, 0), (8, 0)], st)
            + PathElement::new(vec![(16, 0), (24, 0)], st))
        .into_dyn(),
        Draw::Points(m) => marker((x + 12, y), m, 5, style.color.c()),
        Draw::LinePoints(m) => (EmptyElement::at((x, y))
            + PathElement::new(vec![(0, 0), (24, 0)], st)
            + marker((12, 0), m, 5, style.color.c()))
        .into_dyn(),
    }
}

/// Draws one series with `$method` (draw_series or draw_secondary_series).
macro_rules! draw_one {
    ($chart:expr, $method:ident, $s:expr, $ok:expr) => {{
        let s: &Series = $s;
        let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| $ok(*p)).collect();
        let st = shape(&s.style);
        let style = s.style;
        let anno = match s.style.draw {
            Draw::Line => $chart.$method(LineSeries::new(pts, st)).map_err(rerr)?,
            Draw::Dashed => $chart.$method(DashedLineSeries::new(pts, 10, 6, st)).map_err(rerr)?,
            Draw::Points(m) => $chart
                .$method(pts.iter().map(|&p| marker(p, m, 4, style.color.c())))
                .map_err(rerr)?,
            Draw::LinePoints(m) => {
                $chart.$method(LineSeries::new(pts.clone(), st)).map_err(rerr)?;
                $chart
                    .$method(pts.iter().map(|&p| marker(p, m, 4, style.color.c())))
                    .map_err(rerr)?
            }
        };
        if !s.name.is_empty() {
            anno.label(s.name.clone()).legend(move |(x, y)| legend_elem(x, y, style));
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
    legend_pos: SeriesLabelPosition,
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
            legend_pos: SeriesLabelPosition::UpperRight,
        }
    }

    fn ranges(&self) -> Result<((f64, f64), (f64, f64), Option<(f64, f64)>)> {
        let all_x = self
            .series
            .iter()
            .chain(self.secondary.iter().flat_map(|s| s.series.iter()))
            .flat_map(|s| s.points.iter().map(|p| p.0))
            .chain(self.lines.iter().filter(|l| l.vertical).map(|l| l.at));
        let xr = range(all_x, self.log.x).ok_or_else(|| FigureError::NoData(format!("x values of '{}'", self.title)))?;
        let ys = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .chain(self.lines.iter().filter(|l| !l.vertical).map(|l| l.at));
        let yr = range(ys, self.log.y).ok_or_else(|| FigureError::NoData(format!("y values of '{}'", self.title)))?;
        let y2 = match &self.secondary {
            None => None,
            Some(s) => Some(
                range(s.series.iter().flat_map(|s| s.points.iter().map(|p| p.1)), false)
                    .ok_or_else(|| FigureError::NoData(format!("secondary y values of '{}'", self.title)))?,
            ),
        };
        Ok((xr, yr, y2))
    }

    fn draw_with<DB, X, Y>(&self, root: &DrawingArea<DB, Shift>, xs: X, ys: Y) -> std::result::Result<(), String>
    where
        DB: DrawingBackend,
        X: AsRangedCoord<Value = f64>,
        Y: AsRangedCoord<Value = f64>,
        X::CoordDescType: ValueFormatter<f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let ((x0, x1), (y0, y1), y2) = self.ranges().map_err(rerr)?;
        let (lx, ly) = (self.log.x, self.log.y);
        let ok = move |p: (f64, f64)| {
            p.0.is_finite() && p.1.is_finite() && (!lx || p.0 > 0.0) && (!ly || p.1 > 0.0)
        };
        let mut builder = ChartBuilder::on(root);
        builder
            .caption(&self.title, (FONT, 30))
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(90);
        if self.secondary.is_some() {
            builder.right_y_label_area_size(90);
        }
        let mut chart = builder.build_cartesian_2d(xs, ys).map_err(rerr)?;
        let fx = |v: &f64| fmt_num(*v);
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .axis_desc_style((FONT, 22))
            .label_style((FONT, 17))
            .x_label_formatter(&fx)
            .y_label_formatter(&fx)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(rerr)?;
        for l in &self.lines {
            let pts = if l.vertical { vec![(l.at, y0), (l.at, y1)] } else { vec![(x0, l.at), (x1, l.at)] };
            let s = Series::new(l.name.clone(), pts, l.style);
            draw_one!(chart, draw_series, &s, |_p: (f64, f64)| true);
        }
        for s in &self.series {
            draw_one!(chart, draw_series, s, ok);
        }
        for (x, y, t) in &self.notes {
            if ok((*x, *y)) {
                chart
                    .draw_series(std::iter::once(Text::new(t.clone(), (*x, *y), (FONT, 16).into_font())))
                    .map_err(rerr)?;
            }
        }
        let legend = |chart: &mut ChartContext<'_, DB, _>| -> std::result::Result<(), String> {
            chart
                .configure_series_labels()
                .position(self.legend_pos.clone())
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((FONT, 17))
                .draw()
                .map_err(rerr)
        };
        match (&self.secondary, y2) {
            (Some(sec), Some((a, b))) => {
                let mut dual = chart.set_secondary_coord(x0..x1, a..b);
                dual.configure_secondary_axes()
                    .y_desc(&sec.label)
                    .axis_desc_style((FONT, 22))
                    .label_style((FONT, 17))
                    .y_label_formatter(&fx)
                    .draw()
                    .map_err(rerr)?;
                let ok2 = |p: (f64, f64)| p.0.is_finite() && p.1.is_finite();
                for s in &sec.series {
                    draw_one!(dual, draw_secondary_series, s, ok2);
                }
                legend(&mut dual)?;
            }
            _ => legend(&mut chart)?,
        }
        Ok(())
    }
}

impl Figure for XyChart {
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        let ((x0, x1), (y0, y1), _) = self.ranges().map_err(rerr)?;
        match (self.log.x, self.log.y) {
            (false, false) => self.draw_with(root, x0..x1, y0..y1),
            (true, false) => self.draw_with(root, (x0..x1).log_scale(), y0..y1),
            (false, true) => self.draw_with(root, x0..x1, (y0..y1).log_scale()),
            (true, true) => self.draw_with(root, (x0..x1).log_scale(), (y0..y1).log_scale()),
        }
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
    let mut c = XyChart::new(title, x_label, y_label, series.to_vec());
    c.secondary = secondary.cloned();
    c.legend_pos = SeriesLabelPosition::UpperLeft;
    c.ranges()?;
    render(path_stem, &c)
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
pub fn root_finding(path_stem: &Path, title: &str, x_label: &str, y_label: &str, search: &RootSearch) -> Result<Rendered> {
    let mut series = vec![Series::new("f(G_f) samples", search.samples.clone(), Style::line_points(PALETTE[0], Marker::Circle))];
    if !search.iterates.is_empty() {
        series.push(Series::new("iterates", search.iterates.clone(), Style::points(PALETTE[2], Marker::Triangle)));
    }
    if let Some(r) = search.root {
        series.push(Series::new(
            format!("root G_f = {}", fmt_num(r)),
            vec![(r, 0.0)],
            Style::points(Rgb::RED, Marker::Diamond),
        ));
    }
    let mut c = XyChart::new(title, x_label, y_label, series);
    c.lines.push(RefLine { vertical: false, at: 0.0, name: String::new(), style: Style { width: 1, ..Style::line(Rgb::GREY) } });
    if let Some((a, b)) = search.bracket {
        let st = Style::dashed(PALETTE[1]);
        c.lines.push(RefLine { vertical: true, at: a, name: format!("bracket [{}, {}]", fmt_num(a), fmt_num(b)), style: st });
        c.lines.push(RefLine { vertical: true, at: b, name: String::new(), style: st });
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
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        // title drawn by hand so the plot area has exactly the planned size
        let (title_area, body) = root.split_vertically(FIELD_TITLE_H);
        let centre = TextStyle::from((FONT, 26).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
        title_area
            .draw(&Text::new(self.title.clone(), ((self.size.0 / 2) as i32, 12), centre))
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
            .draw_series(std::iter::once(Rectangle::new([(0.0, 0.0), (w, h)], BLACK.stroke_width(2))))
            .map_err(rerr)?;
        let half = 0.5 * self.seg * 1e3;
        let counts = [BreakMode::Shear, BreakMode::Tension].map(|m| self.marks.iter().filter(|b| b.mode == m).count());
        // shear (black) first, tension (red) on top
        for (mode, color) in [(BreakMode::Shear, BLACK), (BreakMode::Tension, Rgb::RED.c())] {
            let sel = self.marks.iter().filter(|b| b.mode == mode && b.x.is_finite() && b.y.is_finite());
            let segs: Vec<_> = sel.clone().filter_map(|b| b.normal.map(|n| (b, n))).collect();
            chart
                .draw_series(segs.iter().map(|(b, n)| {
                    let (cx, cy) = (b.x * 1e3, b.y * 1e3);
                    let nn = n[0].hypot(n[1]).max(f64::MIN_POSITIVE);
                    let (tx, ty) = (-n[1] / nn * half, n[0] / nn * half);
                    PathElement::new(vec![(cx - tx, cy - ty), (cx + tx, cy + ty)], color.stroke_width(2))
                }))
                .map_err(rerr)?;
            chart
                .draw_series(sel.filter(|b| b.normal.is_none()).map(|b| Circle::new((b.x * 1e3, b.y * 1e3), 2, color.filled())))
                .map_err(rerr)?;
        }
        // legend in the right strip
        let y0 = 80;
        for (k, (name, color, n)) in [("shear", BLACK, counts[0]), ("tension", Rgb::RED.c(), counts[1])].into_iter().enumerate() {
            let y = y0 + 34 * k as i32;
            legend_area
                .draw(&PathElement::new(vec![(10, y), (40, y)], color.stroke_width(3)))
                .map_err(rerr)?;
            legend_area
                .draw(&Text::new(format!("{name} ({n})"), (50, y - 9), (FONT, 19).into_font()))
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
        return Err(FigureError::Invalid(format!("specimen size {width} × {height}")));
    }
    if !(segment_length.is_finite() && segment_length >= 0.0) {
        return Err(FigureError::Invalid(format!("segment length {segment_length}")));
    }
    // plot area ≤ 820 × 820 px with the specimen's aspect ratio; around it
    // the title (50), labels (80 left, 60 bottom) and 20 px margins
    let scale = 820.0 / width.max(height);
    let (pw, ph) = ((width * scale).round().max(100.0) as u32, (height * scale).round().max(100.0) as u32);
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
