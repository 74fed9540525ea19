//! Fixed-displacement pump on a variable-speed motor (EHA, MODEL.md §8).
//!
//! The shaft speed `n` [rev/s] follows the speed command through the second-order
//! lag of [`super::lag`]; the command is limited to `|n_cmd| ≤ n_max` ([`limit`]).
//! The pump's ports 1 and 2 connect the two cylinder lines; for `n > 0` it moves
//! fluid from port 2 into port 1. With a laminar leakage `k_l` between the ports:
//!
//! ```text
//! q_th   = D·n                      (displacement flow, 2 → 1)
//! q_leak = k_l·(p_1 − p_2)          (1 → 2)
//! q      = q_th − q_leak            (delivered into port 1)
//! ```
//!
//! Power: the displacement power `q_th·(p_1 − p_2)` is the input (negative when the
//! load drives the pump as a motor), `k_l·(p_1 − p_2)²` is dissipated in the pump.

use super::Flow;
use crate::rig::MotorPumpParams;

/// The speed command after the speed limit.
#[inline]
pub fn limit(p: &MotorPumpParams, n_cmd: f64) -> f64 {
    n_cmd.clamp(-p.speed_limit, p.speed_limit)
}

/// `(q_th, q_leak)` at speed `n` and port pressures `p1`, `p2`.
#[inline]
pub fn flows(p: &MotorPumpParams, n: f64, p1: f64, p2: f64) -> (f64, f64) {
    (p.displacement * n, p.leakage * (p1 - p2))
}

/// The pump as a network element a = port 1, b = port 2, oriented a → b (so `q` is
/// minus the delivery into port 1); also returns `∂q/∂n`.
#[inline]
pub fn flow(p: &MotorPumpParams, n: f64, p1: f64, p2: f64) -> (Flow, f64) {
    let (th, leak) = flows(p, n, p1, p2);
    (Flow { q: leak - th, dq_dpa: p.leakage, dq_dpb: -p.leakage }, -p.displacement)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::components::lag;
    use crate::rig::reference::eha;

    #[test]
    fn delivered_flow_is_d_n_minus_the_leakage_and_the_speed_is_limited() {
        let p = eha().pump;
        // 1000 rpm against 80 bar: 6.15 cm³/rev · 16.67 rev/s − 13.44e-13 · 80e5.
        let n = 1000.0 / 60.0;
        let (f, dn) = flow(&p, n, 90e5, 10e5);
        let expect = 6.15e-6 * n - 13.44e-13 * 80e5;
        assert!((-f.q - expect).abs() < 1e-18, "{} vs {expect}", -f.q);
        assert_eq!(dn, -6.15e-6);
        assert_eq!(limit(&p, 4000.0 / 60.0), 50.0);
        assert_eq!(limit(&p, -4000.0 / 60.0), -50.0);
        assert_eq!(limit(&p, 10.0), 10.0);
    }

    #[test]
    fn the_motor_speed_step_response_is_the_second_order_formula() {
        let p = eha().pump;
        assert!(lag::tests::integrate(p.omega, p.zeta, 0.05, 1e-6) < 1e-9);
        // Textbook overshoot of ζ = 0.9.
        let wd = p.omega * (1.0 - p.zeta * p.zeta).sqrt();
        let peak = lag::step_response(p.omega, p.zeta, std::f64::consts::PI / wd);
        assert!((peak - 1.0 - (-std::f64::consts::PI * 0.9 / 0.19f64.sqrt()).exp()).abs() < 1e-12);
    }
}
