//! Late ticks and the CAN path: valve edges carry the time they really happened.
//!
//! - A late tick (the sim backend's hook delays chosen ticks' commands by 2–5 ms)
//!   sends its command late; the plant sees it late, as a bench would. The valve-timing
//!   tool, reading `t_sent`, still finds every t_SOD and t_SCD within 0.1 ms of the
//!   undelayed run; the same samples read with `t` only miss by the delay.
//! - Through the CAN booster path (emulated boards with their own clock, offset and
//!   drifting, and a bus with its transfer time), the boards' edge reports aligned to
//!   the scan clock time the valves: the tool uses them, and the bus delay is out of the
//!   measured delays.

use daq::backend::can::{BoosterSettings, CanSimBackend, DEFAULT_WATCHDOG};
use daq::backend::sim::SimBackend;
use daq::backend::Plant;
use daq::runner::{RunControl, Speed};
use daq::session::{self, BackendChoice, RunSpec};
use identify::input::Dataset;
use identify::timing::{self, EdgeClock};
use recording::{Recording, RecordingWriter};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Three valves, five cycles each: the valve-timing experiment, for fewer valves.
const EXPERIMENT: &str = r#"
kind = "valve-timing"
name = "valve-timing"
valves = ["V_PA", "V_RC", "1V2"]
flow = "14 L/min"
bypass_pressure = "40 bar"
cycles = 5
on_time = "0.2 s"
off_time = "0.2 s"
settle = "0.3 s"
"#;

/// Records the experiment on the twin at `--speed max`, the sim backend handed to
/// `wrap` first (the late-tick hook, or the CAN path around it).
fn record(
    dir: &Path,
    name: &str,
    wrap: &mut dyn FnMut(SimBackend) -> std::io::Result<Box<dyn Plant + Send>>,
) -> PathBuf {
    let experiment = dir.join("valve-timing.toml");
    std::fs::write(&experiment, EXPERIMENT).unwrap();
    let out = dir.join(format!("{name}.mcap"));
    let spec = RunSpec {
        rig: root().join("rigs/ufsc-deha.toml"),
        experiment,
        backend: BackendChoice::Sim { virtual_rig: None, seed: 7 },
        out: out.clone(),
        speed: Speed::Max,
        pressure_limit: None,
    };
    let prepared = session::prepare_wrapped(&spec, wrap).unwrap();
    let summary =
        session::execute(prepared, &Arc::new(RunControl::default()), &AtomicBool::new(false), |_| {}).unwrap();
    assert!(summary.report.trips.is_empty(), "{:?}", summary.report.trips);
    out
}

/// Per valve, every analysed edge: (energise, delay after its edge time [s], clock).
fn delays(path: &Path) -> Vec<(String, bool, f64, EdgeClock)> {
    let ds = Dataset::open(path, None).unwrap();
    let report = timing::identify(&ds).unwrap();
    let mut out = Vec::new();
    for (name, v) in &report.valves {
        for e in &v.edges {
            out.push((name.clone(), e.energise, e.delay(), e.clock));
        }
    }
    out
}

/// Per valve, the identified t_SOD and t_SCD (means over its edges) [s].
fn timings(path: &Path) -> Vec<(String, f64, f64)> {
    let ds = Dataset::open(path, None).unwrap();
    let report = timing::identify(&ds).unwrap();
    report
        .valves
        .iter()
        .map(|(name, v)| {
            let s = v.stats();
            (name.clone(), s[0].as_ref().unwrap().mean, s[2].as_ref().unwrap().mean)
        })
        .collect()
}

/// The largest difference of t_SOD or t_SCD between two runs, valve by valve [s].
fn worst_timing_difference(a: &Path, b: &Path) -> f64 {
    let (x, y) = (timings(a), timings(b));
    assert_eq!(x.len(), y.len());
    x.iter()
        .zip(&y)
        .map(|(p, q)| {
            assert_eq!(p.0, q.0);
            println!(
                "  {}: t_SOD {:.4} / {:.4} ms, t_SCD {:.4} / {:.4} ms",
                p.0,
                p.1 * 1e3,
                q.1 * 1e3,
                p.2 * 1e3,
                q.2 * 1e3
            );
            (p.1 - q.1).abs().max((p.2 - q.2).abs())
        })
        .fold(0.0, f64::max)
}

/// The ticks at which some valve's command changes.
fn edge_ticks(path: &Path) -> Vec<u64> {
    let rec = Recording::open(path).unwrap();
    let cols: Vec<&[f64]> = recording::VALVES.iter().map(|v| rec.command.require(v).unwrap()).collect();
    (1..rec.command.len()).filter(|&i| cols.iter().any(|c| c[i] != c[i - 1])).map(|i| rec.command.seq()[i]).collect()
}

/// The recording's samples written again without `t_sent`: what a reader that only
/// knows `t` makes of it.
fn without_t_sent(path: &Path, out: &Path) {
    let rec = Recording::open(path).unwrap();
    let mut w = RecordingWriter::create(out, &rec.metadata, &rec.attachments, &rec.channels()).unwrap();
    for e in &rec.events {
        w.push_waiting(e.clone());
    }
    for m in rec.sensors_messages() {
        w.push_waiting(m);
    }
    for mut c in rec.commands().unwrap() {
        c.t_sent = None;
        w.push_waiting(c);
    }
    for s in rec.setpoints() {
        w.push_waiting(s);
    }
    w.finish().unwrap();
}

#[test]
fn late_ticks_leave_the_valve_timing_unchanged_when_read_with_t_sent_and_shift_it_when_read_with_t() {
    let dir = tempfile::tempdir().unwrap();
    let on_time = record(dir.path(), "on-time", &mut |sim| Ok(Box::new(sim)));
    let ticks = edge_ticks(&on_time);
    assert!(ticks.len() >= 30, "3 valves × 5 cycles × 2 edges: {ticks:?}");
    // Every edge tick late, by 2 to 5 ms (not whole ticks, so the samples fall
    // differently around each edge).
    let delay_of = |i: usize| 2e-3 + 3e-3 * ((i * 7) % 10) as f64 / 9.0;
    let delayed: Vec<(u64, f64)> = ticks.iter().enumerate().map(|(i, &k)| (k, delay_of(i))).collect();
    let late = record(dir.path(), "late", &mut |mut sim| {
        sim.delay_ticks(&delayed);
        Ok(Box::new(sim))
    });
    let rec = Recording::open(&late).unwrap();
    let (t, t_sent) = (rec.command.t(), rec.command.require("t_sent").unwrap());
    for &(k, d) in &delayed {
        let i = rec.command.seq().iter().position(|&s| s == k).unwrap();
        assert!((t_sent[i] - t[i] - d).abs() < 1e-9, "tick {k}: sent {} after its tick, delayed {d}", t_sent[i] - t[i]);
    }

    let (a, b) = (delays(&on_time), delays(&late));
    assert_eq!(a.len(), b.len(), "every edge identified in both runs");
    assert!(a.len() >= 30, "{a:?}");
    let mut per_edge = 0.0f64;
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((&x.0, x.1), (&y.0, y.1));
        assert_eq!(y.3, EdgeClock::Sent, "timed from t_sent");
        per_edge = per_edge.max((x.2 - y.2).abs());
    }
    println!("late ticks (undelayed / delayed, read with t_sent):");
    let worst = worst_timing_difference(&on_time, &late);
    println!("late ticks: worst t_SOD/t_SCD difference {:.4} ms (single edges: {:.4} ms)", worst * 1e3, per_edge * 1e3);
    assert!(worst < 1e-4, "read with t_sent: {:.3} ms off the undelayed run", worst * 1e3);

    // The same samples read with `t` only: every delay grows by its tick's lateness.
    let stripped = dir.path().join("late-without-t_sent.mcap");
    without_t_sent(&late, &stripped);
    let c = delays(&stripped);
    assert_eq!(c.len(), a.len());
    let mut least_miss = f64::INFINITY;
    for (x, z) in a.iter().zip(&c) {
        assert_eq!(z.3, EdgeClock::Tick);
        least_miss = least_miss.min(z.2 - x.2);
    }
    println!("late ticks: read with t, every delay is at least {:.3} ms too long", least_miss * 1e3);
    assert!(least_miss > 1.9e-3, "read with t, the delays miss by the lateness: at least {least_miss} s");
}

#[test]
fn through_the_can_path_the_boards_edge_times_time_the_valves_despite_bus_delay_clock_offset_and_drift() {
    let dir = tempfile::tempdir().unwrap();
    let rf = config::rigfile::load(&root().join("rigs/ufsc-deha.toml")).unwrap();
    let settings = BoosterSettings::from_rig(&rf.boosters.unwrap(), DEFAULT_WATCHDOG).unwrap();
    let direct = record(dir.path(), "direct", &mut |sim| Ok(Box::new(sim)));
    let can = record(dir.path(), "can", &mut |sim| {
        let mut emu = booster::emulator::Emulator::bench();
        // Board 0 (the LCU valves) 12.3 s ahead and 300 ppm fast; board 1 (the pump
        // valves) near its counter's wrap and 250 ppm slow.
        emu.board_mut(0).unwrap().set_clock(12.3, 300e-6);
        emu.board_mut(1).unwrap().set_clock(4290.0, -250e-6);
        Ok(Box::new(CanSimBackend::with_emulator(sim, settings, emu)?))
    });
    let rec = Recording::open(&can).unwrap();
    let edges = rec.valve_edges().unwrap();
    assert!(edges.len() >= 18, "{} edges", edges.len());
    assert!(edges.iter().any(|e| e.board == 1) && edges.iter().any(|e| e.board == 0));
    // Every edge: caused by its command, after it by no more than the bus transfer time.
    let mut worst = (f64::INFINITY, f64::NEG_INFINITY);
    for e in &edges {
        let t_sent = e.t_sent.expect("each edge names its command");
        let late = e.t - t_sent;
        worst = (worst.0.min(late), worst.1.max(late));
    }
    println!("CAN path: board edge − t_sent from {:.1} to {:.1} µs", worst.0 * 1e6, worst.1 * 1e6);
    assert!(worst.0 > -20e-6 && worst.1 < daq::backend::can::BUS_DELAY_MAX + 20e-6, "{worst:?}");
    // The raw board stamps are seconds off the scan clock: the alignment is doing work.
    assert!(edges.iter().all(|e| (e.t_board - e.t).abs() > 10.0));

    let (a, b) = (delays(&direct), delays(&can));
    assert_eq!(a.len(), b.len(), "every edge identified in both runs");
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((&x.0, x.1), (&y.0, y.1));
        assert_eq!(y.3, EdgeClock::Board, "timed from the boards' edge reports");
    }
    println!("CAN path (direct sim / through the boards):");
    let diff = worst_timing_difference(&direct, &can);
    println!("CAN path: worst t_SOD/t_SCD difference to the direct sim {:.4} ms", diff * 1e3);
    assert!(diff < 0.05e-3, "the bus delay is out of the measured delays: {:.3} ms", diff * 1e3);
}
