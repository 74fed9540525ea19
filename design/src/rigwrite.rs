//! `--write-rig`: the design as a rig file. A template rig (the bench's by default)
//! supplies every parameter the design does not choose — fluid, friction, valves,
//! volumes, sensors, safety — and is edited with toml_edit, so its comments, order
//! and unit style stay. The edited text is parsed as a rig file and its velocity set
//! compared, value for value, with the design's before anything is written: the
//! file `daq rig check` accepts and whose `daq rig velocities` lists exactly the
//! velocities the report promised, or no file.

use crate::error::{DesignError, Result};
use crate::report::Report;
use crate::Sizing;
use config::rigwrite::{sig, write_atomically, Change, RigEdit};
use config::units::{parse_as, Kind};
use model::velocity_set::VelocitySet;
use std::path::Path;
use toml_edit::Value;

/// What writing produced: the edits and the warnings a designer must act on.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// Edits of the template.
    pub changes: Vec<Change>,
    /// Things the design changes that the template's other settings may not suit.
    pub warnings: Vec<String>,
}

/// A shaft speed as the rig files write it: `"1200 rpm"` when that reads back as
/// exactly the same f64, else `"<n> rev/s"` (exact: a bare decimal of rev/s).
pub fn speed_text(n: f64) -> String {
    let rpm = format!("{} rpm", n * 60.0);
    if parse_as(&rpm, Kind::RotationalSpeed).ok() == Some(n) {
        rpm
    } else {
        format!("{n} rev/s")
    }
}

/// The template's table `name`, required: a design fills in a template, it does not
/// invent the sections the template lacks.
fn require(e: &RigEdit, name: &str, template: &Path) -> Result<()> {
    if e.has_table(&[name]) {
        Ok(())
    } else {
        Err(DesignError::Output {
            file: template.to_path_buf(),
            message: format!("the template rig has no [{name}] table"),
        })
    }
}

/// Puts the design's choices (name, areas, speed, displacements, K_v, tank pressure)
/// into the template `e`.
fn fill(s: &Sizing, e: &mut RigEdit, template: &Path) -> Result<()> {
    let a = &s.actuator;
    require(e, "rig", template)?;
    e.set(&["rig"], "name", Value::from(s.name.as_str()));
    // The template's virtual twin models the template's cylinder, not this one.
    e.remove(&["rig"], "virtual_twin");
    require(e, "cylinder", template)?;
    for (k, v) in ["A_A", "A_B", "A_C", "A_D"].iter().zip(a.areas) {
        e.set(&["cylinder"], k, Value::from(format!("{:.3} cm^2", v * 1e4)));
    }
    require(e, "pumps", template)?;
    e.set(&["pumps"], "speed", Value::from(speed_text(a.speed)));
    if e.entries(&["pumps", "pump"]) != Some(a.displacements.len()) {
        return Err(DesignError::Output {
            file: template.to_path_buf(),
            message: format!("the template rig needs exactly {} [[pumps.pump]] entries", a.displacements.len()),
        });
    }
    for (i, d) in a.displacements.iter().enumerate() {
        e.set_in_array(&["pumps", "pump"], i, "displacement", Value::from(format!("{:.3} cm^3/rev", d * 1e6)), &[]);
    }
    if let Some(k_v) = s.k_v {
        require(e, "controller", template)?;
        e.set(&["controller"], "K_v", Value::from(format!("{} 1/s", sig(k_v, 4))));
    }
    if let Some(p_t) = s.p_t {
        require(e, "tank", template)?;
        e.set(&["tank"], "pressure", Value::from(format!("{} bar", sig(p_t / 1e5, 4))));
    }
    Ok(())
}

/// Writes the design's rig file to `out`, from the template rig `template`.
pub fn write(s: &Sizing, report: &Report, template: &Path, out: &Path) -> Result<Written> {
    let mut e = RigEdit::copy_of(template, out)?;
    fill(s, &mut e, template)?;
    let rf = e.check().map_err(|err| DesignError::Output {
        file: out.to_path_buf(),
        message: format!("the designed rig would not be valid, nothing written: {err}"),
    })?;
    let set = VelocitySet::from_rig(&rf.rig);
    let promised: Vec<f64> = report.entries.iter().map(|e| e.velocity).collect();
    let listed: Vec<f64> = set.entries.iter().map(|e| e.velocity).collect();
    if listed != promised {
        return Err(DesignError::Output {
            file: out.to_path_buf(),
            message: "the rig file's velocity set differs from the design's, nothing written".into(),
        });
    }
    let mut warnings = Vec::new();
    let p_max = report.entries.iter().filter_map(|e| e.working_pressure).fold(0.0, f64::max);
    if p_max > rf.rig.relief.p_set {
        warnings.push(format!(
            "the working pressure at the design load reaches {:.1} bar, above the template's relief setting ({:.1} bar): \
             review [relief] and [safety] before running the design load",
            p_max / 1e5,
            rf.rig.relief.p_set / 1e5
        ));
    }
    warnings.push(
        "stroke, dead volumes, friction, mass and valves are the template's: replace them with the designed \
         cylinder's when known"
            .into(),
    );
    write_atomically(out, &e.text())
        .map_err(|err| DesignError::Output { file: out.to_path_buf(), message: format!("cannot write: {err}") })?;
    Ok(Written { changes: e.changes().to_vec(), warnings })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speeds_read_back_exactly() {
        assert_eq!(speed_text(20.0), "1200 rpm");
        assert_eq!(speed_text(10.0), "600 rpm");
        let odd = 1.0 / 3.0;
        assert_eq!(parse_as(&speed_text(odd), Kind::RotationalSpeed).unwrap(), odd);
    }
}
