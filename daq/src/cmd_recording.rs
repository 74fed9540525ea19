//! `daq export` and `daq recover`: thin wrappers over `recording`.
//!
//! Human text goes to stderr; nothing is printed on stdout. Exit 2 for bad input
//! (unreadable, truncated, corrupt or non-conforming recording, output that would
//! be overwritten), 1 when writing the output fails.

use crate::Failure;
use recording::{self, RecordingError};
#[cfg(feature = "export")]
use recording::{ExportFormat, Recording};
use std::path::{Path, PathBuf};

/// Output formats of `daq export`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Format {
    /// One CSV file per topic (header line, `.` decimal point).
    Csv,
    /// One Parquet file per topic.
    Parquet,
}

/// Arguments of `daq export`.
#[derive(clap::Args)]
pub struct ExportArgs {
    /// The recording (F.mcap).
    pub file: PathBuf,
    /// Output format.
    #[arg(long, value_enum)]
    pub format: Format,
    /// Directory for the files (created if needed): sensors.csv, command.csv, ...
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `daq recover`.
#[derive(clap::Args)]
pub struct RecoverArgs {
    /// The recording cut short (usually F.mcap.active).
    pub file: PathBuf,
    /// Where the rebuilt recording goes (default: FILE without `.active`).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Exit code for a library error: problems with the input are bad input (2),
/// failures to produce the output are failures (1).
fn failure(e: RecordingError, input: &Path) -> Failure {
    let msg = e.to_string();
    match &e {
        RecordingError::Io { file, .. } if file != input => Failure::failed(msg),
        RecordingError::Mcap { .. } | RecordingError::Internal { .. } => Failure::failed(msg),
        #[cfg(feature = "export")]
        RecordingError::Export { .. } => Failure::failed(msg),
        _ => Failure::input(msg),
    }
}

/// `daq export` in a build without the `export` feature (polars): what is wrong with
/// the file is said first (it would be after a rebuild too), then how to build export.
#[cfg(not(feature = "export"))]
pub fn export(args: ExportArgs) -> Result<(), Failure> {
    recording::Recording::open(&args.file).map_err(|e| failure(e, &args.file))?;
    Err(Failure::input(format!(
        "{}: this daq was built without the `export` feature (csv/parquet through polars); rebuild with `cargo build -p daq --features export`",
        args.file.display()
    )))
}

/// `daq export F.mcap --format csv|parquet --out DIR`: one file per topic.
#[cfg(feature = "export")]
pub fn export(args: ExportArgs) -> Result<(), Failure> {
    let rec = Recording::open(&args.file).map_err(|e| failure(e, &args.file))?;
    let format = match args.format {
        Format::Csv => ExportFormat::Csv,
        Format::Parquet => ExportFormat::Parquet,
    };
    let files = recording::export(&rec, format, &args.out).map_err(|e| failure(e, &args.file))?;
    for f in &files {
        eprintln!("wrote {}", f.display());
    }
    let others: Vec<&str> = rec
        .topics
        .iter()
        .filter(|t| recording::Topic::from_name(&t.topic).is_none())
        .map(|t| t.topic.as_str())
        .collect();
    if !others.is_empty() {
        eprintln!("not exported (not topics of docs/recording-format.md): {}", others.join(", "));
    }
    eprintln!("{}: exported {} topics to {}", args.file.display(), files.len(), args.out.display());
    Ok(())
}

/// `daq recover F.mcap.active [--out F.mcap]`: rebuild a complete recording.
pub fn recover(args: RecoverArgs) -> Result<(), Failure> {
    let r = recording::recover(&args.file, args.out.as_deref()).map_err(|e| failure(e, &args.file))?;
    let cut = match r.truncated_at {
        Some(at) => format!("the input stops being readable at byte {at} ({} bytes dropped)", r.bytes_dropped),
        None => "the input was complete".to_string(),
    };
    eprintln!(
        "{}: kept {} messages in {} chunks, {} attachments, {} metadata records; {cut}{}{}",
        args.file.display(),
        r.messages,
        r.chunks,
        r.attachments,
        r.metadata,
        if r.chunks_skipped > 0 { format!("; {} corrupt chunks skipped", r.chunks_skipped) } else { String::new() },
        if r.orphan_messages > 0 {
            format!("; {} messages without a channel dropped", r.orphan_messages)
        } else {
            String::new()
        },
    );
    eprintln!("wrote {}", r.output.display());
    Ok(())
}
