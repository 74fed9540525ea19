//! Simulation speed and convergence of the model on the 70 s loaded position
//! experiment (MODEL.md §7) with the documented UFSC rig.
//!
//! Prints a human summary on stderr and, as the last line on stdout, one JSON object:
//! `{"experiment":"position-load","simulated_s":70.0,"wall_s":..,"realtime_factor":..,
//!   "refinement":{"x_rms_m":..,"p_rms_pa":..}}`.
//!
//! The convergence study reruns the experiment with the tolerance halved and compares position and chamber pressures sample by sample.
//! `--quick` simulates 10 s instead of 70 (for smoke tests).

use model::circuits::DehaBench;
use model::controller::Controller;
use model::experiment::{loaded_friction, run_closed_loop, ClosedLoopConfig, ClosedLoopRun};
use model::rig::reference::ufsc;
use model::solver::rk4_advance;
use std::time::Instant;

fn rms_diff(a: &ClosedLoopRun, b: &ClosedLoopRun) -> (f64, f64) {
    let n = a.samples.len().min(b.samples.len());
    let (mut sx, mut sp) = (0.0, 0.0);
    for i in 0..n {
        let (sa, sb) = (&a.samples[i].state, &b.samples[i].state);
        sx += (sa.x - sb.x).powi(2);
        for c in 0..4 {
            sp += (sa.p_chambers[c] - sb.p_chambers[c]).powi(2);
        }
    }
    ((sx / n as f64).sqrt(), (sp / (4 * n) as f64).sqrt())
}

/// Baseline: the same closed loop with explicit RK4 at a fixed step over `span`
/// seconds. Returns (wall seconds, x RMS difference against the ROS2 run, or None if
/// the explicit method blew up).
fn rk4_baseline(
    rig: &model::Rig,
    cfg: &ClosedLoopConfig,
    reference: &ClosedLoopRun,
    span: f64,
    h: f64,
) -> (f64, Option<f64>) {
    let mut rig = rig.clone();
    if let Some(p) = cfg.tank_pressure {
        rig.tank_pressure = p;
    }
    let mut bench = DehaBench::new(&rig, cfg.reference.initial, cfg.load.value(0.0), cfg.solver);
    let mut ctrl = Controller::new(&rig, &cfg.controller);
    let (mut t, mut y) = (0.0, bench.integ.y.clone());
    let ri = bench.net.rod_index().expect("rod");
    let dt = cfg.controller.period;
    let n = (span / dt).round() as usize;
    let mut sx = 0.0;
    let t0 = Instant::now();
    for k in 0..n {
        let tk = k as f64 * dt;
        bench.net.load_force = cfg.load.value(tk);
        let out = ctrl.step(tk, cfg.reference.value(tk), y[ri]);
        let tnow = t;
        for (v, &c) in bench.net.valves.iter_mut().zip(out.commands.iter()) {
            v.command(tnow, c);
        }
        sx += (y[ri] - reference.samples[k].state.x).powi(2);
        if rk4_advance(&mut bench.net, &mut t, &mut y, (k + 1) as f64 * dt, h).is_err() || !y[ri].is_finite() {
            return (t0.elapsed().as_secs_f64(), None);
        }
    }
    (t0.elapsed().as_secs_f64(), Some((sx / n as f64).sqrt()))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let rtol: Option<f64> =
        args.iter().position(|a| a == "--rtol").and_then(|i| args.get(i + 1)).and_then(|s| s.parse().ok());
    let rig = loaded_friction(&ufsc());
    let mut cfg = ClosedLoopConfig::reference_load(&rig);
    if let Some(r) = rtol {
        cfg.solver.rtol = r;
    }
    if quick {
        cfg.duration = 10.0;
    }
    // Warm-up (page faults, caches) on a short run, then the timed run.
    let mut warm = cfg.clone();
    warm.duration = 1.0;
    run_closed_loop(&rig, &warm).expect("warm-up run");

    let t0 = Instant::now();
    let run = run_closed_loop(&rig, &cfg).expect("simulation failed");
    let wall = t0.elapsed().as_secs_f64();
    let rtf = cfg.duration / wall;

    let mut fine = cfg.clone();
    fine.solver.rtol /= 2.0;
    let t1 = Instant::now();
    let run_fine = run_closed_loop(&rig, &fine).expect("refined simulation failed");
    let wall_fine = t1.elapsed().as_secs_f64();
    let (x_rms, p_rms) = rms_diff(&run, &run_fine);

    // Baseline: explicit RK4 over the first 12 s (the first step and its hold).
    let span = 12.0f64.min(cfg.duration);
    let mut short = cfg.clone();
    short.duration = span;
    let ts = Instant::now();
    run_closed_loop(&rig, &short).expect("short run");
    let ros2_wall_span = ts.elapsed().as_secs_f64();
    let mut baseline = Vec::new();
    for h in [100e-6, 50e-6, 20e-6] {
        let (w, dx) = rk4_baseline(&rig, &cfg, &run, span.min(cfg.duration), h);
        baseline.push((h, w, dx));
    }

    // The comparison actuators (MODEL.md §8) on the same reference and load schedule.
    let mut others = Vec::new();
    for name in ["SHA", "EHA"] {
        let t0 = Instant::now();
        let r = match name {
            "SHA" => model::circuits::sha::run_sha(&model::rig::reference::sha(), &cfg, true),
            _ => model::circuits::eha::run_eha(&model::rig::reference::eha(), &cfg, true),
        }
        .expect("comparison actuator run failed");
        others.push((name, t0.elapsed().as_secs_f64(), r));
    }

    let st = run.stats;
    eprintln!("position-load, {} s simulated, documented UFSC rig (loaded friction)", cfg.duration);
    eprintln!(
        "  rtol {:.0e}: wall {:.3} s, real-time factor {:.0}x; {} steps ({:.1} per ms), {} rejected, {} Jacobians, {} stop contacts",
        cfg.solver.rtol,
        wall,
        rtf,
        st.steps,
        st.steps as f64 / (cfg.duration * 1e3),
        st.rejected,
        st.jacobians,
        st.stop_contacts
    );
    eprintln!(
        "  rtol {:.0e}: wall {:.3} s ({} steps); difference x {:.2e} m RMS, chamber p {:.3} bar RMS",
        fine.solver.rtol,
        wall_fine,
        run_fine.stats.steps,
        x_rms,
        p_rms / 1e5
    );
    eprintln!(
        "  energy: in {:.0} J, out {:.0} J, efficiency {:.1} %; max pump-line pressure {:.1} bar; {} selection changes",
        run.energy.e_in,
        run.energy.e_out,
        100.0 * run.energy.efficiency(),
        run.max_line_pressure / 1e5,
        run.selection_changes
    );
    for (h, w, dx) in &baseline {
        match dx {
            Some(dx) => eprintln!(
                "  baseline explicit RK4, h = {:.0} µs, first {span} s: wall {:.3} s = {:.1}x the ROS2 time for the same span; x differs {:.1e} m RMS",
                h * 1e6, w, w / ros2_wall_span, dx
            ),
            None => eprintln!("  baseline explicit RK4, h = {:.0} µs: unstable (blew up after {:.3} s wall)", h * 1e6, w),
        }
    }
    for m in run.step_metrics(&cfg.reference) {
        eprintln!("  {m}");
    }
    for h in run.hold_metrics(&cfg.reference) {
        eprintln!("  {h}");
    }
    for (name, w, r) in &others {
        eprintln!(
            "{name} (MODEL.md §8), same profile: wall {w:.3} s, real-time factor {:.0}x; {} steps, {} rejected; \
             E_in {:.0} J, efficiency {:.1} %, x RMSE {:.2} mm",
            cfg.duration / w,
            r.stats.steps,
            r.stats.rejected,
            r.books.e_in,
            100.0 * r.books.efficiency(),
            r.x_rmse() * 1e3
        );
    }
    let others_json: Vec<String> = others
        .iter()
        .map(|(name, w, _)| {
            format!("\"{}\":{{\"wall_s\":{w:.4},\"realtime_factor\":{:.1}}}", name.to_lowercase(), cfg.duration / w)
        })
        .collect();
    println!(
        "{{\"experiment\":\"position-load\",\"simulated_s\":{:.1},\"wall_s\":{:.4},\"realtime_factor\":{:.1},\"refinement\":{{\"x_rms_m\":{:.3e},\"p_rms_pa\":{:.1}}},{}}}",
        cfg.duration,
        wall,
        rtf,
        x_rms,
        p_rms,
        others_json.join(",")
    );
}
