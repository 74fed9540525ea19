//! End-to-end tests of the `validate` command line: recordings are made in the test by
//! the model itself (`validate::simulate`), then the binary is run on them.

use assert_cmd::Command;
use predicates::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use validate::simulate::{model_recording, Variant, SHORT_EXPERIMENT};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn rig_path() -> PathBuf {
    root().join("rigs/ufsc-deha.toml")
}

struct Data {
    _dir: tempfile::TempDir,
    good: PathBuf,
    no_x: PathBuf,
    dir: PathBuf,
}

/// Recordings shared by the tests of this binary (made once).
fn data() -> &'static Data {
    static D: OnceLock<Data> = OnceLock::new();
    D.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let rig = config::rigfile::load(&rig_path()).unwrap();
        let good = dir.path().join("good.mcap");
        model_recording(&good, &rig, SHORT_EXPERIMENT, &Variant::default()).unwrap();
        let no_x = dir.path().join("no-x.mcap");
        let v = Variant { omit_channels: vec!["x".into()], ..Variant::default() };
        model_recording(&no_x, &rig, SHORT_EXPERIMENT, &v).unwrap();
        let d = dir.path().to_path_buf();
        Data { _dir: dir, good, no_x, dir: d }
    })
}

fn validate() -> Command {
    Command::cargo_bin("validate").unwrap()
}

/// A rig file like the documented one with one line replaced.
fn rig_with(dir: &Path, name: &str, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(rig_path()).unwrap();
    assert!(text.contains(from), "{from}");
    // No virtual twin: the copy lives elsewhere.
    let text = text.replace(from, to).replace("virtual_twin = \"virtual/ufsc-deha.toml\"", "");
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn json_has_the_documented_shape_and_passes_with_the_recording_rig() {
    let d = data();
    let th = d.dir.join("ok-thresholds.toml");
    std::fs::write(&th, "[x]\nfit_min = 99\ntube_outside_max = 0.01\n[pressures]\nfit_min = 95\n").unwrap();
    let out = validate()
        .arg(&d.good)
        .arg("--rig")
        .arg(rig_path())
        .arg("--thresholds")
        .arg(&th)
        .arg("--json")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is one JSON object");
    // Signals in report order (position first), as the issue writes them.
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("\"signals\":{\"x\":{\"rmse\""),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert_eq!(v["passed"], 1);
    assert_eq!(v["failed"], 0);
    let f = &v["files"][0];
    assert_eq!(f["mode"], "closed-loop");
    assert_eq!(f["file"], d.good.display().to_string());
    for s in ["x", "p_A", "p_B", "p_C", "p_D", "p_1", "p_2", "p_3", "p_S"] {
        for k in ["rmse", "fit", "max_abs", "tube_outside"] {
            assert!(f["signals"][s].get(k).is_some(), "signals.{s}.{k} missing: {}", f["signals"]);
        }
    }
    assert!(f["signals"]["x"]["fit"].as_f64().unwrap() > 99.0);
    let steps = f["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 2);
    for k in ["t", "start_delay", "settling_time", "overshoot", "steady_state_error"] {
        assert!(steps[0].get(k).is_some(), "steps[0].{k}");
    }
    assert!((steps[0]["t"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    for valve in ["V_PA", "V_RA", "V_PB", "V_RB", "V_PC", "V_RC", "V_PD", "V_RD", "1V1", "1V2", "1V3"] {
        assert!(f["valve_switchings"][valve]["bench"].is_u64(), "{valve}");
        assert!(f["valve_switchings"][valve]["model"].is_u64(), "{valve}");
    }
    for who in ["bench", "model"] {
        for k in ["E_in", "E_out", "E_diss", "eta"] {
            assert!(f["energy"][who][k].is_f64(), "energy.{who}.{k}");
        }
    }
    assert_eq!(f["violations"].as_array().unwrap().len(), 0);
    assert!(String::from_utf8_lossy(&out.stderr).trim_end().ends_with("1 passed, 0 failed"));
}

#[test]
fn a_wrong_rig_fails_the_thresholds_naming_signals_and_metrics() {
    let d = data();
    let dir = tempfile::tempdir().unwrap();
    // Areas swapped (A_A ↔ A_B), friction ×3, valve delays ×2.
    let text = std::fs::read_to_string(rig_path()).unwrap();
    let text = text
        .replace("A_A = \"15.44 cm^2\"", "A_A = \"11.02 cm^2\"")
        .replace("A_B = \"11.02 cm^2\"", "A_B = \"15.44 cm^2\"")
        .replace("F_C = \"270.72 N\"", "F_C = \"812.16 N\"")
        .replace("F_S = \"798.96 N\"", "F_S = \"2396.88 N\"")
        .replace("F_C = \"124.67 N\"", "F_C = \"374.01 N\"")
        .replace("F_S = \"763.26 N\"", "F_S = \"2289.78 N\"")
        .replace("t_SOD = \"10 ms\"", "t_SOD = \"20 ms\"")
        .replace("t_SCD = \"9 ms\"", "t_SCD = \"18 ms\"")
        .replace("virtual_twin = \"virtual/ufsc-deha.toml\"", "");
    let wrong = dir.path().join("wrong.toml");
    std::fs::write(&wrong, text).unwrap();
    let th = dir.path().join("t.toml");
    std::fs::write(
        &th,
        "[x]\nfit_min = 99\nrmse_max = \"0.5 mm\"\n[pressures]\nfit_min = 95\n[steps]\nsettling_time_diff_max = \"50 ms\"\n",
    )
    .unwrap();
    // Two files (the same recording twice): the last line is the summary.
    let out =
        validate().arg(&d.good).arg(&d.good).arg("--rig").arg(&wrong).arg("--thresholds").arg(&th).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(stdout.trim_end().lines().last(), Some("0 passed, 2 failed"), "{stdout}");
    assert!(stdout.contains("violated: x: fit"), "{stdout}");
    assert!(stdout.contains("fit_min"), "{stdout}");
    assert!(stdout.contains("violated: p_A: fit") || stdout.contains("violated: p_B: fit"), "{stdout}");
    // And the same thresholds pass with the right rig.
    validate().arg(&d.good).arg("--rig").arg(rig_path()).arg("--thresholds").arg(&th).assert().code(0);
}

#[test]
fn missing_position_channel_is_bad_input_naming_file_and_field() {
    let d = data();
    validate()
        .arg(&d.no_x)
        .arg("--rig")
        .arg(rig_path())
        .assert()
        .code(2)
        .stderr(predicate::str::contains("no-x.mcap").and(predicate::str::contains("/bench/sensors.x")))
        .stderr(predicate::str::contains("panicked").not());
}

#[test]
fn truncated_recording_is_bad_input() {
    let d = data();
    let bytes = std::fs::read(&d.good).unwrap();
    let cut = d.dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    validate()
        .arg(&cut)
        .arg("--rig")
        .arg(rig_path())
        .assert()
        .code(2)
        .stderr(predicate::str::contains("cut.mcap").and(predicate::str::contains("cut short")))
        .stderr(predicate::str::contains("panicked").not());
    let junk = d.dir.join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file at all").unwrap();
    validate().arg(&junk).arg("--rig").arg(rig_path()).assert().code(2).stderr(predicate::str::contains("junk.mcap"));
}

/// A recording written with the `mcap` crate directly (as another program would)
/// whose sensors hold a NaN token.
#[test]
fn nan_in_a_recording_is_bad_input_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("nan.mcap");
    let start: u64 = 1_700_000_000_000_000_000;
    let mut w = mcap::WriteOptions::new()
        .compression_threads(0)
        .create(std::io::BufWriter::new(std::fs::File::create(&p).unwrap()))
        .unwrap();
    let run = recording::synthetic::run(1.0, start, 1);
    w.write_metadata(&mcap::records::Metadata { name: "run".into(), metadata: run.metadata.to_map() }).unwrap();
    let sid = w.add_schema("deha.Sensors", "jsonschema", b"{\"type\":\"object\"}").unwrap();
    let ch = w.add_channel(sid, "/bench/sensors", "json", &BTreeMap::new()).unwrap();
    for i in 0..10u64 {
        let x = if i == 4 { "NaN".to_string() } else { "0.05".to_string() };
        let text = format!("{{\"seq\": {i}, \"t\": {}, \"x\": {x}}}", i as f64 * 0.001);
        let h = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: i as u32,
            log_time: start + i * 1_000_000,
            publish_time: start + i * 1_000_000,
        };
        w.write_to_known_channel(&h, text.as_bytes()).unwrap();
    }
    w.finish().unwrap();
    drop(w);
    validate()
        .arg(&p)
        .arg("--rig")
        .arg(rig_path())
        .assert()
        .code(2)
        .stderr(predicate::str::contains("nan.mcap").and(predicate::str::contains("`x`")))
        .stderr(predicate::str::contains("panicked").not());
}

#[test]
fn bad_thresholds_and_rig_files_are_bad_input_naming_file_line_and_key() {
    let d = data();
    let dir = tempfile::tempdir().unwrap();
    let th = dir.path().join("t.toml");
    std::fs::write(&th, "[x]\nfit_min = 80\nfitmin = 3\n").unwrap();
    validate()
        .arg(&d.good)
        .arg("--rig")
        .arg(rig_path())
        .arg("--thresholds")
        .arg(&th)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("t.toml:3: key x.fitmin: unknown key"));
    std::fs::write(&th, "[x]\nfit_min = nan\n").unwrap();
    validate()
        .arg(&d.good)
        .arg("--rig")
        .arg(rig_path())
        .arg("--thresholds")
        .arg(&th)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("t.toml:2: key x.fit_min"));
    let bad_rig = rig_with(dir.path(), "r.toml", "mass = \"27 kg\"", "mass = \"27 kg\"\nmas = 1");
    validate().arg(&d.good).arg("--rig").arg(&bad_rig).assert().code(2).stderr(predicate::str::contains("r.toml"));
    validate().arg(&d.good).arg("--rig").arg(rig_path()).arg("--mode").arg("sideways").assert().code(2);
}

#[test]
fn report_and_export_are_written_and_the_export_is_a_valid_recording() {
    let d = data();
    let dir = tempfile::tempdir().unwrap();
    let rep = dir.path().join("report");
    let sim = dir.path().join("sim.mcap");
    validate()
        .arg(&d.good)
        .arg("--rig")
        .arg(rig_path())
        .arg("--mode")
        .arg("valves")
        .arg("--report")
        .arg(&rep)
        .arg("--export")
        .arg(&sim)
        .assert()
        .code(0);
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    assert!(md.contains("| x |"), "{md}");
    assert!(md.contains("good-x.png"), "{md}");
    let png = std::fs::read(rep.join("good-x.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(png.len() > 10_000, "{} bytes", png.len());
    let r = recording::Recording::open(&sim).unwrap();
    let orig = recording::Recording::open(&d.good).unwrap();
    assert_eq!(r.sensors.len(), orig.sensors.len());
    let (xs, xo) = (r.sensors.require("x").unwrap(), orig.sensors.require("x").unwrap());
    let rms = (xs.iter().zip(xo).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() / xs.len() as f64).sqrt();
    assert!(rms < 1e-4, "{rms}");
    assert!(r.attachment("experiment.toml").is_some());
    assert!(r.attachment("virtual-rig.toml").is_none());
}
