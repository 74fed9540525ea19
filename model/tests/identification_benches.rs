//! The four identification benches reproduce the physics they are built to measure.

use model::circuits::flow_bench::{FlowBench, FlowBenchSetup};
use model::circuits::friction_bench::{FrictionBench, FrictionBenchSetup};
use model::circuits::leakage_bench::{LeakageBench, LeakageBenchSetup};
use model::circuits::timing_bench::{TimingBench, TimingBenchSetup};
use model::components::lugre::steady_state_force;
use model::rig::reference::ufsc;
use model::rig::{PumpLeakage, ReliefParams, Valve};
use model::solver::SolverOptions;

#[test]
fn friction_bench_steady_force_is_the_friction_curve() {
    let rig = ufsc();
    let (a_f, a_b) = (rig.area_forward(), rig.area_backward());
    for &(dir, df) in &[(1.0, 1200.0), (1.0, 3000.0), (-1.0, 1000.0), (-1.0, 2500.0)] {
        let x0 = if dir > 0.0 { 0.02 } else { 0.18 };
        let p0 = 30e5;
        let mut b = FrictionBench::new(&rig, FrictionBenchSetup { supply_k: 2e-7 }, x0, p0, SolverOptions::default());
        let p_bd = p0 * a_f / a_b;
        // Driving force df in the direction of motion.
        let (pac, pbd) = if dir > 0.0 { (p0 + df / a_f, p_bd) } else { (p0, p_bd + df / a_b) };
        b.set_pressures(pac, pbd);
        b.advance(0.4).unwrap();
        let s = b.state();
        assert!(!s.at_stop && s.v * dir > 0.0, "rod must be sliding: {s:?}");
        let want = steady_state_force(&rig.friction, s.v);
        assert!((s.f_h - want).abs() < 0.01 * want.abs(), "v {:.4}: F_h {:.1} vs friction {:.1}", s.v, s.f_h, want);
    }
}

#[test]
fn flow_bench_pressure_drop_follows_the_orifice_law_in_both_directions() {
    let rig = ufsc();
    let setup = FlowBenchSetup { port_volume: 1e-5, return_k: 2e-6, tank_pressure: 0.0 };
    for valve in [Valve::PA, Valve::RC, Valve::P1] {
        let p = rig.valve(valve);
        for forward in [true, false] {
            let mut b = FlowBench::new(&rig, valve, forward, setup, SolverOptions::default());
            let q = 2.0e-4;
            b.set_flow(q);
            b.advance(0.2).unwrap();
            let s = b.state();
            let dp = if forward { s.p_v1 - s.p_v2 } else { s.p_v2 - s.p_v1 };
            let k_v = if forward { p.c_d12 } else { p.c_d21 }
                * std::f64::consts::PI
                * p.d
                * p.x_vmax
                * p.f
                * (2.0 / rig.fluid.density).sqrt();
            let k_meas = q / dp.sqrt();
            assert!((k_meas - k_v).abs() < 1e-3 * k_v, "{} {forward}: k_v {k_meas:e} vs {k_v:e}", valve.name());
            assert!((s.q_valve.abs() - q).abs() < 1e-6 * q);
        }
    }
}

#[test]
fn timing_bench_switches_between_bypass_and_valve_pressure() {
    let rig = ufsc();
    let q = 0.7 * 20.0 / 60_000.0; // 70 % of the 20 L/min rating
    let bypass = ReliefParams { p_set: 40e5, k: 1e-9 };
    let setup = TimingBenchSetup { volume: 5e-5, flow: q, bypass, tank_pressure: 0.0 };
    let mut b = TimingBench::new(&rig, Valve::PA, setup, SolverOptions::default());
    b.advance(0.3).unwrap();
    let closed = b.p_v1();
    assert!((closed - (40e5 + q / 1e-9)).abs() < 0.01 * closed, "closed level {closed}");
    b.command(true);
    b.advance(0.5).unwrap();
    let open = b.p_v1();
    let k_v = rig.valve(Valve::PA).k_v(true, rig.fluid.density);
    assert!((open - (q / k_v).powi(2)).abs() < 0.01 * open, "open level {open} vs {}", (q / k_v).powi(2));
}

#[test]
fn leakage_bench_delivers_displacement_flow_minus_leakage() {
    let mut rig = ufsc();
    let k = 2.5e-13;
    rig.pump.pumps[0].leakage = PumpLeakage::Laminar(k);
    let setup = LeakageBenchSetup { volume: 2e-5, valve_gain: 1e-9, tank_pressure: 0.0 };
    for p_set in [20e5, 60e5, 100e5] {
        let mut b = LeakageBench::new(&rig, 0, setup, p_set, SolverOptions::default());
        b.advance(0.5).unwrap();
        let p = b.outlet_pressure();
        let want = rig.pump_flow(0) - k * p;
        assert!((b.delivered_flow() - want).abs() < 1e-6 * want, "{p_set}: {} vs {want}", b.delivered_flow());
        assert!((p - p_set).abs() < 0.5e5);
    }
    // Volumetric efficiency ≈ 0.9 at 100 bar for this k (the virtual rig's assumption).
    let eta = 1.0 - k * 100e5 / rig.pump_flow(0);
    assert!((eta - 0.9).abs() < 0.01);
}
