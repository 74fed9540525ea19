//! `--plot DIR`: the figures a designer looks at (MODEL.md §9) — desired against
//! obtained velocity per entry, the error per entry, the resolution per entry, the
//! working pressure per entry at the design load, and for a sweep the sizes against
//! load; for `design compare`, the three actuators ([`compare_plots`]). PNG; every
//! panel has a title, axis labels with units and its legend in a strip of its own
//! above the plotting area, never over the data. Text uses the
//! font embedded in the binary ([`figure::font`]), as the other tools do.

use crate::error::{DesignError, Result};
use crate::report::Report;
use crate::SweepPoint;
use figure::font::{self as plot_font, FAMILY};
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

/// (lo, hi) of the finite values, padded by 6 %; (0, 1) when there are none.
fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    figure::axis::padded_range(vals, 0.06, 1e-9)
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

// ---------------------------------------------------------------------------------
// `design compare --plot DIR`: the three actuators on one position experiment.
// Each actuator keeps its colour in every figure (Okabe–Ito, colour-blind safe);
// energy kinds and loss kinds use their own Okabe–Ito sets, named in a legend strip.

/// Actuator colours: DEHA blue, EHA vermillion, SHA bluish green.
fn actuator_color(name: &str) -> RGBColor {
    match name {
        "deha" => RGBColor(0, 114, 178),
        "eha" => RGBColor(213, 94, 0),
        _ => RGBColor(0, 158, 115),
    }
}

/// A legend entry: a line (dashed or not) or a filled box.
#[derive(Clone)]
enum Mark {
    Line(RGBColor, bool),
    Box(RGBColor),
}

/// Title row and legend strip; returns the area left for the chart.
fn header<'a>(area: &Area<'a>, title: &str, legend: &[(String, Mark)]) -> Res<Area<'a>> {
    let (t, rest) = area.split_vertically(34);
    let (l, chart) = rest.split_vertically(30);
    t.draw(&Text::new(title.to_string(), (12, 8), (FAMILY, 20).into_font().color(&BLACK))).map_err(er)?;
    let mut x = 84i32;
    let y = 14;
    for (label, m) in legend {
        match m {
            Mark::Line(c, false) => {
                l.draw(&PathElement::new(vec![(x, y), (x + 26, y)], c.stroke_width(3))).map_err(er)?
            }
            Mark::Line(c, true) => {
                for k in 0..3 {
                    l.draw(&PathElement::new(vec![(x + 10 * k, y), (x + 10 * k + 6, y)], c.stroke_width(2)))
                        .map_err(er)?;
                }
            }
            Mark::Box(c) => {
                l.draw(&Rectangle::new([(x + 4, y - 7), (x + 22, y + 7)], c.filled())).map_err(er)?;
                l.draw(&Rectangle::new([(x + 4, y - 7), (x + 22, y + 7)], BLACK.stroke_width(1))).map_err(er)?;
            }
        }
        l.draw(&Text::new(label.clone(), (x + 34, y - 8), (FAMILY, 16).into_font().color(&BLACK))).map_err(er)?;
        x += 56 + 9 * label.chars().count() as i32;
    }
    Ok(chart)
}

/// One line of a time panel.
struct Line {
    label: String,
    color: RGBColor,
    dashed: bool,
    points: Vec<(f64, f64)>,
}

fn line_panel(area: &Area<'_>, title: &str, x: &str, y: &str, lines: &[Line], yr: (f64, f64)) -> Res<()> {
    let legend: Vec<_> = lines.iter().map(|l| (l.label.clone(), Mark::Line(l.color, l.dashed))).collect();
    let chart_area = header(area, title, &legend)?;
    let (x0, x1) = range(lines.iter().flat_map(|l| l.points.iter().map(|p| p.0)));
    let mut chart = ChartBuilder::on(&chart_area)
        .margin(12)
        .x_label_area_size(46)
        .y_label_area_size(72)
        .build_cartesian_2d(x0.max(0.0)..x1, yr.0..yr.1)
        .map_err(er)?;
    chart
        .configure_mesh()
        .x_desc(x)
        .y_desc(y)
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(er)?;
    for l in lines {
        if l.dashed {
            chart
                .draw_series(DashedLineSeries::new(l.points.iter().copied(), 8, 6, l.color.stroke_width(2)))
                .map_err(er)?;
        } else {
            chart.draw_series(LineSeries::new(l.points.iter().copied(), l.color.stroke_width(2))).map_err(er)?;
        }
    }
    Ok(())
}

/// A bar segment: `[lo, hi]` at category `i` with colour and an optional label inside.
struct Segment {
    i: usize,
    lo: f64,
    hi: f64,
    color: RGBColor,
    inside: Option<String>,
}

/// Bars at categories 0..n (names below the axis), `top[i]` written above bar i.
#[allow(clippy::too_many_arguments)]
fn bar_panel(
    area: &Area<'_>,
    title: &str,
    y: &str,
    names: &[String],
    legend: &[(String, Mark)],
    segs: &[Segment],
    top: &[(usize, f64, String)],
    yr: (f64, f64),
) -> Res<()> {
    let chart_area = header(area, title, legend)?;
    let n = names.len().max(1);
    let mut chart = ChartBuilder::on(&chart_area)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(72)
        .build_cartesian_2d(-0.5..n as f64 - 0.5, yr.0..yr.1)
        .map_err(er)?;
    let fmt = |v: &f64| {
        let r = v.round();
        if (v - r).abs() < 1e-6 && r >= 0.0 && (r as usize) < names.len() {
            names[r as usize].clone()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n)
        .x_label_formatter(&fmt)
        .y_desc(y)
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(er)?;
    let half = 0.3;
    for s in segs {
        let c = [(s.i as f64 - half, s.lo), (s.i as f64 + half, s.hi)];
        chart.draw_series([Rectangle::new(c, s.color.filled())]).map_err(er)?;
        chart.draw_series([Rectangle::new(c, BLACK.stroke_width(1))]).map_err(er)?;
    }
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    let mid = (FAMILY, 15).into_font().color(&BLACK).pos(Pos::new(HPos::Center, VPos::Center));
    for s in segs {
        if let Some(t) = &s.inside {
            chart.draw_series([Text::new(t.clone(), (s.i as f64, 0.5 * (s.lo + s.hi)), mid.clone())]).map_err(er)?;
        }
    }
    let above = (FAMILY, 16).into_font().color(&BLACK).pos(Pos::new(HPos::Center, VPos::Bottom));
    for (i, v, t) in top {
        let dy = 0.01 * (yr.1 - yr.0);
        chart.draw_series([Text::new(t.clone(), (*i as f64, v + dy), above.clone())]).map_err(er)?;
    }
    Ok(())
}

fn write_png(path: &Path, size: (u32, u32), draw: impl FnOnce(&Area<'_>) -> Res<()>) -> Result<()> {
    plot_font::register();
    let go = || -> Res<()> {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        root.fill(&WHITE).map_err(er)?;
        draw(&root)?;
        root.present().map_err(er)
    };
    go().map_err(|message| DesignError::Output { file: path.to_path_buf(), message })
}

/// Every `stride`-th point of a run's samples plus the end of the run (the books).
fn run_series(
    c: &crate::compare::Compared,
    f: impl Fn(&model::circuits::comparison::ActuatorSample) -> f64,
) -> Vec<(f64, f64)> {
    let s = &c.run.samples;
    let stride = (s.len() / 5000).max(1);
    s.iter().step_by(stride).map(|p| (p.t, f(p))).collect()
}

/// The end of a run [s]: one controller period after the last sample.
fn end_time(c: &crate::compare::Compared) -> f64 {
    match c.run.samples.as_slice() {
        [.., a, b] => b.t + (b.t - a.t),
        [a] => a.t,
        [] => 0.0,
    }
}

fn upper(c: &crate::compare::Compared) -> String {
    c.run.name.to_uppercase()
}

/// One energy of a run from (E_in, E_out).
type EnergyOf = fn(f64, f64) -> f64;

/// Half-range of the tracking-error axis [mm].
const ERROR_CLIP_MM: f64 = 10.0;

/// Loss kinds of the breakdown, in drawing order, with their Okabe–Ito colours.
const LOSS_KINDS: [(&str, RGBColor); 7] = [
    ("servo-valve leakage", RGBColor(0, 114, 178)),
    ("pump leakage", RGBColor(230, 159, 0)),
    ("valve throttling", RGBColor(86, 180, 233)),
    ("relief", RGBColor(204, 121, 167)),
    ("check valves", RGBColor(0, 158, 115)),
    ("cylinder leakage", RGBColor(240, 228, 66)),
    ("stored energy change", RGBColor(120, 120, 120)),
];

fn loss_values(b: &model::circuits::books::Books) -> [f64; 7] {
    let l = &b.losses;
    [
        l.servo_valve_leakage,
        l.pump_leakage,
        l.valve_throttling,
        l.relief,
        l.check_valves,
        l.cylinder_leakage,
        b.stored_compression,
    ]
}

/// Stacks `vals` (positive up from 0, negative down) at category `i`.
fn stack(i: usize, vals: &[f64], colors: &[RGBColor], label: impl Fn(f64) -> Option<String>) -> Vec<Segment> {
    let (mut up, mut down) = (0.0, 0.0);
    let mut out = Vec::new();
    for (&v, &color) in vals.iter().zip(colors) {
        let (lo, hi) = if v >= 0.0 {
            up += v;
            (up - v, up)
        } else {
            down += v;
            (down, down - v)
        };
        out.push(Segment { i, lo, hi, color, inside: label(v) });
    }
    out
}

/// The comparison figures in `dir` (created): `positions.png`, `energy-time.png`,
/// `energy-bars.png`, `efficiency.png`, `losses.png`. Returns the files written.
pub fn compare_plots(dir: &Path, experiment: &str, c: &[crate::compare::Compared]) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)
        .map_err(|e| DesignError::Output { file: dir.to_path_buf(), message: format!("cannot create: {e}") })?;
    let mut out = Vec::new();
    let names: Vec<String> = c.iter().map(upper).collect();
    let time = "time [s]";

    // (1) Positions on the reference, and the tracking error.
    let path = dir.join("positions.png");
    write_png(&path, (1400, 1000), |root| {
        let (top, bottom) = root.split_vertically(560);
        let mut lines: Vec<Line> = c
            .iter()
            .map(|a| Line {
                label: upper(a),
                color: actuator_color(a.run.name),
                dashed: false,
                points: run_series(a, |s| s.x * 1e3),
            })
            .collect();
        if let Some(a) = c.first() {
            lines.push(Line {
                label: "reference x_ref".into(),
                color: BLACK,
                dashed: true,
                points: run_series(a, |s| s.x_ref * 1e3),
            });
        }
        let yr = range(lines.iter().flat_map(|l| l.points.iter().map(|p| p.1)));
        line_panel(
            &top,
            &format!("{experiment}: rod position against the reference"),
            time,
            "position x [mm]",
            &lines,
            yr,
        )?;
        let errs: Vec<Line> = c
            .iter()
            .map(|a| Line {
                label: format!("{} (RMSE {:.2} mm)", upper(a), a.run.x_rmse() * 1e3),
                color: actuator_color(a.run.name),
                dashed: false,
                points: run_series(a, |s| (s.x_ref - s.x) * 1e3),
            })
            .collect();
        // The step transients reach tens of mm; the axis shows the holds and the ramp.
        let (lo, hi) = range(errs.iter().flat_map(|l| l.points.iter().map(|p| p.1)));
        let (lo, hi) = (lo.max(-ERROR_CLIP_MM), hi.min(ERROR_CLIP_MM));
        let title = format!("tracking error (axis limited to ±{ERROR_CLIP_MM:.0} mm: step transients leave it)");
        line_panel(&bottom, &title, time, "x_ref − x [mm]", &errs, (lo, hi))
    })?;
    out.push(path);

    // (2) Cumulative energies against time, one panel per kind, shared scale.
    let path = dir.join("energy-time.png");
    let kinds: [(&str, &str, EnergyOf); 3] = [
        ("input energy E_in", "E_in", |i, _| i),
        ("output energy E_out", "E_out", |_, o| o),
        ("dissipated energy E_diss = E_in − E_out", "E_diss", |i, o| i - o),
    ];
    let per_kind: Vec<Vec<Line>> = kinds
        .iter()
        .map(|(_, _, f)| {
            c.iter()
                .map(|a| {
                    let mut points = run_series(a, |s| f(s.e_in, s.e_out) / 1e3);
                    let b = &a.run.books;
                    points.push((end_time(a), f(b.e_in, b.e_out) / 1e3));
                    Line { label: upper(a), color: actuator_color(a.run.name), dashed: false, points }
                })
                .collect()
        })
        .collect();
    let (_, hi) = range(per_kind.iter().flatten().flat_map(|l| l.points.iter().map(|p| p.1)));
    let yr = (0.0, hi);
    write_png(&path, (1800, 620), |root| {
        for ((area, (title, short, _)), lines) in root.split_evenly((1, 3)).iter().zip(&kinds).zip(&per_kind) {
            line_panel(area, &format!("cumulative {title}"), time, &format!("{short} [kJ]"), lines, yr)?;
        }
        Ok(())
    })?;
    out.push(path);

    // (3) E_out + E_diss stacked to E_in per actuator.
    let path = dir.join("energy-bars.png");
    let (out_c, diss_c) = (RGBColor(86, 180, 233), RGBColor(230, 159, 0));
    let max_in = c.iter().map(|a| a.run.books.e_in / 1e3).fold(0.0, f64::max);
    write_png(&path, (1000, 700), |root| {
        let mut segs = Vec::new();
        let mut top = Vec::new();
        for (i, a) in c.iter().enumerate() {
            let b = &a.run.books;
            let vals = [b.e_out / 1e3, b.e_diss() / 1e3];
            let fits = |v: f64| if v > 0.06 * max_in { Some(format!("{v:.2} kJ")) } else { None };
            segs.extend(stack(i, &vals, &[out_c, diss_c], fits));
            top.push((i, b.e_in / 1e3, format!("E_in {:.2} kJ", b.e_in / 1e3)));
        }
        let legend =
            [("output E_out".to_string(), Mark::Box(out_c)), ("dissipated E_diss".to_string(), Mark::Box(diss_c))];
        bar_panel(
            root,
            &format!("{experiment}: energy per actuator (bar height = input energy E_in)"),
            "energy [kJ]",
            &names,
            &legend,
            &segs,
            &top,
            (0.0, 1.1 * max_in.max(1e-9)),
        )
    })?;
    out.push(path);

    // (4) Efficiency.
    let path = dir.join("efficiency.png");
    write_png(&path, (900, 650), |root| {
        let mut segs = Vec::new();
        let mut top = Vec::new();
        for (i, a) in c.iter().enumerate() {
            let eta = 100.0 * a.run.books.efficiency();
            segs.push(Segment { i, lo: 0.0, hi: eta, color: actuator_color(a.run.name), inside: None });
            top.push((i, eta, format!("{eta:.1} %")));
        }
        bar_panel(
            root,
            &format!("{experiment}: efficiency η = E_out / E_in"),
            "efficiency η [%]",
            &names,
            &[],
            &segs,
            &top,
            (0.0, 100.0),
        )
    })?;
    out.push(path);

    // (5) Losses by kind: absolute (kJ) and as a share of each actuator's total.
    let path = dir.join("losses.png");
    let colors: Vec<RGBColor> = LOSS_KINDS.iter().map(|k| k.1).collect();
    write_png(&path, (1700, 760), |root| {
        let legend: Vec<_> = LOSS_KINDS.iter().map(|(n, c)| (n.to_string(), Mark::Box(*c))).collect();
        let panels = header(root, &format!("{experiment}: where the energy is dissipated"), &legend)?;
        let halves = panels.split_evenly((1, 2));
        let mut segs = Vec::new();
        let mut top = Vec::new();
        let (mut hi, mut lo) = (0.0f64, 0.0f64);
        for (i, a) in c.iter().enumerate() {
            let v = loss_values(&a.run.books).map(|x| x / 1e3);
            let pos: f64 = v.iter().filter(|x| **x > 0.0).sum();
            hi = hi.max(pos);
            lo = lo.min(v.iter().filter(|x| **x < 0.0).sum());
            segs.extend(stack(i, &v, &colors, |_| None));
            top.push((i, pos, format!("{:.2} kJ", v.iter().sum::<f64>())));
        }
        bar_panel(
            &halves[0],
            "losses by kind [kJ]",
            "energy [kJ]",
            &names,
            &[],
            &segs,
            &top,
            (lo * 1.1, 1.1 * hi.max(1e-9)),
        )?;
        let mut segs = Vec::new();
        let mut lo = 0.0f64;
        for (i, a) in c.iter().enumerate() {
            let v = loss_values(&a.run.books);
            let total: f64 = v.iter().map(|x| x.abs()).sum::<f64>().max(1e-12);
            let share = v.map(|x| 100.0 * x / total);
            lo = lo.min(share.iter().filter(|x| **x < 0.0).sum());
            segs.extend(stack(i, &share, &colors, |s| if s.abs() >= 6.0 { Some(format!("{s:.0} %")) } else { None }));
        }
        bar_panel(
            &halves[1],
            "share of each actuator's losses [%]",
            "share [%]",
            &names,
            &[],
            &segs,
            &[],
            (lo.min(0.0) - 2.0, 102.0),
        )
    })?;
    out.push(path);
    Ok(out)
}
