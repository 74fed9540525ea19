//! The `sim` backend: the model ([`DehaBench`]) running a virtual rig's truth, seen
//! through its sensor models, one 1 ms scan per tick.
//!
//! The time base is the tick count: scan `k` is the bench at `t = k`·1 ms. Per
//! channel and sample the raw value is: the true physical value → first-order lag
//! (exact discretisation, input held over the sample) → the transmitter's zero
//! offset and gain error, `offset + gain·(lagged value)` → + white Gaussian noise
//! (seeded ChaCha8, `rand_distr::Normal`) + mains and inverter sines (phases drawn
//! from the seed) → linear scaling to 4–20 mA or 0–10 V → saturation of the
//! transmitter (NAMUR NE 43 for current loops) → quantisation over the electrical
//! range (`adc_bits`). Same virtual rig, seed and inputs → identical scans.
//!
//! The plant is the model's circuit built with the virtual rig's imperfections
//! (`[imperfections]`: entrained air, pump ripple, friction drift, valve hysteresis;
//! [`model::rig::Imperfections`]); without them it is the model exactly.
//!
//! Fault hooks ([`SimBackend::inject`]) act inside the backend: the layers above see
//! only raw values and unchanged [`Health`], as they would on the real bench.

use super::{Apparatus, Backend, BackendError, Capabilities, Configuration, Family, Health, Plant, Scan};
use config::virtual_rig::{SensorModel, VirtualRig};
use model::circuits::flow_bench::{FlowBench, FlowBenchSetup};
use model::circuits::friction_bench::{FrictionBench, FrictionBenchSetup};
use model::circuits::leakage_bench::{LeakageBench, LeakageBenchSetup};
use model::circuits::timing_bench::{TimingBench, TimingBenchSetup};
use model::circuits::DehaBench;
use model::components::transmitter::FirstOrderLag;
use model::rig::Valve;
use model::rig::{Imperfections, ReliefParams};
use model::solver::SolverOptions;
use model::Channel;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};
use std::collections::VecDeque;
use std::f64::consts::TAU;

/// Sample period of the simulated acquisition [s].
pub const PERIOD: f64 = 1e-3;

/// Commands that can be on their way at once (a loop more than this many ticks behind
/// has tripped on overruns long before); beyond it the oldest acts at once.
const IN_FLIGHT: usize = 1024;

/// A fault injected into the virtual rig (safety tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The valve's closing element sticks: open (`true`) or closed, whatever is
    /// commanded. It moves to the stuck position through its own dynamics (if not
    /// there already) and stays there.
    StuckValve(Valve, bool),
    /// The signal wire of a channel (scan index) is broken: the input reads 0 (0 mA,
    /// below the 3.6 mA wire-break threshold; 0 V on a voltage input).
    WireBreak(usize),
    /// The pump line is blocked downstream: every LCU valve stays closed whatever is
    /// commanded, so pumps switched to the system drive the pump line into the relief
    /// setting (overpressure).
    BlockedLine,
}

/// Where a channel's true value comes from in the model state.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Source {
    Chamber(usize),
    PumpOutlet(usize),
    PumpLine,
    Tank,
    Position,
    Load,
    PumpSpeed,
    ValvePort1,
    ValvePort2,
    FlowMeter,
}

impl Source {
    /// What a reserved channel measures on the simulated benches; `None` for the
    /// load cylinder's pressures, which no simulated bench has.
    fn of(channel: Channel) -> Option<Source> {
        Some(match channel {
            Channel::ChamberA => Source::Chamber(0),
            Channel::ChamberB => Source::Chamber(1),
            Channel::ChamberC => Source::Chamber(2),
            Channel::ChamberD => Source::Chamber(3),
            Channel::PumpOutlet1 => Source::PumpOutlet(0),
            Channel::PumpOutlet2 => Source::PumpOutlet(1),
            Channel::PumpOutlet3 => Source::PumpOutlet(2),
            Channel::PumpLine => Source::PumpLine,
            Channel::Tank => Source::Tank,
            Channel::Position => Source::Position,
            Channel::LoadForce => Source::Load,
            Channel::PumpSpeed => Source::PumpSpeed,
            Channel::ValvePort1 => Source::ValvePort1,
            Channel::ValvePort2 => Source::ValvePort2,
            Channel::FlowMeter => Source::FlowMeter,
            Channel::LoadChamber1 | Channel::LoadChamber2 => return None,
        })
    }

    fn value(self, s: &Truth) -> f64 {
        match self {
            Source::Chamber(i) => s.p_chambers[i],
            Source::PumpOutlet(i) => s.p_pumps[i],
            Source::PumpLine => s.p_line,
            Source::Tank => s.p_tank,
            Source::Position => s.x,
            Source::Load => s.f_load,
            Source::PumpSpeed => s.pump_speed,
            Source::ValvePort1 => s.p_v1,
            Source::ValvePort2 => s.p_v2,
            Source::FlowMeter => s.q_m,
        }
    }
}

/// Every physical value an instrument of any configuration can measure, now.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Truth {
    p_chambers: [f64; 4],
    p_pumps: [f64; 3],
    p_line: f64,
    p_tank: f64,
    x: f64,
    f_load: f64,
    pump_speed: f64,
    p_v1: f64,
    p_v2: f64,
    q_m: f64,
}

/// The model circuit the virtual rig currently is.
#[derive(Debug, Clone)]
enum Circuit {
    Deha(Box<DehaBench>),
    Friction(Box<FrictionBench>),
    Flow(Box<FlowBench>, Valve),
    Timing(Box<TimingBench>, Valve),
    Leakage(Box<LeakageBench>, usize),
}

/// Flow-coefficient bench hoses and return line (bench apparatus, not the rig under test).
const FLOW_BENCH: FlowBenchSetup = FlowBenchSetup { port_volume: 1e-5, return_k: 2e-6, tank_pressure: 0.0 };
/// Valve-timing bench volume at port 1 [m³] and bypass relief gain [m³/(s·Pa)].
const TIMING_BENCH_VOLUME: f64 = 5e-5;
const TIMING_BYPASS_GAIN: f64 = 1e-9;
/// Pump-leakage bench outlet volume and pressure-setting valve gain.
const LEAKAGE_BENCH: LeakageBenchSetup = LeakageBenchSetup { volume: 2e-5, valve_gain: 1e-9, tank_pressure: 0.0 };

/// The signal chain of one simulated channel: sensor model plus its state.
#[derive(Debug, Clone)]
pub struct SensorChain {
    /// The sensor model.
    pub model: SensorModel,
    /// The transmitter's response to the true value.
    lag: FirstOrderLag,
    noise: Normal<f64>,
    phase_mains: f64,
    phase_inverter: f64,
}

impl SensorChain {
    /// Chain for a model; the interference phases are drawn from `rng`.
    pub fn new(model: SensorModel, rng: &mut ChaCha8Rng) -> Result<SensorChain, BackendError> {
        let noise = Normal::new(0.0, model.noise)
            .map_err(|e| BackendError::BadSensor { channel: model.spec.name.clone(), reason: format!("noise: {e}") })?;
        let phase = Uniform::new(0.0, TAU).expect("valid range");
        let phase_mains = phase.sample(rng);
        let phase_inverter = phase.sample(rng);
        Ok(SensorChain { lag: FirstOrderLag::new(model.response_time), model, noise, phase_mains, phase_inverter })
    }

    /// Whether the sensor has a first-order response (then it is worth following the
    /// true value between samples, [`SensorChain::follow`]).
    pub fn lags(&self) -> bool {
        self.lag.lags()
    }

    /// The lag's output (SI) at time `t` for the true value `y` then, the input taken
    /// as linear since the previous point ([`FirstOrderLag::follow`]). The first point
    /// starts the lag at the input.
    ///
    /// The sim backend calls it at every step of the model's solver and at every
    /// sample, so the transmitter follows the true signal at the solver's resolution:
    /// over a 1 ms sample period a steep valve edge is far from linear (about 1 bar
    /// of error on a 30 bar edge, 0.1 ms on its 10 %/90 % times), and holding the
    /// input constant would even make the transmitter lead a ramp by 0.42 ms
    /// (τ = dt = 1 ms), a bias the valve-timing identification would measure.
    pub fn follow(&mut self, y: f64, t: f64) -> f64 {
        self.lag.follow(y, t)
    }

    /// One raw sample (mA or V) for the true value `y` (SI) at time `t`.
    pub fn sample(&mut self, y: f64, t: f64, rng: &mut ChaCha8Rng) -> f64 {
        let lagged = self.follow(y, t);
        let m = &self.model;
        // Offset 0 and gain 1 give the lagged value exactly (0 + 1·y = y in IEEE 754,
        // up to the sign of zero), so the virtual rigs without them are unchanged.
        let s = m.offset + m.gain * lagged;
        let v = s
            + self.noise.sample(rng)
            + m.mains.amplitude * (TAU * m.mains.frequency * t + self.phase_mains).sin()
            + m.inverter.amplitude * (TAU * m.inverter.frequency * t + self.phase_inverter).sin();
        let (lo, hi) = m.saturation();
        m.quantise(m.to_raw(v).clamp(lo, hi))
    }
}

/// The simulated bench.
#[derive(Debug, Clone)]
pub struct SimBackend {
    circuit: Circuit,
    /// Simulated time at which the current circuit was built (its own clock starts at 0).
    t0: f64,
    rig: model::Rig,
    /// The plant's imperfections (the virtual rig's `[imperfections]`).
    imperfections: Imperfections,
    opts: SolverOptions,
    family: Family,
    chains: Vec<SensorChain>,
    sources: Vec<Source>,
    rng: ChaCha8Rng,
    caps: Capabilities,
    next_index: u64,
    commanded: [bool; 11],
    applied: [bool; 11],
    /// Commands sent but not yet acting: `(t_sent, valves)`, oldest first; each acts
    /// when the plant's time reaches its `t_sent` (a late tick acts late).
    in_flight: VecDeque<(f64, [bool; 11])>,
    /// The latest `t_sent` so far: commands leave in order.
    last_sent: f64,
    /// Test hook: ticks whose command leaves late, `(tick, delay [s])`, sorted.
    late_ticks: Vec<(u64, f64)>,
    faults: Vec<Fault>,
    failed: Option<String>,
    /// Some sensor has a first-order response: the model is then advanced one solver
    /// step at a time so those sensors follow it ([`SensorChain::follow`]).
    lagged: bool,
}

impl SimBackend {
    /// Backend for a virtual rig plumbed as the DEHA: the bench at rest with the rod at
    /// `x0` [m] and the load `f_load` [N], all valves de-energised; `seed` drives the
    /// sensor noise and interference phases.
    pub fn new(vr: &VirtualRig, seed: u64, x0: f64, f_load: f64) -> Result<SimBackend, BackendError> {
        Self::with_solver(vr, seed, x0, f_load, SolverOptions::default())
    }

    /// As [`SimBackend::new`], with explicit solver options.
    pub fn with_solver(
        vr: &VirtualRig,
        seed: u64,
        x0: f64,
        f_load: f64,
        opts: SolverOptions,
    ) -> Result<SimBackend, BackendError> {
        Self::build(vr, seed, Configuration::Deha, x0, f_load, opts)
    }

    /// Backend for a virtual rig plumbed as `config` (an identification bench, MODEL.md
    /// §7, or the DEHA), rod at `x0` where the bench has one. The scan has the
    /// channels of the configuration's [`Family`] that the virtual rig fits.
    pub fn configured(vr: &VirtualRig, seed: u64, config: Configuration, x0: f64) -> Result<SimBackend, BackendError> {
        Self::build(vr, seed, config, x0, 0.0, SolverOptions::default())
    }

    fn build(
        vr: &VirtualRig,
        seed: u64,
        config: Configuration,
        x0: f64,
        f_load: f64,
        opts: SolverOptions,
    ) -> Result<SimBackend, BackendError> {
        let family = config.family();
        let rig = vr.truth.rig.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut chains = Vec::with_capacity(vr.sensors.len());
        let mut sources = Vec::with_capacity(vr.sensors.len());
        let mut channels = Vec::with_capacity(vr.sensors.len());
        // Only the instruments of this bench configuration are in the scan (the
        // identification benches' p_v1, p_v2, q_m are not fitted to the DEHA).
        for m in &vr.sensors {
            let channel = Channel::from_name(&m.spec.name);
            if !channel.is_some_and(|c| family.channels().contains(&c)) {
                continue;
            }
            let src = channel
                .and_then(Source::of)
                .ok_or_else(|| BackendError::UnsupportedChannel { backend: "sim", channel: m.spec.name.clone() })?;
            sources.push(src);
            chains.push(SensorChain::new(m.clone(), &mut rng)?);
            channels.push(m.spec.name.clone());
        }
        let caps = Capabilities { channels, valves: [true; 11], period: PERIOD };
        let imperfections = vr.imperfections.clone();
        let circuit = Self::circuit_for(&rig, &imperfections, 0.0, opts, config, x0, f_load);
        let lagged = chains.iter().any(SensorChain::lags);
        Ok(SimBackend {
            circuit,
            t0: 0.0,
            rig,
            imperfections,
            opts,
            family,
            chains,
            sources,
            rng,
            caps,
            next_index: 0,
            commanded: [false; 11],
            applied: [false; 11],
            in_flight: VecDeque::with_capacity(IN_FLIGHT),
            last_sent: 0.0,
            late_ticks: Vec::new(),
            faults: Vec::new(),
            failed: None,
            lagged,
        })
    }

    /// The valve-timing bench this backend plumbs for a bench `flow` [m³/s] and a
    /// bypass relief setting [Pa] (the apparatus of MODEL.md §7: volume at port 1,
    /// bypass gain, tank at 0 bar), for anyone who simulates the same bench.
    pub fn timing_setup(flow: f64, bypass_pressure: f64) -> TimingBenchSetup {
        TimingBenchSetup {
            volume: TIMING_BENCH_VOLUME,
            flow,
            bypass: ReliefParams { p_set: bypass_pressure, k: TIMING_BYPASS_GAIN },
            tank_pressure: 0.0,
        }
    }

    /// The circuit of a configuration, built at the rig's time `t0` [s] (the friction
    /// drift runs on the rig's clock, not the circuit's).
    fn circuit_for(
        rig: &model::Rig,
        imperfections: &Imperfections,
        t0: f64,
        opts: SolverOptions,
        config: Configuration,
        x0: f64,
        f_load: f64,
    ) -> Circuit {
        let mut imp = imperfections.clone();
        if let Some(d) = &mut imp.friction_drift {
            d.elapsed_at_start = t0;
        }
        let imp = &imp;
        match config {
            Configuration::Deha => Circuit::Deha(Box::new(DehaBench::with_imperfections(rig, imp, x0, f_load, opts))),
            Configuration::FrictionMap { supply_k } => Circuit::Friction(Box::new(FrictionBench::with_imperfections(
                rig,
                imp,
                FrictionBenchSetup { supply_k },
                x0,
                0.0,
                opts,
            ))),
            Configuration::FlowCoefficient { valve, from_port_1 } => Circuit::Flow(
                Box::new(FlowBench::with_imperfections(rig, imp, valve, from_port_1, FLOW_BENCH, opts)),
                valve,
            ),
            Configuration::ValveTiming { valve, flow, bypass_pressure } => Circuit::Timing(
                Box::new(TimingBench::with_imperfections(
                    rig,
                    imp,
                    valve,
                    Self::timing_setup(flow, bypass_pressure),
                    opts,
                )),
                valve,
            ),
            Configuration::PumpLeakage { pump } => Circuit::Leakage(
                Box::new(LeakageBench::with_imperfections(rig, imp, pump, LEAKAGE_BENCH, 0.0, opts)),
                pump,
            ),
        }
    }

    /// Set the external load [N] (positive opposes forward motion), from now on.
    pub fn set_load(&mut self, f: f64) {
        if let Circuit::Deha(b) = &mut self.circuit {
            b.set_load(f);
        }
    }

    /// Set the reservoir pressure [Pa], from now on (DEHA configuration).
    pub fn set_tank_pressure(&mut self, p: f64) {
        if let Circuit::Deha(b) = &mut self.circuit {
            b.set_tank_pressure(p);
        }
    }

    /// Inject a fault (it stays until [`SimBackend::clear_faults`]): the safety tests'
    /// hook.
    #[cfg(test)]
    pub fn inject(&mut self, fault: Fault) {
        if !self.faults.contains(&fault) {
            self.faults.push(fault);
        }
        self.apply_command();
    }

    /// Late ticks (the late-tick fault test's hook): the command of tick `k` leaves
    /// `delay` [s] after the loop handed it over, as when the loop thread is
    /// descheduled between computing a command and sending it; the commands of the
    /// ticks after it cannot overtake it. Replaces earlier delays.
    #[cfg(any(test, feature = "test-support"))]
    pub fn delay_ticks(&mut self, delays: &[(u64, f64)]) {
        self.late_ticks = delays.iter().copied().filter(|(_, d)| d.is_finite() && *d > 0.0).collect();
        self.late_ticks.sort_by_key(|(k, _)| *k);
    }

    /// Remove every injected fault.
    #[cfg(test)]
    pub fn clear_faults(&mut self) {
        self.faults.clear();
        self.apply_command();
    }

    /// The true physical state of the DEHA now: ground truth the tests compare with
    /// (not part of the [`Backend`] interface, which shows only raw values).
    ///
    /// # Panics
    /// When the virtual rig is plumbed as an identification bench.
    #[cfg(any(test, feature = "test-support"))]
    pub fn truth_state(&self) -> model::circuits::deha::DehaState {
        match &self.circuit {
            Circuit::Deha(b) => b.state(),
            _ => panic!("the virtual rig is not plumbed as the DEHA"),
        }
    }

    /// True opening of a valve now (0 closed, 1 open), ground truth for the tests; 0
    /// for a valve the current configuration does not have.
    #[cfg(any(test, feature = "test-support"))]
    pub fn valve_opening(&self, v: Valve) -> f64 {
        match &self.circuit {
            Circuit::Deha(b) => b.valve_opening(v),
            Circuit::Flow(b, under_test) if *under_test == v => b.net.valves[0].opening(b.integ.t).0,
            Circuit::Timing(b, under_test) if *under_test == v => b.net.valves[0].opening(b.integ.t).0,
            _ => 0.0,
        }
    }

    /// Simulated time of the circuit now [s].
    fn now(&self) -> f64 {
        self.t0
            + match &self.circuit {
                Circuit::Deha(b) => b.time(),
                Circuit::Friction(b) => b.integ.t,
                Circuit::Flow(b, _) => b.integ.t,
                Circuit::Timing(b, _) => b.time(),
                Circuit::Leakage(b, _) => b.integ.t,
            }
    }

    /// Advances the model to `t`, one solver step at a time, the lagged
    /// transmitters following the true values at every step ([`SensorChain::follow`]).
    fn advance(&mut self, t: f64) -> Result<(), model::solver::SolverError> {
        let local = t - self.t0;
        loop {
            let (integ, net) = match &mut self.circuit {
                Circuit::Deha(b) => (&mut b.integ, &mut b.net),
                Circuit::Friction(b) => (&mut b.integ, &mut b.net),
                Circuit::Flow(b, _) => (&mut b.integ, &mut b.net),
                Circuit::Timing(b, _) => (&mut b.integ, &mut b.net),
                Circuit::Leakage(b, _) => (&mut b.integ, &mut b.net),
            };
            if !self.lagged {
                return integ.advance(net, local);
            }
            if integ.t >= local {
                net.advance_valves(integ.t);
                return Ok(());
            }
            integ.step_toward(net, local)?;
            let now = integ.t;
            if now < local {
                let truth = self.truth();
                for (chain, source) in self.chains.iter_mut().zip(&self.sources) {
                    if chain.lags() {
                        chain.follow(source.value(&truth), now + self.t0);
                    }
                }
            }
        }
    }

    fn truth(&self) -> Truth {
        let mut s = Truth { pump_speed: self.rig.pump.speed, ..Truth::default() };
        match &self.circuit {
            Circuit::Deha(b) => {
                let d = b.state();
                s.p_chambers = d.p_chambers;
                s.p_pumps = d.p_pumps;
                s.p_line = d.p_line;
                s.p_tank = d.p_tank;
                s.x = d.x;
                s.f_load = d.f_load;
            }
            Circuit::Friction(b) => {
                let f = b.state();
                s.p_chambers = f.p_chambers;
                s.x = f.x;
            }
            Circuit::Flow(b, _) => {
                s.p_v1 = b.integ.y[0];
                s.p_v2 = b.integ.y[1];
                // The meter sits in the supply line: it reads the set flow.
                s.q_m = b.net.flow_inputs[0].abs();
            }
            Circuit::Timing(b, _) => s.p_v1 = b.p_v1(),
            Circuit::Leakage(b, pump) => {
                s.p_tank = b.tank_pressure();
                s.p_pumps = [s.p_tank; 3];
                s.p_pumps[*pump] = b.outlet_pressure();
                s.q_m = b.delivered_flow().max(0.0);
            }
        }
        s
    }

    /// The command the model receives: the commanded one with the faults applied.
    fn effective_command(&self) -> [bool; 11] {
        let mut c = self.commanded;
        for f in &self.faults {
            match *f {
                Fault::StuckValve(v, open) => {
                    // Normally-open pump valves are open de-energised.
                    c[v.index()] = if v.is_pump_valve() { !open } else { open };
                }
                Fault::BlockedLine => Valve::LCU.iter().for_each(|v| c[v.index()] = false),
                Fault::WireBreak(_) => {}
            }
        }
        c
    }

    fn apply_command(&mut self) {
        let c = self.effective_command();
        self.applied = c;
        match &mut self.circuit {
            Circuit::Deha(b) => b.command(&c),
            Circuit::Flow(b, v) => {
                let t = b.integ.t;
                b.net.valves[0].command(t, c[v.index()]);
            }
            Circuit::Timing(b, v) => b.command(c[v.index()]),
            Circuit::Friction(_) | Circuit::Leakage(..) => {}
        }
    }

    /// The valves from now on (the fault hooks applied).
    fn command_now(&mut self, cmd: &[bool; 11]) {
        self.commanded = *cmd;
        if self.effective_command() != self.applied {
            self.apply_command();
        }
    }

    /// The test hook's delay of tick `k`'s command [s] (0 for most ticks).
    fn late_by(&self, k: u64) -> f64 {
        match self.late_ticks.binary_search_by_key(&k, |(tick, _)| *tick) {
            Ok(i) => self.late_ticks[i].1,
            Err(_) => 0.0,
        }
    }

    /// Advances to `t`, each command in flight acting from its `t_sent` on.
    fn advance_commanded(&mut self, t: f64) -> Result<(), model::solver::SolverError> {
        while let Some(&(t_sent, cmd)) = self.in_flight.front() {
            if t_sent > t {
                break;
            }
            self.advance(t_sent)?;
            self.in_flight.pop_front();
            self.command_now(&cmd);
        }
        self.advance(t)
    }

    fn wire_broken(&self, channel: usize) -> bool {
        self.faults.contains(&Fault::WireBreak(channel))
    }
}

impl Plant for SimBackend {
    fn configure(&mut self, c: Configuration) -> Result<(), BackendError> {
        if c.family() != self.family {
            return Err(BackendError::Failed(format!(
                "bench configuration {c:?} has other instruments than this run's ({:?})",
                self.family
            )));
        }
        let t = self.now();
        let x0 = self.truth().x;
        self.circuit = Self::circuit_for(&self.rig, &self.imperfections, t, self.opts, c, x0, 0.0);
        self.t0 = t;
        self.apply_command();
        Ok(())
    }

    fn set_apparatus(&mut self, a: &Apparatus) {
        match &mut self.circuit {
            Circuit::Deha(b) => b.set_load(a.load),
            Circuit::Friction(b) => b.set_pressures(a.p_ac, a.p_bd),
            Circuit::Flow(b, _) => b.set_flow(a.flow),
            Circuit::Leakage(b, _) => b.set_pressure(a.p_set),
            Circuit::Timing(..) => {}
        }
    }
}

impl Backend for SimBackend {
    fn capabilities(&self) -> &Capabilities {
        &self.caps
    }

    fn read_scan(&mut self, scan: &mut Scan) -> Result<(), BackendError> {
        if let Some(m) = &self.failed {
            return Err(BackendError::Failed(m.clone()));
        }
        let k = self.next_index;
        let t = k as f64 * PERIOD;
        if k > 0 {
            if let Err(e) = self.advance_commanded(t) {
                let message = e.to_string();
                self.failed = Some(message.clone());
                return Err(BackendError::Simulation { t, message });
            }
        }
        let truth = self.truth();
        scan.index = k;
        scan.raw.clear();
        for i in 0..self.chains.len() {
            let y = self.sources[i].value(&truth);
            // Always draw, so a fault does not shift the other channels' noise.
            let raw = self.chains[i].sample(y, t, &mut self.rng);
            scan.raw.push(if self.wire_broken(i) { 0.0 } else { raw });
        }
        self.next_index += 1;
        Ok(())
    }

    fn write_command(&mut self, cmd: &[bool; 11], at: f64) -> Result<f64, BackendError> {
        if let Some(m) = &self.failed {
            return Err(BackendError::Failed(m.clone()));
        }
        // Sent no earlier than the scan it answers, and after the previous command.
        let tick = self.next_index.saturating_sub(1);
        let now = self.now();
        let t_sent = (at + self.late_by(tick)).max(now).max(self.last_sent);
        self.last_sent = t_sent;
        if self.in_flight.back().map_or(self.commanded, |(_, c)| *c) == *cmd {
            // Nothing changes: the plant's integration is not split for it either.
            return Ok(t_sent);
        }
        if t_sent <= now && self.in_flight.is_empty() {
            self.command_now(cmd);
        } else {
            if self.in_flight.len() == IN_FLIGHT {
                if let Some((_, oldest)) = self.in_flight.pop_front() {
                    self.command_now(&oldest);
                }
            }
            self.in_flight.push_back((t_sent, *cmd));
        }
        Ok(t_sent)
    }

    fn health(&self) -> Health {
        match &self.failed {
            None => Health::Ok,
            Some(m) => Health::Failed(m.clone()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use config::rigfile::Signal;

    /// True if a channel's signal is a current loop (wire breaks are detectable).
    fn is_current_loop(model: &SensorModel) -> bool {
        model.signal == Signal::Current4To20mA
    }
    use crate::backend::calibration::{Calibration, Fault as CalFault, ScanCalibration};
    use model::velocity_set::{ChamberMode, VelocitySet};
    use std::path::Path;
    use std::sync::OnceLock;

    fn twin() -> &'static VirtualRig {
        static VR: OnceLock<VirtualRig> = OnceLock::new();
        VR.get_or_init(|| {
            let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs/virtual/ufsc-deha.toml");
            config::virtual_rig::load(&p).unwrap()
        })
    }

    /// The valve commands of the forward F0 entry with all three pumps.
    fn full_forward(vr: &VirtualRig) -> [bool; 11] {
        let vs = VelocitySet::from_rig(&vr.truth.rig);
        vs.entries.iter().find(|e| e.chamber_mode == ChamberMode::F0 && e.pumps == 0b111).unwrap().valve_commands()
    }

    fn run(b: &mut SimBackend, n: usize) -> Vec<Scan> {
        (0..n)
            .map(|_| {
                let mut s = Scan::default();
                b.read_scan(&mut s).unwrap();
                s
            })
            .collect()
    }

    fn calibration() -> ScanCalibration {
        let vr = twin();
        let chans: Vec<String> = vr.sensors.iter().map(|m| m.spec.name.clone()).collect();
        ScanCalibration::new(&chans, &vr.truth.sensors).unwrap()
    }

    fn quiet(name: &str) -> SensorModel {
        let mut m = twin().sensor(name).unwrap().clone();
        m.mains.amplitude = 0.0;
        m.inverter.amplitude = 0.0;
        m
    }

    /// A transmitter with no noise or interference: only its lag `tau` (and quantisation).
    fn lag_only(name: &str, tau: f64) -> SensorModel {
        let mut m = quiet(name);
        m.noise = 0.0;
        m.response_time = tau;
        m
    }

    #[test]
    fn noise_std_matches_the_model() {
        let m = quiet("p_A");
        let sigma = m.noise;
        let cal = Calibration::from_spec(&m.spec).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut ch = SensorChain::new(m, &mut rng).unwrap();
        let n = 20_000;
        let y = 50e5;
        let xs: Vec<f64> = (0..n).map(|k| cal.to_si(ch.sample(y, k as f64 * PERIOD, &mut rng)).unwrap()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        assert!((sd / sigma - 1.0).abs() < 0.10, "sd {sd} vs sigma {sigma}");
        assert!((mean - y).abs() < 3.0 * sigma / (n as f64).sqrt() + 400.0, "mean {mean}");
    }

    #[test]
    fn a_transmitter_with_offset_and_gain_error_reads_offset_plus_gain_times_the_value() {
        let mut m = lag_only("p_A", 0.0);
        m.offset = 0.35e5;
        m.gain = 1.012;
        let cal = Calibration::from_spec(&m.spec).unwrap();
        let step = m.quantisation_step() / 16.0 * 250e5;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut ch = SensorChain::new(m, &mut rng).unwrap();
        for (k, y) in [0.0, 20e5, 100e5].into_iter().enumerate() {
            let read = cal.to_si(ch.sample(y, k as f64 * PERIOD, &mut rng)).unwrap();
            let want = 0.35e5 + 1.012 * y;
            assert!((read - want).abs() <= 0.5 * step + 1e-6, "{y}: {read} vs {want}");
        }
    }

    #[test]
    fn step_through_the_lag_reaches_63_percent_at_tau() {
        let m = lag_only("p_1", 0.005);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut ch = SensorChain::new(m, &mut rng).unwrap();
        ch.follow(0.0, 0.0);
        // Sampled, the step is a ramp over the first period, then constant: the
        // continuous lag's answer is U·(1 − (τ/dt)(e^{dt/τ} − 1)·e^{−t/τ}) for t ≥ dt.
        let (u, tau) = (100e5, 0.005);
        let ys: Vec<f64> = (1..=5).map(|k| ch.follow(u, k as f64 * PERIOD)).collect();
        for (k, y) in ys.iter().enumerate() {
            let t = (k + 1) as f64 * PERIOD;
            let want = u * (1.0 - tau / PERIOD * ((PERIOD / tau).exp() - 1.0) * (-t / tau).exp());
            assert!((y - want).abs() < 1e-9 * u, "sample {k}: {y} vs {want}");
        }
        // About 63 % one time constant after the step.
        assert!((ys[4] / u - 0.63).abs() < 0.05, "{}", ys[4] / u);
    }

    #[test]
    fn followed_between_samples_the_lag_matches_the_continuous_response_to_a_fast_sine() {
        // 100 Hz through τ = 1 ms: steady state A/√(1+(ωτ)²)·sin(ωt − atan ωτ). Followed
        // at 10 µs (as the solver's steps do on an edge) the 1 kHz samples match it;
        // followed only at the samples (input linear over 1 ms) they are off.
        let m = lag_only("p_1", 0.001);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (amp, w, tau) = (10e5, TAU * 100.0, 0.001);
        let u = |t: f64| amp * (w * t).sin();
        let want = |t: f64| amp / (1.0 + (w * tau).powi(2)).sqrt() * (w * t - (w * tau).atan()).sin();
        let mut fine = SensorChain::new(m.clone(), &mut rng).unwrap();
        let mut coarse = SensorChain::new(m, &mut rng).unwrap();
        let (mut worst_fine, mut worst_coarse) = (0.0f64, 0.0f64);
        for k in 0..100 {
            let t = k as f64 * PERIOD;
            if k > 0 {
                for j in 1..100 {
                    let ts = t - PERIOD + j as f64 * 1e-5;
                    fine.follow(u(ts), ts);
                }
            }
            let (yf, yc) = (fine.follow(u(t), t), coarse.follow(u(t), t));
            if k >= 50 {
                worst_fine = worst_fine.max((yf - want(t)).abs());
                worst_coarse = worst_coarse.max((yc - want(t)).abs());
            }
        }
        assert!(worst_fine < 1e-3 * amp, "followed at 10 µs: {worst_fine}");
        assert!(worst_coarse > 10.0 * worst_fine, "at the samples only: {worst_coarse} vs {worst_fine}");
    }

    #[test]
    fn the_lag_follows_a_ramp_exactly_one_time_constant_late() {
        let m = lag_only("p_1", 0.001);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut ch = SensorChain::new(m, &mut rng).unwrap();
        let r = 1e8; // Pa/s
        let mut last = 0.0;
        for k in 0..40 {
            last = ch.follow(r * k as f64 * PERIOD, k as f64 * PERIOD);
        }
        // Continuous first-order lag of a ramp, after the transient: r·(t − τ).
        let want = r * (39.0 * PERIOD - 0.001);
        assert!((last - want).abs() < 1e-6 * r * PERIOD, "{last} vs {want}");
    }

    #[test]
    fn quantisation_step_is_range_over_2_16() {
        let m = lag_only("p_A", 0.0);
        let step = m.quantisation_step();
        assert!((step - 16.0 / 65536.0).abs() < 1e-15);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut ch = SensorChain::new(m, &mut rng).unwrap();
        // A slow ramp over a few steps: outputs are on the grid, adjacent levels
        // differ by exactly one step.
        let per_pa = 16.0 / 250e5;
        let mut levels: Vec<f64> =
            (0..200).map(|k| ch.sample(100e5 + k as f64 * 0.05 * step / per_pa, 0.0, &mut rng)).collect();
        levels.dedup();
        assert!(levels.len() >= 5, "{levels:?}");
        for w in levels.windows(2) {
            assert!(((w[1] - w[0]) / step - 1.0).abs() < 1e-6, "{w:?}");
        }
        for l in &levels {
            let codes = (l - 4.0) / step;
            assert!((codes - codes.round()).abs() < 1e-6);
        }
    }

    #[test]
    fn same_seed_same_scans_different_seed_different() {
        let vr = twin();
        let a = run(&mut SimBackend::new(vr, 42, 0.1, 0.0).unwrap(), 30);
        let b = run(&mut SimBackend::new(vr, 42, 0.1, 0.0).unwrap(), 30);
        let c = run(&mut SimBackend::new(vr, 43, 0.1, 0.0).unwrap(), 30);
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.iter().map(|s| s.index).collect::<Vec<_>>(), (0..30).collect::<Vec<_>>());
        assert_eq!(a[0].raw.len(), vr.sensors.len() - 3, "all but the identification instruments");
    }

    #[test]
    fn forward_entry_moves_x_forward() {
        let vr = twin();
        let forward = full_forward(vr);
        let mut b = SimBackend::new(vr, 1, 0.05, 0.0).unwrap();
        let cal = calibration();
        let ix = b.capabilities().channel("x").unwrap();
        let x_of = |s: &Scan| cal.channels[ix].to_si(s.raw[ix]).unwrap();
        let first = run(&mut b, 5);
        b.write_command(&forward, 0.0).unwrap();
        let last = run(&mut b, 300);
        let x0 = first.iter().map(x_of).sum::<f64>() / 5.0;
        let x1 = last[290..].iter().map(x_of).sum::<f64>() / 10.0;
        assert!(x1 > x0 + 0.005, "x from {x0} to {x1}");
        assert!(b.truth_state().x > 0.055);
        assert_eq!(b.health(), Health::Ok);
    }

    /// The opening of V_PA after an open command in tick 5, sent `late` [s] after the
    /// tick, per scan.
    fn opening_after_late_command(late: f64, hook: bool) -> Vec<f64> {
        let vr = twin();
        let mut b = SimBackend::new(vr, 1, 0.1, 0.0).unwrap();
        if hook {
            b.delay_ticks(&[(5, late)]);
        }
        let mut open = [false; 11];
        open[Valve::PA.index()] = true;
        let mut scan = Scan::default();
        let mut out = Vec::new();
        for k in 0..60u64 {
            b.read_scan(&mut scan).unwrap();
            out.push(b.valve_opening(Valve::PA));
            let t = k as f64 * PERIOD;
            let cmd = if k >= 5 { open } else { [false; 11] };
            let at = if k == 5 && !hook { t + late } else { t };
            let sent = b.write_command(&cmd, at).unwrap();
            let want = if k == 5 {
                t + late
            } else if k > 5 {
                (t).max(0.005 + late)
            } else {
                t
            };
            assert!((sent - want).abs() < 1e-12, "tick {k}: t_sent {sent}, expected {want}");
        }
        out
    }

    #[test]
    fn a_late_command_acts_when_it_was_sent_not_at_its_tick() {
        let on_time = opening_after_late_command(0.0, false);
        assert!(on_time[40] > 0.99, "the valve opened: {on_time:?}");
        // Sent 3 ms late (the loop's own reading, or the test hook): the same opening,
        // three scans later; the later ticks' commands do not overtake it.
        for hook in [false, true] {
            let late = opening_after_late_command(3e-3, hook);
            for k in 0..57 {
                assert!(
                    (late[k + 3] - on_time[k]).abs() < 1e-9,
                    "hook {hook}, scan {k}: {} vs {}",
                    late[k + 3],
                    on_time[k]
                );
            }
        }
        // 2.5 ms late: the opening lies between the 2 ms and the 3 ms shifts.
        let (two, three, half) = (
            opening_after_late_command(2e-3, true),
            opening_after_late_command(3e-3, true),
            opening_after_late_command(2.5e-3, true),
        );
        assert!((0..60).all(|k| half[k] <= two[k] + 1e-12 && half[k] >= three[k] - 1e-12));
        assert!((0..60).any(|k| half[k] < two[k] - 1e-3 && half[k] > three[k] + 1e-3), "strictly between");
    }

    #[test]
    fn wire_break_reads_below_threshold_and_calibrates_to_a_fault() {
        let vr = twin();
        let mut b = SimBackend::new(vr, 3, 0.1, 0.0).unwrap();
        let ip = b.capabilities().channel("p_S").unwrap();
        assert!(is_current_loop(&vr.sensors[ip]));
        let cal = calibration();
        let before = run(&mut b, 2);
        assert!(cal.channels[ip].to_si(before[1].raw[ip]).is_ok());
        b.inject(Fault::WireBreak(ip));
        let s = run(&mut b, 1).remove(0);
        assert!(s.raw[ip] < 3.6);
        assert!(matches!(cal.channels[ip].to_si(s.raw[ip]), Err(CalFault::WireBreak { .. })));
        let mut out = Vec::new();
        cal.apply(&s.raw, &mut out);
        assert_eq!(out.iter().filter(|r| r.is_err()).count(), 1);
        assert_eq!(b.health(), Health::Ok, "faults are invisible in health");
    }

    #[test]
    fn stuck_valve_ignores_commands() {
        let vr = twin();
        let mut b = SimBackend::new(vr, 5, 0.1, 0.0).unwrap();
        b.inject(Fault::StuckValve(Valve::PA, false));
        b.inject(Fault::StuckValve(Valve::RB, true));
        let mut all = [true; 11];
        all[Valve::RB.index()] = false;
        b.write_command(&all, 0.0).unwrap();
        run(&mut b, 60);
        assert_eq!(b.valve_opening(Valve::PA), 0.0);
        assert!(b.valve_opening(Valve::RB) > 0.99);
        assert!(b.valve_opening(Valve::PC) > 0.99, "the others follow the command");
        b.clear_faults();
        run(&mut b, 60);
        assert!(b.valve_opening(Valve::PA) > 0.99);
        assert!(b.valve_opening(Valve::RB) < 0.01);
    }

    #[test]
    fn blocked_line_builds_overpressure() {
        let vr = twin();
        let forward = full_forward(vr);
        let mut b = SimBackend::new(vr, 9, 0.1, 0.0).unwrap();
        b.inject(Fault::BlockedLine);
        b.write_command(&forward, 0.0).unwrap();
        let scans = run(&mut b, 250);
        let cal = calibration();
        let ip = b.capabilities().channel("p_S").unwrap();
        let p = cal.channels[ip].to_si(scans[249].raw[ip]).unwrap();
        assert!(p > 100e5, "p_S = {p} Pa");
        assert!((b.truth_state().x - 0.1).abs() < 1e-3, "rod stays put");
    }
}
