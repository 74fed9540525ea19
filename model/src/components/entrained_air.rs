//! Entrained (undissolved) air in the oil: a bulk modulus that depends on pressure
//! (a virtual rig's effect, [`crate::rig::EntrainedAir`]; the model's own nodes use
//! the constant β of [`super::node`]).
//!
//! The mixture model of the fluid-power literature (Merritt, *Hydraulic Control
//! Systems*, 1967, §2.3; the "Merritt/Nykänen" family of the survey by Gholizadeh,
//! Burton and Schoenau, *Fluid bulk modulus: a literature survey*, Int. J. Fluid Power
//! 12(3), 2011): oil of constant bulk modulus β_oil and free air compressed
//! polytropically (`p·V_air^n` constant), no air dissolving or coming out of
//! solution. The mass of mixture that fills `V0` at atmospheric pressure `p0`
//! (absolute) with a free-air volume fraction `ε0` fills, at absolute pressure p,
//!
//! ```text
//! V_oil(p) = (1 − ε0)·V0·exp(−(p − p0)/β_oil)
//! V_air(p) = ε0·V0·(p0/p)^(1/n)
//! ```
//!
//! so the air volume fraction is `ε(p) = V_air/(V_oil + V_air)` (normalised with the
//! compressed oil) and the effective bulk modulus `β_eff = −V·dp/dV` is
//!
//! ```text
//! 1/β_eff = (1 − ε)/β_oil + ε/(n·p),      p = p_gauge + p0.
//! ```
//!
//! At ε0 = 0.5 %, n = 1.4, β_oil = 1.6 GPa: β_eff ≈ 0.03 GPa at 0 bar gauge, 0.8 GPa
//! at 10 bar, 1.5 GPa at 50 bar, → β_oil at high pressure.
//!
//! Below 0 Pa gauge the node's cavitation law of [`super::node`] applies, scaled to
//! the mixture's modulus at 0 Pa gauge: `β_eff(p) = β_mix(0)·max((p − p_v)/(0 − p_v), floor)`,
//! continuous at 0 and reaching the same floor at the vapour pressure.

use super::node::CAVITATION_FLOOR;
use crate::rig::EntrainedAir;

/// Volume of the mixture at gauge pressure `p` per unit of its volume at atmospheric
/// pressure, `(V_oil + V_air)/V0` (the law [`bulk_modulus`] differentiates).
pub fn relative_volume(beta_oil: f64, air: &EntrainedAir, p: f64) -> f64 {
    let p_abs = p + air.atmospheric_pressure;
    (1.0 - air.fraction) * (-p / beta_oil).exp()
        + air.fraction * (air.atmospheric_pressure / p_abs).powf(1.0 / air.polytropic_exponent)
}

/// Effective bulk modulus of the mixture at gauge pressure `p` ≥ 0 and ∂β_eff/∂p.
fn mixture(beta_oil: f64, air: &EntrainedAir, p: f64) -> (f64, f64) {
    let n = air.polytropic_exponent;
    let p_abs = p + air.atmospheric_pressure;
    let oil = (1.0 - air.fraction) * (-p / beta_oil).exp();
    let gas = air.fraction * (air.atmospheric_pressure / p_abs).powf(1.0 / n);
    let total = oil + gas;
    let eps = gas / total;
    // d(oil)/dp = −oil/β_oil, d(gas)/dp = −gas/(n·p_abs)
    let d_oil = -oil / beta_oil;
    let d_gas = -gas / (n * p_abs);
    let d_eps = (d_gas * total - gas * (d_oil + d_gas)) / (total * total);
    let k = (1.0 - eps) / beta_oil + eps / (n * p_abs);
    let dk = d_eps * (1.0 / (n * p_abs) - 1.0 / beta_oil) - eps / (n * p_abs * p_abs);
    (1.0 / k, -dk / (k * k))
}

/// Effective bulk modulus and ∂β_eff/∂p at gauge pressure `p` for oil of modulus
/// `beta_oil` with entrained air `air`, the cavitation law below 0 Pa gauge down to the
/// vapour pressure `p_vapour` (module doc).
#[inline]
pub fn bulk_modulus(beta_oil: f64, air: &EntrainedAir, p_vapour: f64, p: f64) -> (f64, f64) {
    if p >= 0.0 {
        return mixture(beta_oil, air, p);
    }
    let (b0, _) = mixture(beta_oil, air, 0.0);
    let frac = (p - p_vapour) / (-p_vapour);
    if frac > CAVITATION_FLOOR {
        (b0 * frac, b0 / (-p_vapour))
    } else {
        (b0 * CAVITATION_FLOOR, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::components::node::Volume;
    use crate::network::{ElementKind, Network};
    use crate::rig::reference::ufsc;
    use crate::solver::{Integrator, SolverOptions};

    const AIR: EntrainedAir =
        EntrainedAir { fraction: 0.005, polytropic_exponent: 1.4, atmospheric_pressure: 101_325.0 };
    const BETA: f64 = 1.6e9;

    #[test]
    fn the_modulus_is_minus_v_dp_dv_of_the_volume_law_and_its_derivative_matches() {
        for p in [0.0, 1e4, 2e5, 10e5, 50e5, 200e5] {
            let (b, db) = bulk_modulus(BETA, &AIR, -1e5, p);
            let h = 1.0 + 1e-4 * p;
            let v = |p| relative_volume(BETA, &AIR, p);
            let dv_dp = (v(p + h) - v(p - h.min(p.max(1e-3)))) / (h + h.min(p.max(1e-3)));
            let want = -v(p) / dv_dp;
            assert!((b / want - 1.0).abs() < 1e-5, "p {p}: {b} vs {want}");
            let fd = (bulk_modulus(BETA, &AIR, -1e5, p + h).0 - bulk_modulus(BETA, &AIR, -1e5, p).0) / h;
            assert!((db - fd).abs() <= 1e-3 * db.abs() + 1e-3, "p {p}: dβ/dp {db} vs {fd}");
        }
        // Limits: far above atmospheric the air is squeezed out of the modulus; at
        // 0 bar gauge 0.5 % of air dominates (β ≈ n·p0/ε0).
        assert!((bulk_modulus(BETA, &AIR, -1e5, 1e9).0 / BETA - 1.0).abs() < 1e-3);
        let b0 = bulk_modulus(BETA, &AIR, -1e5, 0.0).0;
        let want0 = 1.0 / (0.995 / BETA + 0.005 / (1.4 * 101_325.0));
        assert!((b0 / want0 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn below_atmospheric_the_cavitation_law_takes_over_continuously() {
        let (b0, _) = bulk_modulus(BETA, &AIR, -1e5, 0.0);
        let (bm, _) = bulk_modulus(BETA, &AIR, -1e5, -1e-6);
        assert!((bm / b0 - 1.0).abs() < 1e-9);
        assert!((bulk_modulus(BETA, &AIR, -1e5, -0.5e5).0 / b0 - 0.5).abs() < 1e-12);
    }

    /// A closed node of fixed volume V fed at a constant flow q: with
    /// dp/β_eff = −dV_m/V_m for the mixture's own volume V_m (the definition of β_eff)
    /// and dp/β_eff = q·dt/V (the node law), `relative_volume(p(t)) =
    /// relative_volume(p(0))·exp(−q·t/V)` in closed form. The network, integrating
    /// dp/dt = β_eff(p)/V·q, must land on the pressure this closed form gives.
    #[test]
    fn a_closed_volume_filled_at_a_constant_rate_follows_the_mixture_volume_law() {
        let rig = ufsc();
        let mut fluid = rig.fluid.clone();
        fluid.bulk_modulus = BETA;
        let mut net = Network::new(fluid);
        let v = 1e-4;
        let q = 2e-6;
        let node = net.add_node("closed", Volume::Fixed(v));
        let tank = net.add_boundary("supply", 0.0);
        net.flow_inputs.push(q);
        net.add_element("flow source", tank, node, ElementKind::FlowSource { input: 0 });
        net.entrained_air = Some(AIR);
        let mut integ = Integrator::new(&net, 0.0, vec![0.0], SolverOptions { rtol: 1e-7, ..Default::default() });
        let p_exact = |t: f64| {
            let target = relative_volume(BETA, &AIR, 0.0) * (-q * t / v).exp();
            let (mut lo, mut hi) = (0.0, 1e9);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if relative_volume(BETA, &AIR, mid) > target {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            0.5 * (lo + hi)
        };
        for t in [0.001, 0.003, 0.01, 0.03, 0.05] {
            integ.advance(&mut net, t).unwrap();
            let want = p_exact(t);
            assert!((integ.y[0] - want).abs() < 2e-4 * want + 20.0, "t {t}: {} vs {want}", integ.y[0]);
        }
        // The air made a difference: oil alone would be at β·q·t/V.
        let oil_only = BETA * q * 0.05 / v;
        assert!(integ.y[0] < 0.9 * oil_only, "{} vs {oil_only}", integ.y[0]);
    }
}
