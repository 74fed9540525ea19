//! End-to-end tests of `daq run` on the virtual rig.

mod common;

use assert_cmd::Command;
use common::{daq, ufsc};
use predicates::str::contains;
use recording::{EventKind, Recording};
use std::path::{Path, PathBuf};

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
"#;

/// `daq run` of experiment file `exp` on the documented rig into `out`.
fn run(exp: &Path, out: &Path) -> Command {
    let mut cmd = daq();
    cmd.args(["run", "--rig"]).arg(ufsc()).arg("--experiment").arg(exp).arg("--out").arg(out);
    cmd
}

/// Runs the short experiment with `seed` into `dir/name.mcap`.
fn run_short(dir: &Path, name: &str, seed: u64) -> PathBuf {
    let exp = dir.join("short.toml");
    std::fs::write(&exp, SHORT).unwrap();
    let out = dir.join(format!("{name}.mcap"));
    run(&exp, &out)
        .args(["--speed", "max", "--seed", &seed.to_string()])
        .assert()
        .success()
        .stderr(contains("3000 samples"))
        .stderr(contains("0 trip(s)"));
    out
}

#[test]
fn short_position_run_records_every_tick_and_follows_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    let out = run_short(dir.path(), "a", 1);
    let rec = Recording::open(&out).unwrap();
    assert!(rec.complete);
    for table in [&rec.sensors, &rec.command, &rec.controller, &rec.setpoint] {
        assert_eq!(table.len(), 3000, "{}", table.topic());
        assert!(table.seq().iter().enumerate().all(|(i, &s)| s == i as u64), "{}: seq not contiguous", table.topic());
    }
    assert_eq!(rec.health.len(), 3);
    let kinds: Vec<EventKind> = rec.events.iter().map(|e| e.kind).collect();
    assert!(kinds.contains(&EventKind::RunStart), "{kinds:?}");
    assert!(kinds.contains(&EventKind::RunEnd), "{kinds:?}");
    assert!(!kinds.contains(&EventKind::Trip), "{:?}", rec.events);

    let x = rec.sensors.require("x").unwrap();
    let x_ref = rec.setpoint.require("x_ref").unwrap();
    let e = (x[2999] - x_ref[2999]).abs();
    assert!((x_ref[2999] - 0.07).abs() < 1e-12);
    assert!(e < 3e-3, "final |x - x_ref| = {e} m");

    let names: Vec<&str> = rec.attachments.iter().map(|a| a.name.as_str()).collect();
    for n in ["rig.toml", "experiment.toml", "virtual-rig.toml"] {
        assert!(names.contains(&n), "{names:?}");
    }
    assert_eq!(rec.metadata.experiment, "short-step");
    assert_eq!(rec.metadata.rig, "ufsc-deha");
    assert_eq!(rec.metadata.seed, Some(1));
}

#[test]
fn same_seed_gives_identical_sensor_columns() {
    let dir = tempfile::tempdir().unwrap();
    let a = Recording::open(run_short(dir.path(), "a", 1)).unwrap();
    let b = Recording::open(run_short(dir.path(), "b", 1)).unwrap();
    let names: Vec<&str> = a.sensors.names().collect();
    assert_eq!(names, b.sensors.names().collect::<Vec<_>>());
    assert!(names.contains(&"x"));
    for n in names {
        let (ca, cb) = (a.sensors.f64(n), b.sensors.f64(n));
        let same = match (ca, cb) {
            (Some(ca), Some(cb)) => ca.len() == cb.len() && ca.iter().zip(cb).all(|(p, q)| p.to_bits() == q.to_bits()),
            (None, None) => true,
            _ => false,
        };
        assert!(same, "column {n} differs between two runs with seed 1");
    }
}

#[test]
fn bad_experiment_key_is_exit_2_naming_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let exp = dir.path().join("bad.toml");
    std::fs::write(&exp, SHORT.replace("duration = \"3 s\"", "duration = \"3 s\"\nspeed = 3")).unwrap();
    run(&exp, &dir.path().join("x.mcap"))
        .args(["--speed", "max"])
        .assert()
        .code(2)
        .stderr(contains("bad.toml:5: key speed: unknown key"));
    assert!(!dir.path().join("x.mcap").exists());
}

#[test]
fn incomplete_or_unknown_kind_and_hardware_backend_are_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let exp = dir.path().join("fm.toml");
    std::fs::write(&exp, "kind = \"friction-map\"\nname = \"fm\"\n").unwrap();
    let out = dir.path().join("x.mcap");
    run(&exp, &out).assert().code(2).stderr(contains("fm.toml:1: key breakaway_ramp: missing"));
    let odd = dir.path().join("odd.toml");
    std::fs::write(&odd, "kind = \"wobble\"\nname = \"w\"\n").unwrap();
    run(&odd, &out).assert().code(2).stderr(contains("unknown experiment kind \"wobble\""));
    assert!(!out.exists());
    let exp = dir.path().join("short.toml");
    std::fs::write(&exp, SHORT).unwrap();
    run(&exp, &out)
        .args(["--backend", "hardware"])
        .assert()
        .code(2)
        .stderr(contains("--backend hardware"))
        .stderr(contains("comedi"));
}

#[test]
fn low_pressure_limit_trips_to_safe_state_and_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let exp = dir.path().join("short.toml");
    std::fs::write(&exp, SHORT).unwrap();
    let out = dir.path().join("trip.mcap");
    run(&exp, &out)
        .args(["--speed", "max", "--seed", "1", "--pressure-limit", "1 bar"])
        .assert()
        .code(1)
        .stderr(contains("pressure_limit"));
    let rec = Recording::open(&out).unwrap();
    let trip = rec.events.iter().find(|e| e.kind == EventKind::Trip).expect("a trip event");
    assert_eq!(trip.name, "pressure_limit");
    // The run records half a second of the safe state after the trip, then ends.
    let k = (trip.t * 1000.0).round() as usize;
    let n = rec.command.len();
    assert_eq!(n, (k + 500).min(3000));
    let mode = rec.command.text("mode").unwrap();
    assert_eq!(mode.get(k), Some("safe"));
    assert_eq!(mode.get(n - 1), Some("safe"));
    for v in recording::VALVES {
        assert!(rec.command.require(v).unwrap()[k..].iter().all(|&c| c == 0.0), "{v}");
    }
}
