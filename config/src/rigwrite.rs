//! Editing rig files in place (write-back): the tools that compute rig parameters
//! (`identify --write-rig`, `design --write-rig`) put their values into a rig file
//! with toml_edit, so the rest of the file — comments, order, layout, the unit style
//! of each key — stays as the lab wrote it, and every change is reported as
//! `key: old -> new`.
//!
//! The edited text is parsed as a rig file ([`crate::rigfile::parse`]) before it is
//! written, and written atomically (a temporary file next to it, then a rename), so a
//! write-back never leaves a rig file the daemon refuses, nor half a file. Which keys
//! to set is the tools' business; this module only edits, checks and writes.

use crate::reader::{dotted, read_file, Source};
use crate::rigfile::{self, RigFile};
use crate::FileError;
use std::path::{Path, PathBuf};
use toml_edit::{DocumentMut, Item, Table, Value};

/// One changed key, for the report of a write-back.
#[derive(Debug, Clone, PartialEq)]
pub struct Change {
    /// Dotted key, e.g. `friction.positive.F_S` or `pumps.pump[0].leakage_table`.
    pub key: String,
    /// Value before, as written in the file (`None`: the key is new).
    pub old: Option<String>,
    /// Value after, as written (`None`: the key was removed).
    pub new: Option<String>,
}

impl std::fmt::Display for Change {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let show = |v: &Option<String>, none: &'static str| v.as_deref().unwrap_or(none).to_string();
        write!(f, "{}: {} -> {}", self.key, show(&self.old, "(new)"), show(&self.new, "(removed)"))
    }
}

/// Why an edited rig file was not written.
#[derive(Debug, thiserror::Error)]
pub enum SaveError {
    /// The edited text is not a valid rig file (a value set breaks a rule of the
    /// format): nothing was written.
    #[error("{}: the updated rig file would not be valid, nothing written: {source}", path.display())]
    Invalid {
        /// The file that was to be written.
        path: PathBuf,
        /// Why the edited text is not a valid rig file.
        source: FileError,
    },
    /// The file could not be written (the original, if any, is unchanged).
    #[error("{}: cannot write: {source}", path.display())]
    Write {
        /// The file that was to be written.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// A number with `digits` significant digits, as short as it can be written
/// (`798.9612` → `798.96`, `2.5e-13` stays `2.5e-13`): the precision a fit or a
/// design carries, without the noise digits of an f64.
pub fn sig(v: f64, digits: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let e = v.abs().log10().floor() as i32;
    if (-3..6).contains(&e) {
        let dec = (digits as i32 - 1 - e).max(0) as usize;
        let s = format!("{v:.dec$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{:.*e}", digits.max(1) - 1, v);
        // 2.500e-13 → 2.5e-13
        match s.split_once('e') {
            Some((m, x)) if m.contains('.') => format!("{}e{x}", m.trim_end_matches('0').trim_end_matches('.')),
            _ => s,
        }
    }
}

/// A quantity string `"<number> <unit>"` with five significant digits (the rig
/// files' style: the unit a lab reads, not SI).
pub fn quantity(v: f64, unit: &str) -> Value {
    Value::from(format!("{} {unit}", sig(v, 5)))
}

/// A value as written, without its comments and spacing (for [`Change`]).
fn bare(v: &Value) -> String {
    let mut v = v.clone();
    v.decor_mut().clear();
    v.to_string()
}

/// A rig file being edited: the document, the file it will be written to, and the
/// changes so far.
#[derive(Debug)]
pub struct RigEdit {
    path: PathBuf,
    doc: DocumentMut,
    changes: Vec<Change>,
}

impl RigEdit {
    /// Reads the rig file `path` for editing in place.
    pub fn open(path: &Path) -> Result<RigEdit, FileError> {
        RigEdit::copy_of(path, path)
    }

    /// Reads the rig file `template` for editing into a new rig file `out` (the
    /// template is left as it is); read and syntax errors name the template.
    pub fn copy_of(template: &Path, out: &Path) -> Result<RigEdit, FileError> {
        RigEdit::parse(&read_file(template, "rig file")?, template, out)
    }

    /// Rig-file text read from `from` (named in a syntax error), to be written to `out`.
    fn parse(text: &str, from: &Path, out: &Path) -> Result<RigEdit, FileError> {
        let doc = text.parse::<DocumentMut>().map_err(|e| Source::new(from, text).syntax(&e))?;
        Ok(RigEdit { path: out.to_path_buf(), doc, changes: Vec::new() })
    }

    /// The table at `table` (`["valves", "V_PA"]`; `[]` for the root), if the file has it.
    fn table_mut(&mut self, table: &[&str]) -> Option<&mut Table> {
        let mut t: &mut Table = self.doc.as_table_mut();
        for name in table {
            t = t.get_mut(name).and_then(Item::as_table_mut)?;
        }
        Some(t)
    }

    /// True if the file has the table `table` (to refuse a template that lacks a
    /// section rather than create one with nothing else in it).
    pub fn has_table(&self, table: &[&str]) -> bool {
        let mut t = self.doc.as_table();
        for name in table {
            match t.get(name).and_then(Item::as_table) {
                Some(x) => t = x,
                None => return false,
            }
        }
        true
    }

    /// Number of entries of the array of tables at `array` (`["pumps", "pump"]`), if any.
    pub fn entries(&self, array: &[&str]) -> Option<usize> {
        let (last, parents) = array.split_last()?;
        let mut t = self.doc.as_table();
        for name in parents {
            t = t.get(name).and_then(Item::as_table)?;
        }
        t.get(last).and_then(Item::as_array_of_tables).map(|a| a.len())
    }

    /// Sets `key` in the table at `table` (created if absent; implicit parents stay
    /// implicit), keeping the old value's comments and spacing.
    pub fn set(&mut self, table: &[&str], key: &str, value: Value) {
        let mut t: &mut Table = self.doc.as_table_mut();
        for name in table {
            if !t.contains_key(name) {
                let mut nt = Table::new();
                nt.set_implicit(true);
                t.insert(name, Item::Table(nt));
            }
            t = match t.get_mut(name).and_then(Item::as_table_mut) {
                Some(x) => x,
                None => return,
            };
        }
        t.set_implicit(false);
        let change = put(t, key, value);
        self.record(&table.join("."), key, change);
    }

    /// Sets `key` in entry `index` of the array of tables at `array` (e.g.
    /// `["pumps", "pump"]`), removing the keys in `remove` (e.g. the other form of the
    /// leakage). Returns false when there is no such entry.
    pub fn set_in_array(&mut self, array: &[&str], index: usize, key: &str, value: Value, remove: &[&str]) -> bool {
        let Some((last, parents)) = array.split_last() else { return false };
        let Some(entry) = self
            .table_mut(parents)
            .and_then(|t| t.get_mut(last))
            .and_then(Item::as_array_of_tables_mut)
            .and_then(|a| a.get_mut(index))
        else {
            return false;
        };
        let removed: Vec<(&str, Option<Value>)> = remove
            .iter()
            .filter(|r| **r != key)
            .filter_map(|r| entry.remove(r).map(|old| (*r, old.as_value().cloned())))
            .collect();
        let change = put(entry, key, value);
        let base = format!("{}[{index}]", array.join("."));
        for (r, old) in removed {
            self.changes.push(Change { key: format!("{base}.{r}"), old: old.as_ref().map(bare), new: None });
        }
        self.record(&base, key, change);
        true
    }

    /// Removes `key` from the table at `table`; returns false when it was not there.
    pub fn remove(&mut self, table: &[&str], key: &str) -> bool {
        let Some(old) = self.table_mut(table).and_then(|t| t.remove(key)) else { return false };
        let old = old.as_value().map(bare).unwrap_or_default();
        self.changes.push(Change { key: dotted(&table.join("."), key), old: Some(old), new: None });
        true
    }

    fn record(&mut self, table: &str, key: &str, (old, new): (Option<Value>, Value)) {
        self.changes.push(Change { key: dotted(table, key), old: old.as_ref().map(bare), new: Some(bare(&new)) });
    }

    /// The changes so far.
    pub fn changes(&self) -> &[Change] {
        &self.changes
    }

    /// The edited text.
    pub fn text(&self) -> String {
        self.doc.to_string()
    }

    /// The edited text parsed and validated as a rig file at the path it will be
    /// written to (which anchors its relative `virtual_twin`): what the daemon will
    /// read.
    pub fn check(&self) -> Result<RigFile, FileError> {
        rigfile::parse(&self.text(), &self.path)
    }

    /// Validates the edited file as a rig file and writes it, atomically. Returns the
    /// changes.
    pub fn save(self) -> Result<Vec<Change>, SaveError> {
        self.check().map_err(|source| SaveError::Invalid { path: self.path.clone(), source })?;
        write_atomically(&self.path, &self.text())
            .map_err(|source| SaveError::Write { path: self.path.clone(), source })?;
        Ok(self.changes)
    }
}

/// Inserts `value` at `key` with the decor (comments, spacing) of the value it
/// replaces; returns (old value, new value) for the change record.
fn put(t: &mut Table, key: &str, mut value: Value) -> (Option<Value>, Value) {
    let old = t.get(key).and_then(Item::as_value).cloned();
    match &old {
        Some(o) => *value.decor_mut() = o.decor().clone(),
        None => value.decor_mut().set_prefix(" "),
    }
    t.insert(key, Item::Value(value.clone()));
    (old, value)
}

/// Writes `text` to `path` through a temporary file in the same directory and a
/// rename, so a reader (or a crash) sees the old file or the new one, never a part.
pub fn write_atomically(path: &Path, text: &str) -> std::io::Result<()> {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    let written = std::fs::write(&tmp, text).and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        // Best effort: the temporary file may not even exist.
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

#[cfg(test)]
mod tests {
    use super::*;

    fn documented_rig() -> String {
        let src = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../rigs/ufsc-deha.toml")).unwrap();
        src.replace("virtual_twin = \"virtual/ufsc-deha.toml\"", "")
    }

    #[test]
    fn sig_formats_compactly() {
        assert_eq!(sig(798.9612, 5), "798.96");
        assert_eq!(sig(2.5e-13, 5), "2.5e-13");
        assert_eq!(sig(0.05, 5), "0.05");
        assert_eq!(sig(12345.6, 5), "12346");
        assert_eq!(sig(2.22, 4), "2.22");
        assert_eq!(sig(10.0, 4), "10");
        assert_eq!(sig(0.0, 4), "0");
    }

    #[test]
    fn changes_read_old_to_new() {
        let c = Change { key: "a.b".into(), old: Some("\"1 N\"".into()), new: Some("\"2 N\"".into()) };
        assert_eq!(c.to_string(), "a.b: \"1 N\" -> \"2 N\"");
        assert_eq!(Change { old: None, ..c.clone() }.to_string(), "a.b: (new) -> \"2 N\"");
        assert_eq!(Change { new: None, ..c }.to_string(), "a.b: \"1 N\" -> (removed)");
    }

    #[test]
    fn edit_keeps_comments_and_validates() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.toml");
        let src = documented_rig();
        std::fs::write(&p, &src).unwrap();
        let mut e = RigEdit::open(&p).unwrap();
        assert!(e.has_table(&["friction", "positive"]) && !e.has_table(&["valves", "V_PA"]));
        assert_eq!(e.entries(&["pumps", "pump"]), Some(3));
        e.set(&["friction", "positive"], "F_S", quantity(801.5, "N"));
        e.set(&["valves", "V_PA"], "t_SOD", quantity(11.2, "ms"));
        assert!(e.set_in_array(&["pumps", "pump"], 0, "leakage_coefficient", quantity(2.5e-13, "m^3/(s*Pa)"), &[]));
        assert!(!e.set_in_array(&["pumps", "pump"], 9, "displacement", quantity(1.0, "cm^3/rev"), &[]));
        let ch = e.save().unwrap();
        assert_eq!(ch.len(), 3);
        assert_eq!(ch[1].to_string(), "valves.V_PA.t_SOD: (new) -> \"11.2 ms\"");
        let out = std::fs::read_to_string(&p).unwrap();
        assert!(out.contains("F_S = \"801.5 N\""), "{out}");
        assert!(out.contains("# LuGre friction, one set per direction"));
        assert!(out.contains("[valves.V_PA]"));
        // Only the two edited lines differ (multiset difference of the lines); the
        // new table adds a blank line, its header and a key.
        let mut left: Vec<&str> = out.lines().collect();
        let mut changed = 0;
        for l in src.lines() {
            match left.iter().position(|o| *o == l) {
                Some(i) => {
                    left.remove(i);
                }
                None => changed += 1,
            }
        }
        assert_eq!(changed, 2, "changed lines");
        assert_eq!(left.len(), 5, "new lines (the two edited, a blank, header, key): {left:?}");
        let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(leftovers, ["r.toml"], "no temporary file left");
    }

    #[test]
    fn a_copy_leaves_the_template_alone() {
        let dir = tempfile::tempdir().unwrap();
        let (template, out) = (dir.path().join("t.toml"), dir.path().join("o.toml"));
        std::fs::write(&template, documented_rig()).unwrap();
        let mut e = RigEdit::copy_of(&template, &out).unwrap();
        e.set(&["rig"], "name", Value::from("copy"));
        assert_eq!(e.check().unwrap().path, out);
        assert_eq!(e.save().unwrap()[0].to_string(), "rig.name: \"ufsc-deha\" -> \"copy\"");
        assert_eq!(std::fs::read_to_string(&template).unwrap(), documented_rig());
        assert!(std::fs::read_to_string(&out).unwrap().contains("name = \"copy\""));
    }

    #[test]
    fn removals_are_changes() {
        let text = "[rig]\nname = \"x\"\nvirtual_twin = \"t.toml\" # the twin\n";
        let mut e = RigEdit::parse(text, Path::new("r.toml"), Path::new("r.toml")).unwrap();
        assert!(e.remove(&["rig"], "virtual_twin"));
        assert!(!e.remove(&["rig"], "virtual_twin"));
        assert_eq!(e.changes()[0].to_string(), "rig.virtual_twin: \"t.toml\" -> (removed)");
        assert_eq!(e.text(), "[rig]\nname = \"x\"\n");
    }

    #[test]
    fn an_invalid_edit_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.toml");
        std::fs::write(&p, documented_rig()).unwrap();
        let mut e = RigEdit::open(&p).unwrap();
        e.set(&["cylinder"], "A_A", quantity(-1.0, "cm^2"));
        let err = e.save().unwrap_err();
        assert!(matches!(err, SaveError::Invalid { .. }), "{err}");
        assert!(err.to_string().contains("nothing written") && err.to_string().contains("cylinder.A_A"), "{err}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), documented_rig());
    }

    #[test]
    fn open_errors_name_the_file_and_line() {
        let e = RigEdit::open(Path::new("/nonexistent/r.toml")).unwrap_err();
        assert!(e.to_string().starts_with("/nonexistent/r.toml: cannot read the rig file: "), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let (template, out) = (dir.path().join("t.toml"), dir.path().join("o.toml"));
        std::fs::write(&template, "[rig]\nname = \n").unwrap();
        let e = RigEdit::copy_of(&template, &out).unwrap_err();
        assert!(e.to_string().starts_with(&format!("{}:2: not valid TOML: ", template.display())), "{e}");
    }
}
