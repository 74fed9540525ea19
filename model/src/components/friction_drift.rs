//! Friction that drifts as the oil warms over a run (a virtual rig's effect,
//! [`crate::rig::FrictionDrift`]; the model's LuGre parameters are constant,
//! [`super::lugre`]). Each of F_C, F_S and σ2, in both directions, moves from its
//! cold value X0 toward `X0·(1 + d_X)` as a first-order warm-up:
//!
//! ```text
//! X(t) = X0·(1 + d_X·(1 − exp(−t/τ))),    t = time since the virtual rig started
//! ```
//!
//! (viscosity falls with temperature: σ2 by a quarter, the Coulomb and breakaway
//! levels by a few per cent, over minutes). σ0, σ1, v_s and α are unchanged. The
//! solver sees friction as an explicit function of time; its ∂/∂t is left out of
//! the Rosenbrock stage (|dX/dt| ≤ |d_X|·X0/τ, below 1e-3·X0 per second: far below
//! anything the step control would notice).

use crate::rig::{Friction, FrictionDrift, LuGreSet};

/// The relative factor `1 + d·(1 − exp(−t/τ))`.
#[inline]
pub fn factor(d: f64, tau: f64, t: f64) -> f64 {
    1.0 + d * (1.0 - (-t / tau).exp())
}

/// The friction parameters at circuit time `t` (the rig's time is
/// `drift.elapsed_at_start + t`).
#[inline]
pub fn at(drift: &FrictionDrift, cold: &Friction, t: f64) -> Friction {
    let tr = (drift.elapsed_at_start + t).max(0.0);
    let set = |s: &LuGreSet| LuGreSet {
        f_c: s.f_c * factor(drift.f_c, drift.tau, tr),
        f_s: s.f_s * factor(drift.f_s, drift.tau, tr),
        sigma2: s.sigma2 * factor(drift.sigma2, drift.tau, tr),
        ..*s
    };
    Friction { positive: set(&cold.positive), negative: set(&cold.negative) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::circuits::friction_bench::{FrictionBench, FrictionBenchSetup};
    use crate::components::lugre;
    use crate::rig::reference::ufsc;
    use crate::rig::Imperfections;
    use crate::solver::SolverOptions;

    const DRIFT: FrictionDrift =
        FrictionDrift { f_c: -0.06, f_s: -0.06, sigma2: -0.25, tau: 150.0, elapsed_at_start: 0.0 };

    #[test]
    fn parameters_follow_the_warm_up_law() {
        let cold = ufsc().friction;
        for t in [0.0, 10.0, 150.0, 600.0] {
            let f = at(&DRIFT, &cold, t);
            let e = 1.0 - (-t / 150.0f64).exp();
            for (w, c) in [(f.positive, cold.positive), (f.negative, cold.negative)] {
                assert!((w.sigma2 - c.sigma2 * (1.0 - 0.25 * e)).abs() < 1e-9 * c.sigma2);
                assert!((w.f_c - c.f_c * (1.0 - 0.06 * e)).abs() < 1e-9 * c.f_c);
                assert!((w.f_s - c.f_s * (1.0 - 0.06 * e)).abs() < 1e-9 * c.f_s);
                assert_eq!((w.sigma0, w.sigma1, w.v_s, w.alpha), (c.sigma0, c.sigma1, c.v_s, c.alpha));
            }
        }
        // One time constant in: 63.2 % of the way.
        let f = at(&DRIFT, &cold, 150.0);
        assert!((f.positive.sigma2 / cold.positive.sigma2 - (1.0 - 0.25 * 0.632_120_558_8)).abs() < 1e-9);
        // The rig's clock, not the circuit's: a circuit built 100 s in starts warm.
        let later = FrictionDrift { elapsed_at_start: 100.0, ..DRIFT };
        assert_eq!(at(&later, &cold, 50.0), at(&DRIFT, &cold, 150.0));
    }

    /// The rod on the friction bench sees the drifted friction: its acceleration at a
    /// given (v, z, p) equals the LuGre law with the parameters of that time.
    #[test]
    fn the_bench_rod_feels_the_friction_of_the_time() {
        let rig = ufsc();
        let imp = Imperfections { friction_drift: Some(DRIFT), ..Imperfections::default() };
        let b = FrictionBench::with_imperfections(
            &rig,
            &imp,
            FrictionBenchSetup { supply_k: 1e-7 },
            0.1,
            20e5,
            SolverOptions::default(),
        );
        let ri = b.net.rod_index().unwrap();
        let mut y = b.integ.y.clone();
        y[ri + 1] = 0.03;
        y[ri + 2] = 1e-5;
        let fh = b.net.hydraulic_force(&y);
        let mut f = vec![0.0; y.len()];
        let mut s = b.net.scratch();
        for t in [0.0, 200.0] {
            b.net.eval(t, &y, &mut f, None, None, None, &mut s);
            let fr = at(&DRIFT, &rig.friction, t);
            let want = (fh - lugre::eval(&fr.positive, 0.03, 1e-5).force) / rig.mass;
            assert!((f[ri + 1] - want).abs() < 1e-9 * want.abs().max(1.0), "t {t}: {} vs {want}", f[ri + 1]);
        }
    }
}
