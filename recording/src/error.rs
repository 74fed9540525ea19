//! The one error type of the recording module: every variant names the file, and,
//! where it applies, the topic, the field and the message index (0-based, per topic,
//! in file order), so a user can find what is wrong without a debugger.

use std::path::PathBuf;

/// What went wrong writing, reading, recovering or exporting a recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file system refused (open, read, write, rename, sync).
    #[error("{}: {source}", file.display())]
    Io {
        /// File concerned.
        file: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic (random bytes, another format).
    #[error("{}: not an MCAP file (it does not start with the MCAP magic bytes)", file.display())]
    NotMcap {
        /// File concerned.
        file: PathBuf,
    },
    /// The file stops before its end (killed writer, copy cut short, `.active` file).
    #[error(
        "{}: recording is cut short: it {detail} at byte {offset} of {len}; {kept} complete messages \
         precede that point (run `daq recover {}` to rebuild a complete file)",
        file.display(), file.display()
    )]
    Truncated {
        /// File concerned.
        file: PathBuf,
        /// Offset of the first byte that cannot be read as a complete record.
        offset: u64,
        /// File length.
        len: u64,
        /// What was found there.
        detail: String,
        /// Messages readable before that point.
        kept: u64,
    },
    /// A record is malformed: bad CRC, undecodable chunk, inconsistent lengths.
    #[error("{}: corrupt MCAP data at byte {offset}: {detail}", file.display())]
    Corrupt {
        /// File concerned.
        file: PathBuf,
        /// Offset of the record.
        offset: u64,
        /// What is wrong.
        detail: String,
    },
    /// A FORMAT.md topic has the wrong schema or encoding.
    #[error("{}: topic {topic}: {detail}", file.display())]
    WrongSchema {
        /// File concerned.
        file: PathBuf,
        /// Topic.
        topic: String,
        /// Expected vs found.
        detail: String,
    },
    /// A message lacks a field FORMAT.md requires.
    #[error("{}: topic {topic}, message {index}: required field `{field}` is missing", file.display())]
    MissingField {
        /// File concerned.
        file: PathBuf,
        /// Topic.
        topic: String,
        /// Field name.
        field: String,
        /// Message index within the topic (0-based).
        index: usize,
    },
    /// A field holds `NaN`, `Infinity` or `null` where FORMAT.md wants a finite number
    /// (a non-finite value is a sensor fault: omit the field and emit an event).
    #[error(
        "{}: topic {topic}, message {index}: field `{field}` is {token}, but the recording format (docs/recording-format.md) allows only \
         finite numbers (a non-finite value must be omitted and reported as an event)",
        file.display()
    )]
    NotFinite {
        /// File concerned.
        file: PathBuf,
        /// Topic.
        topic: String,
        /// Field name.
        field: String,
        /// Message index within the topic (0-based).
        index: usize,
        /// The offending token (`NaN`, `Infinity`, `-Infinity`, `null`).
        token: String,
    },
    /// A field has the wrong JSON type (string for number, fraction for integer, ...).
    #[error("{}: topic {topic}, message {index}: field `{field}`: expected {expected}", file.display())]
    WrongType {
        /// File concerned.
        file: PathBuf,
        /// Topic.
        topic: String,
        /// Field name.
        field: String,
        /// Message index within the topic (0-based).
        index: usize,
        /// What FORMAT.md wants.
        expected: String,
    },
    /// A field has a value outside its allowed set (valve 2, mode "fast", ...).
    #[error("{}: topic {topic}, message {index}: field `{field}`: {detail}", file.display())]
    InvalidValue {
        /// File concerned.
        file: PathBuf,
        /// Topic.
        topic: String,
        /// Field name.
        field: String,
        /// Message index within the topic (0-based).
        index: usize,
        /// What is wrong.
        detail: String,
    },
    /// A message payload is not valid JSON.
    #[error("{}: topic {topic}, message {index}: invalid JSON at byte {pos}: {detail}", file.display())]
    BadJson {
        /// File concerned.
        file: PathBuf,
        /// Topic.
        topic: String,
        /// Message index within the topic (0-based).
        index: usize,
        /// Byte position within the message.
        pos: usize,
        /// What is wrong.
        detail: String,
    },
    /// The `run` metadata record is missing or malformed.
    #[error("{}: {detail}", file.display())]
    Metadata {
        /// File concerned.
        file: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// Arguments given to the writer or to recover/export are unusable.
    #[error("{}: {detail}", file.display())]
    InvalidInput {
        /// File concerned.
        file: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// The writer refuses to overwrite a recording (or a leftover `.active` file).
    #[error("{}: already exists; {hint}", file.display())]
    AlreadyExists {
        /// File concerned.
        file: PathBuf,
        /// What to do.
        hint: String,
    },
    /// The `mcap` crate reported an error while writing.
    #[error("{}: writing MCAP failed: {source}", file.display())]
    Mcap {
        /// File concerned.
        file: PathBuf,
        /// Cause.
        source: mcap::McapError,
    },
    /// A library this module calls panicked; caught so that bad input never aborts
    /// the caller (last resort, should not happen).
    #[error("{}: internal error ({detail}); please report it with the file", file.display())]
    Internal {
        /// File concerned.
        file: PathBuf,
        /// Panic message.
        detail: String,
    },
    /// Building a DataFrame or writing CSV/Parquet failed.
    #[cfg(feature = "polars")]
    #[error("{}: {detail}", file.display())]
    Export {
        /// File concerned.
        file: PathBuf,
        /// What failed.
        detail: String,
    },
}

impl RecordingError {
    /// Whether the file system refused because the disk (or the quota, or the
    /// process's file-size limit) is full: the one write error an operator fixes by
    /// making room, so the daemon names it (`disk_full`) instead of a generic failure.
    pub fn is_storage_full(&self) -> bool {
        let io = match self {
            RecordingError::Io { source, .. } => source,
            RecordingError::Mcap { source: mcap::McapError::Io(source), .. } => source,
            _ => return false,
        };
        matches!(io.raw_os_error(), Some(libc::ENOSPC | libc::EFBIG | libc::EDQUOT))
            || matches!(
                io.kind(),
                std::io::ErrorKind::StorageFull | std::io::ErrorKind::FileTooLarge | std::io::ErrorKind::QuotaExceeded
            )
    }

    pub(crate) fn io(file: impl Into<PathBuf>, source: std::io::Error) -> Self {
        RecordingError::Io { file: file.into(), source }
    }
}

/// Panic payload as text (for [`RecordingError::Internal`]).
pub(crate) fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "panic".into()
    }
}

#[cfg(test)]
mod storage_full_tests {
    use super::RecordingError;
    use std::io::Error;

    #[test]
    fn a_full_disk_a_quota_and_a_file_size_limit_are_storage_full_and_nothing_else_is() {
        let io = |code| RecordingError::io("r.mcap.active", Error::from_raw_os_error(code));
        let mcap = |code| RecordingError::Mcap {
            file: "r.mcap.active".into(),
            source: mcap::McapError::Io(Error::from_raw_os_error(code)),
        };
        for code in [libc::ENOSPC, libc::EFBIG, libc::EDQUOT] {
            assert!(io(code).is_storage_full(), "os error {code}");
            assert!(mcap(code).is_storage_full(), "os error {code} through mcap");
        }
        for code in [libc::EACCES, libc::EIO, libc::EROFS] {
            assert!(!io(code).is_storage_full(), "os error {code}");
            assert!(!mcap(code).is_storage_full(), "os error {code} through mcap");
        }
        assert!(!RecordingError::NotMcap { file: "x".into() }.is_storage_full());
    }
}
