//! Open loop, friction and leakage off: every moving entry of the velocity set moves
//! the rod at q_S / A_e, and the supplied chambers' pressure matches the force
//! balance of MODEL.md §3.

use model::circuits::DehaBench;
use model::rig::reference::ufsc;
use model::rig::{PumpLeakage, Rig};
use model::solver::SolverOptions;
use model::velocity_set::VelocitySet;

fn frictionless() -> Rig {
    let mut rig = ufsc();
    for s in [&mut rig.friction.positive, &mut rig.friction.negative] {
        s.f_c = 0.0;
        s.f_s = 0.0;
        s.sigma1 = 0.0;
        s.sigma2 = 0.0;
        // g(v) = 0 would divide by zero: a vanishing Coulomb level instead.
        s.f_c = 1e-6;
        s.f_s = 1e-6;
    }
    rig.cylinder.leakage = [0.0; 3];
    for p in &mut rig.pump.pumps {
        p.leakage = PumpLeakage::Laminar(0.0);
    }
    rig.tank_pressure = 10e5;
    rig
}

#[test]
fn every_moving_entry_reaches_its_nominal_velocity_and_force_balance() {
    let rig = frictionless();
    let set = VelocitySet::from_rig(&rig);
    let load = 5e3;
    let mut checked = 0;
    let (mut worst_v, mut worst_p): (f64, f64) = (0.0, 0.0);
    for e in set.entries.iter().filter(|e| !e.is_stop()) {
        let dir = e.chamber_mode.direction();
        let x0 = if dir > 0.0 { 0.01 } else { 0.19 };
        // The load opposes the motion.
        let f_l = dir * load;
        let mut bench = DehaBench::new(&rig, x0, f_l, SolverOptions::default());
        bench.command(&e.valve_commands());
        // Pump valves need ≈ 96 ms to close; then let the transient decay.
        let (t_a, t_b) = (0.35, 0.45);
        bench.advance(t_a).unwrap();
        let xa = bench.state().x;
        bench.advance(t_b).unwrap();
        let s = bench.state();
        let v = (s.x - xa) / (t_b - t_a);
        let rel = (v - e.velocity).abs() / e.velocity.abs();
        worst_v = worst_v.max(rel);
        assert!(
            rel < 0.005,
            "entry {} {} {}: v = {v:.5} m/s, nominal {:.5} ({:.3} %)",
            e.index,
            e.chamber_mode.name(),
            e.pump_label(),
            e.velocity,
            rel * 100.0
        );

        // Force balance (MODEL.md §3): p_W = (F_L + (A_ret)·p_ret) / A_ef, with the
        // simulated return-chamber pressure in place of p_T. The "supplied pressure"
        // is the area-weighted pressure of the chambers on the pump line.
        let m = e.chamber_mode;
        let a = |c: model::Chamber| rig.cylinder.area(c);
        let p = |c: model::Chamber| s.p_chambers[c as usize];
        let sign = |c: model::Chamber| if c.grows_forward() == (dir > 0.0) { 1.0 } else { -1.0 };
        let a_ef: f64 = m.pump_line_chambers().iter().map(|&c| sign(c) * a(c)).sum();
        let p_supplied: f64 = m.pump_line_chambers().iter().map(|&c| sign(c) * a(c) * p(c)).sum::<f64>() / a_ef;
        let ret_force: f64 = m.tank_chambers().iter().map(|&c| a(c) * p(c)).sum();
        let p_w = (load + ret_force) / a_ef;
        assert!((a_ef - e.area).abs() < 1e-12);
        let relp = (p_supplied - p_w).abs() / p_w;
        worst_p = worst_p.max(relp);
        assert!(
            relp < 0.01,
            "entry {}: supplied {:.2} bar, force balance {:.2} bar",
            e.index,
            p_supplied / 1e5,
            p_w / 1e5
        );
        checked += 1;
    }
    eprintln!("worst velocity error {:.4} %, worst force-balance error {:.4} %", worst_v * 100.0, worst_p * 100.0);
    assert_eq!(checked, 42);
}
