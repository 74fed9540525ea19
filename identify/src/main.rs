//! `identify`: the command-line front of the identification library (argument
//! parsing, printing, exit codes). Everything else lives in the library.

use clap::{Args, Parser, Subcommand};
use identify::error::IdentifyError;
use identify::input::Dataset;
use identify::Report;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

/// Fit component parameters of the DEHA bench from identification recordings.
#[derive(Parser, Debug)]
#[command(name = "identify", version, about)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// Options every experiment takes.
#[derive(Args, Debug)]
struct Common {
    /// The recording (MCAP, FORMAT.md).
    recording: PathBuf,
    /// Rig file for areas, valve geometry and fluid (default: the recording's rig.toml attachment).
    #[arg(long)]
    rig: Option<PathBuf>,
    /// Print one JSON object (SI units) on stdout; the human report goes to stderr.
    #[arg(long)]
    json: bool,
    /// Write a PNG plot of data, fit and residuals.
    #[arg(long, value_name = "OUT.png")]
    plot: Option<PathBuf>,
    /// Write the identified values into this rig file (comments and layout kept).
    #[arg(long, value_name = "R.toml")]
    write_rig: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// LuGre steady-state friction per direction from a friction map.
    Friction {
        #[command(flatten)]
        common: Common,
        /// Fit the Stribeck exponent alpha too (default: fixed at 2).
        #[arg(long)]
        free_alpha: bool,
        /// Bristle stiffness sigma0 [N/m] to report (default: the rig's).
        #[arg(long)]
        sigma0: Option<f64>,
        /// Bristle damping sigma1 [N*s/m] to report (default: critical damping 2*sqrt(sigma0*m) - sigma2).
        #[arg(long)]
        sigma1: Option<f64>,
        /// Also fit sigma0 and sigma1 (and F_S) to the breakaway ramps: a few seconds; sigma1 only where the ramps show it.
        #[arg(long)]
        dynamic: bool,
    },
    /// Valve response times t_SOD, t_SOR, t_SCD, t_SCR from command edges and the pressure trace.
    ValveTiming {
        #[command(flatten)]
        common: Common,
        /// Volume at the valve's port 1 of the timing bench [m^3], for --write-rig (default: bounded from the data).
        #[arg(long)]
        bench_volume: Option<f64>,
        /// Flow of the timing bench [m^3/s], for --write-rig (default: from the open-valve pressure and the rig's k_v).
        #[arg(long)]
        bench_flow: Option<f64>,
    },
    /// Valve flow coefficients k_v per direction from steady flow windows.
    FlowCoefficient {
        #[command(flatten)]
        common: Common,
    },
    /// Pump displacement and leakage from delivered flow against outlet pressure.
    PumpLeakage {
        #[command(flatten)]
        common: Common,
        /// Write the leakage as a table (pressure -> leakage flow) instead of a coefficient.
        #[arg(long)]
        table: bool,
    },
}

fn run(cli: Cli) -> Result<(), IdentifyError> {
    let (common, name) = match &cli.cmd {
        Cmd::Friction { common, .. } => (common, "friction"),
        Cmd::ValveTiming { common, .. } => (common, "valve-timing"),
        Cmd::FlowCoefficient { common } => (common, "flow-coefficient"),
        Cmd::PumpLeakage { common, .. } => (common, "pump-leakage"),
    };
    let started = std::time::Instant::now();
    let ds = Dataset::open(&common.recording, common.rig.as_deref())?;
    let whose = if common.rig.is_none() { " (the recording's own rig file; --rig R.toml to use another)" } else { "" };
    eprintln!(
        "identify {name}: {} ({} samples, {} phases; rig constants from {}{whose})",
        common.recording.display(),
        ds.rec.sensors.len(),
        ds.rec.phases().len(),
        ds.rig_source
    );
    let out: Box<dyn Report> = match &cli.cmd {
        Cmd::Friction { free_alpha, sigma0, sigma1, dynamic, .. } => {
            let o = identify::friction::Options {
                free_alpha: *free_alpha,
                sigma0: *sigma0,
                sigma1: *sigma1,
                dynamic: *dynamic,
            };
            Box::new(identify::friction::identify(&ds, &o)?)
        }
        Cmd::FlowCoefficient { .. } => Box::new(identify::flow::identify(&ds)?),
        Cmd::PumpLeakage { table, .. } => {
            let mut r = identify::leakage::identify(&ds)?;
            r.write_table = *table;
            Box::new(r)
        }
        Cmd::ValveTiming { bench_volume, bench_flow, .. } => {
            for (name, v) in [("--bench-volume", bench_volume), ("--bench-flow", bench_flow)] {
                if v.is_some_and(|x| !(x.is_finite() && x > 0.0)) {
                    return Err(IdentifyError::input(&common.recording, name, "must be a positive number (SI)"));
                }
            }
            let bench = identify::timing::BenchKnown { volume: *bench_volume, flow: *bench_flow };
            Box::new(identify::timing::identify_with(&ds, bench)?)
        }
    };
    eprint!("{}", out.text());
    eprint!("{}", ds.tare.text());
    if let Some(p) = &common.plot {
        out.plot(p)?;
        eprintln!("plot: {}", p.display());
    }
    let mut changes = Vec::new();
    if let Some(r) = &common.write_rig {
        // A bar on a terminal only, and never under --json (stderr may be read then).
        let bar = if std::io::stderr().is_terminal() && !common.json {
            let b = ProgressBar::new(0);
            b.set_style(
                ProgressStyle::with_template("writing back [{bar:30}] {pos}/{len} {msg} {elapsed}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b
        } else {
            ProgressBar::hidden()
        };
        changes = out.write_rig_reporting(r, &mut |done, total, what| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_message(what.to_string());
        })?;
        bar.finish_and_clear();
        eprintln!("{}: {} value(s) updated", r.display(), changes.len());
        for c in &changes {
            eprintln!("  {c}");
        }
    }
    if common.json {
        let mut j = out.to_json();
        if let Some(o) = j.as_object_mut() {
            o.insert("tare".into(), ds.tare.to_json());
            if common.write_rig.is_some() {
                let ch: Vec<_> =
                    changes.iter().map(|c| serde_json::json!({"key": c.key, "old": c.old, "new": c.new})).collect();
                o.insert("rig_changes".into(), ch.into());
            }
        }
        println!("{j}");
    }
    eprintln!("done in {:.2} s", started.elapsed().as_secs_f64());
    Ok(())
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("identify: error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
