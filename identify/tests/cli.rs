//! End-to-end tests of the `identify` binary: outputs (one JSON object on stdout,
//! PNG plot, rig write-back with comments kept) and bad input (exit 2 with a message
//! naming the file and field, never a panic).

mod common;

use assert_cmd::Command;
use common::*;
use predicates::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_identify"))
}

fn friction() -> &'static Trace {
    static T: OnceLock<Trace> = OnceLock::new();
    T.get_or_init(|| friction_trace(&truth_a()))
}

fn write_friction(dir: &Path, name: &str, f: impl Fn(usize, &mut Vec<f64>)) -> PathBuf {
    let p = dir.join(name);
    friction().write(&p, 7, "friction-map", f);
    p
}

fn rig_copy(dir: &Path) -> PathBuf {
    let p = dir.join("rig.toml");
    std::fs::write(&p, rig_text().replace("virtual_twin = \"virtual/ufsc-deha.toml\"", "")).unwrap();
    p
}

#[test]
fn friction_json_plot_and_write_rig() {
    let dir = tempfile::tempdir().unwrap();
    let rec = write_friction(dir.path(), "f.mcap", |_, _| {});
    let rig = rig_copy(dir.path());
    let png = dir.path().join("f.png");
    let out = bin()
        .args(["friction", rec.to_str().unwrap(), "--json", "--plot", png.to_str().unwrap(), "--write-rig"])
        .arg(&rig)
        .assert()
        .success()
        .stderr(predicate::str::contains("positive direction"))
        .stderr(predicate::str::contains("friction.positive.F_S: \"798.96 N\" ->"))
        .get_output()
        .clone();
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(stdout.trim().lines().count(), 1, "exactly one line of JSON: {stdout}");
    let j: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let fs = j["positive"]["F_S"].as_f64().unwrap();
    assert!((fs - 798.96).abs() < 0.03 * 798.96, "{fs}");
    assert!(j["negative"]["stderr"]["v_s"].as_f64().unwrap() > 0.0);
    assert_eq!(j["points"].as_u64().unwrap(), 2 * FRICTION_SPEEDS.len() as u64);
    assert!(j["rmse"].as_f64().unwrap() > 0.0);
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let text = std::fs::read_to_string(&rig).unwrap();
    assert!(text.contains("# LuGre friction, one set per direction of motion."), "comments kept");
    assert!(!text.contains("F_S = \"798.96 N\""), "positive F_S replaced");
    // The written rig is valid and holds the fitted value.
    let rf = config::rigfile::load(&rig).unwrap();
    assert!((rf.rig.friction.positive.f_s - fs).abs() < 0.01);
    assert_eq!(rf.rig.cylinder.areas, model::rig::reference::ufsc().cylinder.areas, "other keys untouched");
}

#[test]
fn rig_option_wins_over_the_attachment() {
    let dir = tempfile::tempdir().unwrap();
    let rec = write_friction(dir.path(), "f.mcap", |_, _| {});
    let rig = dir.path().join("big.toml");
    // All areas doubled: every force doubles.
    let text = rig_text()
        .replace("virtual_twin = \"virtual/ufsc-deha.toml\"", "")
        .replace("\"15.44 cm^2\"", "\"30.88 cm^2\"")
        .replace("\"11.02 cm^2\"", "\"22.04 cm^2\"")
        .replace("\"7.07 cm^2\"", "\"14.14 cm^2\"")
        .replace("\"13.44 cm^2\"", "\"26.88 cm^2\"");
    std::fs::write(&rig, text).unwrap();
    let out = bin().args(["friction", rec.to_str().unwrap(), "--json", "--rig"]).arg(&rig).assert().success();
    let j: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let fs = j["positive"]["F_S"].as_f64().unwrap();
    assert!((fs / 798.96 - 2.0).abs() < 0.06, "F_S with doubled areas {fs}");
}

#[test]
fn no_phase_events_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut t = friction().clone();
    t.events.clear();
    let p = dir.path().join("pos.mcap");
    t.write(&p, 1, "position-step", |_, _| {});
    bin()
        .args(["friction", p.to_str().unwrap()])
        .assert()
        .code(2)
        .stdout("")
        .stderr(predicate::str::contains("pos.mcap"))
        .stderr(predicate::str::contains("no measurement window of experiment \"friction\""))
        .stderr(predicate::str::contains("panicked").not());
}

#[test]
fn wrong_experiment_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_friction(dir.path(), "f.mcap", |_, _| {});
    bin()
        .args(["pump-leakage", p.to_str().unwrap(), "--json"])
        .assert()
        .code(2)
        .stdout("")
        .stderr(predicate::str::contains("\"pump-leakage\"").and(predicate::str::contains("friction")));
}

#[test]
fn missing_channel_names_the_channel() {
    let dir = tempfile::tempdir().unwrap();
    let mut t = friction().clone();
    t.channels.remove(2);
    t.models.remove(2);
    for r in t.values.iter_mut() {
        r.remove(2);
    }
    let p = dir.path().join("nopc.mcap");
    t.write(&p, 1, "friction-map", |_, _| {});
    bin()
        .args(["friction", p.to_str().unwrap()])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("p_C"))
        .stderr(predicate::str::contains("nopc.mcap"));
}

#[test]
fn truncated_and_missing_files_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_friction(dir.path(), "f.mcap", |_, _| {});
    let bytes = std::fs::read(&p).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    bin().args(["friction", cut.to_str().unwrap()]).assert().code(2).stderr(predicate::str::contains("cut.mcap"));
    bin().args(["friction", "/nonexistent/x.mcap"]).assert().code(2).stderr(predicate::str::contains("x.mcap"));
    bin()
        .args(["friction", p.to_str().unwrap(), "--rig", "/nonexistent/r.toml"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("r.toml"));
}

#[test]
fn constant_and_nan_signals_never_give_a_fit() {
    let dir = tempfile::tempdir().unwrap();
    // Position stuck (constant): no window moves.
    let p = write_friction(dir.path(), "stuck.mcap", |_, r| r[4] = 0.1);
    bin()
        .args(["friction", p.to_str().unwrap()])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("does not move"))
        .stderr(predicate::str::contains("at t = "));
    // Every pressure NaN (sensor fault): the writer omits the fields.
    let p = write_friction(dir.path(), "nan.mcap", |_, r| r[0] = f64::NAN);
    bin().args(["friction", p.to_str().unwrap()]).assert().code(2).stderr(predicate::str::contains("p_A"));
    // NaN in part of one window: those samples are left out with a warning.
    let start = friction().events[0].0;
    let p = write_friction(dir.path(), "somenan.mcap", move |i, r| {
        if i >= start && i < start + 30 {
            r[1] = f64::NAN;
        }
    });
    bin()
        .args(["friction", p.to_str().unwrap()])
        .assert()
        .success()
        .stderr(predicate::str::contains("30 samples with a missing value left out"));
}

#[test]
fn flow_leakage_and_timing_json() {
    let dir = tempfile::tempdir().unwrap();
    let truth = truth_a();
    let rig = rig_copy(dir.path());
    let p = dir.path().join("q.mcap");
    flow_trace(&truth, &[model::rig::Valve::PA]).write(&p, 1, "flow-coefficient", |_, _| {});
    let out = bin()
        .args(["flow-coefficient", p.to_str().unwrap(), "--json", "--plot"])
        .arg(dir.path().join("q.png"))
        .arg("--write-rig")
        .arg(&rig)
        .assert()
        .success();
    let j: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let k = j["valves"]["V_PA"]["k_v_12"].as_f64().unwrap();
    assert!((k / truth.valve(model::rig::Valve::PA).k_v(true, 870.0) - 1.0).abs() < 0.02);
    assert!(j["valves"]["V_PA"]["stderr_21"].as_f64().unwrap() > 0.0);
    let text = std::fs::read_to_string(&rig).unwrap();
    assert!(text.contains("[valves.V_PA]") && text.contains("c_d12 = 0.64"), "{text}");

    let p = dir.path().join("l.mcap");
    leakage_trace(&truth, &[0], &model::rig::reference::ufsc()).write(&p, 1, "pump-leakage", |_, _| {});
    let out = bin()
        .args(["pump-leakage", p.to_str().unwrap(), "--json", "--table", "--plot"])
        .arg(dir.path().join("l.png"))
        .arg("--write-rig")
        .arg(&rig)
        .assert()
        .success();
    let j: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let d = j["pumps"]["1"]["D"].as_f64().unwrap();
    assert!((d / 2.5e-6 - 1.0).abs() < 0.01, "{d}");
    assert_eq!(j["pumps"]["1"]["eta_v"].as_array().unwrap().len(), LEAK_PRESSURES.len());
    let rf = config::rigfile::load(&rig).unwrap();
    assert!(
        matches!(rf.rig.pump.pumps[0].leakage, model::rig::PumpLeakage::Table(ref t) if t.len() == LEAK_PRESSURES.len())
    );

    let p = dir.path().join("t.mcap");
    timing_trace(&truth, &[model::rig::Valve::PA], 2).0.write(&p, 1, "valve-timing", |_, _| {});
    let out = bin()
        .args(["valve-timing", p.to_str().unwrap(), "--json", "--plot"])
        .arg(dir.path().join("t.png"))
        .assert()
        .success()
        .stderr(predicate::str::contains("thresholds 10 %"));
    let j: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    assert_eq!(j["valves"]["V_PA"]["t_SOD"]["n"].as_u64(), Some(2));
    for f in ["q.png", "l.png", "t.png"] {
        assert_eq!(&std::fs::read(dir.path().join(f)).unwrap()[1..4], b"PNG");
    }
}

#[test]
fn a_recording_without_a_tare_phase_says_its_offsets_were_not_removed() {
    let dir = tempfile::tempdir().unwrap();
    let rec = write_friction(dir.path(), "f.mcap", |_, _| {});
    let out = bin()
        .args(["friction", rec.to_str().unwrap(), "--json"])
        .assert()
        .success()
        .stderr(predicate::str::contains(format!("note: {}", identify::tare::NO_TARE)))
        .get_output()
        .clone();
    let j: serde_json::Value = serde_json::from_str(String::from_utf8(out.stdout).unwrap().trim()).unwrap();
    assert_eq!(j["tare"]["note"], identify::tare::NO_TARE);
    assert!(j["tare"]["phase"].is_null());
}
