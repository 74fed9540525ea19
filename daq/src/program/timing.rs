//! Valve response times (MODEL.md §7): for each valve under test the bench is
//! re-plumbed (a constant flow through the valve, bypass relief while it is closed),
//! left to settle, then the valve is energised and de-energised `cycles` times; the
//! whole train is one window (`data`: experiment, valve, pressure = "p_v1"), the
//! command edges are in `/bench/command` and the setpoint's `valve_cmd`.

use super::timeline::{Step, TimelineProgram};
use crate::backend::Configuration;
use crate::data;
use config::experiment::ValveTimingExperiment;
use model::Channel;
use model::Valve;
use recording as rec;

/// The sequence.
pub fn valve_timing(s: &ValveTimingExperiment) -> TimelineProgram {
    let mut steps = Vec::new();
    for &valve in &s.valves {
        let off = |d: f64| {
            let mut st = Step::new(d);
            st.setpoint = rec::Setpoint { valve_cmd: Some(0), ..Default::default() };
            st
        };
        let mut settle = off(s.settle);
        settle.configure = Some(Configuration::ValveTiming { valve, flow: s.flow, bypass_pressure: s.bypass_pressure });
        steps.push(settle);
        // The window opens 50 ms before the first edge (baseline) and closes at the
        // end of the last de-energised period.
        let mut lead = off(0.05);
        lead.opens = Some((
            "valve-timing",
            data! { "experiment": "valve-timing", "valve": valve.name(), "pressure": Channel::ValvePort1.name() },
        ));
        steps.push(lead);
        for _ in 0..s.cycles {
            let mut on = Step::new(s.on_time);
            on.commands[valve.index()] = true;
            on.setpoint = rec::Setpoint { valve_cmd: Some(1), ..Default::default() };
            steps.push(on);
            steps.push(off(s.off_time));
        }
        if let Some(last) = steps.last_mut() {
            last.closes = true;
        }
    }
    TimelineProgram::new(
        steps,
        Configuration::ValveTiming { valve: Valve::PA, flow: s.flow, bypass_pressure: s.bypass_pressure },
        &[Channel::ValvePort1],
    )
}
