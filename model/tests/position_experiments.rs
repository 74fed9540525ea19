//! The 70 s position experiments of MODEL.md §7 (no load and loaded) run to the end,
//! follow every step, show the staircase on the ramp, report their metrics, and with
//! the default delay controller never dead-head the pumps at a stop.

use model::experiment::{loaded_friction, run_closed_loop, ClosedLoopConfig, ClosedLoopRun};
use model::rig::reference::ufsc;
use model::rig::Rig;

fn check(name: &str, rig: &Rig, cfg: &ClosedLoopConfig) -> ClosedLoopRun {
    let run = run_closed_loop(rig, cfg).expect("simulation");
    assert_eq!(run.samples.len(), 70_000, "{name}: one sample per tick for 70 s");
    eprintln!("{name}: {} steps, {} selection changes", run.stats.steps, run.selection_changes);
    for m in run.step_metrics(&cfg.reference) {
        eprintln!("  {m}, final {:.4} m", m.final_value);
        assert!(m.start_delay.is_some_and(|d| d < 0.5), "{name}: step at {} s never started", m.t);
        assert!(m.settling_time.is_some(), "{name}: step at {} s never settled", m.t);
        assert!(
            (m.final_value - m.to).abs() < 3e-3,
            "{name}: step at {} s ends {:.4} m from its target",
            m.t,
            m.final_value - m.to
        );
    }
    for h in run.hold_metrics(&cfg.reference) {
        eprintln!("  {h}");
        assert!(h.steady_state_error.abs() < 3e-3, "{name}: hold at {} s: error {} m", h.start, h.steady_state_error);
    }
    eprintln!(
        "  energy in {:.0} J, out {:.0} J, dissipated {:.0} J, efficiency {:.1} %",
        run.energy.e_in,
        run.energy.e_out,
        run.energy.e_diss(),
        100.0 * run.energy.efficiency()
    );
    assert!(run.energy.e_in > 0.0 && run.energy.e_out < run.energy.e_in);

    // Staircase on the ramp (35–45 s): no entry matches the ramp rate, so the rod
    // alternates between moving and stopped while tracking it.
    let ramp: Vec<_> = run.samples.iter().filter(|s| s.state.t >= 35.0 && s.state.t < 45.0).collect();
    let stop_moves = ramp
        .windows(2)
        .filter(|w| w[0].ctrl.chamber_mode.name() == "stop" && w[1].ctrl.chamber_mode.name() != "stop")
        .count();
    eprintln!("  ramp: {stop_moves} stop → move transitions");
    assert!(stop_moves >= 4, "{name}: no staircase on the ramp ({stop_moves} restarts)");
    let worst = ramp.iter().map(|s| (s.ctrl.x_ref - s.state.x).abs()).fold(0.0, f64::max);
    assert!(worst < 0.015, "{name}: ramp tracking error {worst} m");

    // No dead-heading: after every change to stop, the pump line stays below relief.
    let relief = rig.relief.p_set;
    let mut worst_after_stop: f64 = 0.0;
    for (i, w) in run.samples.windows(2).enumerate() {
        if w[1].ctrl.chamber_mode.name() == "stop" && w[0].ctrl.chamber_mode.name() != "stop" {
            let window = &run.samples[i + 1..(i + 400).min(run.samples.len())];
            let pmax = window.iter().map(|s| s.state.p_line).fold(f64::NEG_INFINITY, f64::max);
            worst_after_stop = worst_after_stop.max(pmax);
        }
    }
    eprintln!(
        "  highest pump-line pressure within 400 ms of a stop: {:.1} bar (relief {:.0} bar)",
        worst_after_stop / 1e5,
        relief / 1e5
    );
    assert!(worst_after_stop < relief - 5e5, "{name}: dead-heading at a stop");
    run
}

#[test]
fn no_load_position_experiment() {
    let rig = ufsc();
    let cfg = ClosedLoopConfig::reference_noload(&rig);
    check("position-noload", &rig, &cfg);
}

#[test]
fn loaded_position_experiment() {
    let rig = loaded_friction(&ufsc());
    let cfg = ClosedLoopConfig::reference_load(&rig);
    check("position-load", &rig, &cfg);
}

/// Stop from the full-flow entry through the delay controller; highest pump-line
/// pressure in the 300 ms after the stop command.
fn line_pressure_after_stop(rig: &Rig, lcu_closing: Option<f64>) -> f64 {
    use model::circuits::DehaBench;
    use model::controller::Controller;
    use model::solver::SolverOptions;
    let mut p = rig.controller.clone();
    p.lcu_delay.closing = lcu_closing;
    let mut ctrl = Controller::new(rig, &p);
    let set = ctrl.selector.set.clone();
    let full = set
        .entries
        .iter()
        .filter(|e| e.pumps == 7)
        .map(|e| e.index)
        .find(|&i| set.entries[i].chamber_mode.name() == "F0")
        .unwrap();
    let stop = set.stop_index();
    let mut bench = DehaBench::new(rig, 0.02, 0.0, SolverOptions::default());
    let mut pmax: f64 = 0.0;
    for k in 0..900 {
        let t = k as f64 * 1e-3;
        let cmd = ctrl.step_index(t, if t < 0.5 { full } else { stop });
        bench.command(&cmd);
        bench.advance(t + 1e-3).unwrap();
        if (0.5..0.8).contains(&t) {
            pmax = pmax.max(bench.state().p_line);
        }
    }
    pmax
}

#[test]
fn stop_from_full_flow_does_not_dead_head_with_the_default_delays() {
    let rig = ufsc();
    let relief = rig.relief.p_set;
    let with_default = line_pressure_after_stop(&rig, None);
    let without_hold = line_pressure_after_stop(&rig, Some(0.0));
    eprintln!(
        "pump line after a stop from full flow: {:.1} bar with the default hold, {:.1} bar without",
        with_default / 1e5,
        without_hold / 1e5
    );
    assert!(with_default < relief - 5e5, "dead-heading with the default delay controller");
    // Without the LCU closing hold the slow pump valves are still closed when the LCU
    // shuts: the pump line is driven to the relief setting (the test can fail).
    assert!(without_hold > relief - 5e5);
}
