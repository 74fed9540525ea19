//! `identify flow-coefficient`: the equivalent flow coefficient of each valve and
//! flow direction, `q = k_v·√Δp` (MODEL.md §2), from steady windows of the flow
//! bench (flow `q_m` set by a throttle, pressures `p_v1`, `p_v2` across the open
//! valve under test).
//!
//! Per window: steady levels of `q_m` and `Δp` (upstream − downstream by the
//! window's `direction`). Per valve and direction: weighted least squares of
//! `q = k_v·√Δp` through the origin (weights 1/σ², σ² = se(q)² + (k_v/(2√Δp))²·se(Δp)²),
//! and, as a flow-regime check, the exponent `n` of `q ∝ Δp^n` from a weighted
//! line in log–log (turbulent orifice: n = 0.5; a warning when it is off by more
//! than 0.05 and three standard errors). Implied quantities with the rig's valve
//! geometry: `c_d = k_v / (A_v,max·√(2/ρ))` and `A_v = (k_v/c_d,rig)·√(ρ/2)`.

use crate::error::{IdentifyError, Result};
use crate::input::{label, phase_valve, window, Dataset};
use crate::plot::{fit_grid, Labels, Panel, Series};
use crate::stats::{fit_line, steady_part, wls, Steady};
use config::rigwrite::{sig, Change, RigEdit};
use model::rig::Valve;
use model::Channel;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::Path;

/// One steady window of the flow bench.
#[derive(Debug, Clone)]
pub struct Point {
    /// Phase name.
    pub window: String,
    /// Pressure drop in the flow direction [Pa].
    pub dp: f64,
    /// Its standard error [Pa].
    pub se_dp: f64,
    /// Flow [m³/s].
    pub q: f64,
    /// Its standard error [m³/s].
    pub se_q: f64,
}

/// Fit of one valve in one direction.
#[derive(Debug, Clone)]
pub struct DirFit {
    /// Flow coefficient k_v [m³/(s·Pa^0.5)].
    pub k_v: f64,
    /// Its standard error.
    pub se_k_v: f64,
    /// Implied discharge coefficient with the rig's A_v,max.
    pub c_d: f64,
    /// Implied maximum opening area with the rig's c_d [m²].
    pub a_v: f64,
    /// Exponent of q ∝ Δp^n.
    pub n: f64,
    /// Its standard error (NaN with fewer than three points).
    pub se_n: f64,
    /// Points used.
    pub points: Vec<Point>,
    /// Relative RMS of the flow residuals.
    pub rel_rmse: f64,
    /// Reduced χ² of the k_v fit (≈ 1 when the windows scatter as their errors say).
    pub chi2_red: f64,
}

/// Both directions of one valve.
#[derive(Debug, Clone, Default)]
pub struct ValveFit {
    /// Flow 1 → 2.
    pub d12: Option<DirFit>,
    /// Flow 2 → 1.
    pub d21: Option<DirFit>,
}

/// The result of `identify flow-coefficient`.
#[derive(Debug, Clone)]
pub struct Report {
    /// Per valve name.
    pub valves: BTreeMap<String, ValveFit>,
    /// Warnings.
    pub warnings: Vec<String>,
}

fn fit_dir(
    points: Vec<Point>,
    valve: Valve,
    forward: bool,
    ds: &Dataset,
    warnings: &mut Vec<String>,
) -> Option<DirFit> {
    let label = format!("{} {}", valve.name(), if forward { "1→2" } else { "2→1" });
    if points.is_empty() {
        return None;
    }
    let sq: Vec<f64> = points.iter().map(|p| p.dp.sqrt()).collect();
    let q: Vec<f64> = points.iter().map(|p| p.q).collect();
    // k_v through the origin; effective variance iterated once from the first fit.
    let mut k = q.iter().zip(&sq).map(|(a, b)| a * b).sum::<f64>() / sq.iter().map(|b| b * b).sum::<f64>();
    let mut cov_k = 0.0;
    let mut chi2 = f64::NAN;
    let mut res = vec![0.0; q.len()];
    for _ in 0..3 {
        let w: Vec<f64> = points
            .iter()
            .zip(&sq)
            .map(|(p, s)| 1.0 / (p.se_q.powi(2) + (k / (2.0 * s)).powi(2) * p.se_dp.powi(2)).max(1e-300))
            .collect();
        let xs: Vec<Vec<f64>> = sq.iter().map(|s| vec![*s]).collect();
        if points.len() >= 2 {
            let f = wls(&xs, &q, &w)?;
            k = f.beta[0];
            cov_k = f.cov.clone()[(0, 0)];
            chi2 = f.chi2_red;
            res = f.residuals;
        } else {
            cov_k = 1.0 / (w[0] * sq[0] * sq[0]);
            res = vec![0.0];
        }
    }
    if chi2 > 4.0 {
        warnings.push(format!(
            "{label}: the windows scatter {:.1}× more than their noise allows (χ²_red = {chi2:.1}): q = k_v·√Δp does not \
             describe them exactly (laminar share at low Δp, drift); the standard error covers the noise only",
            chi2.sqrt()
        ));
    }
    if points.len() < 3 {
        warnings.push(format!("{label}: only {} steady windows; the standard error is unreliable", points.len()));
    }
    // Flow-regime check in log–log.
    let (n, se_n) = if points.len() >= 3 {
        let xs: Vec<Vec<f64>> = points.iter().map(|p| vec![1.0, p.dp.ln()]).collect();
        let ys: Vec<f64> = points.iter().map(|p| p.q.ln()).collect();
        let w: Vec<f64> = points
            .iter()
            .map(|p| 1.0 / ((p.se_q / p.q).powi(2) + (0.5 * p.se_dp / p.dp).powi(2)).max(1e-300))
            .collect();
        match wls(&xs, &ys, &w) {
            Some(f) => (f.beta[1], f.cov.clone()[(1, 1)].sqrt()),
            None => (f64::NAN, f64::NAN),
        }
    } else {
        (f64::NAN, f64::NAN)
    };
    if n.is_finite() && (n - 0.5).abs() > 0.05 && (n - 0.5).abs() > 3.0 * se_n {
        warnings.push(format!(
            "{label}: q ∝ Δp^{n:.3} (± {se_n:.3}), not the turbulent-orifice 0.5: laminar or cavitating flow, or a \
             leaking bypass; k_v describes these data only roughly"
        ));
    }
    let p = ds.rig.rig.valve(valve);
    let rho = ds.rig.rig.fluid.density;
    let c_d = k / (p.max_area() * (2.0 / rho).sqrt());
    let cd_rig = if forward { p.c_d12 } else { p.c_d21 };
    let a_v = k / cd_rig * (rho / 2.0).sqrt();
    let qm = q.iter().sum::<f64>() / q.len() as f64;
    let rel_rmse = (res.iter().map(|r| r * r).sum::<f64>() / q.len() as f64).sqrt() / qm;
    Some(DirFit { k_v: k, se_k_v: cov_k.max(0.0).sqrt(), c_d, a_v, n, se_n, points, rel_rmse, chi2_red: chi2 })
}

/// The flow meter against the bench's set flow: every window's q/q_set off by the same
/// amount (> 1 %, scatter under a third of it) points at the meter's gain — a tare
/// removes only its zero — or at the bench's flow setting; k_v scales with the meter.
fn meter_gain_warning(ratio: &[f64]) -> Option<String> {
    if ratio.len() < 3 {
        return None;
    }
    let (m, sd) = crate::stats::mean_std(ratio);
    ((m - 1.0).abs() > 0.01 && sd < (m - 1.0).abs() / 3.0).then(|| {
        format!(
            "the flow meter reads {:+.2} % (scatter {:.2} %) against the bench's set flow q_set in all {} windows: \
             its gain is off (a tare removes only its zero) or the bench's flow setting is; every k_v scales with the \
             meter's gain, so check its calibration",
            100.0 * (m - 1.0),
            100.0 * sd,
            ratio.len()
        )
    })
}

/// Runs the identification over all flow-coefficient windows.
pub fn identify(ds: &Dataset) -> Result<Report> {
    let file = ds.file().to_path_buf();
    let phases = ds.phases("flow-coefficient")?;
    let mut warnings = Vec::new();
    // Keyed by name: the report lists valves in name order.
    let mut groups: BTreeMap<(String, bool), (Valve, Vec<Point>)> = BTreeMap::new();
    // Measured flow over the bench's set flow, per window: the flow meter's gain check.
    let mut meter_ratio = Vec::new();
    for ph in &phases {
        let valve = phase_valve(&file, ph)?;
        let forward = match ph.str("direction") {
            Some("12") => true,
            Some("21") => false,
            other => {
                return Err(IdentifyError::input(
                    &file,
                    format!("window {} data.direction", label(ph)),
                    format!("{other:?}, expected \"12\" or \"21\""),
                ))
            }
        };
        let w = window(
            &ds.rec.sensors,
            ph,
            &[Channel::ValvePort1, Channel::ValvePort2, Channel::FlowMeter].map(Channel::name),
        )?;
        let dp: Vec<f64> = w.cols[0].iter().zip(&w.cols[1]).map(|(a, b)| if forward { a - b } else { b - a }).collect();
        let q = &w.cols[2];
        let r = match steady_part(&w.t, &[(&dp, Steady::Level), (q, Steady::Level)]) {
            Ok(r) => r,
            Err(n) => {
                warnings.push(format!("window {}: no steady part ({n} samples); skipped", label(ph)));
                continue;
            }
        };
        let fd = fit_line(&w.t[r.clone()], &dp[r.clone()], false);
        let fq = fit_line(&w.t[r.clone()], &q[r.clone()], false);
        if fd.level <= 5.0 * fd.se_level || fq.level <= 5.0 * fq.se_level {
            warnings.push(format!(
                "window {}: no flow or no pressure drop distinguishable from noise (Δp = {:.3} bar, q = {:.3} L/min); \
                 skipped",
                label(ph),
                fd.level / 1e5,
                fq.level * 6e4
            ));
            continue;
        }
        if let Some(q_set) = ph.f64("q_set").filter(|q| *q > 0.0) {
            meter_ratio.push(fq.level / q_set);
        }
        groups.entry((valve.name().to_string(), forward)).or_insert_with(|| (valve, Vec::new())).1.push(Point {
            window: label(ph),
            dp: fd.level,
            se_dp: fd.se_level.max(1e-9),
            q: fq.level,
            se_q: fq.se_level.max(1e-15),
        });
    }
    if let Some(w) = meter_gain_warning(&meter_ratio) {
        warnings.push(w);
    }
    let mut valves: BTreeMap<String, ValveFit> = BTreeMap::new();
    for ((name, forward), (valve, pts)) in groups {
        let f = fit_dir(pts, valve, forward, ds, &mut warnings);
        let e = valves.entry(name).or_default();
        if forward {
            e.d12 = f;
        } else {
            e.d21 = f;
        }
    }
    for (name, v) in &valves {
        if v.d12.is_none() {
            warnings.push(format!("{name}: no usable window with flow 1→2"));
        }
        if v.d21.is_none() {
            warnings.push(format!("{name}: no usable window with flow 2→1"));
        }
    }
    if valves.values().all(|v| v.d12.is_none() && v.d21.is_none()) {
        return Err(IdentifyError::input(
            file,
            "flow-coefficient windows",
            format!("no window gave a steady flow and pressure drop: {}", warnings.join("; ")),
        ));
    }
    Ok(Report { valves, warnings })
}

impl crate::Report for Report {
    /// The `--json` object.
    fn to_json(&self) -> Value {
        let mut m = serde_json::Map::new();
        for (name, v) in &self.valves {
            let mut o = serde_json::Map::new();
            for (suffix, d) in [("12", &v.d12), ("21", &v.d21)] {
                if let Some(d) = d {
                    o.insert(format!("k_v_{suffix}"), json!(d.k_v));
                    o.insert(format!("stderr_{suffix}"), json!(d.se_k_v));
                    o.insert(format!("c_d_{suffix}"), json!(d.c_d));
                    o.insert(format!("A_v_{suffix}"), json!(d.a_v));
                    o.insert(format!("n_{suffix}"), if d.n.is_finite() { json!(d.n) } else { Value::Null });
                    o.insert(format!("points_{suffix}"), json!(d.points.len()));
                }
            }
            m.insert(name.clone(), Value::Object(o));
        }
        json!({ "valves": m, "warnings": self.warnings })
    }

    /// Human-readable report.
    fn text(&self) -> String {
        let mut s = String::new();
        for (name, v) in &self.valves {
            for (lab, d) in [("1→2", &v.d12), ("2→1", &v.d21)] {
                if let Some(d) = d {
                    s += &format!(
                        "{name} {lab}: k_v = {:.4e} ± {:.2e} m³/(s·Pa^0.5) ({} windows, {:.2} L/min at 20 bar), \
                         c_d = {:.3}, A_v = {:.3} mm², n = {:.3}\n",
                        d.k_v,
                        d.se_k_v,
                        d.points.len(),
                        d.k_v * 20e5f64.sqrt() * 6e4,
                        d.c_d,
                        d.a_v * 1e6,
                        d.n
                    );
                }
            }
        }
        for w in &self.warnings {
            s += &format!("warning: {w}\n");
        }
        s
    }

    /// Plot q against Δp: one panel per valve (small multiples), each with both
    /// directions' measured points and fitted curves, residuals below.
    fn plot(&self, path: &Path) -> Result<()> {
        let mut panels = Vec::new();
        for (name, v) in &self.valves {
            let mut series = Vec::new();
            for (lab, d) in [("1→2", &v.d12), ("2→1", &v.d21)] {
                let Some(d) = d else { continue };
                let dmax = d.points.iter().map(|p| p.dp).fold(0.0, f64::max);
                series.push(Series {
                    label: lab.into(),
                    note: format!("k_v = {:.4e} m³/(s·√Pa), c_d = {:.3}", d.k_v, d.c_d),
                    points: d.points.iter().map(|p| (p.dp / 1e5, p.q * 6e4)).collect(),
                    curve: (0..=100)
                        .map(|k| dmax * k as f64 / 100.0)
                        .map(|dp| (dp / 1e5, d.k_v * dp.sqrt() * 6e4))
                        .collect(),
                    residuals: d.points.iter().map(|p| (p.dp / 1e5, (p.q - d.k_v * p.dp.sqrt()) * 6e4)).collect(),
                });
            }
            panels.push(Panel { title: name.clone(), series });
        }
        let l = Labels {
            title: "Valve flow coefficient: q = k_v·√Δp per valve and flow direction",
            x: "pressure drop Δp [bar]",
            y: "flow q [L/min]",
            residual: "resid. [L/min]",
        };
        fit_grid(path, &l, &panels)
    }

    /// Writes c_d12 / c_d21 per valve (a per-valve override `[valves.V_PA]`), so
    /// the model reproduces the measured k_v with the rig's opening geometry.
    fn write_rig_reporting(&self, path: &Path, _: &mut crate::Progress<'_>) -> Result<Vec<Change>> {
        let mut e = RigEdit::open(path)?;
        for (name, v) in &self.valves {
            for (key, d) in [("c_d12", &v.d12), ("c_d21", &v.d21)] {
                if let Some(d) = d {
                    let c = sig(d.c_d, 4).parse::<f64>().unwrap_or(d.c_d);
                    e.set(&["valves", name], key, toml_edit::Value::from(c));
                }
            }
        }
        Ok(e.save()?)
    }
}
