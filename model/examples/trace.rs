//! Print a trace of a reference experiment (debugging aid):
//! `cargo run --release -p model --example trace -- noload|load T0 T1 [every_ms]`.
use model::experiment::{loaded_friction, run_closed_loop, ClosedLoopConfig};
use model::rig::reference::ufsc;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let load = a.get(1).is_some_and(|s| s == "load");
    let t0: f64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(9.9);
    let t1: f64 = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(11.0);
    let every: usize = a.get(4).and_then(|s| s.parse().ok()).unwrap_or(10);
    let (rig, mut cfg) = if load {
        let r = loaded_friction(&ufsc());
        let c = ClosedLoopConfig::reference_load(&r);
        (r, c)
    } else {
        let r = ufsc();
        let c = ClosedLoopConfig::reference_noload(&r);
        (r, c)
    };
    cfg.duration = t1;
    let run = run_closed_loop(&rig, &cfg).unwrap();
    println!("t x_ref x v u1 idx mode pumps pA pB pC pD p1 p2 p3 pS cmds");
    for (k, s) in run.samples.iter().enumerate() {
        if s.state.t < t0 || k % every != 0 {
            continue;
        }
        let c: String = s.ctrl.commands.iter().map(|&b| if b { '1' } else { '0' }).collect();
        println!(
            "{:.3} {:.4} {:.4} {:+.4} {:+.4} {} {} {} {:.1} {:.1} {:.1} {:.1} {:.1} {:.1} {:.1} {:.1} {}",
            s.state.t,
            s.ctrl.x_ref,
            s.state.x,
            s.state.v,
            s.ctrl.u1,
            s.ctrl.index,
            s.ctrl.chamber_mode.name(),
            s.ctrl.pumps,
            s.state.p_chambers[0] / 1e5,
            s.state.p_chambers[1] / 1e5,
            s.state.p_chambers[2] / 1e5,
            s.state.p_chambers[3] / 1e5,
            s.state.p_pumps[0] / 1e5,
            s.state.p_pumps[1] / 1e5,
            s.state.p_pumps[2] / 1e5,
            s.state.p_line / 1e5,
            c
        );
    }
    eprintln!("steps {:?}", run.stats);
}
