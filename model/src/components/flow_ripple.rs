//! Kinematic flow ripple of a gear pump (a virtual rig's effect,
//! [`crate::rig::PumpRipple`]; the model's pumps deliver `D·n` exactly, [`super::pump`]).
//!
//! Each tooth pair in mesh delivers a flow that varies over its mesh period, so an
//! external gear pump of z teeth delivers, to first harmonic,
//!
//! ```text
//! q_th(t) = D·n·(1 + a·sin(z·θ + φ)),      θ = 2π·n·t   (shaft angle),
//! ∂q_th/∂t = D·n·a·z·2π·n·cos(z·θ + φ)
//! ```
//!
//! with relative amplitude `a` (a few per cent for spur gear pumps) and a phase φ
//! per pump (how it sits on the shaft). The mean over a revolution is `D·n` (z whole
//! periods), so the volumetric identification is unaffected on average; the ripple
//! is at `z·n` (110 Hz for z = 11 at 600 rpm) and limits the solver's step.
//! Leakage is subtracted from this as from the steady delivery ([`super::pump`]).

use std::f64::consts::TAU;

/// One pump's ripple.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ripple {
    /// Relative amplitude a [-].
    pub amplitude: f64,
    /// Teeth z [-].
    pub teeth: f64,
    /// Phase φ [rad].
    pub phase: f64,
}

impl Ripple {
    /// `(q_th/(D·n), ∂/∂t of it)` at time t for shaft speed n [rev/s].
    #[inline]
    pub fn factor(&self, speed: f64, t: f64) -> (f64, f64) {
        let w = self.teeth * TAU * speed;
        let (s, c) = (w * t + self.phase).sin_cos();
        (1.0 + self.amplitude * s, self.amplitude * w * c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::circuits::leakage_bench::{LeakageBench, LeakageBenchSetup};
    use crate::rig::reference::ufsc;
    use crate::rig::{Imperfections, PumpLeakage, PumpRipple};
    use crate::solver::SolverOptions;

    #[test]
    fn mean_over_a_revolution_is_one_and_the_peak_is_one_plus_a() {
        let r = Ripple { amplitude: 0.04, teeth: 11.0, phase: 0.7 };
        let n = 10.0;
        let steps = 110_000;
        let dt = 1.0 / n / steps as f64;
        let (mut sum, mut max, mut min) = (0.0, f64::MIN, f64::MAX);
        for k in 0..steps {
            let (f, _) = r.factor(n, (k as f64 + 0.5) * dt);
            sum += f * dt;
            max = max.max(f);
            min = min.min(f);
        }
        assert!((sum * n - 1.0).abs() < 1e-9, "mean {}", sum * n);
        assert!((max - 1.04).abs() < 1e-6 && (min - 0.96).abs() < 1e-6, "{min} {max}");
        let (f0, df) = r.factor(n, 0.0123);
        let h = 1e-8;
        let fd = (r.factor(n, 0.0123 + h).0 - r.factor(n, 0.0123 - h).0) / (2.0 * h);
        assert!((df - fd).abs() < 1e-5 * df.abs().max(1.0), "{f0}: {df} vs {fd}");
    }

    /// On the leakage bench, without leakage, the solver's integral of the pump's
    /// delivery over one revolution is D·n·T (analytic), and its peak a·D·n above D·n.
    #[test]
    fn the_pumps_delivered_volume_over_a_revolution_is_d_times_one_revolution() {
        let mut rig = ufsc();
        rig.pump.pumps[2].leakage = PumpLeakage::Laminar(0.0);
        let imp = Imperfections {
            pump_ripple: Some(PumpRipple { amplitude: 0.04, teeth: 11, phases: vec![0.0, 0.0, 1.3] }),
            ..Imperfections::default()
        };
        let setup = LeakageBenchSetup { volume: 2e-5, valve_gain: 1e-9, tank_pressure: 0.0 };
        let opts = SolverOptions { rtol: 1e-7, ..SolverOptions::default() };
        let mut b = LeakageBench::with_imperfections(&rig, &imp, 2, setup, 50e5, opts);
        let d = rig.pump.pumps[2].displacement;
        let n = rig.pump.speed;
        let rev = 1.0 / n;
        b.advance(rev).unwrap();
        let pump_element = 0;
        let volume = -b.integ.integrals.element_flow[pump_element];
        assert!((volume / d - 1.0).abs() < 1e-6, "{volume} vs {d}");
        // Peak of the delivery over the next revolution.
        let mut peak: f64 = 0.0;
        let mut t = rev;
        while t < 2.0 * rev {
            t += 1e-5;
            b.advance(t).unwrap();
            let q = -b.net.element_flows(b.integ.t, &b.integ.y)[pump_element];
            peak = peak.max(q);
        }
        assert!((peak - 1.04 * d * n).abs() < 1e-3 * d * n, "{peak} vs {}", 1.04 * d * n);
    }
}
