//! MODEL.md §8: the DEHA, the EHA and the SHA on the 70 s loaded position profile —
//! energy books, leakage accounted independently, tracking and ranking.

use model::circuits::comparison::{run_deha, ActuatorRun};
use model::circuits::eha::run_eha;
use model::circuits::sha::run_sha;
use model::components::servo_valve;
use model::experiment::{loaded_friction, run_closed_loop, ClosedLoopConfig};
use model::rig::reference::{eha, sha, ufsc};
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

#[test]
fn sha_servo_leakage_is_accounted_independently() {
    let r = runs();
    let p = sha().servo;
    let p_r = r.sha.tank_pressure;
    // ∫ q_leak·(p_s − p_r) dt from the recorded spool positions and supply pressure.
    let t: Vec<f64> = r.sha.samples.iter().map(|s| s.t).collect();
    let power: Vec<f64> = r
        .sha
        .samples
        .iter()
        .map(|s| {
            let dp = s.nodes[0] - p_r;
            (0..2).map(|v| servo_valve::leakage(&p, s.lags[v], s.nodes[0], p_r, 2000.0).0.q * dp).sum::<f64>()
        })
        .collect();
    let e_leak = integrate(&t, &power);
    let booked = r.sha.books.losses.servo_valve_leakage;
    eprintln!("SHA servo leakage: booked {booked:.1} J, from recorded states {e_leak:.1} J");
    assert!((booked - e_leak).abs() < 0.01 * e_leak, "{booked} vs {e_leak}");
    let mut s = sha();
    s.friction = loaded_friction(&ufsc()).friction;
    let off = run_sha(&s, &r.cfg, false).expect("sha without leakage");
    eprintln!(
        "SHA without servo leakage: E_in {:.0} J (with: {:.0} J, drop {:.0} J), relief {:.0} J",
        off.books.e_in,
        r.sha.books.e_in,
        r.sha.books.e_in - off.books.e_in,
        off.books.losses.relief
    );
    assert_eq!(off.books.losses.servo_valve_leakage, 0.0);
    assert!(off.books.residual().abs() < 0.01 * off.books.e_in);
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
