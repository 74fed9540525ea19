//! The three actuators of MODEL.md §8 on one profile: what a run of each records,
//! and the DEHA run with its energy books.
//!
//! Every actuator is stepped as [`crate::experiment::run_closed_loop`] steps the DEHA:
//! at each controller tick the load is applied, the state sampled, the controller
//! stepped and its commands sent, then the plant integrated to the next tick. The
//! books ([`super::books`]) come from the solver's quadratures.

use super::books::Books;
use super::deha::DehaBench;
use crate::controller::Controller;
use crate::experiment::{hold_metrics, step_metrics, ClosedLoopConfig, HoldMetrics, Profile, StepMetrics};
use crate::network::Network;
use crate::rig::Rig;
use crate::solver::{Integrator, SolverError, SolverStats};

/// One controller tick of an actuator run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorSample {
    /// Time [s].
    pub t: f64,
    /// Rod position [m].
    pub x: f64,
    /// Position reference [m].
    pub x_ref: f64,
    /// External load [N].
    pub f_load: f64,
    /// Node pressures [Pa]: DEHA A, B, C, D, S; SHA S, A, B, C, D; EHA A, B.
    pub nodes: [f64; 5],
    /// Lag states: SHA spool 1, spool 2 [-], pump displacement U [-]; EHA motor speed [rev/s].
    pub lags: [f64; 3],
    /// Input energy so far [J].
    pub e_in: f64,
    /// Output energy so far [J].
    pub e_out: f64,
    /// Rod held at an end stop.
    pub at_stop: bool,
}

/// A finished run of one actuator.
#[derive(Debug, Clone)]
pub struct ActuatorRun {
    /// `"deha"`, `"eha"` or `"sha"`.
    pub name: &'static str,
    /// One sample per tick.
    pub samples: Vec<ActuatorSample>,
    /// Energy books over the run.
    pub books: Books,
    /// Solver work.
    pub stats: SolverStats,
    /// Reservoir pressure p_r [Pa].
    pub tank_pressure: f64,
}

impl ActuatorRun {
    /// RMS of x_ref − x over the run [m].
    pub fn x_rmse(&self) -> f64 {
        let n = self.samples.len().max(1) as f64;
        (self.samples.iter().map(|s| (s.x_ref - s.x).powi(2)).sum::<f64>() / n).sqrt()
    }

    /// Step-response metrics for each step of the reference.
    pub fn step_metrics(&self, reference: &Profile) -> Vec<StepMetrics> {
        let (t, x): (Vec<f64>, Vec<f64>) = self.samples.iter().map(|s| (s.t, s.x)).unzip();
        step_metrics(&t, &x, reference)
    }

    /// Steady-state error in the last second of every hold of ≥ 2 s.
    pub fn hold_metrics(&self, reference: &Profile) -> Vec<HoldMetrics> {
        let (t, e): (Vec<f64>, Vec<f64>) = self.samples.iter().map(|s| (s.t, s.x_ref - s.x)).unzip();
        hold_metrics(&t, &e, reference)
    }

    /// True when the rod touched an end stop at some tick.
    pub fn hit_stop(&self) -> bool {
        self.samples.iter().any(|s| s.at_stop)
    }

    /// Highest node pressure seen at a tick [Pa].
    pub fn max_pressure(&self) -> f64 {
        self.samples.iter().flat_map(|s| s.nodes).fold(f64::NEG_INFINITY, f64::max)
    }
}

/// The DEHA on a closed-loop experiment, stepped exactly as
/// [`crate::experiment::run_closed_loop`] steps it (same bench, controller and order
/// of calls, so the same trajectory and the same E_in and E_out), with the books.
pub fn run_deha(rig: &Rig, cfg: &ClosedLoopConfig) -> Result<ActuatorRun, SolverError> {
    let mut rig = rig.clone();
    if let Some(p) = cfg.tank_pressure {
        rig.tank_pressure = p;
    }
    let dt = cfg.controller.period;
    let mut bench = DehaBench::new(&rig, cfg.reference.initial, cfg.load.value(0.0), cfg.solver);
    bench.net.energy_reference = rig.tank_pressure;
    let mut ctrl = Controller::new(&rig, &cfg.controller);
    let n = (cfg.duration / dt).round() as usize;
    let mut samples = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * dt;
        bench.set_load(cfg.load.value(t));
        let state = bench.state();
        let out = ctrl.step(t, cfg.reference.value(t), state.x);
        bench.command(&out.commands);
        let q = &bench.integ.integrals;
        let [a, b, c, d] = state.p_chambers;
        samples.push(ActuatorSample {
            t,
            x: state.x,
            x_ref: out.x_ref,
            f_load: state.f_load,
            nodes: [a, b, c, d, state.p_line],
            lags: [0.0; 3],
            e_in: q.pump_power.iter().sum(),
            e_out: q.rod_power,
            at_stop: state.at_stop,
        });
        bench.advance((k + 1) as f64 * dt)?;
    }
    Ok(ActuatorRun {
        name: "deha",
        books: Books::of(&bench.net, &bench.integ),
        samples,
        stats: bench.integ.stats,
        tank_pressure: rig.tank_pressure,
    })
}

/// Integral-of-error state shared by the SHA and EHA controllers (rectangular rule,
/// as [`crate::controller::Pid`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ErrorIntegral {
    /// ∫e dt [m·s].
    pub value: f64,
}

impl ErrorIntegral {
    /// Add one sample of error `e` over `dt`; returns the integral.
    pub fn step(&mut self, e: f64, dt: f64) -> f64 {
        self.value += e * dt;
        self.value
    }
}

/// A comparison circuit the closed loop drives ([`run_loop`]): its network and
/// integrator, and what a tick samples.
pub(crate) trait LoopBench {
    /// The network and its integrator.
    fn parts(&mut self) -> (&mut Network, &mut Integrator);
    /// The tick's sample at reference `x_ref`.
    fn sample(&self, x_ref: f64) -> ActuatorSample;
}

/// The closed loop of the SHA and the EHA: per controller tick (`dt`) the load of that
/// instant, a sample, `command(bench, x_ref − x)` (the circuit's controller), then the
/// solver to the next tick; the books at the end.
pub(crate) fn run_loop<B: LoopBench>(
    name: &'static str,
    bench: &mut B,
    cfg: &ClosedLoopConfig,
    dt: f64,
    tank_pressure: f64,
    mut command: impl FnMut(&mut B, f64),
) -> Result<ActuatorRun, SolverError> {
    let n = (cfg.duration / dt).round() as usize;
    let mut samples = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * dt;
        bench.parts().0.load_force = cfg.load.value(t);
        let x_ref = cfg.reference.value(t);
        let s = bench.sample(x_ref);
        command(bench, x_ref - s.x);
        samples.push(s);
        let (net, integ) = bench.parts();
        integ.advance(net, (k + 1) as f64 * dt)?;
    }
    let (net, integ) = bench.parts();
    Ok(ActuatorRun { name, books: Books::of(net, integ), samples, stats: integ.stats, tank_pressure })
}
