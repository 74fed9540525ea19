//! The one reader of every TOML file a lab writes: rig files, virtual-rig sensor
//! models, experiments, validation thresholds, design requirements and targets.
//!
//! A [`Section`] is one table of the file together with its dotted key and line. Each
//! section is opened with the list of keys it allows, so a typo is reported as an
//! unknown key before anything else; every read converts units, checks finiteness and
//! a [`Rule`], and turns any failure into a [`FileError`] that names file, line and key.
//!
//! One reader, so that the rules of the files (unit strings or bare SI numbers,
//! unknown keys are errors, `file:line: key` messages) cannot drift apart between
//! them: a format only says which keys it has and what they hold.

use crate::error::{FileError, Location};
use crate::units::{self, Kind, UnitError};
use std::ops::{Range, RangeInclusive};
use std::path::Path;
use toml_edit::{Array, Document, Item, TableLike, TomlError, Value};

/// Byte offset → 1-based line of a text: the parser reports spans, people read lines.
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

/// Reads a file's text; an I/O error names the file and says what it is (`what`:
/// `"rig file"`, `"experiment file"`, …).
pub fn read_file(path: &Path, what: &'static str) -> Result<String, FileError> {
    std::fs::read_to_string(path).map_err(|source| FileError::Io { path: path.to_path_buf(), what, source })
}

/// Dotted key of `k` in the table at `parent` (`""` for the root).
pub fn dotted(parent: &str, k: &str) -> String {
    if parent.is_empty() {
        k.to_string()
    } else {
        format!("{parent}.{k}")
    }
}

/// The text of a file with a line index: what every location and every quoted value
/// of a message is taken from.
pub struct Source<'t> {
    path: &'t Path,
    text: &'t str,
    lines: LineIndex,
}

impl<'t> Source<'t> {
    /// The text of the file `path` (`path` only names the file in messages).
    pub fn new(path: &'t Path, text: &'t str) -> Source<'t> {
        Source { path, text, lines: LineIndex::new(text) }
    }

    /// The TOML document of the text; a syntax error (including a key defined twice)
    /// names its line.
    pub fn document(&self) -> Result<Document<&'t str>, FileError> {
        Document::parse(self.text).map_err(|e| self.syntax(&e))
    }

    /// The error of a TOML parser's failure on this text, at its line (for an
    /// editable `DocumentMut` parsed by a writer).
    pub fn syntax(&self, e: &TomlError) -> FileError {
        let line = e.span().map(|s| self.line(s.start)).unwrap_or(1);
        FileError::Syntax { at: self.at(line, ""), message: e.message().trim().to_string() }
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

/// A value read from a list with where it was written, for an error about it found
/// after reading (a name that does not exist).
pub type Located<T> = (T, Box<Location>);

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
pub fn quantity_value(
    src: &Source<'_>,
    at: Box<Location>,
    v: &Value,
    kind: Kind,
    rule: Rule,
) -> Result<f64, FileError> {
    let raw = src.raw(v);
    let x = match v {
        Value::Integer(i) => *i.value() as f64,
        Value::Float(f) => {
            let x = *f.value();
            if !x.is_finite() {
                return Err(FileError::Invalid {
                    at,
                    expected: kind.expectation(),
                    got: raw,
                    note: Some("not a finite number".into()),
                });
            }
            x
        }
        Value::String(s) => units::parse_as(s.value(), kind).map_err(|e| FileError::Invalid {
            at: at.clone(),
            expected: kind.expectation(),
            got: raw.clone(),
            note: Some(unit_note(&e)),
        })?,
        other => {
            return Err(FileError::Invalid {
                at,
                expected: kind.expectation(),
                got: raw,
                note: Some(format!("a TOML {}", other.type_name())),
            })
        }
    };
    if !rule.holds(x) {
        return Err(FileError::NonPhysical {
            at,
            requirement: format!("{}{}", kind.description(), rule.phrase()),
            got: raw,
        });
    }
    Ok(x)
}

/// One table of a file, with its dotted key and line.
pub struct Section<'t> {
    src: &'t Source<'t>,
    table: &'t dyn TableLike,
    path: String,
    line: usize,
}

impl<'t> Section<'t> {
    /// The root table of the document.
    pub fn root(src: &'t Source<'t>, table: &'t dyn TableLike, allowed: &[&str]) -> Result<Section<'t>, FileError> {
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

    /// Checks the keys again against a narrower list, for a table whose keys depend
    /// on a value in it (an experiment's `kind`): open it with every key any variant
    /// allows, read the value, then check against that variant's keys.
    pub fn check_keys(&self, allowed: &[&str]) -> Result<(), FileError> {
        for (k, _) in self.table.iter() {
            if !allowed.contains(&k) {
                return Err(FileError::Unknown { at: self.at(k), allowed: allowed.join(", ") });
            }
        }
        Ok(())
    }

    /// True if the key is present.
    pub fn has(&self, k: &str) -> bool {
        self.table.contains_key(k)
    }

    /// Error for a missing key.
    pub fn missing(&self, k: &str, expected: impl Into<String>) -> FileError {
        FileError::Missing { at: self.src.at(self.line, self.key(k)), expected: expected.into() }
    }

    /// Error for a value that breaks a cross-field condition.
    pub fn non_physical(&self, k: &str, requirement: impl Into<String>) -> FileError {
        let got = self.raw(k);
        FileError::NonPhysical { at: self.at(k), requirement: requirement.into(), got }
    }

    /// The value of a key as written (for messages).
    pub fn raw(&self, k: &str) -> String {
        self.table.get(k).map(|i| self.src.raw_item(i)).unwrap_or_default()
    }

    fn value(&self, k: &str, expected: &dyn Fn() -> String) -> Result<Option<&'t Value>, FileError> {
        match self.table.get(k) {
            None => Ok(None),
            Some(Item::Value(v)) => Ok(Some(v)),
            Some(other) => Err(FileError::Invalid {
                at: self.at(k),
                expected: expected(),
                got: self.src.raw_item(other),
                note: None,
            }),
        }
    }

    /// A required quantity in SI.
    pub fn quantity(&self, k: &str, kind: Kind, rule: Rule) -> Result<f64, FileError> {
        self.quantity_opt(k, kind, rule)?.ok_or_else(|| self.missing(k, kind.expectation()))
    }

    /// An optional quantity in SI.
    pub fn quantity_opt(&self, k: &str, kind: Kind, rule: Rule) -> Result<Option<f64>, FileError> {
        match self.value(k, &|| kind.expectation())? {
            None => Ok(None),
            Some(v) => quantity_value(self.src, self.at(k), v, kind, rule).map(Some),
        }
    }

    /// A required key that is either the word `word` (→ `None`) or a quantity.
    pub fn word_or_quantity(&self, k: &str, word: &str, kind: Kind, rule: Rule) -> Result<Option<f64>, FileError> {
        let expected = || {
            format!("\"{word}\" or {}{}", kind.description(), rule.phrase()) + &format!(" (e.g. {})", kind.example())
        };
        match self.value(k, &expected)? {
            None => Err(self.missing(k, expected())),
            Some(Value::String(s)) if s.value().trim() == word => Ok(None),
            Some(v) => {
                quantity_value(self.src, self.at(k), v, kind, rule).map(Some).map_err(|e| e.expecting(expected()))
            }
        }
    }

    /// An optional string.
    pub fn string_opt(&self, k: &str, expected: &str) -> Result<Option<String>, FileError> {
        match self.value(k, &|| expected.to_string())? {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.value().clone())),
            Some(v) => Err(FileError::Invalid {
                at: self.at(k),
                expected: expected.to_string(),
                got: self.src.raw(v),
                note: Some(format!("a TOML {}", v.type_name())),
            }),
        }
    }

    /// A required non-empty string.
    pub fn string(&self, k: &str, expected: &str) -> Result<String, FileError> {
        let s = self.string_opt(k, expected)?.ok_or_else(|| self.missing(k, expected))?;
        if s.trim().is_empty() {
            return Err(FileError::Invalid {
                at: self.at(k),
                expected: expected.to_string(),
                got: self.raw(k),
                note: None,
            });
        }
        Ok(s)
    }

    /// An optional string from a fixed set of choices.
    pub fn choice_opt<T: Copy>(&self, k: &str, choices: &[(&str, T)]) -> Result<Option<T>, FileError> {
        let expected =
            format!("one of {}", choices.iter().map(|(n, _)| format!("\"{n}\"")).collect::<Vec<_>>().join(", "));
        match self.string_opt(k, &expected)? {
            None => Ok(None),
            Some(s) => match choices.iter().find(|(n, _)| *n == s) {
                Some((_, t)) => Ok(Some(*t)),
                None => Err(FileError::Invalid { at: self.at(k), expected, got: self.raw(k), note: None }),
            },
        }
    }

    /// A required string from a fixed set of choices.
    pub fn choice<T: Copy>(&self, k: &str, choices: &[(&str, T)]) -> Result<T, FileError> {
        self.choice_opt(k, choices)?.ok_or_else(|| {
            let names: Vec<String> = choices.iter().map(|(n, _)| format!("\"{n}\"")).collect();
            self.missing(k, format!("one of {}", names.join(", ")))
        })
    }

    /// A required boolean.
    pub fn boolean(&self, k: &str) -> Result<bool, FileError> {
        match self.value(k, &|| "true or false".to_string())? {
            None => Err(self.missing(k, "true or false")),
            Some(Value::Boolean(b)) => Ok(*b.value()),
            Some(v) => Err(FileError::Invalid {
                at: self.at(k),
                expected: "true or false".into(),
                got: self.src.raw(v),
                note: None,
            }),
        }
    }

    /// An optional array value (e.g. a leakage table).
    pub fn array_opt(&self, k: &str, expected: &str) -> Result<Option<&'t Array>, FileError> {
        match self.value(k, &|| expected.to_string())? {
            None => Ok(None),
            Some(Value::Array(a)) => Ok(Some(a)),
            Some(v) => Err(FileError::Invalid {
                at: self.at(k),
                expected: expected.to_string(),
                got: self.src.raw(v),
                note: None,
            }),
        }
    }

    /// An optional bare number (no unit string: a key whose value has no unit, so
    /// that `"80 %"` is not silently read as 0.8).
    pub fn number_opt(&self, k: &str, rule: Rule) -> Result<Option<f64>, FileError> {
        let expected = || format!("a bare number{}", rule.phrase());
        let Some(v) = self.value(k, &expected)? else { return Ok(None) };
        let x = match v {
            Value::Integer(i) => *i.value() as f64,
            Value::Float(f) => *f.value(),
            other => {
                return Err(FileError::Invalid {
                    at: self.at(k),
                    expected: expected(),
                    got: self.src.raw(other),
                    note: Some(format!("a TOML {}", other.type_name())),
                })
            }
        };
        if !x.is_finite() {
            return Err(FileError::Invalid {
                at: self.at(k),
                expected: expected(),
                got: self.src.raw(v),
                note: Some("not a finite number".into()),
            });
        }
        if !rule.holds(x) {
            return Err(self.non_physical(k, expected()));
        }
        Ok(Some(x))
    }

    /// An optional integer in `range`; `expected` says what it is (e.g. `"ADC
    /// resolution in bits, an integer 1..=32 (e.g. 16)"`).
    pub fn integer_opt(&self, k: &str, range: RangeInclusive<i64>, expected: &str) -> Result<Option<i64>, FileError> {
        match self.value(k, &|| expected.to_string())? {
            None => Ok(None),
            Some(Value::Integer(i)) if range.contains(i.value()) => Ok(Some(*i.value())),
            Some(v) => Err(FileError::Invalid {
                at: self.at(k),
                expected: expected.to_string(),
                got: self.src.raw(v),
                note: None,
            }),
        }
    }

    /// A required integer in `range`.
    pub fn integer(&self, k: &str, range: RangeInclusive<i64>, expected: &str) -> Result<i64, FileError> {
        self.integer_opt(k, range, expected)?.ok_or_else(|| self.missing(k, expected))
    }

    /// The elements of an optional non-empty list value, each with its location
    /// (`k[i]` on the element's line): what the typed list readers share.
    fn list_opt(&self, k: &str, expected: &str) -> Result<Option<Vec<Located<&'t Value>>>, FileError> {
        let Some(a) = self.array_opt(k, expected)? else { return Ok(None) };
        if a.is_empty() {
            return Err(FileError::Invalid {
                at: self.at(k),
                expected: expected.to_string(),
                got: self.raw(k),
                note: Some("an empty list".into()),
            });
        }
        Ok(Some(a.iter().enumerate().map(|(i, v)| (v, self.element_at(k, i, v))).collect()))
    }

    /// An optional non-empty list of quantities in SI (`k = ["10 bar", 2e6]`); an
    /// element error names `k[i]`.
    pub fn quantities_opt(&self, k: &str, kind: Kind, rule: Rule) -> Result<Option<Vec<f64>>, FileError> {
        let expected = format!("a list, each {}{} (e.g. [{}])", kind.description(), rule.phrase(), kind.example());
        let Some(list) = self.list_opt(k, &expected)? else { return Ok(None) };
        list.into_iter().map(|(v, at)| quantity_value(self.src, at, v, kind, rule)).collect::<Result<_, _>>().map(Some)
    }

    /// An optional non-empty list of integers in `range`; `expected` says what the
    /// list holds (e.g. `"a list of whole numbers 1..3"`).
    pub fn integers_opt(
        &self,
        k: &str,
        range: RangeInclusive<i64>,
        expected: &str,
    ) -> Result<Option<Vec<i64>>, FileError> {
        let Some(list) = self.list_opt(k, expected)? else { return Ok(None) };
        list.into_iter()
            .map(|(v, at)| match v {
                Value::Integer(i) if range.contains(i.value()) => Ok(*i.value()),
                _ => Err(FileError::Invalid { at, expected: expected.to_string(), got: self.src.raw(v), note: None }),
            })
            .collect::<Result<_, _>>()
            .map(Some)
    }

    /// An optional non-empty list of strings, each with its location (for an error
    /// about one element found later, e.g. a name that does not exist).
    pub fn strings_opt(&self, k: &str, expected: &str) -> Result<Option<Vec<Located<String>>>, FileError> {
        let Some(list) = self.list_opt(k, expected)? else { return Ok(None) };
        list.into_iter()
            .map(|(v, at)| match v {
                Value::String(s) => Ok((s.value().clone(), at)),
                _ => Err(FileError::Invalid {
                    at,
                    expected: expected.to_string(),
                    got: self.src.raw(v),
                    note: Some(format!("a TOML {}", v.type_name())),
                }),
            })
            .collect::<Result<_, _>>()
            .map(Some)
    }

    /// An optional name from `names` (an experiment kind, a valve): an unknown one is
    /// a [`FileError::UnknownName`] that leads with the name as written.
    pub fn name_opt<T: Copy>(&self, k: &str, what: &str, names: &[(&str, T)]) -> Result<Option<T>, FileError> {
        let expected = format!("the name of {}", with_article(what));
        match self.string_opt(k, &expected)? {
            None => Ok(None),
            Some(name) => lookup(self.at(k), what, names, name).map(Some),
        }
    }

    /// An optional non-empty list of names from `names`; an unknown one names its
    /// element `k[i]`.
    pub fn names_opt<T: Copy>(&self, k: &str, what: &str, names: &[(&str, T)]) -> Result<Option<Vec<T>>, FileError> {
        let expected = format!("a list of {what} names (of {})", names_list(names));
        let Some(list) = self.strings_opt(k, &expected)? else { return Ok(None) };
        list.into_iter().map(|(name, at)| lookup(at, what, names, name)).collect::<Result<_, _>>().map(Some)
    }

    /// The one key of a table that must hold exactly one (a choice written as
    /// `{ shape = {…} }`, e.g. a profile segment `hold = { duration = "1 s" }`);
    /// `expected` lists the shapes.
    pub fn only_key(&self, expected: &str) -> Result<&'t str, FileError> {
        let mut keys = self.table.iter().map(|(k, _)| k);
        match (keys.next(), keys.next()) {
            (Some(k), None) => Ok(k),
            (first, _) => Err(FileError::Invalid {
                at: self.src.at(self.line, self.path.clone()),
                expected: expected.to_string(),
                got: match first {
                    None => "an empty table".into(),
                    Some(_) => format!("keys {}", self.table.iter().map(|(k, _)| k).collect::<Vec<_>>().join(", ")),
                },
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
    ) -> Result<Section<'t>, FileError> {
        let s = Section { src: self.src, table, path, line };
        s.check_keys(allowed)?;
        Ok(s)
    }

    /// An optional sub-table `[path.k]` allowing `allowed` keys.
    pub fn section_opt(&self, k: &str, allowed: &[&str]) -> Result<Option<Section<'t>>, FileError> {
        match self.table.get(k) {
            None => Ok(None),
            Some(item) => match item.as_table_like() {
                Some(t) => {
                    let line = self.key_line(k);
                    self.child(t, self.key(k), line, allowed).map(Some)
                }
                None => Err(FileError::Invalid {
                    at: self.at(k),
                    expected: format!("a table [{}]", self.key(k)),
                    got: self.src.raw_item(item),
                    note: None,
                }),
            },
        }
    }

    /// A required sub-table `[path.k]`.
    pub fn section(&self, k: &str, allowed: &[&str]) -> Result<Section<'t>, FileError> {
        self.section_opt(k, allowed)?
            .ok_or_else(|| self.missing(k, format!("a table [{}] with keys {}", self.key(k), allowed.join(", "))))
    }

    /// Entries of `[[path.k]]` (or `k = [{…}, …]`); absent = none. Entry keys are
    /// `path.k[i]`, counted from 0.
    pub fn entries(&self, k: &str, allowed: &[&str]) -> Result<Vec<Section<'t>>, FileError> {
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
                        return Err(FileError::Invalid {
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
                return Err(FileError::Invalid {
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

/// `what` with its indefinite article, for messages ("an experiment kind").
fn with_article(what: &str) -> String {
    let article = if what.starts_with(['a', 'e', 'i', 'o', 'u']) { "an" } else { "a" };
    format!("{article} {what}")
}

/// The names of a name table, comma-separated, for messages.
fn names_list<T>(names: &[(&str, T)]) -> String {
    names.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
}

/// The value of `name` in `names`, or the error naming it at `at`.
fn lookup<T: Copy>(at: Box<Location>, what: &str, names: &[(&str, T)], name: String) -> Result<T, FileError> {
    match names.iter().find(|(n, _)| *n == name) {
        Some((_, t)) => Ok(*t),
        None => Err(FileError::UnknownName { at, what: what.to_string(), name, allowed: names_list(names) }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reads `text` as the root of `t.toml` (every key allowed) and hands it to `f`.
    fn with_root<R>(text: &str, f: impl FnOnce(&Section<'_>) -> R) -> R {
        let src = Source::new(Path::new("t.toml"), text);
        let doc = src.document().unwrap();
        let keys: Vec<&str> = doc.as_table().iter().map(|(k, _)| k).collect();
        let root = Section::root(&src, doc.as_table(), &keys).unwrap();
        f(&root)
    }

    /// `(line, key, message)` of an error.
    fn loc(e: FileError) -> (usize, String, String) {
        let l = e.location().unwrap().clone();
        (l.line, l.key, e.to_string())
    }

    #[test]
    fn line_index() {
        let ix = LineIndex::new("a = 1\nb = 2\n\nc = 3");
        assert_eq!([ix.line(0), ix.line(6), ix.line(12), ix.line(13)], [1, 2, 3, 4]);
    }

    #[test]
    fn syntax_and_io_errors_name_the_file() {
        let src = Source::new(Path::new("t.toml"), "a = 1\n[b\n");
        let (line, key, msg) = loc(src.document().unwrap_err());
        assert_eq!((line, key.as_str()), (2, ""), "{msg}");
        assert!(msg.starts_with("t.toml:2: not valid TOML: "), "{msg}");
        let e = read_file(Path::new("/nonexistent/e.toml"), "experiment file").unwrap_err();
        assert!(e.to_string().starts_with("/nonexistent/e.toml: cannot read the experiment file: "), "{e}");
    }

    #[test]
    fn keys_checked_again_for_a_variant() {
        with_root("kind = \"a\"\nx = 1\n", |r| {
            assert!(r.check_keys(&["kind", "x"]).is_ok());
            let (line, key, msg) = loc(r.check_keys(&["kind"]).unwrap_err());
            assert_eq!((line, key.as_str()), (2, "x"), "{msg}");
            assert!(msg.contains("unknown key; expected one of: kind"), "{msg}");
        });
    }

    #[test]
    fn bare_numbers_refuse_unit_strings() {
        with_root("a = 80\nb = \"80 %\"\nc = -1\nd = nan\n", |r| {
            assert_eq!(r.number_opt("a", Rule::NonNegative).unwrap(), Some(80.0));
            assert_eq!(r.number_opt("z", Rule::NonNegative).unwrap(), None);
            let (line, key, msg) = loc(r.number_opt("b", Rule::Any).unwrap_err());
            assert_eq!((line, key.as_str()), (2, "b"), "{msg}");
            assert!(msg.contains("expected a bare number, got \"80 %\""), "{msg}");
            let (_, _, msg) = loc(r.number_opt("c", Rule::NonNegative).unwrap_err());
            assert!(msg.ends_with("expected a bare number >= 0, got -1"), "{msg}");
            assert_eq!(loc(r.number_opt("d", Rule::Any).unwrap_err()).0, 4);
        });
    }

    #[test]
    fn integers_in_a_range() {
        with_root("bits = 16\nzero = 0\nreal = 2.5\nlist = [1, 3]\nbad = [1, 4]\nnone = []\n", |r| {
            const BITS: &str = "bits, 1..=32";
            assert_eq!(r.integer("bits", 1..=32, BITS).unwrap(), 16);
            assert_eq!(r.integer_opt("z", 1..=32, BITS).unwrap(), None);
            assert!(matches!(r.integer("z", 1..=32, BITS), Err(FileError::Missing { .. })));
            assert_eq!(
                loc(r.integer("zero", 1..=32, BITS).unwrap_err()).2,
                "t.toml:2: key zero: expected bits, 1..=32, got 0"
            );
            assert_eq!(loc(r.integer("real", 1..=32, BITS).unwrap_err()).0, 3);
            assert_eq!(r.integers_opt("list", 1..=3, "1..3").unwrap(), Some(vec![1, 3]));
            assert_eq!(
                loc(r.integers_opt("bad", 1..=3, "1..3").unwrap_err()).2,
                "t.toml:5: key bad[1]: expected 1..3, got 4"
            );
            let (line, key, msg) = loc(r.integers_opt("none", 1..=3, "1..3").unwrap_err());
            assert_eq!((line, key.as_str()), (6, "none"), "{msg}");
            assert!(msg.contains("(an empty list)"), "{msg}");
        });
    }

    #[test]
    fn lists_of_quantities_and_strings_name_the_element() {
        let text = "p = [\"10 bar\", 2e6]\nf = [\n  \"1 kN\",\n  \"-1 N\",\n]\ns = [\"a\", 3]\nt = [\"a\", \"b\"]\n";
        with_root(text, |r| {
            assert_eq!(r.quantities_opt("p", Kind::Pressure, Rule::Any).unwrap(), Some(vec![10e5, 2e6]));
            assert_eq!(r.quantities_opt("z", Kind::Pressure, Rule::Any).unwrap(), None);
            let (line, key, msg) = loc(r.quantities_opt("f", Kind::Force, Rule::Positive).unwrap_err());
            assert_eq!((line, key.as_str()), (4, "f[1]"), "{msg}");
            assert!(msg.ends_with("expected a force > 0, got \"-1 N\""), "{msg}");
            let (line, key, _) = loc(r.quantities_opt("p", Kind::Length, Rule::Any).unwrap_err());
            assert_eq!((line, key.as_str()), (1, "p[0]"));
            assert_eq!(loc(r.strings_opt("s", "names").unwrap_err()).1, "s[1]");
            let t = r.strings_opt("t", "names").unwrap().unwrap();
            assert_eq!(
                t.iter().map(|(s, at)| (s.as_str(), at.key.as_str())).collect::<Vec<_>>(),
                [("a", "t[0]"), ("b", "t[1]")]
            );
            assert!(matches!(r.strings_opt("p", "names"), Err(FileError::Invalid { .. })));
        });
    }

    #[test]
    fn names_lead_with_the_name_as_written() {
        const NAMES: [(&str, u8); 2] = [("one", 1), ("two", 2)];
        with_root("a = \"two\"\nb = \"three\"\nl = [\"one\", \"tree\"]\n", |r| {
            assert_eq!(r.name_opt("a", "number", &NAMES).unwrap(), Some(2));
            assert_eq!(r.name_opt("z", "number", &NAMES).unwrap(), None);
            let (_, _, msg) = loc(r.name_opt("b", "number", &NAMES).unwrap_err());
            assert_eq!(msg, "t.toml:2: key b: unknown number \"three\"; expected one of: one, two");
            let (line, key, _) = loc(r.names_opt("l", "number", &NAMES).unwrap_err());
            assert_eq!((line, key.as_str()), (3, "l[1]"));
            assert!(matches!(r.names_opt("a", "number", &NAMES), Err(FileError::Invalid { .. })));
        });
    }

    #[test]
    fn only_key_of_a_tagged_table() {
        let text = "[[s]]\nhold = { duration = 1 }\n[[s]]\nhold = { duration = 1 }\nstep = { to = 2 }\n[[s]]\n";
        with_root(text, |r| {
            let e = r.entries("s", &["hold", "step"]).unwrap();
            assert_eq!(e[0].only_key("one shape").unwrap(), "hold");
            let (line, key, msg) = loc(e[1].only_key("one shape").unwrap_err());
            assert_eq!((line, key.as_str()), (3, "s[1]"), "{msg}");
            assert!(msg.ends_with("expected one shape, got keys hold, step"), "{msg}");
            assert!(loc(e[2].only_key("one shape").unwrap_err()).2.ends_with("got an empty table"));
        });
    }
}
