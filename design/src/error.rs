//! Errors of the design tool: input errors (requirements, target, rig files, command
//! line) name the file, the line and the key, like every other input file of the
//! bench; the binary prints one paragraph and exits 2 for bad input, 1 for a failed
//! run (verification, writing outputs).

use config::FileError;
use std::path::PathBuf;

/// Why a design could not be made or reported.
#[derive(Debug, thiserror::Error)]
pub enum DesignError {
    /// A requirements, target or rig file is malformed, or asks for what no design
    /// can meet (`file:line: key k: …`).
    #[error(transparent)]
    File(#[from] FileError),
    /// A command-line value is malformed (`--load`, `--speed`, `--target`).
    #[error("{option}: {message}")]
    Argument {
        /// The option, e.g. `--load`.
        option: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// An output (plot, rig file) could not be written.
    #[error("{}: {message}", file.display())]
    Output {
        /// The file.
        file: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The search or the verification run failed (solver error).
    #[error("{0}")]
    Failed(String),
}

impl DesignError {
    /// Process exit code: 2 bad input, 1 failed.
    pub fn exit_code(&self) -> i32 {
        match self {
            DesignError::File(_) | DesignError::Argument { .. } => 2,
            DesignError::Output { .. } | DesignError::Failed(_) => 1,
        }
    }

    /// A command-line error.
    pub fn argument(option: &str, message: impl Into<String>) -> DesignError {
        DesignError::Argument { option: option.to_string(), message: message.into() }
    }
}

/// Result of the design crate.
pub type Result<T> = std::result::Result<T, DesignError>;
