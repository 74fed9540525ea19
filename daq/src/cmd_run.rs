//! `daq run`: one experiment on a backend, recorded to one MCAP file (FORMAT.md).
//!
//! ```text
//! daq run --rig R.toml --experiment E.toml --out F.mcap [--backend sim|hardware]
//!         [--virtual-rig V.toml] [--seed N] [--speed realtime|max] [--pressure-limit P]
//! ```
//!
//! The `sim` backend runs the rig's `virtual_twin` (or `--virtual-rig`), plumbed as
//! the bench the experiment kind needs (the DEHA, or one of the identification
//! benches). The loop runs on its own thread (asking for real-time privileges at
//! `--speed realtime`); this thread shows progress and turns SIGINT/SIGTERM into a
//! clean stop (safe state, file closed). The summary (samples, trips, loop timing,
//! file size) goes to stderr. Exit 0 ok, 1 a trip or a failure during the run, 2 bad
//! input.

use crate::Failure;
use clap::{Args, ValueEnum};
use config::experiment::{self, Experiment, ExperimentKind};
use config::rigfile::RigFile;
use config::units::{self, Kind};
use daq::backend::calibration::ScanCalibration;
use daq::backend::sim::SimBackend;
use daq::backend::{Backend as _, Configuration, Plant};
use daq::program::{self, Program};
use daq::runner::{self, Channels, RunControl, RunOptions, RunReport, Safety, Speed};
use model::controller::Controller;
use model::velocity_set::VelocitySet;
use recording::{self as rec, Attachment, RecordingWriter, RunMetadata, Software};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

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
}

/// `--backend`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendArg {
    /// The virtual rig (model + sensor models).
    Sim,
    /// comedi analog I/O + CAN boosters.
    Hardware,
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
    let prepared = prepare(&args)?;
    let control = Arc::new(RunControl::default());
    let signalled = signal_flag()?;
    let summary = execute(prepared, &control, &signalled, true)?;
    eprintln!("{}", summary.text);
    if let Some(e) = &summary.recording_error {
        return Err(Failure::failed(e.clone()));
    }
    match summary.report.trips.first() {
        Some(tr) if !tr.requested() => Err(Failure::failed(format!("tripped at t = {:.3} s: {}", tr.t, tr.detail))),
        _ => Ok(()),
    }
}

/// A flag SIGINT and SIGTERM raise: the loop then stops cleanly (safe state, file
/// closed) instead of the process dying half-way through a chunk.
pub fn signal_flag() -> Result<Arc<std::sync::atomic::AtomicBool>, Failure> {
    let signalled = Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&signalled))
            .map_err(|e| Failure::failed(format!("cannot install the signal handler: {e}")))?;
    }
    Ok(signalled)
}

/// Everything a run needs, checked before the recording is created.
pub struct Prepared {
    backend: Box<dyn Plant + Send>,
    program: Box<dyn Program>,
    channels: Channels,
    options: RunOptions,
    writer: RecordingWriter,
    out: PathBuf,
    title: String,
}

/// The result of a run.
pub struct Summary {
    /// What the loop did.
    pub report: RunReport,
    /// The recording.
    pub out: PathBuf,
    /// One line for the operator.
    pub text: String,
    /// Why the recording could not be closed (a full disk, an I/O error), with what
    /// to do about it; the `.active` file keeps what was written.
    pub recording_error: Option<String>,
}

fn input(e: impl std::fmt::Display) -> Failure {
    Failure::input(e.to_string())
}

/// Builds the program of an experiment on the documented rig `rig`.
fn build_program(exp: &Experiment, rig: &model::Rig, path: &Path) -> Result<Box<dyn Program>, Failure> {
    Ok(match &exp.kind {
        ExperimentKind::Position(pos) => {
            let rig = pos.rig(rig);
            let cfg = pos.config(&rig);
            let (lo, hi) = crate::cmd_simulate::reference_range(&cfg);
            if lo < 0.0 || hi > rig.cylinder.stroke {
                return Err(Failure::input(format!(
                    "{}: key reference: the rod would move over {:.1}–{:.1} mm; expected within the stroke 0–{:.1} mm of rig {:?}",
                    path.display(),
                    lo * 1e3,
                    hi * 1e3,
                    rig.cylinder.stroke * 1e3,
                    rig.name
                )));
            }
            Box::new(program::PositionProgram::new(
                cfg.reference.clone(),
                cfg.load.clone(),
                cfg.duration,
                Controller::new(&rig, &cfg.controller),
            ))
        }
        ExperimentKind::VelocityOpenLoop(v) => {
            let set = VelocitySet::from_rig(rig);
            if let Some(i) = v.indices.as_ref().and_then(|ix| ix.iter().find(|&&i| i >= set.len())) {
                return Err(Failure::input(format!(
                    "{}: key indices: entry {i} does not exist; rig {:?} has {} velocities (0..{})",
                    path.display(),
                    rig.name,
                    set.len(),
                    set.len() - 1
                )));
            }
            let controller = Controller::new(rig, &v.controller.apply(&rig.controller));
            Box::new(program::VelocityOpenLoopProgram::new(v.clone(), set, controller))
        }
        ExperimentKind::FrictionMap(f) => Box::new(program::FrictionMapProgram::new(f.clone(), rig)),
        ExperimentKind::FlowCoefficient(f) => Box::new(program::flow_coefficient(f)),
        ExperimentKind::ValveTiming(v) => Box::new(program::valve_timing(v)),
        ExperimentKind::PumpLeakage(p) => Box::new(program::pump_leakage(p, rig)),
    })
}

/// The sim backend for an experiment: the truth plumbed as the bench it needs.
fn sim_backend(
    exp: &Experiment,
    vr: &mut config::virtual_rig::VirtualRig,
    seed: u64,
    program: &dyn Program,
) -> Result<SimBackend, daq::backend::BackendError> {
    match &exp.kind {
        ExperimentKind::Position(pos) => {
            // The experiment's friction override is physical (the load cylinder): the truth too.
            vr.truth.rig = pos.rig(&vr.truth.rig);
            let mut b = SimBackend::new(vr, seed, program.initial_position(), pos.load.value(0.0))?;
            if let Some(p) = pos.tank_pressure {
                b.set_tank_pressure(p);
            }
            Ok(b)
        }
        ExperimentKind::VelocityOpenLoop(v) => {
            let mut b = SimBackend::new(vr, seed, program.initial_position(), 0.0)?;
            if let Some(p) = v.tank_pressure {
                b.set_tank_pressure(p);
            }
            Ok(b)
        }
        _ => SimBackend::configured(vr, seed, program.configuration(), program.initial_position()),
    }
}

/// Checks that the backend scans every channel the program needs (`source`: the file
/// that says which are fitted) and binds them.
fn bind_channels(
    program: &mut dyn Program,
    channels: &[String],
    source: &Path,
    exp: &Experiment,
    args: &RunArgs,
) -> Result<(), Failure> {
    for need in program.required_channels() {
        if !channels.iter().any(|c| c == need) {
            return Err(Failure::input(format!(
                "{}: no sensor channel {need:?} fitted for the {} bench; experiment {} needs it",
                source.display(),
                exp.kind.name(),
                args.experiment.display()
            )));
        }
    }
    program.bind(channels).map_err(|e| Failure::input(format!("{}: {e}", args.experiment.display())))
}

/// The trip limit of every pressure channel (`None` for the others): `--pressure-limit`
/// if given, else the rig's `[safety]` limit of that channel. A channel the rig file
/// does not list is looked up in `fallback` (the virtual rig's sensors).
fn pressure_limits<'a>(
    args: &RunArgs,
    rf: &'a RigFile,
    channels: &[String],
    fallback: impl Fn(&str) -> Option<&'a config::rigfile::SensorSpec>,
) -> Result<Vec<Option<f64>>, Failure> {
    let fixed = match &args.pressure_limit {
        None => None,
        Some(s) => {
            Some(units::parse_as(s, Kind::Pressure).map_err(|e| Failure::input(format!("--pressure-limit: {e}")))?)
        }
    };
    Ok(channels
        .iter()
        .map(|c| {
            rf.sensor(c)
                .or_else(|| fallback(c))
                .filter(|s| s.quantity == Kind::Pressure)
                .map(|_| fixed.unwrap_or_else(|| rf.safety.pressure_limit_of(c)))
        })
        .collect())
}

/// The recording of a run (`args.out`), with its metadata and attachments.
fn create_recording(
    args: &RunArgs,
    exp: &Experiment,
    rf: &RigFile,
    backend: rec::Backend,
    seed: Option<u64>,
    attachments: &[Attachment],
    channels: &[String],
) -> Result<RecordingWriter, Failure> {
    let metadata = RunMetadata {
        operator: std::env::var("USER").unwrap_or_else(|_| "unknown".into()),
        started_utc: rec::rfc3339_from_unix_ns(now_unix_ns()),
        host: host(),
        software: Software {
            name: "daq".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            git: option_env!("DAQ_GIT_REVISION").unwrap_or("unknown").into(),
        },
        backend,
        seed,
        experiment: exp.name.clone(),
        rig: rf.rig.name.clone(),
        extra: Default::default(),
    };
    RecordingWriter::create(&args.out, &metadata, attachments, channels).map_err(|e| {
        if e.is_storage_full() {
            Failure::failed(format!("{e}: the disk is full; make room or choose another --out"))
        } else {
            // The recording's errors name the file already.
            Failure::input(e.to_string())
        }
    })
}

/// Parses and checks everything, builds backend and program, creates the recording.
pub fn prepare(args: &RunArgs) -> Result<Prepared, Failure> {
    let rf: RigFile = config::rigfile::load(&args.rig).map_err(input)?;
    let exp = experiment::load(&args.experiment).map_err(input)?;
    let mut program = build_program(&exp, &rf.rig, &args.experiment)?;
    if args.backend == BackendArg::Hardware {
        return prepare_hardware(args, rf, exp, program);
    }

    let vr_path = match &args.virtual_rig {
        Some(p) => p.clone(),
        None => rf
            .require_virtual_twin()
            .map_err(|e| Failure::input(format!("{e} (the sim backend runs it)")))?
            .to_path_buf(),
    };
    let mut vr = config::virtual_rig::load(&vr_path).map_err(input)?;
    let backend: Box<dyn Plant + Send> = Box::new(
        sim_backend(&exp, &mut vr, args.seed, program.as_ref())
            .map_err(|e| Failure::input(format!("{}: {e}", vr_path.display())))?,
    );
    let channels = backend.capabilities().channels.clone();
    bind_channels(program.as_mut(), &channels, &vr_path, &exp, args)?;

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
    let pressure_limits = pressure_limits(args, &rf, &channels, |c| vr.truth.sensor(c))?;
    let position = channels.iter().position(|c| c == "x");
    let speed = args.speed;
    let options = RunOptions { speed, safety: Safety::from_rig(&rf.safety) };

    let attachments = [
        Attachment::toml("rig.toml", rf.text.clone()),
        Attachment::toml("experiment.toml", exp.text.clone()),
        Attachment::toml("virtual-rig.toml", vr.truth.text.clone()),
    ];
    let writer = create_recording(args, &exp, &rf, rec::Backend::Sim, Some(args.seed), &attachments, &channels)?;
    let title = format!(
        "{} ({}) on {} (sim backend, seed {}, speed {})",
        exp.name,
        exp.kind.name(),
        rf.rig.name,
        args.seed,
        speed.as_str()
    );
    Ok(Prepared {
        backend,
        program,
        channels: Channels { calibration, pressure_limits, position },
        options,
        writer,
        out: args.out.clone(),
        title,
    })
}

/// The hardware backend (comedi analog inputs + CAN boosters from the rig's
/// `[hardware]`): a missing device is bad input naming it. Only the DEHA configuration
/// runs on the real bench.
fn prepare_hardware(
    args: &RunArgs,
    rf: RigFile,
    exp: Experiment,
    mut program: Box<dyn Program>,
) -> Result<Prepared, Failure> {
    if program.configuration() != Configuration::Deha {
        return Err(Failure::input(format!(
            "{}: kind {}: the {} bench is a separate configuration; run it with --backend sim, or on its own bench",
            args.experiment.display(),
            exp.kind.name(),
            exp.kind.name()
        )));
    }
    let hw = daq::backend::hardware::open(&rf)
        .map_err(|e| Failure::input(format!("--backend hardware ({}): {e}", args.rig.display())))?;
    let channels = hw.capabilities().channels.clone();
    bind_channels(program.as_mut(), &channels, &args.rig, &exp, args)?;
    let map =
        rf.hardware.as_ref().ok_or_else(|| Failure::input(format!("{}: no [hardware] section", args.rig.display())))?;
    let calibration = daq::backend::hardware::scan_calibration(&rf, map)
        .map_err(|e| Failure::input(format!("{}: {e}", args.rig.display())))?;
    let pressure_limits = pressure_limits(args, &rf, &channels, |_| None)?;
    let position = channels.iter().position(|c| c == "x");
    // The card's scan clock paces the loop: no software deadline on top of it.
    let speed = Speed::Max;
    let attachments =
        [Attachment::toml("rig.toml", rf.text.clone()), Attachment::toml("experiment.toml", exp.text.clone())];
    let writer = create_recording(args, &exp, &rf, rec::Backend::Hardware, None, &attachments, &channels)?;
    let title = format!("{} ({}) on {} (hardware backend)", exp.name, exp.kind.name(), rf.rig.name);
    Ok(Prepared {
        backend: Box::new(hw),
        program,
        channels: Channels { calibration, pressure_limits, position },
        options: RunOptions { speed, safety: Safety::from_rig(&rf.safety) },
        writer,
        out: args.out.clone(),
        title,
    })
}

/// Runs a prepared experiment: the loop on its own thread, progress (when `progress`
/// and stderr is a terminal) and the signal flag watched here. Returns when the
/// recording is closed.
pub fn execute(
    p: Prepared,
    control: &Arc<RunControl>,
    signalled: &Arc<std::sync::atomic::AtomicBool>,
    progress: bool,
) -> Result<Summary, Failure> {
    let Prepared { mut backend, mut program, channels, options, mut writer, out, title } = p;
    let loop_control = Arc::clone(control);
    let realtime = options.speed == Speed::Realtime;
    let handle = std::thread::Builder::new()
        .name("daq-loop".into())
        .spawn(move || {
            let outcomes = if realtime { daq::realtime::request_for_current_thread() } else { Vec::new() };
            let refused: Vec<String> = outcomes
                .iter()
                .filter_map(|o| o.result.as_ref().err().map(|why| format!("{} refused ({why})", o.what)))
                .collect();
            let notes: Vec<rec::Event> = outcomes.iter().map(|o| o.event()).collect();
            let report =
                runner::run(backend.as_mut(), program.as_mut(), &channels, &options, &mut writer, &loop_control, notes);
            (report, writer, refused)
        })
        .map_err(|e| Failure::failed(format!("cannot start the loop thread: {e}")))?;

    let bar = if progress {
        let b = indicatif::ProgressBar::with_draw_target(None, indicatif::ProgressDrawTarget::stderr());
        b.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} ticks, {elapsed} ({eta} left)")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.set_message(title.clone());
        Some(b)
    } else {
        None
    };
    while !handle.is_finished() {
        if signalled.load(Ordering::Relaxed) {
            control.request(runner::Request::Signal);
        }
        if let Some(b) = &bar {
            b.set_length(control.planned.load(Ordering::Relaxed));
            b.set_position(control.ticks.load(Ordering::Relaxed));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let (report, writer, refused) =
        handle.join().map_err(|_| Failure::failed("the loop thread panicked; the recording may be incomplete"))?;
    let active = rec::active_path(&out);
    let (dropped, recording_error) = match writer.finish() {
        Ok(s) => (s.dropped.iter().sum::<u64>(), None),
        Err(e) => {
            let what = if e.is_storage_full() { "the disk is full" } else { "the recording could not be written" };
            let kept = if active.is_file() {
                format!(
                    "{} keeps every chunk written before; make room, then `daq recover {}`",
                    active.display(),
                    active.display()
                )
            } else {
                "nothing was kept".to_string()
            };
            (0, Some(format!("{what} ({e}); {kept}")))
        }
    };
    let written = if recording_error.is_some() { &active } else { &out };
    let size = std::fs::metadata(written).map(|m| m.len()).unwrap_or(0);
    let mut text = format!(
        "daq run: {title}: {} samples, {} phase window(s), {} trip(s), period p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs, {} overrun(s), {} dropped; {} ({:.1} MB)",
        report.samples,
        report.phases,
        report.trips.len(),
        report.period_p50_us,
        report.period_p99_us,
        report.period_max_us,
        report.overruns,
        dropped,
        written.display(),
        size as f64 / 1e6,
    );
    if let Some(e) = report.final_error {
        text.push_str(&format!(", final |x - x_ref| {:.2} mm", e.abs() * 1e3));
    }
    if let Some(tr) = report.trips.first() {
        text.push_str(&format!("; trip at t = {:.3} s: {}", tr.t, tr.detail));
    }
    if !refused.is_empty() {
        text.push_str(&format!("; real-time: {}", refused.join(", ")));
    }
    if let Some(e) = &recording_error {
        text.push_str(&format!("; {e}"));
    }
    Ok(Summary { report, out, text, recording_error })
}
