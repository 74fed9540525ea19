//! From the sections of a rig file to the model's structs, one function per section.
//!
//! The key lists below are the format: a key not listed is an unknown key. Rules
//! (`Positive`, `Fraction`, …) reject values no physical rig can have; checks that
//! involve several keys (regenerative areas, relief above tank pressure) follow.

use super::sensors::{self, SensorSpec};
use super::{BoosterSpec, SafetyLimits};
use crate::error::{FileError, Location};
use crate::reader::{Rule, Section, Source};
use crate::units::Kind;
use model::rig::{
    CheckValveParams, ControllerParams, Cylinder, DigitalPump, Fluid, Friction, Imperfections, LuGreSet, NodeVolumes,
    Pump, PumpLeakage, PumpSuction, ReliefParams, SeatValveParams, UnitDelays,
};
use model::{Rig, Valve};
use std::path::Path;
use toml_edit::{Table, Value};

const ROOT_KEYS: &[&str] = &[
    "rig",
    "fluid",
    "cylinder",
    "rod",
    "friction",
    "pumps",
    "valves",
    "check_valves",
    "relief",
    "volumes",
    "tank",
    "boosters",
    "controller",
    "sensors",
    "safety",
    "hardware",
    "imperfections",
];
const RIG_KEYS: &[&str] = &["name", "virtual_twin"];
const FLUID_KEYS: &[&str] = &["bulk_modulus", "density", "vapour_pressure", "laminar_transition"];
const CYLINDER_KEYS: &[&str] =
    &["A_A", "A_B", "A_C", "A_D", "stroke", "V0A", "V0B", "V0C", "V0D", "C_LAB", "C_LBC", "C_LCD"];
const ROD_KEYS: &[&str] = &["mass"];
const FRICTION_KEYS: &[&str] = &["positive", "negative"];
const LUGRE_KEYS: &[&str] = &["sigma0", "sigma1", "sigma2", "F_S", "F_C", "v_s", "alpha"];
const PUMPS_KEYS: &[&str] = &["speed", "suction", "pump"];
const PUMP_KEYS: &[&str] = &["name", "displacement", "leakage_coefficient", "leakage_table"];
const VALVE_KEYS: &[&str] =
    &["t_SOD", "t_SCD", "t_SOR", "t_SCR", "c_d12", "c_d21", "d", "x_vmax", "f", "omega_on", "omega_off", "zeta"];
const CHECK_FAMILIES: &[&str] = &["pump", "anticavitation"];
const CHECK_KEYS: &[&str] = &["k", "p_crack", "p_span", "dynamic", "omega", "zeta"];
const RELIEF_KEYS: &[&str] = &["p_set", "k"];
const VOLUME_KEYS: &[&str] = &["pump_outlet", "pump_line"];
const TANK_KEYS: &[&str] = &["pressure"];
const BOOSTER_KEYS: &[&str] = &["V_peak", "t_peak", "V_hold", "t_rev"];
const CONTROLLER_KEYS: &[&str] = &["period", "K_p", "K_i", "K_d", "K_v", "dT_min", "dT_v", "delay"];
const DELAY_UNITS: &[&str] = &["lcu", "pump"];
const DELAY_KEYS: &[&str] = &["opening", "closing"];
const SAFETY_KEYS: &[&str] = &["pressure_limit", "pump_pressure_limit", "soft_limits", "overrun_limit"];

/// Number of pumps the model's valve set supports (pump valves 1V1..1V3).
const N_PUMPS: usize = Valve::PUMP.len();

/// Everything a rig file yields before paths are resolved.
pub(crate) struct Parts {
    pub rig: Rig,
    pub sensors: Vec<SensorSpec>,
    pub boosters: Option<BoosterSpec>,
    pub safety: SafetyLimits,
    pub hardware: Option<super::HardwareMap>,
    /// The `virtual_twin` path as written, with its location (for the error when a simulated run needs it).
    pub virtual_twin: Option<(String, Box<Location>)>,
    /// The plant imperfections (`[imperfections]`, virtual rigs only; none otherwise).
    pub imperfections: Imperfections,
}

/// Read a whole rig file; `[imperfections]` is read when `virtual_rig`, an error otherwise.
pub(crate) fn rig_file(src: &Source<'_>, root: &Table, virtual_rig: bool) -> Result<Parts, FileError> {
    let root = Section::root(src, root, ROOT_KEYS)?;
    if root.has("imperfections") && !virtual_rig {
        return Err(super::imperfections::rejected(&root));
    }

    let meta = root.section("rig", RIG_KEYS)?;
    let name = meta.string("name", "the rig's name, e.g. \"ufsc-deha\"")?;
    let virtual_twin = if meta.has("virtual_twin") {
        let p = meta.string("virtual_twin", "a path to the virtual-rig file, relative to this file")?;
        Some((p, meta.at("virtual_twin")))
    } else {
        None
    };

    let fluid = fluid(&root)?;
    let cylinder = cylinder(&root.section("cylinder", CYLINDER_KEYS)?)?;
    let mass = root.section("rod", ROD_KEYS)?.quantity("mass", Kind::Mass, Rule::Positive)?;
    let friction = friction(&root)?;
    let pump = pumps(&root.section("pumps", PUMPS_KEYS)?)?;
    let valves = valves(&root)?;

    let cv = root.section("check_valves", CHECK_FAMILIES)?;
    let pump_check = check_valve(&cv.section("pump", CHECK_KEYS)?)?;
    let anticavitation_check = check_valve(&cv.section("anticavitation", CHECK_KEYS)?)?;

    let rs = root.section("relief", RELIEF_KEYS)?;
    let relief = ReliefParams {
        p_set: rs.quantity("p_set", Kind::Pressure, Rule::Positive)?,
        k: rs.quantity("k", Kind::LaminarCoefficient, Rule::Positive)?,
    };
    let vs = root.section("volumes", VOLUME_KEYS)?;
    let volumes = NodeVolumes {
        pump_outlet: vs.quantity("pump_outlet", Kind::Volume, Rule::Positive)?,
        pump_line: vs.quantity("pump_line", Kind::Volume, Rule::Positive)?,
    };
    let tank = root.section("tank", TANK_KEYS)?;
    let tank_pressure = tank.quantity("pressure", Kind::Pressure, Rule::NonNegative)?;
    if relief.p_set <= tank_pressure {
        return Err(rs.non_physical("p_set", format!("a pressure above tank.pressure = {}", tank.raw("pressure"))));
    }

    let boosters = match root.section_opt("boosters", BOOSTER_KEYS)? {
        None => None,
        Some(b) => Some(boosters(&b)?),
    };
    let controller = controller(&root.section("controller", CONTROLLER_KEYS)?)?;
    let sensors = sensors::read(&root.entries("sensors", sensors::SENSOR_KEYS)?)?;
    let safety = safety(root.section_opt("safety", SAFETY_KEYS)?.as_ref(), relief.p_set, cylinder.stroke)?;

    let rig = Rig {
        name,
        fluid,
        cylinder,
        mass,
        friction,
        pump,
        valves,
        pump_check,
        anticavitation_check,
        relief,
        volumes,
        tank_pressure,
        controller,
    };
    let hw = root.section_opt("hardware", super::hardware::HARDWARE_KEYS)?;
    let hardware = super::hardware::read(hw.as_ref(), &sensors)?;
    let imperfections = match root.section_opt("imperfections", super::imperfections::SECTIONS)? {
        Some(s) => super::imperfections::read(&s, &rig.valves, rig.pump.pumps.len())?,
        None => Imperfections::default(),
    };
    Ok(Parts { rig, sensors, boosters, safety, hardware, virtual_twin, imperfections })
}

/// The `[fluid]` section of any rig file (the DEHA's, the SHA's, the EHA's).
pub(super) fn fluid(root: &Section<'_>) -> Result<Fluid, FileError> {
    let s = root.section("fluid", FLUID_KEYS)?;
    let vapour_pressure = s.quantity("vapour_pressure", Kind::Pressure, Rule::Any)?;
    // Gauge pressure: between absolute vacuum (−1.01325 bar) and atmosphere.
    if !(-1.01325e5..=0.0).contains(&vapour_pressure) {
        return Err(s.non_physical("vapour_pressure", "a gauge pressure between -1.01325 bar (vacuum) and 0 bar"));
    }
    Ok(Fluid {
        bulk_modulus: s.quantity("bulk_modulus", Kind::Pressure, Rule::Positive)?,
        density: s.quantity("density", Kind::Density, Rule::Positive)?,
        vapour_pressure,
        laminar_transition: s.quantity("laminar_transition", Kind::Pressure, Rule::Positive)?,
    })
}

fn cylinder(s: &Section<'_>) -> Result<Cylinder, FileError> {
    let q = |k: &str, kind, rule| s.quantity(k, kind, rule);
    let areas = [
        q("A_A", Kind::Area, Rule::Positive)?,
        q("A_B", Kind::Area, Rule::Positive)?,
        q("A_C", Kind::Area, Rule::Positive)?,
        q("A_D", Kind::Area, Rule::Positive)?,
    ];
    let c = Cylinder {
        areas,
        stroke: q("stroke", Kind::Length, Rule::Positive)?,
        dead_volumes: [
            q("V0A", Kind::Volume, Rule::Positive)?,
            q("V0B", Kind::Volume, Rule::Positive)?,
            q("V0C", Kind::Volume, Rule::Positive)?,
            q("V0D", Kind::Volume, Rule::Positive)?,
        ],
        leakage: [
            q("C_LAB", Kind::LaminarCoefficient, Rule::NonNegative)?,
            q("C_LBC", Kind::LaminarCoefficient, Rule::NonNegative)?,
            q("C_LCD", Kind::LaminarCoefficient, Rule::NonNegative)?,
        ],
    };
    // Regenerative modes push with the resultant area minus the regenerating one; it
    // must stay positive or the velocity set has an infinite or reversed velocity.
    let [a, b, cc, d] = areas;
    let cm2 = |x: f64| format!("{:.4} cm^2", x * 1e4);
    let checks = [
        ("A_B", b, a + cc, "A_A + A_C", "FB"),
        ("A_D", d, a + cc, "A_A + A_C", "FD"),
        ("A_A", a, b + d, "A_B + A_D", "BA"),
        ("A_C", cc, b + d, "A_B + A_D", "BC"),
    ];
    for (key, area, resultant, name, mode) in checks {
        if area >= resultant {
            return Err(s.non_physical(
                key,
                format!("an area below {name} = {} (mode {mode} regenerates {key})", cm2(resultant)),
            ));
        }
    }
    Ok(c)
}

/// The `[friction.positive]` and `[friction.negative]` LuGre sets of any rig file.
pub(super) fn friction(root: &Section<'_>) -> Result<Friction, FileError> {
    let fr = root.section("friction", FRICTION_KEYS)?;
    Ok(Friction {
        positive: lugre(&fr.section("positive", LUGRE_KEYS)?)?,
        negative: lugre(&fr.section("negative", LUGRE_KEYS)?)?,
    })
}

fn lugre(s: &Section<'_>) -> Result<LuGreSet, FileError> {
    Ok(LuGreSet {
        sigma0: s.quantity("sigma0", Kind::Stiffness, Rule::Positive)?,
        sigma1: s.quantity("sigma1", Kind::Damping, Rule::NonNegative)?,
        sigma2: s.quantity("sigma2", Kind::Damping, Rule::NonNegative)?,
        f_s: s.quantity("F_S", Kind::Force, Rule::Positive)?,
        f_c: s.quantity("F_C", Kind::Force, Rule::Positive)?,
        v_s: s.quantity("v_s", Kind::Velocity, Rule::Positive)?,
        alpha: s.quantity("alpha", Kind::Dimensionless, Rule::Positive)?,
    })
}

fn pumps(s: &Section<'_>) -> Result<DigitalPump, FileError> {
    let speed = s.quantity("speed", Kind::RotationalSpeed, Rule::Positive)?;
    let suction = s.choice("suction", &[("tank", PumpSuction::Tank), ("atmosphere", PumpSuction::Atmosphere)])?;
    let entries = s.entries("pump", PUMP_KEYS)?;
    if entries.is_empty() {
        return Err(s.missing("pump", format!("{N_PUMPS} [[{}]] entries (displacement, leakage)", s.key("pump"))));
    }
    if entries.len() != N_PUMPS {
        return Err(FileError::NonPhysical {
            at: s.at("pump"),
            requirement: format!("{N_PUMPS} [[{}]] entries (the pump valves are 1V1..1V{N_PUMPS})", s.key("pump")),
            got: format!("{} entries", entries.len()),
        });
    }
    let mut pumps = Vec::new();
    for (i, e) in entries.iter().enumerate() {
        let want = format!("P{}", i + 1);
        if let Some(n) = e.string_opt("name", &format!("\"{want}\" (pumps are P1, P2, … in file order)"))? {
            if n != want {
                return Err(FileError::Invalid {
                    at: e.at("name"),
                    expected: format!("\"{want}\" (pumps are P1, P2, … in file order)"),
                    got: e.raw("name"),
                    note: None,
                });
            }
        }
        let displacement = e.quantity("displacement", Kind::Displacement, Rule::Positive)?;
        let leakage = pump_leakage(e)?;
        pumps.push(Pump { displacement, leakage });
    }
    Ok(DigitalPump { pumps, speed, suction })
}

fn pump_leakage(e: &Section<'_>) -> Result<PumpLeakage, FileError> {
    let table_expected = "a table of [pressure rise, leakage flow] pairs, e.g. [[\"10 bar\", \"0.1 L/min\"], [\"100 bar\", \"1 L/min\"]]";
    match (e.has("leakage_coefficient"), e.has("leakage_table")) {
        (false, false) => Err(e.missing(
            "leakage_coefficient",
            format!(
                "exactly one of leakage_coefficient ({}) or leakage_table ({table_expected})",
                Kind::LaminarCoefficient.expectation()
            ),
        )),
        (true, true) => {
            let (first, second) = if e.key_line("leakage_coefficient") <= e.key_line("leakage_table") {
                ("leakage_coefficient", "leakage_table")
            } else {
                ("leakage_table", "leakage_coefficient")
            };
            Err(FileError::Invalid {
                at: e.at(second),
                expected: "exactly one of leakage_coefficient or leakage_table".into(),
                got: format!("both ({first} is also given)"),
                note: None,
            })
        }
        (true, false) => {
            Ok(PumpLeakage::Laminar(e.quantity("leakage_coefficient", Kind::LaminarCoefficient, Rule::NonNegative)?))
        }
        (false, true) => {
            let a = e.array_opt("leakage_table", table_expected)?.expect("key is present");
            let mut points: Vec<(f64, f64)> = Vec::new();
            for (i, v) in a.iter().enumerate() {
                let at = e.element_at("leakage_table", i, v);
                let pair = match v {
                    Value::Array(p) if p.len() == 2 => p,
                    _ => {
                        return Err(FileError::Invalid {
                            at,
                            expected: "a pair [pressure rise, leakage flow], e.g. [\"10 bar\", \"0.1 L/min\"]".into(),
                            got: e.src().raw(v),
                            note: None,
                        })
                    }
                };
                let dp = crate::reader::quantity_value(
                    e.src(),
                    at.clone(),
                    pair.get(0).expect("len 2"),
                    Kind::Pressure,
                    Rule::NonNegative,
                )?;
                let q = crate::reader::quantity_value(
                    e.src(),
                    at.clone(),
                    pair.get(1).expect("len 2"),
                    Kind::Flow,
                    Rule::NonNegative,
                )?;
                if let Some(&(prev, _)) = points.last() {
                    if dp <= prev {
                        return Err(FileError::NonPhysical {
                            at,
                            requirement: format!(
                                "pressure rises in increasing order (above {})",
                                e.src().raw(a.get(i - 1).expect("previous point"))
                            ),
                            got: e.src().raw(v),
                        });
                    }
                }
                points.push((dp, q));
            }
            if points.len() < 2 {
                return Err(FileError::NonPhysical {
                    at: e.at("leakage_table"),
                    requirement: "at least 2 points (linear interpolation)".into(),
                    got: e.raw("leakage_table"),
                });
            }
            Ok(PumpLeakage::Table(points))
        }
    }
}

/// One seat valve: a family section (every key required) or an override (every key
/// optional, defaults from `base`).
fn seat_valve(
    s: &Section<'_>,
    base: Option<&SeatValveParams>,
    normally_open: bool,
) -> Result<SeatValveParams, FileError> {
    let get = |k: &str, kind: Kind, rule: Rule, default: Option<f64>| -> Result<f64, FileError> {
        match (s.quantity_opt(k, kind, rule)?, default) {
            (Some(v), _) => Ok(v),
            (None, Some(d)) => Ok(d),
            (None, None) => Err(s.missing(k, format!("{}{}", kind.expectation(), rule_hint(rule)))),
        }
    };
    let b = |f: fn(&SeatValveParams) -> f64| base.map(f);
    Ok(SeatValveParams {
        normally_open,
        t_sod: get("t_SOD", Kind::Time, Rule::NonNegative, b(|v| v.t_sod))?,
        t_scd: get("t_SCD", Kind::Time, Rule::NonNegative, b(|v| v.t_scd))?,
        t_sor: get("t_SOR", Kind::Time, Rule::NonNegative, b(|v| v.t_sor))?,
        t_scr: get("t_SCR", Kind::Time, Rule::NonNegative, b(|v| v.t_scr))?,
        c_d12: get("c_d12", Kind::Dimensionless, Rule::Fraction, b(|v| v.c_d12))?,
        c_d21: get("c_d21", Kind::Dimensionless, Rule::Fraction, b(|v| v.c_d21))?,
        d: get("d", Kind::Length, Rule::Positive, b(|v| v.d))?,
        x_vmax: get("x_vmax", Kind::Length, Rule::Positive, b(|v| v.x_vmax))?,
        f: get("f", Kind::Dimensionless, Rule::Fraction, b(|v| v.f))?,
        omega_on: get("omega_on", Kind::AngularFrequency, Rule::Positive, b(|v| v.omega_on))?,
        omega_off: get("omega_off", Kind::AngularFrequency, Rule::Positive, b(|v| v.omega_off))?,
        zeta: get("zeta", Kind::Dimensionless, Rule::Positive, b(|v| v.zeta))?,
    })
}

fn rule_hint(rule: Rule) -> &'static str {
    match rule {
        Rule::Fraction => ", in (0, 1]",
        Rule::Positive => ", > 0",
        Rule::NonNegative => ", >= 0",
        Rule::Any => "",
    }
}

/// `[valves.lcu]`, `[valves.pump]` and per-valve overrides `[valves.V_PA]`, `[valves.1V2]`.
fn valves(root: &Section<'_>) -> Result<[SeatValveParams; 11], FileError> {
    let mut allowed: Vec<&str> = vec!["lcu", "pump"];
    allowed.extend(Valve::ALL.iter().map(|v| v.name()));
    let vs = root.section("valves", &allowed)?;
    // The family decides normal position: LCU valves are normally closed, pump valves open.
    let lcu = seat_valve(&vs.section("lcu", VALVE_KEYS)?, None, false)?;
    let pump = seat_valve(&vs.section("pump", VALVE_KEYS)?, None, true)?;
    let mut out = [lcu; 11];
    for v in Valve::ALL {
        let family = if v.is_pump_valve() { &pump } else { &lcu };
        out[v.index()] = match vs.section_opt(v.name(), VALVE_KEYS)? {
            Some(o) => seat_valve(&o, Some(family), family.normally_open)?,
            None => *family,
        };
    }
    Ok(out)
}

fn check_valve(s: &Section<'_>) -> Result<CheckValveParams, FileError> {
    let k = s.quantity("k", Kind::OrificeCoefficient, Rule::Positive)?;
    let p_crack = s.quantity("p_crack", Kind::Pressure, Rule::NonNegative)?;
    let p_span = s.quantity("p_span", Kind::Pressure, Rule::Positive)?;
    let dynamic = s.boolean("dynamic")?;
    let omega = s.quantity_opt("omega", Kind::AngularFrequency, Rule::Positive)?;
    let zeta = s.quantity_opt("zeta", Kind::Dimensionless, Rule::Positive)?;
    let dynamic = if dynamic {
        let omega = omega.ok_or_else(|| {
            s.missing("omega", format!("{}, required when dynamic = true", Kind::AngularFrequency.expectation()))
        })?;
        let zeta =
            zeta.ok_or_else(|| s.missing("zeta", "a damping ratio > 0 (e.g. 0.7), required when dynamic = true"))?;
        Some((omega, zeta))
    } else {
        None
    };
    Ok(CheckValveParams { k, p_crack, p_span, dynamic })
}

/// `[safety]`, optional: without it the pump side trips 20 bar above the relief
/// setting (the relief valves failed to hold), everything else at 1.5 × the relief
/// setting, and the soft limits are 3 mm inside each end of the stroke.
fn safety(s: Option<&Section<'_>>, relief: f64, stroke: f64) -> Result<SafetyLimits, FileError> {
    let mut l = SafetyLimits {
        pressure_limit: 1.5 * relief,
        pump_pressure_limit: relief + 20e5,
        x_min: 3e-3,
        x_max: stroke - 3e-3,
        overrun_limit: 100,
    };
    let Some(s) = s else { return Ok(l) };
    if let Some(p) = s.quantity_opt("pressure_limit", Kind::Pressure, Rule::Positive)? {
        l.pressure_limit = p;
    }
    if let Some(p) = s.quantity_opt("pump_pressure_limit", Kind::Pressure, Rule::Positive)? {
        l.pump_pressure_limit = p;
    }
    if let Some(a) = s.array_opt("soft_limits", "two lengths [x_min, x_max], e.g. [\"3 mm\", \"197 mm\"]")? {
        let v: Vec<f64> = a
            .iter()
            .enumerate()
            .map(|(i, v)| {
                crate::reader::quantity_value(s.src(), s.element_at("soft_limits", i, v), v, Kind::Length, Rule::Any)
            })
            .collect::<Result<_, _>>()?;
        if v.len() != 2 || v[0] >= v[1] || v[0] < 0.0 || v[1] > stroke {
            return Err(s.non_physical(
                "soft_limits",
                format!("two lengths x_min < x_max within the stroke 0..{} mm", stroke * 1e3),
            ));
        }
        (l.x_min, l.x_max) = (v[0], v[1]);
    }
    if s.has("overrun_limit") {
        let n = s.quantity("overrun_limit", Kind::Dimensionless, Rule::Positive)?;
        if n.fract() != 0.0 {
            return Err(s.non_physical("overrun_limit", "a whole number of consecutive ticks"));
        }
        l.overrun_limit = n as u32;
    }
    Ok(l)
}

fn boosters(s: &Section<'_>) -> Result<BoosterSpec, FileError> {
    let b = BoosterSpec {
        v_peak: s.quantity("V_peak", Kind::Voltage, Rule::Positive)?,
        t_peak: s.quantity("t_peak", Kind::Time, Rule::NonNegative)?,
        v_hold: s.quantity("V_hold", Kind::Voltage, Rule::Positive)?,
        t_rev: s.quantity("t_rev", Kind::Time, Rule::NonNegative)?,
    };
    if b.v_hold > b.v_peak {
        return Err(s.non_physical("V_hold", format!("a voltage <= V_peak = {}", s.raw("V_peak"))));
    }
    Ok(b)
}

fn controller(s: &Section<'_>) -> Result<ControllerParams, FileError> {
    let delay = s.section("delay", DELAY_UNITS)?;
    let unit = |name: &str| -> Result<UnitDelays, FileError> {
        let u = delay.section(name, DELAY_KEYS)?;
        Ok(UnitDelays {
            opening: u.word_or_quantity("opening", "auto", Kind::Time, Rule::NonNegative)?,
            closing: u.word_or_quantity("closing", "auto", Kind::Time, Rule::NonNegative)?,
        })
    };
    Ok(ControllerParams {
        period: s.quantity("period", Kind::Time, Rule::Positive)?,
        k_p: s.quantity("K_p", Kind::Dimensionless, Rule::NonNegative)?,
        k_i: s.quantity("K_i", Kind::Rate, Rule::NonNegative)?,
        k_d: s.quantity("K_d", Kind::Time, Rule::NonNegative)?,
        k_v: s.quantity("K_v", Kind::Rate, Rule::Positive)?,
        dt_min: s.word_or_quantity("dT_min", "auto", Kind::Time, Rule::NonNegative)?,
        dt_v: s.word_or_quantity("dT_v", "static", Kind::Time, Rule::Positive)?,
        lcu_delay: unit("lcu")?,
        pump_delay: unit("pump")?,
    })
}

/// The error for a `virtual_twin` that names no file (checked only when a simulated run needs the twin).
pub(crate) fn missing_twin(at: Box<Location>, twin: &Path) -> FileError {
    FileError::Invalid {
        at,
        expected: "the path of an existing virtual-rig file, relative to this rig file".into(),
        got: format!("{:?}", twin.display().to_string()),
        note: Some("no such file".into()),
    }
}
