//! The report (`--report DIR`): `DIR/report.md` with the tables of every file, and one
//! PNG per file and signal (`DIR/<file stem>-<signal>.png`): bench and model overlaid
//! on top, the error model − bench below, with axis labels and units.
//!
//! Plots are drawn with plotters' bitmap backend. Text uses the font embedded in the
//! binary ([`bench::plot_font`]), so labels render on machines without system fonts
//! (CI containers). Units appear only
//! here: mm, bar, s.

use crate::metrics::FileResult;
use crate::{FileValidation, ValidateError};
use bench::plot_font::{self, FAMILY};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Display scale and unit of a signal.
fn display(name: &str) -> (f64, &'static str) {
    if name == "x" {
        (1e3, "mm")
    } else {
        (1e-5, "bar")
    }
}

fn opt(v: Option<f64>, scale: f64, digits: usize) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{:.*}", digits, v * scale),
        Some(_) => "∞".into(),
        None => "—".into(),
    }
}

/// A file-name-safe stem of a recording path.
pub fn stem(file: &str) -> String {
    let s = Path::new(file).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "recording".into());
    s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' { c } else { '_' }).collect()
}

/// The Markdown section of one file (tables only).
pub fn markdown(r: &FileResult, plots: &[(String, String)]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "## {}\n", r.file);
    let _ = writeln!(
        s,
        "Rig `{}`, experiment `{}`, mode `{}`, {} samples ({:.1} s), replay {:.2} s wall, {} solver steps.\n",
        r.rig,
        r.experiment.as_deref().unwrap_or("?"),
        r.mode.as_str(),
        r.samples,
        r.duration,
        r.replay.wall_time,
        r.replay.solver_steps
    );
    if r.violations.is_empty() {
        s.push_str("**Passed** (no limit violated).\n\n");
    } else {
        let _ = writeln!(s, "**Failed**: {} limit(s) violated:\n", r.violations.len());
        for v in &r.violations {
            let _ = writeln!(s, "- {}", v.message);
        }
        s.push('\n');
    }
    s.push_str("| signal | RMSE | fit [%] | max abs error | outside tube |\n|---|---:|---:|---:|---:|\n");
    for (name, m) in &r.signals.0 {
        let (k, u) = display(name);
        let _ = writeln!(
            s,
            "| {name} | {:.3} {u} | {} | {:.3} {u} | {:.2} % |",
            m.rmse * k,
            opt(m.fit, 1.0, 2),
            m.max_abs * k,
            m.tube_outside * 100.0
        );
    }
    if !r.steps.is_empty() {
        s.push_str(
            "\n| step | start delay [ms] model / bench | settling 2 % [s] model / bench | overshoot [mm] model / bench | steady-state error [mm] model / bench |\n|---|---|---|---|---|\n",
        );
        for st in &r.steps {
            let (m, b) = (&st.model, &st.bench);
            let _ = writeln!(
                s,
                "| {:.2} s: {:.1} → {:.1} mm | {} / {} | {} / {} | {:.2} / {:.2} | {} / {} |",
                st.t,
                st.from * 1e3,
                st.to * 1e3,
                opt(m.start_delay, 1e3, 0),
                opt(b.start_delay, 1e3, 0),
                opt(m.settling_time, 1.0, 2),
                opt(b.settling_time, 1.0, 2),
                m.overshoot * 1e3,
                b.overshoot * 1e3,
                opt(m.steady_state_error, 1e3, 3),
                opt(b.steady_state_error, 1e3, 3),
            );
        }
    }
    if !r.holds.is_empty() {
        s.push_str("\n| hold | reference [mm] | steady-state error [mm] model | bench |\n|---|---:|---:|---:|\n");
        for h in &r.holds {
            let _ = writeln!(
                s,
                "| {:.1}–{:.1} s | {:.1} | {} | {} |",
                h.start,
                h.end,
                h.reference * 1e3,
                opt(Some(h.model), 1e3, 3),
                opt(Some(h.bench), 1e3, 3)
            );
        }
    }
    if !r.valve_switchings.0.is_empty() {
        s.push_str("\n| valve | switchings bench | model |\n|---|---:|---:|\n");
        for (v, sw) in &r.valve_switchings.0 {
            let _ = writeln!(s, "| {v} | {} | {} |", sw.bench, sw.model);
        }
        if let Some(c) = r.command_match {
            let _ = writeln!(s, "\nIdentical commands on {:.1} % of the ticks.", c * 100.0);
        }
    }
    s.push_str("\n| energy | E_in [kJ] | E_out [kJ] | E_diss [kJ] | η [%] |\n|---|---:|---:|---:|---:|\n");
    let row = |s: &mut String, who: &str, e: &crate::metrics::EnergyFigures| {
        let _ = writeln!(
            s,
            "| {who} | {:.3} | {:.3} | {:.3} | {:.1} |",
            e.e_in / 1e3,
            e.e_out / 1e3,
            e.e_diss / 1e3,
            e.eta * 100.0
        );
    };
    match &r.energy.bench {
        Some(b) => row(&mut s, "bench (estimated)", b),
        None => s.push_str("| bench | — | — | — | — |\n"),
    }
    row(&mut s, "model", &r.energy.model);
    if !r.notes.is_empty() {
        s.push_str("\nNotes:\n\n");
        for n in &r.notes {
            let _ = writeln!(s, "- {n}");
        }
    }
    if !plots.is_empty() {
        s.push('\n');
        for (name, file) in plots {
            let _ = writeln!(s, "![{name}: bench and model, error below]({file})\n");
        }
    }
    s
}

/// Every `step`-th point of a signal in display units, NaN left out.
fn points(t: &[f64], v: &[f64], scale: f64, step: usize) -> Vec<(f64, f64)> {
    t.iter().zip(v).step_by(step.max(1)).filter(|(_, y)| y.is_finite()).map(|(&t, &y)| (t, y * scale)).collect()
}

fn range(pts: &[&[(f64, f64)]]) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in pts {
        for &(_, y) in p.iter() {
            lo = lo.min(y);
            hi = hi.max(y);
        }
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

/// Draws the overlay plot of one signal.
pub fn plot_signal(
    path: &Path,
    title: &str,
    name: &str,
    t: &[f64],
    bench: &[f64],
    model: &[f64],
) -> Result<(), String> {
    plot_font::register();
    let (scale, unit) = display(name);
    let step = (t.len() / 6000).max(1);
    let b = points(t, bench, scale, step);
    let m = points(t, model, scale, step);
    let err: Vec<f64> = model.iter().zip(bench).map(|(m, b)| m - b).collect();
    let e = points(t, &err, scale, step);
    let t0 = t.first().copied().unwrap_or(0.0);
    let t1 = t.last().copied().unwrap_or(1.0).max(t0 + 1e-3);
    let root = BitMapBackend::new(path, (1400, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (top, bottom) = root.split_vertically(520);
    let (lo, hi) = range(&[&b, &m]);
    let mut c = ChartBuilder::on(&top)
        .caption(title, (FAMILY, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(t0..t1, lo..hi)
        .map_err(|e| e.to_string())?;
    c.configure_mesh()
        .x_desc("t [s]")
        .y_desc(format!("{name} [{unit}]"))
        .label_style((FAMILY, 14))
        .draw()
        .map_err(|e| e.to_string())?;
    let blue = RGBColor(31, 119, 180);
    let orange = RGBColor(255, 127, 14);
    c.draw_series(LineSeries::new(b, blue.stroke_width(2)))
        .map_err(|e| e.to_string())?
        .label("bench")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], blue.stroke_width(2)));
    c.draw_series(LineSeries::new(m, orange.stroke_width(1)))
        .map_err(|e| e.to_string())?
        .label("model")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], orange.stroke_width(2)));
    c.configure_series_labels()
        .label_font((FAMILY, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    let (elo, ehi) = range(&[&e]);
    let mut c2 = ChartBuilder::on(&bottom)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(t0..t1, elo..ehi)
        .map_err(|e| e.to_string())?;
    c2.configure_mesh()
        .x_desc("t [s]")
        .y_desc(format!("model − bench [{unit}]"))
        .label_style((FAMILY, 14))
        .draw()
        .map_err(|e| e.to_string())?;
    c2.draw_series(LineSeries::new(e, RED.stroke_width(1))).map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}

/// Writes the plots of one file into `dir`; returns (signal, file name) pairs.
pub fn plots(dir: &Path, v: &FileValidation) -> Result<Vec<(String, String)>, ValidateError> {
    let stem = stem(&v.result.file);
    let mut out = Vec::new();
    for (name, _) in &v.result.signals.0 {
        let (Some(b), Some(m)) = (v.aligned.signal(name), v.sim.signal(name)) else { continue };
        let file = format!("{stem}-{name}.png");
        let path = dir.join(&file);
        let title = format!("{} — {name}, rig {}", v.result.file, v.result.rig);
        plot_signal(&path, &title, name, &v.sim.t, b, m)
            .map_err(|message| ValidateError::Report { file: path.clone(), message })?;
        out.push((name.clone(), file));
    }
    Ok(out)
}

/// Writes `DIR/report.md` for the files (their plots already drawn, see [`plots`]).
pub fn write_markdown(dir: &Path, sections: &[String], passed: usize, failed: usize) -> Result<PathBuf, ValidateError> {
    let path = dir.join("report.md");
    let mut s = String::from("# Validation report\n\n");
    let _ = writeln!(s, "{passed} passed, {failed} failed.\n");
    for sec in sections {
        s.push_str(sec);
        s.push('\n');
    }
    std::fs::write(&path, s).map_err(|e| ValidateError::Report { file: path.clone(), message: e.to_string() })?;
    Ok(path)
}
