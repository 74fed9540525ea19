//! The thresholds file (`--thresholds T.toml`): limits per metric and signal, and the
//! tube settings, for CI.
//!
//! ```toml
//! # One table per signal (x, p_A, p_B, p_C, p_D, p_1, p_2, p_3, p_S); [pressures]
//! # sets defaults for every p_* signal, which a signal's own table overrides key by key.
//! [x]
//! fit_min = 80                 # NRMSE fit [%], at least
//! rmse_max = "3 mm"            # unit strings or bare SI numbers
//! max_abs_max = "10 mm"
//! tube_outside_max = 0.05      # fraction of samples outside the tube, at most
//! tube_width = "2 mm"          # tube half-width around the bench signal
//! tube_time = "50 ms"          # tube widening in time, each side
//!
//! [pressures]
//! fit_min = 50
//! tube_width = "5 bar"
//!
//! [steps]                      # per reference step, |model − bench| at most
//! start_delay_diff_max = "50 ms"
//! settling_time_diff_max = "1 s"   # also violated when only one of the two settles
//! overshoot_diff_max = "3 mm"
//! steady_state_error_diff_max = "1 mm"
//! steady_state_error_max = "2 mm"  # |model's steady-state error| at most
//!
//! [valves]
//! switchings_rel_diff_max = 0.5    # |model − bench| / max(bench, 1), per valve
//! command_match_min = 0.8          # fraction of ticks with identical commands
//!
//! [energy]
//! eta_diff_max = 0.1               # |η_model − η_bench|
//! e_in_rel_diff_max = 0.3          # |E_in,model − E_in,bench| / |E_in,bench|
//! e_out_rel_diff_max = 0.3
//! ```
//!
//! Every key is optional; a limit that is absent is not checked. Unknown tables and
//! keys, wrong types, negative or non-finite values are errors naming
//! `file:line: key`. Without a file, no limit applies and the tube defaults are
//! 1 mm / 50 ms for the position and 5 bar / 50 ms for the pressures.

use crate::metrics::{FileResult, Violation};
use crate::tube::Tube;
use crate::SIGNALS;
use config::reader::{read_file, Rule, Section, Source};
use config::units::Kind;
use config::FileError;
use model::Channel;
use std::path::{Path, PathBuf};

/// Limits of one signal (SI; fit in %).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SignalLimits {
    /// RMSE at most.
    pub rmse_max: Option<f64>,
    /// Fit at least [%].
    pub fit_min: Option<f64>,
    /// Maximum absolute error at most.
    pub max_abs_max: Option<f64>,
    /// Fraction outside the tube at most.
    pub tube_outside_max: Option<f64>,
    /// Tube half-width (`None` = default).
    pub tube_width: Option<f64>,
    /// Tube widening in time [s] (`None` = default).
    pub tube_time: Option<f64>,
}

impl SignalLimits {
    fn overlay(self, over: SignalLimits) -> SignalLimits {
        SignalLimits {
            rmse_max: over.rmse_max.or(self.rmse_max),
            fit_min: over.fit_min.or(self.fit_min),
            max_abs_max: over.max_abs_max.or(self.max_abs_max),
            tube_outside_max: over.tube_outside_max.or(self.tube_outside_max),
            tube_width: over.tube_width.or(self.tube_width),
            tube_time: over.tube_time.or(self.tube_time),
        }
    }
}

/// Limits on the per-step figures (differences model − bench, absolute).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepLimits {
    /// |Δ start delay| [s].
    pub start_delay_diff_max: Option<f64>,
    /// |Δ settling time| [s].
    pub settling_time_diff_max: Option<f64>,
    /// |Δ overshoot| [m].
    pub overshoot_diff_max: Option<f64>,
    /// |Δ steady-state error| [m].
    pub steady_state_error_diff_max: Option<f64>,
    /// |model steady-state error| [m].
    pub steady_state_error_max: Option<f64>,
}

/// Limits on the valve command sequence.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ValveLimits {
    /// |model − bench| / max(bench, 1) switchings, per valve.
    pub switchings_rel_diff_max: Option<f64>,
    /// Fraction of ticks with identical commands, at least.
    pub command_match_min: Option<f64>,
}

/// Limits on the energy figures.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EnergyLimits {
    /// |η_model − η_bench|.
    pub eta_diff_max: Option<f64>,
    /// Relative E_in difference.
    pub e_in_rel_diff_max: Option<f64>,
    /// Relative E_out difference.
    pub e_out_rel_diff_max: Option<f64>,
}

/// (metric, limit key, model value, bench value, limit, display unit) of a step check.
type StepCheck<'a> = (&'a str, &'a str, Option<f64>, Option<f64>, Option<f64>, Unit);

/// A parsed thresholds file (or the defaults).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Thresholds {
    /// The file it was read from (`None` = defaults).
    pub file: Option<PathBuf>,
    /// Per signal, in [`SIGNALS`] order (`[pressures]` already applied).
    pub signals: Vec<(&'static str, SignalLimits)>,
    /// Per step.
    pub steps: StepLimits,
    /// Valves.
    pub valves: ValveLimits,
    /// Energy.
    pub energy: EnergyLimits,
}

/// How a metric's value prints (units only at the edge).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Unit {
    Mm,
    Bar,
    Ms,
    Percent,
    Plain,
}

fn show(v: f64, u: Unit) -> String {
    match u {
        Unit::Mm => format!("{:.3} mm", v * 1e3),
        Unit::Bar => format!("{:.2} bar", v / 1e5),
        Unit::Ms => format!("{:.1} ms", v * 1e3),
        Unit::Percent => format!("{v:.2} %"),
        Unit::Plain => format!("{v:.4}"),
    }
}

fn signal_unit(name: &str) -> (Kind, Unit) {
    if name == Channel::Position.name() {
        (Kind::Length, Unit::Mm)
    } else {
        (Kind::Pressure, Unit::Bar)
    }
}

const SIGNAL_KEYS: [&str; 6] = ["rmse_max", "fit_min", "max_abs_max", "tube_outside_max", "tube_width", "tube_time"];
const STEP_KEYS: [&str; 5] = [
    "start_delay_diff_max",
    "settling_time_diff_max",
    "overshoot_diff_max",
    "steady_state_error_diff_max",
    "steady_state_error_max",
];
const VALVE_KEYS: [&str; 2] = ["switchings_rel_diff_max", "command_match_min"];
const ENERGY_KEYS: [&str; 3] = ["eta_diff_max", "e_in_rel_diff_max", "e_out_rel_diff_max"];

/// The limits of one signal's table; `kind` is the signal's quantity. Every limit is
/// finite and ≥ 0; fit and fraction are bare numbers.
fn signal_limits(s: &Section<'_>, kind: Kind) -> Result<SignalLimits, FileError> {
    let q = |k: &str, kind: Kind| s.quantity_opt(k, kind, Rule::NonNegative);
    let n = |k: &str| s.number_opt(k, Rule::NonNegative);
    Ok(SignalLimits {
        rmse_max: q("rmse_max", kind)?,
        fit_min: n("fit_min")?,
        max_abs_max: q("max_abs_max", kind)?,
        tube_outside_max: n("tube_outside_max")?,
        tube_width: q("tube_width", kind)?,
        tube_time: q("tube_time", Kind::Time)?,
    })
}

impl Thresholds {
    /// Reads a thresholds file.
    pub fn load(path: &Path) -> Result<Thresholds, FileError> {
        Self::parse(&read_file(path, "thresholds file")?, path)
    }

    /// Parses a thresholds file's text (`path` for messages).
    pub fn parse(text: &str, path: &Path) -> Result<Thresholds, FileError> {
        let src = Source::new(path, text);
        let doc = src.document()?;
        let tables: Vec<&str> =
            SIGNALS.map(Channel::name).into_iter().chain(["pressures", "steps", "valves", "energy"]).collect();
        let root = Section::root(&src, doc.as_table(), &tables)?;
        let mut t = Thresholds { file: Some(path.to_path_buf()), ..Thresholds::default() };
        if let Some(s) = root.section_opt("steps", &STEP_KEYS)? {
            let q = |k: &str, kind: Kind| s.quantity_opt(k, kind, Rule::NonNegative);
            t.steps = StepLimits {
                start_delay_diff_max: q("start_delay_diff_max", Kind::Time)?,
                settling_time_diff_max: q("settling_time_diff_max", Kind::Time)?,
                overshoot_diff_max: q("overshoot_diff_max", Kind::Length)?,
                steady_state_error_diff_max: q("steady_state_error_diff_max", Kind::Length)?,
                steady_state_error_max: q("steady_state_error_max", Kind::Length)?,
            };
        }
        if let Some(s) = root.section_opt("valves", &VALVE_KEYS)? {
            t.valves = ValveLimits {
                switchings_rel_diff_max: s.number_opt("switchings_rel_diff_max", Rule::NonNegative)?,
                command_match_min: s.number_opt("command_match_min", Rule::NonNegative)?,
            };
        }
        if let Some(s) = root.section_opt("energy", &ENERGY_KEYS)? {
            t.energy = EnergyLimits {
                eta_diff_max: s.number_opt("eta_diff_max", Rule::NonNegative)?,
                e_in_rel_diff_max: s.number_opt("e_in_rel_diff_max", Rule::NonNegative)?,
                e_out_rel_diff_max: s.number_opt("e_out_rel_diff_max", Rule::NonNegative)?,
            };
        }
        let pressures = match root.section_opt("pressures", &SIGNAL_KEYS)? {
            Some(s) => signal_limits(&s, Kind::Pressure)?,
            None => SignalLimits::default(),
        };
        t.signals = Vec::with_capacity(SIGNALS.len());
        for sig in SIGNALS.map(Channel::name) {
            let base = if sig == Channel::Position.name() { SignalLimits::default() } else { pressures };
            let mine = match root.section_opt(sig, &SIGNAL_KEYS)? {
                Some(s) => signal_limits(&s, signal_unit(sig).0)?,
                None => SignalLimits::default(),
            };
            t.signals.push((sig, base.overlay(mine)));
        }
        Ok(t)
    }

    /// The limits of a signal (defaults: none).
    pub fn signal(&self, name: &str) -> SignalLimits {
        self.signals.iter().find(|(n, _)| *n == name).map(|(_, l)| *l).unwrap_or_default()
    }

    /// The tube of a signal: the file's settings, else 1 mm / 50 ms for the position
    /// and 5 bar / 50 ms for pressures (about a tenth of the working stroke step and
    /// of the working pressure, two to five sample periods of valve-timing scatter).
    pub fn tube(&self, name: &str) -> Tube {
        let l = self.signal(name);
        let width = if name == Channel::Position.name() { 1e-3 } else { 5e5 };
        Tube { width: l.tube_width.unwrap_or(width), time: l.tube_time.unwrap_or(0.05) }
    }

    /// Every violated limit of a file's result.
    pub fn check(&self, r: &FileResult) -> Vec<Violation> {
        let mut out = Vec::new();
        let mut push = |signal: &str, metric: &str, key: &str, value: f64, limit: f64, unit: Unit, what: &str| {
            out.push(Violation {
                signal: signal.into(),
                metric: metric.into(),
                limit_key: key.into(),
                value,
                limit,
                message: format!("{signal}: {metric} {} {what} {key} = {}", show(value, unit), show(limit, unit)),
            });
        };
        // NaN never satisfies a limit.
        let above = |v: f64, l: Option<f64>| l.filter(|l| v.is_nan() || v > *l);
        for (name, l) in &self.signals {
            let Some(m) = r.signals.get(name) else { continue };
            let u = signal_unit(name).1;
            if let Some(lim) = above(m.rmse, l.rmse_max) {
                push(name, "rmse", "rmse_max", m.rmse, lim, u, "above");
            }
            if let Some(lim) = above(m.max_abs, l.max_abs_max) {
                push(name, "max_abs", "max_abs_max", m.max_abs, lim, u, "above");
            }
            if let Some(lim) = above(m.tube_outside, l.tube_outside_max) {
                push(name, "tube_outside", "tube_outside_max", m.tube_outside, lim, Unit::Plain, "above");
            }
            if let Some(lim) = l.fit_min {
                // A constant bench signal has no fit: nothing to hold against the limit.
                if let Some(f) = m.fit.filter(|f| f.is_nan() || *f < lim) {
                    push(name, "fit", "fit_min", f, lim, Unit::Percent, "below");
                }
            }
        }
        let s = &self.steps;
        for st in &r.steps {
            let label = format!("steps[t = {:.3} s]", st.t);
            let (m, b) = (&st.model, &st.bench);
            let pairs: [StepCheck<'_>; 3] = [
                ("start_delay", "start_delay_diff_max", m.start_delay, b.start_delay, s.start_delay_diff_max, Unit::Ms),
                (
                    "settling_time",
                    "settling_time_diff_max",
                    m.settling_time,
                    b.settling_time,
                    s.settling_time_diff_max,
                    Unit::Ms,
                ),
                (
                    "steady_state_error",
                    "steady_state_error_diff_max",
                    m.steady_state_error,
                    b.steady_state_error,
                    s.steady_state_error_diff_max,
                    Unit::Mm,
                ),
            ];
            for (metric, key, mv, bv, lim, unit) in pairs {
                let Some(lim) = lim else { continue };
                let diff = match (mv, bv) {
                    (Some(a), Some(b)) => (a - b).abs(),
                    (None, None) => continue,
                    // One settles (or moves) and the other does not: infinitely far.
                    _ => f64::INFINITY,
                };
                if let Some(lim) = above(diff, Some(lim)) {
                    push(&label, &format!("{metric} difference"), key, diff, lim, unit, "above");
                }
            }
            if let Some(lim) = above((m.overshoot - b.overshoot).abs(), s.overshoot_diff_max) {
                push(
                    &label,
                    "overshoot difference",
                    "overshoot_diff_max",
                    (m.overshoot - b.overshoot).abs(),
                    lim,
                    Unit::Mm,
                    "above",
                );
            }
            if let Some(e) = m.steady_state_error {
                if let Some(lim) = above(e.abs(), s.steady_state_error_max) {
                    push(&label, "steady_state_error", "steady_state_error_max", e.abs(), lim, Unit::Mm, "above");
                }
            }
        }
        for (valve, sw) in &r.valve_switchings.0 {
            let rel = (sw.model as f64 - sw.bench as f64).abs() / (sw.bench.max(1) as f64);
            if let Some(lim) = above(rel, self.valves.switchings_rel_diff_max) {
                push(
                    &format!("valves.{valve}"),
                    &format!("switchings (model {}, bench {}) relative difference", sw.model, sw.bench),
                    "switchings_rel_diff_max",
                    rel,
                    lim,
                    Unit::Plain,
                    "above",
                );
            }
        }
        if let (Some(cm), Some(lim)) = (r.command_match, self.valves.command_match_min) {
            if cm.is_nan() || cm < lim {
                push("valves", "command_match", "command_match_min", cm, lim, Unit::Plain, "below");
            }
        }
        let e = &self.energy;
        if let Some(b) = &r.energy.bench {
            let m = &r.energy.model;
            if let Some(lim) = above((m.eta - b.eta).abs(), e.eta_diff_max) {
                push("energy", "eta difference", "eta_diff_max", (m.eta - b.eta).abs(), lim, Unit::Plain, "above");
            }
            let rel = |a: f64, b: f64| if b.abs() > 0.0 { (a - b).abs() / b.abs() } else { f64::INFINITY };
            if let Some(lim) = above(rel(m.e_in, b.e_in), e.e_in_rel_diff_max) {
                push(
                    "energy",
                    "E_in relative difference",
                    "e_in_rel_diff_max",
                    rel(m.e_in, b.e_in),
                    lim,
                    Unit::Plain,
                    "above",
                );
            }
            if let Some(lim) = above(rel(m.e_out, b.e_out), e.e_out_rel_diff_max) {
                push(
                    "energy",
                    "E_out relative difference",
                    "e_out_rel_diff_max",
                    rel(m.e_out, b.e_out),
                    lim,
                    Unit::Plain,
                    "above",
                );
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Thresholds, FileError> {
        Thresholds::parse(text, Path::new("t.toml"))
    }

    #[test]
    fn parses_units_groups_and_overrides() {
        let t = parse(
            "[x]\nfit_min = 80\nrmse_max = \"3 mm\"\ntube_time = \"20 ms\"\n\n[pressures]\nfit_min = 50\ntube_width = \"4 bar\"\n\n[p_S]\nfit_min = 30\n[steps]\nsettling_time_diff_max = \"0.5 s\"\n",
        )
        .unwrap();
        let x = t.signal("x");
        assert_eq!(x.fit_min, Some(80.0));
        assert!((x.rmse_max.unwrap() - 3e-3).abs() < 1e-15);
        assert_eq!(t.tube("x"), Tube { width: 1e-3, time: 0.02 });
        assert_eq!(t.signal("p_A").fit_min, Some(50.0));
        assert_eq!(t.signal("p_S").fit_min, Some(30.0));
        assert!((t.tube("p_S").width - 4e5).abs() < 1e-6);
        assert_eq!(t.steps.settling_time_diff_max, Some(0.5));
    }

    #[test]
    fn errors_name_file_line_and_key() {
        let at = |text: &str| {
            let e = parse(text).unwrap_err();
            let l = e.location().unwrap_or_else(|| panic!("no location: {e}"));
            (l.line, l.key.clone(), e.to_string())
        };
        let (line, key, msg) = at("[x]\nfit_min = 80\nfit_mni = 3\n");
        assert_eq!((line, key.as_str()), (3, "x.fit_mni"), "{msg}");
        assert!(msg.starts_with("t.toml:3: key x.fit_mni: unknown key"), "{msg}");
        let (line, key, msg) = at("\n[q]\nfit_min = 1\n");
        assert_eq!((line, key.as_str()), (2, "q"), "{msg}");
        let (line, key, msg) = at("[x]\nrmse_max = \"3 bar\"\n");
        assert_eq!((line, key.as_str()), (2, "x.rmse_max"), "{msg}");
        assert_eq!(at("[x]\nfit_min = -1\n").0, 2);
        assert_eq!(at("[x]\nfit_min = nan\n").0, 2);
        assert_eq!(at("[x\n").0, 1);
        // Fit and fractions are bare numbers: "80 %" is not silently 0.8.
        let (line, key, msg) = at("[x]\nfit_min = \"80 %\"\n");
        assert_eq!((line, key.as_str()), (2, "x.fit_min"), "{msg}");
        let (_, key, _) = at("[energy]\neta_diff_max = \"0.1\"\n");
        assert_eq!(key, "energy.eta_diff_max");
        let (_, key, _) = at("x = 3\n");
        assert_eq!(key, "x");
    }
}
