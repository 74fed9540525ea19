//! Valve flow coefficient (MODEL.md §7): for each valve under test and flow direction
//! the bench is re-plumbed, the valve opened with no flow, then the flow set in steps;
//! each step is one window (`data`: experiment, valve, direction, q_set). Setpoint
//! `q_set`.

use super::timeline::{Step, Timeline};
use super::{Output, Program};
use crate::backend::Configuration;
use crate::data;
use bench::experiment::FlowCoefficientExperiment;
use bench::recording as rec;
use model::Valve;

/// The flow-coefficient sequence.
pub struct FlowCoefficientProgram {
    timeline: Timeline,
    first: Configuration,
}

/// Valve commands holding `v` open (normally-open pump valves: de-energised).
pub(crate) fn held_open(v: Valve) -> [bool; 11] {
    let mut c = [false; 11];
    c[v.index()] = !v.is_pump_valve();
    c
}

impl FlowCoefficientProgram {
    /// The sequence.
    pub fn new(s: &FlowCoefficientExperiment) -> FlowCoefficientProgram {
        let mut steps = Vec::new();
        for &valve in &s.valves {
            for &from_port_1 in &s.directions {
                let mut open = Step::new(s.rest);
                open.configure = Some(Configuration::FlowCoefficient { valve, from_port_1 });
                open.commands = held_open(valve);
                open.setpoint = rec::Setpoint { q_set: Some(0.0), ..Default::default() };
                steps.push(open);
                for &q in &s.flows {
                    let mut w = Step::new(s.hold);
                    w.commands = held_open(valve);
                    w.apparatus.flow = q;
                    w.setpoint = rec::Setpoint { q_set: Some(q), ..Default::default() };
                    steps.push(w.window(
                        "flow",
                        data! {
                            "experiment": "flow-coefficient",
                            "valve": valve.name(),
                            "direction": if from_port_1 { "12" } else { "21" },
                            "q_set": q,
                        },
                    ));
                }
                // Flow off before the valve closes.
                let mut off = Step::new(0.1);
                off.commands = held_open(valve);
                off.setpoint = rec::Setpoint { q_set: Some(0.0), ..Default::default() };
                steps.push(off);
            }
        }
        let timeline = Timeline::new(steps);
        let first = timeline
            .first_configuration()
            .unwrap_or(Configuration::FlowCoefficient { valve: Valve::PA, from_port_1: true });
        FlowCoefficientProgram { timeline, first }
    }
}

impl Program for FlowCoefficientProgram {
    fn configuration(&self) -> Configuration {
        self.first
    }

    fn required_channels(&self) -> &'static [&'static str] {
        &[]
    }

    fn bind(&mut self, _channels: &[String]) -> Result<(), String> {
        Ok(())
    }

    fn planned_duration(&self) -> f64 {
        self.timeline.duration()
    }

    fn max_duration(&self) -> f64 {
        self.timeline.duration() + 0.01
    }

    fn tick(&mut self, t: f64, _values: &[f64], out: &mut Output) {
        self.timeline.tick(t, out);
    }
}
