//! `--plot DIR`: the figures a designer looks at (MODEL.md §9) — desired against
//! obtained velocity per entry, the error per entry, the resolution per entry, the
//! working pressure per entry at the design load, and for a sweep the sizes against
//! load. PNG; every panel has a title, axis labels with units and its legend in a
//! strip of its own above the plotting area, never over the data. Text uses the
//! font embedded in the binary ([`bench::plot_font`]), as the other tools do.

use crate::error::{DesignError, Result};
use crate::report::Report;
use crate::SweepPoint;
use bench::plot_font::{self, FAMILY};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// A line through the points.
    Line,
    /// Markers only.
    Points,
    /// A line with markers.
    LinePoints,
}

/// One series of a panel (display units).
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// Drawing style.
    pub style: Style,
}

/// One panel: axes and series.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Panel title.
    pub title: String,
    /// x axis label, with unit.
    pub x: String,
    /// y axis label, with unit.
    pub y: String,
    /// The series.
    pub series: Vec<Series>,
}

/// Okabe–Ito colours (as identify's plots).
fn color(k: usize) -> RGBColor {
    const C: [RGBColor; 6] = [
        RGBColor(0, 114, 178),
        RGBColor(213, 94, 0),
        RGBColor(0, 158, 115),
        RGBColor(204, 121, 167),
        RGBColor(86, 180, 233),
        RGBColor(0, 0, 0),
    ];
    C[k % C.len()]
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
    let pad = ((hi - lo) * 0.06).max(1e-9 * (1.0 + hi.abs()));
    (lo - pad, hi + pad)
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type Res<T> = std::result::Result<T, String>;

fn er(e: impl std::fmt::Display) -> String {
    e.to_string()
}

fn draw_panel(area: &Area<'_>, p: &Panel) -> Res<()> {
    let (w, _) = area.dim_in_pixel();
    // Title row, then the legend strip, then the chart.
    let (title, rest) = area.split_vertically(34);
    let (legend, chart_area) = rest.split_vertically(30);
    title.draw(&Text::new(p.title.clone(), (12, 8), (FAMILY, 20).into_font().color(&BLACK))).map_err(er)?;
    let mut x = 70i32;
    for (k, s) in p.series.iter().enumerate() {
        let c = color(k);
        let y = 14;
        match s.style {
            Style::Points => legend.draw(&Circle::new((x + 12, y), 4, c.filled())).map_err(er)?,
            _ => legend.draw(&PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3))).map_err(er)?,
        }
        legend
            .draw(&Text::new(s.label.clone(), (x + 32, y - 8), (FAMILY, 16).into_font().color(&BLACK)))
            .map_err(er)?;
        x += 50 + 9 * s.label.chars().count() as i32;
        if x > w as i32 - 100 {
            break;
        }
    }
    let (x0, x1) = range(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0)));
    let (y0, y1) = range(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1)));
    let mut chart = ChartBuilder::on(&chart_area)
        .margin(12)
        .x_label_area_size(46)
        .y_label_area_size(72)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(er)?;
    chart
        .configure_mesh()
        .x_desc(p.x.as_str())
        .y_desc(p.y.as_str())
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(er)?;
    // Earlier series are drawn wider, so a series that coincides with a later one
    // (A_A = A_B at a symmetric optimum) still shows as a band around it.
    let n = p.series.len() as u32;
    for (k, s) in p.series.iter().enumerate() {
        let c = color(k);
        let wider = 2 * (n - 1 - k as u32);
        if s.style != Style::Points {
            chart.draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2 + wider))).map_err(er)?;
        }
        if s.style != Style::Line {
            chart.draw_series(s.points.iter().map(|&q| Circle::new(q, 3 + wider, c.filled()))).map_err(er)?;
        }
    }
    Ok(())
}

/// Writes panels side by side (900×600 each) to a PNG.
pub fn figure(path: &Path, panels: &[Panel]) -> Result<()> {
    plot_font::register();
    let draw = || -> Res<()> {
        let n = panels.len().max(1);
        let root = BitMapBackend::new(path, (900 * n as u32, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(er)?;
        for (area, p) in root.split_evenly((1, n)).iter().zip(panels) {
            draw_panel(area, p)?;
        }
        root.present().map_err(er)
    };
    draw().map_err(|message| DesignError::Output { file: path.to_path_buf(), message })
}

fn idx_series(label: &str, r: &Report, f: impl Fn(&crate::report::Entry) -> Option<f64>, style: Style) -> Series {
    Series {
        label: label.into(),
        points: r.entries.iter().filter_map(|e| f(e).map(|y| (e.index as f64, y))).collect(),
        style,
    }
}

/// The per-entry figures of a sizing in `dir` (created): `velocities.png`,
/// `error.png`, `resolution.png` and, with a load case, `pressure.png`. Returns the
/// files written.
pub fn sizing_plots(dir: &Path, name: &str, r: &Report) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)
        .map_err(|e| DesignError::Output { file: dir.to_path_buf(), message: format!("cannot create: {e}") })?;
    let entry = "velocity-set entry (sorted) [-]".to_string();
    let mut out = Vec::new();
    let mut one = |file: &str, p: Panel| -> Result<()> {
        let path = dir.join(file);
        figure(&path, &[p])?;
        out.push(path);
        Ok(())
    };
    one(
        "velocities.png",
        Panel {
            title: format!("{name}: desired and obtained velocity per entry"),
            x: entry.clone(),
            y: "velocity [mm/s]".into(),
            series: vec![
                idx_series("desired v_d", r, |e| Some(e.desired * 1e3), Style::Line),
                idx_series("obtained v_r", r, |e| Some(e.velocity * 1e3), Style::Points),
            ],
        },
    )?;
    one(
        "error.png",
        Panel {
            title: format!("{name}: error per entry (e_t = {:.2} mm/s)", r.e_t * 1e3),
            x: entry.clone(),
            y: "v_r − v_d [mm/s]".into(),
            series: vec![idx_series("v_r − v_d", r, |e| Some(e.error() * 1e3), Style::LinePoints)],
        },
    )?;
    one(
        "resolution.png",
        Panel {
            title: format!(
                "{name}: resolution per entry (mean {:.2} mm/s, {:.2} without extremes)",
                r.mean_resolution * 1e3,
                r.mean_resolution_inner * 1e3
            ),
            x: entry.clone(),
            y: "gap to the next entry [mm/s]".into(),
            series: vec![idx_series("v_(i+1) − v_i", r, |e| e.resolution.map(|g| g * 1e3), Style::LinePoints)],
        },
    )?;
    if r.entries.iter().any(|e| e.working_pressure.is_some()) {
        one(
            "pressure.png",
            Panel {
                title: format!("{name}: working pressure per entry at the design load"),
                x: entry,
                y: "working pressure p_W [bar]".into(),
                series: vec![idx_series(
                    "p_W (stop omitted)",
                    r,
                    |e| e.working_pressure.map(|p| p / 1e5),
                    Style::Points,
                )],
            },
        )?;
    }
    Ok(out)
}

/// Sizes against load (`sweep.png`): areas and displacements, one panel each.
pub fn sweep_plot(dir: &Path, points: &[SweepPoint]) -> Result<PathBuf> {
    std::fs::create_dir_all(dir)
        .map_err(|e| DesignError::Output { file: dir.to_path_buf(), message: format!("cannot create: {e}") })?;
    let load = |f: &dyn Fn(&SweepPoint) -> f64, label: &str| Series {
        label: label.into(),
        points: points.iter().map(|p| (p.f_load / 1e3, f(p))).collect(),
        style: Style::LinePoints,
    };
    let areas = Panel {
        title: "cylinder areas against load".into(),
        x: "load F_L [kN]".into(),
        y: "area [cm²]".into(),
        series: ["A_A", "A_B = A_e", "A_C", "A_D"]
            .iter()
            .enumerate()
            .map(|(i, n)| load(&|p: &SweepPoint| p.sizing.actuator.areas[i] * 1e4, n))
            .collect(),
    };
    let mut disp: Vec<Series> = ["D_1", "D_2", "D_3"]
        .iter()
        .enumerate()
        .map(|(i, n)| load(&|p: &SweepPoint| p.sizing.actuator.displacements[i] * 1e6, n))
        .collect();
    disp.push(load(&|p: &SweepPoint| p.total_displacement() * 1e6, "D_1 + D_2 + D_3"));
    let displacements = Panel {
        title: "pump displacements against load".into(),
        x: "load F_L [kN]".into(),
        y: "displacement [cm³/rev]".into(),
        series: disp,
    };
    let path = dir.join("sweep.png");
    figure(&path, &[areas, displacements])?;
    Ok(path)
}
