//! Experiment files (`experiments/*.toml`): what a run does on the bench.
//!
//! Kinds: `position` (closed-loop position, below), `velocity-open-loop`,
//! `friction-map`, `flow-coefficient`, `valve-timing`, `pump-leakage` (the
//! identification sequences; their keys are the fields of the structs
//! [`VelocityOpenLoopExperiment`] … [`PumpLeakageExperiment`], quantities as unit
//! strings, lists as TOML arrays; see `experiments/*.toml`). A position experiment:
//!
//! ```toml
//! kind = "position"
//! name = "position-noload"
//! duration = "70 s"
//! tank_pressure = "0 bar"          # optional; default the rig's
//! friction_sigma2 = "20000 N*s/m"  # optional; overrides σ2 both ways
//! [initial]
//! x = "50 mm"
//! [[reference]]                    # hold {duration} | step {to} | ramp {to, duration}
//! hold = { duration = "10 s" }     #   | sine {amplitude, frequency, duration}
//! [[load]]                         # same shapes, force values; optional (0 N)
//! step = { to = "7 kN" }
//! [controller]                     # optional overrides of the rig's [controller]
//! K_p = 1.2
//! ```
//!
//! Quantities are unit strings ([`crate::units`]) or bare SI numbers. Unknown keys are
//! errors; errors name the file, the line and the key.

use crate::rigfile::reader::{dotted, Source};
use crate::units::{self, Kind};
use model::experiment::{ClosedLoopConfig, Profile, Segment};
use model::rig::{ControllerParams, Edge, UnitDelays, Valve};
use model::solver::SolverOptions;
use model::Rig;
use std::path::{Path, PathBuf};
use toml_edit::{Item, TableLike, Value};

/// The experiment kinds FORMAT.md/DESIGN.md know of.
pub const KINDS: [&str; 6] =
    ["position", "velocity-open-loop", "friction-map", "flow-coefficient", "valve-timing", "pump-leakage"];

/// An error in an experiment file (`file:line: key k: message`).
pub type ExperimentError = crate::file_error::KeyError;

/// Controller overrides of an experiment (`[controller]`); `None` = the rig's.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ControllerOverrides {
    /// K_p [-].
    pub k_p: Option<f64>,
    /// K_i [1/s].
    pub k_i: Option<f64>,
    /// K_d [s].
    pub k_d: Option<f64>,
    /// K_v [1/s].
    pub k_v: Option<f64>,
    /// dT_min [s].
    pub dt_min: Option<f64>,
    /// LCU delay (t_dsl on an edge).
    pub lcu_delay: Option<UnitDelays>,
    /// Pump-valve delay (t_dsp on an edge).
    pub pump_delay: Option<UnitDelays>,
}

impl ControllerOverrides {
    /// The rig's parameters with these overrides applied.
    pub fn apply(&self, base: &ControllerParams) -> ControllerParams {
        let mut p = base.clone();
        if let Some(v) = self.k_p {
            p.k_p = v;
        }
        if let Some(v) = self.k_i {
            p.k_i = v;
        }
        if let Some(v) = self.k_d {
            p.k_d = v;
        }
        if let Some(v) = self.k_v {
            p.k_v = v;
        }
        if let Some(v) = self.dt_min {
            p.dt_min = Some(v);
        }
        if let Some(v) = self.lcu_delay {
            p.lcu_delay = v;
        }
        if let Some(v) = self.pump_delay {
            p.pump_delay = v;
        }
        p
    }
}

/// A closed-loop position experiment (`kind = "position"`).
#[derive(Debug, Clone, PartialEq)]
pub struct PositionExperiment {
    /// Duration [s].
    pub duration: f64,
    /// Position reference [m].
    pub reference: Profile,
    /// External load [N] (positive opposes forward motion).
    pub load: Profile,
    /// Reservoir pressure [Pa]; `None` = the rig's.
    pub tank_pressure: Option<f64>,
    /// Friction σ2 override, both directions [N·s/m].
    pub friction_sigma2: Option<f64>,
    /// Controller overrides.
    pub controller: ControllerOverrides,
}

impl PositionExperiment {
    /// The rig as this experiment runs it (friction override applied).
    pub fn rig(&self, rig: &Rig) -> Rig {
        let mut r = rig.clone();
        if let Some(s2) = self.friction_sigma2 {
            r.friction.positive.sigma2 = s2;
            r.friction.negative.sigma2 = s2;
        }
        r
    }

    /// The model's closed-loop configuration on `rig` (pass the result of [`Self::rig`]).
    pub fn config(&self, rig: &Rig) -> ClosedLoopConfig {
        ClosedLoopConfig {
            reference: self.reference.clone(),
            load: self.load.clone(),
            tank_pressure: self.tank_pressure,
            controller: self.controller.apply(&rig.controller),
            solver: SolverOptions::default(),
            duration: self.duration,
        }
    }
}

/// Open-loop velocity test (`kind = "velocity-open-loop"`): each velocity-set entry
/// held until steady, no load.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityOpenLoopExperiment {
    /// Velocity-set indices to hold, in order (`indices`; default every moving entry).
    pub indices: Option<Vec<usize>>,
    /// Longest hold of one entry [s] (`hold`, default 2 s).
    pub hold: f64,
    /// Travel window (x_low, x_high) [m] (`travel`, default 20–180 mm).
    pub travel: (f64, f64),
    /// Pause at rest after each hold [s] (`rest`, default 0.3 s).
    pub rest: f64,
    /// Reservoir pressure [Pa]; `None` = the rig's.
    pub tank_pressure: Option<f64>,
    /// Controller overrides (for the return moves between holds).
    pub controller: ControllerOverrides,
}

/// Friction map (`kind = "friction-map"`).
#[derive(Debug, Clone, PartialEq)]
pub struct FrictionMapExperiment {
    /// Pressure on A and C [Pa] (`p_AC`).
    pub p_ac: f64,
    /// Driving forces |F_h| [N] (`drive`), each used forward and backward.
    pub drive: Vec<f64>,
    /// Longest window [s] (`hold`, default 2 s).
    pub hold: f64,
    /// Travel window [m] (`travel`, default 20–180 mm).
    pub travel: (f64, f64),
    /// Force of the return moves [N] (`return_drive`, default 800 N).
    pub return_drive: f64,
    /// Supply restriction [m³/(s·Pa^0.5)] (`supply_k`, default 2e-7).
    pub supply_k: f64,
}

/// Valve flow coefficient (`kind = "flow-coefficient"`).
#[derive(Debug, Clone, PartialEq)]
pub struct FlowCoefficientExperiment {
    /// Valves under test (`valves`, names as in `deha.Command`).
    pub valves: Vec<Valve>,
    /// Directions (`directions`, `"12"`/`"21"`; default both): `true` = 1 → 2.
    pub directions: Vec<bool>,
    /// Bench flows [m³/s] (`flows`).
    pub flows: Vec<f64>,
    /// Length of each window [s] (`hold`, default 1 s).
    pub hold: f64,
    /// Valve open with no flow before each set-up [s] (`rest`, default 0.2 s).
    pub rest: f64,
}

/// Valve response times (`kind = "valve-timing"`).
#[derive(Debug, Clone, PartialEq)]
pub struct ValveTimingExperiment {
    /// Valves under test (`valves`).
    pub valves: Vec<Valve>,
    /// Bench flow [m³/s] (`flow`, default 14 L/min = 70 % of the LCU rating).
    pub flow: f64,
    /// Bypass relief setting [Pa] (`bypass_pressure`, default 40 bar).
    pub bypass_pressure: f64,
    /// Energise/de-energise pairs per valve (`cycles`, default 5).
    pub cycles: usize,
    /// Time energised [s] (`on_time`, default 0.2 s).
    pub on_time: f64,
    /// Time de-energised [s] (`off_time`, default 0.2 s).
    pub off_time: f64,
    /// Settling before the first edge [s] (`settle`, default 0.3 s).
    pub settle: f64,
}

/// Pump leakage (`kind = "pump-leakage"`).
#[derive(Debug, Clone, PartialEq)]
pub struct PumpLeakageExperiment {
    /// Pumps under test, 0-based (`pumps`, 1-based in the file; default all).
    pub pumps: Vec<usize>,
    /// Pressure settings [Pa] (`pressures`).
    pub pressures: Vec<f64>,
    /// Length of each window [s] (`hold`, default 1 s).
    pub hold: f64,
    /// Run-in before the first window of a pump [s] (`rest`, default 0.5 s).
    pub rest: f64,
}

/// What an experiment does.
#[derive(Debug, Clone, PartialEq)]
pub enum ExperimentKind {
    /// Closed-loop position.
    Position(PositionExperiment),
    /// Open-loop velocity test.
    VelocityOpenLoop(VelocityOpenLoopExperiment),
    /// Friction map.
    FrictionMap(FrictionMapExperiment),
    /// Valve flow coefficient.
    FlowCoefficient(FlowCoefficientExperiment),
    /// Valve response times.
    ValveTiming(ValveTimingExperiment),
    /// Pump leakage.
    PumpLeakage(PumpLeakageExperiment),
}

impl ExperimentKind {
    /// The `kind` string of the file.
    pub fn name(&self) -> &'static str {
        match self {
            ExperimentKind::Position(_) => "position",
            ExperimentKind::VelocityOpenLoop(_) => "velocity-open-loop",
            ExperimentKind::FrictionMap(_) => "friction-map",
            ExperimentKind::FlowCoefficient(_) => "flow-coefficient",
            ExperimentKind::ValveTiming(_) => "valve-timing",
            ExperimentKind::PumpLeakage(_) => "pump-leakage",
        }
    }
}

/// A parsed experiment file.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// `name`.
    pub name: String,
    /// The kind and its settings.
    pub kind: ExperimentKind,
    /// The file it was read from.
    pub path: PathBuf,
    /// The file's text verbatim (attached to recordings as `experiment.toml`).
    pub text: String,
}

impl Experiment {
    /// The position experiment, if it is one.
    pub fn position(&self) -> Option<&PositionExperiment> {
        match &self.kind {
            ExperimentKind::Position(p) => Some(p),
            _ => None,
        }
    }
}

/// Reads and parses an experiment file.
pub fn load(path: &Path) -> Result<Experiment, ExperimentError> {
    let text = std::fs::read_to_string(path).map_err(|e| ExperimentError {
        file: path.to_path_buf(),
        line: 0,
        key: String::new(),
        message: format!("cannot read the experiment file: {e}"),
    })?;
    parse(&text, path)
}

/// Parses an experiment file's text (`path` for messages).
pub fn parse(text: &str, path: &Path) -> Result<Experiment, ExperimentError> {
    let src = Src::new(path, text);
    let doc = toml_edit::Document::parse(text).map_err(|e| {
        let line = e.span().map(|s| src.line(s.start)).unwrap_or(0);
        src.err(line, "", format!("not valid TOML: {}", e.message()))
    })?;
    let root = doc.as_table();
    let kind = match root.get("kind") {
        None => return Err(src.err(0, "kind", format!("missing; expected one of: {}", KINDS.join(", ")))),
        Some(item) => src.string(root, item, "kind")?,
    };
    match kind.as_str() {
        "position" => {}
        k if KINDS.contains(&k) => {
            let name = src.string(root, src.require(root, "", "name", "a string")?, "name")?;
            let kind = src.sequence(root, k)?;
            return Ok(Experiment { name, kind, path: path.to_path_buf(), text: text.to_string() });
        }
        k => {
            return Err(src.err(
                src.key_line(root, "kind"),
                "kind",
                format!("unknown experiment kind {k:?}; expected one of: {}", KINDS.join(", ")),
            ))
        }
    }
    src.check_keys(
        root,
        "",
        &["kind", "name", "duration", "initial", "reference", "load", "tank_pressure", "friction_sigma2", "controller"],
    )?;
    let name = src.string(root, src.require(root, "", "name", "a string")?, "name")?;
    let duration = src
        .quantity(root, "", "duration", Kind::Time)?
        .ok_or_else(|| src.missing(root, "duration", "a time, e.g. \"70 s\""))?;
    if duration <= 0.0 {
        return Err(src.err(src.key_line(root, "duration"), "duration", "expected a positive time".into()));
    }
    let initial =
        src.table(root, "", "initial")?.ok_or_else(|| src.missing(root, "initial", "a table [initial] with x"))?;
    src.check_keys(initial, "initial", &["x"])?;
    let x0 = src
        .quantity(initial, "initial", "x", Kind::Length)?
        .ok_or_else(|| src.missing(initial, "initial.x", "a length, e.g. \"50 mm\""))?;
    let reference =
        Profile { initial: x0, segments: src.segments(root, "reference", Kind::Length)?.unwrap_or_default() };
    let load = Profile { initial: 0.0, segments: src.segments(root, "load", Kind::Force)?.unwrap_or_default() };
    let tank_pressure = src.quantity(root, "", "tank_pressure", Kind::Pressure)?;
    let friction_sigma2 = src.quantity(root, "", "friction_sigma2", Kind::Damping)?;
    let controller = match src.table(root, "", "controller")? {
        None => ControllerOverrides::default(),
        Some(c) => src.controller(c)?,
    };
    Ok(Experiment {
        name,
        kind: ExperimentKind::Position(PositionExperiment {
            duration,
            reference,
            load,
            tank_pressure,
            friction_sigma2,
            controller,
        }),
        path: path.to_path_buf(),
        text: text.to_string(),
    })
}

struct Src<'a> {
    path: &'a Path,
    text: &'a str,
    /// The rig-file reader's line index.
    lines: Source<'a>,
}

impl<'a> Src<'a> {
    fn new(path: &'a Path, text: &'a str) -> Src<'a> {
        Src { path, text, lines: Source::new(path, text) }
    }

    fn line(&self, offset: usize) -> usize {
        self.lines.line(offset)
    }

    fn err(&self, line: usize, key: &str, message: String) -> ExperimentError {
        ExperimentError { file: self.path.to_path_buf(), line, key: key.to_string(), message }
    }

    fn key_line(&self, t: &dyn TableLike, k: &str) -> usize {
        t.get_key_value(k).and_then(|(key, _)| key.span()).map(|s| self.line(s.start)).unwrap_or(0)
    }

    fn table_line(&self, t: &dyn TableLike) -> usize {
        t.iter().filter_map(|(k, _)| t.get_key_value(k)?.0.span()).map(|s| self.line(s.start)).min().unwrap_or(0)
    }

    fn missing(&self, t: &dyn TableLike, key: &str, expected: &str) -> ExperimentError {
        self.err(self.table_line(t), key, format!("missing; expected {expected}"))
    }

    fn require<'d>(
        &self,
        t: &'d dyn TableLike,
        parent: &str,
        k: &str,
        expected: &str,
    ) -> Result<&'d Item, ExperimentError> {
        t.get(k).ok_or_else(|| self.missing(t, &dotted(parent, k), expected))
    }

    fn raw(&self, v: &Value) -> String {
        v.span().and_then(|s| self.text.get(s)).map(|s| s.trim().to_string()).unwrap_or_else(|| v.to_string())
    }

    fn check_keys(&self, t: &dyn TableLike, parent: &str, allowed: &[&str]) -> Result<(), ExperimentError> {
        for (k, _) in t.iter() {
            if !allowed.contains(&k) {
                return Err(self.err(
                    self.key_line(t, k),
                    &dotted(parent, k),
                    format!("unknown key; expected one of: {}", allowed.join(", ")),
                ));
            }
        }
        Ok(())
    }

    fn string(&self, t: &dyn TableLike, item: &Item, key: &str) -> Result<String, ExperimentError> {
        match item.as_str() {
            Some(s) => Ok(s.to_string()),
            None => {
                Err(self.err(self.key_line(t, key.rsplit('.').next().unwrap_or(key)), key, "expected a string".into()))
            }
        }
    }

    fn table<'d>(
        &self,
        t: &'d dyn TableLike,
        parent: &str,
        k: &str,
    ) -> Result<Option<&'d dyn TableLike>, ExperimentError> {
        match t.get(k) {
            None => Ok(None),
            Some(item) => item
                .as_table_like()
                .map(Some)
                .ok_or_else(|| self.err(self.key_line(t, k), &dotted(parent, k), "expected a table".into())),
        }
    }

    /// A quantity: a unit string or a bare SI number.
    fn quantity(&self, t: &dyn TableLike, parent: &str, k: &str, kind: Kind) -> Result<Option<f64>, ExperimentError> {
        let Some(item) = t.get(k) else { return Ok(None) };
        let key = dotted(parent, k);
        let line = self.key_line(t, k);
        let bad = |got: String| {
            self.err(line, &key, format!("expected {} (e.g. {}), got {got}", kind.expectation(), kind.example()))
        };
        let v = match item.as_value() {
            Some(Value::Float(f)) => *f.value(),
            Some(Value::Integer(i)) => *i.value() as f64,
            Some(Value::String(s)) => {
                units::parse_as(s.value(), kind).map_err(|e| self.err(line, &key, e.to_string()))?
            }
            Some(v) => return Err(bad(self.raw(v))),
            None => return Err(bad("a table".into())),
        };
        if !v.is_finite() {
            return Err(bad(format!("{v}")));
        }
        Ok(Some(v))
    }

    fn need(&self, t: &dyn TableLike, parent: &str, k: &str, kind: Kind) -> Result<f64, ExperimentError> {
        self.quantity(t, parent, k, kind)?.ok_or_else(|| {
            self.missing(t, &dotted(parent, k), &format!("{} (e.g. {})", kind.expectation(), kind.example()))
        })
    }

    /// A list of quantities (`k = ["10 bar", "20 bar"]`); `None` when absent.
    fn quantities(&self, t: &dyn TableLike, k: &str, kind: Kind) -> Result<Option<Vec<f64>>, ExperimentError> {
        let Some(item) = t.get(k) else { return Ok(None) };
        let line = self.key_line(t, k);
        let expected = format!("a list of {} (e.g. [{}])", kind.expectation(), kind.example());
        let arr = item.as_array().ok_or_else(|| self.err(line, k, format!("expected {expected}")))?;
        let mut out = Vec::with_capacity(arr.len());
        for (i, v) in arr.iter().enumerate() {
            let key = format!("{k}[{i}]");
            let x = match v {
                Value::Float(f) => *f.value(),
                Value::Integer(n) => *n.value() as f64,
                Value::String(s) => {
                    units::parse_as(s.value(), kind).map_err(|e| self.err(line, &key, e.to_string()))?
                }
                other => return Err(self.err(line, &key, format!("expected {expected}, got {}", self.raw(other)))),
            };
            if !x.is_finite() {
                return Err(self.err(line, &key, format!("expected a finite value, got {x}")));
            }
            out.push(x);
        }
        if out.is_empty() {
            return Err(self.err(line, k, format!("expected {expected}, got an empty list")));
        }
        Ok(Some(out))
    }

    /// A list of strings; `None` when absent.
    fn strings(&self, t: &dyn TableLike, k: &str) -> Result<Option<Vec<(String, usize)>>, ExperimentError> {
        let Some(item) = t.get(k) else { return Ok(None) };
        let line = self.key_line(t, k);
        let arr = item.as_array().ok_or_else(|| self.err(line, k, "expected a list of strings".into()))?;
        let mut out = Vec::new();
        for (i, v) in arr.iter().enumerate() {
            let s = v.as_str().ok_or_else(|| self.err(line, &format!("{k}[{i}]"), "expected a string".into()))?;
            out.push((s.to_string(), i));
        }
        if out.is_empty() {
            return Err(self.err(line, k, "expected a non-empty list".into()));
        }
        Ok(Some(out))
    }

    /// A list of whole numbers within `lo..=hi`; `None` when absent.
    fn integers(&self, t: &dyn TableLike, k: &str, lo: i64, hi: i64) -> Result<Option<Vec<i64>>, ExperimentError> {
        let Some(item) = t.get(k) else { return Ok(None) };
        let line = self.key_line(t, k);
        let expected = format!("a list of whole numbers {lo}..{hi}");
        let arr = item.as_array().ok_or_else(|| self.err(line, k, format!("expected {expected}")))?;
        let mut out = Vec::new();
        for (i, v) in arr.iter().enumerate() {
            match v.as_integer() {
                Some(n) if (lo..=hi).contains(&n) => out.push(n),
                _ => {
                    return Err(self.err(
                        line,
                        &format!("{k}[{i}]"),
                        format!("expected {expected}, got {}", self.raw(v)),
                    ))
                }
            }
        }
        if out.is_empty() {
            return Err(self.err(line, k, format!("expected {expected}, got an empty list")));
        }
        Ok(Some(out))
    }

    /// A positive quantity with a default.
    fn positive_or(&self, t: &dyn TableLike, k: &str, kind: Kind, default: f64) -> Result<f64, ExperimentError> {
        let v = self.quantity(t, "", k, kind)?.unwrap_or(default);
        if v <= 0.0 {
            return Err(self.err(self.key_line(t, k), k, format!("expected a positive {}", kind.expectation())));
        }
        Ok(v)
    }

    /// `travel = [x_low, x_high]` with a default.
    fn travel(&self, t: &dyn TableLike) -> Result<(f64, f64), ExperimentError> {
        match self.quantities(t, "travel", Kind::Length)? {
            None => Ok((0.02, 0.18)),
            Some(v) if v.len() == 2 && v[0] < v[1] && v[0] >= 0.0 => Ok((v[0], v[1])),
            Some(_) => Err(self.err(
                self.key_line(t, "travel"),
                "travel",
                "expected two lengths [x_low, x_high] with 0 <= x_low < x_high, e.g. [\"20 mm\", \"180 mm\"]".into(),
            )),
        }
    }

    /// `valves = ["V_PA", ...]`.
    fn valves(&self, t: &dyn TableLike) -> Result<Vec<Valve>, ExperimentError> {
        let names: Vec<&str> = Valve::ALL.iter().map(|v| v.name()).collect();
        let list = self
            .strings(t, "valves")?
            .ok_or_else(|| self.missing(t, "valves", &format!("a list of valve names (of {})", names.join(", "))))?;
        list.iter()
            .map(|(n, i)| {
                Valve::from_name(n).ok_or_else(|| {
                    self.err(
                        self.key_line(t, "valves"),
                        &format!("valves[{i}]"),
                        format!("unknown valve {n:?}; expected one of {}", names.join(", ")),
                    )
                })
            })
            .collect()
    }

    /// The settings of the kinds other than `position`.
    fn sequence(&self, root: &dyn TableLike, kind: &str) -> Result<ExperimentKind, ExperimentError> {
        let keys: &[&str] = match kind {
            "velocity-open-loop" => {
                &["kind", "name", "indices", "hold", "travel", "rest", "tank_pressure", "controller"]
            }
            "friction-map" => &["kind", "name", "p_AC", "drive", "hold", "travel", "return_drive", "supply_k"],
            "flow-coefficient" => &["kind", "name", "valves", "directions", "flows", "hold", "rest"],
            "valve-timing" => {
                &["kind", "name", "valves", "flow", "bypass_pressure", "cycles", "on_time", "off_time", "settle"]
            }
            _ => &["kind", "name", "pumps", "pressures", "hold", "rest"],
        };
        self.check_keys(root, "", keys)?;
        Ok(match kind {
            "velocity-open-loop" => ExperimentKind::VelocityOpenLoop(VelocityOpenLoopExperiment {
                indices: self.integers(root, "indices", 0, 1000)?.map(|v| v.iter().map(|&i| i as usize).collect()),
                hold: self.positive_or(root, "hold", Kind::Time, 2.0)?,
                travel: self.travel(root)?,
                rest: self.positive_or(root, "rest", Kind::Time, 0.3)?,
                tank_pressure: self.quantity(root, "", "tank_pressure", Kind::Pressure)?,
                controller: match self.table(root, "", "controller")? {
                    None => ControllerOverrides::default(),
                    Some(c) => self.controller(c)?,
                },
            }),
            "friction-map" => {
                let drive = self.quantities(root, "drive", Kind::Force)?.ok_or_else(|| {
                    self.missing(root, "drive", "a list of driving forces, e.g. [\"150 N\", \"300 N\"]")
                })?;
                if let Some(i) = drive.iter().position(|&f| f <= 0.0) {
                    return Err(self.err(
                        self.key_line(root, "drive"),
                        &format!("drive[{i}]"),
                        "expected a positive force".into(),
                    ));
                }
                ExperimentKind::FrictionMap(FrictionMapExperiment {
                    p_ac: self.need(root, "", "p_AC", Kind::Pressure)?,
                    drive,
                    hold: self.positive_or(root, "hold", Kind::Time, 2.0)?,
                    travel: self.travel(root)?,
                    return_drive: self.positive_or(root, "return_drive", Kind::Force, 800.0)?,
                    supply_k: self.positive_or(root, "supply_k", Kind::OrificeCoefficient, 2e-7)?,
                })
            }
            "flow-coefficient" => {
                let directions = match self.strings(root, "directions")? {
                    None => vec![true, false],
                    Some(list) => list
                        .iter()
                        .map(|(d, i)| match d.as_str() {
                            "12" => Ok(true),
                            "21" => Ok(false),
                            _ => Err(self.err(
                                self.key_line(root, "directions"),
                                &format!("directions[{i}]"),
                                format!("expected \"12\" or \"21\", got {d:?}"),
                            )),
                        })
                        .collect::<Result<_, _>>()?,
                };
                let flows = self
                    .quantities(root, "flows", Kind::Flow)?
                    .ok_or_else(|| self.missing(root, "flows", "a list of flows, e.g. [\"5 L/min\", \"10 L/min\"]"))?;
                if let Some(i) = flows.iter().position(|&q| q <= 0.0) {
                    return Err(self.err(
                        self.key_line(root, "flows"),
                        &format!("flows[{i}]"),
                        "expected a positive flow".into(),
                    ));
                }
                ExperimentKind::FlowCoefficient(FlowCoefficientExperiment {
                    valves: self.valves(root)?,
                    directions,
                    flows,
                    hold: self.positive_or(root, "hold", Kind::Time, 1.0)?,
                    rest: self.positive_or(root, "rest", Kind::Time, 0.2)?,
                })
            }
            "valve-timing" => {
                let cycles = match self.quantity(root, "", "cycles", Kind::Dimensionless)? {
                    None => 5,
                    Some(n) if n >= 1.0 && n.fract() == 0.0 && n <= 1000.0 => n as usize,
                    Some(_) => {
                        return Err(self.err(
                            self.key_line(root, "cycles"),
                            "cycles",
                            "expected a whole number 1..1000".into(),
                        ))
                    }
                };
                ExperimentKind::ValveTiming(ValveTimingExperiment {
                    valves: self.valves(root)?,
                    flow: self.positive_or(root, "flow", Kind::Flow, 0.7 * 20.0 / 60_000.0)?,
                    bypass_pressure: self.positive_or(root, "bypass_pressure", Kind::Pressure, 40e5)?,
                    cycles,
                    on_time: self.positive_or(root, "on_time", Kind::Time, 0.2)?,
                    off_time: self.positive_or(root, "off_time", Kind::Time, 0.2)?,
                    settle: self.positive_or(root, "settle", Kind::Time, 0.3)?,
                })
            }
            _ => {
                let pressures = self.quantities(root, "pressures", Kind::Pressure)?.ok_or_else(|| {
                    self.missing(root, "pressures", "a list of pressure settings, e.g. [\"20 bar\", \"60 bar\"]")
                })?;
                ExperimentKind::PumpLeakage(PumpLeakageExperiment {
                    pumps: self
                        .integers(root, "pumps", 1, 3)?
                        .map(|v| v.iter().map(|&p| p as usize - 1).collect())
                        .unwrap_or_else(|| vec![0, 1, 2]),
                    pressures,
                    hold: self.positive_or(root, "hold", Kind::Time, 1.0)?,
                    rest: self.positive_or(root, "rest", Kind::Time, 0.5)?,
                })
            }
        })
    }

    fn segments(&self, root: &dyn TableLike, k: &str, value: Kind) -> Result<Option<Vec<Segment>>, ExperimentError> {
        let Some(item) = root.get(k) else { return Ok(None) };
        let Some(arr) = item.as_array_of_tables() else {
            return Err(self.err(self.key_line(root, k), k, "expected an array of tables [[...]]".into()));
        };
        let mut out = Vec::with_capacity(arr.len());
        for (i, t) in arr.iter().enumerate() {
            let parent = format!("{k}[{i}]");
            let shapes = ["hold", "step", "ramp", "sine"];
            self.check_keys(t, &parent, &shapes)?;
            let mut it = t.iter();
            let (Some((shape, _)), None) = (it.next(), it.next()) else {
                return Err(self.err(
                    self.table_line(t),
                    &parent,
                    "expected exactly one segment: hold = {duration}, step = {to}, ramp = {to, duration} or sine = {amplitude, frequency, duration}".into(),
                ));
            };
            let sp = format!("{parent}.{shape}");
            let s = self.table(t, &parent, shape)?.expect("present");
            let seg = match shape {
                "hold" => {
                    self.check_keys(s, &sp, &["duration"])?;
                    Segment::Hold { duration: self.need(s, &sp, "duration", Kind::Time)? }
                }
                "step" => {
                    self.check_keys(s, &sp, &["to"])?;
                    Segment::Step { to: self.need(s, &sp, "to", value)? }
                }
                "ramp" => {
                    self.check_keys(s, &sp, &["to", "duration"])?;
                    Segment::Ramp {
                        to: self.need(s, &sp, "to", value)?,
                        duration: self.need(s, &sp, "duration", Kind::Time)?,
                    }
                }
                _ => {
                    self.check_keys(s, &sp, &["amplitude", "frequency", "duration"])?;
                    Segment::Sine {
                        amplitude: self.need(s, &sp, "amplitude", value)?,
                        frequency: self.need(s, &sp, "frequency", Kind::RotationalSpeed)?,
                        duration: self.need(s, &sp, "duration", Kind::Time)?,
                    }
                }
            };
            if let Segment::Hold { duration } | Segment::Ramp { duration, .. } | Segment::Sine { duration, .. } = seg {
                if duration < 0.0 {
                    return Err(self.err(
                        self.key_line(s, "duration"),
                        &format!("{sp}.duration"),
                        "expected a non-negative time".into(),
                    ));
                }
            }
            out.push(seg);
        }
        Ok(Some(out))
    }

    fn edge(&self, t: &dyn TableLike, k: &str) -> Result<Edge, ExperimentError> {
        let key = format!("controller.{k}");
        match t.get(k) {
            None => Err(self.missing(t, &key, "\"opening\" or \"closing\"")),
            Some(item) => match item.as_str() {
                Some("opening") => Ok(Edge::Opening),
                Some("closing") => Ok(Edge::Closing),
                _ => Err(self.err(self.key_line(t, k), &key, "expected \"opening\" or \"closing\"".into())),
            },
        }
    }

    fn controller(&self, c: &dyn TableLike) -> Result<ControllerOverrides, ExperimentError> {
        let p = "controller";
        self.check_keys(c, p, &["K_p", "K_i", "K_d", "K_v", "dT_min", "t_dsl", "t_dsl_edge", "t_dsp", "t_dsp_edge"])?;
        let delay = |d: &str, e: &str| -> Result<Option<UnitDelays>, ExperimentError> {
            match self.quantity(c, p, d, Kind::Time)? {
                None if c.contains_key(e) => {
                    Err(self.err(self.key_line(c, e), &format!("{p}.{e}"), format!("given without {p}.{d}")))
                }
                None => Ok(None),
                Some(v) => Ok(Some(UnitDelays::on_edge(v, self.edge(c, e)?))),
            }
        };
        Ok(ControllerOverrides {
            k_p: self.quantity(c, p, "K_p", Kind::Dimensionless)?,
            k_i: self.quantity(c, p, "K_i", Kind::Rate)?,
            k_d: self.quantity(c, p, "K_d", Kind::Time)?,
            k_v: self.quantity(c, p, "K_v", Kind::Rate)?,
            dt_min: self.quantity(c, p, "dT_min", Kind::Time)?,
            lcu_delay: delay("t_dsl", "t_dsl_edge")?,
            pump_delay: delay("t_dsp", "t_dsp_edge")?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::experiment::loaded_friction;

    fn dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    fn rig() -> Rig {
        crate::rigfile::load(&dir().join("rigs/ufsc-deha.toml")).unwrap().rig
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
    }

    fn same_profile(a: &Profile, b: &Profile) {
        assert!(close(a.initial, b.initial), "{a:?} vs {b:?}");
        assert_eq!(a.segments.len(), b.segments.len(), "{a:?} vs {b:?}");
        for (x, y) in a.segments.iter().zip(&b.segments) {
            let ok = match (*x, *y) {
                (Segment::Hold { duration: d1 }, Segment::Hold { duration: d2 }) => close(d1, d2),
                (Segment::Step { to: t1 }, Segment::Step { to: t2 }) => close(t1, t2),
                (Segment::Ramp { to: t1, duration: d1 }, Segment::Ramp { to: t2, duration: d2 }) => {
                    close(t1, t2) && close(d1, d2)
                }
                (
                    Segment::Sine { amplitude: a1, frequency: f1, duration: d1 },
                    Segment::Sine { amplitude: a2, frequency: f2, duration: d2 },
                ) => close(a1, a2) && close(f1, f2) && close(d1, d2),
                _ => false,
            };
            assert!(ok, "{x:?} vs {y:?}");
        }
    }

    fn same_config(a: &ClosedLoopConfig, b: &ClosedLoopConfig) {
        same_profile(&a.reference, &b.reference);
        same_profile(&a.load, &b.load);
        assert_eq!(a.tank_pressure, b.tank_pressure);
        assert_eq!(a.controller, b.controller);
        assert_eq!(a.solver, b.solver);
        assert!(close(a.duration, b.duration));
    }

    #[test]
    fn position_noload_file_is_the_models_reference() {
        let e = load(&dir().join("experiments/position-noload.toml")).unwrap();
        assert_eq!(e.name, "position-noload");
        let p = e.position().unwrap();
        let base = rig();
        let r = p.rig(&base);
        assert_eq!(r, base);
        same_config(&p.config(&r), &ClosedLoopConfig::reference_noload(&base));
    }

    #[test]
    fn position_load_file_is_the_models_reference() {
        let e = load(&dir().join("experiments/position-load.toml")).unwrap();
        assert_eq!(e.name, "position-load");
        let p = e.position().unwrap();
        let r = p.rig(&rig());
        let want_rig = loaded_friction(&rig());
        assert_eq!(r, want_rig);
        same_config(&p.config(&r), &ClosedLoopConfig::reference_load(&want_rig));
    }

    #[test]
    fn unknown_key_names_file_line_and_key() {
        let text =
            "kind = \"position\"\nname = \"x\"\nduration = \"1 s\"\n[initial]\nx = \"10 mm\"\n[controller]\nK_q = 1\n";
        let e = parse(text, Path::new("e.toml")).unwrap_err();
        assert_eq!((e.line, e.key.as_str()), (7, "controller.K_q"), "{e}");
        assert!(e.to_string().starts_with("e.toml:7: key controller.K_q: unknown key"), "{e}");
    }

    #[test]
    fn identification_kinds_parse_with_defaults_and_name_bad_keys() {
        let e = parse("kind = \"friction-map\"\nname = \"f\"\n", Path::new("f.toml")).unwrap_err();
        assert!(e.to_string().starts_with("f.toml:1: key drive: missing"), "{e}");
        let ok = parse(
            "kind = \"pump-leakage\"\nname = \"p\"\npumps = [2]\npressures = [\"10 bar\", 2e6]\n",
            Path::new("p.toml"),
        )
        .unwrap();
        let ExperimentKind::PumpLeakage(p) = ok.kind else { panic!("kind") };
        assert_eq!(p.pumps, vec![1], "1-based in the file");
        assert_eq!(p.pressures, vec![10e5, 2e6]);
        assert_eq!((p.hold, p.rest), (1.0, 0.5));
        let e = parse("kind = \"pump-leakage\"\nname = \"p\"\npumps = [4]\npressures = [1]\n", Path::new("p.toml"))
            .unwrap_err();
        assert!(e.to_string().starts_with("p.toml:3: key pumps[0]: expected a list of whole numbers 1..3"), "{e}");
        let e = parse(
            "kind = \"flow-coefficient\"\nname = \"q\"\nvalves = [\"V_PA\"]\nflows = [\"1 bar\"]\n",
            Path::new("q.toml"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("q.toml:4: key flows[0]"), "{e}");
        let e =
            parse("kind = \"valve-timing\"\nname = \"v\"\nvalves = [\"V_PA\"]\ncycles = 2.5\n", Path::new("v.toml"))
                .unwrap_err();
        assert!(e.to_string().contains("v.toml:4: key cycles"), "{e}");
    }

    #[test]
    fn delays_on_edges_and_units() {
        let text = "kind = \"position\"\nname = \"x\"\nduration = \"1 s\"\n[initial]\nx = \"10 mm\"\n[[reference]]\nsine = { amplitude = \"2 mm\", frequency = \"0.5 Hz\", duration = \"1 s\" }\n[controller]\nt_dsl = \"3 ms\"\nt_dsl_edge = \"closing\"\n";
        let e = parse(text, Path::new("e.toml")).unwrap();
        let p = e.position().unwrap();
        assert_eq!(p.controller.lcu_delay, Some(UnitDelays::on_edge(0.003, Edge::Closing)));
        assert!(matches!(p.reference.segments[0], Segment::Sine { frequency, .. } if close(frequency, 0.5)));
        let bad = text.replace("\"0.5 Hz\"", "\"0.5 bar\"");
        let e = parse(&bad, Path::new("e.toml")).unwrap_err();
        assert_eq!(e.key, "reference[0].sine.frequency", "{e}");
    }
}
