//! Valve flow coefficient (MODEL.md §7): for each valve under test and flow direction
//! the bench is re-plumbed, the valve opened with no flow, then the flow set in steps;
//! each step is one window (`data`: experiment, valve, direction, q_set). Setpoint
//! `q_set`.

use super::timeline::{Step, TimelineProgram};
use crate::backend::Configuration;
use crate::data;
use config::experiment::FlowCoefficientExperiment;
use model::Valve;
use recording as rec;

/// Valve commands holding `v` open (normally-open pump valves: de-energised).
pub(crate) fn held_open(v: Valve) -> [bool; 11] {
    let mut c = [false; 11];
    c[v.index()] = !v.is_pump_valve();
    c
}

/// The sequence.
pub fn flow_coefficient(s: &FlowCoefficientExperiment) -> TimelineProgram {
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
    TimelineProgram::new(steps, Configuration::FlowCoefficient { valve: Valve::PA, from_port_1: true }, &[])
}
