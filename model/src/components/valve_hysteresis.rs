//! Valve-to-valve hysteresis of a seat valve's flow area (a virtual rig's effect,
//! `[imperfections.valve_hysteresis]`; the model's area follows the stroke,
//! [`super::seat_valve`]).
//!
//! A backlash (play operator) of width `b` between the closing element's opening
//! stroke `u` (NC valve: `x_v`; NO valve: `x_vmax − x_v`) and the stroke `h` that sets
//! the flow area, with memory:
//!
//! ```text
//! h ← clamp(h, u − b, u),  clamped to [0, x_vmax − b]     (the play operator P_b)
//! s = h·x_vmax/(x_vmax − b)                                 (area stroke)
//! A_v = π·d·s·f
//! ```
//!
//! So on opening from closed the area follows `s = (u − b)·k` (the flow starts only
//! once the element has lifted by b), on closing from open `s = min(x_vmax, u·k)`
//! (it stops only at the seat), `k = x_vmax/(x_vmax − b)`: the area-vs-stroke curve
//! is a loop of width b, traversed counter-clockwise, and the flow starts later on
//! opening than it stops on closing.
//!
//! Why the rescaling by `k` (a departure from the plain play `max(h, u − b)` /
//! `min(h, u)` clamped to [0, x_vmax]): the plain operator would leave the fully open
//! valve at `x_vmax − b`, i.e. cut the full-lift area by b/x_vmax (up to 18 % for
//! 0.08 mm of 0.45 mm), which is not hysteresis but a smaller valve, and would show
//! up as a wrong discharge coefficient. With the rescaling the end positions (seated,
//! fully lifted) have exactly the model's areas and only the transitions differ.
//!
//! Memory: the valve's motion is analytic ([`super::seat_valve`]), so `h` is not a
//! solver state. It is committed at every accepted step (the solver's
//! `advance_valves` at the step's end, idempotent when called again at the same time);
//! inside a step the area is `P_b` applied to the committed `h` and the stroke at the
//! stage time, exact while the stroke is monotonic over the step (every critically
//! or over-damped motion from rest is).

/// The play operator's state for one valve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Play {
    /// Backlash width b [m], 0 < b < x_vmax.
    pub width: f64,
    /// Full stroke x_vmax [m].
    pub stroke: f64,
    /// Committed output h [m], in [0, x_vmax − b].
    pub held: f64,
}

impl Play {
    /// A valve at rest at opening stroke `u`, as if it got there by opening (or is
    /// seated): `h = max(u − b, 0)`.
    pub fn new(width: f64, stroke: f64, u: f64) -> Play {
        Play { width, stroke, held: (u - width).clamp(0.0, stroke - width) }
    }

    /// `h` for stroke `u` from the committed state, and ∂h/∂u (1 on a branch that
    /// tracks the stroke, 0 inside the play).
    #[inline]
    fn output(&self, u: f64) -> (f64, f64) {
        let top = self.stroke - self.width;
        if u - self.width > self.held {
            let h = (u - self.width).min(top);
            (h, if u - self.width < top { 1.0 } else { 0.0 })
        } else if u < self.held {
            let h = u.max(0.0);
            (h, if u > 0.0 { 1.0 } else { 0.0 })
        } else {
            (self.held, 0.0)
        }
    }

    /// Area stroke s [m] for opening stroke `u` and ∂s/∂u.
    #[inline]
    pub fn area_stroke(&self, u: f64) -> (f64, f64) {
        let k = self.stroke / (self.stroke - self.width);
        let (h, dh) = self.output(u);
        (h * k, dh * k)
    }

    /// Commit the stroke `u` reached at an accepted step.
    #[inline]
    pub fn commit(&mut self, u: f64) {
        self.held = self.output(u).0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::components::seat_valve::SeatValve;
    use crate::rig::reference::{lcu_valve, pump_valve};

    #[test]
    fn the_operator_traces_its_analytic_loop() {
        let (b, xm) = (0.08e-3, 0.45e-3);
        let k = xm / (xm - b);
        let mut p = Play::new(b, xm, 0.0);
        let n = 400;
        // Opening: s = max(0, u − b)·k.
        for i in 0..=n {
            let u = xm * i as f64 / n as f64;
            let (s, _) = p.area_stroke(u);
            p.commit(u);
            assert!((s - ((u - b).max(0.0) * k)).abs() < 1e-15, "opening u {u}: {s}");
        }
        assert!((p.area_stroke(xm).0 - xm).abs() < 1e-15, "full lift, full area");
        // Closing: s = min(x_vmax, u·k).
        for i in (0..=n).rev() {
            let u = xm * i as f64 / n as f64;
            let (s, _) = p.area_stroke(u);
            p.commit(u);
            assert!((s - (u * k).min(xm)).abs() < 1e-15, "closing u {u}: {s}");
        }
        // Reversal inside the loop: opened to u1, back by less than b: area held.
        let u1 = 0.3e-3;
        let mut p = Play::new(b, xm, 0.0);
        for i in 0..=100 {
            p.commit(u1 * i as f64 / 100.0);
        }
        let held = p.area_stroke(u1).0;
        assert!((p.area_stroke(u1 - 0.5 * b).0 - held).abs() < 1e-18);
        assert!((p.area_stroke(u1 - 1.5 * b).0 - (u1 - 1.5 * b) * k).abs() < 1e-15);
    }

    /// The seat valve with the play: on the way up the opening lags the stroke by b,
    /// on the way down it leads; the loop is the operator's.
    #[test]
    fn a_seat_valve_with_backlash_opens_late_and_closes_late() {
        for params in [lcu_valve(), pump_valve()] {
            let b = 0.1 * params.x_vmax;
            let xm = params.x_vmax;
            let k = xm / (xm - b);
            // Seated at rest (NC de-energised, NO energised), then opened and closed.
            let seated = params.normally_open;
            let mut v = SeatValve::at_rest(params, seated, 0.0);
            v.set_hysteresis(b);
            let u_of = |sv: &SeatValve, t: f64| {
                let x = sv.position_velocity(t).0;
                if params.normally_open {
                    xm - x
                } else {
                    x
                }
            };
            v.command(0.0, !seated);
            let mut t = 0.0;
            let dt = 2e-6;
            let mut late_open = None;
            while t < 0.25 {
                v.advance_to(t);
                let u = u_of(&v, t);
                let want = (u - b).max(0.0) * k / xm;
                assert!((v.opening(t).0 - want).abs() < 1e-9, "opening at {t}: {} vs {want}", v.opening(t).0);
                if late_open.is_none() && v.opening(t).0 > 0.0 {
                    late_open = Some(t);
                }
                t += dt;
            }
            let first_plain = {
                let mut p2 = SeatValve::at_rest(params, seated, 0.0);
                p2.command(0.0, !seated);
                let mut tt = 0.0;
                loop {
                    p2.advance_to(tt);
                    if p2.opening(tt).0 > 0.0 {
                        break tt;
                    }
                    tt += dt;
                }
            };
            assert!(late_open.unwrap() > first_plain, "flow starts later with the play");
            assert!((v.opening(t).0 - 1.0).abs() < 1e-12, "fully open: the model's area");
            v.command(t, seated);
            let t_close = t;
            while t < t_close + 0.4 {
                v.advance_to(t);
                let u = u_of(&v, t);
                let want = (u * k).min(xm) / xm;
                assert!((v.opening(t).0 - want).abs() < 1e-9, "closing at {t}: {} vs {want}", v.opening(t).0);
                t += dt;
            }
            assert!(v.opening(t).0 < 1e-12, "seated: {}", v.opening(t).0);
        }
    }
}
