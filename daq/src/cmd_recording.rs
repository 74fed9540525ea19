//! `daq export` and `daq recover` (work in progress).

use crate::Failure;
use std::path::PathBuf;

/// Arguments of `daq export`.
#[derive(clap::Args)]
pub struct ExportArgs {
    /// The recording to export.
    pub file: PathBuf,
}

/// Arguments of `daq recover`.
#[derive(clap::Args)]
pub struct RecoverArgs {
    /// The recording cut short.
    pub file: PathBuf,
}

/// Export a recording, one file per topic.
pub fn export(args: ExportArgs) -> Result<(), Failure> {
    Err(Failure::failed(format!("{}: export not implemented yet", args.file.display())))
}

/// Rebuild a recording cut short by a crash.
pub fn recover(args: RecoverArgs) -> Result<(), Failure> {
    Err(Failure::failed(format!("{}: recover not implemented yet", args.file.display())))
}
