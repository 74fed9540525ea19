//! Two-chamber cylinder (EHA, MODEL.md §8): chamber A grows with x, B shrinks.
//!
//! ```text
//! V_A = V0A + A_A·x,   V_B = V0B + A_B·(l − x)
//! F_h = A_A·p_A − A_B·p_B
//! ```
//!
//! The chambers are network nodes ([`super::node::Volume::Chamber`]) and the force
//! acts on the rod ([`super::rod`]) like the four-chamber cylinder's.

use super::node::Volume;
use crate::rig::TwoChamberCylinder;

/// Volume laws of chambers A and B.
pub fn volumes(c: &TwoChamberCylinder) -> [Volume; 2] {
    [
        Volume::Chamber { dead: c.dead_volumes[0], area: c.areas[0], stroke: c.stroke, grows: true },
        Volume::Chamber { dead: c.dead_volumes[1], area: c.areas[1], stroke: c.stroke, grows: false },
    ]
}

/// Hydraulic force `A_A·p_A − A_B·p_B` [N].
pub fn force(c: &TwoChamberCylinder, p_a: f64, p_b: f64) -> f64 {
    c.areas[0] * p_a - c.areas[1] * p_b
}

/// Force-balance pressures `(p_A, p_B)` holding `f_load` at rest with the low side at `p_low`.
pub fn equilibrium(c: &TwoChamberCylinder, f_load: f64, p_low: f64) -> (f64, f64) {
    if f_load >= 0.0 {
        ((f_load + c.areas[1] * p_low) / c.areas[0], p_low)
    } else {
        (p_low, (c.areas[0] * p_low - f_load) / c.areas[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::reference::eha;

    #[test]
    fn volumes_and_force() {
        let c = eha().cylinder;
        let [a, b] = volumes(&c);
        assert!((a.at(0.05).0 - (6.8e-5 + 9.07e-4 * 0.05)).abs() < 1e-18);
        assert!((b.at(0.05).0 - (6.9e-5 + 9.07e-4 * 0.15)).abs() < 1e-18);
        let (pa, pb) = equilibrium(&c, 7e3, 10e5);
        assert!((force(&c, pa, pb) - 7e3).abs() < 1e-9);
        let (pa, pb) = equilibrium(&c, -7e3, 10e5);
        assert!((force(&c, pa, pb) + 7e3).abs() < 1e-9 && pa == 10e5);
    }
}
