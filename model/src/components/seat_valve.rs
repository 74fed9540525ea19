//! On/off seat valve (MODEL.md §2), normally closed (LCU) or normally open (pump
//! valves).
//!
//! - A command edge takes effect after a pure delay: `t_SOD` when energised,
//!   `t_SCD` when de-energised (solenoid build-up / decay). A newer edge supersedes
//!   pending edges that would take effect after it.
//! - The closing element then moves as a second-order system toward its end,
//!   `ẍ_v + 2ζω·ẋ_v + ω²·(x_v − x_target) = 0` with `ω = ω_on` for the energise motion
//!   and `ω_off` for the de-energise motion; the position is held in [0, x_vmax] (an
//!   element that reaches an end stops there).
//! - The motion between edges is solved **analytically** from the state at the last
//!   edge, so the valve adds no state to the stiff solver and its timing is exact.
//! - Opening: NC valve `x_v`, NO valve `x_vmax − x_v`; area `A_v = π·d·opening·f`;
//!   flow `q = c_d·A_v·sqrt(2|Δp|/ρ)·sgn(Δp)` with `c_d12` for flow 1→2, `c_d21` for 2→1.
//! - Optionally (a virtual rig only) a backlash between the opening stroke and the
//!   stroke that sets the area ([`super::valve_hysteresis`], [`SeatValve::set_hysteresis`]).

use super::orifice::signed_sqrt;
use super::valve_hysteresis::Play;
use super::Flow;
use crate::rig::SeatValveParams;

/// Number of time constants after which a motion is taken as finished (snapped to
/// its end exactly; avoids subnormal numbers in the decaying exponentials).
const SETTLE_TIME_CONSTANTS: f64 = 40.0;

/// One analytic motion segment of the closing element.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    t0: f64,
    x0: f64,
    v0: f64,
    target: f64,
    omega: f64,
    zeta: f64,
    /// Time after which the element rests at `target`.
    t_settled: f64,
    /// First time the trajectory would leave [0, x_vmax] (a stop), if any.
    t_hit: Option<f64>,
}

impl Segment {
    fn at_rest(t0: f64, x: f64) -> Segment {
        Segment { t0, x0: x, v0: 0.0, target: x, omega: 1.0, zeta: 1.0, t_settled: t0, t_hit: None }
    }

    /// Position and velocity at time t (no stop handling).
    fn eval(&self, t: f64) -> (f64, f64) {
        let tau = t - self.t0;
        if tau >= self.t_settled - self.t0 {
            return (self.target, 0.0);
        }
        if tau <= 0.0 {
            return (self.x0, self.v0);
        }
        let (w, z) = (self.omega, self.zeta);
        let e0 = self.x0 - self.target;
        let v0 = self.v0;
        let (e, de) = if (z - 1.0).abs() < 1e-9 {
            let b = v0 + w * e0;
            let ex = (-w * tau).exp();
            ((e0 + b * tau) * ex, (b - w * (e0 + b * tau)) * ex)
        } else if z < 1.0 {
            let wd = w * (1.0 - z * z).sqrt();
            let a = e0;
            let b = (v0 + z * w * e0) / wd;
            let ex = (-z * w * tau).exp();
            let (s, c) = (wd * tau).sin_cos();
            (ex * (a * c + b * s), ex * ((-z * w * a + wd * b) * c + (-z * w * b - wd * a) * s))
        } else {
            let r = (z * z - 1.0).sqrt();
            let r1 = -w * (z - r);
            let r2 = -w * (z + r);
            let c1 = (v0 - r2 * e0) / (r1 - r2);
            let c2 = e0 - c1;
            let (x1, x2) = ((r1 * tau).exp(), (r2 * tau).exp());
            (c1 * x1 + c2 * x2, c1 * r1 * x1 + c2 * r2 * x2)
        };
        (self.target + e, de)
    }
}

/// The actuator state of one seat valve: commanded state, pending delayed edges and
/// the current analytic motion segment.
#[derive(Debug, Clone, PartialEq)]
pub struct SeatValve {
    /// Parameters.
    pub params: SeatValveParams,
    commanded: bool,
    /// Pending edges (time they take effect, energised?), sorted by time.
    pending: Vec<(f64, bool)>,
    seg: Segment,
    energised: bool,
    /// Area hysteresis (virtual rig only); `None` = the area follows the stroke.
    play: Option<Play>,
}

impl SeatValve {
    /// A de-energised valve at rest (NC: closed; NO: open).
    pub fn new(params: SeatValveParams) -> SeatValve {
        SeatValve {
            params,
            commanded: false,
            pending: Vec::with_capacity(4),
            seg: Segment::at_rest(0.0, 0.0),
            energised: false,
            play: None,
        }
    }

    /// A valve at rest in the given solenoid state at time t (initial conditions).
    pub fn at_rest(params: SeatValveParams, energised: bool, t: f64) -> SeatValve {
        let x = if energised { params.x_vmax } else { 0.0 };
        SeatValve {
            params,
            commanded: energised,
            pending: Vec::with_capacity(4),
            seg: Segment::at_rest(t, x),
            energised,
            play: None,
        }
    }

    /// Give the valve a backlash of width `b` [m] between its opening stroke and the
    /// stroke that sets the flow area ([`super::valve_hysteresis`]), starting from its
    /// position now; `b = 0` removes it.
    ///
    /// # Panics
    /// When `b` is not in [0, x_vmax) (the rig reader rejects such a width).
    pub fn set_hysteresis(&mut self, b: f64) {
        assert!((0.0..self.params.x_vmax).contains(&b), "backlash {b} m outside [0, x_vmax)");
        self.play = (b > 0.0).then(|| Play::new(b, self.params.x_vmax, self.stroke_opening(self.seg.t0).0));
    }

    /// Opening stroke u [m] (NC: x_v, NO: x_vmax − x_v) and du/dt at time t.
    #[inline]
    fn stroke_opening(&self, t: f64) -> (f64, f64) {
        let (x, v) = self.position_velocity(t);
        if self.params.normally_open {
            (self.params.x_vmax - x, -v)
        } else {
            (x, v)
        }
    }

    /// The last command received (1 = energised).
    pub fn commanded(&self) -> bool {
        self.commanded
    }

    /// Command the solenoid at time t. The edge takes effect after its delay.
    pub fn command(&mut self, t: f64, energise: bool) {
        if energise == self.commanded {
            return;
        }
        self.commanded = energise;
        let delay = if energise { self.params.t_sod } else { self.params.t_scd };
        let t_eff = t + delay;
        self.pending.retain(|&(te, _)| te < t_eff);
        self.pending.push((t_eff, energise));
    }

    /// Earliest time after `t` at which the valve's motion changes non-smoothly
    /// (a delayed edge takes effect or the element hits an end).
    pub fn next_breakpoint(&self, t: f64) -> Option<f64> {
        let edge = self.pending.iter().map(|p| p.0).find(|&te| te > t);
        let hit = self.seg.t_hit.filter(|&th| th > t);
        match (edge, hit) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Apply every edge and end contact due at or before `t`. Call with the solver at
    /// `t` exactly equal to a breakpoint (or later, when nothing is due in between).
    pub fn advance_to(&mut self, t: f64) {
        loop {
            let edge = self.pending.first().copied().filter(|p| p.0 <= t);
            let hit = self.seg.t_hit.filter(|&th| th <= t);
            match (edge, hit) {
                (Some((te, en)), h) if h.is_none_or(|th| te <= th) => {
                    self.pending.remove(0);
                    self.start_motion(te, en);
                }
                (_, Some(th)) => {
                    // Element reached an end: rest there, then move on toward target.
                    let (x, _) = self.seg.eval(th);
                    let x_end = x.clamp(0.0, self.params.x_vmax);
                    let en = self.energised;
                    self.seg = Segment::at_rest(th, x_end);
                    self.start_motion_from(th, x_end, 0.0, en);
                }
                _ => break,
            }
        }
        // The play's memory follows the accepted trajectory (idempotent at a given t).
        if self.play.is_some() {
            let (u, _) = self.stroke_opening(t);
            if let Some(p) = &mut self.play {
                p.commit(u);
            }
        }
    }

    fn start_motion(&mut self, t: f64, energise: bool) {
        let (x, v) = self.position_velocity(t);
        self.start_motion_from(t, x, v, energise);
    }

    fn start_motion_from(&mut self, t: f64, x: f64, v: f64, energise: bool) {
        self.energised = energise;
        let p = &self.params;
        let target = if energise { p.x_vmax } else { 0.0 };
        let omega = if energise { p.omega_on } else { p.omega_off };
        if x == target && v == 0.0 {
            self.seg = Segment::at_rest(t, x);
            return;
        }
        // Slowest decay rate of the motion: ζω, or ω(ζ − sqrt(ζ² − 1)) when overdamped.
        let decay = if p.zeta > 1.0 { omega * (p.zeta - (p.zeta * p.zeta - 1.0).sqrt()) } else { omega * p.zeta };
        let t_settled = t + SETTLE_TIME_CONSTANTS / decay;
        let mut seg = Segment { t0: t, x0: x, v0: v, target, omega, zeta: p.zeta, t_settled, t_hit: None };
        seg.t_hit = first_exit(&seg, p.x_vmax);
        self.seg = seg;
    }

    /// Closing-element position and velocity at time t (t within the current segment).
    #[inline]
    pub fn position_velocity(&self, t: f64) -> (f64, f64) {
        let (x, v) = self.seg.eval(t);
        (x.clamp(0.0, self.params.x_vmax), v)
    }

    /// Opening fraction in [0, 1] and its time derivative.
    #[inline]
    pub fn opening(&self, t: f64) -> (f64, f64) {
        if let Some(p) = &self.play {
            let (u, du) = self.stroke_opening(t);
            let (s, ds) = p.area_stroke(u);
            let xm = self.params.x_vmax;
            return (s / xm, ds * du / xm);
        }
        let (x, v) = self.position_velocity(t);
        let xm = self.params.x_vmax;
        if self.params.normally_open {
            (1.0 - x / xm, -v / xm)
        } else {
            (x / xm, v / xm)
        }
    }

    /// Flow port 1 → port 2 at time t, with `∂q/∂t` from the element's motion.
    #[inline]
    pub fn flow(&self, t: f64, p1: f64, p2: f64, density: f64, p_tr: f64) -> (Flow, f64) {
        let (frac, dfrac) = self.opening(t);
        if frac <= 0.0 && dfrac <= 0.0 {
            return (Flow::default(), 0.0);
        }
        let dp = p1 - p2;
        let p = &self.params;
        let cd = if dp >= 0.0 { p.c_d12 } else { p.c_d21 };
        let k = cd * p.max_area() * (2.0 / density).sqrt();
        let (r, dr) = signed_sqrt(dp, p_tr);
        let kf = k * frac;
        (Flow { q: kf * r, dq_dpa: kf * dr, dq_dpb: -kf * dr }, k * dfrac * r)
    }
}

/// First time a segment's trajectory leaves [0, x_max], if it does before settling.
fn first_exit(seg: &Segment, x_max: f64) -> Option<f64> {
    let outside = |t: f64| {
        let (x, _) = seg.eval(t);
        x < 0.0 || x > x_max
    };
    let horizon = seg.t_settled;
    let n = 400;
    let dt = (horizon - seg.t0) / n as f64;
    let mut prev = seg.t0;
    for i in 1..=n {
        let t = seg.t0 + dt * i as f64;
        if outside(t) {
            let (mut lo, mut hi) = (prev, t);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if outside(mid) {
                    hi = mid
                } else {
                    lo = mid
                }
            }
            return Some(lo.max(seg.t0 + 1e-12));
        }
        prev = t;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::reference::{lcu_valve, pump_valve};

    /// Time at which the opening first reaches `level` after t0, by fine scanning.
    fn crossing(v: &mut SeatValve, t0: f64, level: f64, rising: bool) -> f64 {
        let dt = 1e-7;
        let mut t = t0;
        loop {
            v.advance_to(t);
            let (o, _) = v.opening(t);
            if (rising && o >= level) || (!rising && o <= level) {
                return t;
            }
            t += dt;
            assert!(t < t0 + 1.0, "no crossing");
        }
    }

    #[test]
    fn critically_damped_rise_matches_analytic_10_90_time() {
        // (1 + ωt)·e^(−ωt) = 0.9 → ωt = 0.531812; = 0.1 → ωt = 3.889720
        let p = lcu_valve();
        let mut v = SeatValve::new(p);
        v.command(0.0, true);
        let t10 = crossing(&mut v, 0.0, 0.1, true);
        let t90 = crossing(&mut v, t10, 0.9, true);
        assert!((t10 - (p.t_sod + 0.531812 / p.omega_on)).abs() < 2e-7, "t10 {t10}");
        assert!((t90 - t10 - (3.889720 - 0.531812) / p.omega_on).abs() < 2e-7);
    }

    #[test]
    fn normally_open_valve_closes_when_energised() {
        let p = pump_valve();
        let mut v = SeatValve::new(p);
        assert_eq!(v.opening(0.0).0, 1.0);
        v.command(0.0, true);
        let t90 = crossing(&mut v, 0.0, 0.1, false);
        assert!(t90 > p.t_sod);
        v.advance_to(1.0);
        assert_eq!(v.opening(1.0).0, 0.0);
    }

    #[test]
    fn underdamped_element_stops_at_its_end() {
        let mut p = lcu_valve();
        p.zeta = 0.3;
        let mut v = SeatValve::new(p);
        v.command(0.0, true);
        let mut t = 0.0;
        let mut max: f64 = 0.0;
        while t < 0.05 {
            v.advance_to(t);
            max = max.max(v.position_velocity(t).0);
            t += 1e-5;
        }
        assert!(max <= p.x_vmax);
        v.advance_to(0.05);
        assert_eq!(v.position_velocity(0.05), (p.x_vmax, 0.0));
    }

    #[test]
    fn newer_edge_supersedes_a_later_pending_one() {
        // Energise (10 ms delay) then de-energise 0.5 ms later (9 ms delay): the
        // de-energise would take effect first; the energise edge must not win after it.
        let mut v = SeatValve::new(lcu_valve());
        v.command(0.0, true);
        v.command(0.0005, false);
        v.advance_to(0.1);
        assert_eq!(v.opening(0.1).0, 0.0);
    }
}
