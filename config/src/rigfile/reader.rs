//! Span-aware reading of a parsed TOML document.
//!
//! A [`Section`] is one table of the file together with its dotted key and line. Each
//! section is opened with the list of keys it allows, so a typo is reported as an
//! unknown key before anything else; every read converts units, checks finiteness and
//! a [`Rule`], and turns any failure into a [`RigError`] that names file, line and key.
//!
//! Public so that other files following the rig-file rules (unit strings, unknown keys
//! are errors, `file:line: key` messages) — the `design` tool's requirements files —
//! are read by this same code rather than by a second TOML reader.

use super::error::{Location, RigError};
use crate::units::{self, Kind, UnitError};
use std::ops::Range;
use std::path::Path;
use toml_edit::{Array, Item, TableLike, Value};

/// Dotted key of `k` in the table at `parent` (`""` for the root).
pub fn dotted(parent: &str, k: &str) -> String {
    if parent.is_empty() {
        k.to_string()
    } else {
        format!("{parent}.{k}")
    }
}

/// The text of the rig file with a line index.
pub struct Source<'t> {
    path: &'t Path,
    text: &'t str,
    lines: crate::file_error::LineIndex,
}

impl<'t> Source<'t> {
    pub fn new(path: &'t Path, text: &'t str) -> Source<'t> {
        Source { path, text, lines: crate::file_error::LineIndex::new(text) }
    }

    /// 1-based line of a byte offset.
    pub fn line(&self, offset: usize) -> usize {
        self.lines.line(offset)
    }

    fn line_of(&self, span: Option<Range<usize>>) -> Option<usize> {
        span.map(|s| self.line(s.start))
    }

    /// A location in this file.
    pub fn at(&self, line: usize, key: impl Into<String>) -> Box<Location> {
        Box::new(Location { file: self.path.to_path_buf(), line, key: key.into() })
    }

    /// The value as written in the file (`"210 bar"` with its quotes), for messages.
    /// Multi-line values are joined into one line and long ones shortened, so a
    /// message stays one paragraph.
    pub fn raw(&self, v: &Value) -> String {
        let text = v.span().and_then(|s| self.text.get(s)).map(|s| s.to_string()).unwrap_or_else(|| v.to_string());
        let one_line = if text.contains('\n') {
            text.split_whitespace().collect::<Vec<_>>().join(" ")
        } else {
            text.trim().to_string()
        };
        const MAX: usize = 100;
        if one_line.chars().count() > MAX {
            let cut: String = one_line.chars().take(MAX).collect();
            format!("{cut}…")
        } else {
            one_line
        }
    }

    fn raw_item(&self, item: &Item) -> String {
        match item {
            Item::Value(v) => self.raw(v),
            Item::Table(_) => "a table".into(),
            Item::ArrayOfTables(_) => "an array of tables".into(),
            Item::None => "nothing".into(),
        }
    }

    /// Line of an item: its span, else (implicit tables) its first child's line.
    fn item_line(&self, item: &Item) -> Option<usize> {
        if let Some(l) = self.line_of(item.span()) {
            return Some(l);
        }
        let t = item.as_table_like()?;
        t.iter()
            .filter_map(|(k, child)| {
                let (key, _) = t.get_key_value(k)?;
                self.line_of(key.span()).or_else(|| self.item_line(child))
            })
            .min()
    }
}

/// Condition a number must meet beyond its unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// Any finite value.
    Any,
    /// Strictly positive.
    Positive,
    /// Zero or more.
    NonNegative,
    /// In (0, 1] (discharge coefficients, area fractions).
    Fraction,
}

impl Rule {
    fn holds(self, v: f64) -> bool {
        match self {
            Rule::Any => true,
            Rule::Positive => v > 0.0,
            Rule::NonNegative => v >= 0.0,
            Rule::Fraction => v > 0.0 && v <= 1.0,
        }
    }

    fn phrase(self) -> &'static str {
        match self {
            Rule::Any => "",
            Rule::Positive => " > 0",
            Rule::NonNegative => " >= 0",
            Rule::Fraction => " in (0, 1]",
        }
    }
}

/// Short explanation of a unit error for the `( … )` note of a message.
fn unit_note(e: &UnitError) -> String {
    match e {
        UnitError::NoNumber { .. } => "it does not start with a number".into(),
        UnitError::Syntax { reason, .. } => reason.clone(),
        UnitError::UnknownUnit { unit, .. } => format!("unknown unit {unit:?}"),
        UnitError::NoUnit { .. } => {
            "a number without a unit; write an SI value as a bare number, without quotes".into()
        }
        UnitError::Mismatch { got, .. } => got.describe(),
        UnitError::NotFinite { .. } => "not a finite number".into(),
    }
}

/// Convert one TOML value to SI: a bare number is SI, a string carries a unit.
pub fn quantity_value(src: &Source<'_>, at: Box<Location>, v: &Value, kind: Kind, rule: Rule) -> Result<f64, RigError> {
    let raw = src.raw(v);
    let x = match v {
        Value::Integer(i) => *i.value() as f64,
        Value::Float(f) => {
            let x = *f.value();
            if !x.is_finite() {
                return Err(RigError::Invalid {
                    at,
                    expected: kind.expectation(),
                    got: raw,
                    note: Some("not a finite number".into()),
                });
            }
            x
        }
        Value::String(s) => units::parse_as(s.value(), kind).map_err(|e| RigError::Invalid {
            at: at.clone(),
            expected: kind.expectation(),
            got: raw.clone(),
            note: Some(unit_note(&e)),
        })?,
        other => {
            return Err(RigError::Invalid {
                at,
                expected: kind.expectation(),
                got: raw,
                note: Some(format!("a TOML {}", other.type_name())),
            })
        }
    };
    if !rule.holds(x) {
        return Err(RigError::NonPhysical {
            at,
            requirement: format!("{}{}", kind.description(), rule.phrase()),
            got: raw,
        });
    }
    Ok(x)
}

/// One table of the rig file, with its dotted key and line.
pub struct Section<'t> {
    src: &'t Source<'t>,
    table: &'t dyn TableLike,
    path: String,
    line: usize,
}

impl<'t> Section<'t> {
    /// The root table of the document.
    pub fn root(src: &'t Source<'t>, table: &'t dyn TableLike, allowed: &[&str]) -> Result<Section<'t>, RigError> {
        let s = Section { src, table, path: String::new(), line: 1 };
        s.check_keys(allowed)?;
        Ok(s)
    }

    /// Dotted key of a child.
    pub fn key(&self, k: &str) -> String {
        dotted(&self.path, k)
    }

    /// Line of a key of this section (the section's line if absent).
    pub fn key_line(&self, k: &str) -> usize {
        match self.table.get_key_value(k) {
            Some((key, item)) => self.src.line_of(key.span()).or_else(|| self.src.item_line(item)).unwrap_or(self.line),
            None => self.line,
        }
    }

    /// Location of a key of this section.
    pub fn at(&self, k: &str) -> Box<Location> {
        self.src.at(self.key_line(k), self.key(k))
    }

    /// The source, for building errors.
    pub fn src(&self) -> &'t Source<'t> {
        self.src
    }

    fn check_keys(&self, allowed: &[&str]) -> Result<(), RigError> {
        for (k, _) in self.table.iter() {
            if !allowed.contains(&k) {
                return Err(RigError::Unknown { at: self.at(k), allowed: allowed.join(", ") });
            }
        }
        Ok(())
    }

    /// True if the key is present.
    pub fn has(&self, k: &str) -> bool {
        self.table.contains_key(k)
    }

    /// Error for a missing key.
    pub fn missing(&self, k: &str, expected: impl Into<String>) -> RigError {
        RigError::Missing { at: self.src.at(self.line, self.key(k)), expected: expected.into() }
    }

    /// Error for a value that breaks a cross-field condition.
    pub fn non_physical(&self, k: &str, requirement: impl Into<String>) -> RigError {
        let got = self.raw(k);
        RigError::NonPhysical { at: self.at(k), requirement: requirement.into(), got }
    }

    /// The value of a key as written (for messages).
    pub fn raw(&self, k: &str) -> String {
        self.table.get(k).map(|i| self.src.raw_item(i)).unwrap_or_default()
    }

    fn value(&self, k: &str, expected: &dyn Fn() -> String) -> Result<Option<&'t Value>, RigError> {
        match self.table.get(k) {
            None => Ok(None),
            Some(Item::Value(v)) => Ok(Some(v)),
            Some(other) => Err(RigError::Invalid {
                at: self.at(k),
                expected: expected(),
                got: self.src.raw_item(other),
                note: None,
            }),
        }
    }

    /// A required quantity in SI.
    pub fn quantity(&self, k: &str, kind: Kind, rule: Rule) -> Result<f64, RigError> {
        self.quantity_opt(k, kind, rule)?.ok_or_else(|| self.missing(k, kind.expectation()))
    }

    /// An optional quantity in SI.
    pub fn quantity_opt(&self, k: &str, kind: Kind, rule: Rule) -> Result<Option<f64>, RigError> {
        match self.value(k, &|| kind.expectation())? {
            None => Ok(None),
            Some(v) => quantity_value(self.src, self.at(k), v, kind, rule).map(Some),
        }
    }

    /// A required key that is either the word `word` (→ `None`) or a quantity.
    pub fn word_or_quantity(&self, k: &str, word: &str, kind: Kind, rule: Rule) -> Result<Option<f64>, RigError> {
        let expected = || {
            format!("\"{word}\" or {}{}", kind.description(), rule.phrase()) + &format!(" (e.g. {})", kind.example())
        };
        match self.value(k, &expected)? {
            None => Err(self.missing(k, expected())),
            Some(Value::String(s)) if s.value().trim() == word => Ok(None),
            Some(v) => quantity_value(self.src, self.at(k), v, kind, rule).map(Some).map_err(|e| match e {
                RigError::Invalid { at, got, note, .. } => RigError::Invalid { at, expected: expected(), got, note },
                other => other,
            }),
        }
    }

    /// An optional string.
    pub fn string_opt(&self, k: &str, expected: &str) -> Result<Option<String>, RigError> {
        match self.value(k, &|| expected.to_string())? {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.value().clone())),
            Some(v) => Err(RigError::Invalid {
                at: self.at(k),
                expected: expected.to_string(),
                got: self.src.raw(v),
                note: Some(format!("a TOML {}", v.type_name())),
            }),
        }
    }

    /// A required non-empty string.
    pub fn string(&self, k: &str, expected: &str) -> Result<String, RigError> {
        let s = self.string_opt(k, expected)?.ok_or_else(|| self.missing(k, expected))?;
        if s.trim().is_empty() {
            return Err(RigError::Invalid {
                at: self.at(k),
                expected: expected.to_string(),
                got: self.raw(k),
                note: None,
            });
        }
        Ok(s)
    }

    /// An optional string from a fixed set of choices.
    pub fn choice_opt<T: Copy>(&self, k: &str, choices: &[(&str, T)]) -> Result<Option<T>, RigError> {
        let expected =
            format!("one of {}", choices.iter().map(|(n, _)| format!("\"{n}\"")).collect::<Vec<_>>().join(", "));
        match self.string_opt(k, &expected)? {
            None => Ok(None),
            Some(s) => match choices.iter().find(|(n, _)| *n == s) {
                Some((_, t)) => Ok(Some(*t)),
                None => Err(RigError::Invalid { at: self.at(k), expected, got: self.raw(k), note: None }),
            },
        }
    }

    /// A required string from a fixed set of choices.
    pub fn choice<T: Copy>(&self, k: &str, choices: &[(&str, T)]) -> Result<T, RigError> {
        self.choice_opt(k, choices)?.ok_or_else(|| {
            let names: Vec<String> = choices.iter().map(|(n, _)| format!("\"{n}\"")).collect();
            self.missing(k, format!("one of {}", names.join(", ")))
        })
    }

    /// A required boolean.
    pub fn boolean(&self, k: &str) -> Result<bool, RigError> {
        match self.value(k, &|| "true or false".to_string())? {
            None => Err(self.missing(k, "true or false")),
            Some(Value::Boolean(b)) => Ok(*b.value()),
            Some(v) => Err(RigError::Invalid {
                at: self.at(k),
                expected: "true or false".into(),
                got: self.src.raw(v),
                note: None,
            }),
        }
    }

    /// An optional array value (e.g. a leakage table).
    pub fn array_opt(&self, k: &str, expected: &str) -> Result<Option<&'t Array>, RigError> {
        match self.value(k, &|| expected.to_string())? {
            None => Ok(None),
            Some(Value::Array(a)) => Ok(Some(a)),
            Some(v) => Err(RigError::Invalid {
                at: self.at(k),
                expected: expected.to_string(),
                got: self.src.raw(v),
                note: None,
            }),
        }
    }

    fn child(
        &self,
        table: &'t dyn TableLike,
        path: String,
        line: usize,
        allowed: &[&str],
    ) -> Result<Section<'t>, RigError> {
        let s = Section { src: self.src, table, path, line };
        s.check_keys(allowed)?;
        Ok(s)
    }

    /// An optional sub-table `[path.k]` allowing `allowed` keys.
    pub fn section_opt(&self, k: &str, allowed: &[&str]) -> Result<Option<Section<'t>>, RigError> {
        match self.table.get(k) {
            None => Ok(None),
            Some(item) => match item.as_table_like() {
                Some(t) => {
                    let line = self.key_line(k);
                    self.child(t, self.key(k), line, allowed).map(Some)
                }
                None => Err(RigError::Invalid {
                    at: self.at(k),
                    expected: format!("a table [{}]", self.key(k)),
                    got: self.src.raw_item(item),
                    note: None,
                }),
            },
        }
    }

    /// A required sub-table `[path.k]`.
    pub fn section(&self, k: &str, allowed: &[&str]) -> Result<Section<'t>, RigError> {
        self.section_opt(k, allowed)?
            .ok_or_else(|| self.missing(k, format!("a table [{}] with keys {}", self.key(k), allowed.join(", "))))
    }

    /// Entries of `[[path.k]]` (or `k = [{…}, …]`); absent = none. Entry keys are
    /// `path.k[i]`, counted from 0.
    pub fn entries(&self, k: &str, allowed: &[&str]) -> Result<Vec<Section<'t>>, RigError> {
        let expected = || format!("a list of tables [[{}]]", self.key(k));
        let mut out = Vec::new();
        match self.table.get(k) {
            None => {}
            Some(Item::ArrayOfTables(aot)) => {
                for (i, t) in aot.iter().enumerate() {
                    let line = self.src.line_of(t.span()).unwrap_or(self.line);
                    out.push(self.child(t, format!("{}[{i}]", self.key(k)), line, allowed)?);
                }
            }
            Some(Item::Value(Value::Array(a))) => {
                for (i, v) in a.iter().enumerate() {
                    let Value::InlineTable(t) = v else {
                        return Err(RigError::Invalid {
                            at: self
                                .src
                                .at(self.src.line_of(v.span()).unwrap_or(self.line), format!("{}[{i}]", self.key(k))),
                            expected: expected(),
                            got: self.src.raw(v),
                            note: None,
                        });
                    };
                    let line = self.src.line_of(t.span()).unwrap_or(self.line);
                    out.push(self.child(t, format!("{}[{i}]", self.key(k)), line, allowed)?);
                }
            }
            Some(other) => {
                return Err(RigError::Invalid {
                    at: self.at(k),
                    expected: expected(),
                    got: self.src.raw_item(other),
                    note: None,
                })
            }
        }
        Ok(out)
    }

    /// Location of an element of an array value of key `k`.
    pub fn element_at(&self, k: &str, i: usize, v: &Value) -> Box<Location> {
        let line = self.src.line_of(v.span()).unwrap_or_else(|| self.key_line(k));
        self.src.at(line, format!("{}[{i}]", self.key(k)))
    }
}
