//! MODEL.md §8: the DEHA, the EHA and the SHA on the 70 s loaded position profile —
//! energy books, leakage accounted independently, tracking and ranking.

use model::circuits::comparison::{run_deha, ActuatorRun};
use model::circuits::eha::run_eha;
use model::circuits::sha::run_sha;
use model::components::{servo_valve, variable_pump};
use model::experiment::{loaded_friction, run_closed_loop, ClosedLoopConfig};
use model::rig::reference::{eha, sha, ufsc};
use model::rig::PressureCompensator;
use std::sync::OnceLock;

struct Runs {
    cfg: ClosedLoopConfig,
    friction: model::rig::Friction,
    deha: ActuatorRun,
    eha: ActuatorRun,
    sha: ActuatorRun,
}

fn runs() -> &'static Runs {
    static R: OnceLock<Runs> = OnceLock::new();
    R.get_or_init(|| {
        let rig = loaded_friction(&ufsc());
        let cfg = ClosedLoopConfig::reference_load(&rig);
        let mut e = eha();
        e.friction = rig.friction;
        let mut s = sha();
        s.friction = rig.friction;
        Runs {
            deha: run_deha(&rig, &cfg).expect("deha"),
            eha: run_eha(&e, &cfg, true).expect("eha"),
            sha: run_sha(&s, &cfg, true).expect("sha"),
            friction: rig.friction,
            cfg,
        }
    })
}

fn print(r: &ActuatorRun) {
    let b = &r.books;
    eprintln!(
        "{}: E_in {:.0} J, E_out {:.0} J, η {:.3}, residual {:.3e} J; losses {:?}; stored {:.1} J; rmse {:.2} mm; steps {}",
        r.name,
        b.e_in,
        b.e_out,
        b.efficiency(),
        b.residual(),
        b.losses,
        b.stored_compression,
        r.x_rmse() * 1e3,
        r.stats.steps
    );
}

#[test]
fn energy_books_close_within_one_percent_for_each_circuit() {
    let r = runs();
    for a in [&r.deha, &r.eha, &r.sha] {
        print(a);
        let b = &a.books;
        assert!(b.residual().abs() < 0.01 * b.e_in, "{}: residual {} of E_in {}", a.name, b.residual(), b.e_in);
        assert!(b.e_in > 0.0 && b.e_out > 0.0);
    }
}

#[test]
fn the_deha_side_is_run_closed_loop_bit_for_bit() {
    let r = runs();
    let rig = loaded_friction(&ufsc());
    let base = run_closed_loop(&rig, &r.cfg).expect("run_closed_loop");
    assert_eq!(base.samples.len(), r.deha.samples.len());
    for (a, b) in base.samples.iter().zip(&r.deha.samples) {
        assert_eq!(a.state.x, b.x);
    }
    assert_eq!(base.energy.e_in, r.deha.books.e_in);
    assert_eq!(base.energy.e_out, r.deha.books.e_out);
}

fn check_tracking(a: &ActuatorRun, reference: &model::experiment::Profile) {
    for h in a.hold_metrics(reference) {
        eprintln!("{}: {h}", a.name);
        assert!(h.steady_state_error.abs() < 2e-3, "{}: {h}", a.name);
    }
}

#[test]
fn each_actuator_runs_the_profile_without_a_trip() {
    let r = runs();
    for a in [&r.deha, &r.eha, &r.sha] {
        assert!(!a.hit_stop(), "{} touched an end stop", a.name);
        assert!(a.max_pressure() < 210e5, "{}: {} Pa", a.name, a.max_pressure());
        assert!(a.x_rmse() < 10e-3, "{}: RMSE {}", a.name, a.x_rmse());
    }
}

#[test]
fn the_deha_and_the_sha_hold_every_position_within_2_mm() {
    let r = runs();
    check_tracking(&r.deha, &r.cfg.reference);
    check_tracking(&r.sha, &r.cfg.reference);
}

/// With the source's K_i = 0.05 1/s the holds end 2.2, 2.8, 1.6 and 3.9 mm off: at rest
/// the pump must replace the leakage k_l·F/A, the proportional error that drives it is
/// e_P = k_l·(F/A)/(D·G·K_p) = 3.5 mm at 7 kN, and an integral time K_p/K_i = 24 s
/// removes only part of it in a 10–15 s hold. The rig's K_i = 0.5 1/s (rigs/eha.toml,
/// marked as an assumption) removes it within a hold; this test fails with the source's.
#[test]
fn the_eha_holds_every_position_within_2_mm() {
    let r = runs();
    check_tracking(&r.eha, &r.cfg.reference);
    // The reason for the assumption, checked: the source's integral gain misses 2 mm.
    let mut e = eha();
    e.friction = r.friction;
    e.controller.k_i = 0.05;
    let source = run_eha(&e, &r.cfg, true).expect("eha with K_i = 0.05");
    let worst = source.hold_metrics(&r.cfg.reference).iter().map(|h| h.steady_state_error.abs()).fold(0.0, f64::max);
    eprintln!("EHA with the source's K_i = 0.05 1/s: worst hold error {:.2} mm", worst * 1e3);
    assert!(worst > 2e-3, "with K_i = 0.05 the worst hold is {:.2} mm", worst * 1e3);
}

#[test]
fn ranking_deha_above_eha_far_above_sha() {
    let r = runs();
    let (d, e, s) = (r.deha.books.efficiency(), r.eha.books.efficiency(), r.sha.books.efficiency());
    assert!(d > e && e > 2.0 * s, "η: DEHA {d}, EHA {e}, SHA {s}");
    assert!(r.sha.books.e_in >= 5.0 * r.deha.books.e_in, "SHA {} vs DEHA {}", r.sha.books.e_in, r.deha.books.e_in);
}

/// ∫ f dt over the ticks (trapezoidal).
fn integrate(t: &[f64], f: &[f64]) -> f64 {
    t.windows(2).zip(f.windows(2)).map(|(t, f)| 0.5 * (t[1] - t[0]) * (f[0] + f[1])).sum()
}

/// ∫ q_leak·(p_s − p_r) dt of both servo valves, from a run's recorded spool
/// positions and supply pressure (the leakage law of `servo_valve`, not the books).
fn servo_leakage_energy(run: &ActuatorRun) -> f64 {
    let p = sha().servo;
    let p_r = run.tank_pressure;
    let t: Vec<f64> = run.samples.iter().map(|s| s.t).collect();
    let power: Vec<f64> = run
        .samples
        .iter()
        .map(|s| {
            let dp = s.nodes[0] - p_r;
            (0..2).map(|v| servo_valve::leakage(&p, s.lags[v], s.nodes[0], p_r, 2000.0).0.q * dp).sum::<f64>()
        })
        .collect();
    integrate(&t, &power)
}

/// ∫ q_leak·(p_s − p_r) dt of the pump's volumetric losses, from a run's recorded
/// displacement and supply pressure (the efficiency map of `variable_pump`).
fn pump_leakage_energy(run: &ActuatorRun) -> f64 {
    let p = sha().pump;
    let t: Vec<f64> = run.samples.iter().map(|s| s.t).collect();
    let power: Vec<f64> = run
        .samples
        .iter()
        .map(|s| {
            let dp = s.nodes[0] - run.tank_pressure;
            variable_pump::flows(&p, s.lags[2], dp).leakage * dp
        })
        .collect();
    integrate(&t, &power)
}

#[test]
fn sha_servo_leakage_is_accounted_independently() {
    let r = runs();
    let e_leak = servo_leakage_energy(&r.sha);
    let booked = r.sha.books.losses.servo_valve_leakage;
    eprintln!("SHA servo leakage: booked {booked:.1} J, from recorded states {e_leak:.1} J");
    assert!((booked - e_leak).abs() < 0.01 * e_leak, "{booked} vs {e_leak}");

    // Switched off. With §8's displacement law the pump's flow follows the position
    // error alone, so the flow the valves no longer leak has nowhere to go but the
    // relief: the input energy does not drop (the books still close).
    let mut s = sha();
    s.friction = r.friction;
    let off = run_sha(&s, &r.cfg, false).expect("sha without leakage");
    eprintln!(
        "SHA (§8 displacement law) without servo leakage: E_in {:.0} J (with: {:.0} J), relief {:.0} J (with: {:.0} J)",
        off.books.e_in, r.sha.books.e_in, off.books.losses.relief, r.sha.books.losses.relief
    );
    assert_eq!(off.books.losses.servo_valve_leakage, 0.0);
    assert!(off.books.residual().abs() < 0.01 * off.books.e_in);
    assert!(off.books.losses.relief > r.sha.books.losses.relief + 0.5 * e_leak, "the leak flow moves to the relief");

    // With a pressure-compensated supply the pump delivers what the circuit draws, so
    // switching the leakage off must lower E_in by the leakage's share, computed from
    // the states of the run with leakage. E_in is the pump's displacement power, so it
    // also drops by the change of the pump's own volumetric loss (it runs at a smaller
    // displacement, where the map's η_v is lower), computed from the states as well.
    // What remains (0.6 %) is the motion itself: with the leakage the pump is near its
    // full flow in fast moves and the supply sags, so the two runs throttle differently.
    s.controller.compensator = Some(PressureCompensator { pressure: 200e5, band: 10e5 });
    let on = run_sha(&s, &r.cfg, true).expect("compensated sha");
    let off = run_sha(&s, &r.cfg, false).expect("compensated sha without leakage");
    let e_leak = servo_leakage_energy(&on);
    let pump_change = pump_leakage_energy(&on) - pump_leakage_energy(&off);
    let drop = on.books.e_in - off.books.e_in;
    let predicted = e_leak + pump_change;
    eprintln!(
        "SHA (compensated, 200 bar) E_in with leakage {:.0} J, without {:.0} J: drop {drop:.0} J; \
         from the states: servo leakage {e_leak:.0} J + pump-loss change {pump_change:.0} J = {predicted:.0} J ({:+.2} %)",
        on.books.e_in,
        off.books.e_in,
        100.0 * (drop / predicted - 1.0)
    );
    for b in [&on.books, &off.books] {
        assert!(b.residual().abs() < 0.01 * b.e_in, "books: {b:?}");
    }
    assert!(e_leak > 0.3 * on.books.e_in, "the leakage is a large share: {e_leak} of {}", on.books.e_in);
    assert!((drop - predicted).abs() < 0.01 * predicted, "drop {drop} J vs predicted {predicted} J");
    assert!(on.x_rmse() < 2.0 * r.sha.x_rmse().max(1e-3), "the compensated SHA tracks");
}

#[test]
fn eha_pump_leakage_is_accounted_independently() {
    let r = runs();
    let p = eha().pump;
    let t: Vec<f64> = r.eha.samples.iter().map(|s| s.t).collect();
    let power: Vec<f64> = r.eha.samples.iter().map(|s| p.leakage * (s.nodes[0] - s.nodes[1]).powi(2)).collect();
    let e_leak = integrate(&t, &power);
    let booked = r.eha.books.losses.pump_leakage;
    assert!((booked - e_leak).abs() < 0.01 * e_leak, "{booked} vs {e_leak}");
    let mut e = eha();
    e.friction = loaded_friction(&ufsc()).friction;
    let off = run_eha(&e, &r.cfg, false).expect("eha without leakage");
    let (on_b, off_b) = (&r.eha.books, &off.books);
    // Without leakage the same motion needs E_in less by the leakage loss: η rises to
    // E_out/(E_in − E_leak).
    let predicted = on_b.e_out / (on_b.e_in - e_leak);
    eprintln!(
        "EHA pump leakage {e_leak:.0} J; η with {:.4}, without {:.4}, predicted {predicted:.4}",
        on_b.efficiency(),
        off_b.efficiency()
    );
    assert!(off_b.efficiency() > on_b.efficiency());
    assert!((off_b.efficiency() - predicted).abs() < 0.1 * (predicted - on_b.efficiency()));
    assert_eq!(off_b.losses.pump_leakage, 0.0);
}
