//! Topics, their JSON Schema documents and the field rules the reader checks.

use super::messages::{ChamberMode, VALVES};
use model::Channel;
use serde_json::{json, Map, Value};

/// The six topics of FORMAT.md, and the valve edges this project adds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// `/bench/sensors`, every sample.
    Sensors,
    /// `/bench/command`, every tick.
    Command,
    /// `/bench/controller`, every tick in closed loop.
    Controller,
    /// `/bench/setpoint`, every tick.
    Setpoint,
    /// `/bench/events`, when they happen.
    Events,
    /// `/bench/health`, 1 Hz.
    Health,
    /// `/bench/valve_edges`, when a booster board reports an output change.
    ValveEdges,
}

impl Topic {
    /// Number of topics.
    pub const COUNT: usize = 7;

    /// All topics, in FORMAT.md order, the added ones last.
    pub const ALL: [Topic; Topic::COUNT] = [
        Topic::Sensors,
        Topic::Command,
        Topic::Controller,
        Topic::Setpoint,
        Topic::Events,
        Topic::Health,
        Topic::ValveEdges,
    ];

    /// MCAP topic name.
    pub fn name(self) -> &'static str {
        match self {
            Topic::Sensors => "/bench/sensors",
            Topic::Command => "/bench/command",
            Topic::Controller => "/bench/controller",
            Topic::Setpoint => "/bench/setpoint",
            Topic::Events => "/bench/events",
            Topic::Health => "/bench/health",
            Topic::ValveEdges => "/bench/valve_edges",
        }
    }

    /// Schema name (`deha.Sensors`, ...).
    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::Sensors => "deha.Sensors",
            Topic::Command => "deha.Command",
            Topic::Controller => "deha.Controller",
            Topic::Setpoint => "deha.Setpoint",
            Topic::Events => "deha.Event",
            Topic::Health => "deha.Health",
            Topic::ValveEdges => "deha.ValveEdge",
        }
    }

    /// Last path component (`sensors`), used for export file names and column prefixes.
    pub fn short(self) -> &'static str {
        &self.name()[7..]
    }

    /// The topic with this MCAP name.
    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Whether messages carry `seq` (the per-tick topics).
    pub fn has_seq(self) -> bool {
        !matches!(self, Topic::Events | Topic::Health | Topic::ValveEdges)
    }

    pub(crate) fn index(self) -> usize {
        self as usize
    }
}

/// How a field's value is checked and stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FieldKind {
    /// Any finite number (stored as f64).
    Number,
    /// A non-negative integer (stored as f64, exact below 2^53; Int64 in DataFrames).
    Integer,
    /// 0 or 1 (valve states).
    Binary,
    /// A string; when the list is not empty, one of its values.
    Text(&'static [&'static str]),
}

/// One known field of a topic.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FieldSpec {
    pub name: &'static str,
    pub kind: FieldKind,
    pub required: bool,
}

const fn f(name: &'static str, kind: FieldKind, required: bool) -> FieldSpec {
    FieldSpec { name, kind, required }
}

use FieldKind::{Binary, Integer, Number, Text};

const MODES: &[&str] = &["run", "safe", "idle"];
const CHAMBER_MODES: &[&str] = &["F0", "FB", "FD", "B0", "BA", "BC", "stop"];

static COMMAND_FIELDS: [FieldSpec; 13] = [
    f("V_PA", Binary, true),
    f("V_RA", Binary, true),
    f("V_PB", Binary, true),
    f("V_RB", Binary, true),
    f("V_PC", Binary, true),
    f("V_RC", Binary, true),
    f("V_PD", Binary, true),
    f("V_RD", Binary, true),
    f("1V1", Binary, true),
    f("1V2", Binary, true),
    f("1V3", Binary, true),
    f("mode", Text(MODES), true),
    f("t_sent", Number, false),
];

static CONTROLLER_FIELDS: [FieldSpec; 7] = [
    f("x_ref", Number, true),
    f("e", Number, true),
    f("u1", Number, true),
    f("index", Integer, true),
    f("v_sel", Number, true),
    f("chamber_mode", Text(CHAMBER_MODES), true),
    f("pumps", Text(&[]), true),
];

static SETPOINT_FIELDS: [FieldSpec; 8] = [
    f("x_ref", Number, false),
    f("index", Integer, false),
    f("F_L_set", Number, false),
    f("p_AC_set", Number, false),
    f("p_BD_set", Number, false),
    f("q_set", Number, false),
    f("p_set", Number, false),
    f("valve_cmd", Binary, false),
];

static HEALTH_FIELDS: [FieldSpec; 6 + COST_FIELDS.len() + 2] = {
    let mut all = [f("period_p50_us", Number, true); 6 + COST_FIELDS.len() + 2];
    all[1] = f("period_p99_us", Number, true);
    all[2] = f("period_max_us", Number, true);
    all[3] = f("overruns", Integer, true);
    all[4] = f("dropped", Integer, true);
    all[5] = f("queue_depth", Integer, true);
    // Added with the live view (issue 16); the tick costs stay last.
    all[6] = f("live_clients", Integer, false);
    all[7] = f("live_dropped", Integer, false);
    let mut i = 0;
    while i < COST_FIELDS.len() {
        all[8 + i] = f(COST_FIELDS[i], Number, false);
        i += 1;
    }
    all
};

/// The tick-cost fields of `deha.Health` ([`crate::TickCost`]): wake-up lateness, the
/// tick's work, then each of [`crate::STAGES`]; p50, p99, max of each, in µs.
pub const COST_FIELDS: [&str; crate::TickCost::VALUES] = [
    "wake_late_p50_us",
    "wake_late_p99_us",
    "wake_late_max_us",
    "work_p50_us",
    "work_p99_us",
    "work_max_us",
    "read_p50_us",
    "read_p99_us",
    "read_max_us",
    "calibrate_p50_us",
    "calibrate_p99_us",
    "calibrate_max_us",
    "safety_p50_us",
    "safety_p99_us",
    "safety_max_us",
    "program_p50_us",
    "program_p99_us",
    "program_max_us",
    "controller_p50_us",
    "controller_p99_us",
    "controller_max_us",
    "actuate_p50_us",
    "actuate_p99_us",
    "actuate_max_us",
    "record_p50_us",
    "record_p99_us",
    "record_max_us",
];

static VALVE_EDGE_FIELDS: [FieldSpec; 6] = [
    f("valve", Text(&VALVES), true),
    f("state", Binary, true),
    f("board", Integer, true),
    f("t_board", Number, true),
    f("command_seq", Integer, false),
    f("t_sent", Number, false),
];

/// Known fields of a topic besides `seq` and `t` (sensor channels are free).
pub(crate) fn fields(topic: Topic) -> &'static [FieldSpec] {
    match topic {
        Topic::Sensors | Topic::Events => &[],
        Topic::Command => &COMMAND_FIELDS,
        Topic::Controller => &CONTROLLER_FIELDS,
        Topic::Setpoint => &SETPOINT_FIELDS,
        Topic::Health => &HEALTH_FIELDS,
        Topic::ValveEdges => &VALVE_EDGE_FIELDS,
    }
}

/// Kind of a field of a topic (unknown fields: `None`).
pub(crate) fn field_kind(topic: Topic, name: &str) -> Option<FieldKind> {
    fields(topic).iter().find(|s| s.name == name).map(|s| s.kind)
}

/// The schema description of a tick-cost field (`read_p99_us` → "99th percentile of
/// the read stage's compute time per tick over the second, us").
fn cost_description(name: &str) -> String {
    let (what, q) = name.trim_end_matches("_us").rsplit_once('_').unwrap_or((name, ""));
    let q = match q {
        "p50" => "median",
        "p99" => "99th percentile",
        _ => "maximum",
    };
    let what = match what {
        "wake_late" => "how late the loop woke after its deadline".to_string(),
        "work" => "the tick's own work (wake-up to hand-off, waiting excluded)".to_string(),
        stage => format!("the {stage} stage's compute time"),
    };
    format!("{q} of {what} per tick over the second, us")
}

/// Meaning and unit of the reserved sensor names (FORMAT.md).
pub fn sensor_description(name: &str) -> Option<&'static str> {
    Channel::from_name(name).map(Channel::description)
}

fn num(desc: &str) -> Value {
    json!({"type": "number", "description": desc})
}

fn int(desc: &str) -> Value {
    json!({"type": "integer", "minimum": 0, "description": desc})
}

/// The JSON Schema document of a topic; for sensors, one property per channel.
/// The JSON Schema document of `topic` as the recording's channel carries it (for
/// `/bench/sensors`, one property per channel of `channels`, in that order): what a
/// recording's schema record holds, and what the live stream advertises.
pub fn schema_document(topic: Topic, channels: &[String]) -> String {
    let mut props = Map::new();
    let mut required: Vec<&str> = Vec::new();
    if topic.has_seq() {
        props.insert("seq".into(), int("sample counter, 0 at the first sample, +1 per sample"));
        required.push("seq");
    }
    props.insert("t".into(), num("seconds since the first sample (sample clock)"));
    required.push("t");
    match topic {
        Topic::Sensors => {
            for c in channels {
                let d = sensor_description(c).unwrap_or("rig channel, SI units");
                props.insert(c.clone(), num(d));
            }
        }
        Topic::Command => {
            for v in VALVES {
                let d = if v.starts_with('1') {
                    "1 = energised = that pump's valve closed = pump to system"
                } else {
                    "1 = energised = open"
                };
                props.insert(v.into(), json!({"type": "integer", "enum": [0, 1], "description": d}));
                required.push(v);
            }
            props.insert("mode".into(), json!({"type": "string", "enum": MODES}));
            required.push("mode");
            props.insert(
                "t_sent".into(),
                num("when the command actually left for the boosters, s, same time base as t (a late tick sends late)"),
            );
        }
        Topic::Controller => {
            props.insert("x_ref".into(), num("position reference, m"));
            props.insert("e".into(), num("position error, m"));
            props.insert("u1".into(), num("requested velocity, m/s"));
            props.insert("index".into(), int("selected entry of the velocity set, 0-based"));
            props.insert("v_sel".into(), num("velocity of the selected entry, m/s"));
            let modes: Vec<&str> = ChamberMode::ALL.iter().map(|m| m.name()).collect();
            props.insert("chamber_mode".into(), json!({"type": "string", "enum": modes}));
            props.insert(
                "pumps".into(),
                json!({"type": "string", "description": "running pumps, e.g. \"P1+P3\", \"\" when stopped"}),
            );
            required.extend(["x_ref", "e", "u1", "index", "v_sel", "chamber_mode", "pumps"]);
        }
        Topic::Setpoint => {
            props.insert("x_ref".into(), num("position reference, m (position loop)"));
            props.insert("index".into(), int("velocity-set entry (open-loop velocity test)"));
            props.insert("F_L_set".into(), num("virtual load force, N"));
            props.insert("p_AC_set".into(), num("chamber A/C pressure set point, Pa (friction map)"));
            props.insert("p_BD_set".into(), num("chamber B/D pressure set point, Pa (friction map)"));
            props.insert("q_set".into(), num("flow set point, m^3/s (flow-coefficient bench)"));
            props.insert("p_set".into(), num("pressure set point, Pa (pump-leakage bench)"));
            props.insert(
                "valve_cmd".into(),
                json!({"type": "integer", "enum": [0, 1], "description": "valve command (valve-timing bench)"}),
            );
        }
        Topic::Events => {
            let kinds: Vec<&str> = super::messages::EventKind::ALL.iter().map(|k| k.as_str()).collect();
            props.insert("kind".into(), json!({"type": "string", "enum": kinds}));
            props.insert("name".into(), json!({"type": "string"}));
            props.insert("data".into(), json!({"type": "object"}));
            required.extend(["kind", "name", "data"]);
        }
        Topic::Health => {
            props.insert("period_p50_us".into(), num("median loop period, us"));
            props.insert("period_p99_us".into(), num("99th percentile loop period, us"));
            props.insert("period_max_us".into(), num("longest loop period, us"));
            props.insert("overruns".into(), int("ticks later than one period"));
            props.insert("dropped".into(), int("samples not logged since the run started (must be 0)"));
            props.insert("queue_depth".into(), int("messages waiting in the logger queue"));
            required.extend(["period_p50_us", "period_p99_us", "period_max_us", "overruns", "dropped", "queue_depth"]);
            props.insert("live_clients".into(), int("viewers connected to the live stream (absent when it is off)"));
            props.insert(
                "live_dropped".into(),
                int("live-stream messages that did not reach a viewer since the run started (absent when it is off)"),
            );
            for name in COST_FIELDS {
                props.insert(name.into(), num(&cost_description(name)));
            }
        }
        Topic::ValveEdges => {
            props.insert("valve".into(), json!({"type": "string", "enum": VALVES, "description": "the valve"}));
            props.insert(
                "state".into(),
                json!({"type": "integer", "enum": [0, 1], "description": "the output after the edge, 1 = energised"}),
            );
            props.insert("board".into(), int("booster board that switched the output"));
            props.insert("t_board".into(), num("the edge on the board's clock, s (unwrapped)"));
            props.insert(
                "command_seq".into(),
                int("seq of the command that caused the edge (absent: the board's own, e.g. its watchdog)"),
            );
            props.insert("t_sent".into(), num("t_sent of that command, s"));
            required.extend(["valve", "state", "board", "t_board"]);
        }
    }
    // serde_json's Map sorts keys; write properties in a readable, stable order instead.
    let mut out = String::new();
    out.push_str("{\"$schema\":\"https://json-schema.org/draft/2020-12/schema\",");
    out.push_str(&format!("\"title\":{},\"type\":\"object\",\"properties\":{{", json!(topic.schema_name())));
    let mut order: Vec<String> = Vec::new();
    if topic.has_seq() {
        order.push("seq".into());
    }
    order.push("t".into());
    match topic {
        Topic::Sensors => order.extend(channels.iter().cloned()),
        Topic::Command => {
            order.extend(VALVES.iter().map(|s| s.to_string()));
            order.push("mode".into());
            order.push("t_sent".into());
        }
        _ => order.extend(fields(topic).iter().map(|s| s.name.to_string())),
    }
    if topic == Topic::Events {
        order.extend(["kind", "name", "data"].map(String::from));
    }
    for (i, k) in order.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        out.push_str(&format!("{}:{}", json!(k), props[k]));
    }
    out.push_str(&format!("}},\"required\":{}}}", json!(required)));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_column_table_lists_every_chamber_mode_by_its_recording_name() {
        let names: Vec<&str> = ChamberMode::ALL.iter().map(|m| m.name()).collect();
        assert_eq!(CHAMBER_MODES, names.as_slice());
    }

    #[test]
    fn schema_documents_are_json_and_ordered() {
        for t in Topic::ALL {
            let doc = schema_document(t, &["p_A".into(), "x".into()]);
            let v: Value = serde_json::from_str(&doc).unwrap();
            assert_eq!(v["title"], t.schema_name());
            assert!(v["required"].as_array().unwrap().iter().any(|r| r == "t"));
        }
        let doc = schema_document(Topic::Sensors, &["x".into(), "p_A".into()]);
        let keys = crate::json::Parser::new(doc.as_bytes()).keys_at(&["properties"]).unwrap();
        assert_eq!(keys, vec!["seq", "t", "x", "p_A"]);
    }
}
