//! The third virtual truth, with structural mismatch (`rigs/virtual/mismatch-deha.toml`,
//! "truth C"): a short closed-loop run on it works end to end, its transmitters'
//! offsets show in the recording, and a rig file given with `--rig` that has an
//! `[imperfections]` table is rejected with the file and the key.

mod common;

use common::{daq, ufsc, workspace_root};
use predicates::str::contains;
use recording::{EventKind, Recording};

/// A 20 mm step with the reference experiments' controller (dT_min = 144 ms). With
/// the rig's default dT_min ("auto", shorter than the pump valves' energise delay plus
/// motion) this bench can stall on such a step: the rod sticks (F_S = 740 N) and the
/// selector then alternates between two neighbouring entries faster than the pump
/// valves close, so no pump ever delivers — a limit cycle of controller and truth C,
/// not what this test is about.
const SHORT: &str = r#"
kind = "position"
name = "short-step"
duration = "3 s"
[initial]
x = "50 mm"
[[reference]]
hold = { duration = "0.5 s" }
[[reference]]
step = { to = "70 mm" }
[[reference]]
hold = { duration = "2.5 s" }
[controller]
K_p = 1
K_i = "0 1/s"
dT_min = "144 ms"
"#;

#[test]
fn a_short_position_run_on_truth_c_follows_the_step_and_reads_the_position_offset() {
    let dir = tempfile::tempdir().unwrap();
    let exp = dir.path().join("short.toml");
    std::fs::write(&exp, SHORT).unwrap();
    let out = dir.path().join("c.mcap");
    daq()
        .args(["run", "--rig"])
        .arg(ufsc())
        .arg("--virtual-rig")
        .arg(workspace_root().join("rigs/virtual/mismatch-deha.toml"))
        .arg("--experiment")
        .arg(&exp)
        .arg("--out")
        .arg(&out)
        .args(["--speed", "max", "--seed", "1"])
        .assert()
        .success()
        .stderr(contains("3000 samples"))
        .stderr(contains("0 trip(s)"));
    let rec = Recording::open(&out).unwrap();
    assert!(rec.complete);
    assert!(!rec.events.iter().any(|e| e.kind == EventKind::Trip), "{:?}", rec.events);
    let x = rec.sensors.require("x").unwrap();
    // At rest before the step the transmitter reads the true 50 mm plus its 0.1 mm
    // zero offset (noise 5 µm: the mean of 400 samples is within 1 µm).
    let rest: f64 = x[..400].iter().sum::<f64>() / 400.0;
    assert!((rest - 0.0501).abs() < 5e-6, "x at rest {rest}");
    let end: f64 = x[2900..].iter().sum::<f64>() / 100.0;
    assert!((end - 0.0701).abs() < 3e-3, "x after the step {end}");
    // The virtual rig is attached: the truth with its imperfections.
    let truth = rec.attachment("virtual-rig.toml").expect("virtual-rig.toml attached");
    assert!(String::from_utf8_lossy(&truth.data).contains("[imperfections.entrained_air]"));
}

#[test]
fn a_rig_file_with_imperfections_is_rejected_naming_the_file_and_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("with-air.toml");
    let text = std::fs::read_to_string(ufsc()).unwrap()
        + "\n[imperfections.entrained_air]\nfree_air_fraction = \"0.5 %\"\npolytropic_exponent = 1.4\n";
    std::fs::write(&rig, &text).unwrap();
    let line = text.lines().position(|l| l.starts_with("[imperfections")).unwrap() + 1;
    let rejected = |args: &[&str]| {
        let out = daq().args(args).arg(&rig).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(err.contains(&format!("with-air.toml:{line}: key imperfections")), "{err}");
        assert!(err.contains("virtual rig"), "{err}");
    };
    rejected(&["rig", "check"]);
    let exp = workspace_root().join("experiments/position-noload.toml");
    let out = dir.path().join("x.mcap");
    let out = daq()
        .args(["run", "--speed", "max", "--experiment"])
        .arg(&exp)
        .arg("--out")
        .arg(&out)
        .arg("--virtual-rig")
        .arg(workspace_root().join("rigs/virtual/mismatch-deha.toml"))
        .arg("--rig")
        .arg(&rig)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("key imperfections"), "{err}");
}
