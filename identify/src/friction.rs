//! `identify friction`: the steady-state LuGre curve per direction from a friction
//! map (MODEL.md §2, §7).
//!
//! Each `friction` window gives one point: the steady velocity (slope of `x` over
//! the steady part of the window, wherever in the window it lies: the whole window
//! after the start-up transient, its second half, or a middle part of a window that
//! also ends in a transient — [`crate::stats::steady_part_anywhere`]) and the friction force, which at a steady velocity
//! without load equals the hydraulic force `F_h = A_A p_A − A_B p_B + A_C p_C − A_D p_D`
//! (areas from the rig). Per direction, `|F| = F_C + (F_S − F_C)·exp(−(|v|/v_s)^α) + σ2·|v|`
//! is fitted by weighted robust least squares ([`crate::fit`]); each point's weight is
//! 1/σ² with σ² = se(F)² + (dF/dv·se(v))² (effective variance: both coordinates are
//! measured). The standard errors of F_S and F_C also hold the tare's share: the
//! chamber transmitters' zero offsets measured in the tare phase are removed from every
//! window alike, so their estimation error is a force offset common to all windows
//! ([`tare_force_variance`]). σ0 is not identifiable from a static map: the `sigma0`/`sigma1` of a
//! direction's fit are the rig's σ0 (or `--sigma0`) and the critical-damping rule
//! σ1 = 2√(σ0·m) − σ2 (rig mass) unless given. The bristle parameters themselves are
//! identified from the breakaway ramps by [`crate::friction_dynamic`] when asked
//! (`--dynamic`, the report's `dynamic`: σ0 and F_S; σ1 only when the recording
//! excites it), and `--write-rig` then writes those where they were identified.
//!
//! A window the daemon ran twice (the map's repeat windows, phase data `"repeat": true`,
//! at the same drive pressures as an earlier window) is compared with its first run: a
//! change of velocity or force beyond the noise means the friction changed during the
//! run (the oil warming, seals bedding in), and the tool says so (`drift` in the JSON).
//! A direction that drifted is then fitted with a drift in time, t from the
//! recording's start, repeat windows included:
//!
//! ```text
//! F_S(t) = F_S·(1 + r_F·s(t)),   F_C(t) = F_C·(1 + r_F·s(t)),   σ2(t) = σ2·(1 + r_σ·s(t))
//! s(t) = τ·(1 − exp(−t/τ))   (a first-order warm-up; s(t) = t, a linear drift, as τ → ∞)
//! ```
//!
//! (the boundary friction of the seals moving by one fraction, the viscous friction,
//! which follows the oil's viscosity, by its own; r_F and r_σ are the rates at t = 0),
//! and F_S, F_C, σ2 reported are those at t = 0, the bench as the recording found it
//! ([`DriftFit`]). τ comes from the reference windows (phase data `"reference": true`:
//! one force run again and again over the run, so their forces show the drift's time
//! course apart from the velocity dependence; [`warm_up_time_constant`]): one τ for
//! both directions (one oil). Without references, or where they do not determine τ,
//! the drift is linear in time, and a warm-up that slows down over the run is then
//! extrapolated too far back. Without the drift model the curve is an average over
//! the run's temperatures. Neither replaces a map at a steady oil temperature.
//!
//! A recording whose friction map searched the breakaway force (`friction-breakaway`
//! phases, one force ramp per direction) also gets the breakaway force per
//! direction: the peak of the measured `F_h` over the ramp (50 ms moving average),
//! next to the `F_breakaway` the daemon found from the motion of the rod. Recordings
//! without such phases are identified as before.

use crate::error::{IdentifyError, Result};
use crate::fit::{fit, FitResult, Transform};
use crate::input::{label, window, Dataset};
use crate::plot::{fit_plot, Labels, Series};
use crate::stats::{fit_line, steady_part_anywhere, Steady};
use config::rigwrite::{quantity, Change, RigEdit};
use model::Channel;
use serde_json::{json, Value};
use std::path::Path;

/// Options of the friction fit.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Fit the Stribeck exponent α too (else fixed at 2, MODEL.md §6).
    pub free_alpha: bool,
    /// σ0 to report (else the rig's, per direction).
    pub sigma0: Option<f64>,
    /// σ1 to report (else the critical-damping rule).
    pub sigma1: Option<f64>,
    /// Also make the dynamic LuGre fit of the breakaway ramps (σ0, σ1;
    /// [`crate::friction_dynamic`]). Off by default: it takes a few seconds, and on the
    /// friction map's ramps it identifies σ0 (and F_S) but never σ1, which the ramps do
    /// not excite (the report says so, with the numbers).
    pub dynamic: bool,
}

/// Direction of motion of a window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Forward, v > 0.
    Positive,
    /// Backward, v < 0.
    Negative,
}

impl Direction {
    /// The JSON / rig-file name of the direction.
    pub fn name(self) -> &'static str {
        match self {
            Direction::Positive => "positive",
            Direction::Negative => "negative",
        }
    }
    fn sign(self) -> f64 {
        match self {
            Direction::Positive => 1.0,
            Direction::Negative => -1.0,
        }
    }
}

/// One steady window reduced to a point of the friction map.
#[derive(Debug, Clone)]
pub struct Point {
    /// Phase name.
    pub window: String,
    /// Direction from the phase data.
    pub direction: Direction,
    /// Steady velocity [m/s] (signed).
    pub v: f64,
    /// Its standard error [m/s].
    pub se_v: f64,
    /// Friction force = F_h [N] (signed).
    pub f: f64,
    /// Its standard error [N].
    pub se_f: f64,
    /// Time span of the steady part used [s].
    pub t_steady: (f64, f64),
    /// Robust weight the fit gave the point (1 = full, small = outlier).
    pub weight: f64,
    /// The phase's source pressures p_AC and p_BD [Pa], where its data has them (they
    /// pair a repeat window with its first run).
    pub p_ac: Option<f64>,
    /// See [`Point::p_ac`].
    pub p_bd: Option<f64>,
    /// The window repeats an earlier one (phase data `"repeat": true`).
    pub repeat: bool,
    /// The window is a run of its direction's reference window (phase data
    /// `"reference": true`): the friction at one velocity sampled over the run.
    pub reference: bool,
}

/// A repeated window against its first run: did the friction change during the run?
#[derive(Debug, Clone)]
pub struct DriftCheck {
    /// Direction.
    pub direction: Direction,
    /// The first run and the repeat, (t_mid, v, se_v).
    pub first: (f64, f64, f64),
    /// See `first`.
    pub repeat: (f64, f64, f64),
    /// The friction force of the first run and the repeat, (F, se_F) [N] (signed).
    pub force: [(f64, f64); 2],
    /// The repeat is a run of the direction's reference window.
    pub reference: bool,
}

impl DriftCheck {
    /// Compares a repeat window with the earlier window of the same direction and drive.
    fn of(first: &Point, repeat: &Point) -> DriftCheck {
        let mid = |p: &Point| 0.5 * (p.t_steady.0 + p.t_steady.1);
        DriftCheck {
            direction: first.direction,
            first: (mid(first), first.v, first.se_v),
            repeat: (mid(repeat), repeat.v, repeat.se_v),
            force: [(first.f, first.se_f), (repeat.f, repeat.se_f)],
            reference: repeat.reference,
        }
    }

    /// Relative force change (F_repeat − F_first)/|F_first|.
    pub fn force_change(&self) -> f64 {
        (self.force[1].0 - self.force[0].0) / self.force[0].0.abs()
    }

    /// The force change in standard errors of the difference.
    pub fn force_sigmas(&self) -> f64 {
        (self.force[1].0 - self.force[0].0).abs() / self.force[0].1.hypot(self.force[1].1)
    }

    /// Relative velocity change (v_repeat − v_first)/|v_first|.
    pub fn change(&self) -> f64 {
        (self.repeat.1 - self.first.1) / self.first.1.abs()
    }

    /// The velocity change in standard errors of the difference.
    pub fn sigmas(&self) -> f64 {
        (self.repeat.1 - self.first.1).abs() / self.first.2.hypot(self.repeat.2)
    }

    /// The velocity changed by more than 4 standard errors and 1 %, or the force by
    /// more than 4 standard errors and 0.5 %: the friction changed. (Where the supply
    /// restrictions set the velocity, a change of friction moves mostly the force.)
    pub fn significant(&self) -> bool {
        (self.sigmas() > 4.0 && self.change().abs() > 0.01)
            || (self.force_sigmas() > 4.0 && self.force_change().abs() > 0.005)
    }
}

/// What the report says when a repeat window moved differently.
const DRIFT: &str = "the friction changed during the run";

/// The fitted steady-state curve of one direction.
#[derive(Debug, Clone)]
pub struct DirectionFit {
    /// Direction.
    pub direction: Direction,
    /// Static (breakaway) force F_S [N].
    pub f_s: f64,
    /// Coulomb force F_C [N].
    pub f_c: f64,
    /// Stribeck velocity v_s [m/s].
    pub v_s: f64,
    /// Viscous coefficient σ2 [N·s/m].
    pub sigma2: f64,
    /// Stribeck exponent α.
    pub alpha: f64,
    /// Whether α was fitted.
    pub alpha_fitted: bool,
    /// Bristle stiffness σ0 [N/m] (rig or given).
    pub sigma0: f64,
    /// Bristle damping σ1 [N·s/m] (critical damping rule or given).
    pub sigma1: f64,
    /// Standard errors, same order as [`Self::PARAMS`].
    pub stderr: Vec<f64>,
    /// The drift fitted over the run (module doc), when the repeat windows showed one;
    /// F_S, F_C and σ2 above are then at t = 0.
    pub drift: Option<DriftFit>,
    /// Points used.
    pub points: usize,
    /// RMS of the force residuals [N].
    pub rmse: f64,
    /// Coefficient of determination.
    pub r2: f64,
    /// The underlying fit.
    pub fit: FitResult,
}

impl DirectionFit {
    /// Parameter names in fit order (α last, only when fitted).
    pub const PARAMS: [&'static str; 5] = ["F_S", "F_C", "v_s", "sigma2", "alpha"];

    /// Steady-state force magnitude at speed |v| (at t = 0 where a drift was fitted).
    pub fn force(&self, speed: f64) -> f64 {
        curve(&[self.f_s, self.f_c, self.v_s, self.sigma2, self.alpha], speed)
    }

    /// The curve at time `t` of the recording: F_S, F_C and σ2 moved by the fitted
    /// drift (unchanged without one).
    pub fn at(&self, t: f64) -> DirectionFit {
        let mut f = self.clone();
        if let Some(d) = &self.drift {
            let (kf, ks) = d.factors(t);
            f.f_s *= kf;
            f.f_c *= kf;
            f.sigma2 *= ks;
        }
        f
    }
}

/// A friction drift in time (module doc: a warm-up, or linear), fitted where repeat windows showed
/// the friction changing during the run.
#[derive(Debug, Clone, Copy)]
pub struct DriftFit {
    /// r_F: relative rate of F_S and F_C [1/s].
    pub rate_force: f64,
    /// Its standard error [1/s].
    pub rate_force_se: f64,
    /// r_σ: relative rate of σ2 [1/s].
    pub rate_viscous: f64,
    /// Its standard error [1/s].
    pub rate_viscous_se: f64,
    /// The recording's start, t = 0 of the drift [s of the recording's clock].
    pub t0: f64,
    /// The windows' times, first and last [s of the recording's clock].
    pub span: (f64, f64),
    /// The warm-up's time constant τ [s] and its standard error, from the reference
    /// windows; `None`: a drift linear in time.
    pub tau: Option<(f64, f64)>,
}

impl DriftFit {
    /// The factors (1 + r_F·s(t), 1 + r_σ·s(t)) at recording time `t`.
    pub fn factors(&self, t: f64) -> (f64, f64) {
        let s = warm_up(self.tau.map(|t| t.0), t - self.t0);
        (1.0 + self.rate_force * s, 1.0 + self.rate_viscous * s)
    }
}

/// The drift's time course s(t) = τ·(1 − exp(−t/τ)), or t without a τ (module doc).
fn warm_up(tau: Option<f64>, t: f64) -> f64 {
    match tau {
        Some(tau) => tau * -(-t / tau).exp_m1(),
        None => t,
    }
}

/// Fewest reference windows of a direction for its share in τ.
const MIN_REFERENCES: usize = 4;

/// The warm-up's time constant τ [s] with its standard error from the reference
/// windows (module doc): per direction with at least [`MIN_REFERENCES`] of them,
/// |F|(t) = c·(1 + k·τ·(1 − exp(−t/τ))), one τ for all, weighted by the forces'
/// standard errors, t from `t0`. `None` where the data leave τ undetermined (the fit
/// fails, τ is beyond ten times the references' time span — the drift is then as good
/// as linear — or its standard error exceeds half of it).
pub fn warm_up_time_constant(refs: &[&Point], t0: f64) -> Option<(f64, f64)> {
    let dirs: Vec<Vec<&Point>> = [Direction::Positive, Direction::Negative]
        .iter()
        .map(|&d| refs.iter().copied().filter(|p| p.direction == d).collect::<Vec<_>>())
        .filter(|r| r.len() >= MIN_REFERENCES)
        .collect();
    if dirs.is_empty() {
        return None;
    }
    let mid = |p: &Point| 0.5 * (p.t_steady.0 + p.t_steady.1) - t0;
    let (mut t, mut f, mut w, mut dir) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (k, r) in dirs.iter().enumerate() {
        for p in r {
            t.push(mid(p));
            f.push(p.f.abs());
            w.push(1.0 / (p.se_f * p.se_f));
            dir.push(k);
        }
    }
    let span = t.iter().fold(0.0f64, |a, &x| a.max(x)) - t.iter().fold(f64::MAX, |a, &x| a.min(x));
    let nd = dirs.len();
    // θ = [c, k per direction..., τ].
    let model = |th: &[f64], i: f64| {
        let i = i as usize;
        let (c, k) = (th[2 * dir[i]], th[2 * dir[i] + 1]);
        c * (1.0 + k * warm_up(Some(th[2 * nd]), t[i]))
    };
    let idx: Vec<f64> = (0..t.len()).map(|i| i as f64).collect();
    let mut tr = Vec::new();
    for _ in 0..nd {
        tr.extend([Transform::Positive, Transform::Free]);
    }
    tr.push(Transform::Positive);
    let starts: Vec<Vec<f64>> = [0.3, 1.0, 3.0]
        .iter()
        .map(|m| {
            let mut s = Vec::new();
            for r in &dirs {
                let (a, b) = (r[0], r[r.len() - 1]);
                let slope = (b.f.abs() - a.f.abs()) / (mid(b) - mid(a)).max(1e-9) / a.f.abs();
                s.extend([a.f.abs(), slope]);
            }
            s.push(m * span.max(1.0));
            s
        })
        .collect();
    let r = fit(&model, &idx, &f, &w, &starts, &tr, false).ok()?;
    let (tau, se) = (r.theta[2 * nd], r.stderr[2 * nd]);
    (tau.is_finite() && tau < 10.0 * span && se < 0.5 * tau).then_some((tau, se))
}

/// The breakaway force of one direction, from a `friction-breakaway` phase.
#[derive(Debug, Clone)]
pub struct Breakaway {
    /// Direction from the phase data.
    pub direction: Direction,
    /// Peak of the measured |F_h| over the ramp, 50 ms moving average [N].
    pub f_measured: Option<f64>,
    /// `F_breakaway` of the phase's `phase_end` (what the daemon found) [N].
    pub f_daq: Option<f64>,
    /// The phase [s].
    pub t: (f64, Option<f64>),
}

/// The result of `identify friction`.
#[derive(Debug, Clone)]
pub struct Report {
    /// Breakaway searches of the recording (none in a fixed-force map).
    pub breakaways: Vec<Breakaway>,
    /// Positive-direction fit, if there were enough windows.
    pub positive: Option<DirectionFit>,
    /// Negative-direction fit.
    pub negative: Option<DirectionFit>,
    /// All usable points (repeat windows not among them: see `drift`).
    pub points: Vec<Point>,
    /// Repeat windows against their first runs.
    pub drift: Vec<DriftCheck>,
    /// The dynamic LuGre fit (σ0, σ1, F_S per direction) of the transients
    /// ([`crate::friction_dynamic`]); `None` when it could not be made (a warning says why).
    pub dynamic: Option<crate::friction_dynamic::DynamicFit>,
    /// Warnings (windows rejected, parameters not determined, ...).
    pub warnings: Vec<String>,
}

/// |F|(|v|) with θ = [F_S, F_C, v_s, σ2, α].
fn curve(th: &[f64], v: f64) -> f64 {
    let alpha = th.get(4).copied().unwrap_or(2.0);
    th[1] + (th[0] - th[1]) * (-(v / th[2]).powf(alpha)).exp() + th[3] * v
}

/// Samples of the moving average of the breakaway peak (50 ms at 1 kHz).
const PEAK_AVERAGE: usize = 50;

/// The breakaway searches of the recording (`friction-breakaway` phases).
pub fn breakaways(ds: &Dataset, warnings: &mut Vec<String>) -> Result<Vec<Breakaway>> {
    let cyl = &ds.rig.rig.cylinder;
    let mut out = Vec::new();
    for ph in ds.rec.phases().iter().filter(|p| p.experiment() == Some("friction-breakaway")) {
        let direction = match ph.str("direction") {
            Some("+") => Direction::Positive,
            Some("-") => Direction::Negative,
            other => {
                warnings.push(format!(
                    "breakaway search {}: data.direction is {other:?}, expected \"+\" or \"-\"; skipped",
                    label(ph)
                ));
                continue;
            }
        };
        let f_daq = ds
            .rec
            .events
            .iter()
            .find(|e| e.kind == recording::EventKind::PhaseEnd && e.name == ph.name && Some(e.t) == ph.t_end)
            .and_then(|e| e.data.get("F_breakaway"))
            .and_then(Value::as_f64);
        let w = window(
            &ds.rec.sensors,
            ph,
            &[Channel::ChamberA, Channel::ChamberB, Channel::ChamberC, Channel::ChamberD].map(Channel::name),
        )?;
        let c = &w.cols;
        let fh: Vec<f64> = (0..w.t.len())
            .map(|i| direction.sign() * cyl.hydraulic_force([c[0][i], c[1][i], c[2][i], c[3][i]]))
            .collect();
        let f_measured = (fh.len() >= PEAK_AVERAGE).then(|| {
            fh.windows(PEAK_AVERAGE).map(|s| s.iter().sum::<f64>() / PEAK_AVERAGE as f64).fold(f64::MIN, f64::max)
        });
        if f_daq.is_none() {
            warnings.push(format!(
                "breakaway search {}: the daemon found no breakaway (no F_breakaway at its end)",
                label(ph)
            ));
        }
        out.push(Breakaway { direction, f_measured, f_daq, t: (ph.t_start, ph.t_end) });
    }
    Ok(out)
}

/// Reduces every friction window of the recording to a point. Rejected windows
/// become warnings naming the window.
pub fn points(ds: &Dataset, warnings: &mut Vec<String>) -> Result<Vec<Point>> {
    let file = ds.file().to_path_buf();
    let phases = ds.phases("friction")?;
    let cyl = &ds.rig.rig.cylinder;
    let stroke = cyl.stroke;
    let mut out = Vec::new();
    for ph in &phases {
        let dir = match ph.str("direction") {
            Some("+") => Direction::Positive,
            Some("-") => Direction::Negative,
            other => {
                warnings.push(format!(
                    "window {}: data.direction is {other:?}, expected \"+\" or \"-\"; window skipped",
                    label(ph)
                ));
                continue;
            }
        };
        let w = window(
            &ds.rec.sensors,
            ph,
            &[Channel::Position, Channel::ChamberA, Channel::ChamberB, Channel::ChamberC, Channel::ChamberD]
                .map(Channel::name),
        )?;
        if w.dropped > 0 {
            warnings.push(format!("window {}: {} samples with a missing value left out", label(ph), w.dropped));
        }
        let x = &w.cols[0];
        let c = &w.cols;
        let fh: Vec<f64> = (0..w.t.len()).map(|i| cyl.hydraulic_force([c[1][i], c[2][i], c[3][i], c[4][i]])).collect();
        let r = match steady_part_anywhere(&w.t, &[(x, Steady::Line), (&fh, Steady::Level)]) {
            Ok(r) => r,
            Err(n) => {
                warnings.push(format!(
                    "window {}: steady for only {n} of {} samples (no steady velocity reached); window skipped",
                    label(ph),
                    w.t.len()
                ));
                continue;
            }
        };
        let (t, xs, fs) = (&w.t[r.clone()], &x[r.clone()], &fh[r.clone()]);
        let lx = fit_line(t, xs, true);
        let lf = fit_line(t, fs, false);
        let near_stop = |v: f64| v < 5e-4 || v > stroke - 5e-4;
        if xs.iter().any(|&v| near_stop(v)) {
            warnings.push(format!(
                "window {}: the rod is at an end stop (x = {:.1} mm) in t = {:.3}..{:.3} s; window skipped",
                label(ph),
                xs[xs.len() / 2] * 1e3,
                t[0],
                t[t.len() - 1]
            ));
            continue;
        }
        if lx.slope * dir.sign() <= 3.0 * lx.se_slope {
            warnings.push(format!(
                "window {}: the rod does not move {} (v = {:.3e} ± {:.1e} m/s); window skipped",
                label(ph),
                if dir == Direction::Positive { "forward" } else { "backward" },
                lx.slope,
                lx.se_slope
            ));
            continue;
        }
        if lf.level * dir.sign() <= 0.0 {
            warnings.push(format!(
                "window {}: F_h = {:.1} N opposes the motion {}; window skipped",
                label(ph),
                lf.level,
                dir.name()
            ));
            continue;
        }
        out.push(Point {
            window: label(ph),
            direction: dir,
            v: lx.slope,
            se_v: lx.se_slope,
            f: lf.level,
            se_f: lf.se_level.max(1e-9),
            t_steady: (t[0], t[t.len() - 1]),
            weight: 1.0,
            p_ac: ph.f64("p_AC"),
            p_bd: ph.f64("p_BD"),
            repeat: ph.data.get("repeat").and_then(|v| v.as_bool()).unwrap_or(false),
            reference: ph.data.get("reference").and_then(|v| v.as_bool()).unwrap_or(false),
        });
    }
    if out.is_empty() {
        return Err(IdentifyError::input(
            file,
            "friction windows",
            format!(
                "none of the {} friction windows gives a steady sliding point: {}",
                phases.len(),
                warnings.join("; ")
            ),
        ));
    }
    Ok(out)
}

/// The steady-state fit of one direction; with `repeats` (the direction drifted), the
/// drift fit over `pts` and `repeats` together, started from the plain one.
fn fit_direction(
    pts: &[&Point],
    repeats: &[&Point],
    tau: Option<(f64, f64)>,
    dir: Direction,
    ds: &Dataset,
    opts: &Options,
    warnings: &mut Vec<String>,
) -> std::result::Result<DirectionFit, String> {
    let np = if opts.free_alpha { 5 } else { 4 };
    let v: Vec<f64> = pts.iter().map(|p| p.v.abs()).collect();
    let f: Vec<f64> = pts.iter().map(|p| p.f.abs()).collect();
    if pts.len() < np + 2 {
        return Err(format!("{} usable windows, need at least {} for {np} parameters", pts.len(), np + 2));
    }
    // Initial guesses from the data's shape: a line through the faster half for
    // F_C and σ2, the slowest point for F_S, the velocity where the excess falls
    // to 1/e of its initial value for v_s.
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
    let fast: Vec<usize> = idx[idx.len() / 2..].to_vec();
    let xs: Vec<Vec<f64>> = fast.iter().map(|&i| vec![1.0, v[i]]).collect();
    let ys: Vec<f64> = fast.iter().map(|&i| f[i]).collect();
    let (fc0, s20) = match crate::stats::wls(&xs, &ys, &vec![1.0; ys.len()]) {
        Some(f) if f.beta[0] > 0.0 && f.beta[1] > 0.0 => (f.beta[0], f.beta[1]),
        _ => (0.5 * f[idx[idx.len() - 1]], 1.0),
    };
    let fs0 = f[idx[0]].max(1.05 * (fc0 + s20 * v[idx[0]])) - s20 * v[idx[0]];
    let target = fc0 + (fs0 - fc0) / std::f64::consts::E;
    let vs0 = idx.iter().find(|&&i| f[i] - s20 * v[i] < target).map(|&i| v[i]).unwrap_or(v[idx[idx.len() / 2]]);
    let vs0 = vs0.max(v[idx[0]]);
    let mut starts = Vec::new();
    for m in [1.0, 0.5, 2.0] {
        let mut s = vec![fs0.max(1.0), fc0.max(1.0), vs0 * m, s20.max(1.0)];
        if opts.free_alpha {
            s.push(2.0);
        }
        starts.push(s);
    }
    let tr = vec![Transform::Positive; np];
    let model = |th: &[f64], x: f64| curve(th, x);
    // Effective variance: iterate the slope dF/dv from the current fit.
    let mut w: Vec<f64> = pts.iter().map(|p| 1.0 / (p.se_f * p.se_f)).collect();
    let mut res = fit(&model, &v, &f, &w, &starts, &tr, true)?;
    for _ in 0..2 {
        w = pts
            .iter()
            .zip(&v)
            .map(|(p, &vi)| {
                let h = 1e-6_f64.max(1e-4 * vi);
                let slope =
                    (curve(&res.theta, vi + h) - curve(&res.theta, (vi - h).max(0.0))) / (vi + h - (vi - h).max(0.0));
                1.0 / (p.se_f * p.se_f + (slope * p.se_v).powi(2))
            })
            .collect();
        res = fit(&model, &v, &f, &w, std::slice::from_ref(&res.theta), &tr, true)?;
    }
    let t0 = ds.rec.sensors.t().first().copied().unwrap_or(0.0);
    let (res, drift, v, f, n_fit) = if repeats.is_empty() {
        let n = v.len();
        (res, None, v, f, n)
    } else {
        let (res, d, v, f) = fit_drift(pts, repeats, &res.theta, np, t0, tau)?;
        let n = v.len();
        (res, Some(d), v, f, n)
    };
    let th = &res.theta;
    let set = match dir {
        Direction::Positive => ds.rig.rig.friction.positive,
        Direction::Negative => ds.rig.rig.friction.negative,
    };
    let sigma0 = opts.sigma0.unwrap_or(set.sigma0);
    let sigma1 = opts.sigma1.unwrap_or_else(|| (2.0 * (sigma0 * ds.rig.rig.mass).sqrt() - th[3]).max(0.0));
    let n = n_fit;
    let ss_res: f64 = res.residuals.iter().map(|r| r * r).sum();
    let fm = f.iter().sum::<f64>() / n as f64;
    let ss_tot: f64 = f.iter().map(|y| (y - fm).powi(2)).sum();
    let name = dir.name();
    // What the data cannot determine.
    let low = v.iter().filter(|&&x| x < th[2]).count();
    if low < 3 {
        warnings.push(format!(
            "{name}: only {low} windows below v_s = {:.4} m/s: v_s (and F_S) are poorly determined; map lower velocities",
            th[2]
        ));
    }
    for (i, (&value, &se)) in th.iter().zip(&res.stderr).enumerate().take(np) {
        for j in i + 1..np {
            let c = res.correlation(i, j);
            if c.abs() > 0.95 {
                warnings.push(format!(
                    "{name}: {} and {} are correlated ({c:+.3}): the data cannot separate them well",
                    DirectionFit::PARAMS[i],
                    DirectionFit::PARAMS[j]
                ));
            }
        }
        if se > 0.5 * value.abs() {
            warnings.push(format!(
                "{name}: {} = {value:.4e} has a standard error of {se:.1e}: not determined by these data",
                DirectionFit::PARAMS[i],
            ));
        }
    }
    for (p, rw) in pts.iter().zip(&res.robust_weights) {
        if *rw < 0.5 {
            warnings.push(format!("{name}: window {} is an outlier (weight {rw:.2})", p.window));
        }
    }
    Ok(DirectionFit {
        direction: dir,
        f_s: th[0],
        f_c: th[1],
        v_s: th[2],
        sigma2: th[3],
        alpha: if opts.free_alpha { th[4] } else { 2.0 },
        alpha_fitted: opts.free_alpha,
        sigma0,
        sigma1,
        stderr: with_tare_error(&res.stderr[..np], tare_force_variance(ds)),
        drift,
        points: n,
        rmse: (ss_res / n as f64).sqrt(),
        r2: if ss_tot > 0.0 { 1.0 - ss_res / ss_tot } else { f64::NAN },
        fit: res,
    })
}

/// The drift fit of one direction (module doc): θ = [F_S, F_C, v_s, σ2, (α), r_F, r_σ]
/// over the regular and the repeat windows, each at its steady part's mid-time,
/// weighted by the effective variance as the plain fit, started from its `plain` θ.
/// Returns the fit (the residuals and robust weights of `pts` first, then of
/// `repeats`), the drift, and the |v|, |F| fitted.
fn fit_drift(
    pts: &[&Point],
    repeats: &[&Point],
    plain: &[f64],
    np: usize,
    t0: f64,
    tau: Option<(f64, f64)>,
) -> std::result::Result<(FitResult, DriftFit, Vec<f64>, Vec<f64>), String> {
    let all: Vec<&Point> = pts.iter().chain(repeats).copied().collect();
    let v: Vec<f64> = all.iter().map(|p| p.v.abs()).collect();
    let f: Vec<f64> = all.iter().map(|p| p.f.abs()).collect();
    let times: Vec<f64> = all.iter().map(|p| 0.5 * (p.t_steady.0 + p.t_steady.1) - t0).collect();
    // The model sees the drift's time course s(t), not t.
    let t: Vec<f64> = times.iter().map(|&x| warm_up(tau.map(|t| t.0), x)).collect();
    let at = |th: &[f64], v: f64, t: f64| {
        let (kf, ks) = (1.0 + th[np] * t, 1.0 + th[np + 1] * t);
        let mut c = th[..np].to_vec();
        c[0] *= kf;
        c[1] *= kf;
        c[3] *= ks;
        curve(&c, v)
    };
    // x is the point's index: the model needs both its velocity and its time.
    let idx: Vec<f64> = (0..all.len()).map(|i| i as f64).collect();
    let model = |th: &[f64], i: f64| at(th, v[i as usize], t[i as usize]);
    let mut tr = vec![Transform::Positive; np];
    tr.extend([Transform::Free, Transform::Free]);
    let mut start = plain.to_vec();
    start.extend([0.0, 0.0]);
    let weights = |th: &[f64]| -> Vec<f64> {
        all.iter()
            .enumerate()
            .map(|(i, p)| {
                let h = 1e-6_f64.max(1e-4 * v[i]);
                let lo = (v[i] - h).max(0.0);
                let slope = (at(th, v[i] + h, t[i]) - at(th, lo, t[i])) / (v[i] + h - lo);
                1.0 / (p.se_f * p.se_f + (slope * p.se_v).powi(2))
            })
            .collect()
    };
    let mut res = fit(&model, &idx, &f, &weights(&start), &[start], &tr, true)?;
    for _ in 0..2 {
        res = fit(&model, &idx, &f, &weights(&res.theta), std::slice::from_ref(&res.theta), &tr, true)?;
    }
    let span = times.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x + t0), b.max(x + t0)));
    let drift = DriftFit {
        rate_force: res.theta[np],
        rate_force_se: res.stderr[np],
        rate_viscous: res.theta[np + 1],
        rate_viscous_se: res.stderr[np + 1],
        t0,
        span,
        tau,
    };
    Ok((res, drift, v, f))
}

/// Variance [N²] of the hydraulic force that the tare's offset estimates leave in
/// every window alike: `Σ A_i²·se_i²` over the chamber transmitters whose offset was
/// removed. A constant force error shifts F_S and F_C by the same amount in all
/// windows, so the fit's own covariance (which sees the windows' scatter only) cannot
/// contain it; without it the standard errors of F_S understated their scatter over
/// noise seeds twofold.
pub fn tare_force_variance(ds: &Dataset) -> f64 {
    let a = ds.rig.rig.cylinder.areas;
    [Channel::ChamberA, Channel::ChamberB, Channel::ChamberC, Channel::ChamberD]
        .iter()
        .zip(a)
        .filter_map(|(ch, area)| ds.tare.offset(ch.name()).filter(|o| o.applied).map(|o| (area * o.se).powi(2)))
        .sum()
}

/// The fit's standard errors `[F_S, F_C, v_s, σ2, (α)]` with the tare's common force
/// variance added to F_S and F_C (v_s, σ2 and α do not move with a constant force).
fn with_tare_error(stderr: &[f64], tare_var: f64) -> Vec<f64> {
    stderr.iter().enumerate().map(|(i, &se)| if i < 2 { (se * se + tare_var).sqrt() } else { se }).collect()
}

/// Runs the whole identification: points, fit per direction, warnings.
pub fn identify(ds: &Dataset, opts: &Options) -> Result<Report> {
    let mut warnings = Vec::new();
    let breakaways = breakaways(ds, &mut warnings)?;
    let (repeats, mut pts): (Vec<Point>, Vec<Point>) = points(ds, &mut warnings)?.into_iter().partition(|p| p.repeat);
    let drift = drift_checks(&pts, &repeats, &mut warnings);
    let t0 = ds.rec.sensors.t().first().copied().unwrap_or(0.0);
    let refs: Vec<&Point> = pts.iter().chain(&repeats).filter(|p| p.reference).collect();
    let tau = if drift.iter().any(|c| c.significant()) { warm_up_time_constant(&refs, t0) } else { None };
    let mut fits = [None, None];
    for (k, dir) in [Direction::Positive, Direction::Negative].into_iter().enumerate() {
        let mine: Vec<&Point> = pts.iter().filter(|p| p.direction == dir).collect();
        if mine.is_empty() {
            warnings.push(format!("{}: no usable window in this direction: it is not identified", dir.name()));
            continue;
        }
        // The repeat windows join the fit (with the drift model) where they showed a drift.
        let drifted = drift.iter().any(|c| c.direction == dir && c.significant());
        let again: Vec<&Point> =
            if drifted { repeats.iter().filter(|p| p.direction == dir).collect() } else { Vec::new() };
        match fit_direction(&mine, &again, tau, dir, ds, opts, &mut warnings) {
            Ok(f) => fits[k] = Some(f),
            Err(e) => warnings.push(format!("{}: fit failed: {e}", dir.name())),
        }
    }
    let [positive, negative] = fits;
    if positive.is_none() && negative.is_none() {
        return Err(IdentifyError::Fit(format!("no direction could be fitted: {}", warnings.join("; "))));
    }
    for f in positive.iter().chain(negative.iter()) {
        for (p, w) in pts.iter_mut().filter(|p| p.direction == f.direction).zip(&f.fit.robust_weights) {
            p.weight = *w;
        }
    }
    // The transients see the friction of their time: each direction's curve at the
    // middle of its breakaway ramp (the same curve without a drift).
    let at_ramp = |f: &Option<DirectionFit>| {
        f.as_ref().map(|f| match breakaways.iter().find(|b| b.direction == f.direction) {
            Some(b) => f.at(0.5 * (b.t.0 + b.t.1.unwrap_or(b.t.0))),
            None => f.clone(),
        })
    };
    let (pos_ramp, neg_ramp) = (at_ramp(&positive), at_ramp(&negative));
    let dynamic =
        if opts.dynamic { dynamic_fit(ds, [pos_ramp.as_ref(), neg_ramp.as_ref()], &mut warnings)? } else { None };
    Ok(Report { breakaways, positive, negative, points: pts, drift, dynamic, warnings })
}

/// Each repeat window against the window of the same direction and source pressures.
fn drift_checks(pts: &[Point], repeats: &[Point], warnings: &mut Vec<String>) -> Vec<DriftCheck> {
    let mut out = Vec::new();
    for r in repeats {
        // Both pressures equal where given (an absent one absent in both), one at least.
        let equal = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) => (a - b).abs() <= 1e-6 * a.abs().max(1.0),
            (a, b) => a.is_none() && b.is_none(),
        };
        let same = |p: &&Point| {
            p.direction == r.direction
                && (p.p_ac, p.p_bd) != (None, None)
                && equal(p.p_ac, r.p_ac)
                && equal(p.p_bd, r.p_bd)
        };
        let Some(first) = pts.iter().find(same) else {
            warnings.push(format!("repeat window {}: no earlier window at the same drive to compare with", r.window));
            continue;
        };
        out.push(DriftCheck::of(first, r));
    }
    // One warning per direction that drifted, naming its clearest pair.
    for dir in [Direction::Positive, Direction::Negative] {
        let clearest = out
            .iter()
            .filter(|c| c.direction == dir && c.significant())
            .max_by(|a, b| a.sigmas().max(a.force_sigmas()).total_cmp(&b.sigmas().max(b.force_sigmas())));
        if let Some(c) = clearest {
            warnings.push(format!(
                "{}: {DRIFT}: at the same drive the rod moved at {:.4} m/s at t = {:.0} s and {:.4} m/s at t = {:.0} s ({:+.1} %) with a friction force of {:.1} N and {:.1} N ({:+.1} %, {:.0}σ) — the oil warming or the seals bedding in? Fitted with a drift linear in time: F_S, F_C and sigma2 are extrapolated to the recording's start (t = 0 s); map at a steady oil temperature for values that need no drift model",
                dir.name(),
                c.first.1,
                c.first.0,
                c.repeat.1,
                c.repeat.0,
                100.0 * c.change(),
                c.force[0].0,
                c.force[1].0,
                100.0 * c.force_change(),
                c.sigmas().max(c.force_sigmas())
            ));
        }
    }
    out
}

/// The dynamic fit on the steady-state result, its failure a warning.
fn dynamic_fit(
    ds: &Dataset,
    fits: [Option<&DirectionFit>; 2],
    warnings: &mut Vec<String>,
) -> Result<Option<crate::friction_dynamic::DynamicFit>> {
    use crate::friction_dynamic as dy;
    let base = dy::base_friction(&ds.rig.rig.friction, fits);
    let drift = |t: f64| fits.map(|f| f.and_then(|f| f.drift.as_ref()).map_or((1.0, 1.0), |d| d.factors(t)));
    let segs = dy::segments(ds, &base, &drift, warnings)?;
    let position_lag = ds.rig.sensor(model::Channel::Position.name()).and_then(|s| s.response_time);
    match dy::fit(segs, ds.rig.rig.mass, &base, position_lag) {
        Ok(f) => {
            for (d, dd) in [("positive", &f.positive), ("negative", &f.negative)] {
                for (name, p) in [("sigma0", &dd.sigma0), ("sigma1", &dd.sigma1)] {
                    if let Some(r) = &p.reason {
                        warnings.push(format!(
                            "{d}: {name} not identifiable from the transients ({r}); the rig's {:.4e} is kept",
                            p.value
                        ));
                    }
                }
            }
            Ok(Some(f))
        }
        Err(e) => {
            warnings.push(format!("dynamic LuGre fit not made: {e}"));
            Ok(None)
        }
    }
}

impl Report {
    /// Fits that exist, positive first.
    pub fn fits(&self) -> impl Iterator<Item = &DirectionFit> {
        self.positive.iter().chain(self.negative.iter())
    }

    /// The breakaway search of `direction` (the last one if there are several).
    pub fn breakaway(&self, direction: Direction) -> Option<&Breakaway> {
        self.breakaways.iter().rev().find(|b| b.direction == direction)
    }

    /// RMS force residual over both directions [N].
    pub fn rmse(&self) -> f64 {
        let (mut s, mut n) = (0.0, 0usize);
        for f in self.fits() {
            s += f.fit.residuals.iter().map(|r| r * r).sum::<f64>();
            n += f.points;
        }
        (s / n.max(1) as f64).sqrt()
    }
}

impl crate::Report for Report {
    /// The `--json` object (SI units; schema in issue 5).
    fn to_json(&self) -> Value {
        let dir = |f: &Option<DirectionFit>| match f {
            None => Value::Null,
            Some(f) => {
                let mut se = serde_json::Map::new();
                for (k, s) in f.stderr.iter().enumerate() {
                    se.insert(DirectionFit::PARAMS[k].into(), json!(s));
                }
                json!({
                    "F_S": f.f_s, "F_C": f.f_c, "v_s": f.v_s, "sigma2": f.sigma2, "alpha": f.alpha,
                    "alpha_fitted": f.alpha_fitted, "sigma0": f.sigma0, "sigma1": f.sigma1,
                    "stderr": se, "points": f.points, "rmse": f.rmse, "r2": f.r2,
                    "drift": f.drift.map_or(Value::Null, |d| json!({
                        "rate_force": d.rate_force, "rate_force_se": d.rate_force_se,
                        "rate_sigma2": d.rate_viscous, "rate_sigma2_se": d.rate_viscous_se,
                        "t0": d.t0, "span": [d.span.0, d.span.1],
                        "tau": d.tau.map(|t| t.0), "tau_se": d.tau.map(|t| t.1),
                    })),
                })
            }
        };
        let brk = |d: Direction| match self.breakaway(d) {
            None => Value::Null,
            Some(b) => json!({ "F": b.f_measured, "F_daq": b.f_daq, "t": [b.t.0, b.t.1] }),
        };
        json!({
            "breakaway": { "positive": brk(Direction::Positive), "negative": brk(Direction::Negative) },
            "positive": dir(&self.positive),
            "negative": dir(&self.negative),
            "points": self.fits().map(|f| f.points).sum::<usize>(),
            "rmse": self.rmse(),
            "windows": self.points.iter().map(|p| json!({
                "window": p.window, "direction": p.direction.name(), "v": p.v, "se_v": p.se_v,
                "F": p.f, "se_F": p.se_f, "t_steady": [p.t_steady.0, p.t_steady.1], "weight": p.weight, "reference": p.reference,
            })).collect::<Vec<_>>(),
            "drift": self.drift.iter().map(|c| json!({
                "direction": c.direction.name(),
                "first": {"t": c.first.0, "v": c.first.1, "se_v": c.first.2},
                "repeat": {"t": c.repeat.0, "v": c.repeat.1, "se_v": c.repeat.2},
                "F": [c.force[0].0, c.force[1].0], "se_F": [c.force[0].1, c.force[1].1], "reference": c.reference,
                "change": c.change(), "force_change": c.force_change(), "significant": c.significant(),
            })).collect::<Vec<_>>(),
            "dynamic": self.dynamic.as_ref().map_or(Value::Null, |d| d.to_json()),
            "warnings": self.warnings,
        })
    }

    /// Human-readable report (bar, mm/s for reading; the JSON stays SI).
    fn text(&self) -> String {
        let mut s = String::new();
        for b in &self.breakaways {
            let n = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1} N"));
            s += &format!(
                "{} breakaway: F = {} (peak of F_h on the ramp; the daemon found {} from the rod's motion)\n",
                b.direction.name(),
                n(b.f_measured),
                n(b.f_daq)
            );
        }
        for f in self.fits() {
            let e = &f.stderr;
            s += &format!(
                "{} direction ({} windows, RMSE {:.2} N, R² {:.4}):\n  F_S    = {:9.2} ± {:.2} N\n  F_C    = {:9.2} ± {:.2} N\n  v_s    = {:9.5} ± {:.2e} m/s\n  sigma2 = {:9.1} ± {:.1} N·s/m\n  alpha  = {:9.3}{}\n  sigma0 = {:.4e} N/m (rig{})\n  sigma1 = {:.1} N·s/m ({})\n",
                f.direction.name(),
                f.points,
                f.rmse,
                f.r2,
                f.f_s,
                e[0],
                f.f_c,
                e[1],
                f.v_s,
                e[2],
                f.sigma2,
                e[3],
                f.alpha,
                if f.alpha_fitted { format!(" ± {:.3}", e[4]) } else { " (fixed)".into() },
                f.sigma0,
                "",
                f.sigma1,
                "critical damping 2·√(σ0·m) − σ2, or as given"
            );
            if let Some(d) = &f.drift {
                s += &format!(
                    "  drift  : F_S, F_C {:+.2} ± {:.2} %/min, sigma2 {:+.2} ± {:.2} %/min at t = 0 ({}, windows at t = {:.0}..{:.0} s; the values above are extrapolated to t = {:.0} s)\n",
                    6e3 * d.rate_force,
                    6e3 * d.rate_force_se,
                    6e3 * d.rate_viscous,
                    6e3 * d.rate_viscous_se,
                    match d.tau {
                        Some((tau, se)) => format!("a warm-up, τ = {tau:.0} ± {se:.0} s from the reference windows"),
                        None => "linear in time".to_string(),
                    },
                    d.span.0,
                    d.span.1,
                    d.t0
                );
            }
        }
        for c in &self.drift {
            s += &format!(
                "{} {} window: v = {:.4} m/s at t = {:.0} s, {:.4} m/s at t = {:.0} s ({:+.2} %), F {:.1} N, {:.1} N ({:+.2} %{})\n",
                c.direction.name(),
                if c.reference { "reference" } else { "repeat" },
                c.first.1,
                c.first.0,
                c.repeat.1,
                c.repeat.0,
                100.0 * c.change(),
                c.force[0].0,
                c.force[1].0,
                100.0 * c.force_change(),
                if c.significant() { format!(": {DRIFT}") } else { ", within the noise: no drift seen".to_string() }
            );
        }
        if let Some(d) = &self.dynamic {
            s += &d.text();
        }
        for w in &self.warnings {
            s += &format!("warning: {w}\n");
        }
        s
    }

    /// Plot: F against signed v per direction, fitted curves (parameters in the
    /// legend), residuals below.
    fn plot(&self, path: &Path) -> Result<()> {
        // The fitted drift of the force at the point's velocity between t = 0 and its time.
        let drifted = |f: &DirectionFit, p: &Point| {
            f.at(0.5 * (p.t_steady.0 + p.t_steady.1)).force(p.v.abs()) - f.force(p.v.abs())
        };
        let mut series = Vec::new();
        for f in self.fits() {
            let sg = f.direction.sign();
            let pts: Vec<&Point> = self.points.iter().filter(|p| p.direction == f.direction).collect();
            let vmax = pts.iter().map(|p| p.v.abs()).fold(0.0, f64::max);
            series.push(Series {
                label: f.direction.name().into(),
                note: format!(
                    "F_S = {:.0} N, F_C = {:.0} N, v_s = {:.1} mm/s, σ2 = {:.0} N·s/m",
                    f.f_s,
                    f.f_c,
                    f.v_s * 1e3,
                    f.sigma2
                ),
                // With a drift fitted, each point moved to t = 0 by the drift between.
                points: pts.iter().map(|p| (p.v * 1e3, p.f - sg * drifted(f, p))).collect(),
                curve: (0..=200).map(|k| vmax * k as f64 / 200.0).map(|v| (sg * v * 1e3, sg * f.force(v))).collect(),
                residuals: pts
                    .iter()
                    .map(|p| (p.v * 1e3, p.f - sg * drifted(f, p) - sg * f.force(p.v.abs())))
                    .collect(),
            });
        }
        let l = Labels {
            title: if self.fits().any(|f| f.drift.is_some()) {
                "Friction map: friction force at steady velocity (moved to t = 0 by the fitted drift), LuGre steady-state fit"
            } else {
                "Friction map: friction force at steady velocity, LuGre steady-state fit"
            },
            x: "velocity v [mm/s]",
            y: "friction force F [N]",
            residual: "residual [N]",
        };
        fit_plot(path, &l, &series)?;
        if let Some(d) = &self.dynamic {
            crate::friction_dynamic::plot(d, &crate::friction_dynamic::plot_path(path))?;
        }
        Ok(())
    }

    /// Writes F_S, F_C, v_s, σ2 (and α when fitted) per direction into the rig file,
    /// and σ0, σ1 of the dynamic fit where they were identified (the rig's values stay
    /// otherwise; the report's warnings say so).
    fn write_rig_reporting(&self, path: &Path, _: &mut crate::Progress<'_>) -> Result<Vec<Change>> {
        let mut e = RigEdit::open(path)?;
        for f in self.fits() {
            let t = ["friction", f.direction.name()];
            e.set(&t, "F_S", quantity(f.f_s, "N"));
            e.set(&t, "F_C", quantity(f.f_c, "N"));
            e.set(&t, "v_s", quantity(f.v_s, "m/s"));
            e.set(&t, "sigma2", quantity(f.sigma2, "N*s/m"));
            if f.alpha_fitted {
                e.set(
                    &t,
                    "alpha",
                    toml_edit::Value::from(config::rigwrite::sig(f.alpha, 5).parse::<f64>().unwrap_or(f.alpha)),
                );
            }
            if let Some(d) = &self.dynamic {
                let dd = d.direction(f.direction);
                if dd.sigma0.identified {
                    e.set(&t, "sigma0", quantity(dd.sigma0.value, "N/m"));
                }
                if dd.sigma1.identified {
                    e.set(&t, "sigma1", quantity(dd.sigma1.value, "N*s/m"));
                }
            }
        }
        Ok(e.save()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(t: f64, p_ac: Option<f64>, p_bd: Option<f64>, repeat: bool) -> Point {
        Point {
            window: format!("at {t} s"),
            direction: Direction::Positive,
            v: 0.05,
            se_v: 1e-6,
            f: 500.0,
            se_f: 1.0,
            t_steady: (t, t + 1.0),
            weight: 1.0,
            p_ac,
            p_bd,
            repeat,
            reference: false,
        }
    }

    #[test]
    fn a_repeat_window_pairs_with_the_window_of_both_its_source_pressures() {
        // With a back pressure every forward window has the same p_BD: p_AC tells them apart.
        let pts = [window(10.0, Some(9e5), Some(5e5), false), window(20.0, Some(12e5), Some(5e5), false)];
        let rep = [window(30.0, Some(12e5), Some(5e5), true)];
        let mut w = Vec::new();
        let c = drift_checks(&pts, &rep, &mut w);
        assert_eq!((c.len(), c[0].first.0), (1, 20.5), "{w:?}");
        // A recording whose phases give p_BD only (another program's) still pairs on it.
        let pts = [window(10.0, None, Some(15e5), false), window(20.0, None, Some(12e5), false)];
        let c = drift_checks(&pts, &[window(30.0, None, Some(12e5), true)], &mut w);
        assert_eq!(c[0].first.0, 20.5);
        // Without any pressure, or with p_AC on one side only, nothing to pair with.
        let pts = [window(10.0, None, None, false), window(20.0, None, Some(12e5), false)];
        for r in [window(30.0, None, None, true), window(30.0, Some(2e6), Some(12e5), true)] {
            let mut w = Vec::new();
            assert!(drift_checks(&pts, &[r], &mut w).is_empty());
            assert!(w[0].contains("no earlier window at the same drive"), "{w:?}");
        }
    }

    /// Points on a drifting curve, exact: the drift fit gives the curve at t = 0 and
    /// the rates, where the plain fit gives an average (an independent check: the
    /// points come from the written-out law, not from the fit's model function).
    #[test]
    fn the_drift_fit_recovers_the_curve_at_the_start_and_both_rates() {
        let (fs, fc, vs, s2, rf, rs) = (740.0, 420.0, 0.03, 3000.0, -3e-4, -1.5e-3);
        let law = |v: f64, t: f64| {
            let (f_s, f_c, sigma2) = (fs * (1.0 + rf * t), fc * (1.0 + rf * t), s2 * (1.0 + rs * t));
            f_c + (f_s - f_c) * (-(v / vs).powi(2)).exp() + sigma2 * v
        };
        let point = |v: f64, t: f64, repeat: bool| Point {
            v,
            f: law(v, t),
            t_steady: (t - 0.5, t + 0.5),
            repeat,
            ..window(t, None, None, false)
        };
        // Interleaved in time like the map: velocities rising from t = 40 s to 140 s,
        // three of them again at the end.
        let speeds: Vec<f64> = (0..20).map(|k| 0.002 * 1.2f64.powi(k)).collect();
        let pts: Vec<Point> = speeds.iter().enumerate().map(|(k, &v)| point(v, 40.0 + 5.0 * k as f64, false)).collect();
        let again: Vec<Point> =
            [5, 10, 19].iter().enumerate().map(|(j, &k)| point(speeds[k], 145.0 + 3.0 * j as f64, true)).collect();
        let (p, r): (Vec<&Point>, Vec<&Point>) = (pts.iter().collect(), again.iter().collect());
        let plain = [fs, fc, vs, s2];
        let (res, d, _, _) = fit_drift(&p, &r, &plain, 4, 0.0, None).unwrap();
        let th = &res.theta;
        for (got, want) in [(th[0], fs), (th[1], fc), (th[2], vs), (th[3], s2)] {
            assert!((got / want - 1.0).abs() < 1e-6, "{th:?}");
        }
        assert!((d.rate_force / rf - 1.0).abs() < 1e-4 && (d.rate_viscous / rs - 1.0).abs() < 1e-4, "{d:?}");
        assert_eq!(d.span, (40.0, 151.0));
        // The residuals are the repeat windows' last, and all but zero.
        assert_eq!(res.residuals.len(), 23);
        assert!(res.residuals.iter().all(|e| e.abs() < 1e-6), "{:?}", res.residuals);
    }

    /// A first-order warm-up, written out (X0·(1 + d·(1 − e^(−t/τ)))): the reference
    /// windows give τ, and the drift fit along that course gives the curve at t = 0;
    /// a straight line through the same points extrapolates too far back.
    #[test]
    fn a_warm_up_seen_by_reference_windows_is_extrapolated_along_its_course() {
        let (fs, fc, vs, s2, tau) = (740.0, 420.0, 0.03, 3000.0, 150.0);
        let law = |v: f64, t: f64| {
            let g = 1.0 - (-t / tau).exp();
            let (f_s, f_c, sigma2) = (fs * (1.0 - 0.06 * g), fc * (1.0 - 0.06 * g), s2 * (1.0 - 0.25 * g));
            f_c + (f_s - f_c) * (-(v / vs).powi(2)).exp() + sigma2 * v
        };
        let point = |v: f64, t: f64, repeat: bool, reference: bool| Point {
            v,
            f: law(v, t),
            t_steady: (t - 0.5, t + 0.5),
            repeat,
            reference,
            ..window(t, None, None, false)
        };
        let speeds: Vec<f64> = (0..20).map(|k| 0.002 * 1.2f64.powi(k)).collect();
        let mut pts: Vec<Point> =
            speeds.iter().enumerate().map(|(k, &v)| point(v, 45.0 + 5.0 * k as f64, false, false)).collect();
        pts.push(point(0.04, 42.0, false, true));
        let mut again: Vec<Point> = [70.0, 98.0, 126.0, 154.0].iter().map(|&t| point(0.04, t, true, true)).collect();
        again.extend([10, 19].iter().enumerate().map(|(j, &k)| point(speeds[k], 157.0 + 3.0 * j as f64, true, false)));
        let refs: Vec<&Point> = pts.iter().chain(&again).filter(|p| p.reference).collect();
        let (got_tau, se) = warm_up_time_constant(&refs, 0.0).expect("τ from five references");
        assert!((got_tau / tau - 1.0).abs() < 1e-3 && se < 1.0, "τ = {got_tau} ± {se}");
        assert_eq!(warm_up_time_constant(&refs[..3], 0.0), None, "three references do not make a τ");
        let (p, r): (Vec<&Point>, Vec<&Point>) = (pts.iter().collect(), again.iter().collect());
        let err = |tau| {
            let (res, _, _, _) = fit_drift(&p, &r, &[fs, fc, vs, s2], 4, 0.0, tau).unwrap();
            [res.theta[0] / fs - 1.0, res.theta[1] / fc - 1.0, res.theta[3] / s2 - 1.0]
        };
        let along = err(Some((got_tau, se)));
        assert!(along.iter().all(|e| e.abs() < 1e-4), "along the warm-up: {along:?}");
        let line = err(None);
        assert!(line[2] < -0.02, "a straight line overshoots back to t = 0: {line:?}");
    }

    #[test]
    fn the_tare_error_adds_in_quadrature_to_the_forces_only() {
        // F_S and F_C: √(0.3² + 0.4²) = 0.5; v_s, σ2 and α unchanged.
        let se = with_tare_error(&[0.3, 0.3, 1e-4, 9.0, 0.01], 0.16);
        assert_eq!(se.len(), 5);
        assert!((se[0] - 0.5).abs() < 1e-12 && (se[1] - 0.5).abs() < 1e-12, "{se:?}");
        assert_eq!(&se[2..], &[1e-4, 9.0, 0.01]);
        assert_eq!(with_tare_error(&[0.3, 0.2], 0.0), vec![0.3, 0.2]);
    }
}
