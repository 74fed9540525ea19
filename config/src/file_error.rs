//! What the TOML input files other than rig files (experiments, validation
//! thresholds) share: an error that names the file, the line and the dotted key, and
//! the line index that finds the line of a parser span.

use std::fmt;
use std::path::PathBuf;

/// An error in a TOML input file: `file:line: key k: message`.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyError {
    /// The file.
    pub file: PathBuf,
    /// 1-based line (0 = unknown / whole file).
    pub line: usize,
    /// The dotted key (empty = whole file).
    pub key: String,
    /// What is wrong and what was expected.
    pub message: String,
}

impl fmt::Display for KeyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if self.line > 0 {
            write!(f, ":{}", self.line)?;
        }
        if !self.key.is_empty() {
            write!(f, ": key {}", self.key)?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for KeyError {}

/// Byte offset → 1-based line of a text.
#[derive(Debug, Clone)]
pub struct LineIndex {
    starts: Vec<usize>,
}

impl LineIndex {
    /// The index of `text`.
    pub fn new(text: &str) -> LineIndex {
        let mut starts = vec![0];
        starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        LineIndex { starts }
    }

    /// 1-based line of a byte offset.
    pub fn line(&self, offset: usize) -> usize {
        self.starts.partition_point(|&s| s <= offset).max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_and_message() {
        let ix = LineIndex::new("a = 1\nb = 2\n\nc = 3");
        assert_eq!([ix.line(0), ix.line(6), ix.line(12), ix.line(13)], [1, 2, 3, 4]);
        let e = KeyError { file: "x.toml".into(), line: 4, key: "c".into(), message: "bad".into() };
        assert_eq!(e.to_string(), "x.toml:4: key c: bad");
        let whole = KeyError { line: 0, key: String::new(), ..e };
        assert_eq!(whole.to_string(), "x.toml: bad");
    }
}
