//! Check valve with cracking pressure (MODEL.md §2).
//!
//! Static opening: `s_static(Δp)` rises from 0 at `Δp = p_crack` to 1 at
//! `p_crack + p_span` (smoothstep `3u² − 2u³`, so the Jacobian stays continuous).
//! Flow: `q = k_ch·s·sqrt(Δp)` for Δp > 0 and zero otherwise — never backwards.
//! Static valve: `s = s_static`. Dynamic valve: the *poppet opening* follows
//! `s_static` through a second-order lag `s̈ = ω²(s_static − s) − 2ζω·ṡ`, clamped to
//! [0, 1] (the lag is on the opening, not on the flow: a lagged flow would keep
//! draining a closed upstream volume, see MODEL.md §2). As a first-order system in
//! `(s, ṡ)` ([`poppet_rate`]): `d/dt s = ṡ`, `d/dt ṡ = ω²(s_static(Δp) − s) − 2ζω·ṡ`,
//! with `∂s̈/∂Δp = ω²·ds_static/dΔp`, `∂s̈/∂s = −ω²`, `∂s̈/∂ṡ = −2ζω`.

use super::orifice::signed_sqrt;
use crate::rig::CheckValveParams;

/// Static opening and its derivative `(s, ds/dΔp)`.
#[inline]
pub fn static_opening(c: &CheckValveParams, dp: f64) -> (f64, f64) {
    let u = (dp - c.p_crack) / c.p_span;
    if u <= 0.0 {
        (0.0, 0.0)
    } else if u >= 1.0 {
        (1.0, 0.0)
    } else {
        (u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u) / c.p_span)
    }
}

/// The rates of a dynamic poppet's state `(s, ṡ)` and the partial derivatives of s̈.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoppetRate {
    /// ds/dt = ṡ [1/s].
    pub ds_dt: f64,
    /// dṡ/dt = s̈ [1/s²].
    pub dsdot_dt: f64,
    /// ∂s̈/∂Δp [1/(s²·Pa)] (+ for p_a, − for p_b).
    pub d_ddp: f64,
    /// ∂s̈/∂s [1/s²].
    pub d_ds: f64,
    /// ∂s̈/∂ṡ [1/s].
    pub d_dsdot: f64,
}

/// The poppet's second-order lag toward the static opening at Δp = p_a − p_b, with
/// natural frequency `omega` [rad/s] and damping ratio `zeta` (the rig's `dynamic`).
#[inline]
pub fn poppet_rate(c: &CheckValveParams, omega: f64, zeta: f64, dp: f64, s: f64, s_dot: f64) -> PoppetRate {
    let (s_st, ds_st) = static_opening(c, dp);
    let w = omega;
    PoppetRate {
        ds_dt: s_dot,
        dsdot_dt: w * w * (s_st - s) - 2.0 * zeta * w * s_dot,
        d_ddp: w * w * ds_st,
        d_ds: -w * w,
        d_dsdot: -2.0 * zeta * w,
    }
}

/// Flow a → b for opening `s` in [0, 1]: returns `(q, ∂q/∂Δp at fixed s, ∂q/∂s)`.
/// Zero for Δp ≤ 0 whatever `s` is.
#[inline]
pub fn flow_at_opening(c: &CheckValveParams, dp: f64, s: f64, p_tr: f64) -> (f64, f64, f64) {
    if dp <= 0.0 || s <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    let s = s.min(1.0);
    let (r, dr) = signed_sqrt(dp, p_tr);
    (c.k * s * r, c.k * s * dr, c.k * r)
}

/// Static check valve flow a → b and its derivative with respect to Δp = p_a − p_b.
#[inline]
pub fn static_flow(c: &CheckValveParams, dp: f64, p_tr: f64) -> (f64, f64) {
    let (s, ds) = static_opening(c, dp);
    let (q, dq_ddp, dq_ds) = flow_at_opening(c, dp, s, p_tr);
    (q, dq_ddp + dq_ds * ds)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn valve() -> CheckValveParams {
        CheckValveParams { k: 7.5e-7, p_crack: 2e5, p_span: 1e5, dynamic: None }
    }

    #[test]
    fn closed_below_cracking_and_never_backwards() {
        let c = valve();
        for dp in [-1e7, -1.0, 0.0, 1e5, 2e5] {
            assert_eq!(static_flow(&c, dp, 1000.0).0, 0.0, "dp={dp}");
        }
        assert!(static_flow(&c, 2.01e5, 1000.0).0 > 0.0);
        // Fully open: MODEL.md §6, 6.3e-4 m³/s at 7 bar.
        let q = static_flow(&c, 7e5, 1000.0).0;
        assert!((q - 7.5e-7 * 7e5f64.sqrt()).abs() < 1e-12 && (q - 6.3e-4).abs() < 0.05e-4);
        // Reverse flow is zero even with the poppet held open.
        assert_eq!(flow_at_opening(&c, -1e5, 1.0, 1000.0).0, 0.0);
    }

    #[test]
    fn the_poppet_step_response_is_the_second_order_formula() {
        // Δp well above cracking + span: s_static = 1. From rest at s = 0 the
        // underdamped lag gives s(t) = 1 − e^(−ζωt)·(cos ω_d t + ζω/ω_d·sin ω_d t).
        let c = valve();
        let (w, zeta) = (600.0, 0.4);
        let (mut s, mut sd) = (0.0f64, 0.0f64);
        let h = 1e-6;
        let wd = w * (1.0f64 - zeta * zeta).sqrt();
        for k in 1..=5000 {
            // Classic RK4 on (s, ṡ).
            let f = |s: f64, sd: f64| {
                let r = poppet_rate(&c, w, zeta, 1e6, s, sd);
                (r.ds_dt, r.dsdot_dt)
            };
            let k1 = f(s, sd);
            let k2 = f(s + h / 2.0 * k1.0, sd + h / 2.0 * k1.1);
            let k3 = f(s + h / 2.0 * k2.0, sd + h / 2.0 * k2.1);
            let k4 = f(s + h * k3.0, sd + h * k3.1);
            s += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            sd += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            if k % 500 == 0 {
                let t = k as f64 * h;
                let exact = 1.0 - (-zeta * w * t).exp() * ((wd * t).cos() + zeta * w / wd * (wd * t).sin());
                assert!((s - exact).abs() < 1e-9, "t = {t}: {s} vs {exact}");
            }
        }
        // Partials against finite differences, inside the smoothstep.
        let (dp, s0, sd0) = (2.4e5, 0.3, 50.0);
        let r = poppet_rate(&c, w, zeta, dp, s0, sd0);
        let acc = |dp: f64, s: f64, sd: f64| poppet_rate(&c, w, zeta, dp, s, sd).dsdot_dt;
        let fd_dp = (acc(dp + 1.0, s0, sd0) - acc(dp - 1.0, s0, sd0)) / 2.0;
        assert!((r.d_ddp - fd_dp).abs() <= 1e-6 * fd_dp.abs());
        assert!((r.d_ds - (acc(dp, s0 + 1e-6, sd0) - acc(dp, s0 - 1e-6, sd0)) / 2e-6).abs() <= 1e-3 * w * w);
        assert!((r.d_dsdot - (acc(dp, s0, sd0 + 1e-3) - acc(dp, s0, sd0 - 1e-3)) / 2e-3).abs() <= 1e-6 * w);
    }
}
