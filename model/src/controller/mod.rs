//! The DEHA controller (MODEL.md §4), stepped once per sample period with the
//! measured position. It is a plain struct with no I/O so that the daemon runs it on
//! the bench and the validator runs it in replay — the same code.
//!
//! Per tick: PID with K_v → requested velocity U1 → [`selector`] (nearest entry of
//! the velocity set, at most one change per dT_min) → valve pattern of that entry →
//! [`delay`] controller (per-unit edge delays, chamber short-circuit interlock) →
//! the eleven valve commands.

pub mod delay;
pub mod pid;
pub mod selector;

use crate::rig::{ControllerParams, Rig};
use crate::velocity_set::{ChamberMode, VelocitySet};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::reference::ufsc;

    #[test]
    fn velocity_table_is_recomputed_every_dt_v_only_when_configured() {
        let rig = ufsc();
        let mut c = Controller::new(&rig, &rig.controller);
        assert!(!c.offer_pump_flows(0.0, &[2e-5, 3e-5, 5e-5]));
        let mut p = rig.controller.clone();
        p.dt_v = Some(0.5);
        let mut c = Controller::new(&rig, &p);
        assert!(c.offer_pump_flows(0.0, &[2e-5, 3e-5, 5e-5]));
        assert!(!c.offer_pump_flows(0.2, &[2e-5, 3e-5, 5e-5]));
        assert!(c.offer_pump_flows(0.5, &[2e-5, 3e-5, 5e-5]));
        let max = c.selector.set.entries.last().unwrap();
        assert!((max.flow - 1e-4).abs() < 1e-12);
    }
}
pub use delay::{DelayController, DelaySettings};
pub use pid::Pid;
pub use selector::Selector;

/// What the controller decided this tick (the `deha.Controller` message, plus the
/// valve commands of `deha.Command`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerOutput {
    /// Position reference [m].
    pub x_ref: f64,
    /// Position error [m].
    pub e: f64,
    /// Requested velocity U1 [m/s].
    pub u1: f64,
    /// Selected entry of the velocity set.
    pub index: usize,
    /// Its velocity [m/s].
    pub v_sel: f64,
    /// Its chamber mode.
    pub chamber_mode: ChamberMode,
    /// Its pump bitmask.
    pub pumps: u8,
    /// Valve commands after the delay controller (1 = energised), `deha.Command` order.
    pub commands: [bool; 11],
}

/// The complete position controller.
#[derive(Debug, Clone)]
pub struct Controller {
    /// PID stage.
    pub pid: Pid,
    /// Velocity selector.
    pub selector: Selector,
    /// Delay controller.
    pub delay: DelayController,
    rig: Rig,
    dt_v: Option<f64>,
    last_table: f64,
}

impl Controller {
    /// Controller for a rig with the given settings (the rig's own, or an
    /// experiment's overrides).
    pub fn new(rig: &Rig, params: &ControllerParams) -> Controller {
        let set = VelocitySet::from_rig(rig);
        let delays = DelaySettings::resolve(rig, params);
        let dt_min = params.dt_min.unwrap_or_else(|| delays.default_dt_min(rig));
        Controller {
            pid: Pid::new(params),
            selector: Selector::new(set, dt_min),
            delay: DelayController::new(rig, delays),
            rig: rig.clone(),
            dt_v: params.dt_v,
            last_table: f64::NEG_INFINITY,
        }
    }

    /// Offer measured pump flows [m³/s]: every dT_v (when the settings have one) the
    /// velocity table is recomputed from them; otherwise the table stays static.
    /// Returns true if the table was recomputed.
    pub fn offer_pump_flows(&mut self, t: f64, flows: &[f64]) -> bool {
        match self.dt_v {
            Some(dt_v) if t - self.last_table >= dt_v - 1e-9 => {
                self.selector.set_table(VelocitySet::with_pump_flows(&self.rig, flows));
                self.last_table = t;
                true
            }
            _ => false,
        }
    }

    /// One tick at time `t` with reference `x_ref` and measured position `x`.
    pub fn step(&mut self, t: f64, x_ref: f64, x: f64) -> ControllerOutput {
        let e = x_ref - x;
        let u1 = self.pid.step(e);
        let index = self.selector.select(t, u1);
        let entry = &self.selector.set.entries[index];
        let commands = self.delay.step(t, &entry.valve_commands());
        ControllerOutput {
            x_ref,
            e,
            u1,
            index,
            v_sel: entry.velocity,
            chamber_mode: entry.chamber_mode,
            pumps: entry.pumps,
            commands,
        }
    }

    /// Open-loop use: request a velocity-set entry directly (through the delay
    /// controller, so interlocks hold).
    pub fn step_index(&mut self, t: f64, index: usize) -> [bool; 11] {
        let entry = &self.selector.set.entries[index];
        self.delay.step(t, &entry.valve_commands())
    }
}
