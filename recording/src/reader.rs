//! Reading recordings: [`Recording::open`] checks a file against FORMAT.md and gives
//! analysis code one [`Table`] per topic.
//!
//! How: records are scanned in file order (`mcap_read`); when the file has a summary
//! naming its channels, chunks are decompressed and parsed on worker threads and
//! merged back in file order, otherwise one thread does everything (truncated files,
//! files without summary). Every problem becomes a [`RecordingError`] naming the file,
//! topic, field and message index; nothing here panics on file data.

use super::error::{panic_text, RecordingError};
use super::json::{parse_value, JsonError, Parser, Scalar};
use super::mcap_read::{
    decompress_chunk, op, parse_attachment, parse_channel, parse_message, parse_metadata, parse_schema,
    parse_statistics, read_footer, ChannelRec, OpenProblem, Records, Scanner, SchemaRec, Step,
};
use super::messages::{
    Attachment, ChamberMode, Command, Controller, Event, EventKind, Health, Mode, Pumps, RunMetadata, Sensors,
    Setpoint, TickCost, ValveEdge, MAX_CHANNELS, METADATA_NAME, VALVES,
};
use super::schema::{field_kind, fields, FieldKind, Topic, COST_FIELDS};
use super::table::{phases, short_eq, ColumnKind, Phase, Table, TableBuilder};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{mpsc, Arc, Mutex};

/// How strictly to read.
#[derive(Clone, Debug, Default)]
pub struct ReadOptions {
    /// Accept a file that stops early (killed writer, `.active` file): read every
    /// complete chunk and report the cut in [`Recording::truncation`] instead of
    /// failing with [`RecordingError::Truncated`]. Corrupt chunks are then skipped
    /// (listed in [`Recording::warnings`]) instead of failing.
    pub allow_truncated: bool,
    /// Decoding threads (0: one per core, at most 4; 1: decode on the calling thread).
    pub threads: usize,
}

/// Where a file read with `allow_truncated` stops.
#[derive(Clone, Debug, PartialEq)]
pub struct Truncation {
    /// First byte that is not part of a complete record.
    pub offset: u64,
    /// File length.
    pub len: u64,
    /// What was found there.
    pub detail: String,
}

/// Facts about one channel of the file.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name (empty if none).
    pub schema_name: String,
    /// Messages read.
    pub messages: u64,
}

/// A recording read back: metadata, attachments, one [`Table`] per per-tick topic and
/// health, the events as a list.
#[derive(Clone, Debug)]
pub struct Recording {
    /// The file.
    pub path: PathBuf,
    /// The `run` metadata.
    pub metadata: RunMetadata,
    /// Attachments, in file order. `virtual-rig.toml` is the simulation truth:
    /// identification and validation must not read it.
    pub attachments: Vec<Attachment>,
    /// `/bench/sensors`.
    pub sensors: Table,
    /// `/bench/command`.
    pub command: Table,
    /// `/bench/controller`.
    pub controller: Table,
    /// `/bench/setpoint`.
    pub setpoint: Table,
    /// `/bench/health`.
    pub health: Table,
    /// `/bench/valve_edges` (empty in recordings without booster edge reports).
    pub valve_edges: Table,
    /// `/bench/events`, sorted by `t` (stable).
    pub events: Vec<Event>,
    /// Every channel in the file (other topics included), with message counts.
    pub topics: Vec<TopicInfo>,
    /// Whether the file ends with a footer (closed normally or recovered).
    pub complete: bool,
    /// Where the file stops, if it is cut short (only with `allow_truncated`).
    pub truncation: Option<Truncation>,
    /// Corrupt chunks skipped (only with `allow_truncated`).
    pub warnings: Vec<String>,
    /// MCAP header `library` (the program that wrote the file).
    pub library: String,
}

impl Recording {
    /// Opens a complete FORMAT.md recording (with or without summary section).
    pub fn open(path: impl AsRef<Path>) -> Result<Recording, RecordingError> {
        Self::open_with(path, &ReadOptions::default())
    }

    /// Opens a recording that may be cut short (a crashed run's `.active` file).
    pub fn open_partial(path: impl AsRef<Path>) -> Result<Recording, RecordingError> {
        Self::open_with(path, &ReadOptions { allow_truncated: true, ..ReadOptions::default() })
    }

    /// Opens with explicit options. As a last resort against bugs in code this calls,
    /// a panic is caught and returned as [`RecordingError::Internal`].
    pub fn open_with(path: impl AsRef<Path>, options: &ReadOptions) -> Result<Recording, RecordingError> {
        let path = path.as_ref();
        match std::panic::catch_unwind(|| read(path, options)) {
            Ok(r) => r,
            Err(p) => Err(RecordingError::Internal { file: path.into(), detail: panic_text(&*p) }),
        }
    }

    /// The table of a topic (`None` for events: see [`Recording::events`]).
    pub fn table(&self, topic: Topic) -> Option<&Table> {
        match topic {
            Topic::Sensors => Some(&self.sensors),
            Topic::Command => Some(&self.command),
            Topic::Controller => Some(&self.controller),
            Topic::Setpoint => Some(&self.setpoint),
            Topic::Health => Some(&self.health),
            Topic::ValveEdges => Some(&self.valve_edges),
            Topic::Events => None,
        }
    }

    /// Sensor channel names, in column order (= [`Sensors::values`] order).
    pub fn channels(&self) -> Vec<String> {
        self.sensors.names().map(String::from).collect()
    }

    /// Measurement windows (`phase_start`/`phase_end` pairs) with their `data`.
    pub fn phases(&self) -> Vec<Phase> {
        phases(&self.events)
    }

    /// The attachment called `name`.
    pub fn attachment(&self, name: &str) -> Option<&Attachment> {
        self.attachments.iter().find(|a| a.name == name)
    }

    /// Run start, Unix ns (from `started_utc`).
    pub fn start_unix_ns(&self) -> Option<u64> {
        self.metadata.started_unix_ns()
    }

    /// The sensors topic as messages (values in [`channels`](Self::channels) order,
    /// NaN where the field was absent). At most [`MAX_CHANNELS`] channels.
    pub fn sensors_messages(&self) -> Vec<Sensors> {
        let cols: Vec<&[f64]> = self.sensors.columns().iter().filter_map(|c| c.as_f64()).take(MAX_CHANNELS).collect();
        (0..self.sensors.len())
            .map(|i| {
                let mut v = [f64::NAN; MAX_CHANNELS];
                for (k, c) in cols.iter().enumerate() {
                    v[k] = c[i];
                }
                Sensors { seq: self.sensors.seq().get(i).copied().unwrap_or(0), t: self.sensors.t()[i], values: v }
            })
            .collect()
    }

    /// The command topic as messages.
    pub fn commands(&self) -> Result<Vec<Command>, RecordingError> {
        let tb = &self.command;
        let valves: Vec<&[f64]> = VALVES.iter().map(|v| tb.require(v)).collect::<Result<_, _>>()?;
        let mode = text_col(tb, "mode")?;
        let t_sent = tb.f64("t_sent");
        (0..tb.len())
            .map(|i| {
                let m = mode.get(i).and_then(Mode::parse).ok_or_else(|| missing(tb, "mode", i))?;
                Ok(Command {
                    seq: tb.seq()[i],
                    t: tb.t()[i],
                    valves: std::array::from_fn(|k| valves[k][i] as u8),
                    mode: m,
                    t_sent: t_sent.map(|c| c[i]).filter(|v| !v.is_nan()),
                })
            })
            .collect()
    }

    /// The controller topic as messages.
    pub fn controllers(&self) -> Result<Vec<Controller>, RecordingError> {
        let tb = &self.controller;
        let (x_ref, e, u1, index, v_sel) =
            (tb.require("x_ref")?, tb.require("e")?, tb.require("u1")?, tb.require("index")?, tb.require("v_sel")?);
        let (cm, pumps) = (text_col(tb, "chamber_mode")?, text_col(tb, "pumps")?);
        (0..tb.len())
            .map(|i| {
                Ok(Controller {
                    seq: tb.seq()[i],
                    t: tb.t()[i],
                    x_ref: x_ref[i],
                    e: e[i],
                    u1: u1[i],
                    index: index[i] as u32,
                    v_sel: v_sel[i],
                    chamber_mode: cm
                        .get(i)
                        .and_then(ChamberMode::from_name)
                        .ok_or_else(|| missing(tb, "chamber_mode", i))?,
                    pumps: pumps.get(i).and_then(Pumps::parse).ok_or_else(|| RecordingError::InvalidValue {
                        file: self.path.clone(),
                        topic: tb.topic().into(),
                        field: "pumps".into(),
                        index: i,
                        detail: format!("{:?} is not of the form \"P1+P3\"", pumps.get(i).unwrap_or("")),
                    })?,
                })
            })
            .collect()
    }

    /// The setpoint topic as messages.
    pub fn setpoints(&self) -> Vec<Setpoint> {
        let tb = &self.setpoint;
        let opt = |name: &str, i: usize| tb.f64(name).map(|c| c[i]).filter(|v| !v.is_nan());
        (0..tb.len())
            .map(|i| Setpoint {
                seq: tb.seq()[i],
                t: tb.t()[i],
                x_ref: opt("x_ref", i),
                index: opt("index", i).map(|v| v as u32),
                f_l_set: opt("F_L_set", i),
                p_ac_set: opt("p_AC_set", i),
                p_bd_set: opt("p_BD_set", i),
                q_set: opt("q_set", i),
                p_set: opt("p_set", i),
                valve_cmd: opt("valve_cmd", i).map(|v| v as u8),
            })
            .collect()
    }

    /// The health topic as messages.
    pub fn health_messages(&self) -> Result<Vec<Health>, RecordingError> {
        let tb = &self.health;
        let c: Vec<&[f64]> = ["period_p50_us", "period_p99_us", "period_max_us", "overruns", "dropped", "queue_depth"]
            .iter()
            .map(|n| tb.require(n))
            .collect::<Result<_, _>>()?;
        let cost: Option<Vec<&[f64]>> = COST_FIELDS.iter().map(|n| tb.f64(n)).collect();
        let live = |name: &str, i: usize| tb.f64(name).map(|c| c[i]).filter(|v| v.is_finite()).map(|v| v as u64);
        Ok((0..tb.len())
            .map(|i| Health {
                t: tb.t()[i],
                period_p50_us: c[0][i],
                period_p99_us: c[1][i],
                period_max_us: c[2][i],
                overruns: c[3][i] as u64,
                dropped: c[4][i] as u64,
                queue_depth: c[5][i] as u64,
                cost: cost.as_ref().map(|cols| TickCost::from_values(&std::array::from_fn(|k| cols[k][i]))),
                live_clients: live("live_clients", i),
                live_dropped: live("live_dropped", i),
            })
            .collect())
    }

    /// The valve-edge topic as messages.
    pub fn valve_edges(&self) -> Result<Vec<ValveEdge>, RecordingError> {
        let tb = &self.valve_edges;
        if tb.is_empty() {
            return Ok(Vec::new());
        }
        let valve = text_col(tb, "valve")?;
        let (state, board, t_board) = (tb.require("state")?, tb.require("board")?, tb.require("t_board")?);
        let (command_seq, t_sent) = (tb.f64("command_seq"), tb.f64("t_sent"));
        let opt = |c: Option<&[f64]>, i: usize| c.map(|c| c[i]).filter(|v| !v.is_nan());
        (0..tb.len())
            .map(|i| {
                let name = valve.get(i).unwrap_or("");
                let v = VALVES.iter().position(|n| *n == name).ok_or_else(|| missing(tb, "valve", i))?;
                Ok(ValveEdge {
                    t: tb.t()[i],
                    valve: v as u8,
                    state: state[i] as u8,
                    board: board[i] as u8,
                    t_board: t_board[i],
                    command_seq: opt(command_seq, i).map(|s| s as u64),
                    t_sent: opt(t_sent, i),
                })
            })
            .collect()
    }
}

fn text_col<'a>(tb: &'a Table, name: &str) -> Result<&'a super::table::TextColumn, RecordingError> {
    tb.text(name).ok_or_else(|| missing(tb, name, 0))
}

fn missing(tb: &Table, field: &str, index: usize) -> RecordingError {
    RecordingError::MissingField { file: tb.file().into(), topic: tb.topic().into(), field: field.into(), index }
}

// ---------------------------------------------------------------------------

/// Per-message decode problems, turned into [`RecordingError`]s once the topic and
/// the message's index in the whole file are known.
#[derive(Debug)]
pub(crate) enum RowErr {
    Json { pos: usize, detail: String },
    Missing(String),
    NotFinite(String, String),
    WrongType(String, String),
    Invalid(String, String),
}

impl From<JsonError> for RowErr {
    fn from(e: JsonError) -> Self {
        RowErr::Json { pos: e.pos, detail: e.detail }
    }
}

impl RowErr {
    fn into_error(self, file: &Path, topic: &str, index: usize) -> RecordingError {
        let (file, topic) = (file.to_path_buf(), topic.to_string());
        match self {
            RowErr::Json { pos, detail } => RecordingError::BadJson { file, topic, index, pos, detail },
            RowErr::Missing(field) => RecordingError::MissingField { file, topic, field, index },
            RowErr::NotFinite(field, token) => RecordingError::NotFinite { file, topic, field, index, token },
            RowErr::WrongType(field, expected) => RecordingError::WrongType { file, topic, field, index, expected },
            RowErr::Invalid(field, detail) => RecordingError::InvalidValue { file, topic, field, index, detail },
        }
    }
}

fn scalar_desc(v: &Scalar) -> &'static str {
    match v {
        Scalar::Num { .. } => "a number",
        Scalar::Str(_) => "a string",
        Scalar::Bool(_) => "a boolean",
        Scalar::Null => "null",
        Scalar::Nested => "an object or array",
        Scalar::NonFinite(_) => "a non-finite number",
    }
}

/// Decodes one flat per-tick message into `tb`.
pub(crate) fn decode_flat(topic: Topic, data: &[u8], tb: &mut TableBuilder) -> Result<(), RowErr> {
    let r = decode_flat_inner(topic, data, tb);
    if r.is_err() {
        tb.rollback();
    }
    r
}

fn decode_flat_inner(topic: Topic, data: &[u8], tb: &mut TableBuilder) -> Result<(), RowErr> {
    let has_seq = topic.has_seq();
    let mut seq: Option<u64> = None;
    let mut t: Option<f64> = None;
    let mut p = Parser::new(data);
    p.flat_object(|key: &str, val: Scalar| -> Result<(), RowErr> {
        if let Scalar::NonFinite(tok) = val {
            return Err(RowErr::NotFinite(key.into(), tok.into()));
        }
        if has_seq && short_eq(key, "seq") {
            return match val.as_u64() {
                Some(s) => {
                    seq = Some(s);
                    Ok(())
                }
                None if matches!(val, Scalar::Null) => Err(RowErr::NotFinite(key.into(), "null".into())),
                None => {
                    Err(RowErr::WrongType(key.into(), format!("a non-negative integer, found {}", scalar_desc(&val))))
                }
            };
        }
        if short_eq(key, "t") {
            return match val {
                Scalar::Num { value, .. } => {
                    t = Some(value);
                    Ok(())
                }
                Scalar::Null => Err(RowErr::NotFinite(key.into(), "null".into())),
                _ => Err(RowErr::WrongType(key.into(), format!("a number (seconds), found {}", scalar_desc(&val)))),
            };
        }
        let idx = match tb.find(key) {
            Some(i) => i,
            None => {
                let kind: ColumnKind = match field_kind(topic, key) {
                    Some(k) => k.into(),
                    None if topic == Topic::Sensors => ColumnKind::Number,
                    None => match val {
                        Scalar::Num { .. } => ColumnKind::Number,
                        Scalar::Str(_) => ColumnKind::Text,
                        // Fields added to the format later, of other types: ignored.
                        _ => return Ok(()),
                    },
                };
                tb.add(key, kind)
            }
        };
        let col = tb.col(idx);
        match (col.kind, val) {
            (ColumnKind::Text, Scalar::Str(s)) => {
                if let Some(code) = col.known_text(&s) {
                    col.push_code(code);
                    return Ok(());
                }
                if let Some(FieldKind::Text(allowed)) = field_kind(topic, key) {
                    if !allowed.is_empty() && !allowed.contains(&&*s) {
                        return Err(RowErr::Invalid(key.into(), format!("{s:?} is not one of {}", allowed.join(", "))));
                    }
                }
                col.push_text(&s);
                Ok(())
            }
            (ColumnKind::Text, v) => Err(RowErr::WrongType(key.into(), format!("a string, found {}", scalar_desc(&v)))),
            (_, Scalar::Null) => Err(RowErr::NotFinite(key.into(), "null".into())),
            (ColumnKind::Number, Scalar::Num { value, .. }) => {
                col.push_num(value);
                Ok(())
            }
            (ColumnKind::Integer, v @ Scalar::Num { .. }) => match v.as_u64() {
                Some(n) => {
                    col.push_num(n as f64);
                    Ok(())
                }
                None => Err(RowErr::WrongType(key.into(), "a non-negative integer".into())),
            },
            (ColumnKind::Binary, v @ Scalar::Num { .. }) => match v.as_u64() {
                Some(n @ (0 | 1)) => {
                    col.push_num(n as f64);
                    Ok(())
                }
                _ => {
                    let text = if let Scalar::Num { text, .. } = v { text } else { "" };
                    Err(RowErr::Invalid(key.into(), format!("must be 0 or 1, found {text}")))
                }
            },
            (kind, v) => {
                let want = if kind == ColumnKind::Binary { "0 or 1" } else { "a number" };
                Err(RowErr::WrongType(key.into(), format!("{want}, found {}", scalar_desc(&v))))
            }
        }
    })?;
    if has_seq && seq.is_none() {
        return Err(RowErr::Missing("seq".into()));
    }
    let Some(t) = t else { return Err(RowErr::Missing("t".into())) };
    if let Some(dup) = tb.end_row(seq, t) {
        return Err(RowErr::Json { pos: 0, detail: format!("field `{dup}` appears twice") });
    }
    Ok(())
}

/// Decodes one `/bench/events` message.
pub(crate) fn decode_event(data: &[u8]) -> Result<Event, RowErr> {
    let v = parse_value(data).map_err(|e| match e.detail.strip_prefix("non-finite number ") {
        Some(tok) => RowErr::NotFinite(e.field.unwrap_or_else(|| "?".into()), tok.into()),
        None => RowErr::Json { pos: e.pos, detail: e.detail },
    })?;
    let serde_json::Value::Object(mut o) = v else {
        return Err(RowErr::Json { pos: 0, detail: "an event must be a JSON object".into() });
    };
    use serde_json::Value as V;
    let t = match o.remove("t") {
        None => return Err(RowErr::Missing("t".into())),
        Some(V::Number(n)) => n.as_f64().unwrap_or(f64::NAN),
        Some(V::Null) => return Err(RowErr::NotFinite("t".into(), "null".into())),
        Some(_) => return Err(RowErr::WrongType("t".into(), "a number (seconds)".into())),
    };
    let kind = match o.remove("kind") {
        None => return Err(RowErr::Missing("kind".into())),
        Some(V::String(s)) => EventKind::parse(&s).ok_or_else(|| {
            let all: Vec<&str> = EventKind::ALL.iter().map(|k| k.as_str()).collect();
            RowErr::Invalid("kind".into(), format!("{s:?} is not one of {}", all.join(", ")))
        })?,
        Some(_) => return Err(RowErr::WrongType("kind".into(), "a string".into())),
    };
    let name = match o.remove("name") {
        None => return Err(RowErr::Missing("name".into())),
        Some(V::String(s)) => s,
        Some(_) => return Err(RowErr::WrongType("name".into(), "a string".into())),
    };
    let data = match o.remove("data") {
        None => return Err(RowErr::Missing("data".into())),
        Some(V::Object(m)) => m,
        Some(_) => return Err(RowErr::WrongType("data".into(), "an object".into())),
    };
    Ok(Event { t, kind, name, data })
}

/// What one chunk (or a run of loose messages) decoded to.
pub(crate) struct Unit {
    tables: [TableBuilder; Topic::COUNT],
    events: Vec<Event>,
    other: HashMap<u16, u64>,
    counts: [u64; Topic::COUNT],
    error: Option<UnitError>,
}

enum UnitError {
    /// Container-level: skipped in lenient mode.
    Corrupt { offset: u64, detail: String },
    /// Content: always fatal. `local` = index within this unit's rows of the topic.
    Row { topic: Topic, local: usize, err: RowErr },
    /// Schema problems and the like, already complete.
    Fatal(RecordingError),
}

impl Unit {
    fn new() -> Unit {
        Self::with_hint(&[0; Topic::COUNT])
    }
    /// A unit expecting `rows[i]` rows of topic `i` (the previous chunk's counts).
    fn with_hint(rows: &[u64; Topic::COUNT]) -> Unit {
        Unit {
            tables: std::array::from_fn(|i| TableBuilder::with_capacity(rows[i] as usize)),
            events: Vec::new(),
            other: HashMap::new(),
            counts: [0; Topic::COUNT],
            error: None,
        }
    }
}

/// What the reader knows about a channel.
#[derive(Clone)]
struct ChannelInfo {
    rec: ChannelRec,
    topic: Option<Topic>,
}

/// Schemas and channels known so far.
#[derive(Clone, Default)]
struct Catalog {
    schemas: HashMap<u16, SchemaRec>,
    channels: Vec<Option<ChannelInfo>>,
    /// Channel ids in definition order.
    order: Vec<u16>,
}

impl Catalog {
    fn channel(&self, id: u16) -> Option<&ChannelInfo> {
        self.channels.get(id as usize).and_then(Option::as_ref)
    }

    /// Registers a channel; checks FORMAT.md topics' schema and encoding.
    fn add_channel(&mut self, file: &Path, rec: ChannelRec) -> Result<(), RecordingError> {
        if let Some(existing) = self.channel(rec.id) {
            if existing.rec == rec {
                return Ok(());
            }
            return Err(RecordingError::Corrupt {
                file: file.into(),
                offset: 0,
                detail: format!("two different Channel records share id {}", rec.id),
            });
        }
        let topic = Topic::from_name(&rec.topic);
        if let Some(t) = topic {
            let wrong =
                |detail: String| RecordingError::WrongSchema { file: file.into(), topic: rec.topic.clone(), detail };
            if rec.message_encoding != "json" {
                return Err(wrong(format!(
                    "message encoding is {:?}, the recording format requires \"json\"",
                    rec.message_encoding
                )));
            }
            if rec.schema_id == 0 {
                return Err(wrong(format!(
                    "has no schema; the recording format requires {} (jsonschema)",
                    t.schema_name()
                )));
            }
            let Some(s) = self.schemas.get(&rec.schema_id) else {
                return Err(wrong(format!("refers to schema id {}, which no Schema record defines", rec.schema_id)));
            };
            if s.name != t.schema_name() {
                return Err(wrong(format!(
                    "schema is {:?}, the recording format requires {:?}",
                    s.name,
                    t.schema_name()
                )));
            }
            if s.encoding != "jsonschema" {
                return Err(wrong(format!(
                    "schema encoding is {:?}, the recording format requires \"jsonschema\"",
                    s.encoding
                )));
            }
            match parse_value(&s.data) {
                Ok(serde_json::Value::Object(_)) => {}
                _ => return Err(wrong(format!("schema {} is not a JSON Schema document (a JSON object)", s.name))),
            }
        }
        let id = rec.id as usize;
        if self.channels.len() <= id {
            self.channels.resize(id + 1, None);
        }
        self.order.push(rec.id);
        self.channels[id] = Some(ChannelInfo { rec, topic });
        Ok(())
    }

    fn add_schema(&mut self, file: &Path, rec: SchemaRec) -> Result<(), RecordingError> {
        if let Some(existing) = self.schemas.get(&rec.id) {
            if *existing != rec {
                return Err(RecordingError::Corrupt {
                    file: file.into(),
                    offset: 0,
                    detail: format!("two different Schema records share id {}", rec.id),
                });
            }
            return Ok(());
        }
        self.schemas.insert(rec.id, rec);
        Ok(())
    }

    /// Property names of the topic's schema, in document order.
    fn property_order(&self, topic: Topic) -> Vec<String> {
        for &id in &self.order {
            if let Some(c) = self.channel(id) {
                if c.topic == Some(topic) {
                    if let Some(s) = self.schemas.get(&c.rec.schema_id) {
                        return Parser::new(&s.data).keys_at(&["properties"]).unwrap_or_default();
                    }
                }
            }
        }
        Vec::new()
    }
}

/// Decodes the records of one decompressed chunk (or one loose message) into `unit`.
fn decode_records(file: &Path, records: &[u8], base: u64, cat: &mut Catalog, unit: &mut Unit) {
    for r in Records::new(records) {
        let (at, opc, body) = match r {
            Ok(x) => x,
            Err(detail) => {
                unit.error = Some(UnitError::Corrupt { offset: base, detail });
                return;
            }
        };
        if let Err(e) = decode_record(file, opc, body, cat, unit) {
            unit.error = Some(match e {
                UnitError::Corrupt { detail, .. } => {
                    UnitError::Corrupt { offset: base, detail: format!("record at chunk offset {at}: {detail}") }
                }
                other => other,
            });
            return;
        }
    }
}

fn decode_record(file: &Path, opc: u8, body: &[u8], cat: &mut Catalog, unit: &mut Unit) -> Result<(), UnitError> {
    let corrupt = |detail: String| UnitError::Corrupt { offset: 0, detail };
    match opc {
        op::SCHEMA => {
            let s = parse_schema(body).map_err(corrupt)?;
            cat.add_schema(file, s).map_err(UnitError::Fatal)
        }
        op::CHANNEL => {
            let c = parse_channel(body).map_err(corrupt)?;
            cat.add_channel(file, c).map_err(UnitError::Fatal)
        }
        op::MESSAGE => {
            let m = parse_message(body).map_err(corrupt)?;
            let Some(ch) = cat.channel(m.channel_id) else {
                return Err(corrupt(format!(
                    "message refers to channel {}, which no Channel record defines",
                    m.channel_id
                )));
            };
            match ch.topic {
                None => {
                    *unit.other.entry(m.channel_id).or_insert(0) += 1;
                }
                Some(Topic::Events) => {
                    let local = unit.events.len();
                    let ev = decode_event(m.data).map_err(|err| UnitError::Row { topic: Topic::Events, local, err })?;
                    unit.events.push(ev);
                    unit.counts[Topic::Events.index()] += 1;
                }
                Some(topic) => {
                    let tb = &mut unit.tables[topic.index()];
                    let local = tb.rows();
                    decode_flat(topic, m.data, tb).map_err(|err| UnitError::Row { topic, local, err })?;
                    unit.counts[topic.index()] += 1;
                }
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

struct Job {
    idx: usize,
    offset: u64,
    body: Vec<u8>,
}

/// Decompresses and decodes one chunk.
fn chunk_unit(
    file: &Path,
    offset: u64,
    body: &[u8],
    cat: &mut Catalog,
    scratch: &mut Vec<u8>,
    dctx: &mut Option<zstd::bulk::Decompressor<'static>>,
    hint: &mut [u64; Topic::COUNT],
) -> Unit {
    let mut unit = Unit::with_hint(hint);
    match decompress_chunk(body, scratch, dctx) {
        Ok(_) => decode_records(file, scratch, offset, cat, &mut unit),
        Err(detail) => unit.error = Some(UnitError::Corrupt { offset, detail: format!("chunk: {detail}") }),
    }
    *hint = unit.counts;
    unit
}

/// Merges units in file order.
struct Merger {
    file: Arc<PathBuf>,
    lenient: bool,
    next: usize,
    pending: BTreeMap<usize, Unit>,
    tables: [TableBuilder; Topic::COUNT],
    events: Vec<Event>,
    counts: [u64; Topic::COUNT],
    other: HashMap<u16, u64>,
    warnings: Vec<String>,
    error: Option<RecordingError>,
}

impl Merger {
    fn push(&mut self, idx: usize, unit: Unit) {
        self.pending.insert(idx, unit);
        while let Some(u) = self.pending.remove(&self.next) {
            self.next += 1;
            self.merge(u);
        }
    }

    fn total(&self) -> u64 {
        self.counts.iter().sum::<u64>() + self.other.values().sum::<u64>()
    }

    fn merge(&mut self, u: Unit) {
        if self.error.is_some() {
            return;
        }
        if let Some(e) = u.error {
            match e {
                UnitError::Corrupt { offset, detail } => {
                    if self.lenient {
                        self.warnings.push(format!(
                            "corrupt chunk at byte {offset} skipped ({} messages decoded from it dropped): {detail}",
                            u.counts.iter().sum::<u64>()
                        ));
                        return;
                    }
                    self.error = Some(RecordingError::Corrupt { file: (*self.file).clone(), offset, detail });
                }
                UnitError::Row { topic, local, err } => {
                    let before =
                        if topic == Topic::Events { self.events.len() } else { self.tables[topic.index()].rows() };
                    self.error = Some(err.into_error(&self.file, topic.name(), before + local));
                }
                UnitError::Fatal(e) => self.error = Some(e),
            }
            return;
        }
        for (i, tb) in u.tables.into_iter().enumerate() {
            if tb.rows() == 0 {
                continue;
            }
            let at = self.tables[i].rows();
            if let Err((field, a, b)) = self.tables[i].append(tb) {
                self.error = Some(RecordingError::WrongType {
                    file: (*self.file).clone(),
                    topic: Topic::ALL[i].name().into(),
                    field,
                    index: at,
                    expected: format!("the same type in every message ({a:?} before, {b:?} here)"),
                });
                return;
            }
        }
        self.events.extend(u.events);
        for (total, n) in self.counts.iter_mut().zip(u.counts) {
            *total += n;
        }
        for (k, v) in u.other {
            *self.other.entry(k).or_insert(0) += v;
        }
    }
}

fn read(path: &Path, options: &ReadOptions) -> Result<Recording, RecordingError> {
    let file = Arc::new(path.to_path_buf());
    let lenient = options.allow_truncated;
    let mut sc = match Scanner::open(path) {
        Ok(s) => s,
        Err(OpenProblem::Io(e)) => return Err(RecordingError::io(path, e)),
        Err(OpenProblem::NotMcap) => return Err(RecordingError::NotMcap { file: path.into() }),
        Err(OpenProblem::TooShort) => {
            let len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
            return Err(RecordingError::Truncated {
                file: path.into(),
                offset: len,
                len,
                detail: "ends inside the leading magic".into(),
                kept: 0,
            });
        }
    };
    let len = sc.len;
    let mut cat = Catalog::default();
    let mut expected = [0u64; Topic::COUNT];
    // The summary (if any) names every channel up front: then chunks can be decoded
    // in parallel.
    let footer = read_footer(path).map_err(|e| RecordingError::io(path, e))?;
    if let Some((ss, fo)) = footer {
        if ss >= 8 {
            let bytes = sc.read_range(ss, fo).map_err(|e| RecordingError::io(path, e))?;
            let mut probe = cat.clone();
            let mut ok = true;
            let mut counts = BTreeMap::new();
            for r in Records::new(&bytes) {
                let parsed = match r {
                    Ok((_, op::SCHEMA, body)) => parse_schema(body)
                        .map_err(|d| RecordingError::Corrupt {
                            file: path.into(),
                            offset: ss,
                            detail: format!("summary: {d}"),
                        })
                        .and_then(|s| probe.add_schema(path, s)),
                    Ok((_, op::CHANNEL, body)) => parse_channel(body)
                        .map_err(|d| RecordingError::Corrupt {
                            file: path.into(),
                            offset: ss,
                            detail: format!("summary: {d}"),
                        })
                        .and_then(|c| probe.add_channel(path, c)),
                    Ok((_, op::STATISTICS, body)) => {
                        counts = parse_statistics(body).unwrap_or_default();
                        Ok(())
                    }
                    Ok(_) => Ok(()),
                    Err(d) => {
                        Err(RecordingError::Corrupt { file: path.into(), offset: ss, detail: format!("summary: {d}") })
                    }
                };
                if let Err(e) = parsed {
                    match e {
                        RecordingError::WrongSchema { .. } => return Err(e),
                        _ if !lenient => return Err(e),
                        _ => {
                            ok = false;
                            break;
                        }
                    }
                }
            }
            if ok {
                cat = probe;
                for (id, n) in counts {
                    if let Some(t) = cat.channel(id).and_then(|c| c.topic) {
                        // Capped: a corrupt count must not make us allocate the moon.
                        expected[t.index()] += n.min(len / 16);
                    }
                }
            }
        }
    }
    let threads = match options.threads {
        0 => std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).min(4),
        n => n,
    };
    let parallel = threads > 1 && !cat.order.is_empty();

    let mut merger = Merger {
        file: file.clone(),
        lenient,
        next: 0,
        pending: BTreeMap::new(),
        tables: std::array::from_fn(|i| TableBuilder::with_capacity(expected[i] as usize)),
        events: Vec::new(),
        counts: [0; Topic::COUNT],
        other: HashMap::new(),
        warnings: Vec::new(),
        error: None,
    };
    let mut metadata: Vec<(String, BTreeMap<String, String>)> = Vec::new();
    let mut attachments: Vec<Attachment> = Vec::new();
    let mut library = String::new();
    let mut complete = false;
    let mut truncation: Option<Truncation> = None;
    let mut scan_error: Option<RecordingError> = None;

    std::thread::scope(|scope| {
        let (job_tx, job_rx) = mpsc::sync_channel::<Job>(threads * 2);
        let (res_tx, res_rx) = mpsc::channel::<(usize, Unit, Vec<u8>)>();
        let job_rx = Arc::new(Mutex::new(job_rx));
        let mut job_tx = Some(job_tx);
        if parallel {
            for _ in 0..threads {
                let rx = job_rx.clone();
                let tx = res_tx.clone();
                let mut wcat = cat.clone();
                let f = file.clone();
                scope.spawn(move || {
                    let mut scratch = Vec::new();
                    let mut dctx = None;
                    let mut hint = [0u64; Topic::COUNT];
                    loop {
                        let job = match rx.lock() {
                            Ok(g) => g.recv(),
                            Err(_) => break,
                        };
                        let Ok(job) = job else { break };
                        let unit = chunk_unit(&f, job.offset, &job.body, &mut wcat, &mut scratch, &mut dctx, &mut hint);
                        if tx.send((job.idx, unit, job.body)).is_err() {
                            break;
                        }
                    }
                });
            }
        }
        drop(res_tx);
        let mut next_idx = 0usize;
        let mut loose: Option<Unit> = None;
        let mut scratch = Vec::new();
        let mut dctx = None;
        let mut hint = [0u64; Topic::COUNT];
        let mut buf = Vec::new();
        let mut spare: Vec<Vec<u8>> = Vec::new();
        let mut in_summary = false;
        let corrupt = |offset: u64, detail: String| RecordingError::Corrupt { file: path.into(), offset, detail };
        loop {
            let step = match sc.next(&mut buf) {
                Ok(s) => s,
                Err(e) => {
                    scan_error = Some(RecordingError::io(path, e));
                    break;
                }
            };
            let (offset, opc) = match step {
                Step::Record { offset, op } => (offset, op),
                Step::End => {
                    complete = true;
                    break;
                }
                Step::Truncated { offset, detail } => {
                    truncation = Some(Truncation { offset, len, detail });
                    break;
                }
            };
            if in_summary {
                continue;
            }
            if opc != op::MESSAGE {
                if let Some(u) = loose.take() {
                    merger.push(next_idx, u);
                    next_idx += 1;
                }
            }
            match opc {
                op::HEADER => {
                    // profile (u32 + bytes), then library.
                    let mut c = super::mcap_read::Cur::new(&buf);
                    let _ = c.string("header profile");
                    library = c.string("header library").unwrap_or_default();
                }
                op::SCHEMA | op::CHANNEL => {
                    let mut u = Unit::new();
                    let r = decode_record(path, opc, &buf, &mut cat, &mut u);
                    if let Err(e) = r {
                        scan_error = Some(match e {
                            UnitError::Corrupt { detail, .. } => corrupt(offset, detail),
                            UnitError::Fatal(e) => e,
                            UnitError::Row { .. } => corrupt(offset, "unexpected".into()),
                        });
                        break;
                    }
                }
                op::MESSAGE => {
                    let u = loose.get_or_insert_with(Unit::new);
                    if u.error.is_none() {
                        if let Err(e) = decode_record(path, opc, &buf, &mut cat, u) {
                            u.error = Some(match e {
                                UnitError::Corrupt { detail, .. } => UnitError::Corrupt { offset, detail },
                                other => other,
                            });
                        }
                    }
                }
                op::CHUNK => {
                    if parallel {
                        // The chunk body goes to a worker; reuse a body a worker is done with.
                        let body = std::mem::replace(&mut buf, spare.pop().unwrap_or_default());
                        if let Some(tx) = &job_tx {
                            if tx.send(Job { idx: next_idx, offset, body }).is_err() {
                                scan_error = Some(corrupt(offset, "decoder threads stopped".into()));
                                break;
                            }
                        }
                        next_idx += 1;
                        while let Ok((i, u, body)) = res_rx.try_recv() {
                            spare.push(body);
                            merger.push(i, u);
                        }
                    } else {
                        let u = chunk_unit(path, offset, &buf, &mut cat, &mut scratch, &mut dctx, &mut hint);
                        merger.push(next_idx, u);
                        next_idx += 1;
                    }
                }
                op::ATTACHMENT => match parse_attachment(&buf) {
                    Ok(a) => attachments.push(Attachment { name: a.name, media_type: a.media_type, data: a.data }),
                    Err(d) if lenient => merger.warnings.push(format!("attachment at byte {offset} skipped: {d}")),
                    Err(d) => {
                        scan_error = Some(corrupt(offset, d));
                        break;
                    }
                },
                op::METADATA => match parse_metadata(&buf) {
                    Ok(m) => metadata.push((m.name, m.map)),
                    Err(d) => {
                        scan_error = Some(corrupt(offset, d));
                        break;
                    }
                },
                op::DATA_END => in_summary = true,
                _ => {}
            }
            if merger.error.is_some() {
                break;
            }
        }
        if let Some(u) = loose.take() {
            merger.push(next_idx, u);
        }
        job_tx.take();
        if parallel {
            for (i, u, _) in res_rx.iter() {
                merger.push(i, u);
            }
        }
    });

    if let Some(e) = scan_error.or(merger.error.take()) {
        return Err(e);
    }
    if let Some(tr) = &truncation {
        if !lenient {
            return Err(RecordingError::Truncated {
                file: path.into(),
                offset: tr.offset,
                len,
                detail: tr.detail.clone(),
                kept: merger.total(),
            });
        }
    }

    // Required fields.
    for topic in Topic::ALL {
        if topic == Topic::Events {
            continue;
        }
        let tb = &merger.tables[topic.index()];
        if tb.rows() == 0 {
            continue;
        }
        for spec in fields(topic).iter().filter(|s| s.required) {
            let absent = match tb.cols.iter().find(|c| c.name == spec.name) {
                None => Some(0),
                Some(c) => c.first_absent(),
            };
            if let Some(index) = absent {
                return Err(RecordingError::MissingField {
                    file: path.into(),
                    topic: topic.name().into(),
                    field: spec.name.into(),
                    index,
                });
            }
        }
    }

    let run = metadata.iter().find(|(n, _)| n == METADATA_NAME).ok_or_else(|| RecordingError::Metadata {
        file: path.into(),
        detail: format!(
            "no `run` metadata record (docs/recording-format.md: operator, started_utc, host, software, backend, experiment, rig){}",
            if metadata.is_empty() {
                String::new()
            } else {
                format!("; found: {}", metadata.iter().map(|m| m.0.as_str()).collect::<Vec<_>>().join(", "))
            }
        ),
    })?;
    let metadata =
        RunMetadata::from_map(&run.1).map_err(|detail| RecordingError::Metadata { file: path.into(), detail })?;

    let mut topics = Vec::new();
    for &id in &cat.order {
        if let Some(c) = cat.channel(id) {
            let messages = match c.topic {
                Some(t) => merger.counts[t.index()],
                None => merger.other.get(&id).copied().unwrap_or(0),
            };
            let schema_name = cat.schemas.get(&c.rec.schema_id).map(|s| s.name.clone()).unwrap_or_default();
            topics.push(TopicInfo { topic: c.rec.topic.clone(), schema_name, messages });
        }
    }

    let mut tables = std::mem::replace(&mut merger.tables, std::array::from_fn(|_| TableBuilder::new()));
    let mut take = |t: Topic| {
        let tb = std::mem::replace(&mut tables[t.index()], TableBuilder::new());
        tb.finish(t.name(), file.clone(), &cat.property_order(t))
    };
    let sensors = take(Topic::Sensors);
    let command = take(Topic::Command);
    let controller = take(Topic::Controller);
    let setpoint = take(Topic::Setpoint);
    let health = take(Topic::Health);
    let valve_edges = take(Topic::ValveEdges);
    let mut events = std::mem::take(&mut merger.events);
    events.sort_by(|a, b| a.t.total_cmp(&b.t));

    Ok(Recording {
        path: path.to_path_buf(),
        metadata,
        attachments,
        sensors,
        command,
        controller,
        setpoint,
        health,
        valve_edges,
        events,
        topics,
        complete,
        truncation,
        warnings: std::mem::take(&mut merger.warnings),
        library,
    })
}
