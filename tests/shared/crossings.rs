//! The noise-free 10 %/90 % crossing times of a valve on the daemon's valve-timing
//! bench, the reference the valve-timing tests compare identify's times with (the
//! valve model's delay and ω are not 10/90 % times). Shared by the test files through
//! `#[path]` (the end-to-end crate's library has no model dependency).

use config::experiment::ValveTimingExperiment;
use daq::backend::sim::SimBackend;
use model::circuits::timing_bench::TimingBench;
use model::rig::{Imperfections, Rig, Valve};
use model::solver::SolverOptions;

/// Crossing times `[t_SOD, t_SOR, t_SCD, t_SCR]` of the noise-free transmitter signal
/// of `valve` on the daemon's valve-timing bench: the model bench of the truth with the
/// virtual rig's imperfections (entrained air, backlash), the transmitter's first-order
/// lag `tau` solved exactly between 10 µs points, the second of two cycles (the
/// recording's edges start from the same periodic state). A transmitter's offset and
/// gain do not move a 10/90 % crossing.
pub fn true_crossings(
    truth: &Rig,
    imperfections: &Imperfections,
    tau: f64,
    exp: &ValveTimingExperiment,
    valve: Valve,
) -> [f64; 4] {
    let setup = SimBackend::timing_setup(exp.flow, exp.bypass_pressure);
    let mut b = TimingBench::with_imperfections(truth, imperfections, valve, setup, SolverOptions::default());
    let h = 1e-5;
    b.advance(exp.settle).unwrap();
    let (a, hold) = if tau > 0.0 { ((-h / tau).exp(), tau / h * (1.0 - (-h / tau).exp())) } else { (0.0, 0.0) };
    let (mut u, mut y) = (b.p_v1(), b.p_v1());
    let mut out = [0.0; 4];
    for cycle in 0..2 {
        for (energise, length) in [(true, exp.on_time), (false, exp.off_time)] {
            let t_edge = b.time();
            b.command(energise);
            let steps = (length / h).round() as usize;
            let mut trace = Vec::with_capacity(steps + 1);
            trace.push((t_edge, y));
            for k in 1..=steps {
                b.advance(t_edge + k as f64 * h).unwrap();
                let u1 = b.p_v1();
                y = a * y + u1 - a * u - hold * (u1 - u);
                u = u1;
                trace.push((b.time(), y));
            }
            if cycle == 0 {
                continue;
            }
            let (before, after) = (trace[0].1, trace[steps].1);
            let d = after - before;
            let cross = |level: f64| {
                let j = trace.iter().position(|&(_, v)| (v - level) * d.signum() >= 0.0).unwrap();
                let ((t0, y0), (t1, y1)) = (trace[j - 1], trace[j]);
                t0 + (level - y0) / (y1 - y0) * (t1 - t0)
            };
            let (t10, t90) = (cross(before + 0.1 * d), cross(before + 0.9 * d));
            let i = if energise { 0 } else { 2 };
            out[i] = t10 - t_edge;
            out[i + 1] = t90 - t10;
        }
    }
    out
}
