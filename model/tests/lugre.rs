//! LuGre friction against its analytic steady state and its pre-sliding behaviour.

use model::circuits::friction_bench::{FrictionBench, FrictionBenchSetup};
use model::components::lugre;
use model::rig::reference::ufsc;
use model::solver::SolverOptions;

/// Steady-state LuGre force written out independently of the model code.
fn steady(f_s: f64, f_c: f64, v_s: f64, alpha: f64, sigma2: f64, v: f64) -> f64 {
    v.signum() * (f_c + (f_s - f_c) * (-(v.abs() / v_s).powf(alpha)).exp()) + sigma2 * v
}

#[test]
fn constant_velocity_gives_the_steady_state_force_both_directions() {
    let rig = ufsc();
    for &v in &[-0.12, -0.05, -0.01, -0.002, 0.001, 0.004, 0.03, 0.08, 0.137] {
        let set = if v > 0.0 { rig.friction.positive } else { rig.friction.negative };
        // Drive the bristle state at constant v with implicit Euler; its fixed point is
        // the exact steady state whatever the step, 20 s ≫ the slowest time constant.
        let mut z = 0.0;
        let dt = 1e-4;
        for _ in 0..200_000 {
            let e = lugre::eval(&set, v, z);
            // z+ = z + dt·(v − a·z+), a = σ0|v|/g
            let a = -e.dzdot_dz;
            z = (z + dt * v) / (1.0 + dt * a);
        }
        let f = lugre::eval(&set, v, z).force;
        let want = steady(set.f_s, set.f_c, set.v_s, set.alpha, set.sigma2, v);
        eprintln!("v = {v:+.3} m/s: relative error {:.2e}", (f - want).abs() / want.abs());
        assert!((f - want).abs() <= 1e-3 * want.abs(), "v = {v}: {f} N vs {want} N");
        assert!((lugre::steady_state_force(&rig.friction, v) - want).abs() < 1e-9 * want.abs());
    }
}

#[test]
fn force_below_breakaway_gives_presliding_only() {
    let rig = ufsc();
    let setup = FrictionBenchSetup { supply_k: 3e-7 };
    let p0 = 20e5;
    // Balance the unequal areas first: F_h = 0.
    let (a_f, a_b) = (rig.area_forward(), rig.area_backward());
    let p_bd = p0 * a_f / a_b;
    for &sign in &[1.0, -1.0] {
        let mut bench = FrictionBench::new(&rig, setup, 0.1, p0, SolverOptions::default());
        bench.set_pressures(p0, p_bd);
        bench.advance(0.2).unwrap();
        let x_rest = bench.state().x;
        let set = if sign > 0.0 { rig.friction.positive } else { rig.friction.negative };
        let f = sign * 0.5 * set.f_s;
        // Apply the force slowly (quasi-static), 0.2 → 1.2 s, then hold.
        for k in 1..=1000 {
            let r = k as f64 / 1000.0;
            bench.set_pressures(p0 + r * f.max(0.0) / a_f, p_bd + r * (-f).max(0.0) / a_b);
            bench.advance(0.2 + r).unwrap();
        }
        bench.advance(1.5).unwrap();
        let x1 = bench.state();
        bench.advance(3.5).unwrap();
        let x3 = bench.state();
        let disp = x1.x - x_rest;
        // Pre-sliding: the bristles carry the applied force, z = F/σ0. Loaded
        // quasi-statically from rest, dz/dx = 1 − σ0·z/F_S, so the rod moves
        // x = −(F_S/σ0)·ln(1 − F/F_S) — F/σ0 to first order (1.39 × F/σ0 at F = F_S/2).
        let expected = -sign * set.f_s / set.sigma0 * (1.0 - x1.f_h.abs() / set.f_s).ln();
        eprintln!("F = {f:.1} N: displacement {disp:e} m, F/σ0 = {expected:e} m");
        assert!((x1.f_h - f).abs() < 0.02 * f.abs(), "force {} vs {f}", x1.f_h);
        assert!((disp - expected).abs() < 0.03 * expected.abs(), "pre-sliding {disp:e} m, expected {expected:e} m");
        // Of the order of F/σ0 (micrometres, not a slide): between 1 and 1.5 times it.
        let ratio = disp / (x1.f_h / set.sigma0);
        assert!((1.0..1.5).contains(&ratio), "displacement {ratio} × F/σ0");
        assert!((x3.x - x1.x).abs() < 1e-7, "drift {:e} m in 2 s", x3.x - x1.x);
        assert!(x3.v.abs() < 1e-6);
    }
}
