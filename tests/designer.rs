//! A designer's flow with the built binaries: size the source's case study, write the
//! rig file, and check it with the daemon's own tools — `daq rig check` accepts it and
//! `daq rig velocities` lists exactly the velocities the design report promised.

use end_to_end::{command, daq, run_json, run_ok};
use serde_json::Value;

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array().expect("a list").iter().map(|x| x.as_f64().expect("a number")).collect()
}

#[test]
fn a_sized_actuator_is_a_rig_file_the_daemon_accepts_with_the_promised_velocities() {
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("case-study.toml");
    let report = run_json(
        command("design").args(["size", "design/examples/case-study.toml", "--json", "--write-rig"]).arg(&rig),
        "design size --write-rig",
    );
    let promised = numbers(&report["velocities"]);
    assert_eq!(promised.len(), 43);

    let (out, _) = run_ok(daq().args(["rig", "check"]).arg(&rig), "daq rig check on the designed rig");
    assert!(out.contains("ok"), "{out}");
    let listed = run_json(daq().args(["rig", "velocities"]).arg(&rig).arg("--json"), "daq rig velocities");
    let listed: Vec<f64> =
        listed["velocities"].as_array().unwrap().iter().map(|e| e["velocity"].as_f64().unwrap()).collect();
    assert_eq!(listed, promised, "the daemon's velocity set of the written rig is the report's");

    // The areas written are the report's, as the rig parser reads them back.
    let rf = config::rigfile::load(&rig).unwrap();
    let a = &report["areas"];
    for (got, key) in rf.rig.cylinder.areas.into_iter().zip(["A_A", "A_B", "A_C", "A_D"]) {
        assert!((got - a[key].as_f64().unwrap()).abs() <= 1e-12, "{key}: {got} against {}", a[key]);
    }
}
