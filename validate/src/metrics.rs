//! Metrics: how far the model is from the bench, per signal, per reference step,
//! per valve and in energy. Everything is SI (m, Pa, s, J); fit is in percent.
//!
//! - per signal: RMSE, NRMSE fit `100·(1 − ‖y − ŷ‖/‖y − ȳ‖)` (y bench, ŷ model; 100 %
//!   is perfect, 0 % is no better than the bench's mean, negative is worse), maximum
//!   absolute error, and the [`tube`](crate::tube) fraction;
//! - per step of the reference: the step metrics of [`model::experiment`] (start
//!   delay to the first 1 mm of motion, 2 % settling time, overshoot) and the
//!   steady-state error of the hold that follows, for model and bench — the same
//!   code that scores the model's own closed-loop experiments, so the numbers mean the
//!   same thing everywhere;
//! - valve switchings (command edges) per valve, model against bench;
//! - energy in, out, dissipated and efficiency (MODEL.md §5): the model's from its
//!   quadratures ([`model::energy::Energy`]); the bench's estimated from the recorded
//!   pressures and position with the rig's pump displacements and leakage (the bench
//!   has no pump flow meter in position runs).

use crate::align::Aligned;
use crate::replay::{Setup, Simulated};
use crate::tube::{self, Tube};
use crate::{Mode, Options, ValidateError, SIGNALS};
use model::energy::Energy;
use model::experiment::{Profile, Segment};
use model::rig::PumpSuction;
use model::Channel;
use model::Rig;
use recording::VALVES;
use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};

/// Error metrics of one signal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SignalMetrics {
    /// Root-mean-square error [SI].
    pub rmse: f64,
    /// NRMSE fit [%] (`None` when the bench signal is constant).
    pub fit: Option<f64>,
    /// Maximum absolute error [SI].
    pub max_abs: f64,
    /// Fraction of samples outside the tube [-].
    pub tube_outside: f64,
    /// Samples compared (both finite).
    pub n: usize,
}

/// RMSE, fit and maximum error over the ticks where both signals are finite.
/// `None` when no tick has both.
pub fn error_metrics(bench: &[f64], model: &[f64]) -> Option<(f64, Option<f64>, f64, usize)> {
    let pairs = || bench.iter().zip(model).filter(|(b, m)| b.is_finite() && m.is_finite());
    let n = pairs().count();
    if n == 0 {
        return None;
    }
    let mean = pairs().map(|(b, _)| b).sum::<f64>() / n as f64;
    let (mut se, mut sv, mut max_abs) = (0.0, 0.0, 0.0f64);
    for (b, m) in pairs() {
        let e = b - m;
        se += e * e;
        sv += (b - mean) * (b - mean);
        max_abs = max_abs.max(e.abs());
    }
    let rmse = (se / n as f64).sqrt();
    let fit = (sv > 0.0).then(|| 100.0 * (1.0 - (se / sv).sqrt()));
    Some((rmse, fit, max_abs, n))
}

/// Step-response figures of one trajectory (model or bench) for one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepFigures {
    /// Step to the first 1 mm of motion [s] (`None`: never moved 1 mm).
    pub start_delay: Option<f64>,
    /// 2 % settling time [s] (`None`: did not settle before the reference moved again).
    pub settling_time: Option<f64>,
    /// Overshoot beyond the target in the step's direction [m].
    pub overshoot: f64,
    /// Mean x_ref − x over the last second of the hold after the step [m] (`None`
    /// when the step is not followed by a hold of at least 2 s).
    pub steady_state_error: Option<f64>,
}

/// One reference step: the model's figures at top level, the bench's beside them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepResult {
    /// Step time (from the first sample) [s].
    pub t: f64,
    /// Reference before [m].
    pub from: f64,
    /// Reference after [m].
    pub to: f64,
    /// The model's figures.
    #[serde(flatten)]
    pub model: StepFigures,
    /// The bench's figures.
    pub bench: StepFigures,
}

/// Steady-state error of one hold (every hold of ≥ 2 s, after steps and ramps).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HoldResult {
    /// Hold start [s].
    pub start: f64,
    /// Hold end [s].
    pub end: f64,
    /// Reference [m].
    pub reference: f64,
    /// Model: mean x_ref − x over the last second [m].
    pub model: f64,
    /// Bench: the same [m].
    pub bench: f64,
}

/// Command edges of one valve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Switchings {
    /// On the bench (recorded commands).
    pub bench: u64,
    /// In the model (the replay's commands).
    pub model: u64,
}

/// Energy figures in the JSON's names (MODEL.md §5) [J], η [-].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EnergyFigures {
    /// Hydraulic input ∫ Σ q_out,i·Δp_i dt [J].
    #[serde(rename = "E_in")]
    pub e_in: f64,
    /// Mechanical output ∫ F_h·v dt [J].
    #[serde(rename = "E_out")]
    pub e_out: f64,
    /// E_in − E_out [J].
    #[serde(rename = "E_diss")]
    pub e_diss: f64,
    /// E_out / E_in [-].
    pub eta: f64,
}

impl From<Energy> for EnergyFigures {
    fn from(e: Energy) -> Self {
        EnergyFigures { e_in: e.e_in, e_out: e.e_out, e_diss: e.e_diss(), eta: e.efficiency() }
    }
}

/// Energy of bench (estimated, `None` without the pressure channels) and model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EnergyResult {
    /// Bench estimate from the recorded signals.
    pub bench: Option<EnergyFigures>,
    /// Model quadratures.
    pub model: EnergyFigures,
}

/// Replay facts (how long it took, how hard the solver worked).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReplayFacts {
    /// Wall time of the replay [s].
    pub wall_time: f64,
    /// Accepted solver steps.
    pub solver_steps: u64,
    /// Rejected solver steps.
    pub solver_rejected: u64,
}

/// One violated limit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Violation {
    /// Signal or group (`x`, `p_A`, `steps`, `valves`, `energy`).
    pub signal: String,
    /// The metric (`fit`, `rmse`, `settling_time`, …).
    pub metric: String,
    /// The limit's key in the thresholds file (`fit_min`, …).
    pub limit_key: String,
    /// The measured value [SI].
    pub value: f64,
    /// The limit [SI].
    pub limit: f64,
    /// One line for people.
    pub message: String,
}

/// A list of (name, value) pairs serialised as a JSON object in that order (the JSON
/// lists signals in report order, x first, not alphabetically).
#[derive(Debug, Clone, PartialEq)]
pub struct Ordered<T>(pub Vec<(String, T)>);

impl<T> Ordered<T> {
    /// The value called `name`.
    pub fn get(&self, name: &str) -> Option<&T> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }
}

impl<T: Serialize> Serialize for Ordered<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

/// Everything scored for one file: the `files[]` element of the `--json` output.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FileResult {
    /// The recording, as given.
    pub file: String,
    /// `closed-loop` or `valves`.
    pub mode: Mode,
    /// The rig's name (`--rig`).
    pub rig: String,
    /// The experiment's name, if known.
    pub experiment: Option<String>,
    /// Ticks replayed.
    pub samples: usize,
    /// Recording length [s].
    pub duration: f64,
    /// Per signal.
    pub signals: Ordered<SignalMetrics>,
    /// Per reference step.
    pub steps: Vec<StepResult>,
    /// Per hold of ≥ 2 s.
    pub holds: Vec<HoldResult>,
    /// Per valve.
    pub valve_switchings: Ordered<Switchings>,
    /// Fraction of ticks whose eleven model commands equal the bench's [-].
    pub command_match: Option<f64>,
    /// Energy.
    pub energy: EnergyResult,
    /// Replay facts.
    pub replay: ReplayFacts,
    /// Remarks: inputs that fell back, channels not recorded, gaps.
    pub notes: Vec<String>,
    /// Violated limits (filled by [`crate::thresholds::Thresholds::check`]).
    pub violations: Vec<Violation>,
}

impl FileResult {
    /// True when no limit is violated.
    pub fn passed(&self) -> bool {
        self.violations.is_empty()
    }
}

/// Rebuilds the reference profile from the recorded per-tick reference, so the
/// step and hold metrics of [`model::experiment`] apply to any recording, with or
/// without an experiment file: a tick that changes by at least `step_min` is a step,
/// a smaller change is part of a ramp, no change is a hold. Time 0 = tick 0.
pub fn profile_from_samples(x_ref: &[f64], dt: f64) -> Profile {
    const STEP_MIN: f64 = 1e-4; // 0.1 mm in one tick: faster than any ramp of the bench
    #[derive(PartialEq, Clone, Copy)]
    enum Run {
        Hold,
        Ramp,
    }
    let initial = x_ref.first().copied().unwrap_or(0.0);
    let mut segments = Vec::new();
    let mut run: Option<(Run, usize, f64)> = None; // kind, ticks, last value
    let flush = |segments: &mut Vec<Segment>, run: &mut Option<(Run, usize, f64)>| {
        if let Some((kind, ticks, to)) = run.take() {
            let duration = ticks as f64 * dt;
            segments.push(match kind {
                Run::Hold => Segment::Hold { duration },
                Run::Ramp => Segment::Ramp { to, duration },
            });
        }
    };
    for k in 1..x_ref.len() {
        let (a, b) = (x_ref[k - 1], x_ref[k]);
        let d = b - a;
        let kind = if d.abs() <= 1e-12 + 1e-9 * a.abs() {
            Run::Hold
        } else if d.abs() >= STEP_MIN {
            // The interval held the old value; the jump happens at tick k.
            match &mut run {
                Some((Run::Hold, ticks, _)) => *ticks += 1,
                _ => {
                    flush(&mut segments, &mut run);
                    run = Some((Run::Hold, 1, a));
                }
            }
            flush(&mut segments, &mut run);
            segments.push(Segment::Step { to: b });
            continue;
        } else {
            Run::Ramp
        };
        match &mut run {
            Some((k0, ticks, last)) if *k0 == kind => {
                *ticks += 1;
                *last = b;
            }
            _ => {
                flush(&mut segments, &mut run);
                run = Some((kind, 1, b));
            }
        }
    }
    flush(&mut segments, &mut run);
    // The last sample holds for one more period (the profile's value after its end).
    Profile { initial, segments }
}

/// Step and hold results for model and bench position.
pub fn step_results(
    t: &[f64],
    x_bench: &[f64],
    x_model: &[f64],
    x_ref: &[f64],
    dt: f64,
) -> (Vec<StepResult>, Vec<HoldResult>) {
    let profile = profile_from_samples(x_ref, dt);
    // Both trajectories scored alike, samples with NaN position left out.
    let metrics = |x: &[f64]| {
        let n = t.len().min(x.len()).min(x_ref.len());
        let keep: Vec<usize> = (0..n).filter(|&k| x[k].is_finite()).collect();
        let tk: Vec<f64> = keep.iter().map(|&k| t[k]).collect();
        let xk: Vec<f64> = keep.iter().map(|&k| x[k]).collect();
        let ek: Vec<f64> = keep.iter().map(|&k| x_ref[k] - x[k]).collect();
        (model::experiment::step_metrics(&tk, &xk, &profile), model::experiment::hold_metrics(&tk, &ek, &profile))
    };
    let ((m_steps, m_holds), (b_steps, b_holds)) = (metrics(x_model), metrics(x_bench));
    let sse = |holds: &[model::experiment::HoldMetrics], ts: f64| {
        holds.iter().find(|h| (h.start - ts).abs() < 0.5 * dt).map(|h| h.steady_state_error).filter(|e| e.is_finite())
    };
    let figures = |s: &model::experiment::StepMetrics, holds: &[model::experiment::HoldMetrics]| StepFigures {
        start_delay: s.start_delay,
        settling_time: s.settling_time,
        overshoot: s.overshoot,
        steady_state_error: sse(holds, s.t),
    };
    let steps = m_steps
        .iter()
        .zip(&b_steps)
        .map(|(m, b)| StepResult {
            t: m.t,
            from: m.from,
            to: m.to,
            model: figures(m, &m_holds),
            bench: figures(b, &b_holds),
        })
        .collect();
    let holds = m_holds
        .iter()
        .zip(&b_holds)
        .map(|(m, b)| HoldResult {
            start: m.start,
            end: m.end,
            reference: m.reference,
            model: m.steady_state_error,
            bench: b.steady_state_error,
        })
        .collect();
    (steps, holds)
}

/// Command edges (0→1 and 1→0) of valve `i`.
pub fn switchings(commands: &[[bool; 11]], i: usize) -> u64 {
    commands.windows(2).filter(|w| w[0][i] != w[1][i]).count() as u64
}

/// The bench's energy, estimated from recorded signals (MODEL.md §5): pump delivery
/// `D_i·n − q_leak,i(Δp_i)` (the rig's displacement, speed and leakage) against the
/// measured pressure rise `Δp_i = p_i − p_suction`, and `∫ F_h dx` with `F_h` from the
/// measured chamber pressures and the rig's areas (∫ F_h·v dt without differentiating
/// a noisy position). Trapezoidal rule; intervals with a missing sample count 0.
/// `None` when a pump or chamber pressure is not recorded.
pub fn bench_energy(data: &Aligned, rig: &Rig, p_tank: &[f64]) -> Option<Energy> {
    let p = |c: Channel| data.signal(c.name());
    let [p1, p2, p3] = Channel::PUMP_OUTLETS.map(p);
    let pumps = [p1?, p2?, p3?];
    let [a, b, c, d] = Channel::CHAMBERS.map(p);
    let ch = [a?, b?, c?, d?];
    let x = p(Channel::Position)?;
    let n = data.len();
    let f_h = |k: usize| rig.cylinder.hydraulic_force([ch[0][k], ch[1][k], ch[2][k], ch[3][k]]);
    let power_in = |k: usize| {
        let suction = match rig.pump.suction {
            PumpSuction::Tank => p_tank[k],
            PumpSuction::Atmosphere => 0.0,
        };
        rig.pump
            .pumps
            .iter()
            .zip(&pumps)
            .map(|(pump, pc)| {
                let f = model::components::pump::flow(pump.displacement, rig.pump.speed, &pump.leakage, pc[k], suction);
                -f.q * (pc[k] - suction)
            })
            .sum::<f64>()
    };
    let mut e = Energy::default();
    let mut prev_in = power_in(0);
    let mut prev_f = f_h(0);
    for k in 1..n {
        let (pin, fh) = (power_in(k), f_h(k));
        let dt = data.t[k] - data.t[k - 1];
        let de_in = 0.5 * (prev_in + pin) * dt;
        let de_out = 0.5 * (prev_f + fh) * (x[k] - x[k - 1]);
        if de_in.is_finite() {
            e.e_in += de_in;
        }
        if de_out.is_finite() {
            e.e_out += de_out;
        }
        prev_in = pin;
        prev_f = fh;
    }
    Some(e)
}

/// Scores a replay against its recording (violations are left empty: see
/// [`crate::thresholds::Thresholds::check`]).
pub fn score(data: &Aligned, sim: &Simulated, setup: &Setup, options: &Options) -> Result<FileResult, ValidateError> {
    let dt = data.dt;
    let mut signals = Vec::new();
    for name in SIGNALS.map(Channel::name) {
        let (Some(b), Some(m)) = (data.signal(name), sim.signal(name)) else { continue };
        let Some((rmse, fit, max_abs, n)) = error_metrics(b, m) else { continue };
        let tube: Tube = options.thresholds.tube(name);
        let tube_outside = tube::check(b, m, dt, tube).fraction();
        signals.push((name.to_string(), SignalMetrics { rmse, fit, max_abs, tube_outside, n }));
    }
    let (steps, holds) =
        match (&data.x_ref, data.signal(Channel::Position.name()), sim.signal(Channel::Position.name())) {
            (Some(r), Some(xb), Some(xm)) => step_results(&sim.t, xb, xm, r, dt),
            _ => (Vec::new(), Vec::new()),
        };
    let valve_switchings = match &data.commands {
        Some(bc) => Ordered(
            VALVES
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    (v.to_string(), Switchings { bench: switchings(bc, i), model: switchings(&sim.commands, i) })
                })
                .collect(),
        ),
        None => Ordered(Vec::new()),
    };
    let command_match = data.commands.as_ref().map(|bc| {
        let same = bc.iter().zip(&sim.commands).filter(|(a, b)| a == b).count();
        same as f64 / bc.len().max(1) as f64
    });
    let energy = EnergyResult {
        bench: bench_energy(data, &setup.rig, &sim.p_tank).map(EnergyFigures::from),
        model: sim.energy.into(),
    };
    let mut notes = data.notes.clone();
    notes.extend(setup.notes.iter().cloned());
    notes.extend(sim.notes.iter().cloned());
    Ok(FileResult {
        file: data.file.display().to_string(),
        mode: options.mode,
        rig: setup.rig.name.clone(),
        experiment: setup.experiment.clone(),
        samples: data.len(),
        duration: data.len() as f64 * dt,
        signals: Ordered(signals),
        steps,
        holds,
        valve_switchings,
        command_match,
        energy,
        replay: ReplayFacts {
            wall_time: sim.wall.as_secs_f64(),
            solver_steps: sim.stats.steps,
            solver_rejected: sim.stats.rejected,
        },
        notes,
        violations: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_metrics_match_hand_computed_values() {
        // y = 1 2 3 4, ŷ = 1 2 3 5: ‖e‖ = 1, ȳ = 2.5, ‖y − ȳ‖ = √5.
        let (rmse, fit, max_abs, n) = error_metrics(&[1.0, 2.0, 3.0, 4.0], &[1.0, 2.0, 3.0, 5.0]).unwrap();
        assert_eq!(n, 4);
        assert!((rmse - 0.5).abs() < 1e-15, "{rmse}");
        assert!((fit.unwrap() - 100.0 * (1.0 - 1.0 / 5f64.sqrt())).abs() < 1e-12, "{fit:?}");
        assert!((fit.unwrap() - 55.278_640_450_004).abs() < 1e-9);
        assert_eq!(max_abs, 1.0);
    }

    #[test]
    fn error_metrics_skip_nan_and_handle_constant_bench() {
        let (rmse, fit, max_abs, n) = error_metrics(&[2.0, f64::NAN, 2.0], &[1.0, 0.0, 3.0]).unwrap();
        assert_eq!(n, 2);
        assert_eq!(rmse, 1.0);
        assert_eq!(fit, None);
        assert_eq!(max_abs, 1.0);
        assert!(error_metrics(&[f64::NAN], &[1.0]).is_none());
        // Perfect agreement is 100 %; the mean is 0 %.
        assert_eq!(error_metrics(&[1.0, 3.0], &[1.0, 3.0]).unwrap().1, Some(100.0));
        assert_eq!(error_metrics(&[1.0, 3.0], &[2.0, 2.0]).unwrap().1, Some(0.0));
    }

    #[test]
    fn profile_is_rebuilt_from_the_recorded_reference() {
        let original = Profile::reference_position(0.05, 0.05);
        let dt = 1e-3;
        let n = (original.duration() / dt).round() as usize;
        let samples: Vec<f64> = (0..n).map(|k| original.value(k as f64 * dt)).collect();
        let p = profile_from_samples(&samples, dt);
        let steps: Vec<(f64, f64, f64)> = p.steps();
        let want = original.steps();
        assert_eq!(steps.len(), want.len());
        for (a, b) in steps.iter().zip(&want) {
            assert!((a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-12 && (a.2 - b.2).abs() < 1e-12, "{a:?} {b:?}");
        }
        for k in (0..n).step_by(7) {
            let t = k as f64 * dt;
            assert!((p.value(t) - original.value(t)).abs() < 1e-9, "t = {t}");
        }
        assert_eq!(p.holds(2.0).len(), original.holds(2.0).len());
    }

    #[test]
    fn step_metrics_of_a_constructed_response() {
        // Reference steps 0 → 0.05 m at 1 s; the response waits 0.1 s, then rises
        // linearly over 0.2 s to 0.051 m (1 mm overshoot) and stays there.
        let dt = 1e-3;
        let n = 4000;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
        let r: Vec<f64> = t.iter().map(|&t| if t >= 1.0 { 0.05 } else { 0.0 }).collect();
        let x: Vec<f64> = t
            .iter()
            .map(|&t| {
                if t < 1.1 {
                    0.0
                } else if t < 1.3 {
                    0.051 * (t - 1.1) / 0.2
                } else {
                    0.051
                }
            })
            .collect();
        let (steps, holds) = step_results(&t, &x, &x, &r, dt);
        assert_eq!(steps.len(), 1);
        let s = steps[0].model;
        assert_eq!(steps[0].t, 1.0);
        // 1 mm of 51 mm over 0.2 s: 0.1 + 0.2/51 s.
        let d = s.start_delay.unwrap();
        assert!((d - (0.1 + 0.2 / 51.0)).abs() < 1.5e-3, "{d}");
        // Within 2 % of 50 mm (1 mm) of the final 51 mm from 50 mm on: 0.1 + 0.2·50/51.
        let st = s.settling_time.unwrap();
        assert!((st - (0.1 + 0.2 * 50.0 / 51.0)).abs() < 1.5e-3, "{st}");
        assert!((s.overshoot - 1e-3).abs() < 1e-9, "{}", s.overshoot);
        assert!((s.steady_state_error.unwrap() + 1e-3).abs() < 1e-9);
        assert_eq!(steps[0].bench, s);
        assert_eq!(holds.len(), 1, "the 1 s hold before the step is shorter than 2 s");
    }

    #[test]
    fn switchings_count_edges() {
        let mut c = vec![[false; 11]; 6];
        c[2][0] = true;
        c[3][0] = true;
        c[5][0] = true;
        c[1][10] = true;
        assert_eq!(switchings(&c, 0), 3);
        assert_eq!(switchings(&c, 10), 2);
        assert_eq!(switchings(&c, 4), 0);
    }
}
