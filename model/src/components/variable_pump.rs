//! Variable-displacement pump on a constant-speed motor (SHA `1P1`, MODEL.md §8).
//!
//! The relative displacement `U ∈ [0, 1]` follows its command through the
//! second-order lag of [`super::lag`]. Flow from suction into the outlet:
//!
//! ```text
//! q_th   = U·D·n                           (displacement flow)
//! q_leak = U·D·n·(1 − η_v(Δp, U))          (volumetric losses, Δp = p_out − p_suction)
//! q      = q_th − q_leak = U·D·n·η_v(Δp, U)
//! ```
//!
//! which is the source's laminar leak in parallel, `k_plv = ω_np·D·U·(1 − η_v)/(2π·Δp)`
//! (`ω_np/2π = n`), written as a flow. `η_v` is a table over (Δp, U) from the rig
//! file, bilinear between its points and held constant beyond its edges
//! ([`efficiency`]).
//!
//! Power: the displacement power `q_th·Δp` is what the shaft delivers hydraulically
//! (the input), `q_leak·Δp` is dissipated in the pump, `q·Δp` reaches the circuit.

use super::Flow;
use crate::rig::{EfficiencyMap, VariablePumpParams};

fn bracket(xs: &[f64], x: f64) -> (usize, f64, f64) {
    // Segment i with weight w of xs[i+1]; outside the table the edge value holds
    // (w clamped, derivative factor 0).
    if xs.len() < 2 {
        return (0, 0.0, 0.0);
    }
    let mut i = 0;
    while i + 2 < xs.len() && x > xs[i + 1] {
        i += 1;
    }
    let span = xs[i + 1] - xs[i];
    let w = (x - xs[i]) / span;
    if w <= 0.0 {
        (i, 0.0, 0.0)
    } else if w >= 1.0 {
        (i, 1.0, 0.0)
    } else {
        (i, w, 1.0 / span)
    }
}

/// `η_v(Δp, U)` and its partials `(η, ∂η/∂Δp, ∂η/∂U)`.
pub fn efficiency(map: &EfficiencyMap, dp: f64, u: f64) -> (f64, f64, f64) {
    let (i, wp, dwp) = bracket(&map.pressures, dp);
    let (j, wu, dwu) = bracket(&map.displacements, u);
    let at = |a: usize, b: usize| {
        let row = &map.eta[a.min(map.eta.len() - 1)];
        row[b.min(row.len() - 1)]
    };
    let (e00, e01, e10, e11) = (at(i, j), at(i, j + 1), at(i + 1, j), at(i + 1, j + 1));
    let lo = e00 + (e01 - e00) * wu;
    let hi = e10 + (e11 - e10) * wu;
    let eta = lo + (hi - lo) * wp;
    let d_dp = (hi - lo) * dwp;
    let d_du = ((e01 - e00) + ((e11 - e10) - (e01 - e00)) * wp) * dwu;
    (eta, d_dp, d_du)
}

/// The pump's flows at displacement `u` and pressure rise `dp`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PumpFlows {
    /// Displacement flow q_th = U·D·n [m³/s].
    pub theoretical: f64,
    /// Volumetric loss q_leak [m³/s].
    pub leakage: f64,
    /// Delivered flow q = q_th − q_leak [m³/s].
    pub delivered: f64,
    /// ∂q/∂Δp [m³/(s·Pa)].
    pub dq_ddp: f64,
    /// ∂q/∂U [m³/s].
    pub dq_du: f64,
}

/// Flows at relative displacement `u` (clamped to [0, 1]) and pressure rise `dp`.
pub fn flows(p: &VariablePumpParams, u: f64, dp: f64) -> PumpFlows {
    let (uc, du) = if u <= 0.0 {
        (0.0, 0.0)
    } else if u >= 1.0 {
        (1.0, 0.0)
    } else {
        (u, 1.0)
    };
    let dn = p.displacement * p.speed;
    let (eta, deta_dp, deta_du) = efficiency(&p.efficiency, dp, uc);
    let theoretical = uc * dn;
    let delivered = theoretical * eta;
    PumpFlows {
        theoretical,
        leakage: theoretical - delivered,
        delivered,
        dq_ddp: theoretical * deta_dp,
        dq_du: du * dn * (eta + uc * deta_du),
    }
}

/// The pump as a network element, a = outlet, b = suction, oriented a → b (so `q` is
/// minus the delivery, as [`super::pump::flow`]); also returns `∂q/∂U`.
pub fn flow(p: &VariablePumpParams, u: f64, p_out: f64, p_suction: f64) -> (Flow, f64) {
    let f = flows(p, u, p_out - p_suction);
    (Flow { q: -f.delivered, dq_dpa: -f.dq_ddp, dq_dpb: f.dq_ddp }, -f.dq_du)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::components::lag;
    use crate::rig::reference::sha;

    #[test]
    fn delivered_flow_is_u_d_n_minus_the_leakage() {
        // The default map is the constant laminar leak k = 4.9e-13 m³/(s·Pa): at its
        // points the delivery is U·D·n − k·Δp exactly (MODEL.md §8: η_v 0.84 at U 0.35
        // and 140 bar, 0.2 at U 0.1 and 200 bar).
        let p = sha().pump;
        let k = 4.9e-13;
        for &u in &[0.2, 0.35, 0.5, 1.0] {
            for &dp in &[50e5, 100e5, 200e5] {
                let f = flows(&p, u, dp);
                let expect = u * p.displacement * p.speed - k * dp;
                assert!((f.delivered - expect).abs() < 1e-15, "U {u} Δp {dp}: {} vs {expect}", f.delivered);
                assert!((f.theoretical - f.leakage - f.delivered).abs() < 1e-18);
            }
        }
        let eta = |u: f64, dp: f64| 1.0 - k * dp / (u * p.displacement * p.speed);
        assert!((eta(0.35, 140e5) - 0.84).abs() < 0.005 && (eta(0.1, 200e5) - 0.2).abs() < 0.01);
        // Between points: bilinear in η.
        let (e, _, _) = efficiency(&p.efficiency, 125e5, 0.35);
        let (e1, _, _) = efficiency(&p.efficiency, 100e5, 0.35);
        let (e2, _, _) = efficiency(&p.efficiency, 150e5, 0.35);
        assert!((e - 0.5 * (e1 + e2)).abs() < 1e-15);
    }

    #[test]
    fn partials_match_finite_differences_inside_the_map() {
        let p = sha().pump;
        let (u, dp) = (0.42, 123e5);
        let f = flows(&p, u, dp);
        let du = (flows(&p, u + 1e-7, dp).delivered - flows(&p, u - 1e-7, dp).delivered) / 2e-7;
        let ddp = (flows(&p, u, dp + 1.0).delivered - flows(&p, u, dp - 1.0).delivered) / 2.0;
        assert!((f.dq_du - du).abs() < 1e-6 * du.abs());
        assert!((f.dq_ddp - ddp).abs() < 1e-6 * ddp.abs());
    }

    #[test]
    fn the_displacement_step_response_is_the_second_order_formula() {
        let p = sha().pump;
        assert!(lag::tests::integrate(p.omega, p.zeta, 0.05, 1e-6) < 1e-9);
    }
}
