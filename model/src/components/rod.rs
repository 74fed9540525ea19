//! The rod (moving mass with LuGre friction and end stops), MODEL.md §2:
//!
//! ```text
//! M·dv/dt = F_h − F_L − F_fr,   dx/dt = v,
//! F_h = A_A p_A − A_B p_B + A_C p_C − A_D p_D   (the "hydraulic force")
//! ```
//!
//! End stops at 0 and l are ideal inelastic stops: when the rod reaches one it is
//! held there (v = 0, x exactly at the stop, the bristle state frozen) until the net
//! force pulls it back into the stroke. The solver locates the contact time, so x
//! never leaves [0, l] and no stiff penalty spring enters the equations.

use super::lugre::{self, LuGreEval};
use crate::rig::Friction;

/// Where the rod is with respect to its end stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopState {
    /// Moving freely inside the stroke.
    Free,
    /// Held at x = 0.
    AtRetracted,
    /// Held at x = l.
    AtExtended,
}

/// Rod parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Rod {
    /// Moving mass M [kg].
    pub mass: f64,
    /// Stroke l [m].
    pub stroke: f64,
    /// Friction model.
    pub friction: Friction,
}

/// Accelerations and friction of the free rod.
#[derive(Debug, Clone, Copy, Default)]
pub struct RodEval {
    /// dv/dt [m/s²].
    pub accel: f64,
    /// LuGre evaluation (friction force and dz/dt with partials).
    pub lugre: LuGreEval,
}

impl Rod {
    /// Free-rod dynamics for hydraulic force `f_h` and external load `f_load`
    /// (positive opposes forward motion).
    #[inline]
    pub fn eval(&self, v: f64, z: f64, f_h: f64, f_load: f64, last_positive: bool) -> RodEval {
        self.eval_with(&self.friction, v, z, f_h, f_load, last_positive)
    }

    /// As [`Rod::eval`] with the friction parameters `friction` in place of the rod's
    /// own (a virtual rig's friction drift, [`super::friction_drift`]).
    #[inline]
    pub fn eval_with(
        &self,
        friction: &Friction,
        v: f64,
        z: f64,
        f_h: f64,
        f_load: f64,
        last_positive: bool,
    ) -> RodEval {
        let set = lugre::set_for(friction, v, last_positive);
        let lu = lugre::eval(set, v, z);
        RodEval { accel: (f_h - f_load - lu.force) / self.mass, lugre: lu }
    }

    /// True when a rod held at a stop is pulled back into the stroke by the net
    /// force (friction at rest is the bristle force σ0·z).
    pub fn leaves_stop(&self, stop: StopState, z: f64, f_h: f64, f_load: f64, last_positive: bool) -> bool {
        let set = lugre::set_for(&self.friction, 0.0, last_positive);
        let net = f_h - f_load - set.sigma0 * z;
        match stop {
            StopState::Free => true,
            StopState::AtRetracted => net > 0.0,
            StopState::AtExtended => net < 0.0,
        }
    }
}
