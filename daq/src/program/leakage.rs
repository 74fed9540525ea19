//! Pump leakage (MODEL.md §7): each pump alone at its speed, its outlet pressure set
//! by the pressure-setting valve in steps; each step is one window (`data`:
//! experiment, pump 1-based, speed rev/s, D_nominal m³/rev from the documented rig,
//! p_set). The pump's valve is energised (pump to system) throughout. Setpoint `p_set`.
//! A tare phase comes first ([`super::tare`]): every pump valve de-energised, the
//! pressure-setting valve fully open; the pumps keep turning, so only `p_T` is at rest.

use super::tare::{TarePhase, TareState, Tared};
use super::timeline::{Step, TimelineProgram};
use super::Program;
use crate::backend::Configuration;
use crate::data;
use config::experiment::PumpLeakageExperiment;
use model::Channel;
use model::{Rig, Valve};
use recording as rec;

/// The sequence after its tare phase; speed and nominal displacement from the
/// documented rig.
pub fn pump_leakage(s: &PumpLeakageExperiment, rig: &Rig) -> Tared<TimelineProgram> {
    let sequence = windows(s, rig);
    let state = TareState {
        configuration: sequence.configuration(),
        commands: [false; 11],
        apparatus: Default::default(),
        setpoint: rec::Setpoint { p_set: Some(0.0), ..Default::default() },
        close_after: 0.0,
    };
    Tared::after(TarePhase::new(s.tare, &[(Channel::Tank, 0.0)]), state, sequence)
}

/// The sequence proper (after the tare).
fn windows(s: &PumpLeakageExperiment, rig: &Rig) -> TimelineProgram {
    let mut steps = Vec::new();
    for &pump in &s.pumps {
        let mut commands = [false; 11];
        commands[Valve::PUMP[pump].index()] = true;
        let p0 = s.pressures.first().copied().unwrap_or(0.0);
        let mut run_in = Step::new(s.rest);
        run_in.configure = Some(Configuration::PumpLeakage { pump });
        run_in.commands = commands;
        run_in.apparatus.p_set = p0;
        run_in.setpoint = rec::Setpoint { p_set: Some(p0), ..Default::default() };
        steps.push(run_in);
        for &p in &s.pressures {
            let mut w = Step::new(s.hold);
            w.commands = commands;
            w.apparatus.p_set = p;
            w.setpoint = rec::Setpoint { p_set: Some(p), ..Default::default() };
            steps.push(w.window(
                "pump-leakage",
                data! {
                    "experiment": "pump-leakage",
                    "pump": (pump + 1) as u64,
                    "speed": rig.pump.speed,
                    "D_nominal": rig.pump.pumps[pump].displacement,
                    "p_set": p,
                },
            ));
        }
    }
    TimelineProgram::new(steps, Configuration::PumpLeakage { pump: 0 }, &[Channel::FlowMeter])
}
