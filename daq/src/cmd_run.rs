//! `daq run`: one experiment on a backend, recorded to one MCAP file (FORMAT.md).
//!
//! ```text
//! daq run --rig R.toml --experiment E.toml --out F.mcap [--backend sim|hardware]
//!         [--virtual-rig V.toml] [--seed N] [--speed realtime|max] [--pressure-limit P]
//! ```
//!
//! The `sim` backend runs the rig's `virtual_twin` (or `--virtual-rig`). The summary
//! (samples, trips, loop timing, file size) goes to stderr. Exit 0 ok, 1 a trip or a
//! failure during the run, 2 bad input.

use crate::Failure;
use bench::experiment::{self, ExperimentKind};
use bench::recording::{self as rec, Attachment, RecordingWriter, RunMetadata, Software};
use bench::units::{self, Kind};
use clap::{Args, ValueEnum};
use daq::backend::calibration::ScanCalibration;
use daq::backend::sim::SimBackend;
use daq::backend::Backend as _;
use daq::runner::{self, PositionRun, RunOptions, Speed};
use model::controller::Controller;
use std::path::PathBuf;
use std::time::{SystemTime, UNIX_EPOCH};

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
    #[arg(long, value_enum, default_value_t = SpeedArg::Realtime)]
    pub speed: SpeedArg,
    /// Pressure trip limit (unit string, e.g. "135 bar"; default: relief p_set + 10 bar).
    #[arg(long)]
    pub pressure_limit: Option<String>,
}

/// `--backend`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendArg {
    /// The virtual rig (model + sensor models).
    Sim,
    /// comedi analog I/O + CAN boosters.
    Hardware,
}

/// `--speed`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpeedArg {
    /// Paced at 1 kHz wall clock.
    Realtime,
    /// As fast as possible.
    Max,
}

fn now_unix_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

fn host() -> String {
    std::fs::read_to_string("/etc/hostname")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

/// Run `daq run`.
pub fn run(args: RunArgs) -> Result<(), Failure> {
    if args.backend == BackendArg::Hardware {
        return Err(Failure::input(
            "--backend hardware: hardware backend not available in this build (use --backend sim)",
        ));
    }
    let rf = bench::rigfile::load(&args.rig).map_err(|e| Failure::input(e.to_string()))?;
    let exp = experiment::load(&args.experiment).map_err(|e| Failure::input(e.to_string()))?;
    let ExperimentKind::Position(pos) = &exp.kind;

    let vr_path = match (&args.virtual_rig, &rf.virtual_twin) {
        (Some(p), _) => p.clone(),
        (None, Some(p)) => p.clone(),
        (None, None) => {
            return Err(Failure::input(format!(
                "{}: key rig.virtual_twin: missing; the sim backend needs a virtual rig (set it, or pass --virtual-rig V.toml)",
                args.rig.display()
            )))
        }
    };
    let mut vr = bench::virtual_rig::load(&vr_path).map_err(|e| Failure::input(e.to_string()))?;
    // The experiment's friction override is physical (the load cylinder): the truth too.
    vr.truth.rig = pos.rig(&vr.truth.rig);
    let rig = pos.rig(&rf.rig);
    let cfg = pos.config(&rig);

    let pressure_limit = match &args.pressure_limit {
        None => runner::default_pressure_limit(&rig),
        Some(s) => units::parse_as(s, Kind::Pressure).map_err(|e| Failure::input(format!("--pressure-limit: {e}")))?,
    };

    // The reference must stay within the stroke.
    let (lo, hi) = crate::cmd_simulate::reference_range(&cfg);
    if lo < 0.0 || hi > rig.cylinder.stroke {
        return Err(Failure::input(format!(
            "{}: key reference: the rod would move over {:.1}–{:.1} mm; expected within the stroke 0–{:.1} mm of rig {:?}",
            args.experiment.display(),
            lo * 1e3,
            hi * 1e3,
            rig.cylinder.stroke * 1e3,
            rig.name
        )));
    }

    let x0 = cfg.reference.initial;
    let mut backend = SimBackend::new(&vr, args.seed, x0, cfg.load.value(0.0))
        .map_err(|e| Failure::input(format!("{}: {e}", vr_path.display())))?;
    if let Some(p) = cfg.tank_pressure {
        backend.set_tank_pressure(p);
    }
    let channels = backend.capabilities().channels.clone();
    // Calibrate with the rig file's transmitter ranges; a channel the rig file leaves
    // without an output signal uses the virtual rig's (the transmitter actually fitted).
    let specs: Vec<_> = channels
        .iter()
        .filter_map(|c| match rf.sensor(c) {
            Some(s) if s.signal.is_some() => Some(s.clone()),
            _ => vr.truth.sensor(c).cloned(),
        })
        .collect();
    let calibration = ScanCalibration::new(&channels, &specs).map_err(|e| {
        Failure::input(format!("{}: {e} (channel of the virtual rig {})", args.rig.display(), vr_path.display()))
    })?;
    let is_pressure: Vec<bool> =
        channels.iter().map(|c| rf.sensor(c).is_some_and(|s| s.quantity == Kind::Pressure)).collect();
    let position_channel = channels.iter().position(|c| c == "x").ok_or_else(|| {
        Failure::input(format!(
            "{}: no sensor channel \"x\"; a position experiment needs the rod position",
            vr_path.display()
        ))
    })?;

    let started = now_unix_ns();
    let metadata = RunMetadata {
        operator: std::env::var("USER").unwrap_or_else(|_| "unknown".into()),
        started_utc: rec::rfc3339_from_unix_ns(started),
        host: host(),
        software: Software {
            name: "daq".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            git: option_env!("DAQ_GIT_REVISION").unwrap_or("unknown").into(),
        },
        backend: rec::Backend::Sim,
        seed: Some(args.seed),
        experiment: exp.name.clone(),
        rig: rf.rig.name.clone(),
        extra: Default::default(),
    };
    let attachments = [
        Attachment::toml("rig.toml", rf.text.clone()),
        Attachment::toml("experiment.toml", exp.text.clone()),
        Attachment::toml("virtual-rig.toml", vr.truth.text.clone()),
    ];
    let mut writer = RecordingWriter::create(&args.out, &metadata, &attachments, &channels)
        .map_err(|e| Failure::input(format!("{}: {e}", args.out.display())))?;

    let plan = PositionRun {
        reference: &cfg.reference,
        load: &cfg.load,
        duration: cfg.duration,
        controller: Controller::new(&rig, &cfg.controller),
        calibration,
        is_pressure,
        position_channel,
    };
    let speed = match args.speed {
        SpeedArg::Realtime => Speed::Realtime,
        SpeedArg::Max => Speed::Max,
    };
    let report = runner::run_position(&mut backend, plan, &RunOptions { speed, pressure_limit }, &mut writer);
    let summary = writer.finish().map_err(|e| Failure::failed(format!("{}: {e}", args.out.display())))?;
    let size = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);

    eprintln!(
        "daq run: {} on {} (sim backend, seed {}, speed {}): {} samples, {} trip(s), period p99 {:.0} µs, max {:.0} µs, {} overrun(s), {} dropped; {} ({:.1} MB), final |x - x_ref| {:.2} mm",
        exp.name,
        rf.rig.name,
        args.seed,
        speed.as_str(),
        report.samples,
        report.trips.len(),
        report.period_p99_us,
        report.period_max_us,
        report.overruns,
        summary.dropped.iter().sum::<u64>(),
        args.out.display(),
        size as f64 / 1e6,
        report.final_error.abs() * 1e3
    );
    if let Some(tr) = report.trips.first() {
        return Err(Failure::failed(format!("tripped at t = {:.3} s: {}", tr.t, tr.detail)));
    }
    Ok(())
}
