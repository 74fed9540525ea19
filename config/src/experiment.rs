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
//! Every identification kind takes `tare = "1 s"` (the default; `"0 s"` = none): the
//! tare phase the sequence starts with, over which `identify` measures the zero
//! offsets of the transmitters at rest ([`DEFAULT_TARE`]).
//!
//! Quantities are unit strings ([`crate::units`]) or bare SI numbers. Unknown keys are
//! errors; errors name the file, the line and the key.

use crate::reader::{read_file, Rule, Section, Source};
use crate::units::Kind;
use crate::FileError;
use model::experiment::{ClosedLoopConfig, Profile, Segment};
use model::rig::{ControllerParams, Edge, UnitDelays, Valve};
use model::solver::SolverOptions;
use model::Rig;
use std::path::{Path, PathBuf};

/// The experiment kinds FORMAT.md/DESIGN.md know of.
pub const KINDS: [&str; 6] =
    ["position", "velocity-open-loop", "friction-map", "flow-coefficient", "valve-timing", "pump-leakage"];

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
    /// How the two sources are set for a driving force (`p_AC` or `back_pressure`).
    pub supply: FrictionSupply,
    /// How the driving forces are chosen.
    pub forces: DriveForces,
    /// Longest window [s] (`hold`, default 2 s).
    pub hold: f64,
    /// Travel window [m] (`travel`, default 20–180 mm).
    pub travel: (f64, f64),
    /// Force of the return moves [N] (`return_drive`, default 800 N).
    pub return_drive: f64,
    /// Supply restriction [m³/(s·Pa^0.5)] (`supply_k`, default 2e-7).
    pub supply_k: f64,
    /// Tare phase before the sequence [s] (`tare`, [`DEFAULT_TARE`]; 0 = none).
    pub tare: f64,
    /// Pressure of the span phase after the tare [Pa] (`span_pressure`, default 0 =
    /// none): both sources pressurised, the rod at rest, so that each chamber pair on
    /// one source (A and C, B and D) reads one pressure and `identify` can match the
    /// pair's transmitter gains.
    pub span_pressure: f64,
    /// Presliding sweep at the end of the map (`presliding`, default none).
    pub presliding: Option<Presliding>,
}

/// The presliding phase of a friction map: the rod at rest, the hydraulic force swept
/// in a sine well below the breakaway, so that the bristles (LuGre σ0, σ1) spring and
/// damp without sliding and `identify friction --dynamic` can see their damping σ1,
/// which the slow breakaway ramps do not excite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Presliding {
    /// Length of the sweep [s] (`presliding`).
    pub duration: f64,
    /// Force amplitude as a fraction of the smaller breakaway force found
    /// (`presliding_force`, default 0.2; the sweep needs the breakaway search).
    pub force: f64,
    /// Lowest and highest frequency of the logarithmic sweep [Hz]
    /// (`presliding_band`, default 10–120 Hz: across the bristle resonance
    /// √(σ0/M)/2π of benches from σ0 = 1e6 N/m with 27 kg (30 Hz) to 1.5e7 N/m,
    /// where σ1 shows in the resonance's height and is told from the transducers'
    /// lags).
    pub band: (f64, f64),
}

/// Longest presliding sweep [s]: seconds give thousands of samples a parameter; a
/// longer value is a unit slip.
pub const MAX_PRESLIDING: f64 = 60.0;

/// How a friction map's two pressure sources (A and C, B and D) give a driving force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrictionSupply {
    /// MODEL.md §7's map: A and C at this constant pressure [Pa] (`p_AC`), B and D set
    /// for the force. The forward force cannot exceed `p_AC·(A_A + A_C)`, and the
    /// chambers sit near `p_AC` however small the force: a transmitter's gain error
    /// then weighs `p_AC`, not the force.
    ConstantAc(f64),
    /// The chambers the rod pushes oil out of at a constant back pressure `back` [Pa]
    /// (`back_pressure`), the other pair set for the force, up to `max` [Pa]
    /// (`max_pressure`, default 50 bar). The chamber pressures stay as low as the force
    /// allows (gain errors weigh little), and the force is not capped by `p_AC`.
    BackPressure {
        /// Pressure of the source on the outflow side [Pa].
        back: f64,
        /// Highest pressure of the source on the driving side [Pa].
        max: f64,
    },
}

impl FrictionSupply {
    /// Source pressures (p_AC, p_BD) [Pa] for a hydraulic force `f` [N] (positive
    /// forward), with `area_ac = A_A + A_C` and `area_bd = A_B + A_D` [m²].
    pub fn pressures(&self, f: f64, area_ac: f64, area_bd: f64) -> (f64, f64) {
        match *self {
            FrictionSupply::ConstantAc(p) => (p, (p * area_ac - f) / area_bd),
            FrictionSupply::BackPressure { back, .. } if f >= 0.0 => ((f + back * area_bd) / area_ac, back),
            FrictionSupply::BackPressure { back, .. } => (back, (back * area_ac - f) / area_bd),
        }
    }

    /// Largest force magnitude [N] the sources give in both directions.
    pub fn max_force(&self, area_ac: f64, area_bd: f64) -> f64 {
        match *self {
            FrictionSupply::ConstantAc(p) => p * area_ac,
            FrictionSupply::BackPressure { back, max } => {
                (max * area_ac - back * area_bd).min(max * area_bd - back * area_ac).max(0.0)
            }
        }
    }
}

/// The driving forces of a friction map: a fixed list, or placed above the
/// breakaway force a search finds in each direction.
#[derive(Debug, Clone, PartialEq)]
pub enum DriveForces {
    /// Driving forces |F_h| [N] (`drive`), each used forward and backward.
    Fixed(Vec<f64>),
    /// Breakaway search, then forces relative to the breakaway force found.
    Breakaway(BreakawaySearch),
}

/// The breakaway search of a friction map and the windows placed above it.
#[derive(Debug, Clone, PartialEq)]
pub struct BreakawaySearch {
    /// Rate of the force ramp [N/s] (`breakaway_ramp`).
    pub ramp: f64,
    /// Force the ramp starts from [N] (`breakaway_from`, default 0 N).
    pub from: f64,
    /// Displacement from the position at the start of the ramp that counts as
    /// breakaway [m] (`breakaway_motion`, default 1 mm; the program raises it to six
    /// times the position noise it measures before the ramp).
    pub motion: f64,
    /// The map stops adding windows in a direction once a window's velocity reaches
    /// this [m/s] (`max_velocity`, default 0.13 m/s).
    pub max_velocity: f64,
    /// Largest driving force [N] (`max_drive`; default: what the sources can give,
    /// [`FrictionSupply::max_force`]).
    pub max_drive: Option<f64>,
}

impl BreakawaySearch {
    /// Window forces above the breakaway force F_b, as F_b·(1 + e): dense in the
    /// Stribeck region, then geometric (×[`Self::GROWTH`] on the excess) into the Coulomb
    /// and viscous range.
    pub const EXCESS: [f64; 11] = [0.005, 0.01, 0.02, 0.035, 0.06, 0.1, 0.16, 0.25, 0.4, 0.65, 1.0];
    /// Growth of the excess past [`Self::EXCESS`]. F_C is the sliding line extrapolated
    /// to v = 0, so its precision comes from the windows well past the Stribeck region:
    /// ×1.25 gives twice the windows of ×1.5 there (on truth A the map's F_C scattered
    /// by up to 0.9 % with ×1.5, within 0.6 % with ×1.25).
    pub const GROWTH: f64 = 1.25;

    /// Relative excess e of window `k` (0-based) over the breakaway force.
    pub fn excess(k: usize) -> f64 {
        match Self::EXCESS.get(k) {
            Some(&e) => e,
            None => Self::EXCESS[Self::EXCESS.len() - 1] * Self::GROWTH.powi((k + 1 - Self::EXCESS.len()) as i32),
        }
    }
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
    /// Tare phase before the sequence [s] (`tare`, [`DEFAULT_TARE`]; 0 = none).
    pub tare: f64,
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
    /// Tare phase before the sequence [s] (`tare`, [`DEFAULT_TARE`]; 0 = none).
    pub tare: f64,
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
    /// Tare phase before the sequence [s] (`tare`, [`DEFAULT_TARE`]; 0 = none).
    pub tare: f64,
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
pub fn load(path: &Path) -> Result<Experiment, FileError> {
    parse(&read_file(path, "experiment file")?, path)
}

/// The top-level keys of an experiment of kind `kind` (one of [`KINDS`]).
fn keys_of(kind: &str) -> &'static [&'static str] {
    match kind {
        "position" => &[
            "kind",
            "name",
            "duration",
            "initial",
            "reference",
            "load",
            "tank_pressure",
            "friction_sigma2",
            "controller",
        ],
        "velocity-open-loop" => &["kind", "name", "indices", "hold", "travel", "rest", "tank_pressure", "controller"],
        "friction-map" => &[
            "kind",
            "name",
            "p_AC",
            "back_pressure",
            "max_pressure",
            "drive",
            "breakaway_ramp",
            "breakaway_from",
            "breakaway_motion",
            "max_velocity",
            "max_drive",
            "hold",
            "travel",
            "return_drive",
            "supply_k",
            "tare",
            "span_pressure",
            "presliding",
            "presliding_force",
            "presliding_band",
        ],
        "flow-coefficient" => &["kind", "name", "valves", "directions", "flows", "hold", "rest", "tare"],
        "valve-timing" => {
            &["kind", "name", "valves", "flow", "bypass_pressure", "cycles", "on_time", "off_time", "settle", "tare"]
        }
        _ => &["kind", "name", "pumps", "pressures", "hold", "rest", "tare"],
    }
}

/// The keys of `[controller]`.
const CONTROLLER_KEYS: [&str; 9] = ["K_p", "K_i", "K_d", "K_v", "dT_min", "t_dsl", "t_dsl_edge", "t_dsp", "t_dsp_edge"];

/// The shapes of a profile segment (`[[reference]]`, `[[load]]`).
const SHAPES: [&str; 4] = ["hold", "step", "ramp", "sine"];

/// Parses an experiment file's text (`path` for messages).
pub fn parse(text: &str, path: &Path) -> Result<Experiment, FileError> {
    let src = Source::new(path, text);
    let doc = src.document()?;
    let mut every: Vec<&str> = KINDS.iter().flat_map(|k| keys_of(k).iter().copied()).collect();
    every.sort_unstable();
    every.dedup();
    let root = Section::root(&src, doc.as_table(), &every)?;
    let kinds: Vec<(&str, &str)> = KINDS.iter().map(|k| (*k, *k)).collect();
    let kind = root
        .name_opt("kind", "experiment kind", &kinds)?
        .ok_or_else(|| root.missing("kind", format!("one of: {}", KINDS.join(", "))))?;
    root.check_keys(keys_of(kind))?;
    let name = root.string_opt("name", "a string")?.ok_or_else(|| root.missing("name", "a string"))?;
    let kind = if kind == "position" { ExperimentKind::Position(position(&root)?) } else { sequence(&root, kind)? };
    Ok(Experiment { name, kind, path: path.to_path_buf(), text: text.to_string() })
}

/// The settings of a `position` experiment.
fn position(root: &Section<'_>) -> Result<PositionExperiment, FileError> {
    let duration = root.quantity("duration", Kind::Time, Rule::Positive)?;
    let x0 = root.section("initial", &["x"])?.quantity("x", Kind::Length, Rule::Any)?;
    Ok(PositionExperiment {
        duration,
        reference: Profile { initial: x0, segments: segments(root, "reference", Kind::Length)? },
        load: Profile { initial: 0.0, segments: segments(root, "load", Kind::Force)? },
        tank_pressure: root.quantity_opt("tank_pressure", Kind::Pressure, Rule::Any)?,
        friction_sigma2: root.quantity_opt("friction_sigma2", Kind::Damping, Rule::Any)?,
        controller: controller(root)?,
    })
}

/// The optional `[controller]` overrides.
fn controller(root: &Section<'_>) -> Result<ControllerOverrides, FileError> {
    let Some(c) = root.section_opt("controller", &CONTROLLER_KEYS)? else { return Ok(ControllerOverrides::default()) };
    let edges = [("opening", Edge::Opening), ("closing", Edge::Closing)];
    let delay = |d: &str, e: &str| -> Result<Option<UnitDelays>, FileError> {
        match c.quantity_opt(d, Kind::Time, Rule::Any)? {
            None if c.has(e) => {
                Err(c.non_physical(e, format!("an edge only together with {} (the delay it applies to)", c.key(d))))
            }
            None => Ok(None),
            Some(v) => Ok(Some(UnitDelays::on_edge(v, c.choice(e, &edges)?))),
        }
    };
    let q = |k: &str, kind: Kind| c.quantity_opt(k, kind, Rule::Any);
    Ok(ControllerOverrides {
        k_p: q("K_p", Kind::Dimensionless)?,
        k_i: q("K_i", Kind::Rate)?,
        k_d: q("K_d", Kind::Time)?,
        k_v: q("K_v", Kind::Rate)?,
        dt_min: q("dT_min", Kind::Time)?,
        lcu_delay: delay("t_dsl", "t_dsl_edge")?,
        pump_delay: delay("t_dsp", "t_dsp_edge")?,
    })
}

/// The segments of a profile `[[k]]` (absent: none); `value` is the kind of the
/// profile's values (`to`, `amplitude`).
fn segments(root: &Section<'_>, k: &str, value: Kind) -> Result<Vec<Segment>, FileError> {
    root.entries(k, &SHAPES)?
        .iter()
        .map(|e| {
            let shape = e.only_key(
                "exactly one segment: hold = {duration}, step = {to}, ramp = {to, duration} or sine = {amplitude, frequency, duration}",
            )?;
            let duration = |s: &Section<'_>| s.quantity("duration", Kind::Time, Rule::NonNegative);
            Ok(match shape {
                "hold" => Segment::Hold { duration: duration(&e.section(shape, &["duration"])?)? },
                "step" => Segment::Step { to: e.section(shape, &["to"])?.quantity("to", value, Rule::Any)? },
                "ramp" => {
                    let s = e.section(shape, &["to", "duration"])?;
                    Segment::Ramp { to: s.quantity("to", value, Rule::Any)?, duration: duration(&s)? }
                }
                _ => {
                    let s = e.section(shape, &["amplitude", "frequency", "duration"])?;
                    Segment::Sine {
                        amplitude: s.quantity("amplitude", value, Rule::Any)?,
                        frequency: s.quantity("frequency", Kind::RotationalSpeed, Rule::Any)?,
                        duration: duration(&s)?,
                    }
                }
            })
        })
        .collect()
}

/// An optional positive quantity with a default.
fn positive_or(root: &Section<'_>, k: &str, kind: Kind, default: f64) -> Result<f64, FileError> {
    Ok(root.quantity_opt(k, kind, Rule::Positive)?.unwrap_or(default))
}

/// `travel = [x_low, x_high]` with a default.
fn travel(root: &Section<'_>) -> Result<(f64, f64), FileError> {
    match root.quantities_opt("travel", Kind::Length, Rule::Any)? {
        None => Ok((0.02, 0.18)),
        Some(v) if v.len() == 2 && v[0] < v[1] && v[0] >= 0.0 => Ok((v[0], v[1])),
        Some(_) => Err(root.non_physical(
            "travel",
            "two lengths [x_low, x_high] with 0 <= x_low < x_high, e.g. [\"20 mm\", \"180 mm\"]",
        )),
    }
}

/// Default length of the tare phase [s].
pub const DEFAULT_TARE: f64 = 1.0;

/// Shortest tare phase that is not "none" [s]: identification measures a
/// transmitter's zero on the steady part of the phase, and needs a few hundred
/// samples of it for a standard error well below the noise.
pub const MIN_TARE: f64 = 0.2;

/// Longest tare phase [s]: a zero needs seconds, not minutes; a longer value is a
/// unit slip (`"1 min"` for `"1 s"`).
pub const MAX_TARE: f64 = 60.0;

/// Which of two alternative keys a file gives, `true` for `first`: an error naming
/// `second` when both are there (`both` says why), or naming `missing.0` when neither
/// is (`missing.1` says what is expected).
fn either(root: &Section<'_>, first: &str, second: &str, both: &str, missing: (&str, &str)) -> Result<bool, FileError> {
    match (root.has(first), root.has(second)) {
        (true, true) => Err(root.non_physical(second, both)),
        (true, false) => Ok(true),
        (false, true) => Ok(false),
        (false, false) => Err(root.missing(missing.0, missing.1)),
    }
}

/// A friction map's driving forces: a fixed `drive` list, or a breakaway search.
fn drive_forces(root: &Section<'_>) -> Result<DriveForces, FileError> {
    let search = ["breakaway_ramp", "breakaway_from", "breakaway_motion", "max_velocity", "max_drive"];
    let fixed = either(
        root,
        "drive",
        "breakaway_ramp",
        "either drive (fixed forces) or breakaway_ramp (search the breakaway force), not both",
        (
            "breakaway_ramp",
            "a force rate to search the breakaway force, e.g. \"100 N/s\" (or drive = a list of driving forces, e.g. [\"150 N\", \"300 N\"])",
        ),
    )?;
    if fixed {
        if let Some(k) = search.iter().find(|k| root.has(k)) {
            return Err(root.non_physical(k, "only with breakaway_ramp (a drive list fixes the forces)"));
        }
        return Ok(DriveForces::Fixed(root.quantities_opt("drive", Kind::Force, Rule::Positive)?.unwrap_or_default()));
    }
    Ok(DriveForces::Breakaway(BreakawaySearch {
        ramp: root.quantity("breakaway_ramp", Kind::ForceRate, Rule::Positive)?,
        from: root.quantity_opt("breakaway_from", Kind::Force, Rule::NonNegative)?.unwrap_or(0.0),
        motion: positive_or(root, "breakaway_motion", Kind::Length, 1e-3)?,
        max_velocity: positive_or(root, "max_velocity", Kind::Velocity, 0.13)?,
        max_drive: root.quantity_opt("max_drive", Kind::Force, Rule::Positive)?,
    }))
}

/// A friction map's sources: `p_AC`, or `back_pressure` (with `max_pressure`).
fn friction_supply(root: &Section<'_>) -> Result<FrictionSupply, FileError> {
    let constant = either(
        root,
        "p_AC",
        "back_pressure",
        "either p_AC (A and C at a constant pressure) or back_pressure (the outflow side at a constant pressure), not both",
        (
            "p_AC",
            "the pressure on A and C, e.g. \"20 bar\" (or back_pressure = the outflow side's pressure, e.g. \"5 bar\")",
        ),
    )?;
    if constant {
        if root.has("max_pressure") {
            return Err(root.non_physical("max_pressure", "only with back_pressure"));
        }
        return Ok(FrictionSupply::ConstantAc(root.quantity("p_AC", Kind::Pressure, Rule::Any)?));
    }
    let back = root.quantity("back_pressure", Kind::Pressure, Rule::NonNegative)?;
    let max = positive_or(root, "max_pressure", Kind::Pressure, 50e5)?;
    if max <= back {
        return Err(root.non_physical("max_pressure", "must be above back_pressure"));
    }
    Ok(FrictionSupply::BackPressure { back, max })
}

/// `tare = "1 s"`: the tare phase every identification sequence starts with — the
/// bench at zero flow and zero load, valves venting the transmitters to tank, the rod
/// at rest — over which `identify` measures the zero offsets of the channels at rest.
/// `"0 s"` runs without one; otherwise [`MIN_TARE`]..=[`MAX_TARE`].
fn tare(root: &Section<'_>) -> Result<f64, FileError> {
    match root.quantity_opt("tare", Kind::Time, Rule::NonNegative)? {
        None => Ok(DEFAULT_TARE),
        Some(t) if t == 0.0 || (MIN_TARE..=MAX_TARE).contains(&t) => Ok(t),
        Some(_) => Err(root.non_physical(
            "tare",
            format!("\"0 s\" (no tare phase) or a time from {MIN_TARE} s to {MAX_TARE} s, e.g. \"1 s\""),
        )),
    }
}

/// `presliding = "4 s"` with `presliding_force` and `presliding_band` ([`Presliding`]);
/// `"0 s"` or absent: none (the other two keys are then refused).
fn presliding(root: &Section<'_>) -> Result<Option<Presliding>, FileError> {
    let duration = root.quantity_opt("presliding", Kind::Time, Rule::NonNegative)?.unwrap_or(0.0);
    if duration == 0.0 {
        for k in ["presliding_force", "presliding_band"] {
            if root.has(k) {
                return Err(root.non_physical(k, "needs a presliding phase: presliding = \"4 s\", say"));
            }
        }
        return Ok(None);
    }
    if !(1.0..=MAX_PRESLIDING).contains(&duration) {
        return Err(
            root.non_physical("presliding", format!("\"0 s\" (none) or 1 s to {MAX_PRESLIDING} s, e.g. \"4 s\""))
        );
    }
    let force = match root.quantity_opt("presliding_force", Kind::Dimensionless, Rule::Positive)? {
        None => 0.2,
        Some(f) if f < 0.8 => f,
        Some(_) => {
            return Err(root.non_physical(
                "presliding_force",
                "a fraction of the breakaway force below 0.8 (the rod must not slide), e.g. 0.2",
            ))
        }
    };
    let band = match root.quantities_opt("presliding_band", Kind::RotationalSpeed, Rule::Positive)? {
        None => (10.0, 120.0),
        Some(v) if v.len() == 2 && v[0] < v[1] && v[1] <= 200.0 => (v[0], v[1]),
        Some(_) => {
            return Err(root.non_physical(
                "presliding_band",
                "two frequencies [f_low, f_high] with f_low < f_high <= 200 Hz (a fifth of the 1 kHz sampling), \
                 e.g. [\"10 Hz\", \"120 Hz\"]",
            ))
        }
    };
    Ok(Some(Presliding { duration, force, band }))
}

/// `valves = ["V_PA", ...]`, required.
fn valves(root: &Section<'_>) -> Result<Vec<Valve>, FileError> {
    let names: Vec<(&str, Valve)> = Valve::ALL.iter().map(|v| (v.name(), *v)).collect();
    root.names_opt("valves", "valve", &names)?.ok_or_else(|| {
        let list: Vec<&str> = names.iter().map(|(n, _)| *n).collect();
        root.missing("valves", format!("a list of valve names (of {})", list.join(", ")))
    })
}

/// The settings of the kinds other than `position`.
fn sequence(root: &Section<'_>, kind: &str) -> Result<ExperimentKind, FileError> {
    Ok(match kind {
        "velocity-open-loop" => ExperimentKind::VelocityOpenLoop(VelocityOpenLoopExperiment {
            indices: root
                .integers_opt("indices", 0..=1000, "a list of whole numbers 0..1000")?
                .map(|v| v.iter().map(|&i| i as usize).collect()),
            hold: positive_or(root, "hold", Kind::Time, 2.0)?,
            travel: travel(root)?,
            rest: positive_or(root, "rest", Kind::Time, 0.3)?,
            tank_pressure: root.quantity_opt("tank_pressure", Kind::Pressure, Rule::Any)?,
            controller: controller(root)?,
        }),
        "friction-map" => {
            let forces = drive_forces(root)?;
            let supply = friction_supply(root)?;
            let presliding = presliding(root)?;
            if presliding.is_some() && matches!(forces, DriveForces::Fixed(_)) {
                return Err(root.non_physical(
                    "presliding",
                    "needs the breakaway search (breakaway_ramp): the sweep's force is a fraction of the \
                     breakaway force found",
                ));
            }
            ExperimentKind::FrictionMap(FrictionMapExperiment {
                supply,
                forces,
                hold: positive_or(root, "hold", Kind::Time, 2.0)?,
                travel: travel(root)?,
                return_drive: positive_or(root, "return_drive", Kind::Force, 800.0)?,
                supply_k: positive_or(root, "supply_k", Kind::OrificeCoefficient, 2e-7)?,
                tare: tare(root)?,
                span_pressure: root.quantity_opt("span_pressure", Kind::Pressure, Rule::NonNegative)?.unwrap_or(0.0),
                presliding,
            })
        }
        "flow-coefficient" => {
            let directions = root
                .names_opt("directions", "direction", &[("12", true), ("21", false)])?
                .unwrap_or_else(|| vec![true, false]);
            let flows = root
                .quantities_opt("flows", Kind::Flow, Rule::Positive)?
                .ok_or_else(|| root.missing("flows", "a list of flows, e.g. [\"5 L/min\", \"10 L/min\"]"))?;
            ExperimentKind::FlowCoefficient(FlowCoefficientExperiment {
                valves: valves(root)?,
                directions,
                flows,
                hold: positive_or(root, "hold", Kind::Time, 1.0)?,
                rest: positive_or(root, "rest", Kind::Time, 0.2)?,
                tare: tare(root)?,
            })
        }
        "valve-timing" => {
            let cycles = match root.quantity_opt("cycles", Kind::Dimensionless, Rule::Any)? {
                None => 5,
                Some(n) if n >= 1.0 && n.fract() == 0.0 && n <= 1000.0 => n as usize,
                Some(_) => return Err(root.non_physical("cycles", "a whole number 1..1000")),
            };
            ExperimentKind::ValveTiming(ValveTimingExperiment {
                valves: valves(root)?,
                flow: positive_or(root, "flow", Kind::Flow, 0.7 * 20.0 / 60_000.0)?,
                bypass_pressure: positive_or(root, "bypass_pressure", Kind::Pressure, 40e5)?,
                cycles,
                on_time: positive_or(root, "on_time", Kind::Time, 0.2)?,
                off_time: positive_or(root, "off_time", Kind::Time, 0.2)?,
                settle: positive_or(root, "settle", Kind::Time, 0.3)?,
                tare: tare(root)?,
            })
        }
        _ => {
            let pressures = root.quantities_opt("pressures", Kind::Pressure, Rule::Any)?.ok_or_else(|| {
                root.missing("pressures", "a list of pressure settings, e.g. [\"20 bar\", \"60 bar\"]")
            })?;
            ExperimentKind::PumpLeakage(PumpLeakageExperiment {
                pumps: root
                    .integers_opt("pumps", 1..=3, "a list of whole numbers 1..3")?
                    .map(|v| v.iter().map(|&p| p as usize - 1).collect())
                    .unwrap_or_else(|| vec![0, 1, 2]),
                pressures,
                hold: positive_or(root, "hold", Kind::Time, 1.0)?,
                rest: positive_or(root, "rest", Kind::Time, 0.5)?,
                tare: tare(root)?,
            })
        }
    })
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
        let at = e.location().unwrap();
        assert_eq!((at.line, at.key.as_str()), (7, "controller.K_q"), "{e}");
        assert!(e.to_string().starts_with("e.toml:7: key controller.K_q: unknown key"), "{e}");
    }

    #[test]
    fn identification_kinds_parse_with_defaults_and_name_bad_keys() {
        let e = parse("kind = \"friction-map\"\nname = \"f\"\n", Path::new("f.toml")).unwrap_err();
        assert!(e.to_string().starts_with("f.toml:1: key breakaway_ramp: missing"), "{e}");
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
    fn friction_map_searches_the_breakaway_or_takes_a_fixed_list() {
        let e = load(&dir().join("experiments/friction-map.toml")).unwrap();
        let ExperimentKind::FrictionMap(f) = e.kind else { panic!("kind") };
        let DriveForces::Breakaway(b) = &f.forces else { panic!("the archived map searches the breakaway") };
        assert_eq!((b.ramp, b.from, b.motion, b.max_velocity, b.max_drive), (50.0, 0.0, 1e-3, 0.25, None));
        assert_eq!(f.supply, FrictionSupply::BackPressure { back: 5e5, max: 50e5 }, "the archived map's sources");
        assert_eq!(f.span_pressure, 20e5, "the archived map's span phase");
        assert_eq!(f.presliding, Some(Presliding { duration: 6.0, force: 0.2, band: (10.0, 120.0) }), "its sweep");
        let base = "kind = \"friction-map\"\nname = \"f\"\np_AC = \"20 bar\"\n";
        let ok = parse(&format!("{base}breakaway_ramp = \"0.1 kN/s\"\n"), Path::new("f.toml")).unwrap();
        let ExperimentKind::FrictionMap(f) = ok.kind else { panic!("kind") };
        assert_eq!(f.span_pressure, 0.0, "no span phase unless asked");
        let e =
            parse(&format!("{base}breakaway_ramp = \"0.1 kN/s\"\nspan_pressure = \"-2 bar\"\n"), Path::new("f.toml"))
                .unwrap_err();
        assert!(e.to_string().contains("key span_pressure"), "{e}");
        assert_eq!(f.presliding, None, "no presliding phase unless asked");
        let p = |extra: &str| parse(&format!("{base}breakaway_ramp = \"0.1 kN/s\"\n{extra}"), Path::new("f.toml"));
        let ExperimentKind::FrictionMap(g) = p("presliding = \"4 s\"\n").unwrap().kind else { panic!("kind") };
        assert_eq!(g.presliding, Some(Presliding { duration: 4.0, force: 0.2, band: (10.0, 120.0) }), "defaults");
        let ExperimentKind::FrictionMap(g) =
            p("presliding = \"2 s\"\npresliding_force = \"10 %\"\npresliding_band = [\"5 Hz\", \"0.05 kHz\"]\n")
                .unwrap()
                .kind
        else {
            panic!("kind")
        };
        assert_eq!(g.presliding, Some(Presliding { duration: 2.0, force: 0.1, band: (5.0, 50.0) }));
        for (extra, key) in [
            ("presliding = \"4 min\"\n", "key presliding"),
            ("presliding = \"4 s\"\npresliding_force = 0.9\n", "key presliding_force"),
            ("presliding = \"4 s\"\npresliding_band = [\"40 Hz\", \"10 Hz\"]\n", "key presliding_band"),
            ("presliding = \"4 s\"\npresliding_band = [\"4 s\", \"10 Hz\"]\n", "key presliding_band"),
            ("presliding_force = 0.2\n", "key presliding_force"),
        ] {
            let e = p(extra).unwrap_err();
            assert!(e.to_string().contains(key), "{extra}: {e}");
        }
        let e = parse(&format!("{base}drive = [\"805 N\"]\npresliding = \"4 s\"\n"), Path::new("f.toml")).unwrap_err();
        assert!(e.to_string().contains("key presliding: ") && e.to_string().contains("breakaway search"), "{e}");
        let DriveForces::Breakaway(b) = &f.forces else { panic!("search") };
        assert_eq!((b.ramp, b.from, b.motion, b.max_velocity), (100.0, 0.0, 1e-3, 0.13), "defaults");
        let old = parse(&format!("{base}drive = [\"805 N\", \"1 kN\"]\n"), Path::new("f.toml")).unwrap();
        let ExperimentKind::FrictionMap(f) = old.kind else { panic!("kind") };
        assert_eq!(f.forces, DriveForces::Fixed(vec![805.0, 1000.0]));
        let both = format!("{base}drive = [\"805 N\"]\nbreakaway_ramp = \"100 N/s\"\n");
        let e = parse(&both, Path::new("f.toml")).unwrap_err();
        assert!(e.to_string().contains("key breakaway_ramp"), "{e}");
        let e = parse(&format!("{base}drive = [\"805 N\"]\nmax_velocity = \"0.1 m/s\"\n"), Path::new("f.toml"))
            .unwrap_err();
        assert!(e.to_string().contains("f.toml:5: key max_velocity"), "{e}");
        let e = parse(&format!("{base}breakaway_ramp = \"100 N\"\n"), Path::new("f.toml")).unwrap_err();
        assert!(e.to_string().contains("f.toml:4: key breakaway_ramp"), "{e}");
        assert!(e.to_string().contains("force rate"), "{e}");
        let excess: Vec<f64> = (0..13).map(BreakawaySearch::excess).collect();
        assert_eq!(&excess[..11], &BreakawaySearch::EXCESS);
        assert!((excess[11] - 1.25).abs() < 1e-12 && (excess[12] - 1.5625).abs() < 1e-12, "{excess:?}");
    }

    #[test]
    fn friction_back_pressure_gives_the_force_with_the_outflow_side_at_the_back_pressure() {
        let (a_ac, a_bd) = (22.51e-4, 24.46e-4);
        let s = FrictionSupply::BackPressure { back: 5e5, max: 50e5 };
        for f in [0.0, 800.0, 4000.0, -760.0, -4000.0] {
            let (p_ac, p_bd) = s.pressures(f, a_ac, a_bd);
            assert!((p_ac * a_ac - p_bd * a_bd - f).abs() < 1e-6, "f {f}: {p_ac} {p_bd}");
            // Forward the rod pushes oil out of B and D, backward out of A and C.
            assert_eq!(if f >= 0.0 { p_bd } else { p_ac }, 5e5, "f {f}");
        }
        // The driving side reaches max_pressure at the largest force, in the weaker direction.
        let f = s.max_force(a_ac, a_bd);
        assert!((f - (50e5 * a_ac - 5e5 * a_bd)).abs() < 1e-9);
        assert!(s.pressures(-f, a_ac, a_bd).1 < 50e5 && (s.pressures(f, a_ac, a_bd).0 - 50e5).abs() < 1e-6);
        let c = FrictionSupply::ConstantAc(20e5);
        let (p_ac, p_bd) = c.pressures(800.0, a_ac, a_bd);
        assert_eq!(p_ac, 20e5);
        assert!((p_ac * a_ac - p_bd * a_bd - 800.0).abs() < 1e-6);
        assert_eq!(c.max_force(a_ac, a_bd), 20e5 * a_ac);

        let base = "kind = \"friction-map\"\nname = \"f\"\nbreakaway_ramp = \"50 N/s\"\n";
        let e = parse(&format!("{base}back_pressure = \"5 bar\"\n"), Path::new("f.toml")).unwrap();
        let ExperimentKind::FrictionMap(m) = e.kind else { panic!("a friction map") };
        assert_eq!(m.supply, FrictionSupply::BackPressure { back: 5e5, max: 50e5 });
        let e =
            parse(&format!("{base}back_pressure = \"5 bar\"\np_AC = \"20 bar\"\n"), Path::new("f.toml")).unwrap_err();
        assert!(e.to_string().contains("back_pressure") && e.to_string().contains("not both"), "{e}");
        let e =
            parse(&format!("{base}p_AC = \"20 bar\"\nmax_pressure = \"50 bar\"\n"), Path::new("f.toml")).unwrap_err();
        assert!(e.to_string().contains("key max_pressure"), "{e}");
        let e = parse(&format!("{base}back_pressure = \"5 bar\"\nmax_pressure = \"4 bar\"\n"), Path::new("f.toml"))
            .unwrap_err();
        assert!(e.to_string().contains("key max_pressure"), "{e}");
        let e = parse(base, Path::new("f.toml")).unwrap_err();
        assert!(e.to_string().contains("p_AC") && e.to_string().contains("back_pressure"), "{e}");
    }

    #[test]
    fn tare_defaults_to_one_second_zero_disables_and_bad_values_name_the_key() {
        let kinds = [
            "kind = \"friction-map\"\nname = \"f\"\np_AC = \"20 bar\"\nbreakaway_ramp = \"50 N/s\"\n",
            "kind = \"flow-coefficient\"\nname = \"q\"\nvalves = [\"V_PA\"]\nflows = [\"5 L/min\"]\n",
            "kind = \"valve-timing\"\nname = \"v\"\nvalves = [\"V_PA\"]\n",
            "kind = \"pump-leakage\"\nname = \"p\"\npressures = [\"10 bar\"]\n",
        ];
        let tare_of = |e: &Experiment| match &e.kind {
            ExperimentKind::FrictionMap(f) => f.tare,
            ExperimentKind::FlowCoefficient(f) => f.tare,
            ExperimentKind::ValveTiming(v) => v.tare,
            ExperimentKind::PumpLeakage(p) => p.tare,
            _ => panic!("an identification kind"),
        };
        for base in kinds {
            let p = Path::new("t.toml");
            assert_eq!(tare_of(&parse(base, p).unwrap()), DEFAULT_TARE, "{base}");
            assert_eq!(tare_of(&parse(&format!("{base}tare = \"0 s\"\n"), p).unwrap()), 0.0, "{base}");
            assert_eq!(tare_of(&parse(&format!("{base}tare = \"500 ms\"\n"), p).unwrap()), 0.5, "{base}");
            let line = base.lines().count() + 1;
            for bad in ["\"-1 s\"", "\"50 ms\"", "\"2 min\"", "\"1 bar\""] {
                let e = parse(&format!("{base}tare = {bad}\n"), p).unwrap_err();
                let at = e.location().unwrap();
                assert_eq!((at.line, at.key.as_str()), (line, "tare"), "{bad}: {e}");
            }
        }
        // Not a key of the closed-loop kinds.
        let e =
            parse("kind = \"velocity-open-loop\"\nname = \"v\"\ntare = \"1 s\"\n", Path::new("v.toml")).unwrap_err();
        assert!(e.to_string().contains("v.toml:3: key tare: unknown key"), "{e}");
        // The archived experiment files keep the default, but for the friction map's 3 s.
        for (f, want) in
            [("friction-map", 3.0), ("flow-coefficient", 1.0), ("valve-timing", 1.0), ("pump-leakage", 1.0)]
        {
            let e = load(&dir().join(format!("experiments/{f}.toml"))).unwrap();
            assert_eq!(tare_of(&e), want, "{f}");
        }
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
        assert_eq!(e.location().unwrap().key, "reference[0].sine.frequency", "{e}");
    }
}
