//! End-to-end tests of `daq simulate` (the README quick start) on the documented rig
//! and on a broken rig file.

mod common;

use common::{daq, ufsc};

#[test]
fn no_load_experiment_on_the_documented_rig() {
    let out = daq()
        .args(["simulate", "--rig"])
        .arg(ufsc())
        .args(["--experiment", "position-noload", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let stdout = String::from_utf8(out.stdout).unwrap();
    // Exactly one JSON value on stdout, and it is an object.
    let mut values = serde_json::Deserializer::from_str(&stdout).into_iter::<serde_json::Value>();
    let v = values.next().expect("a JSON object on stdout").expect("valid JSON");
    assert!(values.next().is_none(), "more than one JSON value on stdout: {stdout}");
    assert!(v.is_object(), "{v}");
    assert_eq!(v["experiment"], "position-noload");
    assert_eq!(v["simulated_time"].as_f64(), Some(70.0));

    let steps = v["steps"].as_array().expect("steps array");
    assert_eq!(steps.len(), 4, "{v}");
    for s in steps {
        let settling = s["settling_time"].as_f64().unwrap_or_else(|| panic!("step never settled: {s}"));
        assert!(settling.is_finite(), "{s}");
        let (fin, to) = (s["final_value"].as_f64().unwrap(), s["to"].as_f64().unwrap());
        assert!((fin - to).abs() < 3e-3, "step ends {} m from its target: {s}", fin - to);
    }
    let eta = v["energy"]["efficiency"].as_f64().expect("energy.efficiency");
    assert!(eta > 0.0 && eta < 1.0, "efficiency {eta}");

    // The human summary goes to stderr.
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("position-noload") && stderr.contains("efficiency"), "{stderr}");
}

#[test]
fn bad_rig_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(ufsc()).unwrap();
    let broken = text.replacen("stroke = \"200 mm\"", "strokes = \"200 mm\"", 1);
    assert_ne!(text, broken);
    let path = dir.path().join("broken.toml");
    std::fs::write(&path, broken).unwrap();

    let out = daq().args(["simulate", "--json", "--rig"]).arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(out.stdout.is_empty(), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("broken.toml") && stderr.contains("cylinder.strokes"), "{stderr}");

    let missing = dir.path().join("no-such-rig.toml");
    let out = daq().args(["simulate", "--rig"]).arg(&missing).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
}

#[test]
fn stroke_too_short_for_the_experiment_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(ufsc()).unwrap();
    // The copy lives elsewhere: drop the (relative) virtual-twin reference.
    let text = text.replacen("virtual_twin = ", "# virtual_twin = ", 1);
    let short = text.replacen("stroke = \"200 mm\"", "stroke = \"120 mm\"", 1).replacen("\"197 mm\"", "\"117 mm\"", 1);
    assert_ne!(text, short);
    let path = dir.path().join("short.toml");
    std::fs::write(&path, short).unwrap();

    let out = daq().args(["simulate", "--rig"]).arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("cylinder.stroke"), "{stderr}");
}
