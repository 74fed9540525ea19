//! Reference profiles (steps, ramps, holds, sines) and the closed-loop position
//! experiment on the simulated bench: controller and plant stepped at the controller
//! period, with step-response metrics and energy figures.

use crate::circuits::deha::{DehaBench, DehaState};
use crate::controller::{Controller, ControllerOutput};
use crate::energy::Energy;
use crate::rig::{ControllerParams, Rig};
use crate::solver::{SolverError, SolverOptions, SolverStats};

/// One piece of a reference profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Segment {
    /// Keep the current value for `duration` [s].
    Hold {
        /// Duration [s].
        duration: f64,
    },
    /// Jump to `to` (takes no time).
    Step {
        /// New value.
        to: f64,
    },
    /// Move linearly to `to` over `duration`.
    Ramp {
        /// Final value.
        to: f64,
        /// Duration [s].
        duration: f64,
    },
    /// Add `amplitude·sin(2π·frequency·τ)` around the current value for `duration`.
    Sine {
        /// Amplitude.
        amplitude: f64,
        /// Frequency [Hz].
        frequency: f64,
        /// Duration [s].
        duration: f64,
    },
}

/// A piecewise reference signal starting at `initial`.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Value at t = 0.
    pub initial: f64,
    /// Pieces in order.
    pub segments: Vec<Segment>,
}

impl Profile {
    /// A constant signal.
    pub fn constant(v: f64) -> Profile {
        Profile { initial: v, segments: Vec::new() }
    }

    /// The 70 s position profile of MODEL.md §7: steps at 10, 20, 55 and 65 s and a
    /// ramp from 35 to 45 s slower than the slowest velocity (a staircase). Starts at
    /// `x0`, steps by `step` (the 50 mm design step).
    pub fn reference_position(x0: f64, step: f64) -> Profile {
        use Segment::*;
        Profile {
            initial: x0,
            segments: vec![
                Hold { duration: 10.0 },
                Step { to: x0 + step },
                Hold { duration: 10.0 },
                Step { to: x0 },
                Hold { duration: 15.0 },
                Ramp { to: x0 + 2.0 * step, duration: 10.0 },
                Hold { duration: 10.0 },
                Step { to: x0 + step },
                Hold { duration: 10.0 },
                Step { to: x0 },
                Hold { duration: 5.0 },
            ],
        }
    }

    /// Total duration [s].
    pub fn duration(&self) -> f64 {
        self.segments
            .iter()
            .map(|s| match *s {
                Segment::Hold { duration } | Segment::Ramp { duration, .. } | Segment::Sine { duration, .. } => {
                    duration
                }
                Segment::Step { .. } => 0.0,
            })
            .sum()
    }

    /// Value at time t (the last value holds after the end).
    pub fn value(&self, t: f64) -> f64 {
        let mut v = self.initial;
        let mut t0 = 0.0;
        for s in &self.segments {
            match *s {
                Segment::Step { to } => {
                    if t >= t0 {
                        v = to;
                    }
                }
                Segment::Hold { duration } => {
                    if t < t0 + duration {
                        return v;
                    }
                    t0 += duration;
                }
                Segment::Ramp { to, duration } => {
                    if t < t0 + duration {
                        return v + (to - v) * (t - t0) / duration;
                    }
                    v = to;
                    t0 += duration;
                }
                Segment::Sine { amplitude, frequency, duration } => {
                    if t < t0 + duration {
                        return v + amplitude * (2.0 * std::f64::consts::PI * frequency * (t - t0)).sin();
                    }
                    t0 += duration;
                }
            }
        }
        v
    }

    /// Times and sizes of the steps: (t, from, to).
    pub fn steps(&self) -> Vec<(f64, f64, f64)> {
        let mut out = Vec::new();
        let mut v = self.initial;
        let mut t0 = 0.0;
        for s in &self.segments {
            match *s {
                Segment::Step { to } => {
                    out.push((t0, v, to));
                    v = to;
                }
                Segment::Hold { duration } | Segment::Sine { duration, .. } => t0 += duration,
                Segment::Ramp { to, duration } => {
                    v = to;
                    t0 += duration;
                }
            }
        }
        out
    }

    /// Hold intervals (start, end, value) of at least `min_len` seconds.
    pub fn holds(&self, min_len: f64) -> Vec<(f64, f64, f64)> {
        let mut out = Vec::new();
        let mut v = self.initial;
        let mut t0 = 0.0;
        for s in &self.segments {
            match *s {
                Segment::Step { to } => v = to,
                Segment::Hold { duration } => {
                    if duration >= min_len {
                        out.push((t0, t0 + duration, v));
                    }
                    t0 += duration;
                }
                Segment::Ramp { to, duration } => {
                    v = to;
                    t0 += duration;
                }
                Segment::Sine { duration, .. } => t0 += duration,
            }
        }
        out
    }
}

/// A closed-loop position experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopConfig {
    /// Position reference [m].
    pub reference: Profile,
    /// External load [N] (positive opposes forward motion).
    pub load: Profile,
    /// Reservoir pressure [Pa]; `None` = the rig's.
    pub tank_pressure: Option<f64>,
    /// Controller settings (the rig's or an experiment's).
    pub controller: ControllerParams,
    /// Solver settings.
    pub solver: SolverOptions,
    /// Duration [s].
    pub duration: f64,
}

impl ClosedLoopConfig {
    /// The no-load experiment of MODEL.md §7: K_p 1, K_i 0, K_v from the rig,
    /// dT_min 144 ms, p_T = 0; the delay controller keeps the rig's (default) settings.
    pub fn reference_noload(rig: &Rig) -> ClosedLoopConfig {
        let reference = Profile::reference_position(0.05, 0.05);
        let mut controller = rig.controller.clone();
        controller.k_p = 1.0;
        controller.k_i = 0.0;
        controller.dt_min = Some(0.144);
        ClosedLoopConfig {
            duration: reference.duration(),
            reference,
            load: Profile::constant(0.0),
            tank_pressure: Some(0.0),
            controller,
            solver: SolverOptions::default(),
        }
    }

    /// The loaded experiment of MODEL.md §7: p_T = 10 bar, friction σ2 = 20000 (apply
    /// [`loaded_friction`] to the rig), K_p 1.2, K_i 0.01, dT_min 87 ms; the delay
    /// controller keeps the rig's (default) settings. The load opposes each move:
    /// +F from the forward step at 10 s, −F from the backward step at 20 s, +F from the
    /// forward ramp at 35 s, −F from the backward step at 55 s (a constant one-way
    /// force would overrun the backward moves). F = 7 kN: the source says "about
    /// 10 kN", but at 10 kN the fastest forward entry (FD, all pumps, 9.07 cm²) needs
    /// about 140 bar with σ2 = 20000 — above the 125 bar relief — and the loop hunts
    /// between entries it cannot hold; at 7 kN every entry is feasible.
    pub fn reference_load(rig: &Rig) -> ClosedLoopConfig {
        let reference = Profile::reference_position(0.05, 0.05);
        let mut controller = rig.controller.clone();
        controller.k_p = 1.2;
        controller.k_i = 0.01;
        controller.dt_min = Some(0.087);
        use Segment::*;
        let f = 7e3;
        let load = Profile {
            initial: 0.0,
            segments: vec![
                Hold { duration: 10.0 },
                Step { to: f },
                Hold { duration: 10.0 },
                Step { to: -f },
                Hold { duration: 15.0 },
                Step { to: f },
                Hold { duration: 20.0 },
                Step { to: -f },
                Hold { duration: 15.0 },
            ],
        };
        ClosedLoopConfig {
            duration: reference.duration(),
            reference,
            load,
            tank_pressure: Some(10e5),
            controller,
            solver: SolverOptions::default(),
        }
    }
}

/// The rig with the load cylinder attached: σ2 = 20000 N·s/m both ways (MODEL.md §6).
pub fn loaded_friction(rig: &Rig) -> Rig {
    let mut r = rig.clone();
    r.friction.positive.sigma2 = 20000.0;
    r.friction.negative.sigma2 = 20000.0;
    r
}

/// One sample of a closed-loop run (every controller tick).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Plant state at the tick.
    pub state: DehaState,
    /// Controller decision at the tick.
    pub ctrl: ControllerOutput,
}

/// Response to one reference step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepMetrics {
    /// Step time [s].
    pub t: f64,
    /// Reference before and after [m].
    pub from: f64,
    /// Reference after [m].
    pub to: f64,
    /// Time from the step to the first 1 mm of motion [s].
    pub start_delay: Option<f64>,
    /// Time after which x stays within 2 % of the step size around its final value
    /// (the mean over the last second before the reference moves again) [s].
    pub settling_time: Option<f64>,
    /// Final value the rod settled at [m].
    pub final_value: f64,
    /// Overshoot beyond the target, in the step's direction [m].
    pub overshoot: f64,
}

/// Steady-state error over the last second of a hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldMetrics {
    /// Hold start [s].
    pub start: f64,
    /// Hold end [s].
    pub end: f64,
    /// Reference [m].
    pub reference: f64,
    /// Mean of x_ref − x over the last second [m].
    pub steady_state_error: f64,
}

impl std::fmt::Display for StepMetrics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "step at {:>4.1} s {:.3} → {:.3} m: start delay {}, settling (2 %) {}, overshoot {:.2} mm",
            self.t,
            self.from,
            self.to,
            self.start_delay.map_or("—".into(), |d| format!("{:.0} ms", d * 1e3)),
            self.settling_time.map_or("not settled".into(), |d| format!("{:.2} s", d)),
            self.overshoot * 1e3
        )
    }
}

impl std::fmt::Display for HoldMetrics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "hold {:>4.1}–{:>4.1} s at {:.3} m: steady-state error {:+.2} mm",
            self.start,
            self.end,
            self.reference,
            self.steady_state_error * 1e3
        )
    }
}

/// Result of a closed-loop run.
#[derive(Debug, Clone)]
pub struct ClosedLoopRun {
    /// One sample per tick.
    pub samples: Vec<Sample>,
    /// Energy over the run.
    pub energy: Energy,
    /// Solver work.
    pub stats: SolverStats,
    /// Highest pump-line pressure seen [Pa].
    pub max_line_pressure: f64,
    /// Number of selection changes.
    pub selection_changes: usize,
}

/// Run a closed-loop experiment on the simulated bench, starting at rest at the
/// reference's initial value.
pub fn run_closed_loop(rig: &Rig, cfg: &ClosedLoopConfig) -> Result<ClosedLoopRun, SolverError> {
    let mut rig = rig.clone();
    if let Some(p) = cfg.tank_pressure {
        rig.tank_pressure = p;
    }
    let dt = cfg.controller.period;
    let mut bench = DehaBench::new(&rig, cfg.reference.initial, cfg.load.value(0.0), cfg.solver);
    let mut ctrl = Controller::new(&rig, &cfg.controller);
    let n = (cfg.duration / dt).round() as usize;
    let mut samples = Vec::with_capacity(n);
    let mut max_line: f64 = f64::NEG_INFINITY;
    let mut changes = 0;
    let mut last_index = None;
    for k in 0..n {
        let t = k as f64 * dt;
        bench.set_load(cfg.load.value(t));
        let state = bench.state();
        let out = ctrl.step(t, cfg.reference.value(t), state.x);
        if last_index.is_some_and(|i| i != out.index) {
            changes += 1;
        }
        last_index = Some(out.index);
        bench.command(&out.commands);
        max_line = max_line.max(state.p_line);
        samples.push(Sample { state, ctrl: out });
        bench.advance((k + 1) as f64 * dt)?;
    }
    Ok(ClosedLoopRun {
        samples,
        energy: bench.energy(),
        stats: bench.integ.stats,
        max_line_pressure: max_line,
        selection_changes: changes,
    })
}

impl ClosedLoopRun {
    /// Step-response metrics for each step of the reference ([`step_metrics`]).
    pub fn step_metrics(&self, reference: &Profile) -> Vec<StepMetrics> {
        let (t, x): (Vec<f64>, Vec<f64>) = self.samples.iter().map(|s| (s.state.t, s.state.x)).unzip();
        step_metrics(&t, &x, reference)
    }

    /// Steady-state error in the last second of every hold of ≥ 2 s ([`hold_metrics`]).
    pub fn hold_metrics(&self, reference: &Profile) -> Vec<HoldMetrics> {
        let t: Vec<f64> = self.samples.iter().map(|s| s.state.t).collect();
        let e: Vec<f64> = self.samples.iter().map(|s| s.ctrl.x_ref - s.state.x).collect();
        hold_metrics(&t, &e, reference)
    }
}

/// Step-response metrics of a position trajectory `x(t)` (any source: this model, a
/// recording) for each step of the reference.
pub fn step_metrics(t: &[f64], x: &[f64], reference: &Profile) -> Vec<StepMetrics> {
    let steps = reference.steps();
    steps
        .iter()
        .enumerate()
        .map(|(i, &(ts, from, to))| {
            let t_next = steps.get(i + 1).map_or(f64::INFINITY, |s| s.0);
            // Window: from the step to the next reference change.
            let changes = reference_change_after(reference, ts).min(t_next);
            let win: Vec<(f64, f64)> =
                t.iter().zip(x).filter(|&(&tk, _)| tk >= ts && tk < changes).map(|(&tk, &xk)| (tk, xk)).collect();
            let dir = (to - from).signum();
            let x0 = win.first().map_or(from, |s| s.1);
            let start_delay = win.iter().find(|s| (s.1 - x0) * dir >= 1e-3).map(|s| s.0 - ts);
            let band = 0.02 * (to - from).abs();
            let t_end = win.last().map_or(ts, |s| s.0);
            let tail: Vec<f64> = win.iter().filter(|s| s.0 >= t_end - 1.0).map(|s| s.1).collect();
            let final_value = if tail.is_empty() { to } else { tail.iter().sum::<f64>() / tail.len() as f64 };
            let mut settled: Option<f64> = None;
            for s in &win {
                if (s.1 - final_value).abs() <= band {
                    settled.get_or_insert(s.0 - ts);
                } else {
                    settled = None;
                }
            }
            let overshoot = win.iter().map(|s| (s.1 - to) * dir).fold(0.0, f64::max);
            StepMetrics { t: ts, from, to, start_delay, settling_time: settled, final_value, overshoot }
        })
        .collect()
}

/// Steady-state error (mean of the position error `error(t)` = reference − x) in the
/// last second of every hold of ≥ 2 s of the reference.
pub fn hold_metrics(t: &[f64], error: &[f64], reference: &Profile) -> Vec<HoldMetrics> {
    reference
        .holds(2.0)
        .into_iter()
        .map(|(a, b, r)| {
            let w: Vec<f64> =
                t.iter().zip(error).filter(|&(&tk, _)| tk >= b - 1.0 && tk < b).map(|(_, &ek)| ek).collect();
            let e = if w.is_empty() { f64::NAN } else { w.iter().sum::<f64>() / w.len() as f64 };
            HoldMetrics { start: a, end: b, reference: r, steady_state_error: e }
        })
        .collect()
}

/// End of the hold that follows a step at `ts` (the next time the reference moves).
fn reference_change_after(p: &Profile, ts: f64) -> f64 {
    let mut t0 = 0.0;
    let mut seen = false;
    for s in &p.segments {
        match *s {
            Segment::Step { .. } => {
                if seen && t0 > ts + 1e-12 {
                    return t0;
                }
                if (t0 - ts).abs() < 1e-12 {
                    seen = true;
                }
            }
            Segment::Hold { duration } => t0 += duration,
            Segment::Ramp { duration, .. } | Segment::Sine { duration, .. } => {
                if seen && t0 >= ts {
                    return t0;
                }
                t0 += duration;
            }
        }
    }
    f64::INFINITY
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_profile_shape() {
        let p = Profile::reference_position(0.05, 0.05);
        assert_eq!(p.duration(), 70.0);
        assert_eq!(p.value(5.0), 0.05);
        assert_eq!(p.value(15.0), 0.10);
        assert_eq!(p.value(25.0), 0.05);
        assert!((p.value(40.0) - 0.10).abs() < 1e-12);
        assert!((p.value(50.0) - 0.15).abs() < 1e-12);
        assert_eq!(p.value(60.0), 0.10);
        assert_eq!(p.value(69.0), 0.05);
        let st: Vec<f64> = p.steps().iter().map(|s| s.0).collect();
        assert_eq!(st, vec![10.0, 20.0, 55.0, 65.0]);
        assert_eq!(reference_change_after(&p, 20.0), 35.0);
        assert_eq!(reference_change_after(&p, 10.0), 20.0);
    }
}
