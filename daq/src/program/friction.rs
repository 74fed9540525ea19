//! Friction map (MODEL.md §7): A and C at a constant pressure p_AC, B and D at a
//! pressure p_BD that sets the hydraulic force F_h = p_AC·(A_A + A_C) − p_BD·(A_B + A_D);
//! for every driving force of the list, one window forward (`direction "+"`) and one
//! backward (`"-"`). Before each window a return move (a larger force the other way)
//! brings the rod to the end of the travel window it starts from; a window ends after
//! its hold time or when the rod reaches the other end. Setpoints `p_AC_set`,
//! `p_BD_set`; phase data as FORMAT.md says.

use super::{phase_end, phase_start, Clock, HeldChannel, Output, Program};
use crate::backend::Configuration;
use crate::data;
use config::experiment::FrictionMapExperiment;
use model::rig::Chamber;
use model::Channel;
use model::Rig;
use recording as rec;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Step {
    Return(usize),
    Window(usize),
    Done,
}

/// The friction-map sequence.
pub struct FrictionMapProgram {
    s: FrictionMapExperiment,
    area_ac: f64,
    area_bd: f64,
    step: Step,
    clock: Clock,
    x: HeldChannel,
}

/// Longest return move before the sequence goes on anyway (with a warning) [s].
const RETURN_TIMEOUT: f64 = 10.0;

impl FrictionMapProgram {
    /// The sequence for the documented rig's areas.
    pub fn new(s: FrictionMapExperiment, rig: &Rig) -> FrictionMapProgram {
        let a = |c: Chamber| rig.cylinder.area(c);
        let step = if s.drive.is_empty() { Step::Done } else { Step::Return(0) };
        FrictionMapProgram {
            area_ac: a(Chamber::A) + a(Chamber::C),
            area_bd: a(Chamber::B) + a(Chamber::D),
            s,
            step,
            clock: Clock::default(),
            x: HeldChannel::UNBOUND,
        }
    }

    /// Window `w`: (driving force, +1 forward / −1 backward).
    fn window(&self, w: usize) -> (f64, f64) {
        (self.s.drive[w / 2], if w.is_multiple_of(2) { 1.0 } else { -1.0 })
    }

    /// p_BD for a hydraulic force `f` (positive forward).
    fn p_bd(&self, f: f64) -> f64 {
        (self.s.p_ac * self.area_ac - f) / self.area_bd
    }

    fn set(&self, f: f64, out: &mut Output) {
        let p_bd = self.p_bd(f);
        out.apparatus.p_ac = self.s.p_ac;
        out.apparatus.p_bd = p_bd;
        out.setpoint = rec::Setpoint { p_ac_set: Some(self.s.p_ac), p_bd_set: Some(p_bd), ..Default::default() };
    }

    fn data(&self, w: usize) -> serde_json::Map<String, serde_json::Value> {
        let (f, dir) = self.window(w);
        data! {
            "experiment": "friction",
            "direction": if dir > 0.0 { "+" } else { "-" },
            "p_AC": self.s.p_ac,
            "p_BD": self.p_bd(dir * f),
        }
    }
}

impl Program for FrictionMapProgram {
    fn configuration(&self) -> Configuration {
        Configuration::FrictionMap { supply_k: self.s.supply_k }
    }

    fn initial_position(&self) -> f64 {
        0.5 * (self.s.travel.0 + self.s.travel.1)
    }

    fn required_channels(&self) -> &'static [Channel] {
        &[Channel::Position]
    }

    fn bind(&mut self, channels: &[String]) -> Result<(), String> {
        self.x.bind(channels, Channel::Position)
    }

    fn planned_duration(&self) -> f64 {
        2.0 * self.s.drive.len() as f64 * (self.s.hold + 1.0)
    }

    fn max_duration(&self) -> f64 {
        2.0 * self.s.drive.len() as f64 * (self.s.hold + RETURN_TIMEOUT) + 1.0
    }

    fn tick(&mut self, t: f64, values: &[f64], out: &mut Output) {
        let x = self.x.read(values);
        out.commands = [false; 11];
        match self.step {
            Step::Return(w) => {
                let (_, dir) = self.window(w);
                // Start forward windows at the low end, backward ones at the high end.
                let (start, arrived) = if dir > 0.0 {
                    (self.s.travel.0, x <= self.s.travel.0)
                } else {
                    (self.s.travel.1, x >= self.s.travel.1)
                };
                self.set(-dir * self.s.return_drive, out);
                let timed_out = self.clock.elapsed(t) > RETURN_TIMEOUT;
                if arrived || timed_out {
                    if timed_out {
                        out.events.push(
                            rec::Event::new(t, rec::EventKind::Warning, "return_timeout")
                                .with("target", start)
                                .with("x", x),
                        );
                    }
                    self.step = Step::Window(w);
                    self.clock.restart(t);
                    let (f, dir) = self.window(w);
                    self.set(dir * f, out);
                    out.events.push(phase_start(t, "friction", self.data(w)));
                }
            }
            Step::Window(w) => {
                let (f, dir) = self.window(w);
                self.set(dir * f, out);
                let past_end = if dir > 0.0 { x >= self.s.travel.1 } else { x <= self.s.travel.0 };
                if self.clock.elapsed(t) >= self.s.hold || past_end {
                    out.events.push(phase_end(t, "friction", self.data(w)));
                    self.clock.restart(t);
                    if w + 1 < 2 * self.s.drive.len() {
                        self.step = Step::Return(w + 1);
                    } else {
                        self.step = Step::Done;
                        out.done = true;
                    }
                }
            }
            Step::Done => out.done = true,
        }
    }
}
