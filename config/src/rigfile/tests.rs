//! Tests of rig-file parsing: one or more per error class, each checking that the
//! message names file, line and dotted key and says what was expected.

use super::*;
use model::rig::{PumpLeakage, PumpSuction};
use model::Valve;

const UFSC: &str = include_str!("../../../rigs/ufsc-deha.toml");
const FILE: &str = "rigs/x.toml";

fn parse_text(text: &str) -> Result<RigFile, FileError> {
    parse(text, Path::new(FILE))
}

/// The UFSC file with one exact text replaced (the text must occur exactly once).
fn edited(from: &str, to: &str) -> String {
    assert_eq!(UFSC.matches(from).count(), 1, "{from:?} must occur once in the fixture");
    UFSC.replacen(from, to, 1)
}

/// 1-based line of the first occurrence of `needle` in `text`.
fn line_of(text: &str, needle: &str) -> usize {
    let off = text.find(needle).unwrap_or_else(|| panic!("{needle:?} not in text"));
    text[..off].matches('\n').count() + 1
}

/// Parse `text`, expect an error, check its location and return its message.
fn error_at(text: &str, line: usize, key: &str) -> (FileError, String) {
    let e = parse_text(text).expect_err("must be rejected");
    let msg = e.to_string();
    let loc = e.location().unwrap_or_else(|| panic!("no location: {msg}"));
    assert_eq!(loc.file, Path::new(FILE), "{msg}");
    assert_eq!(loc.key, key, "{msg}");
    assert_eq!(loc.line, line, "{msg}");
    let prefix = if key.is_empty() { format!("{FILE}:{line}: ") } else { format!("{FILE}:{line}: key {key}: ") };
    assert!(msg.starts_with(&prefix), "{msg:?} should start with {prefix:?}");
    (e, msg)
}

#[test]
fn documented_rig_parses() {
    let rf = parse_text(UFSC).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(rf.sensors.len(), 14, "11 on the DEHA, p_v1 p_v2 q_m on the identification benches");
    assert_eq!(rf.rig.valves.len(), 11);
    assert_eq!(rf.path, Path::new(FILE));
    assert_eq!(rf.text, UFSC);
}

#[test]
fn syntax_error_has_a_line() {
    let t = edited("A_B = \"11.02 cm^2\"", "A_B = \"11.02 cm^2");
    let (e, msg) = error_at(&t, line_of(&t, "A_B ="), "");
    assert!(matches!(e, FileError::Syntax { .. }), "{msg}");
}

#[test]
fn duplicate_key_is_a_syntax_error() {
    let t = edited("A_B = \"11.02 cm^2\"", "A_B = \"11.02 cm^2\"\nA_B = \"11 cm^2\"");
    let e = parse_text(&t).expect_err("duplicate key");
    assert!(matches!(e, FileError::Syntax { .. }), "{e}");
    assert!(e.to_string().starts_with(FILE), "{e}");
}

#[test]
fn unknown_keys_everywhere() {
    // In a section (a typo).
    let t = edited("A_D = \"13.44 cm^2\"", "A_D = \"13.44 cm^2\"\nA_E = \"1 cm^2\"");
    let (e, msg) = error_at(&t, line_of(&t, "A_E"), "cylinder.A_E");
    assert!(matches!(e, FileError::Unknown { .. }));
    assert!(msg.contains("A_A, A_B"), "{msg}");
    // At the root.
    let t = format!("{UFSC}\n[extras]\nfoo = 1\n");
    error_at(&t, line_of(&t, "[extras]"), "extras");
    // A misspelt section is reported as unknown, before the missing one.
    let t = edited("[friction.negative]", "[friction.negativ]");
    let (e, _) = error_at(&t, line_of(&t, "[friction.negativ]"), "friction.negativ");
    assert!(matches!(e, FileError::Unknown { .. }));
    // In an array-of-tables entry.
    let t = edited("name = \"P2\"", "name = \"P2\"\ncolour = \"red\"");
    error_at(&t, line_of(&t, "colour"), "pumps.pump[1].colour");
    // In a sensor.
    let t = edited("name = \"F_L\"", "name = \"F_L\"\ngain = 2");
    error_at(&t, line_of(&t, "gain = 2"), "sensors[10].gain");
    // A valve that does not exist.
    let t = format!("{UFSC}\n[valves.V_PE]\nc_d12 = 0.7\n");
    let (_, msg) = error_at(&t, line_of(&t, "[valves.V_PE]"), "valves.V_PE");
    assert!(msg.contains("V_PA") && msg.contains("1V3"), "{msg}");
    // normally_open is decided by the family, not settable.
    let t = format!("{UFSC}\n[valves.V_PA]\nnormally_open = true\n");
    error_at(&t, line_of(&t, "normally_open"), "valves.V_PA.normally_open");
}

#[test]
fn missing_keys_and_sections() {
    let t = edited("A_A = \"15.44 cm^2\"\n", "");
    let (e, msg) = error_at(&t, line_of(&t, "[cylinder]"), "cylinder.A_A");
    assert!(matches!(e, FileError::Missing { .. }));
    assert!(msg.contains("expected an area (e.g. \"15.44 cm^2\")"), "{msg}");

    let t = edited("[rod]\nmass = \"27 kg\"", "");
    let (_, msg) = error_at(&t, 1, "rod");
    assert!(msg.contains("[rod]"), "{msg}");

    let t = edited("dT_v = \"static\"", "");
    let (_, msg) = error_at(&t, line_of(&t, "[controller]"), "controller.dT_v");
    assert!(msg.contains("\"static\""), "{msg}");

    let t = edited("name = \"ufsc-deha\"", "");
    error_at(&t, line_of(&t, "[rig]"), "rig.name");

    // A missing key of the second sensor entry is reported at that entry.
    let t = edited("name = \"p_B\"\ntransmitter = \"IFM PU5401\"", "name = \"p_B\"");
    error_at(&t, line_of(&t, "name = \"p_B\"") - 1, "sensors[1].transmitter");
}

#[test]
fn wrong_unit_names_both_dimensions() {
    let t = edited("A_A = \"15.44 cm^2\"", "A_A = \"210 bar\"");
    let line = line_of(&t, "A_A =");
    let (e, msg) = error_at(&t, line, "cylinder.A_A");
    assert!(matches!(e, FileError::Invalid { .. }));
    assert_eq!(
        msg,
        format!(
            "{FILE}:{line}: key cylinder.A_A: expected an area (e.g. \"15.44 cm^2\"), got \"210 bar\" (a pressure)"
        )
    );

    let t = edited("p_set = \"125 bar\"", "p_set = \"15 cm^2\"");
    let (_, msg) = error_at(&t, line_of(&t, "p_set ="), "relief.p_set");
    assert!(msg.contains("expected a pressure") && msg.contains("bar") && msg.contains("Pa"), "{msg}");

    let t = edited("speed = \"600 rpm\"", "speed = \"600 rad\"");
    error_at(&t, line_of(&t, "speed ="), "pumps.speed");

    let t = edited("min = \"0 mm\"", "min = \"0 bar\"");
    let (_, msg) = error_at(&t, line_of(&t, "min = \"0 bar\"\nmax = \"200 mm\""), "sensors[9].min");
    assert!(msg.contains("a length"), "{msg}");
}

#[test]
fn unreadable_quantities() {
    let cases = [
        ("\"15.44 furlong^2\"", "unknown unit"),
        ("\"15.44 cm^^2\"", "exponent"),
        ("\"cm^2\"", "does not start with a number"),
        ("\"15.44\"", "without a unit"),
        ("true", "boolean"),
        ("[1, 2]", "array"),
        ("nan", "not a finite number"),
        ("inf", "not a finite number"),
        ("-inf", "not a finite number"),
        ("\"1e999 m^2\"", "not a finite"),
    ];
    for (value, note) in cases {
        let t = edited("A_A = \"15.44 cm^2\"", &format!("A_A = {value}"));
        let (e, msg) = error_at(&t, line_of(&t, "A_A ="), "cylinder.A_A");
        assert!(matches!(e, FileError::Invalid { .. }), "{msg}");
        assert!(msg.contains("expected an area") && msg.contains(note), "{value}: {msg}");
        assert!(msg.contains(&format!("got {value}")), "{msg}");
    }
}

#[test]
fn bare_numbers_are_si() {
    let t = edited("A_A = \"15.44 cm^2\"", "A_A = 15.44e-4");
    let t = t.replacen("speed = \"600 rpm\"", "speed = 10", 1);
    let t = t.replacen("omega_on = \"2000 rad/s\"", "omega_on = 2000", 1);
    let rf = parse_text(&t).unwrap();
    assert_eq!(rf.rig.cylinder.areas[0], 15.44e-4);
    assert_eq!(rf.rig.pump.speed, 10.0);
    assert_eq!(rf.rig.valve(Valve::PA).omega_on, 2000.0);
}

#[test]
fn non_physical_values() {
    let cases: &[(&str, &str, &str, &str)] = &[
        ("A_A = \"15.44 cm^2\"", "A_A = \"-15.44 cm^2\"", "cylinder.A_A", "an area > 0"),
        ("A_B = \"11.02 cm^2\"", "A_B = 0", "cylinder.A_B", "an area > 0"),
        ("stroke = \"200 mm\"", "stroke = \"0 mm\"", "cylinder.stroke", "a length > 0"),
        ("V0B = \"69 cm^3\"", "V0B = \"0 cm^3\"", "cylinder.V0B", "a volume > 0"),
        ("C_LBC = \"1e-16 m^3/(s*Pa)\"", "C_LBC = -1e-16", "cylinder.C_LBC", ">= 0"),
        ("density = \"870 kg/m^3\"", "density = \"-870 kg/m^3\"", "fluid.density", "a density > 0"),
        ("bulk_modulus = \"1.3e9 Pa\"", "bulk_modulus = 0", "fluid.bulk_modulus", "a pressure > 0"),
        ("vapour_pressure = \"-1 bar\"", "vapour_pressure = \"1 bar\"", "fluid.vapour_pressure", "vacuum"),
        ("x_vmax = \"0.45 mm\"", "x_vmax = \"0 mm\"", "valves.lcu.x_vmax", "a length > 0"),
        ("c_d21 = 0.69", "c_d21 = 1.2", "valves.lcu.c_d21", "in (0, 1]"),
        ("c_d12 = 0.64", "c_d12 = 0", "valves.lcu.c_d12", "in (0, 1]"),
        ("mass = \"27 kg\"", "mass = \"-27 kg\"", "rod.mass", "a mass > 0"),
        ("speed = \"600 rpm\"", "speed = \"0 rpm\"", "pumps.speed", "> 0"),
        ("displacement = \"4.0 cm^3/rev\"", "displacement = \"-4 cm^3/rev\"", "pumps.pump[1].displacement", "> 0"),
        ("pump_line = \"1.5e-4 m^3\"", "pump_line = 0", "volumes.pump_line", "a volume > 0"),
        ("period = \"1 ms\"", "period = \"0 ms\"", "controller.period", "a duration > 0"),
        ("K_v = \"2.75 1/s\"", "K_v = \"-2.75 1/s\"", "controller.K_v", "a rate > 0"),
        ("p_set = \"125 bar\"", "p_set = \"-1 bar\"", "relief.p_set", "a pressure > 0"),
        ("pressure = \"0 bar\"", "pressure = \"-0.5 bar\"", "tank.pressure", "a pressure >= 0"),
        ("V_hold = \"5 V\"", "V_hold = \"30 V\"", "boosters.V_hold", "V_peak"),
        (
            "max = \"250 bar\"\nsignal = \"4-20 mA\"\nresponse_time = \"1 ms\"\n\n[[sensors]]\nname = \"p_B\"",
            "max = \"-1 bar\"\nsignal = \"4-20 mA\"\nresponse_time = \"1 ms\"\n\n[[sensors]]\nname = \"p_B\"",
            "sensors[0].max",
            "above min",
        ),
    ];
    for (from, to, key, requirement) in cases {
        let t = edited(from, to);
        let first = to.lines().next().unwrap();
        let (e, msg) = error_at(&t, line_of(&t, first), key);
        assert!(matches!(e, FileError::NonPhysical { .. }), "{msg}");
        assert!(msg.contains(requirement), "{key}: {msg}");
    }
}

#[test]
fn relief_must_be_above_tank_pressure() {
    let t = edited("pressure = \"0 bar\"", "pressure = \"130 bar\"");
    let (_, msg) = error_at(&t, line_of(&t, "p_set ="), "relief.p_set");
    assert!(msg.contains("130 bar"), "{msg}");
}

#[test]
fn regenerating_area_must_leave_a_positive_area() {
    // FD pushes with A_A + A_C − A_D: A_D ≥ 22.51 cm² leaves none.
    let t = edited("A_D = \"13.44 cm^2\"", "A_D = \"23 cm^2\"");
    let (e, msg) = error_at(&t, line_of(&t, "A_D ="), "cylinder.A_D");
    assert!(matches!(e, FileError::NonPhysical { .. }));
    assert!(msg.contains("A_A + A_C") && msg.contains("FD"), "{msg}");
}

#[test]
fn pump_leakage_exactly_one_form() {
    let coeff =
        "leakage_coefficient = \"0 m^3/(s*Pa)\"   # ASSUMPTION (curves not available)\n\n[[pumps.pump]]\nname = \"P3\"";
    // A table instead of the coefficient.
    let t = edited(
        coeff,
        &coeff.replace(
            "leakage_coefficient = \"0 m^3/(s*Pa)\"",
            "leakage_table = [[\"10 bar\", \"0.1 L/min\"], [\"100 bar\", \"1.2 L/min\"]]",
        ),
    );
    let rf = parse_text(&t).unwrap();
    match &rf.rig.pump.pumps[1].leakage {
        PumpLeakage::Table(p) => {
            assert_eq!(p.len(), 2);
            assert_eq!(p[0].0, 10e5);
            assert!((p[1].1 - 1.2e-3 / 60.0).abs() < 1e-18);
        }
        other => panic!("{other:?}"),
    }
    // Both.
    let t = edited(
        coeff,
        &coeff.replace(
            "# ASSUMPTION (curves not available)",
            "\nleakage_table = [[\"10 bar\", \"0.1 L/min\"], [\"100 bar\", \"1 L/min\"]]",
        ),
    );
    let (_, msg) = error_at(&t, line_of(&t, "\nleakage_table = [[") + 1, "pumps.pump[1].leakage_table");
    assert!(msg.contains("exactly one"), "{msg}");
    // Neither.
    let t = edited(coeff, &coeff.replace("leakage_coefficient = \"0 m^3/(s*Pa)\"", ""));
    let (e, _) = error_at(&t, line_of(&t, "name = \"P2\"") - 1, "pumps.pump[1].leakage_coefficient");
    assert!(matches!(e, FileError::Missing { .. }));
    // Unsorted, negative, too short, malformed.
    let table = |rows: &str| {
        edited(
            coeff,
            &coeff.replace("leakage_coefficient = \"0 m^3/(s*Pa)\"", &format!("leakage_table = [\n{rows}\n]")),
        )
    };
    let t = table("  [\"50 bar\", \"0.5 L/min\"],\n  [\"10 bar\", \"0.1 L/min\"],");
    let (e, msg) = error_at(&t, line_of(&t, "  [\"10 bar\""), "pumps.pump[1].leakage_table[1]");
    assert!(matches!(e, FileError::NonPhysical { .. }) && msg.contains("increasing"), "{msg}");
    let t = table("  [\"10 bar\", \"0.1 L/min\"],\n  [\"50 bar\", \"-0.5 L/min\"],");
    let (_, msg) = error_at(&t, line_of(&t, "  [\"50 bar\""), "pumps.pump[1].leakage_table[1]");
    assert!(msg.contains("a volume flow >= 0"), "{msg}");
    let t = table("  [\"-10 bar\", \"0.1 L/min\"],\n  [\"50 bar\", \"0.5 L/min\"],");
    error_at(&t, line_of(&t, "  [\"-10 bar\""), "pumps.pump[1].leakage_table[0]");
    let t = table("  [\"10 bar\", \"0.1 L/min\"],");
    let (_, msg) = error_at(&t, line_of(&t, "\nleakage_table = [") + 1, "pumps.pump[1].leakage_table");
    assert!(msg.contains("at least 2") && !msg.contains('\n'), "{msg}");
    let t = table("  [\"10 bar\"],\n  [\"50 bar\", \"0.5 L/min\"],");
    error_at(&t, line_of(&t, "  [\"10 bar\"]"), "pumps.pump[1].leakage_table[0]");
    let t = table("  [\"10 bar\", \"0.1 bar\"],\n  [\"50 bar\", \"0.5 L/min\"],");
    let (_, msg) = error_at(&t, line_of(&t, "  [\"10 bar\""), "pumps.pump[1].leakage_table[0]");
    assert!(msg.contains("expected a volume flow"), "{msg}");
}

#[test]
fn pump_count_and_names() {
    let third = "[[pumps.pump]]\nname = \"P3\"\ndisplacement = \"6.0 cm^3/rev\"\nleakage_coefficient = \"0 m^3/(s*Pa)\"   # ASSUMPTION (curves not available)\n";
    let t = edited(third, "");
    let (_, msg) = error_at(&t, line_of(&t, "[[pumps.pump]]"), "pumps.pump");
    assert!(msg.contains("3 [[pumps.pump]] entries") && msg.contains("got 2 entries"), "{msg}");
    let t = edited("name = \"P2\"", "name = \"P7\"");
    let (_, msg) = error_at(&t, line_of(&t, "name = \"P7\""), "pumps.pump[1].name");
    assert!(msg.contains("\"P2\""), "{msg}");
    let t = edited("suction = \"tank\"", "suction = \"sump\"");
    let (_, msg) = error_at(&t, line_of(&t, "suction ="), "pumps.suction");
    assert!(msg.contains("\"tank\", \"atmosphere\""), "{msg}");
    let t = edited("suction = \"tank\"", "suction = \"atmosphere\"");
    assert_eq!(parse_text(&t).unwrap().rig.pump.suction, PumpSuction::Atmosphere);
}

#[test]
fn valve_overrides_apply_to_one_valve() {
    let t =
        format!("{UFSC}\n[valves.V_RB]\nc_d12 = 0.70\nt_SOD = \"12 ms\"\n\n[valves.1V2]\nomega_on = \"250 rad/s\"\n");
    let rf = parse_text(&t).unwrap();
    let r = &rf.rig;
    assert_eq!(r.valve(Valve::RB).c_d12, 0.70);
    assert_eq!(r.valve(Valve::RB).t_sod, 0.012);
    assert_eq!(r.valve(Valve::RB).c_d21, 0.69);
    assert!(!r.valve(Valve::RB).normally_open);
    assert_eq!(r.valve(Valve::PA).c_d12, 0.64);
    assert_eq!(r.valve(Valve::P2).omega_on, 250.0);
    assert!(r.valve(Valve::P2).normally_open);
    assert_eq!(r.valve(Valve::P2).t_sod, 0.067);
    assert_eq!(r.valve(Valve::P1).omega_on, 206.9);
    // Overrides are validated like the family.
    let t = format!("{UFSC}\n[valves.1V2]\nc_d12 = 1.5\n");
    error_at(&t, line_of(&t, "c_d12 = 1.5"), "valves.1V2.c_d12");
}

#[test]
fn dynamic_check_valve_needs_omega_and_zeta() {
    let t = edited(
        "dynamic = false                    # the documented",
        "dynamic = true                    # the documented",
    );
    let rf = parse_text(&t).unwrap();
    assert_eq!(rf.rig.pump_check.dynamic, Some((314.15, 0.7)));
    let t = edited("dynamic = false                    # ASSUMPTION: static", "dynamic = true");
    let (e, msg) = error_at(&t, line_of(&t, "[check_valves.anticavitation]"), "check_valves.anticavitation.omega");
    assert!(matches!(e, FileError::Missing { .. }) && msg.contains("dynamic = true"), "{msg}");
    let t = edited("dynamic = false                    # ASSUMPTION: static", "dynamic = \"no\"");
    let (_, msg) = error_at(&t, line_of(&t, "dynamic = \"no\""), "check_valves.anticavitation.dynamic");
    assert!(msg.contains("true or false"), "{msg}");
}

#[test]
fn controller_words_and_durations() {
    let t = edited("dT_min = \"auto\"", "dT_min = \"144 ms\"");
    let t = t.replacen("dT_v = \"static\"", "dT_v = \"0.5 s\"", 1);
    let t = t.replacen(
        "[controller.delay.pump]            # t_dsp added to the pump valves' edges\nopening = \"auto\"\nclosing = \"auto\"",
        "[controller.delay.pump]\nopening = 0\nclosing = \"37 ms\"",
        1,
    );
    let c = parse_text(&t).unwrap().rig.controller;
    assert_eq!(c.dt_min, Some(0.144));
    assert_eq!(c.dt_v, Some(0.5));
    assert_eq!(c.pump_delay.opening, Some(0.0));
    assert_eq!(c.pump_delay.closing, Some(0.037));
    assert_eq!(c.lcu_delay.opening, None);

    let t = edited("dT_min = \"auto\"", "dT_min = \"sometimes\"");
    let (e, msg) = error_at(&t, line_of(&t, "dT_min ="), "controller.dT_min");
    assert!(matches!(e, FileError::Invalid { .. }));
    assert!(msg.contains("expected \"auto\" or a duration"), "{msg}");
    let t = edited("dT_v = \"static\"", "dT_v = \"auto\"");
    let (_, msg) = error_at(&t, line_of(&t, "dT_v ="), "controller.dT_v");
    assert!(msg.contains("\"static\""), "{msg}");
    let t = edited("dT_min = \"auto\"", "dT_min = \"-1 ms\"");
    error_at(&t, line_of(&t, "dT_min ="), "controller.dT_min");
}

#[test]
fn sensors_names_duplicates_and_inline_form() {
    let t = edited("name = \"p_C\"", "name = \"p_B\"");
    let (e, msg) = error_at(&t, line_of(&t, "name = \"p_B\"\ntransmitter = \"IFM PU5401\"\nmin = \"0 bar\"\nmax = \"250 bar\"\nsignal = \"4-20 mA\"\nresponse_time = \"1 ms\"\n\n[[sensors]]\nname = \"p_D\""), "sensors[2].name");
    assert!(matches!(e, FileError::DuplicateSensor { .. }));
    assert!(msg.contains(&format!("first defined at line {}", line_of(&t, "name = \"p_B\""))), "{msg}");

    let t = edited("name = \"p_C\"", "name = \"p_Q\"");
    let (_, msg) = error_at(&t, line_of(&t, "p_Q"), "sensors[2].name");
    assert!(msg.contains("\"p_A\"") && msg.contains("\"n_p\""), "{msg}");

    let t = edited("signal = \"0-10 V\"", "signal = \"0-5 V\"");
    error_at(&t, line_of(&t, "0-5 V"), "sensors[9].signal");

    // Sensors may also be an array of inline tables.
    let start = UFSC.find("[[sensors]]").unwrap();
    let t = format!(
        "sensors = [\n  {{ name = \"x\", transmitter = \"Balluff BTL5\", min = \"0 mm\", max = \"200 mm\", signal = \"0-10 V\" }},\n  {{ name = \"p_A\", transmitter = \"IFM PU5401\", min = 0, max = \"250 bar\", colour = 1 }},\n]\n{}",
        &UFSC[..start]
    );
    let (_, _) = error_at(&t, line_of(&t, "colour"), "sensors[1].colour");
    let t = t.replace(", colour = 1", "");
    let rf = parse_text(&t).unwrap();
    assert_eq!(rf.sensors.len(), 2);
    assert_eq!(rf.sensor("x").unwrap().max, 0.2);
    assert_eq!(rf.sensor("p_A").unwrap().signal, None);
}

#[test]
fn wrong_shapes() {
    let t = format!("rod = 27\n{}", edited("[rod]\nmass = \"27 kg\"", ""));
    let (_, msg) = error_at(&t, line_of(&t, "rod = 27"), "rod");
    assert!(msg.contains("a table [rod]"), "{msg}");
    let t = edited("name = \"ufsc-deha\"", "name = 7");
    error_at(&t, line_of(&t, "name = 7"), "rig.name");
    let t = edited("name = \"ufsc-deha\"", "name = \"  \"");
    error_at(&t, line_of(&t, "name = \"  \""), "rig.name");
}

#[test]
fn virtual_twin_is_relative_to_the_rig_file() {
    let t = edited("virtual_twin = \"virtual/ufsc-deha.toml\"", "virtual_twin = \"twins/v.toml\"");
    let rf = parse(&t, Path::new("/lab/rigs/r.toml")).unwrap();
    assert_eq!(rf.virtual_twin.as_deref(), Some(Path::new("/lab/rigs/twins/v.toml")));

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("r.toml");
    std::fs::write(&path, &t).unwrap();
    // A rig file copied away from its twin still loads: only a simulated run needs it.
    let rf = load(&path).expect("a missing twin is no error on loading");
    let e = rf.require_virtual_twin().expect_err("twin does not exist");
    let loc = e.location().unwrap();
    assert_eq!((loc.line, loc.key.as_str()), (line_of(&t, "virtual_twin ="), "rig.virtual_twin"));
    assert!(e.to_string().contains("twins/v.toml"), "names the path tried: {e}");
    std::fs::create_dir(dir.path().join("twins")).unwrap();
    std::fs::write(dir.path().join("twins/v.toml"), "").unwrap();
    let rf = load(&path).unwrap();
    assert_eq!(rf.require_virtual_twin().unwrap(), dir.path().join("twins/v.toml"));
}

#[test]
fn a_rig_without_a_twin_says_which_key_a_simulated_run_needs() {
    let t = edited("virtual_twin = \"virtual/ufsc-deha.toml\"", "");
    let rf = parse(&t, Path::new("/lab/rigs/r.toml")).unwrap();
    let e = rf.require_virtual_twin().expect_err("no twin");
    let loc = e.location().unwrap();
    assert_eq!((loc.line, loc.key.as_str()), (line_of(&t, "[rig]"), "rig.virtual_twin"));
    assert!(e.to_string().contains("--virtual-rig"), "{e}");
}

#[test]
fn unreadable_file_is_an_io_error() {
    let e = load(Path::new("/nonexistent/rig.toml")).expect_err("no file");
    assert!(matches!(e, FileError::Io { .. }));
    assert!(e.to_string().starts_with("/nonexistent/rig.toml: cannot read"), "{e}");
    assert!(e.location().is_none());
}

#[test]
fn empty_file_reports_the_first_missing_section() {
    let e = parse_text("").expect_err("empty");
    assert!(matches!(e, FileError::Missing { .. }), "{e}");
    assert_eq!(e.location().unwrap().key, "rig");
}
