//! A transmitter's first-order response (MODEL.md §6: the pressure transmitters'
//! 1–1.5 ms response times).
//!
//! `τ·ds/dt = u − s`, solved exactly for an input `u` linear between two points
//! (first-order hold) `h` apart:
//!
//! `s₁ = a·s₀ + u₁ − a·u₀ − (τ/h)(1 − a)(u₁ − u₀)`, `a = exp(−h/τ)`.
//!
//! Holding the input constant over the step instead would make the output lead a
//! ramp (by a full step when h = τ); followed at a simulation's own steps, the
//! linear-input solution is exact wherever the input is smooth.

/// The lag's state: the last point's time, input and output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstOrderLag {
    /// Time constant τ [s]; 0 passes the input through.
    pub tau: f64,
    last: Option<(f64, f64, f64)>,
}

impl FirstOrderLag {
    /// A lag with time constant `tau` that starts at its first input.
    pub fn new(tau: f64) -> FirstOrderLag {
        FirstOrderLag { tau, last: None }
    }

    /// Whether the output lags the input at all (τ > 0).
    pub fn lags(&self) -> bool {
        self.tau > 0.0
    }

    /// The output at time `t` for the input `u` then, the input taken as linear since
    /// the previous point. The first point starts the lag at its input; a point not
    /// after the previous one returns the previous output.
    pub fn follow(&mut self, u: f64, t: f64) -> f64 {
        let s = match self.last {
            Some((t0, u0, s0)) if self.lags() && t > t0 => Self::step(self.tau, t - t0, u0, s0, u),
            Some((t0, _, s0)) if self.lags() && t <= t0 => s0,
            _ => u,
        };
        self.last = Some((t, u, s));
        s
    }

    /// As [`FirstOrderLag::follow`] at exactly `h` seconds after the previous point
    /// (for a fixed-step caller, whose times would otherwise carry rounding); the
    /// first point starts the lag at `u`.
    pub fn follow_after(&mut self, u: f64, h: f64) -> f64 {
        let (t, s) = match self.last {
            Some((t0, u0, s0)) if self.lags() && h > 0.0 => (t0 + h, Self::step(self.tau, h, u0, s0, u)),
            Some((t0, _, s0)) if self.lags() => (t0, s0),
            Some((t0, _, _)) => (t0 + h, u),
            None => (0.0, u),
        };
        self.last = Some((t, u, s));
        s
    }

    /// One step of `h` seconds from output `s0` at input `u0` to input `u1`.
    fn step(tau: f64, h: f64, u0: f64, s0: f64, u1: f64) -> f64 {
        let a = (-h / tau).exp();
        a * s0 + u1 - a * u0 - tau / h * (1.0 - a) * (u1 - u0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_is_followed_one_time_constant_late_after_the_transient() {
        // Continuous first-order lag of u = r·t from s(0) = 0: r·(t − τ + τ·e^{−t/τ}).
        let (tau, r, h) = (1e-3, 1e8, 1e-3);
        let mut lag = FirstOrderLag::new(tau);
        let mut s = 0.0;
        for k in 0..=10 {
            let t = k as f64 * h;
            s = lag.follow(r * t, t);
            let want = r * (t - tau + tau * (-t / tau).exp());
            assert!((s - want).abs() < 1e-9 * r * h, "t {t}: {s} vs {want}");
        }
        assert!((s - r * (10.0 * h - tau)).abs() < 1e-3 * r * h);
    }

    #[test]
    fn a_held_step_decays_as_the_exponential() {
        let tau = 2e-3;
        let mut lag = FirstOrderLag::new(tau);
        lag.follow(1.0, 0.0);
        lag.follow(0.0, 0.0); // the same instant: no time has passed
        let s = lag.follow(0.0, 1e-9);
        assert!((s - 1.0).abs() < 1e-5, "{s}");
        // Input 0 from here on (the input was 0 at the last point): pure decay.
        let s = lag.follow(0.0, 1e-9 + tau);
        assert!((s - (-1.0f64).exp()).abs() < 1e-5, "{s}");
    }

    #[test]
    fn fixed_steps_and_times_give_the_same_output() {
        let (mut by_time, mut by_step) = (FirstOrderLag::new(1e-3), FirstOrderLag::new(1e-3));
        let u = |k: usize| (k as f64 * 0.37).sin();
        by_time.follow(u(0), 0.0);
        by_step.follow_after(u(0), 0.0);
        for k in 1..50 {
            let a = by_time.follow(u(k), k as f64 * 2e-4);
            let b = by_step.follow_after(u(k), 2e-4);
            assert!((a - b).abs() < 1e-12, "{k}: {a} vs {b}");
        }
    }

    #[test]
    fn no_time_constant_passes_the_input_through() {
        let mut lag = FirstOrderLag::new(0.0);
        assert_eq!(lag.follow(3.0, 0.0), 3.0);
        assert_eq!(lag.follow(5.0, 1e-3), 5.0);
    }
}
