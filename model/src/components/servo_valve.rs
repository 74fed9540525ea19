//! Servo valve (MODEL.md §8, MOOG 760 class): a critically centred 4/3 spool with
//! second-order dynamics, a turbulent orifice per metering edge, and an internal
//! leakage from supply to return.
//!
//! Spool: normalised position `x_s ∈ [−1, 1]` (±1 = full stroke) follows the command
//! `u ∈ [−1, 1]` through the second-order lag of [`super::lag`] (`ω`, `ζ`).
//!
//! Metering edges (critically centred: zero lap, every edge closed at `x_s = 0`):
//! `P→A` and `B→T` open for `x_s > 0`, `P→B` and `A→T` for `x_s < 0`, each an orifice
//! ([`super::orifice`]) of coefficient `k_e·o`, with the opening
//! `o = clamp(σ·x_s, 0, 1)` (σ = +1 for P→A, B→T; −1 for P→B, A→T):
//!
//! ```text
//! q_edge = k_e·o·sgn(Δp)·sqrt(|Δp|)    (regularised near Δp = 0)
//! k_e    = Q_r / sqrt(Δp_r / 2)
//! ```
//!
//! The rating `Q_r` at valve drop `Δp_r` is across both edges in series (P→A and
//! B→T), so each edge takes `Δp_r/2` (**assumption**, MODEL.md §8: 10 L/min at 70 bar).
//!
//! Internal leakage P → T, smooth in spool position (quadratic, so flat at the
//! centre), scaling with `sqrt(p_s − p_r)`:
//!
//! ```text
//! q_leak = k_L(x_s)·sgn(Δp)·sqrt(|Δp|),  k_L = (q_c + (q_f − q_c)·min(x_s², 1)) / sqrt(Δp_L)
//! ```
//!
//! with `q_c` the leakage at centre and `q_f` at full stroke, both at `Δp_L`
//! (1.8 and 0.8 L/min at 200 bar per valve).

use super::orifice::signed_sqrt;
use super::Flow;
use crate::rig::ServoValveParams;

/// Coefficient `k_e` of one fully open metering edge [m³/(s·Pa^0.5)].
#[inline]
pub fn edge_coefficient(p: &ServoValveParams) -> f64 {
    p.rated_flow / (0.5 * p.rated_drop).sqrt()
}

/// Opening of an edge that opens for `sign·x_s > 0` and its derivative with respect to `x_s`.
#[inline]
pub fn opening(sign: f64, x_s: f64) -> (f64, f64) {
    let o = sign * x_s;
    if o <= 0.0 {
        (0.0, 0.0)
    } else if o >= 1.0 {
        (1.0, 0.0)
    } else {
        (o, sign)
    }
}

/// Flow a → b through an edge of full-open coefficient `k_e` at spool `x_s`: the flow
/// with its pressure partials, and `∂q/∂x_s`.
#[inline]
pub fn edge_flow(k_e: f64, sign: f64, x_s: f64, pa: f64, pb: f64, p_tr: f64) -> (Flow, f64) {
    let (o, do_dx) = opening(sign, x_s);
    let (r, dr) = signed_sqrt(pa - pb, p_tr);
    (Flow { q: k_e * o * r, dq_dpa: k_e * o * dr, dq_dpb: -k_e * o * dr }, k_e * r * do_dx)
}

/// Leakage coefficient `k_L(x_s)` and its derivative with respect to `x_s`.
#[inline]
pub fn leakage_coefficient(p: &ServoValveParams, x_s: f64) -> (f64, f64) {
    let root = p.leakage_drop.sqrt();
    let span = (p.leakage_stroke - p.leakage_centre) / root;
    if x_s.abs() >= 1.0 {
        (p.leakage_stroke / root, 0.0)
    } else {
        (p.leakage_centre / root + span * x_s * x_s, 2.0 * span * x_s)
    }
}

/// Internal leakage supply (a) → return (b) at spool `x_s`, and `∂q/∂x_s`.
#[inline]
pub fn leakage(p: &ServoValveParams, x_s: f64, pa: f64, pb: f64, p_tr: f64) -> (Flow, f64) {
    let (k, dk) = leakage_coefficient(p, x_s);
    let (r, dr) = signed_sqrt(pa - pb, p_tr);
    (Flow { q: k * r, dq_dpa: k * dr, dq_dpb: -k * dr }, dk * r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::components::{lag, orifice};
    use crate::rig::reference::sha;

    #[test]
    fn steady_edge_flow_is_the_orifice_equation_at_fixed_spool_positions() {
        let p = sha().servo;
        let k_e = edge_coefficient(&p);
        // Rating: both edges in series at 70 bar, full stroke: 10 L/min through each.
        let (q, _) = edge_flow(k_e, 1.0, 1.0, 35e5, 0.0, 2000.0);
        assert!((q.q - 10.0 / 60000.0).abs() < 1e-12, "{}", q.q);
        for &x in &[0.1, 0.25, 0.5, 0.8, 1.0, 1.3] {
            for &(pa, pb) in &[(150e5, 80e5), (30e5, 10e5), (10e5, 40e5)] {
                let o = f64::min(x, 1.0);
                // Orifice equation with the area fraction o: q = o·Q_r·sqrt(Δp/(Δp_r/2)).
                let dp: f64 = pa - pb;
                let expect = o * p.rated_flow * dp.signum() * (dp.abs() / 35e5).sqrt();
                let (qa, _) = edge_flow(k_e, 1.0, x, pa, pb, 2000.0);
                let (qb, _) = edge_flow(k_e, -1.0, -x, pa, pb, 2000.0);
                assert!((qa.q - expect).abs() <= 1e-12 * expect.abs(), "x = {x}");
                assert_eq!(qa.q, qb.q);
                assert_eq!(qa, orifice::flow(k_e * o, pa, pb, 2000.0));
                // The edges of the other side are closed.
                assert_eq!(edge_flow(k_e, -1.0, x, pa, pb, 2000.0).0.q, 0.0);
            }
        }
        // Critically centred: everything closed at x_s = 0.
        assert_eq!(edge_flow(k_e, 1.0, 0.0, 200e5, 0.0, 2000.0).0.q, 0.0);
    }

    #[test]
    fn leakage_falls_from_centre_to_full_stroke_with_the_root_of_the_pressure() {
        let p = sha().servo;
        let at = |x: f64, dp: f64| leakage(&p, x, dp + 10e5, 10e5, 2000.0).0.q;
        assert!((at(0.0, 200e5) - 1.8 / 60000.0).abs() < 1e-12);
        assert!((at(1.0, 200e5) - 0.8 / 60000.0).abs() < 1e-12);
        assert!((at(-1.0, 200e5) - 0.8 / 60000.0).abs() < 1e-12);
        assert!((at(0.0, 50e5) - 0.5 * 1.8 / 60000.0).abs() < 1e-12, "sqrt(50/200) = 1/2");
        assert!((at(0.5, 200e5) - (1.8 - 0.25) / 60000.0).abs() < 1e-12);
        // Partials against finite differences.
        let (f, dx) = leakage(&p, 0.3, 120e5, 10e5, 2000.0);
        let h = 1e-6;
        let fd =
            (leakage(&p, 0.3 + h, 120e5, 10e5, 2000.0).0.q - leakage(&p, 0.3 - h, 120e5, 10e5, 2000.0).0.q) / (2.0 * h);
        assert!((dx - fd).abs() < 1e-6 * fd.abs());
        let fdp =
            (leakage(&p, 0.3, 120e5 + 1.0, 10e5, 2000.0).0.q - leakage(&p, 0.3, 120e5 - 1.0, 10e5, 2000.0).0.q) / 2.0;
        assert!((f.dq_dpa - fdp).abs() < 1e-6 * fdp.abs());
    }

    #[test]
    fn the_spool_step_response_is_the_second_order_formula() {
        let p = sha().servo;
        // The rates integrated against the closed form.
        assert!(lag::tests::integrate(p.omega, p.zeta, 0.02, 1e-6) < 1e-9);
        // Peak at t_p = π/ω_d with the textbook overshoot exp(−πζ/sqrt(1 − ζ²)).
        let wd = p.omega * (1.0 - p.zeta * p.zeta).sqrt();
        let peak = lag::step_response(p.omega, p.zeta, std::f64::consts::PI / wd);
        let overshoot = (-std::f64::consts::PI * p.zeta / (1.0 - p.zeta * p.zeta).sqrt()).exp();
        assert!((peak - 1.0 - overshoot).abs() < 1e-12, "{peak}");
    }
}
