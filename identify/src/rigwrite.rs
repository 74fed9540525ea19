//! `--write-rig`: puts identified values into a rig file with toml_edit, keeping the
//! rest of the file — comments, order, layout, the unit style of each key — as it
//! was, and reports every change as old → new. The edited text is parsed and
//! validated as a rig file before it replaces the original, so a write-back can
//! never leave a rig the daemon refuses.

use crate::error::{IdentifyError, Result};
use std::path::{Path, PathBuf};
use toml_edit::{DocumentMut, Item, Table, Value};

/// One changed key.
#[derive(Debug, Clone, PartialEq)]
pub struct Change {
    /// Dotted key, e.g. `friction.positive.F_S` or `pumps.pump[0].leakage_table`.
    pub key: String,
    /// Previous value as written in the file (`None`: the key is new).
    pub old: Option<String>,
    /// New value as written.
    pub new: String,
}

impl std::fmt::Display for Change {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.old {
            Some(o) => write!(f, "{}: {} -> {}", self.key, o.trim(), self.new.trim()),
            None => write!(f, "{}: (new) {}", self.key, self.new.trim()),
        }
    }
}

/// A rig file being edited.
#[derive(Debug)]
pub struct RigEdit {
    path: PathBuf,
    doc: DocumentMut,
    changes: Vec<Change>,
}

/// A number with `digits` significant digits, as short as it can be written.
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
        let s = format!("{:.*e}", digits - 1, v);
        // 2.500e-13 → 2.5e-13
        match s.split_once('e') {
            Some((m, x)) if m.contains('.') => format!("{}e{x}", m.trim_end_matches('0').trim_end_matches('.')),
            _ => s,
        }
    }
}

/// A quantity string `"<number> <unit>"` (the rig files' style).
pub fn quantity(v: f64, unit: &str) -> Value {
    Value::from(format!("{} {unit}", sig(v, 5)))
}

impl RigEdit {
    /// Reads `path` for editing.
    pub fn open(path: &Path) -> Result<RigEdit> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| IdentifyError::input(path, "--write-rig", format!("cannot read the rig file: {e}")))?;
        let doc = text.parse::<DocumentMut>().map_err(|e| {
            IdentifyError::input(path, "--write-rig", format!("not a TOML file: {}", e.message().trim()))
        })?;
        Ok(RigEdit { path: path.to_path_buf(), doc, changes: Vec::new() })
    }

    fn record(&mut self, key: String, old: Option<&Value>, new: &Value) {
        self.changes.push(Change { key, old: old.map(|v| v.to_string()), new: new.to_string() });
    }

    /// Sets `key` in the table at `table` (created if absent; implicit parents stay
    /// implicit), keeping the old value's trailing comment.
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
        let dotted = format!("{}.{key}", table.join("."));
        let old = t.get(key).and_then(Item::as_value).cloned();
        put(t, key, value.clone());
        self.record(dotted, old.as_ref(), &value);
    }

    /// Sets `key` in entry `index` of the array of tables at `array` (e.g.
    /// `["pumps", "pump"]`), removing the keys in `remove` (e.g. the other form of the
    /// leakage). Returns false when there is no such entry.
    pub fn set_in_array(&mut self, array: &[&str], index: usize, key: &str, value: Value, remove: &[&str]) -> bool {
        let (last, parents) = match array.split_last() {
            Some(x) => x,
            None => return false,
        };
        let mut t: &mut Table = self.doc.as_table_mut();
        for name in parents {
            t = match t.get_mut(name).and_then(Item::as_table_mut) {
                Some(x) => x,
                None => return false,
            };
        }
        let Some(entry) = t.get_mut(last).and_then(Item::as_array_of_tables_mut).and_then(|a| a.get_mut(index)) else {
            return false;
        };
        let base = format!("{}[{index}]", array.join("."));
        let mut removed = Vec::new();
        for r in remove {
            if *r != key {
                if let Some(old) = entry.remove(r) {
                    removed.push(Change {
                        key: format!("{base}.{r}"),
                        old: Some(old.to_string()),
                        new: "(removed)".into(),
                    });
                }
            }
        }
        let old = entry.get(key).and_then(Item::as_value).cloned();
        put(entry, key, value.clone());
        self.changes.extend(removed);
        self.record(format!("{base}.{key}"), old.as_ref(), &value);
        true
    }

    /// The changes so far.
    pub fn changes(&self) -> &[Change] {
        &self.changes
    }

    /// Validates the edited file as a rig file and writes it back. Returns the changes.
    pub fn save(self) -> Result<Vec<Change>> {
        let text = self.doc.to_string();
        config::rigfile::parse(&text, &self.path).map_err(|e| IdentifyError::Output {
            file: self.path.clone(),
            detail: format!("the updated rig file would not be valid, nothing written: {e}"),
        })?;
        std::fs::write(&self.path, text)
            .map_err(|e| IdentifyError::Output { file: self.path.clone(), detail: format!("cannot write: {e}") })?;
        Ok(self.changes)
    }
}

/// Inserts `value` at `key`, with the decor (comments, spacing) of the value it replaces.
fn put(t: &mut Table, key: &str, mut value: Value) {
    if let Some(old) = t.get(key).and_then(Item::as_value) {
        let d = old.decor().clone();
        *value.decor_mut() = d;
    } else {
        value.decor_mut().set_prefix(" ");
    }
    t.insert(key, Item::Value(value));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sig_formats_compactly() {
        assert_eq!(sig(798.9612, 5), "798.96");
        assert_eq!(sig(2.5e-13, 5), "2.5e-13");
        assert_eq!(sig(0.05, 5), "0.05");
        assert_eq!(sig(12345.6, 5), "12346");
    }

    #[test]
    fn edit_keeps_comments_and_validates() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.toml");
        let src = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../rigs/ufsc-deha.toml")).unwrap();
        let src = src.replace("virtual_twin = \"virtual/ufsc-deha.toml\"", "");
        std::fs::write(&p, &src).unwrap();
        let mut e = RigEdit::open(&p).unwrap();
        e.set(&["friction", "positive"], "F_S", quantity(801.5, "N"));
        e.set(&["valves", "V_PA"], "t_SOD", quantity(11.2, "ms"));
        assert!(e.set_in_array(&["pumps", "pump"], 0, "leakage_coefficient", quantity(2.5e-13, "m^3/(s*Pa)"), &[]));
        let ch = e.save().unwrap();
        assert_eq!(ch.len(), 3);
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
    }
}
