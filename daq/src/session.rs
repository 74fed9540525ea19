//! One run of an experiment, from a plain description to a closed recording.
//!
//! `daq run`, the daemon behind `daq serve`, the `loaded_run` benchmark and the
//! CAN-path tests ([`prepare_wrapped`]) all start runs here, so a run is assembled one
//! way whoever asks for it:
//!
//! 1. [`prepare`] reads the rig and experiment files of a [`RunSpec`], builds the
//!    experiment's [`Program`], opens the chosen backend (the virtual rig plumbed as
//!    the bench the experiment needs, or the real bench), checks that it scans every
//!    channel the program needs, calibrates the channels, sets the pressure trip limits
//!    and creates the recording with its metadata and attachments. Anything wrong so
//!    far is reported before a recording exists.
//! 2. [`execute`] runs the 1 kHz loop ([`runner::run`]) on its own thread (asking for
//!    real-time privileges at [`Speed::Realtime`]), turns the caller's signal flag into
//!    a clean stop, reports progress, closes the recording and sums the run up.
//!
//! Errors say whether the operator must fix an input ([`SessionError::Input`], exit 2
//! of the binary) or the run failed ([`SessionError::Failed`], exit 1).

use crate::backend::calibration::ScanCalibration;
use crate::backend::sim::SimBackend;
use crate::backend::{hardware, Backend as _, BackendError, Configuration, Plant};
use crate::live::LiveServer;
use crate::program::{self, Program};
use crate::runner::{self, Channels, RunControl, RunOptions, RunReport, Safety, Speed};
use config::experiment::{self, Experiment, ExperimentKind};
use config::rigfile::{RigFile, SensorSpec};
use config::units::Kind;
use config::virtual_rig::VirtualRig;
use model::controller::Controller;
use model::velocity_set::VelocitySet;
use model::Channel;
use recording::{self as rec, Attachment, RecordingWriter, RunMetadata, Software};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Which bench a run drives: the choice the operator makes with `--backend`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BackendChoice {
    /// The virtual rig (model and sensor models), plumbed as the bench the experiment
    /// needs: runs anywhere, reproducibly.
    Sim {
        /// The virtual rig file; `None` runs the rig file's `virtual_twin`.
        virtual_rig: Option<PathBuf>,
        /// Seed of the virtual rig's noise: the same seed gives the same recording.
        seed: u64,
    },
    /// The real bench: the comedi analog inputs and the CAN boosters of the rig
    /// file's `[hardware]` (the DEHA configuration only; its scan clock paces the loop).
    Hardware,
}

/// One run as the operator asks for it (plain data: the command line and the control
/// socket both turn into one of these).
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// The rig file (TOML): the documented bench, its sensors and safety limits.
    pub rig: PathBuf,
    /// The experiment file (TOML).
    pub experiment: PathBuf,
    /// The bench the run drives.
    pub backend: BackendChoice,
    /// The recording to write (`F.mcap`; `F.mcap.active` while running). It must not
    /// exist: a recording is never overwritten.
    pub out: PathBuf,
    /// Pacing of the sim backend (the hardware backend always follows its scan clock).
    pub speed: Speed,
    /// Trip limit for every pressure channel [Pa], replacing the rig's `[safety]`
    /// limits (`None`: the rig's).
    pub pressure_limit: Option<f64>,
}

/// Why a run could not be prepared or run: the two outcomes the operator acts on
/// differently.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SessionError {
    /// Bad input: a file, key or device the operator must fix (the message names it and
    /// what was expected).
    #[error("{0}")]
    Input(String),
    /// The run itself failed (the disk is full, the loop thread could not start or
    /// died), with what to do about it.
    #[error("{0}")]
    Failed(String),
}

fn input(e: impl std::fmt::Display) -> SessionError {
    SessionError::Input(e.to_string())
}

/// Everything a run needs, checked, with its recording created: what [`prepare`]
/// hands to [`execute`].
pub struct Prepared {
    backend: Box<dyn Plant + Send>,
    program: Box<dyn Program>,
    channels: Channels,
    options: RunOptions,
    writer: RecordingWriter,
    out: PathBuf,
    title: String,
    live: Option<Arc<crate::live::Stats>>,
}

impl Prepared {
    /// What runs where, in one line (experiment, kind, rig, backend): the label of a
    /// progress display.
    pub fn title(&self) -> &str {
        &self.title
    }
}

/// How far the loop is, as [`execute`] passes it to its progress callback.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// Ticks done so far.
    pub ticks: u64,
    /// Ticks the program plans (0 until the loop knows).
    pub planned: u64,
}

/// The result of a run. Its `Display` is the operator's one-line summary (samples,
/// phases, trips, loop timing, drops, the file and its size).
pub struct Summary {
    /// What the loop did.
    pub report: RunReport,
    /// The recording asked for.
    pub out: PathBuf,
    /// Why the recording could not be closed (a full disk, an I/O error), with what
    /// to do about it; the `.active` file keeps what was written.
    pub recording_error: Option<String>,
    title: String,
    dropped: u64,
    /// The file that holds the run: `out`, or its `.active` file if closing failed.
    written: PathBuf,
    size: u64,
    /// Real-time privileges the system refused.
    refused: Vec<String>,
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = &self.report;
        write!(
            f,
            "{}: {} samples, {} phase window(s), {} trip(s), period p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs, {} overrun(s), {} dropped; {} ({:.1} MB)",
            self.title,
            r.samples,
            r.phases,
            r.trips.len(),
            r.period_p50_us,
            r.period_p99_us,
            r.period_max_us,
            r.overruns,
            self.dropped,
            self.written.display(),
            self.size as f64 / 1e6,
        )?;
        if let Some(e) = r.final_error {
            write!(f, ", final |x - x_ref| {:.2} mm", e.abs() * 1e3)?;
        }
        if r.samples > 0 {
            write!(f, "; {}", crate::tick_cost::summary_line(&r.cost))?;
        }
        if let Some(tr) = r.trips.first() {
            write!(f, "; trip at t = {:.3} s: {}", tr.t, tr.detail)?;
        }
        if !self.refused.is_empty() {
            write!(f, "; real-time: {}", self.refused.join(", "))?;
        }
        if let Some(e) = &self.recording_error {
            write!(f, "; {e}")?;
        }
        Ok(())
    }
}

/// The lowest and highest reference position of a closed-loop experiment over its run
/// (sampled every 10 ms) [m]: a reference outside the stroke is bad input, for
/// `daq run` and `daq simulate` alike.
pub fn reference_range(cfg: &model::experiment::ClosedLoopConfig) -> (f64, f64) {
    let n = (cfg.duration / 0.01).ceil() as usize;
    (0..=n)
        .map(|k| cfg.reference.value(k as f64 * 0.01))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)))
}

/// Builds the program of an experiment on the documented rig `rig`.
fn build_program(exp: &Experiment, rig: &model::Rig, path: &Path) -> Result<Box<dyn Program>, SessionError> {
    Ok(match &exp.kind {
        ExperimentKind::Position(pos) => {
            let rig = pos.rig(rig);
            let cfg = pos.config(&rig);
            let (lo, hi) = reference_range(&cfg);
            if lo < 0.0 || hi > rig.cylinder.stroke {
                return Err(SessionError::Input(format!(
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
                return Err(SessionError::Input(format!(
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

/// What the chosen backend brings to a run; the rest is assembled the same way for
/// every backend ([`assemble`]).
struct Bench {
    plant: Box<dyn Plant + Send>,
    /// The file that says which sensors are fitted (named when one is missing).
    fitted_in: PathBuf,
    /// The sensors the channels are calibrated with; a channel the rig file does not
    /// list takes its pressure-limit quantity from here too.
    sensors: Vec<SensorSpec>,
    kind: BenchKind,
}

/// The backend as the recording's metadata, attachments and the run's title name it.
enum BenchKind {
    Sim {
        seed: u64,
        /// The virtual rig file and its text (attached to the recording).
        virtual_rig: PathBuf,
        text: String,
    },
    Hardware,
}

/// The sim backend for an experiment: the truth plumbed as the bench it needs.
fn sim_backend(
    exp: &Experiment,
    vr: &mut VirtualRig,
    seed: u64,
    program: &dyn Program,
) -> Result<SimBackend, BackendError> {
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

/// The virtual rig (`virtual_rig`, default the rig's `virtual_twin`) as the sim bench.
fn sim_bench(
    rf: &RigFile,
    exp: &Experiment,
    program: &dyn Program,
    virtual_rig: Option<&Path>,
    seed: u64,
    wrap: SimWrapper<'_>,
) -> Result<Bench, SessionError> {
    let vr_path = match virtual_rig {
        Some(p) => p.to_path_buf(),
        None => rf
            .require_virtual_twin()
            .map_err(|e| SessionError::Input(format!("{e} (the sim backend runs it)")))?
            .to_path_buf(),
    };
    let mut vr = config::virtual_rig::load(&vr_path).map_err(input)?;
    let plant = sim_backend(exp, &mut vr, seed, program)
        .map_err(|e| SessionError::Input(format!("{}: {e}", vr_path.display())))?;
    let sim_channels = plant.capabilities().channels.clone();
    // Calibrate with the rig file's transmitter ranges; a channel the rig file leaves
    // without an output signal uses the virtual rig's (the transmitter actually fitted).
    let sensors = sim_channels
        .iter()
        .filter_map(|c| match rf.sensor(c) {
            Some(s) if s.signal.is_some() => Some(s.clone()),
            _ => vr.truth.sensor(c).cloned(),
        })
        .collect();
    let plant =
        wrap(plant).map_err(|e| SessionError::Failed(format!("cannot open the bench around the virtual rig: {e}")))?;
    Ok(Bench {
        plant,
        fitted_in: vr_path.clone(),
        sensors,
        kind: BenchKind::Sim { seed, virtual_rig: vr_path, text: vr.truth.text.clone() },
    })
}

/// The hardware backend (comedi analog inputs + CAN boosters from the rig's
/// `[hardware]`): a missing device is bad input naming it. Only the DEHA configuration
/// runs on the real bench.
fn hardware_bench(
    spec: &RunSpec,
    rf: &RigFile,
    exp: &Experiment,
    program: &dyn Program,
) -> Result<Bench, SessionError> {
    if program.configuration() != Configuration::Deha {
        return Err(SessionError::Input(format!(
            "{}: kind {}: the {} bench is a separate configuration; run it with --backend sim, or on its own bench",
            spec.experiment.display(),
            exp.kind.name(),
            exp.kind.name()
        )));
    }
    let hw = hardware::open(rf)
        .map_err(|e| SessionError::Input(format!("--backend hardware ({}): {e}", spec.rig.display())))?;
    let map = rf
        .hardware
        .as_ref()
        .ok_or_else(|| SessionError::Input(format!("{}: no [hardware] section", spec.rig.display())))?;
    Ok(Bench {
        plant: Box::new(hw),
        fitted_in: spec.rig.clone(),
        sensors: hardware::fitted_sensors(rf, map),
        kind: BenchKind::Hardware,
    })
}

/// Checks that the backend scans every channel the program needs (`source`: the file
/// that says which are fitted) and binds them.
fn bind_channels(
    program: &mut dyn Program,
    channels: &[String],
    source: &Path,
    exp: &Experiment,
    exp_path: &Path,
) -> Result<(), SessionError> {
    for need in program.required_channels() {
        if !channels.iter().any(|c| c == need.name()) {
            return Err(SessionError::Input(format!(
                "{}: no sensor channel {:?} fitted for the {} bench; experiment {} needs it",
                source.display(),
                need.name(),
                exp.kind.name(),
                exp_path.display()
            )));
        }
    }
    program.bind(channels).map_err(|e| SessionError::Input(format!("{}: {e}", exp_path.display())))
}

/// The trip limit of every pressure channel (`None` for the others): `fixed` if given,
/// else the rig's `[safety]` limit of that channel. A channel the rig file does not
/// list is looked up in `sensors` (the bench's).
fn pressure_limits(fixed: Option<f64>, rf: &RigFile, channels: &[String], sensors: &[SensorSpec]) -> Vec<Option<f64>> {
    channels
        .iter()
        .map(|c| {
            rf.sensor(c)
                .or_else(|| sensors.iter().find(|s| &s.name == c))
                .filter(|s| s.quantity == Kind::Pressure)
                .map(|_| fixed.unwrap_or_else(|| rf.safety.pressure_limit_of(c)))
        })
        .collect()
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

/// The recording of a run (`out`), with its metadata and attachments, and the
/// observer (the live view) that sees its messages as they are written.
#[allow(clippy::too_many_arguments)]
fn create_recording(
    out: &Path,
    exp: &Experiment,
    rf: &RigFile,
    backend: rec::Backend,
    seed: Option<u64>,
    attachments: &[Attachment],
    channels: &[String],
    observer: Option<Box<dyn rec::Observer>>,
) -> Result<RecordingWriter, SessionError> {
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
    RecordingWriter::create_observed(out, &metadata, attachments, channels, Default::default(), observer).map_err(|e| {
        if e.is_storage_full() {
            SessionError::Failed(format!("{e}: the disk is full; make room or choose another --out"))
        } else {
            // The recording's errors name the file already.
            SessionError::Input(e.to_string())
        }
    })
}

/// The part of a run every backend shares: channels bound and calibrated, pressure
/// limits, pacing, attachments, the recording and the title.
fn assemble(
    spec: &RunSpec,
    rf: RigFile,
    exp: Experiment,
    mut program: Box<dyn Program>,
    bench: Bench,
    live: Option<&LiveServer>,
) -> Result<Prepared, SessionError> {
    let Bench { plant, fitted_in, sensors, kind } = bench;
    let channels = plant.capabilities().channels.clone();
    bind_channels(program.as_mut(), &channels, &fitted_in, &exp, &spec.experiment)?;
    let calibration = ScanCalibration::new(&channels, &sensors).map_err(|e| match &kind {
        BenchKind::Sim { virtual_rig, .. } => SessionError::Input(format!(
            "{}: {e} (channel of the virtual rig {})",
            spec.rig.display(),
            virtual_rig.display()
        )),
        BenchKind::Hardware => SessionError::Input(format!("{}: {e}", spec.rig.display())),
    })?;
    let pressure_limits = pressure_limits(spec.pressure_limit, &rf, &channels, &sensors);
    let position = channels.iter().position(|c| c == Channel::Position.name());
    let mut attachments =
        vec![Attachment::toml("rig.toml", rf.text.clone()), Attachment::toml("experiment.toml", exp.text.clone())];
    let (speed, recorded_as, seed, backend) = match kind {
        BenchKind::Sim { seed, text, .. } => {
            attachments.push(Attachment::toml("virtual-rig.toml", text));
            (
                spec.speed,
                rec::Backend::Sim,
                Some(seed),
                format!("sim backend, seed {seed}, speed {}", spec.speed.as_str()),
            )
        }
        // The card's scan clock paces the loop: no software deadline on top of it.
        BenchKind::Hardware => (Speed::Max, rec::Backend::Hardware, None, "hardware backend".to_string()),
    };
    let period = plant.capabilities().period;
    let observer = live.map(|l| Box::new(l.feed(&channels, period)) as Box<dyn rec::Observer>);
    let writer = create_recording(&spec.out, &exp, &rf, recorded_as, seed, &attachments, &channels, observer)?;
    let title = format!("{} ({}) on {} ({backend})", exp.name, exp.kind.name(), rf.rig.name);
    Ok(Prepared {
        backend: plant,
        program,
        channels: Channels { calibration, pressure_limits, position },
        options: RunOptions { speed, safety: Safety::from_rig(&rf.safety) },
        writer,
        out: spec.out.clone(),
        title,
        live: live.map(|l| Arc::clone(l.stats())),
    })
}

/// Parses and checks everything a run needs, opens its backend and creates its
/// recording: after this only the run itself can fail.
pub fn prepare(spec: &RunSpec) -> Result<Prepared, SessionError> {
    prepare_live(spec, None)
}

/// [`prepare`], the run streamed by the live view `live` (`--live`) as it records.
pub fn prepare_live(spec: &RunSpec, live: Option<&LiveServer>) -> Result<Prepared, SessionError> {
    prepare_inner(spec, &mut |sim| Ok(Box::new(sim)), live)
}

/// What [`prepare_wrapped`] puts around the sim backend.
pub type SimWrapper<'a> = &'a mut dyn FnMut(SimBackend) -> std::io::Result<Box<dyn Plant + Send>>;

/// [`prepare`], with the sim backend handed to `wrap` before the run is assembled
/// around it: a plant that reaches the virtual rig another way (its valve commands
/// through the CAN booster protocol and an emulated board, with a fault injected) runs
/// exactly as `daq run` runs the sim backend. Ignored for the hardware backend.
pub fn prepare_wrapped(spec: &RunSpec, wrap: SimWrapper<'_>) -> Result<Prepared, SessionError> {
    prepare_inner(spec, wrap, None)
}

/// [`prepare_wrapped`], streamed by `live` when given.
pub fn prepare_wrapped_live(
    spec: &RunSpec,
    wrap: SimWrapper<'_>,
    live: Option<&LiveServer>,
) -> Result<Prepared, SessionError> {
    prepare_inner(spec, wrap, live)
}

fn prepare_inner(spec: &RunSpec, wrap: SimWrapper<'_>, live: Option<&LiveServer>) -> Result<Prepared, SessionError> {
    let rf: RigFile = config::rigfile::load(&spec.rig).map_err(input)?;
    let exp = experiment::load(&spec.experiment).map_err(input)?;
    let program = build_program(&exp, &rf.rig, &spec.experiment)?;
    let bench = match &spec.backend {
        BackendChoice::Sim { virtual_rig, seed } => {
            sim_bench(&rf, &exp, program.as_ref(), virtual_rig.as_deref(), *seed, wrap)?
        }
        BackendChoice::Hardware => hardware_bench(spec, &rf, &exp, program.as_ref())?,
    };
    assemble(spec, rf, exp, program, bench, live)
}

/// Runs a prepared experiment: the loop on its own thread; here, every 50 ms,
/// `signalled` (SIGINT/SIGTERM) becomes a clean stop and `progress` hears how far the
/// loop is. Returns once the recording is closed (or could not be: see
/// [`Summary::recording_error`]).
pub fn execute(
    p: Prepared,
    control: &Arc<RunControl>,
    signalled: &AtomicBool,
    mut progress: impl FnMut(Progress),
) -> Result<Summary, SessionError> {
    let Prepared { mut backend, mut program, channels, options, mut writer, out, title, live } = p;
    if let Some(stats) = live {
        let _ = control.live.set(stats);
    }
    let loop_control = Arc::clone(control);
    let realtime = options.speed == Speed::Realtime;
    // Closed when the loop thread ends (or unwinds): the watch below ends at once
    // instead of at its next 50 ms poll.
    let (running, finished) = mpsc::channel::<()>();
    let handle = std::thread::Builder::new()
        .name("daq-loop".into())
        .spawn(move || {
            let _running = running;
            let outcomes = if realtime { crate::realtime::request_for_current_thread() } else { Vec::new() };
            let refused: Vec<String> = outcomes
                .iter()
                .filter_map(|o| o.result.as_ref().err().map(|why| format!("{} refused ({why})", o.what)))
                .collect();
            let notes: Vec<rec::Event> = outcomes.iter().map(|o| o.event()).collect();
            let report =
                runner::run(backend.as_mut(), program.as_mut(), &channels, &options, &mut writer, &loop_control, notes);
            (report, writer, refused)
        })
        .map_err(|e| SessionError::Failed(format!("cannot start the loop thread: {e}")))?;

    loop {
        if signalled.load(Ordering::Relaxed) {
            control.request(runner::Request::Signal);
        }
        progress(Progress {
            ticks: control.ticks.load(Ordering::Relaxed),
            planned: control.planned.load(Ordering::Relaxed),
        });
        if finished.recv_timeout(Duration::from_millis(50)) != Err(RecvTimeoutError::Timeout) {
            break;
        }
    }
    let (report, writer, refused) = handle
        .join()
        .map_err(|_| SessionError::Failed("the loop thread panicked; the recording may be incomplete".into()))?;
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
    let written = if recording_error.is_some() { active } else { out.clone() };
    let size = std::fs::metadata(&written).map(|m| m.len()).unwrap_or(0);
    Ok(Summary { report, out, recording_error, title, dropped, written, size, refused })
}
