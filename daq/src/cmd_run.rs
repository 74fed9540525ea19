//! `daq run`: one experiment on a backend, recorded to one MCAP file (FORMAT.md).
//!
//! ```text
//! daq run --rig R.toml --experiment E.toml --out F.mcap [--backend sim|hardware]
//!         [--virtual-rig V.toml] [--seed N] [--speed realtime|max] [--pressure-limit P]
//! ```
//!
//! The arguments become a [`daq::session::RunSpec`]; the session assembles and runs
//! it. The `sim` backend runs the rig's `virtual_twin` (or `--virtual-rig`), plumbed as
//! the bench the experiment kind needs (the DEHA, or one of the identification
//! benches). The loop runs on its own thread (asking for real-time privileges at
//! `--speed realtime`); this thread shows progress and SIGINT/SIGTERM stop the run
//! cleanly (safe state, file closed). The summary (samples, trips, loop timing,
//! file size) goes to stderr. Exit 0 ok, 1 a trip or a failure during the run, 2 bad
//! input.

use crate::Failure;
use clap::{Args, ValueEnum};
use config::units::{self, Kind};
use daq::runner::{RunControl, Speed};
use daq::session::{self, BackendChoice, RunSpec};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// Arguments of `daq run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// The rig file (TOML).
    #[arg(long)]
    pub rig: PathBuf,
    /// The experiment file (TOML).
    #[arg(long)]
    pub experiment: PathBuf,
    /// The recording to write (F.mcap; F.mcap.active while running).
    #[arg(long)]
    pub out: PathBuf,
    /// Acquisition backend.
    #[arg(long, value_enum, default_value_t = BackendArg::Sim)]
    pub backend: BackendArg,
    /// Virtual rig for the sim backend (default: the rig's `virtual_twin`).
    #[arg(long)]
    pub virtual_rig: Option<PathBuf>,
    /// Seed of the virtual rig's noise (sim backend).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Pacing: wall-clock 1 kHz or as fast as possible.
    #[arg(long, value_enum, default_value_t = Speed::Realtime)]
    pub speed: Speed,
    /// Pressure trip limit for every pressure channel (unit string, e.g. "150 bar";
    /// default: the rig's [safety] limits).
    #[arg(long)]
    pub pressure_limit: Option<String>,
    /// Stream the run live to Foxglove/Lichtblick (Foxglove WebSocket, read-only) on
    /// ADDR: HOST:PORT, or a port alone for loopback; `--live` alone is 127.0.0.1:8765.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = daq::live::DEFAULT_ADDR)]
    pub live: Option<String>,
}

/// `--backend`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendArg {
    /// The virtual rig (model + sensor models).
    Sim,
    /// comedi analog I/O + CAN boosters.
    Hardware,
}

impl RunArgs {
    /// The run these arguments ask for (the pressure limit parsed into Pa).
    fn spec(self) -> Result<RunSpec, Failure> {
        let pressure_limit = match &self.pressure_limit {
            None => None,
            Some(s) => {
                Some(units::parse_as(s, Kind::Pressure).map_err(|e| Failure::input(format!("--pressure-limit: {e}")))?)
            }
        };
        let backend = match self.backend {
            BackendArg::Sim => BackendChoice::Sim { virtual_rig: self.virtual_rig, seed: self.seed },
            BackendArg::Hardware => BackendChoice::Hardware,
        };
        Ok(RunSpec {
            rig: self.rig,
            experiment: self.experiment,
            backend,
            out: self.out,
            speed: self.speed,
            pressure_limit,
        })
    }
}

/// Run `daq run`.
pub fn run(args: RunArgs) -> Result<(), Failure> {
    let live = args.live.as_deref().map(|a| start_live(a, "daq run")).transpose()?;
    let prepared = session::prepare_live(&args.spec()?, live.as_ref())?;
    let control = Arc::new(RunControl::default());
    let signalled = signal_flag()?;
    let bar = progress_bar(prepared.title());
    let result = session::execute(prepared, &control, &signalled, |p| {
        bar.set_length(p.planned);
        bar.set_position(p.ticks);
    });
    bar.finish_and_clear();
    if let Some(l) = live {
        // What the run wrote last (run_end) still reaches the viewers.
        let stats = Arc::clone(l.stats());
        l.shutdown(std::time::Duration::from_secs(2));
        eprintln!("daq run: live view: {} message(s) did not reach a viewer", stats.dropped());
    }
    let summary = result?;
    eprintln!("daq run: {summary}");
    if let Some(e) = &summary.recording_error {
        return Err(Failure::failed(e.clone()));
    }
    match summary.report.trips.first() {
        Some(tr) if !tr.requested() => Err(Failure::failed(format!("tripped at t = {:.3} s: {}", tr.t, tr.detail))),
        _ => Ok(()),
    }
}

/// Starts the live view on `given` (`--live`), saying where on stderr (`who`: the
/// command); a bad or busy address is bad input naming the flag and the address.
pub fn start_live(given: &str, who: &str) -> Result<daq::live::LiveServer, Failure> {
    let addr = daq::live::parse_addr(given).map_err(|e| Failure::input(e.to_string()))?;
    let server = daq::live::LiveServer::start(addr).map_err(|e| Failure::input(e.to_string()))?;
    let at = server.local_addr();
    eprintln!("{who}: live view on ws://{at} (Foxglove WebSocket {}, read-only)", daq::live::SUBPROTOCOL);
    if !at.ip().is_loopback() {
        eprintln!(
            "{who}: warning: the live view listens on {at}, beyond this machine: whoever reaches it can watch the bench (never command it)"
        );
    }
    Ok(server)
}

/// The run's progress on stderr (drawn only when that is a terminal).
fn progress_bar(title: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::with_draw_target(None, indicatif::ProgressDrawTarget::stderr());
    b.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} ticks, {elapsed} ({eta} left)")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b.set_message(title.to_string());
    b
}

/// Exit status when a second SIGINT/SIGTERM ends the process at once (128 + 2, as a
/// shell reports an interrupted program).
pub const FORCED_EXIT: i32 = 130;

/// A flag SIGINT and SIGTERM raise: the loop then stops cleanly (safe state, file
/// closed) instead of the process dying half-way through a chunk. A second signal
/// while that stop is under way ends the process at once with [`FORCED_EXIT`], so a
/// stop that hangs (a device that does not answer) cannot keep it alive: the
/// recording keeps every chunk written (it survives a kill), and the booster boards'
/// watchdog de-energises the valves when the commands stop.
pub fn signal_flag() -> Result<Arc<AtomicBool>, Failure> {
    let signalled = Arc::new(AtomicBool::new(false));
    let fail = |e: std::io::Error| Failure::failed(format!("cannot install the signal handler: {e}"));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // First the exit if the flag is already up, then the flag: the first signal
        // only raises it (signal_hook's documented order).
        signal_hook::flag::register_conditional_shutdown(sig, FORCED_EXIT, Arc::clone(&signalled)).map_err(fail)?;
        signal_hook::flag::register(sig, Arc::clone(&signalled)).map_err(fail)?;
    }
    Ok(signalled)
}

#[cfg(test)]
mod tests {
    use super::{signal_flag, FORCED_EXIT};
    use std::sync::atomic::Ordering;

    /// Set for the copy of this test binary that receives the signals.
    const CHILD: &str = "DAQ_SECOND_SIGNAL_CHILD";

    /// Run by [`a_second_signal_ends_the_process_at_once`] in a process of its own.
    #[test]
    fn second_signal_child() {
        if std::env::var_os(CHILD).is_none() {
            return;
        }
        let Ok(flag) = signal_flag() else { panic!("cannot install the signal handlers") };
        // SAFETY: raise is async-signal-safe; the handlers are signal_hook's.
        unsafe { libc::raise(libc::SIGTERM) };
        assert!(flag.load(Ordering::SeqCst), "the first signal raises the flag");
        println!("first signal: a clean stop asked, still running");
        unsafe { libc::raise(libc::SIGTERM) };
        std::thread::sleep(std::time::Duration::from_secs(10));
        println!("still alive after the second signal");
    }

    #[test]
    fn a_second_signal_ends_the_process_at_once() {
        let out = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "cmd_run::tests::second_signal_child", "--nocapture", "--test-threads=1"])
            .env(CHILD, "1")
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(stdout.contains("first signal: a clean stop asked"), "{stdout}");
        assert!(!stdout.contains("still alive"), "{stdout}");
        assert_eq!(out.status.code(), Some(FORCED_EXIT), "{stdout}");
    }
}
