//! Rig files: parse, validate and convert a rig TOML file into [`model::Rig`].
//!
//! A rig file describes one physical (or virtual) bench: fluid, cylinder, friction,
//! pumps, valves, check and relief valves, node volumes, reservoir, controller
//! defaults and the sensors fitted. Every section and key, with its unit, is
//! documented in `rigs/README.md`; `rigs/ufsc-deha.toml` is the documented UFSC bench.
//!
//! What this module guarantees, so the model never has to:
//! - every value is converted to SI at parse time ([`crate::units`]); a bare number
//!   is SI, a string carries its unit (`"15.44 cm^2"`);
//! - every key is required unless documented optional, unknown keys are errors,
//!   NaN, infinity and non-physical values (zero area, c_d > 1, unsorted leakage
//!   table, …) are errors;
//! - every error names the file, the line and the dotted key and says what was
//!   expected ([`FileError`]), and nothing panics on bad input.
//!
//! Layout of the module: the crate's [`crate::reader`] reads spanned TOML tables
//! (units, rules, line numbers), `build` turns the sections into the model's structs,
//! `sensors` reads the `[[sensors]]` list, `hardware` the `[hardware]` map.

mod build;
pub mod comparison;
mod hardware;
mod imperfections;
mod sensors;
#[cfg(test)]
mod tests;

pub use hardware::{Aref, ChannelMap, HardwareMap, Input};
pub use sensors::{channel_kind, SensorSpec, Signal};

use crate::error::{FileError, Location};
use crate::reader;
use std::path::{Path, PathBuf};

/// A parsed and validated rig file.
#[derive(Debug, Clone, PartialEq)]
pub struct RigFile {
    /// The physical parameters, SI, as the model uses them.
    pub rig: model::Rig,
    /// The sensors fitted to the bench, in file order (names unique).
    pub sensors: Vec<SensorSpec>,
    /// Valve booster settings the daemon sends to the booster boards (`[boosters]`,
    /// optional: a rig without boosters, or a virtual rig, omits it).
    pub boosters: Option<BoosterSpec>,
    /// Limits the daemon's loop enforces (`[safety]`, optional with defaults).
    pub safety: SafetyLimits,
    /// How the real bench is wired to the lab PC (`[hardware]`, optional: Comedi
    /// device, CAN interface, channel map); the `hardware` backend needs it.
    pub hardware: Option<HardwareMap>,
    /// The virtual rig ("truth") simulated for this rig by the `sim` backend, resolved
    /// against the rig file's directory (`[rig] virtual_twin`, optional). Not checked
    /// on loading: only a simulated run needs it ([`RigFile::require_virtual_twin`]),
    /// so a rig file copied elsewhere still works for everything else.
    pub virtual_twin: Option<PathBuf>,
    /// Where `virtual_twin` was written, for the error when the twin is needed.
    virtual_twin_at: Option<Box<Location>>,
    /// The file this was read from, as given by the caller.
    pub path: PathBuf,
    /// The file's text, verbatim (attached to recordings as `rig.toml`).
    pub text: String,
}

impl RigFile {
    /// The sensor with a reserved name (`"p_A"`, `"x"`, …), if the rig has it.
    pub fn sensor(&self, name: &str) -> Option<&SensorSpec> {
        self.sensors.iter().find(|s| s.name == name)
    }

    /// The line of the `[rig]` header (1 if there is none).
    fn rig_section_line(&self) -> usize {
        self.text.lines().position(|l| l.trim_start().starts_with("[rig]")).map_or(1, |i| i + 1)
    }

    /// The virtual twin, for a simulated run that was given no other virtual rig: an
    /// error naming the key and the path tried if the file does not name one or the
    /// one it names does not exist.
    pub fn require_virtual_twin(&self) -> Result<&Path, FileError> {
        match (&self.virtual_twin, &self.virtual_twin_at) {
            (Some(twin), Some(at)) if !twin.is_file() => Err(build::missing_twin(at.clone(), twin)),
            (Some(twin), _) => Ok(twin),
            (None, _) => Err(FileError::Missing {
                at: Box::new(Location {
                    file: self.path.clone(),
                    line: self.rig_section_line(),
                    key: "rig.virtual_twin".into(),
                }),
                expected: "the path of the virtual-rig file the sim backend runs, relative to this rig file \
                           (or pass --virtual-rig V.toml)"
                    .into(),
            }),
        }
    }
}

/// Peak-and-hold settings of the LCU valve boosters (MODEL.md §6): the solenoid gets
/// `v_peak` for `t_peak`, then `v_hold`; at switch-off a reverse voltage for `t_rev`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoosterSpec {
    /// Peak voltage V_PEAK [V].
    pub v_peak: f64,
    /// Duration of the peak t_PEAK [s].
    pub t_peak: f64,
    /// Hold voltage V_HOLD [V].
    pub v_hold: f64,
    /// Duration of the reverse voltage at switch-off t_REV [s].
    pub t_rev: f64,
}

/// Trip limits of the daemon's safety checks (`[safety]`), SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyLimits {
    /// Chambers, load side and every other pressure channel not on the pump side [Pa].
    pub pressure_limit: f64,
    /// Pump outlets `p_1..p_3` and pump line `p_S` [Pa]: below the relief setting, so
    /// the daemon trips before the relief valves have to act.
    pub pump_pressure_limit: f64,
    /// Lower soft position limit [m].
    pub x_min: f64,
    /// Upper soft position limit [m].
    pub x_max: f64,
    /// Consecutive loop overruns that trip the bench.
    pub overrun_limit: u32,
}

impl SafetyLimits {
    /// The trip limit of a pressure channel [Pa].
    pub fn pressure_limit_of(&self, channel: &str) -> f64 {
        match channel {
            "p_1" | "p_2" | "p_3" | "p_S" => self.pump_pressure_limit,
            _ => self.pressure_limit,
        }
    }
}

/// Read, parse and validate a rig file. The virtual twin is not looked for (see
/// [`RigFile::require_virtual_twin`]).
pub fn load(path: &Path) -> Result<RigFile, FileError> {
    parse(&reader::read_file(path, "rig file")?, path)
}

/// Parse and validate rig-file text; `path` names the file in errors and anchors
/// the relative `virtual_twin` path. Touches no file.
pub fn parse(text: &str, path: &Path) -> Result<RigFile, FileError> {
    Ok(parse_as(text, path, false)?.0)
}

/// Read a virtual rig's truth file: a rig file that may also have `[imperfections]`
/// (the plant effects only the virtual rig has), returned beside it.
pub(crate) fn load_truth(path: &Path) -> Result<(RigFile, model::rig::Imperfections), FileError> {
    parse_as(&reader::read_file(path, "rig file")?, path, true)
}

fn parse_as(text: &str, path: &Path, virtual_rig: bool) -> Result<(RigFile, model::rig::Imperfections), FileError> {
    let src = reader::Source::new(path, text);
    let doc = src.document()?;
    let parts = build::rig_file(&src, doc.as_table(), virtual_rig)?;
    let (virtual_twin, virtual_twin_at) = match parts.virtual_twin {
        Some((v, at)) => (Some(path.parent().unwrap_or(Path::new("")).join(v)), Some(at)),
        None => (None, None),
    };
    let rf = RigFile {
        rig: parts.rig,
        sensors: parts.sensors,
        boosters: parts.boosters,
        safety: parts.safety,
        hardware: parts.hardware,
        virtual_twin,
        virtual_twin_at,
        path: path.to_path_buf(),
        text: text.to_string(),
    };
    Ok((rf, parts.imperfections))
}
