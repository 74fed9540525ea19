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
use config::units::{parse_as, Kind};
use model::velocity_set::VelocitySet;
use std::path::Path;
use toml_edit::{DocumentMut, Item, Table, Value};

/// One edit of the template, for the report (`key: old -> new`).
#[derive(Debug, Clone, PartialEq)]
pub struct Change {
    /// Dotted key.
    pub key: String,
    /// Value before, as written (`None`: new key).
    pub old: Option<String>,
    /// Value after, as written (`None`: removed).
    pub new: Option<String>,
}

impl std::fmt::Display for Change {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let show = |v: &Option<String>, none: &str| v.as_deref().map(str::trim).unwrap_or(none).to_string();
        write!(f, "{}: {} -> {}", self.key, show(&self.old, "(new)"), show(&self.new, "(removed)"))
    }
}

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

/// A value as written, without its comments and spacing.
fn bare(v: &Value) -> String {
    let mut v = v.clone();
    v.decor_mut().clear();
    v.to_string()
}

fn put(t: &mut Table, key: &str, value: &str, base: &str, changes: &mut Vec<Change>) {
    let mut v = Value::from(value);
    let old = t.get(key).and_then(Item::as_value).cloned();
    match &old {
        Some(o) => *v.decor_mut() = o.decor().clone(),
        None => v.decor_mut().set_prefix(" "),
    }
    changes.push(Change {
        key: format!("{base}.{key}"),
        old: old.map(|o| bare(&o)),
        new: Some(format!("\"{value}\"")),
    });
    t.insert(key, Item::Value(v));
}

fn table<'d>(doc: &'d mut DocumentMut, name: &str, template: &Path) -> Result<&'d mut Table> {
    doc.get_mut(name).and_then(Item::as_table_mut).ok_or_else(|| DesignError::Output {
        file: template.to_path_buf(),
        message: format!("the template rig has no [{name}] table"),
    })
}

/// Renders the rig text of a design from a template's text (nothing written).
pub fn render(s: &Sizing, template_text: &str, template: &Path) -> Result<(String, Vec<Change>)> {
    let mut doc: DocumentMut = template_text.parse().map_err(|e: toml_edit::TomlError| DesignError::Output {
        file: template.to_path_buf(),
        message: format!("the template is not TOML: {}", e.message().trim()),
    })?;
    let a = &s.actuator;
    let mut ch = Vec::new();
    {
        let rig = table(&mut doc, "rig", template)?;
        put(rig, "name", &s.name, "rig", &mut ch);
        if let Some(old) = rig.remove("virtual_twin") {
            // The template's virtual twin models the template's cylinder, not this one.
            let old = old.as_value().map(bare).unwrap_or_default();
            ch.push(Change { key: "rig.virtual_twin".into(), old: Some(old), new: None });
        }
    }
    {
        let cyl = table(&mut doc, "cylinder", template)?;
        for (k, v) in ["A_A", "A_B", "A_C", "A_D"].iter().zip(a.areas) {
            put(cyl, k, &format!("{:.3} cm^2", v * 1e4), "cylinder", &mut ch);
        }
    }
    {
        let pumps = table(&mut doc, "pumps", template)?;
        put(pumps, "speed", &speed_text(a.speed), "pumps", &mut ch);
        let list =
            pumps.get_mut("pump").and_then(Item::as_array_of_tables_mut).filter(|l| l.len() == a.displacements.len());
        let Some(list) = list else {
            return Err(DesignError::Output {
                file: template.to_path_buf(),
                message: format!("the template rig needs exactly {} [[pumps.pump]] entries", a.displacements.len()),
            });
        };
        for (i, (p, d)) in list.iter_mut().zip(a.displacements).enumerate() {
            put(p, "displacement", &format!("{:.3} cm^3/rev", d * 1e6), &format!("pumps.pump[{i}]"), &mut ch);
        }
    }
    if let Some(k_v) = s.k_v {
        let c = table(&mut doc, "controller", template)?;
        put(c, "K_v", &format!("{} 1/s", crate::rigwrite::sig(k_v)), "controller", &mut ch);
    }
    if let Some(p_t) = s.p_t {
        let t = table(&mut doc, "tank", template)?;
        put(t, "pressure", &format!("{} bar", crate::rigwrite::sig(p_t / 1e5)), "tank", &mut ch);
    }
    Ok((doc.to_string(), ch))
}

/// Four significant digits, trailing zeros dropped.
pub fn sig(v: f64) -> String {
    let s = format!("{v:.4}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Writes the design's rig file to `out`, from the template rig `template`.
pub fn write(s: &Sizing, report: &Report, template: &Path, out: &Path) -> Result<Written> {
    let text = std::fs::read_to_string(template).map_err(|e| DesignError::Output {
        file: template.to_path_buf(),
        message: format!("cannot read the template rig: {e}"),
    })?;
    let (new_text, changes) = render(s, &text, template)?;
    let rf = config::rigfile::parse(&new_text, out).map_err(|e| DesignError::Output {
        file: out.to_path_buf(),
        message: format!("the designed rig would not be valid, nothing written: {e}"),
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
    std::fs::write(out, new_text)
        .map_err(|e| DesignError::Output { file: out.to_path_buf(), message: format!("cannot write: {e}") })?;
    Ok(Written { changes, warnings })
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
        assert_eq!(sig(2.22), "2.22");
        assert_eq!(sig(10.0), "10");
    }
}
