//! The one error type of the identification library. Every variant names the file
//! (and, where it applies, the window or field) because the user of a fit tool has a
//! recording and a rig file in front of them, not a debugger.

use std::path::PathBuf;

/// What went wrong reading the inputs or fitting.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    /// The recording could not be read or lacks a topic, field or channel.
    #[error(transparent)]
    Recording(#[from] recording::RecordingError),
    /// The rig file (given with `--rig` or attached to the recording) is invalid.
    #[error(transparent)]
    Rig(#[from] config::FileError),
    /// The input is readable but does not hold what the experiment needs (no phases
    /// of this experiment, a missing channel, a window with the rod at a stop, ...).
    #[error("{}: {field}: {detail}", file.display())]
    Input {
        /// File concerned.
        file: PathBuf,
        /// Field, channel, phase or window concerned.
        field: String,
        /// What is wrong and what was expected.
        detail: String,
    },
    /// The data was valid but the fit did not give a usable result.
    #[error("fit failed: {0}")]
    Fit(String),
    /// The rig file given with `--write-rig` was not updated: the edited file would
    /// not be valid, or it could not be written.
    #[error(transparent)]
    WriteRig(#[from] config::rigwrite::SaveError),
    /// Writing an output (a plot) failed.
    #[error("{}: {detail}", file.display())]
    Output {
        /// File concerned.
        file: PathBuf,
        /// What failed.
        detail: String,
    },
}

impl IdentifyError {
    /// Exit code of the `identify` binary for this error (DESIGN.md): 1 for a fit
    /// that failed, 2 for bad input (including unwritable outputs).
    pub fn exit_code(&self) -> i32 {
        match self {
            IdentifyError::Fit(_) => 1,
            _ => 2,
        }
    }

    /// Shorthand for an [`IdentifyError::Input`].
    pub fn input(file: impl Into<PathBuf>, field: impl Into<String>, detail: impl Into<String>) -> IdentifyError {
        IdentifyError::Input { file: file.into(), field: field.into(), detail: detail.into() }
    }
}

/// Result alias of the library.
pub type Result<T> = std::result::Result<T, IdentifyError>;
