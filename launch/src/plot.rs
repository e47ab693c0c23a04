//! PNG line charts (plotters, bitmap backend) with the DejaVu Sans font built in, so plots
//! have labels on a machine without fonts.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// A plot could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("{}: cannot draw the plot: {message}", path.display())]
pub struct PlotError {
    /// The PNG file.
    pub path: std::path::PathBuf,
    /// What plotters said.
    pub message: String,
}

/// One curve, with an optional band (low, high) around it.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// `(x, y)` points.
    pub points: Vec<(f64, f64)>,
    /// `(x, low, high)`: spread around the curve (e.g. min..max over seeds), drawn light.
    pub band: Vec<(f64, f64, f64)>,
    /// `(x, low, high)`: a narrower band drawn darker over it (e.g. the 95 % interval of the
    /// mean over seeds).
    pub inner_band: Vec<(f64, f64, f64)>,
}

impl Series {
    /// A curve without a band.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series { label: label.into(), points, band: Vec::new(), inner_band: Vec::new() }
    }
}

/// A chart: title, axis labels, y range and vertical markers (e.g. schedule stages).
pub struct Chart<'a> {
    /// Caption.
    pub title: &'a str,
    /// X axis label.
    pub x_label: &'a str,
    /// Y axis label.
    pub y_label: &'a str,
    /// Y range; `None` = from the data.
    pub y_range: Option<(f64, f64)>,
    /// X positions of dashed vertical lines.
    pub markers: Vec<f64>,
    /// What the bands show, written under the legend (`(light, dark)`), if any series has them.
    pub band_legend: Option<(&'a str, &'a str)>,
}

impl Chart<'_> {
    /// True if the x axis counts trials (integer ticks).
    fn x_counts_trials(&self) -> bool {
        self.x_label.starts_with("trial")
    }
}

const COLOURS: [RGBColor; 6] = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189), RGBColor(255, 127, 14), RGBColor(127, 127, 127)];

/// Width of the legend column right of the plot: the legend never covers data.
const LEGEND_WIDTH: u32 = 230;

/// The finite points of `points`, with y clamped into `y0..=y1` (plotters does not clip lines,
/// so a point outside the range would be drawn across the title or the axes).
fn clipped(points: &[(f64, f64)], (y0, y1): (f64, f64)) -> Vec<(f64, f64)> {
    points.iter().filter(|p| p.0.is_finite() && p.1.is_finite()).map(|&(x, y)| (x, y.clamp(y0, y1))).collect()
}

/// Draws `series` into a 1000 x 560 PNG at `path`: the plot, and the legend in its own column.
pub fn line_chart(path: &Path, chart: &Chart, series: &[Series]) -> Result<(), PlotError> {
    REGISTER.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
    let err = |e: &dyn std::fmt::Display| PlotError { path: path.to_path_buf(), message: e.to_string() };
    let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0)).filter(|x| x.is_finite());
    let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
    let (x0, x1) = if x0.is_finite() && x1 > x0 { (x0, x1) } else { (0.0, 1.0) };
    let (y0, y1) = chart.y_range.unwrap_or_else(|| {
        let ys = series.iter().flat_map(|s| s.points.iter().map(|p| p.1).chain(s.band.iter().flat_map(|b| [b.1, b.2]))).filter(|y| y.is_finite());
        let (a, b) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
        if a.is_finite() && b > a { (a - 0.05 * (b - a), b + 0.05 * (b - a)) } else { (0.0, 1.0) }
    });
    let root = BitMapBackend::new(path, (1000, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (titled, _) = root.split_vertically(560);
    let titled = titled.titled(chart.title, ("sans-serif", 20)).map_err(|e| err(&e))?;
    let (plot, legend) = titled.split_horizontally(1000 - LEGEND_WIDTH);
    let mut c = ChartBuilder::on(&plot).margin(12).x_label_area_size(44).y_label_area_size(64).build_cartesian_2d(x0..x1, y0..y1).map_err(|e| err(&e))?;
    let trials = chart.x_counts_trials();
    // Integer ticks for trials: at most one label per trial, never two equal ones.
    let span = (x1 - x0).round().max(1.0) as usize;
    let x_labels = if trials { span.min(10) + 1 } else { 10 };
    let x_format = |x: &f64| if trials { format!("{:.0}", x) } else { format!("{x:.1}") };
    c.configure_mesh().x_desc(chart.x_label).y_desc(chart.y_label).x_labels(x_labels).x_label_formatter(&x_format).label_style(("sans-serif", 14)).draw().map_err(|e| err(&e))?;
    for &m in &chart.markers {
        c.draw_series(DashedLineSeries::new([(m, y0), (m, y1)], 6, 4, BLACK.mix(0.4).stroke_width(1))).map_err(|e| err(&e))?;
    }
    for (i, s) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        for (band, opacity) in [(&s.band, 0.07), (&s.inner_band, 0.35)] {
            // A band's finite stretch only (a band point without a value, e.g. an interval of
            // one seed, would pull the polygon to the axis).
            let band: Vec<_> = band.iter().filter(|b| b.0.is_finite() && b.1.is_finite() && b.2.is_finite()).collect();
            if band.is_empty() {
                continue;
            }
            let upper = band.iter().map(|b| (b.0, b.2.clamp(y0, y1)));
            let lower = band.iter().rev().map(|b| (b.0, b.1.clamp(y0, y1)));
            c.draw_series(std::iter::once(Polygon::new(upper.chain(lower).collect::<Vec<_>>(), colour.mix(opacity).filled()))).map_err(|e| err(&e))?;
        }
        c.draw_series(LineSeries::new(clipped(&s.points, (y0, y1)), colour.stroke_width(2))).map_err(|e| err(&e))?;
    }
    // The legend: a swatch and a label per series, in the column right of the plot.
    for (i, s) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let y = 40 + 24 * i as i32;
        legend.draw(&PathElement::new([(6, y), (30, y)], colour.stroke_width(3))).map_err(|e| err(&e))?;
        legend.draw(&Text::new(s.label.clone(), (36, y - 8), ("sans-serif", 14))).map_err(|e| err(&e))?;
    }
    if let Some((light, dark)) = chart.band_legend.filter(|_| series.iter().any(|s| !s.band.is_empty() || !s.inner_band.is_empty())) {
        let y = 40 + 24 * series.len() as i32 + 12;
        for (k, (text, opacity)) in [(light, 0.07), (dark, 0.35)].into_iter().enumerate() {
            let y = y + 22 * k as i32;
            legend.draw(&Rectangle::new([(6, y - 6), (30, y + 6)], BLACK.mix(opacity).filled())).map_err(|e| err(&e))?;
            legend.draw(&Text::new(text.to_string(), (36, y - 8), ("sans-serif", 13))).map_err(|e| err(&e))?;
        }
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_outside_the_range_are_clamped_and_non_finite_ones_dropped() {
        let pts = [(0.0, 5.0), (1.0, 1e9), (2.0, f64::INFINITY), (3.0, f64::NAN), (4.0, -3.0)];
        assert_eq!(clipped(&pts, (0.0, 10.0)), vec![(0.0, 5.0), (1.0, 10.0), (4.0, 0.0)]);
    }

    #[test]
    fn a_chart_with_wild_values_is_drawn() {
        let path = std::env::temp_dir().join(format!("rivals-plot-{}.png", std::process::id()));
        let series = [Series::line("LM0", vec![(0.0, 1.0), (1.0, 1e12), (2.0, f64::INFINITY), (3.0, 2.0)]), Series::line("LM1", vec![(0.0, 0.5), (3.0, 0.7)])];
        line_chart(&path, &Chart { title: "a title", x_label: "trial", y_label: "module reliability (log g)", y_range: Some((0.0, 3.0)), markers: vec![1.5], band_legend: None }, &series).unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() > 1000);
        let _ = std::fs::remove_file(&path);
    }
}
