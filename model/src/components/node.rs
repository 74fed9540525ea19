//! Hydraulic node with volume: `dp/dt = β_eff(p)/V(x)·(Σq_in − Σq_out − dV/dt)`,
//! with `dV/dt = dV/dx·v` for a chamber swept by the rod ([`pressure_rate`]).
//!
//! Partial derivatives (for the solver's Jacobian), with `q_net = Σq_in − Σq_out`:
//! - `∂ṗ/∂q_net = β_eff/V` (each element's `∂q/∂p` enters through it),
//! - `∂ṗ/∂p = (∂β_eff/∂p)/V·(q_net − dV/dt)` (the bulk modulus' own pressure dependence),
//! - `∂ṗ/∂x = −β_eff·(dV/dx)/V²·(q_net − dV/dt)`,
//! - `∂ṗ/∂v = −β_eff/V·dV/dx`.
//!
//! Cavitation: below 0 Pa gauge the effective bulk modulus falls linearly toward
//! zero at the vapour pressure `p_v`: `β_eff = β·max((p − p_v)/(0 − p_v), ε)`, so a
//! node expanded without inflow approaches `p_v` and never crosses it; the floor `ε`
//! (see [`CAVITATION_FLOOR`]) lets a node held at `p_v` refill when inflow returns.
//! The solver also projects any node below `p_v` back onto it and reports it as
//! cavitating.

/// Smallest fraction of β kept at the vapour pressure (numerical floor, not physics:
/// it only decides how fast a node at `p_v` recovers, within ~10 ms).
pub const CAVITATION_FLOOR: f64 = 1e-6;

/// How a node's volume depends on the rod position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Volume {
    /// Constant volume [m³] (hoses, manifolds).
    Fixed(f64),
    /// Chamber `V = V0 + A·x` (grows forward) or `V0 + A·(l − x)` (shrinks).
    Chamber {
        /// Dead volume V0 [m³].
        dead: f64,
        /// Piston area [m²].
        area: f64,
        /// Stroke l [m].
        stroke: f64,
        /// True if the chamber grows with x.
        grows: bool,
    },
}

impl Volume {
    /// Volume and dV/dx at position x.
    #[inline]
    pub fn at(&self, x: f64) -> (f64, f64) {
        match *self {
            Volume::Fixed(v) => (v, 0.0),
            Volume::Chamber { dead, area, stroke, grows } => {
                if grows {
                    (dead + area * x, area)
                } else {
                    (dead + area * (stroke - x), -area)
                }
            }
        }
    }
}

/// The pressure rate of a node and its partial derivatives (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PressureRate {
    /// dp/dt [Pa/s].
    pub dp_dt: f64,
    /// ∂ṗ/∂q_net = β_eff/V [Pa/m³].
    pub per_inflow: f64,
    /// ∂ṗ/∂p through β_eff(p) [1/s].
    pub d_dp: f64,
    /// ∂ṗ/∂x [Pa/(m·s)].
    pub d_dx: f64,
    /// ∂ṗ/∂v [Pa/m].
    pub d_dv: f64,
    /// The volume the rod sweeps per second, dV/dt = dV/dx·v [m³/s].
    pub displacement: f64,
}

/// dp/dt of a node of volume `volume` (dV/dx `dvolume_dx`) with bulk modulus `beta`
/// (∂β/∂p `dbeta_dp`, from [`effective_bulk_modulus`]), net inflow `q_net` and rod
/// velocity `v`.
#[inline]
pub fn pressure_rate(beta: f64, dbeta_dp: f64, volume: f64, dvolume_dx: f64, q_net: f64, v: f64) -> PressureRate {
    let displacement = dvolume_dx * v;
    let net = q_net - displacement;
    let c = beta / volume;
    PressureRate {
        dp_dt: c * net,
        per_inflow: c,
        d_dp: dbeta_dp / volume * net,
        d_dx: -beta * dvolume_dx / (volume * volume) * net,
        d_dv: -c * dvolume_dx,
        displacement,
    }
}

/// Effective bulk modulus and its derivative with respect to p.
#[inline]
pub fn effective_bulk_modulus(beta: f64, p_vapour: f64, p: f64) -> (f64, f64) {
    if p >= 0.0 {
        return (beta, 0.0);
    }
    let frac = (p - p_vapour) / (-p_vapour);
    if frac > CAVITATION_FLOOR {
        (beta * frac, beta / (-p_vapour))
    } else {
        (beta * CAVITATION_FLOOR, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_closed_fixed_volume_fed_at_constant_flow_rises_at_beta_over_v() {
        // dp/dt = β/V·q: 1.5e9 Pa / 1e-4 m³ · 1e-5 m³/s = 1.5e8 Pa/s.
        let (b, db) = effective_bulk_modulus(1.5e9, -1e5, 5e6);
        let r = pressure_rate(b, db, 1e-4, 0.0, 1e-5, 0.3);
        assert_eq!(r.dp_dt, 1.5e8);
        assert_eq!((r.d_dp, r.d_dx, r.d_dv, r.displacement), (0.0, 0.0, 0.0, 0.0));
    }

    #[test]
    fn a_chamber_swept_without_inflow_keeps_its_mass_and_the_partials_match_finite_differences() {
        // A growing chamber with no inflow: β/V·(−A·v), so p·V is not conserved but
        // dp = −β·dV/V holds to first order.
        let vol = Volume::Chamber { dead: 2e-5, area: 15e-4, stroke: 0.2, grows: true };
        let (beta, p_v) = (1.2e9, -0.95e5);
        let rate = |p: f64, x: f64, v: f64, q: f64| {
            let (b, db) = effective_bulk_modulus(beta, p_v, p);
            let (vv, dv) = vol.at(x);
            pressure_rate(b, db, vv, dv, q, v)
        };
        let (p, x, v, q) = (-0.5e5, 0.08, 0.05, 2e-6);
        let r = rate(p, x, v, q);
        let (vv, _) = vol.at(x);
        let (b, _) = effective_bulk_modulus(beta, p_v, p);
        assert!((r.dp_dt - b / vv * (q - 15e-4 * v)).abs() <= 1e-9 * r.dp_dt.abs());
        let fd = |f: &dyn Fn(f64) -> f64, at: f64, h: f64| (f(at + h) - f(at - h)) / (2.0 * h);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * a.abs().max(b.abs()) + 1e-9;
        assert!(close(r.d_dp, fd(&|p| rate(p, x, v, q).dp_dt, p, 1.0)), "∂/∂p");
        assert!(close(r.d_dx, fd(&|x| rate(p, x, v, q).dp_dt, x, 1e-7)), "∂/∂x");
        assert!(close(r.d_dv, fd(&|v| rate(p, x, v, q).dp_dt, v, 1e-7)), "∂/∂v");
        assert!(close(r.per_inflow, fd(&|q| rate(p, x, v, q).dp_dt, q, 1e-9)), "∂/∂q");
    }
}
