//! Valve response times (MODEL.md §7): for each valve under test the bench is
//! re-plumbed (a constant flow through the valve, bypass relief while it is closed),
//! left to settle, then the valve is energised and de-energised `cycles` times; the
//! whole train is one window (`data`: experiment, valve, pressure = "p_v1"), the
//! command edges are in `/bench/command` and the setpoint's `valve_cmd`. A tare
//! phase comes first ([`super::tare`]): the first valve under test held open with no
//! flow, `p_v1` at rest (0); then the valve closes, still without flow.

use super::flow::held_open;
use super::tare::{TarePhase, TareState, Tared, TIMING_VENT_CLOSE};
use super::timeline::{Step, TimelineProgram};
use crate::backend::Configuration;
use crate::data;
use config::experiment::ValveTimingExperiment;
use model::Channel;
use model::Valve;
use recording as rec;

/// The sequence after its tare phase.
pub fn valve_timing(s: &ValveTimingExperiment) -> Tared<TimelineProgram> {
    let valve = s.valves.first().copied().unwrap_or(Valve::PA);
    let commands = held_open(valve);
    let state = TareState {
        configuration: Configuration::ValveTiming { valve, flow: 0.0, bypass_pressure: s.bypass_pressure },
        commands,
        apparatus: Default::default(),
        setpoint: rec::Setpoint { valve_cmd: Some(u8::from(commands[valve.index()])), ..Default::default() },
        close_after: TIMING_VENT_CLOSE,
    };
    Tared::after(TarePhase::new(s.tare, &[(Channel::ValvePort1, 0.0)]), state, windows(s))
}

/// The sequence proper (after the tare).
fn windows(s: &ValveTimingExperiment) -> TimelineProgram {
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
