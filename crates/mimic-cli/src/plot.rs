//! Line plots written as PNG and SVG (plotters), labelled so they read without the code.

use std::path::Path;

use anyhow::{anyhow, Result};
use plotters::prelude::*;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // DejaVu Sans ships with the binary so plots render the same on every machine.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One line of a plot.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
    /// Optional symmetric band (e.g. ± std) around each y.
    pub band: Option<Vec<f64>>,
    /// Dashed look (drawn as points joined thinly), e.g. for a bound or a fit.
    pub dashed: bool,
}

impl Series {
    /// A plain line.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { label: label.into(), points, band: None, dashed: false }
    }
    /// A line with a symmetric band (e.g. mean ± std over seeds).
    pub fn with_band(label: impl Into<String>, points: Vec<(f64, f64)>, band: Vec<f64>) -> Self {
        Self { band: Some(band), ..Self::line(label, points) }
    }
}

/// Axis scales.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// Linear axis.
    Linear,
    /// Log10 axis (values must be positive).
    Log,
}

/// A labelled chart.
pub struct Chart<'a> {
    /// Title on top.
    pub title: &'a str,
    /// X-axis label with unit.
    pub x_label: &'a str,
    /// Y-axis label with unit.
    pub y_label: &'a str,
    /// X scale.
    pub x_scale: Scale,
    /// Y scale.
    pub y_scale: Scale,
}

impl<'a> Chart<'a> {
    /// A chart with linear axes.
    pub fn linear(title: &'a str, x_label: &'a str, y_label: &'a str) -> Self {
        Self { title, x_label, y_label, x_scale: Scale::Linear, y_scale: Scale::Linear }
    }
}

fn palette(i: usize) -> RGBColor {
    const C: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    C[i % C.len()]
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    chart: &Chart,
    series: &[Series],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("plot: {e}"))?;
    let pts = series.iter().flat_map(|s| {
        let band = s.band.clone();
        s.points.iter().enumerate().flat_map(move |(i, &(x, y))| {
            let b = band.as_ref().map(|b| b[i]).unwrap_or(0.0);
            [(x, y - b), (x, y + b)]
        })
    });
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in pts.filter(|(x, y)| x.is_finite() && y.is_finite()) {
        if chart.x_scale == Scale::Log && x <= 0.0 || chart.y_scale == Scale::Log && y <= 0.0 {
            continue;
        }
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    let pad = |lo: f64, hi: f64, s: Scale| -> (f64, f64) {
        match s {
            Scale::Linear => {
                let p = 0.05 * (hi - lo);
                (lo - p, hi + p)
            }
            Scale::Log => (lo / 1.3, hi * 1.3),
        }
    };
    let (x0, x1) = pad(x0, x1, chart.x_scale);
    let (y0, y1) = pad(y0, y1, chart.y_scale);
    let mut b = ChartBuilder::on(&root);
    b.caption(chart.title, ("sans-serif", 22)).margin(12).x_label_area_size(44).y_label_area_size(64);
    macro_rules! body {
        ($ctx:expr) => {{
            let mut ctx = $ctx;
            ctx.configure_mesh()
                .x_desc(chart.x_label)
                .y_desc(chart.y_label)
                .label_style(("sans-serif", 14))
                .axis_desc_style(("sans-serif", 16))
                .draw()
                .map_err(|e| anyhow!("plot: {e}"))?;
            for (i, s) in series.iter().enumerate() {
                let c = palette(i);
                if let Some(band) = &s.band {
                    let upper: Vec<(f64, f64)> =
                        s.points.iter().zip(band).map(|(&(x, y), b)| (x, y + b)).collect();
                    let lower: Vec<(f64, f64)> =
                        s.points.iter().zip(band).rev().map(|(&(x, y), b)| (x, y - b)).collect();
                    let poly: Vec<(f64, f64)> = upper.into_iter().chain(lower).collect();
                    ctx.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.18))))
                        .map_err(|e| anyhow!("plot: {e}"))?;
                }
                let style = if s.dashed { c.stroke_width(1) } else { c.stroke_width(2) };
                let anno = if s.dashed {
                    ctx.draw_series(DashedLineSeries::new(s.points.iter().copied(), 6, 4, style))
                        .map_err(|e| anyhow!("plot: {e}"))?
                } else {
                    ctx.draw_series(LineSeries::new(s.points.iter().copied(), style))
                        .map_err(|e| anyhow!("plot: {e}"))?
                };
                anno.label(s.label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
            }
            ctx.configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .position(SeriesLabelPosition::LowerRight)
                .draw()
                .map_err(|e| anyhow!("plot: {e}"))?;
        }};
    }
    match (chart.x_scale, chart.y_scale) {
        (Scale::Linear, Scale::Linear) => {
            body!(b.build_cartesian_2d(x0..x1, y0..y1).map_err(|e| anyhow!("plot: {e}"))?)
        }
        (Scale::Log, Scale::Linear) => {
            body!(b.build_cartesian_2d((x0..x1).log_scale(), y0..y1).map_err(|e| anyhow!("plot: {e}"))?)
        }
        (Scale::Linear, Scale::Log) => {
            body!(b.build_cartesian_2d(x0..x1, (y0..y1).log_scale()).map_err(|e| anyhow!("plot: {e}"))?)
        }
        (Scale::Log, Scale::Log) => body!(b
            .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
            .map_err(|e| anyhow!("plot: {e}"))?),
    }
    root.present().map_err(|e| anyhow!("plot: {e}"))?;
    Ok(())
}

/// Draw a picture of `size` pixels into an RGB buffer with `draw` and write it to `path` as a
/// PNG through the `png` crate. (plotters' own file encoder brings in the `image` crate with its
/// JPEG and BMP codecs, which mimic never writes: docs/build-timings.md.)
pub fn write_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<()>,
) -> Result<()> {
    let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
    draw(BitMapBackend::with_buffer(&mut buf, size).into_drawing_area())?;
    let file = std::fs::File::create(path).map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), size.0, size.1);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    w.write_image_data(&buf).map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    w.finish().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

/// Write `stem.png` and `stem.svg` (each through a temporary name, then renamed).
pub fn write_plot(stem: &Path, chart: &Chart, series: &[Series]) -> Result<()> {
    register_font();
    let size = (900u32, 560u32);
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let tmp_png = stem.with_extension("tmp.png");
    let tmp_svg = stem.with_extension("tmp.svg");
    write_png(&tmp_png, size, |area| draw(area, chart, series))?;
    draw(SVGBackend::new(&tmp_svg, size).into_drawing_area(), chart, series)?;
    std::fs::rename(&tmp_png, &png)?;
    std::fs::rename(&tmp_svg, &svg)?;
    Ok(())
}
