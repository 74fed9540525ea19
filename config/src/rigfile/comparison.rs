//! Rig files of the comparison actuators of MODEL.md §8 (`rigs/sha.toml`,
//! `rigs/eha.toml`), read with the rig files' reader ([`super::reader`]): unit strings,
//! unknown keys are errors, every key required, `file:line: key` errors ([`FileError`]).
//!
//! Sections: `[rig] name, kind = "sha" | "eha"`, `[fluid]`, `[cylinder]`, `[rod]`,
//! `[friction.positive|negative]` as in a DEHA rig file; then per kind `[pump]`,
//! `[servo_valve]` (SHA), `[efficiency]` (SHA: `pressures`, `displacements`, `eta`
//! rows), `[check_valves]` (EHA), `[relief]`, `[supply]` (SHA), `[tank]`, `[controller]`;
//! optional for the SHA, `[compensator] pressure, band`: a pressure-compensated supply
//! instead of §8's displacement law ([`model::rig::PressureCompensator`]).

use super::build;
use crate::error::FileError;
use crate::reader::{Rule, Section, Source};
use crate::units::Kind;
use model::rig::{
    CheckValveParams, Cylinder, EfficiencyMap, EhaControllerParams, EhaRig, Friction, MotorPumpParams,
    PressureCompensator, ReliefParams, ServoValveParams, ShaControllerParams, ShaRig, TwoChamberCylinder,
    VariablePumpParams,
};
use std::path::Path;
use toml_edit::Value;

const SHA_ROOT: &[&str] = &[
    "rig",
    "fluid",
    "cylinder",
    "rod",
    "friction",
    "pump",
    "servo_valve",
    "efficiency",
    "relief",
    "supply",
    "tank",
    "controller",
    "compensator",
];
const EHA_ROOT: &[&str] =
    &["rig", "fluid", "cylinder", "rod", "friction", "pump", "check_valves", "relief", "tank", "controller"];
const RIG_KEYS: &[&str] = &["name", "kind"];

fn header(root: &Section<'_>, kind: &str) -> Result<String, FileError> {
    let meta = root.section("rig", RIG_KEYS)?;
    let name = meta.string("name", "the rig's name, e.g. \"sha\"")?;
    let k = meta.string("kind", "\"sha\" or \"eha\"")?;
    if k != kind {
        return Err(meta.non_physical("kind", format!("\"{kind}\" (this file is read as the {kind} rig)")));
    }
    Ok(name)
}

fn rod(root: &Section<'_>) -> Result<(f64, Friction), FileError> {
    let mass = root.section("rod", &["mass"])?.quantity("mass", Kind::Mass, Rule::Positive)?;
    Ok((mass, build::friction(root)?))
}

fn relief(root: &Section<'_>, tank: f64) -> Result<ReliefParams, FileError> {
    let rs = root.section("relief", &["p_set", "k"])?;
    let r = ReliefParams {
        p_set: rs.quantity("p_set", Kind::Pressure, Rule::Positive)?,
        k: rs.quantity("k", Kind::LaminarCoefficient, Rule::Positive)?,
    };
    if r.p_set <= tank {
        return Err(rs.non_physical("p_set", "a pressure above tank.pressure"));
    }
    Ok(r)
}

fn numbers(s: &Section<'_>, k: &str, kind: Kind, rule: Rule) -> Result<Vec<f64>, FileError> {
    let a = s.array_opt(k, "an array of numbers")?.ok_or_else(|| s.missing(k, "an array of numbers"))?;
    let mut out = Vec::new();
    for (i, v) in a.iter().enumerate() {
        out.push(crate::reader::quantity_value(s.src(), s.element_at(k, i, v), v, kind, rule)?);
    }
    Ok(out)
}

fn increasing(s: &Section<'_>, k: &str, xs: &[f64]) -> Result<(), FileError> {
    if xs.len() < 2 || xs.windows(2).any(|w| w[1] <= w[0]) {
        return Err(s.non_physical(k, "at least two strictly increasing values"));
    }
    Ok(())
}

fn efficiency(s: &Section<'_>) -> Result<EfficiencyMap, FileError> {
    let pressures = numbers(s, "pressures", Kind::Pressure, Rule::NonNegative)?;
    increasing(s, "pressures", &pressures)?;
    let displacements = numbers(s, "displacements", Kind::Dimensionless, Rule::Fraction)?;
    increasing(s, "displacements", &displacements)?;
    let rows = s.array_opt("eta", "an array of rows, one per pressure")?.ok_or_else(|| s.missing("eta", "rows"))?;
    let mut eta = Vec::new();
    for (i, row) in rows.iter().enumerate() {
        let at = s.element_at("eta", i, row);
        let Value::Array(r) = row else {
            return Err(FileError::Invalid {
                at,
                expected: "a row of efficiencies".into(),
                got: s.src().raw(row),
                note: None,
            });
        };
        let mut vals = Vec::new();
        for v in r.iter() {
            let e = crate::reader::quantity_value(s.src(), at.clone(), v, Kind::Dimensionless, Rule::NonNegative)?;
            if e > 1.0 {
                return Err(FileError::NonPhysical {
                    at,
                    requirement: "efficiencies in [0, 1]".into(),
                    got: s.src().raw(v),
                });
            }
            vals.push(e);
        }
        if vals.len() != displacements.len() {
            return Err(FileError::NonPhysical {
                at,
                requirement: format!("{} values, one per displacement", displacements.len()),
                got: s.src().raw(row),
            });
        }
        eta.push(vals);
    }
    if eta.len() != pressures.len() {
        return Err(s.non_physical("eta", format!("{} rows, one per pressure", pressures.len())));
    }
    Ok(EfficiencyMap { pressures, displacements, eta })
}

/// Read and validate `rigs/sha.toml`-style text.
pub fn parse_sha(text: &str, path: &Path) -> Result<ShaRig, FileError> {
    let src = Source::new(path, text);
    let doc = src.document()?;
    let root = Section::root(&src, doc.as_table(), SHA_ROOT)?;
    let name = header(&root, "sha")?;
    let fluid = build::fluid(&root)?;
    let c = root.section("cylinder", &["A_A", "A_B", "A_C", "A_D", "stroke", "V0A", "V0B", "V0C", "V0D", "C_L"])?;
    let q = |k: &str, kind, rule| c.quantity(k, kind, rule);
    let c_l = q("C_L", Kind::LaminarCoefficient, Rule::NonNegative)?;
    let cylinder = Cylinder {
        areas: [
            q("A_A", Kind::Area, Rule::Positive)?,
            q("A_B", Kind::Area, Rule::Positive)?,
            q("A_C", Kind::Area, Rule::Positive)?,
            q("A_D", Kind::Area, Rule::Positive)?,
        ],
        stroke: q("stroke", Kind::Length, Rule::Positive)?,
        dead_volumes: [
            q("V0A", Kind::Volume, Rule::Positive)?,
            q("V0B", Kind::Volume, Rule::Positive)?,
            q("V0C", Kind::Volume, Rule::Positive)?,
            q("V0D", Kind::Volume, Rule::Positive)?,
        ],
        leakage: [c_l; 3],
    };
    let (mass, friction) = rod(&root)?;
    let p = root.section("pump", &["displacement", "speed", "omega", "zeta"])?;
    let pump = VariablePumpParams {
        displacement: p.quantity("displacement", Kind::Displacement, Rule::Positive)?,
        speed: p.quantity("speed", Kind::RotationalSpeed, Rule::Positive)?,
        omega: p.quantity("omega", Kind::AngularFrequency, Rule::Positive)?,
        zeta: p.quantity("zeta", Kind::Dimensionless, Rule::Positive)?,
        efficiency: efficiency(&root.section("efficiency", &["pressures", "displacements", "eta"])?)?,
    };
    let sv = root.section(
        "servo_valve",
        &["omega", "zeta", "rated_flow", "rated_drop", "leakage_centre", "leakage_stroke", "leakage_drop"],
    )?;
    let servo = ServoValveParams {
        omega: sv.quantity("omega", Kind::AngularFrequency, Rule::Positive)?,
        zeta: sv.quantity("zeta", Kind::Dimensionless, Rule::Positive)?,
        rated_flow: sv.quantity("rated_flow", Kind::Flow, Rule::Positive)?,
        rated_drop: sv.quantity("rated_drop", Kind::Pressure, Rule::Positive)?,
        leakage_centre: sv.quantity("leakage_centre", Kind::Flow, Rule::NonNegative)?,
        leakage_stroke: sv.quantity("leakage_stroke", Kind::Flow, Rule::NonNegative)?,
        leakage_drop: sv.quantity("leakage_drop", Kind::Pressure, Rule::Positive)?,
    };
    let tank_pressure = root.section("tank", &["pressure"])?.quantity("pressure", Kind::Pressure, Rule::NonNegative)?;
    let relief = relief(&root, tank_pressure)?;
    let supply_volume = root.section("supply", &["volume"])?.quantity("volume", Kind::Volume, Rule::Positive)?;
    let k = root
        .section("controller", &["period", "K_p", "K_i", "error_scale", "displacement_slope", "displacement_offset"])?;
    let controller = ShaControllerParams {
        period: k.quantity("period", Kind::Time, Rule::Positive)?,
        k_p: k.quantity("K_p", Kind::Dimensionless, Rule::NonNegative)?,
        k_i: k.quantity("K_i", Kind::Rate, Rule::NonNegative)?,
        error_scale: k.quantity("error_scale", Kind::Length, Rule::Positive)?,
        displacement_slope: k.quantity("displacement_slope", Kind::Dimensionless, Rule::NonNegative)?,
        displacement_offset: k.quantity("displacement_offset", Kind::Dimensionless, Rule::Fraction)?,
        compensator: match root.section_opt("compensator", &["pressure", "band"])? {
            None => None,
            Some(c) => Some(PressureCompensator {
                pressure: c.quantity("pressure", Kind::Pressure, Rule::Positive)?,
                band: c.quantity("band", Kind::Pressure, Rule::Positive)?,
            }),
        },
    };
    Ok(ShaRig { name, fluid, cylinder, mass, friction, pump, servo, relief, supply_volume, tank_pressure, controller })
}

/// Read and validate `rigs/eha.toml`-style text.
pub fn parse_eha(text: &str, path: &Path) -> Result<EhaRig, FileError> {
    let src = Source::new(path, text);
    let doc = src.document()?;
    let root = Section::root(&src, doc.as_table(), EHA_ROOT)?;
    let name = header(&root, "eha")?;
    let fluid = build::fluid(&root)?;
    let c = root.section("cylinder", &["A_A", "A_B", "stroke", "V0A", "V0B"])?;
    let cylinder = TwoChamberCylinder {
        areas: [c.quantity("A_A", Kind::Area, Rule::Positive)?, c.quantity("A_B", Kind::Area, Rule::Positive)?],
        stroke: c.quantity("stroke", Kind::Length, Rule::Positive)?,
        dead_volumes: [
            c.quantity("V0A", Kind::Volume, Rule::Positive)?,
            c.quantity("V0B", Kind::Volume, Rule::Positive)?,
        ],
    };
    let (mass, friction) = rod(&root)?;
    let p = root.section("pump", &["displacement", "leakage", "omega", "zeta", "speed_limit"])?;
    let pump = MotorPumpParams {
        displacement: p.quantity("displacement", Kind::Displacement, Rule::Positive)?,
        leakage: p.quantity("leakage", Kind::LaminarCoefficient, Rule::NonNegative)?,
        omega: p.quantity("omega", Kind::AngularFrequency, Rule::Positive)?,
        zeta: p.quantity("zeta", Kind::Dimensionless, Rule::Positive)?,
        speed_limit: p.quantity("speed_limit", Kind::RotationalSpeed, Rule::Positive)?,
    };
    let cv = root.section("check_valves", &["k", "p_crack", "p_span"])?;
    let check = CheckValveParams {
        k: cv.quantity("k", Kind::OrificeCoefficient, Rule::Positive)?,
        p_crack: cv.quantity("p_crack", Kind::Pressure, Rule::NonNegative)?,
        p_span: cv.quantity("p_span", Kind::Pressure, Rule::Positive)?,
        dynamic: None,
    };
    let tank_pressure = root.section("tank", &["pressure"])?.quantity("pressure", Kind::Pressure, Rule::NonNegative)?;
    let relief = relief(&root, tank_pressure)?;
    let k = root.section("controller", &["period", "K_p", "K_i", "speed_gain"])?;
    let controller = EhaControllerParams {
        period: k.quantity("period", Kind::Time, Rule::Positive)?,
        k_p: k.quantity("K_p", Kind::Dimensionless, Rule::NonNegative)?,
        k_i: k.quantity("K_i", Kind::Rate, Rule::NonNegative)?,
        speed_gain: k.quantity("speed_gain", Kind::Dimensionless, Rule::Positive)?,
    };
    Ok(EhaRig { name, fluid, cylinder, mass, friction, pump, relief, check, tank_pressure, controller })
}

/// Read and validate an SHA rig file.
pub fn load_sha(path: &Path) -> Result<ShaRig, FileError> {
    parse_sha(&crate::reader::read_file(path, "rig file")?, path)
}

/// Read and validate an EHA rig file.
pub fn load_eha(path: &Path) -> Result<EhaRig, FileError> {
    parse_eha(&crate::reader::read_file(path, "rig file")?, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::rig::reference;

    const SHA: &str = include_str!("../../../rigs/sha.toml");
    const EHA: &str = include_str!("../../../rigs/eha.toml");

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
    }

    #[test]
    fn the_rig_files_are_the_reference_actuators() {
        let s = parse_sha(SHA, Path::new("rigs/sha.toml")).expect("sha.toml");
        let r = reference::sha();
        assert!(close(s.cylinder.areas[0], r.cylinder.areas[0]) && close(s.pump.speed, r.pump.speed));
        assert!(close(s.servo.rated_flow, r.servo.rated_flow) && close(s.servo.leakage_centre, r.servo.leakage_centre));
        assert!(close(s.controller.displacement_offset, r.controller.displacement_offset));
        // The map in the file is the constant leak 4.9e-13 m³/(s·Pa) (to its 3 decimals).
        for (i, row) in s.pump.efficiency.eta.iter().enumerate() {
            for (j, e) in row.iter().enumerate() {
                assert!((e - r.pump.efficiency.eta[i][j]).abs() < 6e-4, "eta[{i}][{j}] = {e}");
            }
        }
        let e = parse_eha(EHA, Path::new("rigs/eha.toml")).expect("eha.toml");
        let r = reference::eha();
        assert!(close(e.cylinder.areas[0], r.cylinder.areas[0]) && close(e.pump.leakage, r.pump.leakage));
        assert!(
            close(e.pump.speed_limit, r.pump.speed_limit) && close(e.controller.speed_gain, r.controller.speed_gain)
        );
        assert!(close(e.check.p_crack, r.check.p_crack) && close(e.relief.p_set, r.relief.p_set));
    }

    #[test]
    fn errors_name_file_line_and_key() {
        let bad = SHA.replace("rated_flow = \"10 L/min\"", "rated_flow = \"10 bar\"");
        let msg = parse_sha(&bad, Path::new("rigs/sha.toml")).unwrap_err().to_string();
        assert!(msg.contains("rigs/sha.toml:") && msg.contains("servo_valve.rated_flow"), "{msg}");
        let bad = EHA.replace("[pump]", "[pump]\nspeed = 3");
        let msg = parse_eha(&bad, Path::new("rigs/eha.toml")).unwrap_err().to_string();
        assert!(msg.contains("pump.speed"), "{msg}");
        let msg = parse_eha(SHA, Path::new("rigs/sha.toml")).unwrap_err().to_string();
        assert!(msg.contains("rigs/sha.toml"), "{msg}");
    }

    #[test]
    fn a_compensator_table_replaces_the_displacement_law() {
        assert_eq!(parse_sha(SHA, Path::new("rigs/sha.toml")).unwrap().controller.compensator, None);
        let with = format!("{SHA}\n[compensator]\npressure = \"200 bar\"\nband = \"10 bar\"\n");
        let c = parse_sha(&with, Path::new("x.toml")).unwrap().controller.compensator.expect("compensator");
        assert!(close(c.pressure, 200e5) && close(c.band, 10e5), "{c:?}");
        let bad = with.replace("band = \"10 bar\"", "band = \"10 mm\"");
        let msg = parse_sha(&bad, Path::new("x.toml")).unwrap_err().to_string();
        assert!(msg.contains("x.toml:") && msg.contains("compensator.band"), "{msg}");
        let missing = with.replace("band = \"10 bar\"\n", "");
        let msg = parse_sha(&missing, Path::new("x.toml")).unwrap_err().to_string();
        assert!(msg.contains("compensator.band"), "{msg}");
    }
}
