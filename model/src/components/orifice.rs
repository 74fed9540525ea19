//! Turbulent orifice with a regularised square root.
//!
//! `q = k·sgn(Δp)·sqrt(|Δp|)` for `|Δp| ≥ p_tr`; below the laminar transition
//! pressure `p_tr` the root is replaced by the odd cubic
//! `sqrt(p_tr)·(5u − u³)/4`, `u = Δp/p_tr`, which matches value and slope at
//! `|Δp| = p_tr`, so the flow is C¹ and its derivative at Δp = 0 is finite
//! (`5/(4·sqrt(p_tr))`) instead of infinite.

use super::Flow;

/// Regularised signed square root and its derivative: returns `(r, dr/dΔp)`.
#[inline]
pub fn signed_sqrt(dp: f64, p_tr: f64) -> (f64, f64) {
    let a = dp.abs();
    if a >= p_tr {
        let s = a.sqrt();
        (dp.signum() * s, 0.5 / s)
    } else {
        let u = dp / p_tr;
        let sp = p_tr.sqrt();
        (sp * (5.0 * u - u * u * u) * 0.25, (5.0 - 3.0 * u * u) * 0.25 / sp)
    }
}

/// Fixed orifice with flow coefficient `k` [m³/(s·Pa^0.5)] between pressures `pa`, `pb`.
#[inline]
pub fn flow(k: f64, pa: f64, pb: f64, p_tr: f64) -> Flow {
    let (r, dr) = signed_sqrt(pa - pb, p_tr);
    Flow { q: k * r, dq_dpa: k * dr, dq_dpb: -k * dr }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_root_above_transition_and_smooth_at_it() {
        let p_tr = 1000.0;
        let (r, _) = signed_sqrt(1e5, p_tr);
        assert!((r - 1e5f64.sqrt()).abs() < 1e-12);
        let (r, _) = signed_sqrt(-4e4, p_tr);
        assert!((r + 200.0).abs() < 1e-12);
        let (lo, dlo) = signed_sqrt(p_tr * (1.0 - 1e-12), p_tr);
        let (hi, dhi) = signed_sqrt(p_tr * (1.0 + 1e-12), p_tr);
        assert!((lo - hi).abs() < 1e-9 && (dlo - dhi).abs() < 1e-9);
        let (z, dz) = signed_sqrt(0.0, p_tr);
        assert_eq!(z, 0.0);
        assert!(dz.is_finite() && dz > 0.0);
    }

    #[test]
    fn derivative_matches_finite_difference() {
        let p_tr = 2000.0;
        for &dp in &[-5e5, -1500.0, -10.0, 0.0, 700.0, 1999.0, 3e4] {
            let h = 1e-3;
            let (a, _) = signed_sqrt(dp - h, p_tr);
            let (b, _) = signed_sqrt(dp + h, p_tr);
            let (_, d) = signed_sqrt(dp, p_tr);
            assert!(((b - a) / (2.0 * h) - d).abs() < 1e-6 * d.abs().max(1e-3), "dp={dp}");
        }
    }
}
