//! Open-loop velocity test (MODEL.md §7): each velocity-set entry held until steady,
//! no load. Before each entry the position loop brings the rod to the end of the
//! travel window the entry moves away from (return move); the entry then runs until
//! its hold time is over or the rod reaches the other end of the window. Each hold is
//! one `phase_start`/`phase_end` window (`data`: experiment, index, nominal velocity,
//! chamber mode, pumps); the setpoint's `index` is the entry held.

use super::{phase_end, phase_start, Clock, HeldChannel, Output, Program};
use crate::backend::Configuration;
use crate::data;
use config::experiment::VelocityOpenLoopExperiment;
use model::controller::Controller;
use model::velocity_set::VelocitySet;
use model::Channel;
use recording as rec;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Step {
    /// Position loop to the entry's start.
    Return {
        entry: usize,
        settled_since: Option<f64>,
    },
    /// The entry held open loop.
    Hold {
        entry: usize,
    },
    /// Stop entry after a hold.
    Rest {
        entry: usize,
    },
    Done,
}

/// The open-loop velocity test.
pub struct VelocityOpenLoopProgram {
    s: VelocityOpenLoopExperiment,
    /// The entries held, in order (default: every moving entry).
    indices: Vec<usize>,
    set: VelocitySet,
    /// The set's stop entry (held between entries).
    stop: usize,
    controller: Controller,
    step: Step,
    clock: Clock,
    x: HeldChannel,
}

/// Longest return move before the test goes on anyway (with a warning) [s].
const RETURN_TIMEOUT: f64 = 8.0;
/// The rod counts as at its start within this distance, held for `SETTLE` [m].
const AT_START: f64 = 1.5e-3;
const SETTLE: f64 = 0.3;

impl VelocityOpenLoopProgram {
    /// The test on the velocity set the controller uses.
    pub fn new(s: VelocityOpenLoopExperiment, set: VelocitySet, controller: Controller) -> VelocityOpenLoopProgram {
        let indices =
            s.indices.clone().unwrap_or_else(|| set.entries.iter().filter(|e| !e.is_stop()).map(|e| e.index).collect());
        let step = if indices.is_empty() { Step::Done } else { Step::Return { entry: 0, settled_since: None } };
        let stop = set.stop_index();
        VelocityOpenLoopProgram {
            s,
            indices,
            set,
            stop,
            controller,
            step,
            clock: Clock::default(),
            x: HeldChannel::UNBOUND,
        }
    }

    fn start_of(&self, entry: usize) -> f64 {
        if self.set.entries[self.indices[entry]].velocity >= 0.0 {
            self.s.travel.0
        } else {
            self.s.travel.1
        }
    }

    fn window_data(&self, entry: usize) -> serde_json::Map<String, serde_json::Value> {
        let e = &self.set.entries[self.indices[entry]];
        data! {
            "experiment": "velocity-open-loop",
            "index": e.index as u64,
            "v_nominal": e.velocity,
            "chamber_mode": e.chamber_mode.name(),
            "pumps": e.pump_label(),
        }
    }
}

impl Program for VelocityOpenLoopProgram {
    fn configuration(&self) -> Configuration {
        Configuration::Deha
    }

    fn initial_position(&self) -> f64 {
        if self.indices.is_empty() {
            self.s.travel.0
        } else {
            self.start_of(0)
        }
    }

    fn required_channels(&self) -> &'static [Channel] {
        &[Channel::Position]
    }

    fn bind(&mut self, channels: &[String]) -> Result<(), String> {
        self.x.bind(channels, Channel::Position)
    }

    fn planned_duration(&self) -> f64 {
        let span = self.s.travel.1 - self.s.travel.0;
        self.indices
            .iter()
            .map(|&i| {
                let v = self.set.entries[i].velocity.abs().max(1e-6);
                // hold + rest + a return move over the window at ~50 mm/s
                (span / v).min(self.s.hold) + self.s.rest + SETTLE + span / 0.05
            })
            .sum()
    }

    fn max_duration(&self) -> f64 {
        self.indices.len() as f64 * (self.s.hold + self.s.rest + SETTLE + RETURN_TIMEOUT) + 1.0
    }

    fn tick(&mut self, t: f64, values: &[f64], out: &mut Output) {
        let x = self.x.read(values);
        match self.step {
            Step::Return { entry, settled_since } => {
                let target = self.start_of(entry);
                let c = out.time_controller(|| self.controller.step(t, target, x));
                out.commands = c.commands;
                out.controller = Some((&c).into());
                out.setpoint = rec::Setpoint { x_ref: Some(target), f_l_set: Some(0.0), ..Default::default() };
                let near = (x - target).abs() < AT_START;
                let since = if near { Some(settled_since.unwrap_or(t)) } else { None };
                let timed_out = self.clock.elapsed(t) > RETURN_TIMEOUT;
                if since.is_some_and(|s| t - s >= SETTLE) || timed_out {
                    if timed_out {
                        out.events.push(
                            rec::Event::new(t, rec::EventKind::Warning, "return_timeout")
                                .with("target", target)
                                .with("x", x),
                        );
                    }
                    self.step = Step::Hold { entry };
                    self.clock.restart(t);
                    out.events.push(phase_start(t, "velocity", self.window_data(entry)));
                    self.hold_tick(t, entry, x, out);
                } else {
                    self.step = Step::Return { entry, settled_since: since };
                }
            }
            Step::Hold { entry } => self.hold_tick(t, entry, x, out),
            Step::Rest { entry } => {
                self.hold_entry(t, self.stop, x, 0.0, out);
                if self.clock.elapsed(t) >= self.s.rest {
                    self.clock.restart(t);
                    if entry + 1 < self.indices.len() {
                        self.step = Step::Return { entry: entry + 1, settled_since: None };
                    } else {
                        self.step = Step::Done;
                        out.done = true;
                    }
                }
            }
            Step::Done => {
                out.commands = [false; 11];
                out.done = true;
            }
        }
    }
}

impl VelocityOpenLoopProgram {
    /// Velocity-set entry `i` held open loop this tick: its valve commands, and the
    /// controller and setpoint records that say so (`u1` = the velocity asked of it).
    fn hold_entry(&mut self, t: f64, i: usize, x: f64, u1: f64, out: &mut Output) {
        out.commands = out.time_controller(|| self.controller.step_index(t, i));
        let e = &self.set.entries[i];
        out.controller = Some(rec::Controller {
            seq: 0,
            t: 0.0,
            x_ref: x,
            e: 0.0,
            u1,
            index: i as u32,
            v_sel: e.velocity,
            chamber_mode: e.chamber_mode,
            pumps: rec::Pumps(e.pumps),
        });
        out.setpoint = rec::Setpoint { index: Some(i as u32), f_l_set: Some(0.0), ..Default::default() };
    }

    fn hold_tick(&mut self, t: f64, entry: usize, x: f64, out: &mut Output) {
        let i = self.indices[entry];
        let v = self.set.entries[i].velocity;
        self.hold_entry(t, i, x, v, out);
        let past_end = if v >= 0.0 { x >= self.s.travel.1 } else { x <= self.s.travel.0 };
        if self.clock.elapsed(t) >= self.s.hold || past_end {
            out.events.push(phase_end(t, "velocity", self.window_data(entry)));
            self.step = Step::Rest { entry };
            self.clock.restart(t);
        }
    }
}
