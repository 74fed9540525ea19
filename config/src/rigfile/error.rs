//! Errors of rig files: every message names the file, the line and the dotted key,
//! and says what was expected, so a researcher fixes the file without reading code.

use std::fmt;
use std::path::PathBuf;

/// Where in a rig file something is wrong: `rigs/x.toml:12: key cylinder.A_A`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// The rig file, as the caller named it.
    pub file: PathBuf,
    /// Line, 1-based.
    pub line: usize,
    /// Dotted key (`cylinder.A_A`, `pumps.pump[0].displacement`, `sensors[2].name`);
    /// empty for an error that has no key (a TOML syntax error).
    pub key: String,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.file.display(), self.line)?;
        if !self.key.is_empty() {
            write!(f, ": key {}", self.key)?;
        }
        Ok(())
    }
}

/// Why a rig file was rejected. The `Display` text is the one-paragraph message the
/// command-line programs print (exit code 2). Locations are boxed to keep the error,
/// and every `Result` of the parser, small.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// The file could not be read.
    #[error("{}: cannot read the rig file: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Not valid TOML (including a key defined twice).
    #[error("{at}: not valid TOML: {message}")]
    Syntax {
        /// Where the parser stopped (no key).
        at: Box<Location>,
        /// The TOML parser's message.
        message: String,
    },
    /// A required key or section is absent.
    #[error("{at}: missing; expected {expected}")]
    Missing {
        /// The section that lacks it (its header line) and the missing key.
        at: Box<Location>,
        /// What the key should hold.
        expected: String,
    },
    /// A key this format does not define (often a typo).
    #[error("{at}: unknown key; expected one of: {allowed}")]
    Unknown {
        /// The unknown key.
        at: Box<Location>,
        /// The keys allowed in that section, comma-separated.
        allowed: String,
    },
    /// Wrong type, wrong unit, unparseable quantity, NaN or infinity, unknown choice.
    #[error("{at}: expected {expected}, got {got}{}", note.as_ref().map(|n| format!(" ({n})")).unwrap_or_default())]
    Invalid {
        /// The offending key.
        at: Box<Location>,
        /// What the key should hold, with an example.
        expected: String,
        /// The value as written in the file.
        got: String,
        /// Why the value was not accepted, when the value alone does not say it.
        note: Option<String>,
    },
    /// A value of the right kind that no physical rig can have (negative area,
    /// c_d above 1, unsorted leakage table, …).
    #[error("{at}: expected {requirement}, got {got}")]
    NonPhysical {
        /// The offending key.
        at: Box<Location>,
        /// The condition the value must meet.
        requirement: String,
        /// The value as written in the file.
        got: String,
    },
    /// Two `[[sensors]]` entries with the same name.
    #[error("{at}: duplicate sensor {name:?} (first defined at line {first_line})")]
    DuplicateSensor {
        /// The second definition.
        at: Box<Location>,
        /// The sensor name.
        name: String,
        /// Line of the first definition.
        first_line: usize,
    },
}

impl RigError {
    /// File, line and key of the error (`None` for an I/O error).
    pub fn location(&self) -> Option<&Location> {
        match self {
            RigError::Io { .. } => None,
            RigError::Syntax { at, .. }
            | RigError::Missing { at, .. }
            | RigError::Unknown { at, .. }
            | RigError::Invalid { at, .. }
            | RigError::NonPhysical { at, .. }
            | RigError::DuplicateSensor { at, .. } => Some(&**at),
        }
    }
}
