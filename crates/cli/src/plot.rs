//! SVG line plots (plotters, SVG backend only): stacked panels sharing the time axis.

use std::path::Path;

use plotters::prelude::*;

use super::CliResult;

/// One curve.
pub struct Series {
    pub name: String,
    pub color: RGBColor,
    pub dashed: bool,
    /// `(x, y)` points; non-finite `y` breaks the line.
    pub points: Vec<(f64, f64)>,
}

/// One panel.
pub struct Panel {
    pub title: String,
    pub y_label: String,
    /// Logarithmic y axis (values ≤ 0 are clipped to the axis floor).
    pub log_y: bool,
    pub series: Vec<Series>,
    /// Shaded x intervals (e.g. gimbal-lock windows).
    pub bands: Vec<(f64, f64)>,
}

pub const C_BLUE: RGBColor = RGBColor(31, 119, 180);
pub const C_ORANGE: RGBColor = RGBColor(255, 127, 14);
pub const C_RED: RGBColor = RGBColor(214, 39, 40);

/// Writes the panels stacked vertically to an SVG file.
pub fn write_svg(path: &Path, x_label: &str, panels: &[Panel]) -> CliResult<()> {
    let n = panels.len().max(1);
    let root = SVGBackend::new(path, (900, 260 * n as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let areas = root.split_evenly((n, 1));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        draw_panel(panel, area, x_label)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

fn err<E: std::fmt::Debug>(e: E) -> Box<dyn std::error::Error> {
    format!("plot: {e:?}").into()
}

fn draw_panel(
    panel: &Panel,
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    x_label: &str,
) -> CliResult<()> {
    let xs = panel
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0));
    let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    let (x0, x1) = if x0.is_finite() && x1 > x0 {
        (x0, x1)
    } else {
        (0.0, 1.0)
    };
    let ys: Vec<f64> = panel
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .filter(|y| y.is_finite() && (!panel.log_y || *y > 0.0))
        .collect();
    let ymax = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let ymin = ys.iter().copied().fold(f64::INFINITY, f64::min);
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&panel.title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(64);
    if panel.log_y {
        let hi = if ymax.is_finite() { ymax * 2.0 } else { 1.0 };
        let lo = if ymin.is_finite() {
            (ymin / 2.0).max(hi * 1e-8)
        } else {
            hi * 1e-6
        };
        let mut chart = builder
            .build_cartesian_2d(x0..x1, (lo..hi).log_scale())
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(&panel.y_label)
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()
            .map_err(err)?;
        // Values at or below the floor are drawn on it.
        contents(&mut chart, panel, lo, hi, Some(lo))?;
    } else {
        let hi = if ymax.is_finite() && ymax > 0.0 {
            ymax * 1.1
        } else {
            1.0
        };
        let lo = if ymin.is_finite() && ymin < 0.0 {
            ymin * 1.1
        } else {
            0.0
        };
        let mut chart = builder.build_cartesian_2d(x0..x1, lo..hi).map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(&panel.y_label)
            .draw()
            .map_err(err)?;
        contents(&mut chart, panel, lo, hi, None)?;
    }
    Ok(())
}

/// Shaded bands, the series (clipped below at `floor` if given) and the legend.
fn contents<'a, X, Y>(
    chart: &mut ChartContext<'a, SVGBackend<'a>, Cartesian2d<X, Y>>,
    panel: &Panel,
    lo: f64,
    hi: f64,
    floor: Option<f64>,
) -> CliResult<()>
where
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    for &(a, b) in &panel.bands {
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(a, lo), (b, hi)],
                RGBColor(230, 230, 230).filled(),
            )))
            .map_err(err)?;
    }
    for s in &panel.series {
        let pts: Vec<(f64, f64)> = match floor {
            Some(f) => s.points.iter().map(|&(x, y)| (x, y.max(f))).collect(),
            None => s.points.clone(),
        };
        draw_series(chart, s, &pts)?;
    }
    legend(chart)
}

fn draw_series<'a, X, Y>(
    chart: &mut ChartContext<'a, SVGBackend<'a>, Cartesian2d<X, Y>>,
    s: &Series,
    pts: &[(f64, f64)],
) -> CliResult<()>
where
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    let style = ShapeStyle {
        color: s.color.to_rgba(),
        filled: false,
        stroke_width: if s.dashed { 1 } else { 2 },
    };
    // Split at non-finite values so gaps stay gaps.
    let mut segments: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for &p in pts {
        if p.1.is_finite() {
            if let Some(seg) = segments.last_mut() {
                seg.push(p);
            }
        } else if segments.last().is_some_and(|s| !s.is_empty()) {
            segments.push(Vec::new());
        }
    }
    let mut first = true;
    for seg in segments.into_iter().filter(|s| !s.is_empty()) {
        let anno = if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(seg, 6, 4, style))
                .map_err(err)?
        } else {
            chart
                .draw_series(LineSeries::new(seg, style))
                .map_err(err)?
        };
        if first {
            let c = s.color;
            anno.label(s.name.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
            });
            first = false;
        }
    }
    Ok(())
}

fn legend<'a, X, Y>(
    chart: &mut ChartContext<'a, SVGBackend<'a>, Cartesian2d<X, Y>>,
) -> CliResult<()>
where
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    Ok(())
}
