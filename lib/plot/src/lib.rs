//! # nlos-plot: figures a person would rather look at than read
//!
//! Plots are written as PNG or SVG (the extension decides) through plotters, with the DejaVu Sans
//! font compiled in (no system font library needed). Every figure is written to a temporary file
//! beside the target and renamed, so a plot is complete or absent.
//!
//! **Architecture invariant:** this crate draws what it is given; it computes nothing that a table
//! does not already hold.
#![deny(missing_docs)]

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// A plotting error naming the file.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct PlotError {
    /// the file
    pub path: String,
    /// what went wrong
    pub message: String,
}

fn err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// line with round markers
    LineMarkers,
    /// thin line (fits)
    Thin,
    /// markers only
    Markers,
}

/// One series of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// legend text (empty: not in the legend)
    pub name: String,
    /// x values
    pub x: Vec<f64>,
    /// y values
    pub y: Vec<f64>,
    /// optional error band (low, high) per point, drawn as vertical bars
    pub band: Option<(Vec<f64>, Vec<f64>)>,
    /// drawing style
    pub style: Style,
    /// palette index (series with the same index share a colour)
    pub color: usize,
}

/// (min, max) of the finite values (infinite bounds when there are none).
fn finite_range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, x| {
            (a.0.min(x), a.1.max(x))
        })
}

/// Colour of a palette index.
pub fn color(i: usize) -> RGBColor {
    const P: [RGBColor; 16] = [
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
        RGBColor(0, 0, 128),
        RGBColor(0, 0, 0),
        RGBColor(128, 0, 0),
        RGBColor(0, 128, 128),
        RGBColor(255, 187, 0),
        RGBColor(102, 51, 153),
    ];
    P[i % P.len()]
}

fn temp_path(target: &Path) -> PathBuf {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = target
        .extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_default();
    target.with_file_name(format!(".{name}.tmp-{}.{ext}", std::process::id()))
}

/// A figure that can draw itself on any plotters backend.
pub trait Figure {
    /// Draw on the root area.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static;
}

fn unsupported(path: &Path) -> PlotError {
    err(
        path,
        "unsupported plot type (the extension must be .png or .svg)",
    )
}

/// Whether [`save`] can write `path` (a .png or .svg extension): for tools that check their plot
/// paths before they compute.
pub fn check_type(path: &Path) -> Result<(), PlotError> {
    let ext = path.extension().and_then(|e| e.to_str());
    match ext.map(|e| e.to_ascii_lowercase()).as_deref() {
        Some("png") | Some("svg") => Ok(()),
        _ => Err(unsupported(path)),
    }
}

/// Write a figure to a PNG or SVG file chosen by extension, atomically.
pub fn save(path: &Path, size: (u32, u32), fig: &impl Figure) -> Result<(), PlotError> {
    register_font();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let tmp = temp_path(path);
    let result = match ext.as_deref() {
        Some("png") => {
            let root = BitMapBackend::new(&tmp, size).into_drawing_area();
            fig.draw(&root)
                .and_then(|_| root.present().map_err(|e| e.to_string()))
        }
        Some("svg") => {
            let root = SVGBackend::new(&tmp, size).into_drawing_area();
            fig.draw(&root)
                .and_then(|_| root.present().map_err(|e| e.to_string()))
        }
        _ => return Err(unsupported(path)),
    };
    match result {
        Ok(()) => std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            err(path, e)
        }),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(err(path, e))
        }
    }
}

/// A log-log chart of several series (Allan curves).
#[derive(Debug, Clone)]
pub struct LogLog {
    /// title
    pub title: String,
    /// x-axis label
    pub x_label: String,
    /// y-axis label
    pub y_label: String,
    /// the series
    pub series: Vec<Series>,
    /// text lines printed in the lower left corner
    pub notes: Vec<String>,
}

fn decade_bounds(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v.filter(|x| x.is_finite() && *x > 0.0) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if !lo.is_finite() {
        return (0.1, 10.0);
    }
    (
        10f64.powf(lo.log10().floor()),
        10f64
            .powf(hi.log10().ceil())
            .max(10f64.powf(lo.log10().floor() + 1.0)),
    )
}

impl Figure for LogLog {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let (_, h) = root.dim_in_pixel();
        let strip = if self.notes.is_empty() {
            0
        } else {
            16 * self.notes.len() as u32 + 16
        };
        let (top, bottom) = root.split_vertically(h.saturating_sub(strip));
        let root = &top;
        let xs = decade_bounds(self.series.iter().flat_map(|s| s.x.iter().copied()));
        let ys = decade_bounds(self.series.iter().flat_map(|s| {
            let mut v = s.y.clone();
            if let Some((lo, hi)) = &s.band {
                v.extend(lo.iter().copied());
                v.extend(hi.iter().copied());
            }
            v
        }));
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(75)
            .build_cartesian_2d((xs.0..xs.1).log_scale(), (ys.0..ys.1).log_scale())
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 14))
            .x_label_formatter(&|v| format!("{v:.0e}"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()
            .map_err(e)?;
        for s in &self.series {
            let c = color(s.color);
            let pts: Vec<(f64, f64)> =
                s.x.iter()
                    .zip(&s.y)
                    .filter(|(x, y)| **x > 0.0 && **y > 0.0)
                    .map(|(x, y)| (*x, *y))
                    .collect();
            match s.style {
                Style::LineMarkers => {
                    chart
                        .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                        .map_err(e)?
                        .label(&s.name)
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                        });
                    chart
                        .draw_series(pts.iter().map(|p| Circle::new(*p, 3, c.filled())))
                        .map_err(e)?;
                }
                Style::Thin => {
                    let a = chart
                        .draw_series(LineSeries::new(pts.clone(), c.mix(0.7).stroke_width(1)))
                        .map_err(e)?;
                    if !s.name.is_empty() {
                        a.label(&s.name).legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], c.mix(0.7).stroke_width(1))
                        });
                    }
                }
                Style::Markers => {
                    let a = chart
                        .draw_series(pts.iter().map(|p| TriangleMarker::new(*p, 7, c.filled())))
                        .map_err(e)?;
                    if !s.name.is_empty() {
                        a.label(&s.name)
                            .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, c.filled()));
                    }
                }
            }
            if let Some((lo, hi)) = &s.band {
                let bars: Vec<_> =
                    s.x.iter()
                        .zip(lo.iter().zip(hi))
                        .filter(|(x, (l, h))| **x > 0.0 && **l > 0.0 && **h > 0.0)
                        .map(|(x, (l, h))| {
                            PathElement::new(vec![(*x, *l), (*x, *h)], c.mix(0.5).stroke_width(1))
                        })
                        .collect();
                chart.draw_series(bars).map_err(e)?;
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(e)?;
        for (i, line) in self.notes.iter().enumerate() {
            bottom
                .draw(&Text::new(
                    line.clone(),
                    (90, 6 + 16 * i as i32),
                    ("sans-serif", 13).into_font().color(&BLACK),
                ))
                .map_err(e)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_png_and_svg_and_refuses_other_types() {
        let d = std::env::temp_dir().join(format!("nlos-plot-test-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let fig = LogLog {
            title: "test".into(),
            x_label: "τ (s)".into(),
            y_label: "σ".into(),
            series: vec![Series {
                name: "a".into(),
                x: vec![0.01, 0.1, 1.0],
                y: vec![1.0, 0.3, 0.1],
                band: Some((vec![0.9, 0.25, 0.05], vec![1.1, 0.35, 0.2])),
                style: Style::LineMarkers,
                color: 0,
            }],
            notes: vec!["N = 1".into()],
        };
        for ext in ["png", "svg"] {
            let p = d.join(format!("a.{ext}"));
            save(&p, (640, 480), &fig).unwrap();
            let bytes = std::fs::read(&p).unwrap();
            assert!(bytes.len() > 1000, "{ext}: {} bytes", bytes.len());
        }
        assert!(std::fs::read(d.join("a.png"))
            .unwrap()
            .starts_with(b"\x89PNG"));
        assert!(String::from_utf8(std::fs::read(d.join("a.svg")).unwrap())
            .unwrap()
            .contains("<svg"));
        assert!(save(&d.join("a.jpg"), (640, 480), &fig).is_err());
        let leftovers: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
            .collect();
        assert!(leftovers.is_empty());
        std::fs::remove_dir_all(&d).unwrap();
    }
}

/// A track on the floor plan: name, palette index (`usize::MAX`: the truth), points.
pub type PlanTrack = (String, usize, Vec<(f64, f64)>);

/// A floor plan: corridors, labelled points, sensors, coils and tracks, in metres, equal scale.
#[derive(Debug, Clone, Default)]
pub struct FloorPlan {
    /// title
    pub title: String,
    /// walkable polygons (drawn light; everything else is wall)
    pub corridors: Vec<Vec<(f64, f64)>>,
    /// labelled points (control points)
    pub points: Vec<(String, f64, f64)>,
    /// UWB sensors (drawn as triangles)
    pub sensors: Vec<(String, f64, f64)>,
    /// coils (drawn as squares)
    pub coils: Vec<(String, f64, f64)>,
    /// tracks: name, colour index, points; colour index `usize::MAX` = the truth (thin black)
    pub tracks: Vec<PlanTrack>,
}

impl Figure for FloorPlan {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&RGBColor(205, 205, 205)).map_err(e)?;
        let xs = self.corridors.iter().flatten().map(|p| p.0);
        let ys = self.corridors.iter().flatten().map(|p| p.1);
        let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |a, x| {
            (a.0.min(x), a.1.max(x))
        });
        let (y0, y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |a, y| {
            (a.0.min(y), a.1.max(y))
        });
        let (x0, x1, y0, y1) = if x0.is_finite() {
            (x0 - 1.0, x1 + 1.0, y0 - 1.0, y1 + 1.0)
        } else {
            (0.0, 10.0, 0.0, 10.0)
        };
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(e)?;
        for c in &self.corridors {
            chart
                .draw_series(std::iter::once(Polygon::new(c.clone(), WHITE.filled())))
                .map_err(e)?;
        }
        for (name, ci, pts) in &self.tracks {
            let (c, w) = if *ci == usize::MAX {
                (BLACK.mix(0.6), 1)
            } else {
                (color(*ci).mix(0.9), 2)
            };
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(w)))
                .map_err(e)?
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(w))
                });
        }
        for (id, x, y) in &self.points {
            chart
                .draw_series(std::iter::once(Cross::new(
                    (*x, *y),
                    5,
                    RED.stroke_width(2),
                )))
                .map_err(e)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    id.clone(),
                    (*x + 0.2, *y + 0.2),
                    ("sans-serif", 12).into_font().color(&RED),
                )))
                .map_err(e)?;
        }
        for (id, x, y) in &self.sensors {
            chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    (*x, *y),
                    6,
                    BLUE.filled(),
                )))
                .map_err(e)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    id.clone(),
                    (*x + 0.2, *y - 0.6),
                    ("sans-serif", 11).into_font().color(&BLUE),
                )))
                .map_err(e)?;
        }
        for (id, x, y) in &self.coils {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(*x - 0.25, *y - 0.25), (*x + 0.25, *y + 0.25)],
                    MAGENTA.filled(),
                )))
                .map_err(e)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    id.clone(),
                    (*x + 0.35, *y - 0.1),
                    ("sans-serif", 11).into_font().color(&MAGENTA),
                )))
                .map_err(e)?;
        }
        if !self.tracks.is_empty() {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.9))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .position(SeriesLabelPosition::Coordinate(10, 10))
                .draw()
                .map_err(e)?;
        }
        Ok(())
    }
}

/// Grouped bars: one group per category (e.g. a control-point visit), one bar per series.
#[derive(Debug, Clone, Default)]
pub struct Bars {
    /// title
    pub title: String,
    /// y-axis label
    pub y_label: String,
    /// category labels (x axis)
    pub categories: Vec<String>,
    /// series: name and one value per category (NaN: no bar)
    pub series: Vec<(String, Vec<f64>)>,
    /// optional band per category, (low, high), drawn as a whisker over the category (e.g. a
    /// value's 95 % band); empty: none, NaN: none for that category
    pub bands: Vec<(f64, f64)>,
    /// optional horizontal reference line (e.g. an expectation), named in the legend
    pub reference: Option<(String, f64)>,
}

impl Figure for Bars {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let n = self.categories.len().max(1);
        let ymax = self
            .series
            .iter()
            .flat_map(|s| s.1.iter())
            .chain(self.bands.iter().map(|b| &b.1))
            .chain(self.reference.iter().map(|r| &r.1))
            .filter(|v| v.is_finite())
            .fold(0.0f64, |a, &v| a.max(v.abs()));
        // room above the bars for the legend (taller with a band and reference line in it)
        let head = if self.bands.is_empty() && self.reference.is_none() {
            1.15
        } else {
            1.4
        };
        let ymax = if ymax > 0.0 { ymax * head } else { 1.0 };
        let ymin = self
            .series
            .iter()
            .flat_map(|s| s.1.iter())
            .filter(|v| v.is_finite())
            .fold(0.0f64, |a, &v| a.min(v));
        let ymin = if ymin < 0.0 { ymin * 1.15 } else { 0.0 };
        let cats = self.categories.clone();
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5..n as f64 - 0.5, ymin..ymax)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n.min(60))
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-9 && i >= 0.0 {
                    cats.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(e)?;
        let k = self.series.len().max(1) as f64;
        let w = 0.8 / k;
        for (si, (name, vals)) in self.series.iter().enumerate() {
            let c = color(si);
            let rects: Vec<_> = vals
                .iter()
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .map(|(i, &v)| {
                    let x = i as f64 - 0.4 + w * si as f64;
                    Rectangle::new([(x, 0.0), (x + w * 0.95, v)], c.filled())
                })
                .collect();
            chart
                .draw_series(rects)
                .map_err(e)?
                .label(name)
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], c.filled()));
        }
        let whiskers: Vec<_> = self
            .bands
            .iter()
            .enumerate()
            .filter(|(_, b)| b.0.is_finite() && b.1.is_finite())
            .flat_map(|(i, &(lo, hi))| {
                let x = i as f64;
                [
                    PathElement::new(vec![(x, lo), (x, hi)], BLACK.stroke_width(2)),
                    PathElement::new(vec![(x - 0.1, lo), (x + 0.1, lo)], BLACK.stroke_width(2)),
                    PathElement::new(vec![(x - 0.1, hi), (x + 0.1, hi)], BLACK.stroke_width(2)),
                ]
            })
            .collect();
        if !whiskers.is_empty() {
            chart
                .draw_series(whiskers)
                .map_err(e)?
                .label("band")
                .legend(|(x, y)| {
                    PathElement::new(vec![(x + 6, y - 6), (x + 6, y + 6)], BLACK.stroke_width(2))
                });
        }
        if let Some((name, v)) = &self.reference {
            let v = *v;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(-0.5, v), (n as f64 - 0.5, v)],
                    RED.stroke_width(1),
                )))
                .map_err(e)?
                .label(name)
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 12, y)], RED.stroke_width(1)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(e)?;
        Ok(())
    }
}

/// Lines over a linear time axis (errors over time).
#[derive(Debug, Clone, Default)]
pub struct TimeSeries {
    /// title
    pub title: String,
    /// x-axis label
    pub x_label: String,
    /// y-axis label
    pub y_label: String,
    /// series: name (empty: not in the legend), x, y
    pub series: Vec<(String, Vec<f64>, Vec<f64>)>,
    /// the y axis starts at 0 (errors); otherwise it spans the data
    pub y_from_zero: bool,
    /// palette index per series (empty: the series' position)
    pub colors: Vec<usize>,
}

impl Figure for TimeSeries {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let (x0, x1) = finite_range(self.series.iter().flat_map(|s| s.1.iter().copied()));
        let (y0, y1) = finite_range(self.series.iter().flat_map(|s| s.2.iter().copied()));
        let (x0, x1) = if x0.is_finite() && x1 > x0 {
            (x0, x1)
        } else {
            (0.0, 1.0)
        };
        let (y0, y1) = if self.y_from_zero {
            (0.0, if y1 > 0.0 { y1 * 1.1 } else { 1.0 })
        } else if y0.is_finite() && y1 > y0 {
            let pad = 0.05 * (y1 - y0);
            (y0 - pad, y1 + pad)
        } else {
            (0.0, 1.0)
        };
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(e)?;
        for (i, (name, x, y)) in self.series.iter().enumerate() {
            let c = color(self.colors.get(i).copied().unwrap_or(i));
            let pts: Vec<(f64, f64)> = x
                .iter()
                .zip(y)
                .filter(|(a, b)| a.is_finite() && b.is_finite())
                .map(|(a, b)| (*a, *b))
                .collect();
            let width = if name.is_empty() { 3 } else { 1 };
            let a = chart
                .draw_series(LineSeries::new(pts, c.stroke_width(width)))
                .map_err(e)?;
            if !name.is_empty() {
                a.label(name).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(e)?;
        Ok(())
    }
}
