//! `daq` — the DEHA bench daemon (thin binary: argument parsing and printing).
//!
//! Exit codes: 0 ok, 1 failed (trip, fit, threshold), 2 bad input.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod cmd_recording;
mod cmd_rig;
mod cmd_run;
mod cmd_serve;
mod cmd_simulate;

/// The DEHA bench daemon.
#[derive(Parser)]
#[command(name = "daq", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run an experiment on a backend and record it (MCAP).
    Run(cmd_run::RunArgs),
    /// Rig files: check, list the velocity set.
    Rig(cmd_rig::RigArgs),
    /// Export a recording, one file per topic.
    Export(cmd_recording::ExportArgs),
    /// Rebuild a recording cut short by a crash.
    Recover(cmd_recording::RecoverArgs),
    /// Run the daemon: experiments started and stopped over a Unix socket.
    Serve(cmd_serve::ServeArgs),
    /// Ask the daemon to start an experiment.
    Start(cmd_serve::StartArgs),
    /// Ask the daemon to stop the run in progress (safe state, file closed).
    Stop(cmd_serve::ClientArgs),
    /// Ask the daemon to abort the run in progress (recorded as an abort trip).
    Abort(cmd_serve::ClientArgs),
    /// The daemon's state and the run in progress (JSON on stdout).
    Status(cmd_serve::StatusArgs),
    /// Simulate a reference experiment on the model of a rig; report step response,
    /// energy and solver work.
    Simulate(cmd_simulate::SimulateArgs),
}

/// Error a subcommand reports: exit code and a one-paragraph message.
pub struct Failure {
    /// 1 = failed, 2 = bad input.
    pub code: u8,
    /// Human-readable message (names file, field, expectation).
    pub message: String,
}

impl Failure {
    /// Bad input (exit 2).
    pub fn input(message: impl Into<String>) -> Failure {
        Failure { code: 2, message: message.into() }
    }
    /// Failure of the job itself (exit 1).
    pub fn failed(message: impl Into<String>) -> Failure {
        Failure { code: 1, message: message.into() }
    }
}

/// A session's bad input exits 2, its failure 1.
impl From<daq::session::SessionError> for Failure {
    fn from(e: daq::session::SessionError) -> Failure {
        match e {
            daq::session::SessionError::Input(m) => Failure::input(m),
            daq::session::SessionError::Failed(m) => Failure::failed(m),
        }
    }
}

/// Writes `text` to stdout. A reader that stopped reading (`daq rig velocities | head`)
/// is not an error: its broken pipe ends the output quietly instead of panicking as
/// `print!` does.
pub fn stdout(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(text.as_bytes()).and_then(|_| out.flush());
}

fn main() -> ExitCode {
    // A file-size limit (RLIMIT_FSIZE) reached while recording must be a write error
    // the loop trips on (`disk_full`, valves safe), not SIGXFSZ killing the daemon
    // with the valves as they were.
    // SAFETY: setting a signal's disposition to SIG_IGN before any other thread exists.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => cmd_run::run(args),
        Command::Rig(args) => cmd_rig::run(args),
        Command::Export(args) => cmd_recording::export(args),
        Command::Recover(args) => cmd_recording::recover(args),
        Command::Simulate(args) => cmd_simulate::run(args),
        Command::Serve(args) => cmd_serve::serve(args),
        Command::Start(args) => cmd_serve::start_client(args),
        Command::Stop(args) => cmd_serve::client("stop", args),
        Command::Abort(args) => cmd_serve::client("abort", args),
        Command::Status(args) => cmd_serve::status(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("daq: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}
