//! Valve flow coefficient (MODEL.md §7): for each valve under test and flow direction
//! the bench is re-plumbed, the valve opened with no flow, then the flow set in steps;
//! each step is one window (`data`: experiment, valve, direction, q_set). Setpoint
//! `q_set`. A tare phase comes first ([`super::tare`]): the first valve under test
//! open with no flow, `p_v1`, `p_v2` and `q_m` at rest (0).

use super::tare::{TarePhase, TareState, Tared};
use super::timeline::{Step, TimelineProgram};
use super::Program;
use crate::backend::Configuration;
use crate::data;
use config::experiment::FlowCoefficientExperiment;
use model::{Channel, Valve};
use recording as rec;

/// Valve commands holding `v` open (normally-open pump valves: de-energised).
pub(crate) fn held_open(v: Valve) -> [bool; 11] {
    let mut c = [false; 11];
    c[v.index()] = !v.is_pump_valve();
    c
}

/// The sequence after its tare phase.
pub fn flow_coefficient(s: &FlowCoefficientExperiment) -> Tared<TimelineProgram> {
    let sequence = windows(s);
    let configuration = sequence.configuration();
    let valve = match configuration {
        Configuration::FlowCoefficient { valve, .. } => valve,
        _ => Valve::PA,
    };
    let rest = [(Channel::ValvePort1, 0.0), (Channel::ValvePort2, 0.0), (Channel::FlowMeter, 0.0)];
    let state = TareState {
        configuration,
        commands: held_open(valve),
        apparatus: Default::default(),
        setpoint: rec::Setpoint { q_set: Some(0.0), ..Default::default() },
        close_after: 0.0,
    };
    Tared::after(TarePhase::new(s.tare, &rest), state, sequence)
}

/// The sequence proper (after the tare).
fn windows(s: &FlowCoefficientExperiment) -> TimelineProgram {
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
