//! Delay controller (MODEL.md §4): synchronises valves whose switching times differ.
//!
//! Edges are named after the valve's own flow path: **opening** = the valve starts to
//! pass flow (LCU valve energised, pump valve *de*-energised = pump to tank),
//! **closing** = it stops passing flow. Each unit (LCU, pump valves) delays its
//! opening and closing edges by its settings. Two rules hold whatever the settings:
//!
//! - (a) short circuit: `V_Pj` and `V_Rj` of one chamber are never commanded open in
//!   the same tick, and an opening edge waits until its partner's closing edge has
//!   had `t_SCD + t_SCR − t_SOD` to complete (partner's de-energise delay and motion
//!   against our energise delay);
//! - (b) no dead-heading: the default LCU closing delay is
//!   `(t_SCD + t_SCR)_pump − (t_SCD + t_SCR)_LCU` (≈ 27 ms on the bench), so at a stop
//!   the LCU closes only after the slow pump valves have diverted the flow to tank.
//!
//! Defaults when a setting is `None`: LCU opening `max(0, t_SCD + t_SCR − t_SOD)` of the
//! LCU valves (3 ms), LCU closing as (b), pump valves 0 on both edges (for the
//! normally-open pump valves the source's formula is negative, −27 ms: its magnitude
//! is the LCU closing hold of (b)). Default `dT_min` = `t_SCD + t_SCR` plus the
//! unit's largest delay, of the slower unit.

use crate::rig::{Chamber, ControllerParams, Rig, Valve};

const EPS: f64 = 1e-9;

/// Resolved per-unit edge delays [s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DelaySettings {
    /// LCU opening-edge delay.
    pub lcu_opening: f64,
    /// LCU closing-edge delay.
    pub lcu_closing: f64,
    /// Pump-valve opening-edge delay (valve opens = pump to tank).
    pub pump_opening: f64,
    /// Pump-valve closing-edge delay (valve closes = pump to system).
    pub pump_closing: f64,
}

fn max_over(rig: &Rig, valves: &[Valve], f: impl Fn(&crate::rig::SeatValveParams) -> f64) -> f64 {
    valves.iter().map(|v| f(rig.valve(*v))).fold(f64::NEG_INFINITY, f64::max)
}

fn min_over(rig: &Rig, valves: &[Valve], f: impl Fn(&crate::rig::SeatValveParams) -> f64) -> f64 {
    valves.iter().map(|v| f(rig.valve(*v))).fold(f64::INFINITY, f64::min)
}

impl DelaySettings {
    /// Apply MODEL.md §4 defaults to the settings that are `None`.
    pub fn resolve(rig: &Rig, p: &ControllerParams) -> DelaySettings {
        let close_time = |v: &crate::rig::SeatValveParams| v.t_scd + v.t_scr;
        let lcu_open_default = max_over(rig, &Valve::LCU, |v| v.t_scd + v.t_scr - v.t_sod).max(0.0);
        let lcu_close_default =
            (max_over(rig, &Valve::PUMP, close_time) - min_over(rig, &Valve::LCU, close_time)).max(0.0);
        DelaySettings {
            lcu_opening: p.lcu_delay.opening.unwrap_or(lcu_open_default),
            lcu_closing: p.lcu_delay.closing.unwrap_or(lcu_close_default),
            pump_opening: p.pump_delay.opening.unwrap_or(0.0),
            pump_closing: p.pump_delay.closing.unwrap_or(0.0),
        }
    }

    /// Default dT_min: switching time plus delay of the slower unit.
    pub fn default_dt_min(&self, rig: &Rig) -> f64 {
        let close_time = |v: &crate::rig::SeatValveParams| v.t_scd + v.t_scr;
        let lcu = max_over(rig, &Valve::LCU, close_time) + self.lcu_opening.max(self.lcu_closing);
        let pump = max_over(rig, &Valve::PUMP, close_time) + self.pump_opening.max(self.pump_closing);
        lcu.max(pump)
    }
}

/// Per-valve edge scheduling with the chamber interlock.
#[derive(Debug, Clone, PartialEq)]
pub struct DelayController {
    /// Resolved settings.
    pub settings: DelaySettings,
    out: [bool; 11],
    desired: [bool; 11],
    due: [Option<f64>; 11],
    last_closed: [f64; 11],
    /// Minimum time from the partner's closing command to this valve's opening command.
    guard: [f64; 11],
}

impl DelayController {
    /// All valves de-energised.
    pub fn new(rig: &Rig, settings: DelaySettings) -> DelayController {
        let mut guard = [0.0; 11];
        for v in Valve::LCU {
            let (ch, supply) = v.lcu_chamber().expect("LCU valve");
            let partner = if supply { Valve::ret(ch) } else { Valve::supply(ch) };
            let pp = rig.valve(partner);
            guard[v.index()] = (pp.t_scd + pp.t_scr - rig.valve(v).t_sod).max(0.0);
        }
        DelayController {
            settings,
            out: [false; 11],
            desired: [false; 11],
            due: [None; 11],
            last_closed: [f64::NEG_INFINITY; 11],
            guard,
        }
    }

    /// Commands currently output.
    pub fn output(&self) -> [bool; 11] {
        self.out
    }

    fn delay(&self, v: Valve, energise: bool) -> f64 {
        let s = &self.settings;
        if v.is_pump_valve() {
            // Energising a normally-open valve closes its flow path.
            if energise {
                s.pump_closing
            } else {
                s.pump_opening
            }
        } else if energise {
            s.lcu_opening
        } else {
            s.lcu_closing
        }
    }

    fn partner(v: Valve) -> Option<Valve> {
        v.lcu_chamber().map(|(ch, supply): (Chamber, bool)| if supply { Valve::ret(ch) } else { Valve::supply(ch) })
    }

    /// One tick: desired valve states in, commands out.
    pub fn step(&mut self, t: f64, desired: &[bool; 11]) -> [bool; 11] {
        for v in Valve::ALL {
            let i = v.index();
            if desired[i] != self.desired[i] {
                self.desired[i] = desired[i];
                self.due[i] = if desired[i] != self.out[i] { Some(t + self.delay(v, desired[i])) } else { None };
            }
        }
        // Closing edges first, so a partner's opening in the same tick sees them.
        for pass_opening in [false, true] {
            for v in Valve::ALL {
                let i = v.index();
                let Some(due) = self.due[i] else { continue };
                if due > t + EPS {
                    continue;
                }
                let target = self.desired[i];
                let opening_lcu = target && !v.is_pump_valve();
                if opening_lcu != pass_opening {
                    continue;
                }
                if opening_lcu {
                    let p = Self::partner(v).expect("LCU partner").index();
                    if self.out[p] || t - self.last_closed[p] < self.guard[i] - EPS {
                        continue; // held by the short-circuit interlock
                    }
                }
                self.out[i] = target;
                self.due[i] = None;
                if !target {
                    self.last_closed[i] = t;
                }
            }
        }
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::reference::ufsc;
    use crate::rig::UnitDelays;

    #[test]
    fn defaults_match_model_md() {
        let rig = ufsc();
        let s = DelaySettings::resolve(&rig, &rig.controller);
        assert!((s.lcu_opening - 0.003).abs() < 1e-12);
        assert!((s.lcu_closing - 0.027).abs() < 1e-12);
        assert_eq!((s.pump_opening, s.pump_closing), (0.0, 0.0));
        assert!((s.default_dt_min(&rig) - 0.040).abs() < 1e-12);
    }

    #[test]
    fn interlock_holds_even_with_zero_delays() {
        let rig = ufsc();
        let mut p = rig.controller.clone();
        p.lcu_delay = UnitDelays { opening: Some(0.0), closing: Some(0.0) };
        let mut d = DelayController::new(&rig, DelaySettings::resolve(&rig, &p));
        let mut want = [false; 11];
        want[Valve::PA.index()] = true;
        d.step(0.0, &want);
        assert!(d.output()[Valve::PA.index()]);
        // Swap A from supply to return in one tick.
        want[Valve::PA.index()] = false;
        want[Valve::RA.index()] = true;
        let out = d.step(0.001, &want);
        assert!(!out[Valve::PA.index()]);
        assert!(!out[Valve::RA.index()], "return valve must wait for the guard time");
        // Guard: t_SCD + t_SCR − t_SOD = 3 ms after the close command.
        assert!(!d.step(0.003, &want)[Valve::RA.index()]);
        assert!(d.step(0.004, &want)[Valve::RA.index()]);
    }
}
