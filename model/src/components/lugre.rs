//! LuGre friction, asymmetric (MODEL.md §2). With the parameter set of the current
//! direction of motion:
//!
//! ```text
//! g(v)   = F_C + (F_S − F_C)·exp(−(|v|/v_s)^α)
//! dz/dt  = v − σ0·|v|·z / g(v)
//! F_fr   = σ0·z + σ1·dz/dt + σ2·v
//! steady state: F_fr,ss(v) = sgn(v)·g(v) + σ2·v
//! ```
//!
//! At v = 0 the set of the last non-zero direction is used (positive before any
//! motion); the terms that differ between sets vanish there except σ0·z.

use crate::rig::{Friction, LuGreSet};

/// Friction force, bristle-state derivative and the partials the solver needs.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LuGreEval {
    /// dz/dt [m/s].
    pub zdot: f64,
    /// Friction force F_fr [N] (opposes motion: positive for v > 0).
    pub force: f64,
    /// ∂(dz/dt)/∂v.
    pub dzdot_dv: f64,
    /// ∂(dz/dt)/∂z.
    pub dzdot_dz: f64,
    /// ∂F/∂v.
    pub df_dv: f64,
    /// ∂F/∂z.
    pub df_dz: f64,
}

/// Stribeck function g(v) and dg/dv.
#[inline]
pub fn stribeck(s: &LuGreSet, v: f64) -> (f64, f64) {
    let a = v.abs() / s.v_s;
    if a == 0.0 {
        return (s.f_s, 0.0);
    }
    let pw = a.powf(s.alpha);
    let e = (-pw).exp();
    let g = s.f_c + (s.f_s - s.f_c) * e;
    // d/dv of (|v|/v_s)^α = α·a^(α−1)·sgn(v)/v_s
    let dpw = s.alpha * pw / a * v.signum() / s.v_s;
    (g, -(s.f_s - s.f_c) * e * dpw)
}

/// Steady-state friction force at constant velocity v.
pub fn steady_state_force(f: &Friction, v: f64) -> f64 {
    let s = if v < 0.0 { &f.negative } else { &f.positive };
    v.signum() * stribeck(s, v).0 + s.sigma2 * v
}

/// Evaluate the LuGre model with the set `s` at velocity v and bristle state z.
#[inline]
pub fn eval(s: &LuGreSet, v: f64, z: f64) -> LuGreEval {
    let (g, dg) = stribeck(s, v);
    let av = v.abs();
    let zdot = v - s.sigma0 * av * z / g;
    let dzdot_dz = -s.sigma0 * av / g;
    // ∂/∂v of |v|/g = sgn(v)/g − |v|·g'/g²
    let dzdot_dv = 1.0 - s.sigma0 * z * (v.signum() / g - av * dg / (g * g));
    LuGreEval {
        zdot,
        force: s.sigma0 * z + s.sigma1 * zdot + s.sigma2 * v,
        dzdot_dv,
        dzdot_dz,
        df_dv: s.sigma1 * dzdot_dv + s.sigma2,
        df_dz: s.sigma0 + s.sigma1 * dzdot_dz,
    }
}

/// Parameter set for velocity v given the last non-zero direction (`true` = positive).
#[inline]
pub fn set_for(f: &Friction, v: f64, last_positive: bool) -> &LuGreSet {
    if v > 0.0 || (v == 0.0 && last_positive) {
        &f.positive
    } else {
        &f.negative
    }
}
