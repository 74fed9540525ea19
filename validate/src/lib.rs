//! # validate — replay bench recordings through the model and score the agreement
//!
//! The lab validates its model the way the original study did (issue 6): the recorded
//! inputs of a run (position reference, measured load force, reservoir pressure) are
//! replayed through the model with a rig file's parameters, and model and bench are
//! compared signal by signal.
//!
//! One module per step of that pipeline:
//! - [`align`]: a recording → one per-tick grid of everything recorded (sensors,
//!   setpoint, commands), keyed by `seq`, with every missing input named;
//! - [`replay`]: the grid → the simulated bench ([`model::circuits::DehaBench`]), driven
//!   either by the model's own controller ([`model::controller::Controller`], the code
//!   the daemon runs) or by the recorded valve commands;
//! - [`metrics`]: RMSE, fit, maximum error, step and hold metrics (from
//!   [`model::experiment`]), valve switchings, energy ([`model::energy`]);
//! - [`tube`]: the whole-trajectory tube check;
//! - [`thresholds`]: the CI limits file and the list of violated limits;
//! - [`report`]: Markdown tables and PNG overlays;
//! - [`export`]: the simulated signals as a recording (FORMAT.md).
//!
//! [`validate_file`] runs the pipeline for one file; the `validate` binary parses
//! arguments, runs files in parallel and prints.

#![warn(missing_docs)]

pub mod align;
pub mod export;
pub mod metrics;
pub mod replay;
pub mod report;
pub mod simulate;
pub mod thresholds;
pub mod tube;

use config::rigfile::RigFile;
use model::Channel;
use recording::{Recording, RecordingError};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The compared signals, in report order: position, chamber pressures, pump outlets,
/// pump line (FORMAT.md's reserved sensor names).
pub const SIGNALS: [Channel; 9] = [
    Channel::Position,
    Channel::ChamberA,
    Channel::ChamberB,
    Channel::ChamberC,
    Channel::ChamberD,
    Channel::PumpOutlet1,
    Channel::PumpOutlet2,
    Channel::PumpOutlet3,
    Channel::PumpLine,
];

/// How a compared signal prints: the factor from SI and the unit (mm for the
/// position, bar for the pressures; [`model::channel::Quantity::reading_unit`]).
pub fn display_scale(signal: &str) -> (f64, &'static str) {
    Channel::from_name(signal).map_or(model::channel::Quantity::Pressure, Channel::quantity).reading_unit()
}

/// How the model is driven on replay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// The model's own controller closes the loop on the recorded reference.
    ClosedLoop,
    /// The recorded valve commands drive the plant directly (plant-only validation).
    Valves,
}

impl Mode {
    /// The name used on the command line and in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::ClosedLoop => "closed-loop",
            Mode::Valves => "valves",
        }
    }
}

/// Why a file could not be validated. Every variant names the file (and the field
/// where one applies) so the binary can print one readable paragraph.
#[derive(Debug, thiserror::Error)]
pub enum ValidateError {
    /// The recording cannot be read (not MCAP, truncated, NaN, missing field, …).
    #[error("{0}")]
    Recording(#[from] RecordingError),
    /// The recording reads but lacks something validation needs.
    #[error("{}: {field}: {message}", file.display())]
    Input {
        /// The recording (or attachment) concerned.
        file: PathBuf,
        /// The topic/field or attachment/key.
        field: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// The model could not be integrated over the recording (a model or rig problem,
    /// not bad input: counted as a failed validation).
    #[error("{}: replay failed at t = {t:.3} s: {message}", file.display())]
    Replay {
        /// The recording.
        file: PathBuf,
        /// Simulated time of the failure [s].
        t: f64,
        /// The solver's message.
        message: String,
    },
    /// The export file could not be written.
    #[error("{}: export failed: {message}", file.display())]
    Export {
        /// The export file.
        file: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The report (Markdown or a plot) could not be written.
    #[error("{}: report failed: {message}", file.display())]
    Report {
        /// The file being written.
        file: PathBuf,
        /// What went wrong.
        message: String,
    },
}

impl ValidateError {
    /// True for bad input (exit code 2); false for a failed replay or export (exit 1).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, ValidateError::Recording(_) | ValidateError::Input { .. })
    }

    pub(crate) fn input(file: &Path, field: impl Into<String>, message: impl Into<String>) -> ValidateError {
        ValidateError::Input { file: file.to_path_buf(), field: field.into(), message: message.into() }
    }
}

/// Options of one validation (shared by every file of a run).
#[derive(Debug, Clone)]
pub struct Options {
    /// How the model is driven.
    pub mode: Mode,
    /// Tube and limit settings.
    pub thresholds: thresholds::Thresholds,
}

/// Everything computed for one file: the scores (serialised as the JSON
/// object) and the signals behind them (for the report and the export).
#[derive(Debug, Clone)]
pub struct FileValidation {
    /// The scores.
    pub result: metrics::FileResult,
    /// The recorded grid.
    pub aligned: align::Aligned,
    /// The simulated run.
    pub sim: replay::Simulated,
    /// The recording's metadata (carried into an export).
    pub metadata: recording::RunMetadata,
    /// The recording's `experiment.toml` (carried into an export).
    pub experiment: Option<recording::Attachment>,
}

/// Reads, replays and scores one recording against a rig file. `progress` is called
/// with (ticks done, ticks total) now and then during the replay.
pub fn validate_file(
    path: &Path,
    rig: &RigFile,
    options: &Options,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<FileValidation, ValidateError> {
    let rec = Recording::open(path)?;
    validate_recording(&rec, rig, options, progress)
}

/// [`validate_file`] on a recording already read.
pub fn validate_recording(
    rec: &Recording,
    rig: &RigFile,
    options: &Options,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<FileValidation, ValidateError> {
    let aligned = align::align(rec, options.mode)?;
    let setup = replay::Setup::from_recording(rec, rig, options.mode)?;
    let sim = replay::replay(&setup, &aligned, options.mode, progress)?;
    let mut result = metrics::score(&aligned, &sim, &setup, options)?;
    result.violations = options.thresholds.check(&result);
    Ok(FileValidation {
        result,
        aligned,
        sim,
        metadata: rec.metadata.clone(),
        experiment: rec.attachment("experiment.toml").cloned(),
    })
}
