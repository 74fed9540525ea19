//! The report (`--report DIR`): `DIR/report.md` with the tables of every file, and one
//! PNG per file and signal (`DIR/<file stem>-<signal>.png`): bench and model overlaid
//! on top, the error model − bench below, with axis labels and units.
//!
//! Plots are drawn with plotters' bitmap backend. Text uses the font embedded in the
//! binary ([`figure::font`]), so labels render on machines without system fonts
//! (CI containers). Units appear only
//! here: mm, bar, s.

use crate::metrics::FileResult;
use crate::{FileValidation, ValidateError};
use figure::axis::{fixed_label, tick_decimals};
use figure::font::{self as plot_font, FAMILY};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::display_scale as display;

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

/// A signal in display units, NaN left out, thinned for drawing: of every `step`
/// samples the lowest and the highest, in time order, so that a spike narrower than
/// the thinning still shows at its full height.
fn points(t: &[f64], v: &[f64], scale: f64, step: usize) -> Vec<(f64, f64)> {
    let pts: Vec<(f64, f64)> = t.iter().zip(v).filter(|(_, y)| y.is_finite()).map(|(&t, &y)| (t, y * scale)).collect();
    if step <= 1 {
        return pts;
    }
    let mut out = Vec::with_capacity(2 * pts.len() / step + 2);
    for c in pts.chunks(step) {
        let lo = c.iter().min_by(|a, b| a.1.total_cmp(&b.1)).copied();
        let hi = c.iter().max_by(|a, b| a.1.total_cmp(&b.1)).copied();
        if let (Some(lo), Some(hi)) = (lo, hi) {
            if lo.0 <= hi.0 {
                out.extend([lo, hi]);
            } else {
                out.extend([hi, lo]);
            }
        }
    }
    out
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

type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Draws `pts` as a line `width` (1 or 2) pixels wide. A wide polyline of plotters
/// joins its segments with mitres that shoot far outside the plot at the sharp
/// reversals of a pressure spike: two pixels are drawn as four one-pixel lines
/// offset by a pixel right, down and both.
fn polyline(c: &Chart<'_, '_>, pts: &[(f64, f64)], col: RGBColor, width: u32) -> Result<(), String> {
    if pts.len() < 2 {
        return Ok(());
    }
    let area = c.plotting_area().strip_coord_spec();
    let (bx, by) = area.get_base_pixel();
    let px: Vec<(i32, i32)> = pts.iter().map(|p| c.backend_coord(p)).map(|(x, y)| (x - bx, y - by)).collect();
    let offsets: &[(i32, i32)] = if width > 1 { &[(0, 0), (1, 0), (0, 1), (1, 1)] } else { &[(0, 0)] };
    for &(ox, oy) in offsets {
        let shifted: Vec<(i32, i32)> = px.iter().map(|&(x, y)| (x + ox, y + oy)).collect();
        area.draw(&PathElement::new(shifted, col.stroke_width(1))).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// A tick label with as many decimals as the label step of `lo..hi` (`n` labels)
/// needs; "0" rather than "-0.0".
fn tick(v: f64, lo: f64, hi: f64, n: usize) -> String {
    fixed_label(v, tick_decimals(lo, hi, n, 6))
}

fn style(c: &RGBColor) -> TextStyle<'_> {
    TextStyle::from((FAMILY, 15).into_font()).color(c).pos(Pos::new(HPos::Left, VPos::Center))
}

/// The legend strip under the title: a line sample and a text per entry, then
/// `note` (the scores), centred; nothing of it is drawn over the data.
fn legend(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    entries: &[(&str, RGBColor)],
    note: &str,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<_>| x.to_string();
    let black = BLACK;
    let grey = RGBColor(70, 70, 70);
    let mut widths = Vec::new();
    for (l, _) in entries {
        widths.push(34 + area.estimate_text_size(l, &style(&black)).map_err(e)?.0 as i32);
    }
    let note_w = if note.is_empty() { 0 } else { area.estimate_text_size(note, &style(&grey)).map_err(e)?.0 as i32 };
    let total = widths.iter().sum::<i32>() + 30 * widths.len() as i32 + note_w;
    let (w, h) = area.dim_in_pixel();
    let y = h as i32 / 2;
    let mut x = (w as i32 - total).max(0) / 2;
    for ((l, c), iw) in entries.iter().zip(&widths) {
        for dy in [0, 1] {
            area.draw(&PathElement::new(vec![(x, y + dy), (x + 26, y + dy)], c.stroke_width(1))).map_err(e)?;
        }
        area.draw(&Text::new(l.to_string(), (x + 34, y), style(&black))).map_err(e)?;
        x += iw + 30;
    }
    if !note.is_empty() {
        area.draw(&Text::new(note.to_string(), (x, y), style(&grey))).map_err(e)?;
    }
    Ok(())
}

/// Draws the overlay plot of one signal: bench and model on top, model − bench
/// below; the legend and `note` (the scores) in a strip under the title.
pub fn plot_signal(
    path: &Path,
    title: &str,
    name: &str,
    t: &[f64],
    bench: &[f64],
    model: &[f64],
    note: &str,
) -> Result<(), String> {
    plot_font::register();
    let (scale, unit) = display(name);
    let step = (t.len() / 3000).max(1);
    let b = points(t, bench, scale, step);
    let m = points(t, model, scale, step);
    let err: Vec<f64> = model.iter().zip(bench).map(|(m, b)| m - b).collect();
    let e = points(t, &err, scale, step);
    let t0 = t.first().copied().unwrap_or(0.0);
    let t1 = t.last().copied().unwrap_or(1.0).max(t0 + 1e-3);
    let root = BitMapBackend::new(path, (1400, 860)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let body = root.titled(title, (FAMILY, 22)).map_err(|e| e.to_string())?;
    let (strip, body) = body.split_vertically(30);
    let blue = RGBColor(0, 114, 178);
    let orange = RGBColor(213, 94, 0);
    let red = RGBColor(200, 30, 30);
    legend(&strip, &[("bench (measured)", blue), ("model (replayed)", orange)], note)?;
    let (top, bottom) = body.split_vertically(520);
    let (lo, hi) = range(&[&b, &m]);
    let light = RGBColor(225, 225, 225);
    let mut c = ChartBuilder::on(&top)
        .margin_left(12)
        .margin_right(24)
        .margin_top(8)
        .x_label_area_size(30)
        .y_label_area_size(90)
        .build_cartesian_2d(t0..t1, lo..hi)
        .map_err(|e| e.to_string())?;
    c.configure_mesh()
        .y_desc(format!("{name} [{unit}]"))
        .x_labels(14)
        .y_labels(10)
        .x_label_formatter(&|v| tick(*v, t0, t1, 14))
        .y_label_formatter(&|v| tick(*v, lo, hi, 10))
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .bold_line_style(light)
        .light_line_style(WHITE)
        .draw()
        .map_err(|e| e.to_string())?;
    polyline(&c, &b, blue, 2)?;
    polyline(&c, &m, orange, 1)?;
    let (elo, ehi) = range(&[&e, &[(t0, 0.0)]]);
    let mut c2 = ChartBuilder::on(&bottom)
        .margin_left(12)
        .margin_right(24)
        .margin_top(6)
        .margin_bottom(6)
        .x_label_area_size(45)
        .y_label_area_size(90)
        .build_cartesian_2d(t0..t1, elo..ehi)
        .map_err(|e| e.to_string())?;
    c2.configure_mesh()
        .x_desc("time t [s]")
        .y_desc(format!("model − bench [{unit}]"))
        .x_labels(14)
        .y_labels(6)
        .x_label_formatter(&|v| tick(*v, t0, t1, 14))
        .y_label_formatter(&|v| tick(*v, elo, ehi, 6))
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .bold_line_style(light)
        .light_line_style(WHITE)
        .draw()
        .map_err(|e| e.to_string())?;
    c2.draw_series(LineSeries::new([(t0, 0.0), (t1, 0.0)], BLACK.stroke_width(1))).map_err(|e| e.to_string())?;
    polyline(&c2, &e, red, 1)?;
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}

/// Writes the plots of one file into `dir`; returns (signal, file name) pairs.
pub fn plots(dir: &Path, v: &FileValidation) -> Result<Vec<(String, String)>, ValidateError> {
    let stem = stem(&v.result.file);
    let mut out = Vec::new();
    for (name, sm) in &v.result.signals.0 {
        let (Some(b), Some(m)) = (v.aligned.signal(name), v.sim.signal(name)) else { continue };
        let file = format!("{stem}-{name}.png");
        let path = dir.join(&file);
        let title = format!("{} — {name}: bench and model, rig {}", v.result.file, v.result.rig);
        let (k, u) = display(name);
        let note = format!(
            "RMSE {:.3} {u}, fit {} %, max |error| {:.3} {u}, {:.2} % outside the tube",
            sm.rmse * k,
            opt(sm.fit, 1.0, 1),
            sm.max_abs * k,
            sm.tube_outside * 100.0
        );
        plot_signal(&path, &title, name, &v.sim.t, b, m, &note)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_the_spikes() {
        let t: Vec<f64> = (0..1000).map(|k| k as f64 * 1e-3).collect();
        let mut v = vec![1e5; 1000];
        v[503] = 50e5;
        v[700] = -20e5;
        let p = points(&t, &v, 1e-5, 10);
        assert!(p.len() <= 200);
        let max = p.iter().map(|q| q.1).fold(f64::NEG_INFINITY, f64::max);
        let min = p.iter().map(|q| q.1).fold(f64::INFINITY, f64::min);
        assert!((max - 50.0).abs() < 1e-9 && (min + 20.0).abs() < 1e-9, "{max} {min}");
        assert!(p.windows(2).all(|w| w[0].0 <= w[1].0));
    }

    #[test]
    fn draws_a_signal_plot() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.png");
        let t: Vec<f64> = (0..20_000).map(|k| k as f64 * 1e-3).collect();
        let b: Vec<f64> = t.iter().map(|t| if *t > 10.0 { 0.1 } else { 0.05 }).collect();
        let m: Vec<f64> = b.iter().enumerate().map(|(k, x)| if k == 9_990 { f64::NAN } else { x + 1e-3 }).collect();
        plot_signal(&path, "test", "x", &t, &b, &m, "RMSE 1 mm").unwrap();
        assert_eq!(&std::fs::read(&path).unwrap()[1..4], b"PNG");
        // Constant and empty signals draw too.
        plot_signal(&path, "test", "p_A", &t, &vec![1e5; t.len()], &vec![1e5; t.len()], "").unwrap();
        plot_signal(&path, "test", "p_A", &[], &[], &[], "").unwrap();
    }

    #[test]
    fn tick_labels_have_the_decimals_of_their_step() {
        assert_eq!(tick(0.5, -1.0, 1.0, 6), "0.5");
        assert_eq!(tick(-0.0001, -1.0, 1.0, 6), "0");
        assert_eq!(tick(100.0, 0.0, 150.0, 10), "100");
    }
}
