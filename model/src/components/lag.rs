//! Second-order lag of a commanded quantity (servo spool, pump displacement, motor
//! speed; MODEL.md §8):
//!
//! ```text
//! s̈ = ω²·(c − s) − 2ζω·ṡ
//! ```
//!
//! with command `c`, natural frequency ω and damping ratio ζ. As a first-order system
//! in `(s, ṡ)`: `d/dt s = ṡ`, `d/dt ṡ = ω²(c − s) − 2ζω·ṡ`, with `∂s̈/∂s = −ω²`,
//! `∂s̈/∂ṡ = −2ζω` (linear: the Jacobian is exact and constant).
//!
//! Step response from rest (`s(0) = ṡ(0) = 0`, command 1) ([`step_response`]):
//! - ζ < 1: `s = 1 − e^(−ζωt)·(cos ω_d t + ζω/ω_d·sin ω_d t)`, `ω_d = ω·sqrt(1 − ζ²)`;
//! - ζ = 1: `s = 1 − e^(−ωt)·(1 + ωt)`;
//! - ζ > 1: `s = 1 − (r₂e^(r₁t) − r₁e^(r₂t))/(r₂ − r₁)`, `r₁,₂ = −ζω ± ω·sqrt(ζ² − 1)`.

/// The rates of a lag's state `(s, ṡ)` and the partials of s̈.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LagRate {
    /// ds/dt = ṡ.
    pub ds_dt: f64,
    /// dṡ/dt = s̈.
    pub dsdot_dt: f64,
    /// ∂s̈/∂s = −ω².
    pub d_ds: f64,
    /// ∂s̈/∂ṡ = −2ζω.
    pub d_dsdot: f64,
}

/// The lag's rates at state `(s, s_dot)` with command `c`.
#[inline]
pub fn rate(omega: f64, zeta: f64, c: f64, s: f64, s_dot: f64) -> LagRate {
    let w2 = omega * omega;
    LagRate {
        ds_dt: s_dot,
        dsdot_dt: w2 * (c - s) - 2.0 * zeta * omega * s_dot,
        d_ds: -w2,
        d_dsdot: -2.0 * zeta * omega,
    }
}

/// Unit step response from rest at time `t` (the closed forms of the module doc).
pub fn step_response(omega: f64, zeta: f64, t: f64) -> f64 {
    if t <= 0.0 {
        return 0.0;
    }
    if (zeta - 1.0).abs() < 1e-12 {
        return 1.0 - (-omega * t).exp() * (1.0 + omega * t);
    }
    if zeta < 1.0 {
        let wd = omega * (1.0 - zeta * zeta).sqrt();
        return 1.0 - (-zeta * omega * t).exp() * ((wd * t).cos() + zeta * omega / wd * (wd * t).sin());
    }
    let r = omega * (zeta * zeta - 1.0).sqrt();
    let (r1, r2) = (-zeta * omega + r, -zeta * omega - r);
    1.0 - (r2 * (r1 * t).exp() - r1 * (r2 * t).exp()) / (r2 - r1)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// RK4 on the lag's rates from rest, unit command: s at `t_end` and the largest
    /// deviation from the closed form on the way.
    pub(crate) fn integrate(omega: f64, zeta: f64, t_end: f64, h: f64) -> f64 {
        let (mut s, mut sd) = (0.0f64, 0.0f64);
        let f = |s: f64, sd: f64| {
            let r = rate(omega, zeta, 1.0, s, sd);
            (r.ds_dt, r.dsdot_dt)
        };
        let n = (t_end / h).round() as usize;
        let mut worst: f64 = 0.0;
        for k in 1..=n {
            let k1 = f(s, sd);
            let k2 = f(s + h / 2.0 * k1.0, sd + h / 2.0 * k1.1);
            let k3 = f(s + h / 2.0 * k2.0, sd + h / 2.0 * k2.1);
            let k4 = f(s + h * k3.0, sd + h * k3.1);
            s += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            sd += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            worst = worst.max((s - step_response(omega, zeta, k as f64 * h)).abs());
        }
        worst
    }

    #[test]
    fn the_closed_forms_are_continuous_across_critical_damping() {
        for t in [1e-4, 1e-3, 5e-3] {
            let a = step_response(500.0, 1.0 - 1e-7, t);
            let b = step_response(500.0, 1.0, t);
            let c = step_response(500.0, 1.0 + 1e-7, t);
            assert!((a - b).abs() < 1e-5 && (c - b).abs() < 1e-5, "t = {t}: {a} {b} {c}");
        }
    }

    #[test]
    fn the_rates_reproduce_the_step_response_for_all_three_dampings() {
        for zeta in [0.4, 0.9, 1.0, 1.6] {
            assert!(integrate(600.0, zeta, 0.03, 1e-6) < 1e-9, "ζ = {zeta}");
        }
    }
}
