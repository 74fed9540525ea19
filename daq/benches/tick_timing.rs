//! Benchmark: the daemon's 1 kHz loop beside the machine's, back to back in one run.
//!
//! 1. **Bare loop**: a thread with the loop thread's privileges
//!    (`daq::realtime::request_for_current_thread`: SCHED_FIFO, mlockall, a CPU of its
//!    own, each granted or refused and printed) paces a 1 kHz loop with
//!    `daq::realtime::Pacer::wait_until(k · 1 ms)` and does nothing else: what the
//!    machine gives a loop that costs nothing. Every period (wake-up to wake-up) and
//!    every wake-up lateness (wake-up − deadline) is kept.
//! 2. **Daemon**: `daq run --speed realtime` in this process (`daq::session`, as the
//!    `loaded_run` benchmark runs it): the documented rig `rigs/ufsc-deha.toml` on its
//!    virtual twin, seed 1, `experiments/pump-leakage.toml` unless `--experiment` says
//!    otherwise. The sim backend is wrapped in a probe that stamps each `read_scan` (the
//!    first thing a tick does after its wake-up) into a buffer sized before the run,
//!    for the period p99.9 the run report does not have; everything else comes from
//!    the report (`period_*`, `overruns`, `cost`).
//!
//! Both run the same number of ticks: a `--speed max` run of the same experiment
//! before the first pair counts them. Printed per pair: period p50/p99/p99.9/max and
//! late ticks side by side (bare: periods above 1.1 ms; daemon: its overruns), wake-up
//! lateness p50/p99/max, the ratio of the period p99s, then the daemon's tick work
//! (waiting excluded) by stage and whether work p99 ≤ 300 µs. That target is reported,
//! never enforced: the benchmark fails only when a run cannot be prepared or run.
//!
//! ```text
//! cargo bench -p daq --bench tick_timing [-- --experiment PATH | --seconds N] [--pairs N]
//! ```
//!
//! `--seconds N` runs both loops for N s, the daemon on a position hold generated into a
//! temporary directory (a short version for CI); `--pairs N` repeats the pair (bare
//! loop, then daemon) N times, default 1.

use daq::backend::sim::SimBackend;
use daq::backend::{Apparatus, Backend, BackendError, Capabilities, Configuration, Health, Plant, Scan};
use daq::realtime::{self, Pacer};
use daq::runner::{RunControl, Speed};
use daq::session::{self, BackendChoice, RunSpec, Summary};
use recording::{Spread, STAGES};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The loop period both loops pace at [s].
const PERIOD: f64 = 1e-3;
/// A bare-loop period above this is a late tick [ns].
const LATE_NS: u64 = 1_100_000;
/// The daemon's tick-work target: p99 at most this [µs].
const WORK_P99_TARGET_US: f64 = 300.0;

fn main() -> ExitCode {
    let args = match Args::parse(std::env::args().skip(1)) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("tick_timing: {e}");
            eprintln!("usage: cargo bench -p daq --bench tick_timing [-- --experiment PATH | --seconds N] [--pairs N]");
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tick_timing: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The command line (`cargo bench` adds `--bench`, which is ignored).
struct Args {
    experiment: Option<PathBuf>,
    seconds: Option<f64>,
    pairs: u32,
}

impl Args {
    fn parse(mut it: impl Iterator<Item = String>) -> Result<Args, String> {
        let mut a = Args { experiment: None, seconds: None, pairs: 1 };
        while let Some(arg) = it.next() {
            let (flag, inline) = match arg.split_once('=') {
                Some((f, v)) if f.starts_with("--") => (f.to_string(), Some(v.to_string())),
                _ => (arg, None),
            };
            let mut value =
                |what: &str| inline.clone().or_else(|| it.next()).ok_or_else(|| format!("{flag}: missing {what}"));
            match flag.as_str() {
                "--bench" => {}
                "--experiment" => a.experiment = Some(PathBuf::from(value("a path")?)),
                "--seconds" => {
                    let v = value("a number of seconds")?;
                    let s: f64 = v.parse().map_err(|_| format!("--seconds: {v:?} is not a number"))?;
                    if !(s.is_finite() && s >= 0.01) {
                        return Err(format!("--seconds: {v}: expected at least 0.01"));
                    }
                    a.seconds = Some(s);
                }
                "--pairs" => {
                    let v = value("a count")?;
                    a.pairs = v
                        .parse()
                        .ok()
                        .filter(|&n| n >= 1)
                        .ok_or_else(|| format!("--pairs: {v:?}: expected 1 or more"))?;
                }
                other => return Err(format!("unknown argument {other:?}")),
            }
        }
        if a.experiment.is_some() && a.seconds.is_some() {
            return Err(
                "--experiment and --seconds exclude each other (--seconds runs a generated position hold)".into()
            );
        }
        Ok(a)
    }
}

/// A position hold of `seconds` at mid-stroke, in the experiment format of
/// `experiments/*.toml` (docs/technicians-guide.md).
fn hold_experiment(seconds: f64) -> String {
    format!(
        "# Generated by the tick_timing benchmark: hold the rod at mid-stroke.\n\
         kind = \"position\"\n\
         name = \"tick-timing-hold\"\n\
         duration = \"{seconds} s\"\n\
         tank_pressure = \"0 bar\"\n\
         \n\
         [initial]\n\
         x = \"100 mm\"\n\
         \n\
         [[reference]]\n\
         hold = {{ duration = \"{seconds} s\" }}\n"
    )
}

fn run(args: &Args) -> Result<(), String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let rig = root.join("rigs/ufsc-deha.toml");
    let dir = tempfile::Builder::new().prefix("daq-tick-timing-").tempdir().map_err(|e| format!("temp dir: {e}"))?;
    let experiment = match (&args.experiment, args.seconds) {
        // `cargo bench` runs in daq/: a relative path that is not there is taken from
        // the repository root, where the README's commands run.
        (Some(p), _) if p.is_relative() && !p.exists() => root.join(p),
        (Some(p), _) => p.clone(),
        (None, Some(s)) => {
            let p = dir.path().join("hold.toml");
            std::fs::write(&p, hold_experiment(s)).map_err(|e| format!("{}: {e}", p.display()))?;
            p
        }
        (None, None) => root.join("experiments/pump-leakage.toml"),
    };
    let spec = |speed: Speed, out: PathBuf| RunSpec {
        rig: rig.clone(),
        experiment: experiment.clone(),
        backend: BackendChoice::Sim { virtual_rig: None, seed: 1 },
        out,
        speed,
        pressure_limit: None,
    };
    let signalled = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&signalled)).map_err(|e| format!("signal handler: {e}"))?;
    }

    // How many ticks the daemon runs: the same experiment once at --speed max.
    let t0 = Instant::now();
    let count = session::prepare(&spec(Speed::Max, dir.path().join("count.mcap"))).map_err(|e| e.to_string())?;
    let title = count.title().to_string();
    let counted =
        session::execute(count, &Arc::new(RunControl::default()), &signalled, |_| {}).map_err(|e| e.to_string())?;
    if counted.recording_error.is_some() || !counted.report.trips.is_empty() {
        return Err(format!("the counting run at --speed max did not complete: {counted}"));
    }
    let ticks = counted.report.samples;
    println!("tick_timing: {title}");
    println!(
        "{ticks} ticks ({:.1} s at 1 kHz), counted by a --speed max run in {:.2} s; {} pair(s) of bare loop, then daemon",
        ticks as f64 * PERIOD,
        t0.elapsed().as_secs_f64(),
        args.pairs
    );

    let mut pairs = Vec::new();
    for pair in 1..=args.pairs {
        let bare = bare_loop(ticks)?;
        let daemon =
            daemon_run(&spec(Speed::Realtime, dir.path().join(format!("daemon-{pair}.mcap"))), ticks, &signalled)?;
        println!();
        println!("== pair {pair} of {}", args.pairs);
        let p = report_pair(&bare, &daemon);
        pairs.push(p);
        if signalled.load(std::sync::atomic::Ordering::Relaxed) {
            println!("stopped by a signal after pair {pair}");
            break;
        }
    }
    if pairs.len() > 1 {
        println!();
        println!("== {} pairs", pairs.len());
        println!("pair  bare p99 [µs]  daemon p99 [µs]  ratio  work p99 [µs]  target");
        for (i, p) in pairs.iter().enumerate() {
            println!(
                "{:>4}  {:>13.1}  {:>15.1}  {:>5.3}  {:>13.1}  {}",
                i + 1,
                p.bare_p99_us,
                p.daemon_p99_us,
                p.daemon_p99_us / p.bare_p99_us,
                p.work_p99_us,
                met(p.work_p99_us)
            );
        }
    }
    Ok(())
}

/// What one bare loop measured.
struct Bare {
    outcomes: Vec<realtime::Outcome>,
    /// Wake-up to wake-up [ns], one per tick after the first.
    periods_ns: Vec<u64>,
    /// Wake-up after the deadline [ns], one per tick.
    late_ns: Vec<u64>,
}

/// `ticks` ticks of a 1 kHz loop doing nothing, on a thread of its own with the
/// daemon loop's privileges, timed as `daq::runner::run` times its ticks.
fn bare_loop(ticks: u64) -> Result<Bare, String> {
    std::thread::Builder::new()
        .name("bare-loop".into())
        .spawn(move || {
            let outcomes = realtime::request_for_current_thread();
            let n = ticks as usize;
            let mut periods_ns = Vec::with_capacity(n.saturating_sub(1));
            let mut late_ns = Vec::with_capacity(n);
            let pacer = Pacer::start();
            let start = pacer.origin();
            let mut prev: Option<Instant> = None;
            for k in 0..ticks {
                let t = k as f64 * PERIOD;
                pacer.wait_until(t);
                let tick = Instant::now();
                late_ns.push(nanos(tick.saturating_duration_since(start + Duration::from_secs_f64(t))));
                if let Some(p) = prev {
                    periods_ns.push(nanos(tick - p));
                }
                prev = Some(tick);
            }
            Bare { outcomes, periods_ns, late_ns }
        })
        .map_err(|e| format!("cannot start the bare loop thread: {e}"))?
        .join()
        .map_err(|_| "the bare loop thread panicked".to_string())
}

fn nanos(d: Duration) -> u64 {
    d.as_nanos().min(u128::from(u64::MAX)) as u64
}

/// The sim backend, stamping the start of each `read_scan` into a buffer sized before
/// the run (no allocation in the loop); the stamps go to `out` when the loop drops it.
/// Every other call is passed through.
struct Probe {
    inner: SimBackend,
    stamps: Vec<Instant>,
    out: Arc<Mutex<Vec<Instant>>>,
}

impl Drop for Probe {
    fn drop(&mut self) {
        if let Ok(mut out) = self.out.lock() {
            *out = std::mem::take(&mut self.stamps);
        }
    }
}

impl Backend for Probe {
    fn capabilities(&self) -> &Capabilities {
        self.inner.capabilities()
    }
    fn read_scan(&mut self, scan: &mut Scan) -> Result<(), BackendError> {
        if self.stamps.len() < self.stamps.capacity() {
            self.stamps.push(Instant::now());
        }
        self.inner.read_scan(scan)
    }
    fn write_command(&mut self, cmd: &[bool; 11], at: f64) -> Result<f64, BackendError> {
        self.inner.write_command(cmd, at)
    }
    fn next_edge(&mut self) -> Option<recording::ValveEdge> {
        self.inner.next_edge()
    }
    fn flush_edges(&mut self) {
        self.inner.flush_edges()
    }
    fn health(&self) -> Health {
        self.inner.health()
    }
}

impl Plant for Probe {
    fn configure(&mut self, c: Configuration) -> Result<(), BackendError> {
        self.inner.configure(c)
    }
    fn set_apparatus(&mut self, a: &Apparatus) {
        self.inner.set_apparatus(a)
    }
}

/// What one daemon run measured.
struct Daemon {
    summary: Summary,
    /// `read_scan` to `read_scan` [ns] (the probe's), one per tick after the first.
    periods_ns: Vec<u64>,
}

/// `daq run --speed realtime` of `spec` in this process, the sim backend probed.
fn daemon_run(spec: &RunSpec, ticks: u64, signalled: &AtomicBool) -> Result<Daemon, String> {
    let stamps = Arc::new(Mutex::new(Vec::new()));
    let mut wrap = |sim: SimBackend| -> std::io::Result<Box<dyn Plant + Send>> {
        let period = sim.capabilities().period;
        if (period - PERIOD).abs() > 1e-12 {
            return Err(std::io::Error::other(format!(
                "the virtual rig's period is {period} s; this benchmark paces 1 ms"
            )));
        }
        // Slack for a run a little longer than counted; past it the stamps stop.
        let capacity = ticks as usize + 1024;
        Ok(Box::new(Probe { inner: sim, stamps: Vec::with_capacity(capacity), out: Arc::clone(&stamps) }))
    };
    let prepared = session::prepare_wrapped(spec, &mut wrap).map_err(|e| e.to_string())?;
    let summary =
        session::execute(prepared, &Arc::new(RunControl::default()), signalled, |_| {}).map_err(|e| e.to_string())?;
    if let Some(e) = &summary.recording_error {
        return Err(format!("the daemon's recording failed: {e}"));
    }
    let stamps = std::mem::take(&mut *stamps.lock().map_err(|_| "the probe's stamps are poisoned".to_string())?);
    let periods_ns = stamps.windows(2).map(|w| nanos(w[1] - w[0])).collect();
    Ok(Daemon { summary, periods_ns })
}

/// The `q` quantile of sorted samples, ranked as the daemon ranks its periods.
fn quantile(sorted: &[u64], q: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn us(ns: u64) -> f64 {
    ns as f64 * 1e-3
}

/// p50, p99, p99.9, max [µs] and the count above [`LATE_NS`].
struct Dist {
    p50: f64,
    p99: f64,
    p999: f64,
    max: f64,
    above: usize,
}

fn dist(v: &[u64]) -> Dist {
    let mut s = v.to_vec();
    s.sort_unstable();
    Dist {
        p50: us(quantile(&s, 0.5)),
        p99: us(quantile(&s, 0.99)),
        p999: us(quantile(&s, 0.999)),
        max: us(s.last().copied().unwrap_or(0)),
        above: s.iter().filter(|&&p| p > LATE_NS).count(),
    }
}

/// One pair's headline figures.
struct PairResult {
    bare_p99_us: f64,
    daemon_p99_us: f64,
    work_p99_us: f64,
}

fn met(work_p99_us: f64) -> &'static str {
    if work_p99_us <= WORK_P99_TARGET_US {
        "met"
    } else {
        "not met"
    }
}

fn report_pair(bare: &Bare, daemon: &Daemon) -> PairResult {
    let r = &daemon.summary.report;
    let granted: Vec<String> = bare
        .outcomes
        .iter()
        .map(|o| match &o.result {
            Ok(d) => format!("{} granted ({d})", o.what),
            Err(why) => format!("{} refused ({why})", o.what),
        })
        .collect();
    println!("bare loop thread: {}", granted.join(", "));
    println!("daq run: {}", daemon.summary);
    if let Some(tr) = r.trips.first() {
        println!(
            "WARNING: the daemon tripped at t = {:.3} s ({}); its figures cover {} ticks",
            tr.t, tr.detail, r.samples
        );
    }

    let b = dist(&bare.periods_ns);
    let d = dist(&daemon.periods_ns);
    let mut late = bare.late_ns.clone();
    late.sort_unstable();
    let bare_late = Spread {
        p50_us: us(quantile(&late, 0.5)),
        p99_us: us(quantile(&late, 0.99)),
        max_us: us(late.last().copied().unwrap_or(0)),
    };
    let w = r.cost.wake_late;

    println!();
    println!("{:<34}{:>14}{:>14}", "", "bare loop", "daemon");
    println!("{:<34}{:>14}{:>14}", "ticks", bare.late_ns.len(), r.samples);
    println!("{:<34}{:>14.1}{:>14.1}", "period p50 [µs]", b.p50, r.period_p50_us);
    println!("{:<34}{:>14.1}{:>14.1}", "period p99 [µs]", b.p99, r.period_p99_us);
    println!("{:<34}{:>14.1}{:>14.1}", "period p99.9 [µs] (daemon: probe)", b.p999, d.p999);
    println!("{:<34}{:>14.1}{:>14.1}", "period max [µs]", b.max, r.period_max_us);
    println!("{:<34}{:>14}{:>14}", "late ticks (bare >1.1 ms; overruns)", b.above, r.overruns);
    println!("{:<34}{:>14.1}{:>14.1}", "wake-up late p50 [µs]", bare_late.p50_us, w.p50_us);
    println!("{:<34}{:>14.1}{:>14.1}", "wake-up late p99 [µs]", bare_late.p99_us, w.p99_us);
    println!("{:<34}{:>14.1}{:>14.1}", "wake-up late max [µs]", bare_late.max_us, w.max_us);
    let ratio = r.period_p99_us / b.p99;
    println!("daemon period p99 / bare period p99 (this run): {ratio:.3}");
    println!(
        "daemon periods by the probe at read_scan: p50 {:.1}, p99 {:.1}, max {:.1} µs, {} above 1.1 ms",
        d.p50, d.p99, d.max, d.above
    );
    println!("(daemon: period p50/p99/max from its report, whole µs; wake-up lateness and work from its run");
    println!(" histograms, within 1/64 below the truth; bare loop: exact)");

    println!();
    println!("daemon tick work, waiting excluded [µs]");
    println!("{:<12}{:>10}{:>10}{:>10}", "", "p50", "p99", "max");
    let row = |name: &str, s: &Spread| println!("{name:<12}{:>10.1}{:>10.1}{:>10.1}", s.p50_us, s.p99_us, s.max_us);
    row("work", &r.cost.work);
    for (name, s) in STAGES.iter().zip(&r.cost.stages) {
        row(name, s);
    }
    let work_p99 = r.cost.work.p99_us;
    println!("work p99 ≤ {WORK_P99_TARGET_US:.0} µs: {} (p99 {work_p99:.1} µs)", met(work_p99));
    println!(
        "{{\"ticks\":{},\"bare_period_us\":[{:.1},{:.1},{:.1},{:.1}],\"bare_late_ticks\":{},\"daemon_period_us\":[{:.1},{:.1},{:.1},{:.1}],\"daemon_overruns\":{},\"ratio_p99\":{ratio:.4},\"work_p99_us\":{work_p99:.1}}}",
        r.samples, b.p50, b.p99, b.p999, b.max, b.above, r.period_p50_us, r.period_p99_us, d.p999, r.period_max_us, r.overruns
    );
    PairResult { bare_p99_us: b.p99, daemon_p99_us: r.period_p99_us, work_p99_us: work_p99 }
}
