//! Check valve with cracking pressure (MODEL.md §2).
//!
//! Static opening: `s_static(Δp)` rises from 0 at `Δp = p_crack` to 1 at
//! `p_crack + p_span` (smoothstep `3u² − 2u³`, so the Jacobian stays continuous).
//! Flow: `q = k_ch·s·sqrt(Δp)` for Δp > 0 and zero otherwise — never backwards.
//! Static valve: `s = s_static`. Dynamic valve: the *poppet opening* follows
//! `s_static` through a second-order lag `s̈ = ω²(s_static − s) − 2ζω·ṡ`, clamped to
//! [0, 1] (the lag is on the opening, not on the flow: a lagged flow would keep
//! draining a closed upstream volume, see MODEL.md §2).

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
}
