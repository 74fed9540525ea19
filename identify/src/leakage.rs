//! `identify pump-leakage`: displacement and internal leakage of each pump from the
//! delivered flow against the outlet pressure (MODEL.md §2, §7).
//!
//! Each `pump-leakage` window (one pump alone at its speed, the outlet pressure
//! held by a pressure-setting valve) gives a steady pressure rise `Δp` (outlet
//! `p_1|p_2|p_3` minus `p_T` when recorded) and delivered flow `q` (`q_m`). Per pump,
//! `q = D·n − k·Δp` is fitted by weighted linear least squares with both `D` and `k`
//! free (the nominal `D` from the phase data is reported beside the fit, never
//! imposed), with the effective variance of each window (flow noise plus the flow
//! change its pressure noise causes). The speed `n` is the `n_p` channel when
//! recorded, else the phase's `speed`.

use crate::error::{IdentifyError, Result};
use crate::input::{label, window, Dataset};
use crate::plot::{fit_plot, Labels, Series};
use crate::stats::{fit_line, steady_part, wls, Steady};
use config::rigwrite::{quantity, sig, Change, RigEdit};
use model::Channel;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::Path;

/// One steady window.
#[derive(Debug, Clone)]
pub struct Point {
    /// Window label.
    pub window: String,
    /// Pressure rise [Pa].
    pub dp: f64,
    /// Its standard error [Pa].
    pub se_dp: f64,
    /// Delivered flow [m³/s].
    pub q: f64,
    /// Its standard error [m³/s].
    pub se_q: f64,
    /// Pump speed [rev/s].
    pub n: f64,
}

/// The fit of one pump.
#[derive(Debug, Clone)]
pub struct PumpFit {
    /// Pump number (1-based, as in the phase data).
    pub pump: u32,
    /// Fitted displacement D [m³/rev].
    pub d: f64,
    /// Leakage coefficient k [m³/(s·Pa)].
    pub k: f64,
    /// Standard errors of D and k.
    pub se: (f64, f64),
    /// Correlation of D and k.
    pub corr: f64,
    /// Nominal displacement from the phase data [m³/rev].
    pub d_nominal: Option<f64>,
    /// Windows used.
    pub points: Vec<Point>,
    /// Reduced χ² of the fit.
    pub chi2_red: f64,
}

impl PumpFit {
    /// Volumetric efficiency at a window: delivered over theoretical flow (fitted D).
    pub fn eta_v(&self, p: &Point) -> f64 {
        p.q / (self.d * p.n)
    }
}

/// The result of `identify pump-leakage`.
#[derive(Debug, Clone)]
pub struct Report {
    /// Per pump number.
    pub pumps: BTreeMap<u32, PumpFit>,
    /// Warnings.
    pub warnings: Vec<String>,
    /// Write-back writes the leakage as a table (pressure → leakage flow) instead of
    /// a coefficient (`--table`; off after [`identify`]).
    pub write_table: bool,
}

/// Every pump's D off its nominal by the same ratio (each > 1 %, the same sign, within
/// 1 % of each other): one cause common to all pumps is likelier than pumps worn alike —
/// the flow meter's gain, which a tare cannot see. D and k scale with it.
fn common_displacement_warning(pumps: &std::collections::BTreeMap<u32, PumpFit>) -> Option<String> {
    let r: Vec<f64> = pumps.values().filter_map(|p| p.d_nominal.map(|dn| p.d / dn - 1.0)).collect();
    if r.len() < 2 {
        return None;
    }
    let (lo, hi) = r.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    let same = (lo > 0.01 || hi < -0.01) && hi - lo < 0.01;
    same.then(|| {
        format!(
            "every pump's D is {:+.2} to {:+.2} % off its nominal: a common cause — most likely the flow meter's gain \
             (a tare removes only its zero) — rather than {} pumps worn alike; D and k scale with the meter's gain, \
             so check its calibration",
            100.0 * lo,
            100.0 * hi,
            r.len()
        )
    })
}

/// Runs the identification.
pub fn identify(ds: &Dataset) -> Result<Report> {
    let file = ds.file().to_path_buf();
    let phases = ds.phases("pump-leakage")?;
    let has_pt = ds.rec.sensors.f64(Channel::Tank.name()).is_some();
    let has_np = ds.rec.sensors.f64(Channel::PumpSpeed.name()).is_some();
    let mut warnings = Vec::new();
    let mut groups: BTreeMap<u32, (Option<f64>, Vec<Point>)> = BTreeMap::new();
    for ph in &phases {
        let pump = match ph.f64("pump") {
            Some(p) if [1.0, 2.0, 3.0].contains(&p) => p as u32,
            other => {
                return Err(IdentifyError::input(
                    &file,
                    format!("window {} data.pump", label(ph)),
                    format!("{other:?}, expected 1, 2 or 3"),
                ))
            }
        };
        let outlet = Channel::PUMP_OUTLETS[pump as usize - 1].name();
        let mut chans: Vec<&str> = vec![outlet, Channel::FlowMeter.name()];
        if has_pt {
            chans.push(Channel::Tank.name());
        }
        if has_np {
            chans.push(Channel::PumpSpeed.name());
        }
        let speed = ph.f64("speed");
        if !has_np && !speed.is_some_and(|s| s.is_finite() && s > 0.0) {
            return Err(IdentifyError::input(
                &file,
                format!("window {} data.speed", label(ph)),
                "no positive pump speed [rev/s] in the phase data and no n_p channel",
            ));
        }
        let w = window(&ds.rec.sensors, ph, &chans)?;
        let dp: Vec<f64> = (0..w.t.len()).map(|i| w.cols[0][i] - if has_pt { w.cols[2][i] } else { 0.0 }).collect();
        let q = &w.cols[1];
        let mut sig_list = vec![(dp.as_slice(), Steady::Level), (q.as_slice(), Steady::Level)];
        if has_np {
            sig_list.push((w.cols[chans.len() - 1].as_slice(), Steady::Level));
        }
        let r = match steady_part(&w.t, &sig_list) {
            Ok(r) => r,
            Err(n) => {
                warnings.push(format!("window {}: no steady part ({n} samples); skipped", label(ph)));
                continue;
            }
        };
        let fd = fit_line(&w.t[r.clone()], &dp[r.clone()], false);
        let fq = fit_line(&w.t[r.clone()], &q[r.clone()], false);
        let n = if has_np {
            fit_line(&w.t[r.clone()], &w.cols[chans.len() - 1][r.clone()], false).level
        } else {
            speed.unwrap_or(0.0)
        };
        if fq.level <= 5.0 * fq.se_level {
            warnings.push(format!(
                "window {}: no delivered flow distinguishable from noise (q = {:.3} L/min); skipped",
                label(ph),
                fq.level * 6e4
            ));
            continue;
        }
        let e = groups.entry(pump).or_insert((ph.f64("D_nominal"), Vec::new()));
        e.1.push(Point {
            window: label(ph),
            dp: fd.level,
            se_dp: fd.se_level.max(1e-9),
            q: fq.level,
            se_q: fq.se_level.max(1e-15),
            n,
        });
    }
    let mut pumps = BTreeMap::new();
    for (pump, (d_nominal, points)) in groups {
        if points.len() < 3 {
            warnings.push(format!("pump {pump}: {} usable windows, need at least 3 for D and k", points.len()));
            continue;
        }
        let dp_span = points.iter().map(|p| p.dp).fold(f64::NEG_INFINITY, f64::max)
            - points.iter().map(|p| p.dp).fold(f64::INFINITY, f64::min);
        if dp_span < 5e5 {
            warnings.push(format!(
                "pump {pump}: the pressures span only {:.2} bar: D and k cannot be separated; skipped",
                dp_span / 1e5
            ));
            continue;
        }
        let xs: Vec<Vec<f64>> = points.iter().map(|p| vec![p.n, -p.dp]).collect();
        let q: Vec<f64> = points.iter().map(|p| p.q).collect();
        let mut k_est = 0.0;
        let mut sol = None;
        for _ in 0..3 {
            let w: Vec<f64> =
                points.iter().map(|p| 1.0 / (p.se_q.powi(2) + (k_est * p.se_dp).powi(2)).max(1e-300)).collect();
            sol = wls(&xs, &q, &w);
            if let Some(f) = &sol {
                k_est = f.beta[1];
            }
        }
        let Some(fit) = sol else {
            warnings.push(format!("pump {pump}: singular fit (speed and pressure not independent)"));
            continue;
        };
        let (b, c) = (&fit.beta, fit.cov.clone());
        let se = (c[(0, 0)].max(0.0).sqrt(), c[(1, 1)].max(0.0).sqrt());
        let corr = c[(0, 1)] / (se.0 * se.1).max(1e-300);
        if fit.chi2_red > 4.0 {
            warnings.push(format!(
                "pump {pump}: the windows scatter {:.1}× more than their noise allows (χ²_red = {:.1}): the leakage is \
                 not laminar (use --table) or the speed drifted; the standard errors cover the noise only",
                fit.chi2_red.sqrt(),
                fit.chi2_red
            ));
        }
        if b[1] < -3.0 * se.1 {
            warnings.push(format!(
                "pump {pump}: negative leakage coefficient {:.3e} ± {:.1e}: the delivered flow rises with pressure \
                 (flow meter or pressure channel wrong?)",
                b[1], se.1
            ));
        }
        if let Some(dn) = d_nominal {
            if (b[0] - dn).abs() > 0.1 * dn {
                warnings.push(format!(
                    "pump {pump}: fitted D = {:.3} cm³/rev is more than 10 % from the nominal {:.3} cm³/rev",
                    b[0] * 1e6,
                    dn * 1e6
                ));
            }
        }
        pumps.insert(pump, PumpFit { pump, d: b[0], k: b[1], se, corr, d_nominal, points, chi2_red: fit.chi2_red });
    }
    if let Some(w) = common_displacement_warning(&pumps) {
        warnings.push(w);
    }
    if pumps.is_empty() {
        return Err(IdentifyError::Fit(format!("no pump could be fitted: {}", warnings.join("; "))));
    }
    Ok(Report { pumps, warnings, write_table: false })
}

impl crate::Report for Report {
    /// The `--json` object.
    fn to_json(&self) -> Value {
        let mut m = serde_json::Map::new();
        for (n, p) in &self.pumps {
            let mut pts: Vec<&Point> = p.points.iter().collect();
            pts.sort_by(|a, b| a.dp.total_cmp(&b.dp));
            m.insert(
                n.to_string(),
                json!({
                    "D": p.d, "k_leak": p.k, "D_nominal": p.d_nominal,
                    "stderr": {"D": p.se.0, "k_leak": p.se.1}, "correlation": p.corr,
                    "eta_v": pts.iter().map(|q| [q.dp, p.eta_v(q)]).collect::<Vec<_>>(),
                    "points": p.points.len(),
                }),
            );
        }
        json!({ "pumps": m, "warnings": self.warnings })
    }

    /// Human-readable report.
    fn text(&self) -> String {
        let mut s = String::new();
        for (n, p) in &self.pumps {
            s += &format!(
                "pump {n} ({} windows): D = {:.4} ± {:.4} cm³/rev (nominal {}), k = {:.4e} ± {:.2e} m³/(s·Pa) \
                 ({:.4} L/min per 100 bar)\n",
                p.points.len(),
                p.d * 1e6,
                p.se.0 * 1e6,
                p.d_nominal.map(|d| format!("{:.3}", d * 1e6)).unwrap_or_else(|| "unknown".into()),
                p.k,
                p.se.1,
                p.k * 1e7 * 6e4
            );
            let mut pts: Vec<&Point> = p.points.iter().collect();
            pts.sort_by(|a, b| a.dp.total_cmp(&b.dp));
            for q in pts {
                s += &format!("  Δp = {:7.2} bar: q = {:.4} L/min, η_v = {:.4}\n", q.dp / 1e5, q.q * 6e4, p.eta_v(q));
            }
        }
        for w in &self.warnings {
            s += &format!("warning: {w}\n");
        }
        s
    }

    /// Plot delivered flow against pressure rise per pump.
    fn plot(&self, path: &Path) -> Result<()> {
        let mut series = Vec::new();
        for (n, p) in &self.pumps {
            let speed = p.points.iter().map(|q| q.n).sum::<f64>() / p.points.len() as f64;
            let dmax = p.points.iter().map(|q| q.dp).fold(0.0, f64::max);
            series.push(Series {
                label: format!("pump {n}"),
                note: format!(
                    "D = {:.4} cm³/rev, k = {:.4} L/min per 100 bar, at {:.0} rpm",
                    p.d * 1e6,
                    p.k * 1e7 * 6e4,
                    speed * 60.0
                ),
                points: p.points.iter().map(|q| (q.dp / 1e5, q.q * 6e4)).collect(),
                curve: (0..=50)
                    .map(|k| dmax * k as f64 / 50.0)
                    .map(|dp| (dp / 1e5, (p.d * speed - p.k * dp) * 6e4))
                    .collect(),
                residuals: p.points.iter().map(|q| (q.dp / 1e5, (q.q - (p.d * q.n - p.k * q.dp)) * 6e4)).collect(),
            });
        }
        let l = Labels {
            title: "Pump leakage: q = D·n − k·Δp",
            x: "pressure rise Δp [bar]",
            y: "delivered flow q [L/min]",
            residual: "residual [L/min]",
        };
        fit_plot(path, &l, &series)
    }

    /// Writes each fitted pump's displacement and its leakage — as a laminar
    /// coefficient, or with [`Report::write_table`] as a `leakage_table` of the
    /// measured leakage `D·n − q` at the measured pressures — into `[[pumps.pump]]`
    /// entry `pump − 1`.
    fn write_rig_reporting(&self, path: &Path, _: &mut crate::Progress<'_>) -> Result<Vec<Change>> {
        let table = self.write_table;
        let mut e = RigEdit::open(path)?;
        for (n, p) in &self.pumps {
            let i = (*n - 1) as usize;
            let arr = ["pumps", "pump"];
            if !e.set_in_array(&arr, i, "displacement", quantity(p.d * 1e6, "cm^3/rev"), &[]) {
                return Err(IdentifyError::input(path, format!("pumps.pump[{i}]"), "the rig file has no such pump"));
            }
            if table {
                let mut pts: Vec<(f64, f64)> = p.points.iter().map(|q| (q.dp, (p.d * q.n - q.q).max(0.0))).collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                // Windows at the same pressure (within 0.5 bar) become one entry.
                let mut merged: Vec<(f64, f64, usize)> = Vec::new();
                for (dp, q) in pts {
                    match merged.last_mut() {
                        Some(m) if dp - m.0 / m.2 as f64 <= 0.5e5 => {
                            m.0 += dp;
                            m.1 += q;
                            m.2 += 1;
                        }
                        _ => merged.push((dp, q, 1)),
                    }
                }
                let mut a = toml_edit::Array::new();
                for (dp, q, c) in merged {
                    let mut pair = toml_edit::Array::new();
                    pair.push(format!("{} bar", sig(dp / c as f64 / 1e5, 5)));
                    pair.push(format!("{} L/min", sig(q / c as f64 * 6e4, 5)));
                    a.push(pair);
                }
                e.set_in_array(&arr, i, "leakage_table", toml_edit::Value::Array(a), &["leakage_coefficient"]);
            } else {
                e.set_in_array(
                    &arr,
                    i,
                    "leakage_coefficient",
                    quantity(p.k.max(0.0), "m^3/(s*Pa)"),
                    &["leakage_table"],
                );
            }
        }
        Ok(e.save()?)
    }
}
