//! Columnar access for analysis: one [`Table`] per topic, `t` (and `seq`) plus one
//! column per field, as plain `Vec<f64>` (identify and validate want slices) or
//! dictionary-coded text. Polars DataFrames are built from these (`frame.rs`).
//!
//! A field absent from a message (a faulted sensor, an unused set point) is `NaN` in
//! a number column and `None` in a text column; in a DataFrame it is null. `NaN` never
//! means anything else, since FORMAT.md files cannot contain non-finite numbers.

use super::error::RecordingError;
use super::messages::{Event, EventKind};
use super::schema::FieldKind;
use serde_json::{Map, Value};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

/// Marks an absent value in a [`TextColumn`].
pub(crate) const ABSENT: u32 = u32::MAX;

/// How a column's values are to be understood.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColumnKind {
    /// Real numbers.
    Number,
    /// Non-negative integers held exactly in f64 (Int64 in DataFrames).
    Integer,
    /// 0/1 states (valves; Int64 in DataFrames).
    Binary,
    /// Strings.
    Text,
}

impl From<FieldKind> for ColumnKind {
    fn from(k: FieldKind) -> Self {
        match k {
            FieldKind::Number => ColumnKind::Number,
            FieldKind::Integer => ColumnKind::Integer,
            FieldKind::Binary => ColumnKind::Binary,
            FieldKind::Text(_) => ColumnKind::Text,
        }
    }
}

/// Text values, dictionary-coded (few distinct values, millions of rows).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct TextColumn {
    /// Distinct values.
    pub dict: Vec<String>,
    /// Per row: index into `dict`, or `u32::MAX` when absent.
    pub codes: Vec<u32>,
}

impl TextColumn {
    /// Value of row `i` (`None` if absent or out of range).
    pub fn get(&self, i: usize) -> Option<&str> {
        let c = *self.codes.get(i)?;
        self.dict.get(c as usize).map(String::as_str)
    }
    /// All rows.
    pub fn iter(&self) -> impl Iterator<Item = Option<&str>> + '_ {
        self.codes.iter().map(|&c| self.dict.get(c as usize).map(String::as_str))
    }
    fn take(&self, idx: impl Iterator<Item = Option<usize>>) -> TextColumn {
        TextColumn {
            dict: self.dict.clone(),
            codes: idx.map(|i| i.and_then(|i| self.codes.get(i).copied()).unwrap_or(ABSENT)).collect(),
        }
    }
}

/// Column values.
#[derive(Clone, Debug, PartialEq)]
pub enum ColumnData {
    /// Numbers (`NaN` = absent).
    Num(Vec<f64>),
    /// Strings.
    Text(TextColumn),
}

impl ColumnData {
    fn len(&self) -> usize {
        match self {
            ColumnData::Num(v) => v.len(),
            ColumnData::Text(t) => t.codes.len(),
        }
    }
    fn take(&self, idx: &[Option<usize>]) -> ColumnData {
        match self {
            ColumnData::Num(v) => {
                ColumnData::Num(idx.iter().map(|i| i.and_then(|i| v.get(i).copied()).unwrap_or(f64::NAN)).collect())
            }
            ColumnData::Text(t) => ColumnData::Text(t.take(idx.iter().copied())),
        }
    }
}

/// One field of a topic.
#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    name: String,
    kind: ColumnKind,
    data: ColumnData,
}

impl Column {
    /// Field name as in the file.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// What the values mean.
    pub fn kind(&self) -> ColumnKind {
        self.kind
    }
    /// The values.
    pub fn data(&self) -> &ColumnData {
        &self.data
    }
    /// Number values (`None` for a text column).
    pub fn as_f64(&self) -> Option<&[f64]> {
        match &self.data {
            ColumnData::Num(v) => Some(v),
            ColumnData::Text(_) => None,
        }
    }
    /// Text values (`None` for a number column).
    pub fn as_text(&self) -> Option<&TextColumn> {
        match &self.data {
            ColumnData::Text(t) => Some(t),
            ColumnData::Num(_) => None,
        }
    }
}

/// All messages of one topic, as columns.
#[derive(Clone, Debug)]
pub struct Table {
    topic: String,
    file: Arc<PathBuf>,
    seq: Vec<u64>,
    t: Vec<f64>,
    columns: Vec<Column>,
}

impl PartialEq for Table {
    /// Same topic and same values (NaN = absent compares equal); the file does not matter.
    fn eq(&self, o: &Self) -> bool {
        fn same(a: &[f64], b: &[f64]) -> bool {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
        }
        self.topic == o.topic
            && self.seq == o.seq
            && same(&self.t, &o.t)
            && self.columns.len() == o.columns.len()
            && self.columns.iter().zip(&o.columns).all(|(a, b)| {
                a.name == b.name
                    && a.kind == b.kind
                    && match (&a.data, &b.data) {
                        (ColumnData::Num(x), ColumnData::Num(y)) => same(x, y),
                        (ColumnData::Text(x), ColumnData::Text(y)) => x.iter().eq(y.iter()),
                        _ => false,
                    }
            })
    }
}

impl Table {
    /// An empty table (topic absent from the file).
    pub fn empty(topic: &str, file: Arc<PathBuf>) -> Table {
        Table { topic: topic.into(), file, seq: Vec::new(), t: Vec::new(), columns: Vec::new() }
    }
    /// Topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
    /// Number of messages.
    pub fn len(&self) -> usize {
        self.t.len()
    }
    /// Whether there are no messages.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
    /// `seq` per message (empty for topics without `seq`: events, health).
    pub fn seq(&self) -> &[u64] {
        &self.seq
    }
    /// `t` per message, seconds since the first sample (sorted ascending).
    pub fn t(&self) -> &[f64] {
        &self.t
    }
    /// All field columns (without `seq` and `t`), in schema order.
    pub fn columns(&self) -> &[Column] {
        &self.columns
    }
    /// Field names, in column order.
    pub fn names(&self) -> impl Iterator<Item = &str> + '_ {
        self.columns.iter().map(|c| c.name.as_str())
    }
    /// The column of field `name`.
    pub fn column(&self, name: &str) -> Option<&Column> {
        self.columns.iter().find(|c| c.name == name)
    }
    /// Number values of field `name` (`None` if absent or text).
    pub fn f64(&self, name: &str) -> Option<&[f64]> {
        self.column(name).and_then(Column::as_f64)
    }
    /// Number values of field `name` to correct in place (`None` if absent or
    /// text): a reader that removes a measured sensor offset before analysing.
    pub fn f64_mut(&mut self, name: &str) -> Option<&mut [f64]> {
        match &mut self.columns.iter_mut().find(|c| c.name == name)?.data {
            ColumnData::Num(v) => Some(v),
            ColumnData::Text(_) => None,
        }
    }
    /// Number values of field `name`, or an error naming the file, topic and the
    /// columns that do exist (for analysis code that needs a channel).
    pub fn require(&self, name: &str) -> Result<&[f64], RecordingError> {
        if let Some(v) = self.f64(name) {
            return Ok(v);
        }
        let have: Vec<&str> = self.names().collect();
        Err(RecordingError::InvalidInput {
            file: (*self.file).clone(),
            detail: format!(
                "topic {} has no number field `{name}` (fields: {})",
                self.topic,
                if have.is_empty() { "none".to_string() } else { have.join(", ") }
            ),
        })
    }
    /// Text values of field `name`.
    pub fn text(&self, name: &str) -> Option<&TextColumn> {
        self.column(name).and_then(Column::as_text)
    }
    /// The file the table was read from.
    pub fn file(&self) -> &std::path::Path {
        &self.file
    }

    fn take(&self, idx: &[Option<usize>], t: Vec<f64>, seq: Vec<u64>) -> Table {
        Table {
            topic: self.topic.clone(),
            file: self.file.clone(),
            seq,
            t,
            columns: self
                .columns
                .iter()
                .map(|c| Column { name: c.name.clone(), kind: c.kind, data: c.data.take(idx) })
                .collect(),
        }
    }

    /// Rows `range` (clamped to the table).
    pub fn slice(&self, range: std::ops::Range<usize>) -> Table {
        let end = range.end.min(self.len());
        let start = range.start.min(end);
        let idx: Vec<Option<usize>> = (start..end).map(Some).collect();
        let seq = if self.seq.is_empty() { Vec::new() } else { self.seq[start..end].to_vec() };
        self.take(&idx, self.t[start..end].to_vec(), seq)
    }

    /// Rows with `t0 <= t < t1`.
    pub fn between(&self, t0: f64, t1: f64) -> Table {
        let a = self.t.partition_point(|&t| t < t0);
        let b = self.t.partition_point(|&t| t < t1);
        self.slice(a..b.max(a))
    }

    /// Rows of a phase: `t_start <= t <= t_end` (to the end of the table when the
    /// phase never ended).
    pub fn in_phase(&self, phase: &Phase) -> Table {
        let a = self.t.partition_point(|&t| t < phase.t_start);
        let b = match phase.t_end {
            Some(e) => self.t.partition_point(|&t| t <= e),
            None => self.len(),
        };
        self.slice(a..b.max(a))
    }

    fn prefixed_columns(&self, other: &Table) -> Vec<Column> {
        let short = other.topic.rsplit('/').next().unwrap_or(&other.topic).to_string();
        other
            .columns
            .iter()
            .map(|c| {
                let name = if self.column(&c.name).is_some() { format!("{short}.{}", c.name) } else { c.name.clone() };
                Column { name, kind: c.kind, data: c.data.clone() }
            })
            .collect()
    }

    /// Inner join on `seq`: the rows of `self` whose `seq` also appears in `other`,
    /// with `other`'s columns appended (a name both have gets the other topic's
    /// prefix, e.g. `setpoint.x_ref`). `t` is `self`'s.
    pub fn join_seq(&self, other: &Table) -> Result<Table, RecordingError> {
        if self.seq.is_empty() && !self.is_empty() || other.seq.is_empty() && !other.is_empty() {
            return Err(RecordingError::InvalidInput {
                file: (*self.file).clone(),
                detail: format!("join on seq: {} or {} has no seq field", self.topic, other.topic),
            });
        }
        let pos: HashMap<u64, usize> = other.seq.iter().enumerate().map(|(i, &s)| (s, i)).collect();
        let mut mine = Vec::new();
        let mut theirs = Vec::new();
        for (i, s) in self.seq.iter().enumerate() {
            if let Some(&j) = pos.get(s) {
                mine.push(Some(i));
                theirs.push(Some(j));
            }
        }
        let t = mine.iter().map(|i| self.t[i.unwrap_or(0)]).collect();
        let seq = mine.iter().map(|i| self.seq[i.unwrap_or(0)]).collect();
        let mut out = self.take(&mine, t, seq);
        let extra = self.prefixed_columns(other);
        for c in extra {
            out.columns.push(Column { name: c.name, kind: c.kind, data: c.data.take(&theirs) });
        }
        Ok(out)
    }

    /// As-of join on `t`: every row of `self`, with the values of the last row of
    /// `other` at or before it (absent before `other`'s first row). For topics
    /// without `seq` (health) or at other rates.
    pub fn join_asof(&self, other: &Table) -> Table {
        let idx: Vec<Option<usize>> = self
            .t
            .iter()
            .map(|&t| {
                let k = other.t.partition_point(|&o| o <= t);
                k.checked_sub(1)
            })
            .collect();
        let mut out = self.clone();
        for c in self.prefixed_columns(other) {
            out.columns.push(Column { name: c.name, kind: c.kind, data: c.data.take(&idx) });
        }
        out
    }

    /// Rows where `seq` jumps (gaps: dropped or lost samples): `(last seq before, first after)`.
    pub fn seq_gaps(&self) -> Vec<(u64, u64)> {
        self.seq.windows(2).filter(|w| w[1] != w[0] + 1).map(|w| (w[0], w[1])).collect()
    }
}

/// A measurement window: a `phase_start` event and its `phase_end`.
#[derive(Clone, Debug, PartialEq)]
pub struct Phase {
    /// Phase name (the events' `name`).
    pub name: String,
    /// `t` of `phase_start`.
    pub t_start: f64,
    /// `t` of `phase_end` (`None`: the recording ends inside the phase).
    pub t_end: Option<f64>,
    /// The `phase_start` event's `data` (what the window measures).
    pub data: Map<String, Value>,
}

impl Phase {
    /// `data.experiment` (`"friction"`, `"flow-coefficient"`, ...).
    pub fn experiment(&self) -> Option<&str> {
        self.str("experiment")
    }
    /// A string member of `data`.
    pub fn str(&self, key: &str) -> Option<&str> {
        self.data.get(key).and_then(Value::as_str)
    }
    /// A number member of `data`.
    pub fn f64(&self, key: &str) -> Option<f64> {
        self.data.get(key).and_then(Value::as_f64)
    }
    /// Length in seconds, if the phase ended.
    pub fn duration(&self) -> Option<f64> {
        self.t_end.map(|e| e - self.t_start)
    }
}

/// Pairs `phase_start`/`phase_end` events by name (nested phases of the same name
/// pair innermost first), ordered by start time.
pub fn phases(events: &[Event]) -> Vec<Phase> {
    let mut open: HashMap<&str, Vec<usize>> = HashMap::new();
    let mut out: Vec<Phase> = Vec::new();
    for e in events {
        match e.kind {
            EventKind::PhaseStart => {
                open.entry(&e.name).or_default().push(out.len());
                out.push(Phase { name: e.name.clone(), t_start: e.t, t_end: None, data: e.data.clone() });
            }
            EventKind::PhaseEnd => {
                if let Some(i) = open.get_mut(e.name.as_str()).and_then(Vec::pop) {
                    out[i].t_end = Some(e.t);
                }
            }
            _ => {}
        }
    }
    out.sort_by(|a, b| a.t_start.total_cmp(&b.t_start));
    out
}

// ---------------------------------------------------------------------------
// Building tables while reading.

pub(crate) struct ColBuilder {
    pub name: String,
    pub kind: ColumnKind,
    pub data: ColumnData,
    lookup: HashMap<String, u32>,
}

impl ColBuilder {
    /// A column that is absent in the first `rows` rows, with room for `capacity`.
    fn new(name: &str, kind: ColumnKind, rows: usize, capacity: usize) -> ColBuilder {
        let cap = capacity.max(rows);
        let data = if kind == ColumnKind::Text {
            let mut codes = Vec::with_capacity(cap);
            codes.resize(rows, ABSENT);
            ColumnData::Text(TextColumn { dict: Vec::new(), codes })
        } else {
            let mut v = Vec::with_capacity(cap);
            v.resize(rows, f64::NAN);
            ColumnData::Num(v)
        };
        ColBuilder { name: name.into(), kind, data, lookup: HashMap::new() }
    }
    pub(crate) fn len(&self) -> usize {
        self.data.len()
    }
    /// Code of a value already in the dictionary (a short linear scan first: text
    /// columns have a handful of distinct values).
    #[inline]
    pub(crate) fn known_text(&self, s: &str) -> Option<u32> {
        let ColumnData::Text(t) = &self.data else { return None };
        if t.dict.len() <= 16 {
            return t.dict.iter().position(|d| d == s).map(|i| i as u32);
        }
        self.lookup.get(s).copied()
    }
    #[inline]
    pub(crate) fn push_code(&mut self, c: u32) {
        if let ColumnData::Text(t) = &mut self.data {
            t.codes.push(c);
        }
    }
    fn code(&mut self, s: &str) -> u32 {
        if let Some(c) = self.known_text(s) {
            return c;
        }
        let ColumnData::Text(t) = &mut self.data else { return ABSENT };
        let c = t.dict.len() as u32;
        t.dict.push(s.to_string());
        self.lookup.insert(s.to_string(), c);
        c
    }
    pub(crate) fn push_num(&mut self, v: f64) {
        if let ColumnData::Num(d) = &mut self.data {
            d.push(v);
        }
    }
    pub(crate) fn push_text(&mut self, s: &str) {
        let c = self.code(s);
        if let ColumnData::Text(t) = &mut self.data {
            t.codes.push(c);
        }
    }
    fn pad(&mut self, rows: usize) {
        match &mut self.data {
            ColumnData::Num(d) => d.resize(rows, f64::NAN),
            ColumnData::Text(t) => t.codes.resize(rows, ABSENT),
        }
    }
    /// Row of the first absent value.
    pub(crate) fn first_absent(&self) -> Option<usize> {
        match &self.data {
            ColumnData::Num(d) => d.iter().position(|v| v.is_nan()),
            ColumnData::Text(t) => t.codes.iter().position(|&c| c == ABSENT),
        }
    }
}

/// A table under construction (one per topic per chunk, merged in file order).
pub(crate) struct TableBuilder {
    pub seq: Vec<u64>,
    pub t: Vec<f64>,
    pub cols: Vec<ColBuilder>,
    index: HashMap<String, usize>,
    hint: usize,
    /// Rows expected (capacity of new columns), to avoid regrowing big vectors.
    capacity: usize,
}

/// String equality for short keys without a call to `memcmp` (field names are a
/// few bytes; this is the reader's innermost loop).
#[inline]
pub(crate) fn short_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x == y)
}

/// A column kind clash found while merging: (field, existing kind, new kind).
pub(crate) type KindClash = (String, ColumnKind, ColumnKind);

impl TableBuilder {
    pub(crate) fn new() -> TableBuilder {
        Self::with_capacity(0)
    }

    /// A builder expecting about `rows` rows.
    pub(crate) fn with_capacity(rows: usize) -> TableBuilder {
        TableBuilder {
            seq: Vec::with_capacity(rows),
            t: Vec::with_capacity(rows),
            cols: Vec::new(),
            index: HashMap::new(),
            hint: 0,
            capacity: rows,
        }
    }

    pub(crate) fn rows(&self) -> usize {
        self.t.len()
    }

    /// Column index of `name`, trying the column after the last one first (fields
    /// come in the same order in every message).
    #[inline]
    pub(crate) fn find(&mut self, name: &str) -> Option<usize> {
        if let Some(c) = self.cols.get(self.hint) {
            if short_eq(&c.name, name) {
                self.hint += 1;
                return Some(self.hint - 1);
            }
        }
        let i = *self.index.get(name)?;
        self.hint = i + 1;
        Some(i)
    }

    pub(crate) fn add(&mut self, name: &str, kind: ColumnKind) -> usize {
        let i = self.cols.len();
        self.cols.push(ColBuilder::new(name, kind, self.rows(), self.capacity));
        self.index.insert(name.to_string(), i);
        self.hint = i + 1;
        i
    }

    pub(crate) fn col(&mut self, i: usize) -> &mut ColBuilder {
        &mut self.cols[i]
    }

    /// Ends a row: pads the columns this message did not have. Returns the name of
    /// a field that appeared twice, if any.
    pub(crate) fn end_row(&mut self, seq: Option<u64>, t: f64) -> Option<String> {
        if let Some(s) = seq {
            self.seq.push(s);
        }
        self.t.push(t);
        let rows = self.t.len();
        self.hint = 0;
        let mut dup = None;
        for c in &mut self.cols {
            let n = c.len();
            if n < rows {
                c.pad(rows);
            } else if n > rows && dup.is_none() {
                dup = Some(c.name.clone());
            }
        }
        dup
    }

    /// Undoes a partly decoded row (the message failed to decode).
    pub(crate) fn rollback(&mut self) {
        let rows = self.t.len();
        for c in &mut self.cols {
            match &mut c.data {
                ColumnData::Num(d) => d.truncate(rows),
                ColumnData::Text(t) => t.codes.truncate(rows),
            }
        }
        self.hint = 0;
    }

    /// Appends `other` (the next chunk's rows of the same topic).
    pub(crate) fn append(&mut self, other: TableBuilder) -> Result<(), KindClash> {
        let rows = self.rows();
        let total = rows + other.rows();
        self.seq.extend_from_slice(&other.seq);
        self.t.extend_from_slice(&other.t);
        for oc in other.cols {
            let i = match self.index.get(&oc.name) {
                Some(&i) => i,
                None => {
                    let i = self.cols.len();
                    self.cols.push(ColBuilder::new(&oc.name, oc.kind, rows, self.capacity));
                    self.index.insert(oc.name.clone(), i);
                    i
                }
            };
            let c = &mut self.cols[i];
            let compatible = (c.kind == ColumnKind::Text) == (oc.kind == ColumnKind::Text);
            if !compatible {
                return Err((oc.name.clone(), c.kind, oc.kind));
            }
            match oc.data {
                ColumnData::Num(v) => {
                    if let ColumnData::Num(d) = &mut c.data {
                        d.extend_from_slice(&v);
                    }
                }
                ColumnData::Text(t) => {
                    let map: Vec<u32> = t.dict.iter().map(|s| c.code(s)).collect();
                    if let ColumnData::Text(d) = &mut c.data {
                        d.codes.extend(t.codes.iter().map(|&k| map.get(k as usize).copied().unwrap_or(ABSENT)));
                    }
                }
            }
        }
        for c in &mut self.cols {
            c.pad(total);
        }
        Ok(())
    }

    /// The finished table; columns named in `order` come first, in that order;
    /// rows are sorted by `t` if the file had them out of order.
    pub(crate) fn finish(self, topic: &str, file: Arc<PathBuf>, order: &[String]) -> Table {
        let mut cols: Vec<Column> =
            self.cols.into_iter().map(|c| Column { name: c.name, kind: c.kind, data: c.data }).collect();
        let rank = |n: &str| order.iter().position(|o| o == n).unwrap_or(usize::MAX);
        cols.sort_by_key(|c| rank(&c.name)); // stable: unknown columns keep file order
        let mut table = Table { topic: topic.into(), file, seq: self.seq, t: self.t, columns: cols };
        if !table.t.windows(2).all(|w| w[0] <= w[1]) {
            let mut perm: Vec<usize> = (0..table.len()).collect();
            perm.sort_by(|&a, &b| table.t[a].total_cmp(&table.t[b]));
            let idx: Vec<Option<usize>> = perm.iter().copied().map(Some).collect();
            let t = perm.iter().map(|&i| table.t[i]).collect();
            let seq =
                if table.seq.len() == perm.len() { perm.iter().map(|&i| table.seq[i]).collect() } else { Vec::new() };
            table = table.take(&idx, t, seq);
        }
        table
    }
}
