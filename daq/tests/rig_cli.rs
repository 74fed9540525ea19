//! End-to-end tests of `daq rig check|velocities` on the documented rig and on
//! broken copies of it.

mod common;

use common::{daq, ufsc};
use std::path::{Path, PathBuf};

/// Write the UFSC rig with one exact text replaced into `dir`, return its path and the
/// 1-based line of `to` in it.
fn broken_copy(dir: &Path, from: &str, to: &str) -> (PathBuf, usize) {
    let text = std::fs::read_to_string(ufsc()).unwrap();
    assert_eq!(text.matches(from).count(), 1, "{from:?}");
    let text = text.replacen(from, to, 1);
    let line = match to.lines().next().filter(|l| !l.is_empty()) {
        Some(first) => text[..text.find(first).unwrap()].matches('\n').count() + 1,
        None => 0,
    };
    let path = dir.join("broken.toml");
    std::fs::write(&path, text).unwrap();
    (path, line)
}

/// Run `daq rig check` on a broken copy; expect exit 2 and return stderr.
fn check_fails(path: &Path) -> String {
    let out = daq().args(["rig", "check"]).arg(path).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(out.stdout.is_empty(), "{out:?}");
    String::from_utf8(out.stderr).unwrap()
}

#[test]
fn check_accepts_the_documented_rig() {
    let out = daq().args(["rig", "check"]).arg(ufsc()).output().unwrap();
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("ufsc-deha"), "{text}");
    assert!(text.contains("15.44"), "{text}");
    assert!(text.contains("43"), "{text}");
    assert!(text.contains("p_A") && text.contains("F_L"), "{text}");
}

#[test]
fn check_rejects_an_unknown_key() {
    let dir = tempfile::tempdir().unwrap();
    let (path, line) = broken_copy(dir.path(), "stroke = \"200 mm\"", "strokes = \"200 mm\"");
    let err = check_fails(&path);
    let want = format!("{}:{line}: key cylinder.strokes: unknown key", path.display());
    assert!(err.contains(&want), "{err}");
}

#[test]
fn check_rejects_a_missing_key() {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = broken_copy(dir.path(), "mass = \"27 kg\"", "");
    let text = std::fs::read_to_string(&path).unwrap();
    let line = text[..text.find("[rod]").unwrap()].matches('\n').count() + 1;
    let err = check_fails(&path);
    let want = format!("{}:{line}: key rod.mass: missing; expected a mass", path.display());
    assert!(err.contains(&want), "{err}");
}

#[test]
fn check_rejects_a_wrong_unit() {
    let dir = tempfile::tempdir().unwrap();
    let (path, line) = broken_copy(dir.path(), "A_A = \"15.44 cm^2\"", "A_A = \"210 bar\"");
    let err = check_fails(&path);
    let want =
        format!("{}:{line}: key cylinder.A_A: expected an area (e.g. \"15.44 cm^2\"), got \"210 bar\"", path.display());
    assert!(err.contains(&want), "{err}");
}

#[test]
fn check_rejects_a_negative_area() {
    let dir = tempfile::tempdir().unwrap();
    let (path, line) = broken_copy(dir.path(), "A_C = \"7.07 cm^2\"", "A_C = \"-7.07 cm^2\"");
    let err = check_fails(&path);
    let want = format!("{}:{line}: key cylinder.A_C: expected an area > 0, got \"-7.07 cm^2\"", path.display());
    assert!(err.contains(&want), "{err}");
}

#[test]
fn check_rejects_a_missing_file() {
    let out = daq().args(["rig", "check", "/nonexistent/rig.toml"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/rig.toml"));
}

#[test]
fn velocities_json_is_the_sorted_set() {
    let out = daq().args(["rig", "velocities", "--json"]).arg(ufsc()).output().unwrap();
    assert!(out.status.success(), "{out:?}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is exactly one JSON object");
    let obj = v.as_object().unwrap();
    assert_eq!(obj.len(), 1);
    let list = obj["velocities"].as_array().unwrap();
    assert_eq!(list.len(), 43);
    let vel: Vec<f64> = list.iter().map(|e| e["velocity"].as_f64().unwrap()).collect();
    assert!(vel.windows(2).all(|w| w[0] <= w[1]), "{vel:?}");
    for (i, e) in list.iter().enumerate() {
        assert_eq!(e["index"].as_u64(), Some(i as u64));
        for k in ["chamber_mode", "pumps"] {
            assert!(e[k].is_string(), "{e}");
        }
        for k in ["area", "flow"] {
            assert!(e[k].as_f64().is_some(), "{e}");
        }
    }
    let max = list.last().unwrap();
    assert_eq!(max["chamber_mode"], "FD");
    assert_eq!(max["pumps"], "P1+P2+P3");
    assert!((max["velocity"].as_f64().unwrap() - 0.1378).abs() < 1e-4, "{max}");
    assert!((max["area"].as_f64().unwrap() - 9.07e-4).abs() < 1e-12, "{max}");
    // 12.5 cm³/rev at 10 rev/s, in m³/s.
    assert!((max["flow"].as_f64().unwrap() - 1.25e-4).abs() < 1e-15, "{max}");
    let stops: Vec<&serde_json::Value> = list.iter().filter(|e| e["chamber_mode"] == "stop").collect();
    assert_eq!(stops.len(), 1);
    assert_eq!(stops[0]["velocity"].as_f64(), Some(0.0));
    assert_eq!(stops[0]["pumps"], "");
    assert_eq!(stops[0]["index"].as_u64(), Some(21));
}

#[test]
fn velocities_table_has_units_and_43_rows() {
    let out = daq().args(["rig", "velocities"]).arg(ufsc()).output().unwrap();
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    for h in ["index", "velocity [m/s]", "mode", "pumps", "area [cm^2]", "flow [L/min]"] {
        assert!(header.contains(h), "{header}");
    }
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 43);
    assert!(rows[42].contains("FD") && rows[42].contains("0.137817"), "{}", rows[42]);
    assert!(rows[21].contains("stop"), "{}", rows[21]);
}

#[test]
fn velocities_on_a_bad_file_exits_2_with_nothing_on_stdout() {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = broken_copy(dir.path(), "density = \"870 kg/m^3\"", "density = \"870 kg/m^4\"");
    let out = daq().args(["rig", "velocities", "--json"]).arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    assert!(String::from_utf8_lossy(&out.stderr).contains("key fluid.density"));
}
