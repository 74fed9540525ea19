//! Hydraulic node with volume: `dp/dt = β_eff(p)/V(x)·(Σq_in − Σq_out − dV/dt)`.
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
