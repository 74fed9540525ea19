//! The tare phase every identification sequence starts with (experiment key `tare`,
//! default 1 s): the bench at zero flow and zero load, the valves venting the
//! transmitters to tank, the rod at rest. The channels whose true value is then known
//! are listed in the phase's `data` with those values, so `identify` can measure each
//! transmitter's zero offset (the mean over the phase minus the rest value) and remove
//! it, without knowing the bench:
//!
//! `phase_start`/`phase_end` `"tare"`, `data = {"experiment": "tare",
//! "rest_channels": ["p_v1", ...], "rest_values": [0.0, ...]}` (SI, gauge Pa for
//! pressures).
//!
//! What is at rest, bench by bench (the benches of MODEL.md §7,
//! `model/src/circuits/*_bench.rs`; their tank is vented, 0 bar gauge):
//! - friction map: both pressure sources at tank, so `p_A p_B p_C p_D` = 0 and the
//!   hydraulic force is 0; the rod is at rest but where it is is not known, so `x` is
//!   not tared;
//! - flow coefficient: the bench flow 0 and the first valve under test held open, so
//!   both ports are vented through the return line: `p_v1 p_v2` = 0, and the flow
//!   meter, in the supply line, reads `q_m` = 0;
//! - valve timing: the bench re-plumbed with no flow and the valve under test held
//!   open, so port 1 is vented: `p_v1` = 0. The valve then closes, still without flow,
//!   for [`TIMING_VENT_CLOSE`] before the sequence plumbs its flow in: the sequence
//!   starts from the de-energised valve it always started from;
//! - pump leakage: the pumps keep turning (constant-speed inverter) and the pump
//!   under test delivers through the pressure-setting valve (fully open, `p_set` = 0),
//!   so neither its outlet pressure nor the flow meter is at a known value; the pumps
//!   not under test circulate through their open pump valves, at a pressure drop that
//!   is not known either. Only the reservoir pressure `p_T` is at rest (0).
//!
//! The load cell `F_L` is in none of the identification benches. Gain errors are not
//! visible at zero: a tare measures offsets only.

use super::{Output, Program};
use crate::backend::{Apparatus, Configuration};
use model::Channel;
use recording as rec;
use serde_json::{Map, Value};

/// Phase name of the tare phase (FORMAT.md phase events; [`rec::tare`] has its layout).
pub const PHASE: &str = rec::tare::PHASE;

/// Valve-timing bench: the valve under test closes this long [s] after the tare, still
/// without flow, before the sequence plumbs its flow in.
pub const TIMING_VENT_CLOSE: f64 = 0.05;

/// The tare phase: its length and the channels at rest with their true values.
#[derive(Debug, Clone, PartialEq)]
pub struct TarePhase {
    /// Length [s]; 0 = no tare phase.
    pub duration: f64,
    /// Channels at rest and their true values (SI), as bound to the run.
    pub rest: Vec<(Channel, f64)>,
}

impl TarePhase {
    /// A tare of `duration` over the channels `rest` (those of them the run records
    /// remain after [`TarePhase::bind`]).
    pub fn new(duration: f64, rest: &[(Channel, f64)]) -> TarePhase {
        TarePhase { duration: duration.max(0.0), rest: rest.to_vec() }
    }

    /// Keeps the rest channels the run records (a rig may fit fewer sensors).
    pub fn bind(&mut self, channels: &[String]) {
        self.rest.retain(|(c, _)| channels.iter().any(|n| n == c.name()));
    }

    /// The phase's `data`: experiment `"tare"`, `rest_channels`, `rest_values`
    /// ([`rec::tare::data`]).
    pub fn data(&self) -> Map<String, Value> {
        let rest: Vec<(&str, f64)> = self.rest.iter().map(|(c, v)| (c.name(), *v)).collect();
        rec::tare::data(&rest)
    }
}

/// The bench state during the tare: plumbing, valve commands, apparatus, setpoint.
#[derive(Debug, Clone, Copy)]
pub struct TareState {
    /// The bench configuration of the tare (also the run's first).
    pub configuration: Configuration,
    /// Valve commands.
    pub commands: [bool; 11],
    /// Apparatus settings (zero flow, zero load, sources at tank).
    pub apparatus: Apparatus,
    /// Setpoint record.
    pub setpoint: rec::Setpoint,
    /// After the phase: this long [s] with every valve de-energised, same
    /// configuration, before the sequence starts (0 = none).
    pub close_after: f64,
}

/// A sequence preceded by its tare phase: plays the tare, then the sequence with its
/// clock started at the end of the tare (its own timing and phases unchanged, shifted
/// by the tare). No tare phase (duration 0): the sequence alone, unshifted.
pub struct Tared<P> {
    tare: TarePhase,
    state: TareState,
    inner: P,
    /// Where the tare is: before its first tick, in the phase, closing, done.
    stage: Stage,
    /// The loop's time at the sequence's first tick [s].
    t0: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    Before,
    Phase,
    Closing,
    Sequence,
}

impl<P: Program> Tared<P> {
    /// `inner` after `tare` with the bench in `state`.
    pub fn after(tare: TarePhase, state: TareState, inner: P) -> Tared<P> {
        let stage = if tare.duration > 0.0 { Stage::Before } else { Stage::Sequence };
        Tared { tare, state, inner, stage, t0: None }
    }

    /// The tare phase (its channels bound once the run is).
    pub fn tare(&self) -> &TarePhase {
        &self.tare
    }

    /// Time the sequence starts at [s].
    pub fn shift(&self) -> f64 {
        if self.tare.duration > 0.0 {
            self.tare.duration + self.state.close_after
        } else {
            0.0
        }
    }
}

impl<P: Program> Program for Tared<P> {
    fn configuration(&self) -> Configuration {
        if self.tare.duration > 0.0 {
            self.state.configuration
        } else {
            self.inner.configuration()
        }
    }

    fn initial_position(&self) -> f64 {
        self.inner.initial_position()
    }

    fn required_channels(&self) -> &'static [Channel] {
        self.inner.required_channels()
    }

    fn bind(&mut self, channels: &[String]) -> Result<(), String> {
        self.tare.bind(channels);
        self.inner.bind(channels)
    }

    fn planned_duration(&self) -> f64 {
        self.shift() + self.inner.planned_duration()
    }

    fn max_duration(&self) -> f64 {
        self.shift() + self.inner.max_duration()
    }

    fn tick(&mut self, t: f64, values: &[f64], out: &mut Output) {
        // Half a tick of tolerance so a phase of n ms lasts exactly n ticks.
        const EPS: f64 = 0.5e-3;
        let shift = self.shift();
        if self.stage == Stage::Before {
            self.stage = Stage::Phase;
            out.events.push(super::phase_start(t, PHASE, self.tare.data()));
        }
        if self.stage == Stage::Phase && t + EPS >= self.tare.duration {
            out.events.push(super::phase_end(t, PHASE, self.tare.data()));
            self.stage = if self.state.close_after > 0.0 { Stage::Closing } else { Stage::Sequence };
        }
        if self.stage == Stage::Closing && t + EPS >= shift {
            self.stage = Stage::Sequence;
        }
        match self.stage {
            Stage::Before | Stage::Phase => {
                out.commands = self.state.commands;
                out.apparatus = self.state.apparatus;
                out.setpoint = self.state.setpoint;
            }
            Stage::Closing => {
                out.commands = [false; 11];
                out.apparatus = self.state.apparatus;
                out.setpoint = self.state.setpoint;
                if let Some(v) = &mut out.setpoint.valve_cmd {
                    *v = 0;
                }
            }
            Stage::Sequence => {
                let first = out.events.len();
                // The sequence's clock: 0 at its first tick, on the tick grid (to the
                // nanosecond, so a step of n ms still ends after exactly n ticks).
                let t_inner = if shift > 0.0 {
                    let t0 = *self.t0.get_or_insert(t);
                    ((t - t0) * 1e9).round() / 1e9
                } else {
                    t
                };
                self.inner.tick(t_inner, values, out);
                // The sequence's events at this tick's own time, not the shifted one
                // (which rounds).
                for e in &mut out.events[first..] {
                    e.t = t;
                }
            }
        }
    }

    fn final_error(&self) -> Option<f64> {
        self.inner.final_error()
    }
}
