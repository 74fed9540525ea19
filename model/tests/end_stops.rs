//! Running into either end stop at full velocity.

use model::circuits::DehaBench;
use model::rig::reference::ufsc;
use model::solver::SolverOptions;
use model::velocity_set::VelocitySet;

#[test]
fn full_speed_into_both_stops_stays_finite_inside_and_below_relief() {
    let rig = ufsc();
    let set = VelocitySet::from_rig(&rig);
    let fastest_fwd = set.entries.last().unwrap().clone();
    let fastest_bwd = set.entries.first().unwrap().clone();
    let bound = rig.relief.p_set + 3.0 * rig.pump_flow(2) / rig.relief.k + 2e5;
    for (entry, x0) in [(fastest_fwd, 0.15), (fastest_bwd, 0.05)] {
        let mut bench = DehaBench::new(&rig, x0, 0.0, SolverOptions::default());
        bench.command(&entry.valve_commands());
        let mut hit = false;
        for k in 1..=2000 {
            bench.advance(k as f64 * 1e-3).unwrap();
            let s = bench.state();
            let all = s.p_chambers.iter().chain(s.p_pumps.iter()).chain([s.p_line].iter()).copied().collect::<Vec<_>>();
            assert!(s.x.is_finite() && s.v.is_finite() && all.iter().all(|p| p.is_finite()), "NaN at {} s", s.t);
            assert!((0.0..=rig.cylinder.stroke).contains(&s.x), "x = {} outside the stroke", s.x);
            for p in &all {
                assert!(
                    *p <= bound,
                    "pressure {:.1} bar above relief bound {:.1} bar at {} s",
                    p / 1e5,
                    bound / 1e5,
                    s.t
                );
            }
            hit |= s.at_stop;
        }
        eprintln!(
            "{}: stop reached, x = {:.6} m, highest chamber/line pressure {:.1} bar (bound {:.1} bar)",
            entry.chamber_mode.name(),
            bench.state().x,
            bench.state().p_chambers.iter().chain([bench.state().p_line].iter()).fold(0.0f64, |a, b| a.max(*b)) / 1e5,
            bound / 1e5
        );
        assert!(hit, "{}: the rod never reached the stop", entry.chamber_mode.name());
        assert!(bench.integ.stats.stop_contacts >= 1);
    }
}

#[test]
fn dynamic_check_valves_everywhere_run_and_stay_one_way() {
    // The virtual rig uses lagged poppets; every check valve dynamic must still run.
    let mut rig = ufsc();
    rig.pump_check.dynamic = Some((314.15, 0.7));
    rig.anticavitation_check.dynamic = Some((314.15, 0.7));
    let set = VelocitySet::from_rig(&rig);
    let e = set.entries.iter().find(|e| e.chamber_mode.name() == "F0" && e.pumps == 1).unwrap();
    let mut bench = DehaBench::new(&rig, 0.05, 0.0, SolverOptions::default());
    assert_eq!(bench.net.state_len(), 11 + 2 * 7);
    bench.command(&e.valve_commands());
    bench.advance(0.6).unwrap();
    let s = bench.state();
    assert!(s.x > 0.051 && s.v > 0.0, "{s:?}");
    let q = bench.net.element_flows(bench.time(), &bench.integ.y);
    for (el, q) in bench.net.elements.iter().zip(q) {
        if el.name.starts_with("check") || el.name.starts_with("anti") {
            assert!(q >= 0.0, "{} passes reverse flow {q}", el.name);
        }
    }
}

/// A rod pressed on its retracted stop, then driven forward hard: released at the
/// instant the force turns, its bristles (still carrying the force that pressed it on
/// the stop) relax faster than it moves and it falls straight back on the stop. The
/// integrator used to repeat that contact and release at one time forever (the friction
/// map on a bench with entrained air hung); now the rod is held for one step and leaves
/// the stop when the force really pushes it off. Independent check: once free it moves
/// forward at a velocity the supply restrictions allow.
#[test]
fn a_rod_pressed_on_its_stop_and_driven_off_it_leaves_without_stalling_the_integrator() {
    use model::circuits::friction_bench::{FrictionBench, FrictionBenchSetup};
    use model::rig::{EntrainedAir, Imperfections};
    let mut rig = ufsc();
    for set in [&mut rig.friction.positive, &mut rig.friction.negative] {
        set.sigma0 = 3e6;
    }
    let imp = Imperfections {
        entrained_air: Some(EntrainedAir { fraction: 0.005, polytropic_exponent: 1.4, atmospheric_pressure: 1.013e5 }),
        ..Default::default()
    };
    let setup = FrictionBenchSetup { supply_k: 2e-7 };
    let mut b = FrictionBench::with_imperfections(&rig, &imp, setup, 0.0201, 0.0, SolverOptions::default());
    let a = rig.cylinder.areas;
    let (a_ac, a_bd, back) = (a[0] + a[2], a[1] + a[3], 5e5);
    // 2000 N backward: the rod runs onto the retracted stop and stays there.
    b.set_pressures(back, (2000.0 + back * a_ac) / a_bd);
    let mut t = 0.0;
    for _ in 0..300 {
        t += 1e-3;
        b.advance(t).unwrap();
    }
    assert!(b.state().at_stop && b.state().x.abs() < 1e-9, "{:?}", b.state());
    // 6 kN forward.
    b.set_pressures((6000.0 + back * a_bd) / a_ac, back);
    for _ in 0..50 {
        t += 1e-3;
        b.advance(t).unwrap_or_else(|e| panic!("at {t:.3} s: {e}"));
    }
    let s = b.state();
    assert!(!s.at_stop && s.x > 1e-3 && s.v > 0.05, "the rod left the stop and moves forward: {s:?}");
}
