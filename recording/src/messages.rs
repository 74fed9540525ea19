//! The messages of a recording, one struct per topic of FORMAT.md.
//!
//! The per-tick messages ([`Sensors`], [`Command`], [`Controller`], [`Setpoint`],
//! [`Health`]) are plain `Copy` structs of fixed size: the 1 kHz loop builds them on
//! the stack and hands them to the writer's queue without allocating; JSON is produced
//! on the writer thread. [`Event`]s carry strings and a JSON object and are rare.

use serde_json::{Map, Value};
use std::collections::BTreeMap;
use std::fmt;

/// Most sensor channels a recording can carry (the UFSC bench has 17 reserved names);
/// it bounds the fixed-size array in [`Sensors`].
pub const MAX_CHANNELS: usize = 32;

/// Valve field names of `deha.Command`, in the order of [`Command::valves`].
pub const VALVES: [&str; 11] = ["V_PA", "V_RA", "V_PB", "V_RB", "V_PC", "V_RC", "V_PD", "V_RD", "1V1", "1V2", "1V3"];

/// One sample of every channel (`/bench/sensors`).
///
/// `values[i]` belongs to the `i`-th channel of the list the writer was created with
/// (or, when read back, the `i`-th sensor column of the recording); entries past the
/// channel count are ignored. A non-finite value is a sensor fault: the writer omits
/// that field and emits an event (see the module docs).
#[derive(Clone, Copy, Debug)]
pub struct Sensors {
    /// Sample counter, 0 at the first sample.
    pub seq: u64,
    /// Seconds since the first sample (sample clock).
    pub t: f64,
    /// Channel values in SI units, in channel-list order.
    pub values: [f64; MAX_CHANNELS],
}

impl Sensors {
    /// Builds a message from a slice in channel-list order (at most
    /// [`MAX_CHANNELS`] values are kept; the rest of the array is NaN).
    pub fn new(seq: u64, t: f64, values: &[f64]) -> Sensors {
        let mut v = [f64::NAN; MAX_CHANNELS];
        let n = values.len().min(MAX_CHANNELS);
        v[..n].copy_from_slice(&values[..n]);
        Sensors { seq, t, values: v }
    }
}

impl PartialEq for Sensors {
    /// Bitwise equality (NaN padding compares equal), so round trips can be checked
    /// exactly.
    fn eq(&self, other: &Self) -> bool {
        self.seq == other.seq
            && self.t.to_bits() == other.t.to_bits()
            && self.values.iter().zip(other.values.iter()).all(|(a, b)| a.to_bits() == b.to_bits())
    }
}

/// Mode of the bench sent with each command (`deha.Command.mode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Experiment running, valves driven by the controller or the sequence.
    Run,
    /// Safe state after a trip.
    Safe,
    /// Not running.
    Idle,
}

impl Mode {
    /// The JSON string (`"run" | "safe" | "idle"`).
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Run => "run",
            Mode::Safe => "safe",
            Mode::Idle => "idle",
        }
    }
    /// Parses the JSON string.
    pub fn parse(s: &str) -> Option<Mode> {
        match s {
            "run" => Some(Mode::Run),
            "safe" => Some(Mode::Safe),
            "idle" => Some(Mode::Idle),
            _ => None,
        }
    }
}

/// Valve commands sent this tick (`/bench/command`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// Tick counter (= the sensors `seq` of the same tick).
    pub seq: u64,
    /// Seconds since the first sample.
    pub t: f64,
    /// 0/1 per valve, in the order of [`VALVES`]; any non-zero value is written as 1.
    pub valves: [u8; 11],
    /// Bench mode.
    pub mode: Mode,
    /// When the command actually left for the boosters, on the time base of `t` [s]
    /// (a late tick sends late); `None` from a writer that does not know it.
    pub t_sent: Option<f64>,
}

/// Chamber connection mode chosen by the controller (`deha.Controller.chamber_mode`):
/// the model's own enum, whose names are the recording's strings.
pub use model::velocity_set::ChamberMode;

/// The `deha.Controller` record of a controller output (`seq` and `t` 0: the writer's
/// caller sets them).
impl From<&model::controller::ControllerOutput> for Controller {
    fn from(out: &model::controller::ControllerOutput) -> Controller {
        Controller {
            seq: 0,
            t: 0.0,
            x_ref: out.x_ref,
            e: out.e,
            u1: out.u1,
            index: out.index as u32,
            v_sel: out.v_sel,
            chamber_mode: out.chamber_mode,
            pumps: Pumps(out.pumps),
        }
    }
}

/// Set of running pumps, bit `i` = pump `i+1`; written as `"P1+P3"`, `""` when none.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Pumps(pub u8);

impl Pumps {
    /// Parses `"P1+P3"` / `""`; `None` for anything else.
    pub fn parse(s: &str) -> Option<Pumps> {
        if s.is_empty() {
            return Some(Pumps(0));
        }
        let mut bits = 0u8;
        for part in s.split('+') {
            let n: u8 = part.strip_prefix('P')?.parse().ok()?;
            if !(1..=8).contains(&n) {
                return None;
            }
            bits |= 1 << (n - 1);
        }
        Some(Pumps(bits))
    }
    /// Whether pump `n` (1-based) runs.
    pub fn contains(self, n: u8) -> bool {
        (1..=8).contains(&n) && self.0 & (1 << (n - 1)) != 0
    }
}

impl fmt::Display for Pumps {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        for n in 1..=8u8 {
            if self.contains(n) {
                if !first {
                    f.write_str("+")?;
                }
                write!(f, "P{n}")?;
                first = false;
            }
        }
        Ok(())
    }
}

/// Controller state of this tick (`/bench/controller`, closed loop only).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Controller {
    /// Tick counter.
    pub seq: u64,
    /// Seconds since the first sample.
    pub t: f64,
    /// Position reference, m.
    pub x_ref: f64,
    /// Position error, m.
    pub e: f64,
    /// Requested velocity, m/s.
    pub u1: f64,
    /// Selected entry of the velocity set (0-based, `daq rig velocities` order).
    pub index: u32,
    /// Velocity of that entry, m/s.
    pub v_sel: f64,
    /// Chamber mode.
    pub chamber_mode: ChamberMode,
    /// Running pumps.
    pub pumps: Pumps,
}

/// The experiment's inputs this tick (`/bench/setpoint`); `None` = not used by this
/// experiment (field absent in the file).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Setpoint {
    /// Tick counter.
    pub seq: u64,
    /// Seconds since the first sample.
    pub t: f64,
    /// Position reference, m (position loop).
    pub x_ref: Option<f64>,
    /// Velocity-set entry (open-loop velocity test).
    pub index: Option<u32>,
    /// Virtual load force, N (`F_L_set`).
    pub f_l_set: Option<f64>,
    /// Chamber A/C pressure set point, Pa (`p_AC_set`, friction map).
    pub p_ac_set: Option<f64>,
    /// Chamber B/D pressure set point, Pa (`p_BD_set`, friction map).
    pub p_bd_set: Option<f64>,
    /// Flow set point, m³/s (flow-coefficient bench).
    pub q_set: Option<f64>,
    /// Pressure set point, Pa (pump-leakage bench).
    pub p_set: Option<f64>,
    /// Valve command 0/1 (valve-timing bench).
    pub valve_cmd: Option<u8>,
}

/// Kind of an event (`deha.Event.kind`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EventKind {
    /// First event of a run.
    RunStart,
    /// Last event of a run.
    RunEnd,
    /// A measurement window opens (`data` says what it measures).
    PhaseStart,
    /// The window with the same `name` closes.
    PhaseEnd,
    /// An interlock or limit put the bench in the safe state (`name` says which).
    Trip,
    /// Something went wrong without stopping the run (sensor fault, logger queue full).
    Warning,
    /// Informational.
    Note,
}

impl EventKind {
    /// All kinds, in FORMAT.md order.
    pub const ALL: [EventKind; 7] = [
        EventKind::RunStart,
        EventKind::RunEnd,
        EventKind::PhaseStart,
        EventKind::PhaseEnd,
        EventKind::Trip,
        EventKind::Warning,
        EventKind::Note,
    ];
    /// The JSON string.
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::RunStart => "run_start",
            EventKind::RunEnd => "run_end",
            EventKind::PhaseStart => "phase_start",
            EventKind::PhaseEnd => "phase_end",
            EventKind::Trip => "trip",
            EventKind::Warning => "warning",
            EventKind::Note => "note",
        }
    }
    /// Parses the JSON string.
    pub fn parse(s: &str) -> Option<EventKind> {
        EventKind::ALL.into_iter().find(|k| k.as_str() == s)
    }
}

/// A run or phase marker, trip, warning or note (`/bench/events`).
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Seconds since the first sample.
    pub t: f64,
    /// Kind.
    pub kind: EventKind,
    /// Name (phase name, interlock name, ...).
    pub name: String,
    /// Details (may be empty); for phases, what the window measures.
    pub data: Map<String, Value>,
}

impl Event {
    /// An event with empty `data`.
    pub fn new(t: f64, kind: EventKind, name: impl Into<String>) -> Event {
        Event { t, kind, name: name.into(), data: Map::new() }
    }
    /// Adds one `data` member (builder style).
    pub fn with(mut self, key: &str, value: impl Into<Value>) -> Event {
        self.data.insert(key.to_string(), value.into());
        self
    }
}

/// The stages of a tick, in the order the loop runs them; the prefixes of their
/// `deha.Health` fields (`read_p50_us`, …).
pub const STAGES: [&str; 7] = ["read", "calibrate", "safety", "program", "controller", "actuate", "record"];

/// Median, 99th percentile and maximum of a per-tick duration over one second [µs].
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Spread {
    /// Median [µs].
    pub p50_us: f64,
    /// 99th percentile [µs].
    pub p99_us: f64,
    /// Maximum [µs].
    pub max_us: f64,
}

impl Spread {
    /// The three values, finite or not.
    pub fn values(&self) -> [f64; 3] {
        [self.p50_us, self.p99_us, self.max_us]
    }
}

/// What the ticks of one second cost, so a late tick can be blamed on the machine
/// (woke up late, work normal) or on a stage of the daemon.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct TickCost {
    /// How late the loop woke after its deadline (`wake_late_*`): the machine's share.
    pub wake_late: Spread,
    /// The tick's own work, wake-up to hand-off, waiting excluded (`work_*`).
    pub work: Spread,
    /// Compute time of each stage, in [`STAGES`] order (`read_*`, …, `record_*`).
    pub stages: [Spread; 7],
}

impl TickCost {
    /// Spreads of a cost: wake-up lateness, work, then the stages.
    pub const SPREADS: usize = 2 + STAGES.len();
    /// Values of a cost, in the order of [`crate::COST_FIELDS`].
    pub const VALUES: usize = 3 * TickCost::SPREADS;

    /// The spreads in field order: `wake_late`, `work`, then [`STAGES`].
    pub fn spreads(&self) -> [Spread; TickCost::SPREADS] {
        std::array::from_fn(|i| match i {
            0 => self.wake_late,
            1 => self.work,
            s => self.stages[s - 2],
        })
    }

    /// The cost of spreads in field order (the inverse of [`TickCost::spreads`]).
    pub fn from_spreads(s: &[Spread; TickCost::SPREADS]) -> TickCost {
        TickCost { wake_late: s[0], work: s[1], stages: std::array::from_fn(|i| s[2 + i]) }
    }

    /// p50, p99, max of every spread, in the order of [`crate::COST_FIELDS`].
    pub fn values(&self) -> [f64; TickCost::VALUES] {
        let s = self.spreads();
        std::array::from_fn(|i| s[i / 3].values()[i % 3])
    }

    /// The cost of values in the order of [`crate::COST_FIELDS`] (the inverse of
    /// [`TickCost::values`]).
    pub fn from_values(v: &[f64; TickCost::VALUES]) -> TickCost {
        TickCost::from_spreads(&std::array::from_fn(|k| Spread {
            p50_us: v[3 * k],
            p99_us: v[3 * k + 1],
            max_us: v[3 * k + 2],
        }))
    }
}

/// Loop timing and logger health, 1 Hz (`/bench/health`).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Health {
    /// Seconds since the first sample.
    pub t: f64,
    /// Median loop period, µs.
    pub period_p50_us: f64,
    /// 99th percentile loop period, µs.
    pub period_p99_us: f64,
    /// Longest loop period, µs.
    pub period_max_us: f64,
    /// Ticks later than one period.
    pub overruns: u64,
    /// Samples not logged. The writer adds its own count of messages it had to drop
    /// (queue full) since the start of the run, so the file always tells.
    pub dropped: u64,
    /// Messages waiting in the logger queue.
    pub queue_depth: u64,
    /// What the ticks of this second cost (absent in recordings of older writers).
    pub cost: Option<TickCost>,
    /// Viewers connected to the live stream (`daq run|serve --live`) at the end of this
    /// second; `None` (field absent) when the live stream is off.
    pub live_clients: Option<u64>,
    /// Live-stream messages that did not reach a viewer since the run started (a slow
    /// or stalled viewer loses messages, the loop and the recording never do); `None`
    /// (field absent) when the live stream is off.
    pub live_dropped: Option<u64>,
}

/// A valve output changed on a booster board (`/bench/valve_edges`): when it really
/// happened, from the board's own time stamp aligned to the scan clock.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValveEdge {
    /// Edge time on the scan clock (seconds since the first sample).
    pub t: f64,
    /// The valve, an index into [`VALVES`].
    pub valve: u8,
    /// The output after the edge: 1 energised, 0 off.
    pub state: u8,
    /// The booster board that switched it.
    pub board: u8,
    /// The edge on the board's own clock [s] (unwrapped).
    pub t_board: f64,
    /// `seq` of the command that caused the edge (`None`: the board switched on its own,
    /// e.g. its watchdog).
    pub command_seq: Option<u64>,
    /// `t_sent` of that command [s].
    pub t_sent: Option<f64>,
}

/// Any message the writer accepts (what goes through its queue).
#[derive(Clone, Debug, PartialEq)]
pub enum Message {
    /// `/bench/sensors`.
    Sensors(Sensors),
    /// `/bench/command`.
    Command(Command),
    /// `/bench/controller`.
    Controller(Controller),
    /// `/bench/setpoint`.
    Setpoint(Setpoint),
    /// `/bench/events`.
    Event(Event),
    /// `/bench/health`.
    Health(Health),
    /// `/bench/valve_edges`.
    ValveEdge(ValveEdge),
}

impl Message {
    /// Index of the message's topic in [`crate::Topic::ALL`] (sensors = 0 … health = 5,
    /// valve edges = 6).
    #[inline]
    pub fn topic_index(&self) -> usize {
        match self {
            Message::Sensors(_) => 0,
            Message::Command(_) => 1,
            Message::Controller(_) => 2,
            Message::Setpoint(_) => 3,
            Message::Event(_) => 4,
            Message::Health(_) => 5,
            Message::ValveEdge(_) => 6,
        }
    }
}

impl Message {
    /// The message's `t`.
    pub fn t(&self) -> f64 {
        match self {
            Message::Sensors(m) => m.t,
            Message::Command(m) => m.t,
            Message::Controller(m) => m.t,
            Message::Setpoint(m) => m.t,
            Message::Event(m) => m.t,
            Message::Health(m) => m.t,
            Message::ValveEdge(m) => m.t,
        }
    }
}

macro_rules! into_message {
    ($($t:ident),*) => {$(
        impl From<$t> for Message {
            fn from(m: $t) -> Message {
                Message::$t(m)
            }
        }
    )*};
}
into_message!(Sensors, Command, Controller, Setpoint, Event, Health, ValveEdge);

/// Backend that produced the run (`run.backend`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// Virtual rig.
    Sim,
    /// Real bench.
    Hardware,
}

impl Backend {
    /// The metadata string.
    pub fn as_str(self) -> &'static str {
        match self {
            Backend::Sim => "sim",
            Backend::Hardware => "hardware",
        }
    }
    /// Parses the metadata string.
    pub fn parse(s: &str) -> Option<Backend> {
        match s {
            "sim" => Some(Backend::Sim),
            "hardware" => Some(Backend::Hardware),
            _ => None,
        }
    }
}

/// Software that wrote the recording (`run.software`).
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Software {
    /// Program name, e.g. `daq`.
    pub name: String,
    /// Its version.
    pub version: String,
    /// Git revision it was built from (empty when unknown).
    pub git: String,
}

/// The `run` metadata record.
///
/// MCAP metadata values are strings: `seed` is written in decimal (absent when
/// `None`), `software` as a JSON object `{"name":..,"version":..,"git":..}`, the rest
/// verbatim. Keys other than these are kept in `extra` (new fields may be added).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunMetadata {
    /// Who ran it.
    pub operator: String,
    /// Run start, RFC 3339 (`log_time` of every message = this instant + `t`).
    pub started_utc: String,
    /// Machine that ran it.
    pub host: String,
    /// Program that wrote the file.
    pub software: Software,
    /// `sim` or `hardware`.
    pub backend: Backend,
    /// Random seed (sim only).
    pub seed: Option<u64>,
    /// Experiment name.
    pub experiment: String,
    /// Rig name.
    pub rig: String,
    /// Further keys, as written.
    pub extra: BTreeMap<String, String>,
}

/// Name of the metadata record.
pub const METADATA_NAME: &str = "run";

/// Metadata keys every recording must have.
pub const METADATA_REQUIRED: [&str; 7] =
    ["operator", "started_utc", "host", "software", "backend", "experiment", "rig"];

impl RunMetadata {
    /// The string map written to the MCAP metadata record.
    pub fn to_map(&self) -> BTreeMap<String, String> {
        let mut m = self.extra.clone();
        m.insert("operator".into(), self.operator.clone());
        m.insert("started_utc".into(), self.started_utc.clone());
        m.insert("host".into(), self.host.clone());
        let sw = serde_json::json!({
            "name": self.software.name,
            "version": self.software.version,
            "git": self.software.git,
        });
        m.insert("software".into(), sw.to_string());
        m.insert("backend".into(), self.backend.as_str().into());
        if let Some(seed) = self.seed {
            m.insert("seed".into(), seed.to_string());
        }
        m.insert("experiment".into(), self.experiment.clone());
        m.insert("rig".into(), self.rig.clone());
        m
    }

    /// Reads the map back; `Err(detail)` names the missing or malformed key.
    pub fn from_map(map: &BTreeMap<String, String>) -> Result<RunMetadata, String> {
        let mut extra = map.clone();
        let mut take = |k: &str| -> Result<String, String> {
            extra.remove(k).ok_or_else(|| format!("metadata `run` has no key `{k}`"))
        };
        let operator = take("operator")?;
        let started_utc = take("started_utc")?;
        let host = take("host")?;
        let software_raw = take("software")?;
        let backend_raw = take("backend")?;
        let experiment = take("experiment")?;
        let rig = take("rig")?;
        let seed = match extra.remove("seed") {
            None => None,
            Some(s) if s.is_empty() => None,
            Some(s) => Some(
                s.trim()
                    .parse::<u64>()
                    .map_err(|_| format!("metadata `run` key `seed` = {s:?}: expected a non-negative integer"))?,
            ),
        };
        let backend = Backend::parse(&backend_raw).ok_or_else(|| {
            format!("metadata `run` key `backend` = {backend_raw:?}: expected \"sim\" or \"hardware\"")
        })?;
        if unix_ns_from_rfc3339(&started_utc).is_none() {
            return Err(format!("metadata `run` key `started_utc` = {started_utc:?}: expected an RFC 3339 time"));
        }
        let software = match serde_json::from_str::<Value>(&software_raw) {
            Ok(Value::Object(o)) => {
                let get = |k: &str| o.get(k).and_then(Value::as_str).unwrap_or("").to_string();
                Software { name: get("name"), version: get("version"), git: get("git") }
            }
            // A plain string ("daq 0.1.0") is accepted as the name.
            _ => Software { name: software_raw, ..Software::default() },
        };
        Ok(RunMetadata { operator, started_utc, host, software, backend, seed, experiment, rig, extra })
    }

    /// Run start as Unix time in ns (parsed from `started_utc`).
    pub fn started_unix_ns(&self) -> Option<u64> {
        unix_ns_from_rfc3339(&self.started_utc)
    }
}

/// A file attached to the recording (`rig.toml`, `experiment.toml`, `virtual-rig.toml`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Attachment {
    /// File name.
    pub name: String,
    /// Media type (`application/toml` for the TOML files).
    pub media_type: String,
    /// Content.
    pub data: Vec<u8>,
}

impl Attachment {
    /// A TOML attachment (`application/toml`).
    pub fn toml(name: impl Into<String>, text: impl Into<String>) -> Attachment {
        Attachment { name: name.into(), media_type: "application/toml".into(), data: text.into().into_bytes() }
    }
}

/// Formats Unix ns as RFC 3339 UTC with nanoseconds (`2024-05-01T12:00:00.123456789Z`).
pub fn rfc3339_from_unix_ns(ns: u64) -> String {
    let secs = (ns / 1_000_000_000) as i64;
    let frac = ns % 1_000_000_000;
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    let (y, m, d) = civil_from_days(days);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{frac:09}Z", sod / 3600, (sod / 60) % 60, sod % 60)
}

/// Parses RFC 3339 (`Z` or `±hh:mm` offset, optional fraction) into Unix ns; `None`
/// if malformed or before 1970.
pub fn unix_ns_from_rfc3339(s: &str) -> Option<u64> {
    let b = s.as_bytes();
    let num = |r: std::ops::Range<usize>| -> Option<i64> {
        let t = b.get(r)?;
        if t.iter().all(u8::is_ascii_digit) {
            std::str::from_utf8(t).ok()?.parse().ok()
        } else {
            None
        }
    };
    if b.len() < 20 || b[4] != b'-' || b[7] != b'-' || !matches!(b[10], b'T' | b't' | b' ') {
        return None;
    }
    if b[13] != b':' || b[16] != b':' {
        return None;
    }
    let (y, mo, d) = (num(0..4)?, num(5..7)?, num(8..10)?);
    let (h, mi, sec) = (num(11..13)?, num(14..16)?, num(17..19)?);
    if !(1..=12).contains(&mo) || !(1..=31).contains(&d) || h > 23 || mi > 59 || sec > 60 {
        return None;
    }
    let mut i = 19;
    let mut frac_ns: i64 = 0;
    if b.get(i) == Some(&b'.') {
        i += 1;
        let start = i;
        while b.get(i).is_some_and(u8::is_ascii_digit) {
            i += 1;
        }
        if i == start {
            return None;
        }
        let digits = &s[start..i.min(start + 9)];
        frac_ns = digits.parse::<i64>().ok()? * 10i64.pow(9 - digits.len() as u32);
    }
    let offset_s: i64 = match b.get(i) {
        Some(b'Z' | b'z') if i + 1 == b.len() => 0,
        Some(c @ (b'+' | b'-')) if i + 6 == b.len() && b[i + 3] == b':' => {
            let o = num(i + 1..i + 3)? * 3600 + num(i + 4..i + 6)? * 60;
            if *c == b'+' {
                o
            } else {
                -o
            }
        }
        _ => return None,
    };
    let days = days_from_civil(y, mo, d);
    let secs = days * 86_400 + h * 3600 + mi * 60 + sec - offset_s;
    if secs < 0 {
        return None;
    }
    Some(secs as u64 * 1_000_000_000 + frac_ns as u64)
}

// Howard Hinnant's civil-calendar algorithms.
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (if m <= 2 { y + 1 } else { y }, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_round_trip() {
        for ns in [0u64, 1_700_000_000_123_456_789, 951_782_400_000_000_000] {
            assert_eq!(unix_ns_from_rfc3339(&rfc3339_from_unix_ns(ns)), Some(ns));
        }
        assert_eq!(unix_ns_from_rfc3339("2024-01-02T03:04:05+01:00"), unix_ns_from_rfc3339("2024-01-02T02:04:05Z"));
        assert_eq!(rfc3339_from_unix_ns(1_704_164_645_500_000_000), "2024-01-02T03:04:05.500000000Z");
        assert!(unix_ns_from_rfc3339("yesterday").is_none());
    }

    #[test]
    fn pumps_text() {
        assert_eq!(Pumps(0b101).to_string(), "P1+P3");
        assert_eq!(Pumps::parse("P1+P3"), Some(Pumps(0b101)));
        assert_eq!(Pumps::parse(""), Some(Pumps(0)));
        assert_eq!(Pumps::parse("X"), None);
    }
}
