//! The one error of every file a lab writes (rig, virtual-rig sensor models,
//! experiment, validation thresholds, design requirements and targets): every message
//! names the file, the line and the dotted key, and says what was expected, so a
//! researcher fixes the file without reading code, whichever file it is.

use std::fmt;
use std::path::PathBuf;

/// Where in a file something is wrong: `rigs/x.toml:12: key cylinder.A_A`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// The file, as the caller named it.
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

/// Why a file was rejected. The `Display` text is the one-paragraph message the
/// command-line programs print (exit code 2). Locations are boxed to keep the error,
/// and every `Result` of the readers, small.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file could not be read.
    #[error("{}: cannot read the {what}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the file is (`"rig file"`, `"experiment file"`), so the message says
        /// which of the inputs of a command is missing.
        what: &'static str,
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
    /// A name the format does not know (an experiment kind, a valve): unlike
    /// [`FileError::Invalid`] the message leads with the name, which is what was
    /// mistyped.
    #[error("{at}: unknown {what} {name:?}; expected one of: {allowed}")]
    UnknownName {
        /// The offending key (or list element).
        at: Box<Location>,
        /// What the name names (`"experiment kind"`, `"valve"`).
        what: String,
        /// The name as written.
        name: String,
        /// The names allowed, comma-separated.
        allowed: String,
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

impl FileError {
    /// File, line and key of the error (`None` for an I/O error).
    pub fn location(&self) -> Option<&Location> {
        match self {
            FileError::Io { .. } => None,
            FileError::Syntax { at, .. }
            | FileError::Missing { at, .. }
            | FileError::Unknown { at, .. }
            | FileError::Invalid { at, .. }
            | FileError::NonPhysical { at, .. }
            | FileError::UnknownName { at, .. }
            | FileError::DuplicateSensor { at, .. } => Some(&**at),
        }
    }

    /// The same error saying `expected` instead of what the reader expected, for a
    /// key read as a generic kind under a narrower name (a frequency read as a
    /// rotational speed, a word or a quantity). Only a missing or invalid value has an
    /// expectation; every other error is returned as it is.
    pub fn expecting(self, expected: impl Into<String>) -> FileError {
        match self {
            FileError::Missing { at, .. } => FileError::Missing { at, expected: expected.into() },
            FileError::Invalid { at, got, note, .. } => FileError::Invalid { at, expected: expected.into(), got, note },
            other => other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(line: usize, key: &str) -> Box<Location> {
        Box::new(Location { file: "x.toml".into(), line, key: key.into() })
    }

    #[test]
    fn messages_name_file_line_and_key() {
        let e = FileError::Unknown { at: at(4, "c"), allowed: "a, b".into() };
        assert_eq!(e.to_string(), "x.toml:4: key c: unknown key; expected one of: a, b");
        let e = FileError::Syntax { at: at(2, ""), message: "bad".into() };
        assert_eq!(e.to_string(), "x.toml:2: not valid TOML: bad");
        let e = FileError::UnknownName {
            at: at(1, "kind"),
            what: "experiment kind".into(),
            name: "wobble".into(),
            allowed: "position, pump-leakage".into(),
        };
        assert_eq!(
            e.to_string(),
            "x.toml:1: key kind: unknown experiment kind \"wobble\"; expected one of: position, pump-leakage"
        );
        let io = std::io::Error::from(std::io::ErrorKind::NotFound);
        let e = FileError::Io { path: "e.toml".into(), what: "experiment file", source: io };
        assert!(e.to_string().starts_with("e.toml: cannot read the experiment file: "), "{e}");
        assert_eq!(e.location(), None);
    }

    #[test]
    fn expecting_replaces_only_the_expectation() {
        let e =
            FileError::Invalid { at: at(3, "f"), expected: "a rotational speed".into(), got: "1".into(), note: None };
        assert_eq!(e.expecting("a frequency").to_string(), "x.toml:3: key f: expected a frequency, got 1");
        let e = FileError::Missing { at: at(3, "f"), expected: "a rotational speed".into() };
        assert_eq!(e.expecting("a frequency").to_string(), "x.toml:3: key f: missing; expected a frequency");
        let e = FileError::NonPhysical { at: at(3, "f"), requirement: "> 0".into(), got: "-1".into() };
        assert_eq!(e.expecting("a frequency").to_string(), "x.toml:3: key f: expected > 0, got -1");
    }
}
