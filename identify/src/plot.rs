//! PNG plots of a fit: the data points and the fitted curve of each series (direction,
//! valve, pump) on top, the residuals below, axes labelled with units.
//!
//! Text is drawn with the font embedded in the binary ([`bench::plot_font`]): plotters
//! panics on text when no font backend is available, and the lab's machines and CI
//! have no guaranteed system fonts.

use crate::error::{IdentifyError, Result};
use bench::plot_font::{self, FAMILY};
use plotters::prelude::*;
use std::path::Path;

/// One series of a plot: measured points, the fitted curve, the residuals.
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Legend label (e.g. `"positive"`, `"V_PA 1→2"`).
    pub label: String,
    /// Measured points (x, y), in display units.
    pub points: Vec<(f64, f64)>,
    /// Fitted curve (x, y), in display units, sorted by x.
    pub curve: Vec<(f64, f64)>,
    /// Residuals (x, y − fit), in display units.
    pub residuals: Vec<(f64, f64)>,
}

/// Axis labels (with units) and title of a plot.
#[derive(Debug, Clone)]
pub struct Labels<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// x axis, with unit.
    pub x: &'a str,
    /// y axis, with unit.
    pub y: &'a str,
    /// Residual axis, with unit.
    pub residual: &'a str,
}

fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-12 * (1.0 + hi.abs()));
    (lo - pad, hi + pad)
}

/// Writes the plot to `path` (PNG, 1000×750).
pub fn fit_plot(path: &Path, labels: &Labels<'_>, series: &[Series]) -> Result<()> {
    plot_font::register();
    draw(path, labels, series).map_err(|e| IdentifyError::Output { file: path.to_path_buf(), detail: e })
}

fn draw(path: &Path, labels: &Labels<'_>, series: &[Series]) -> std::result::Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    let root = BitMapBackend::new(path, (1000, 750)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (top, bottom) = root.split_vertically(500);
    let xr = range(series.iter().flat_map(|s| s.points.iter().chain(&s.curve).map(|p| p.0)));
    let yr = range(series.iter().flat_map(|s| s.points.iter().chain(&s.curve).map(|p| p.1)));
    let rr = range(series.iter().flat_map(|s| s.residuals.iter().map(|p| p.1)).chain([0.0]));
    let mut c = ChartBuilder::on(&top)
        .caption(labels.title, (FAMILY, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(|x| e(&x))?;
    c.configure_mesh().x_desc(labels.x).y_desc(labels.y).draw().map_err(|x| e(&x))?;
    for (k, s) in series.iter().enumerate() {
        let col = Palette99::pick(k).to_rgba();
        c.draw_series(s.points.iter().map(|&p| Circle::new(p, 3, col.filled())))
            .map_err(|x| e(&x))?
            .label(format!("{} (data)", s.label))
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, col.filled()));
        if s.curve.len() > 1 {
            c.draw_series(LineSeries::new(s.curve.iter().copied(), col.stroke_width(2)))
                .map_err(|x| e(&x))?
                .label(format!("{} (fit)", s.label))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        }
    }
    c.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|x| e(&x))?;
    let mut r = ChartBuilder::on(&bottom)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(xr.0..xr.1, rr.0..rr.1)
        .map_err(|x| e(&x))?;
    r.configure_mesh().x_desc(labels.x).y_desc(labels.residual).draw().map_err(|x| e(&x))?;
    r.draw_series(LineSeries::new([(xr.0, 0.0), (xr.1, 0.0)], BLACK.stroke_width(1))).map_err(|x| e(&x))?;
    for (k, s) in series.iter().enumerate() {
        let col = Palette99::pick(k).to_rgba();
        r.draw_series(s.residuals.iter().map(|&p| Circle::new(p, 3, col.filled()))).map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_a_png_with_text_without_system_fonts() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.png");
        let s = Series {
            label: "a".into(),
            points: vec![(0.0, 1.0), (1.0, 2.0)],
            curve: vec![(0.0, 1.1), (1.0, 1.9)],
            residuals: vec![(0.0, -0.1), (1.0, 0.1)],
        };
        let l = Labels { title: "test", x: "v [m/s]", y: "F [N]", residual: "r [N]" };
        fit_plot(&p, &l, &[s]).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
    }
}
