//! Interoperability with Python's `mcap` package (FORMAT.md is a contract with
//! outside tools): files this writer produces are read by Python with every message,
//! schema, metadata record and attachment; files a Python script writes from
//! FORMAT.md alone are read by the Rust reader. Needs `DEHA_PYTHON` (see common).

mod common;

use recording::*;
use std::collections::BTreeMap;
use std::ffi::OsStr;

const START: u64 = 1_700_000_000_000_000_000;

#[test]
fn python_reads_everything_the_writer_writes() {
    let Some(py) = common::python("python_reads_everything_the_writer_writes") else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rust.mcap");
    let (run, _) = common::write_synthetic_with_fault(&path, START);
    let rec = Recording::open(&path).unwrap();

    let (ok, report, stderr) = common::run(&py, "read_check.py", &[path.as_os_str()]);
    assert!(ok, "read_check.py failed: {report} {stderr}");
    assert_eq!(report["error"], serde_json::Value::Null);
    assert_eq!(report["has_summary"], true);
    let rust_counts: BTreeMap<String, u64> = rec.topics.iter().map(|t| (t.topic.clone(), t.messages)).collect();
    assert_eq!(common::topic_counts(&report), rust_counts);
    assert_eq!(rust_counts["/bench/sensors"], 8000);
    for t in Topic::ALL {
        assert_eq!(
            report["schemas"][t.name()],
            serde_json::json!([t.schema_name(), "jsonschema", "json"]),
            "{}",
            t.name()
        );
    }
    // The schemas list the fields this project added.
    let props = |topic: &str| -> Vec<String> { serde_json::from_value(report["properties"][topic].clone()).unwrap() };
    assert!(props("/bench/command").contains(&"t_sent".to_string()), "{:?}", props("/bench/command"));
    let health = props("/bench/health");
    for f in recording::COST_FIELDS {
        assert!(health.iter().any(|h| h == f), "deha.Health lists {f}: {health:?}");
    }
    assert_eq!(props("/bench/valve_edges"), ["t", "valve", "state", "board", "t_board", "command_seq", "t_sent"]);
    assert!(rust_counts["/bench/valve_edges"] > 100);
    let md: BTreeMap<String, String> = serde_json::from_value(report["metadata"]["run"].clone()).unwrap();
    assert_eq!(md, run.metadata.to_map());
    for a in &run.attachments {
        let got = &report["attachments"][&a.name];
        assert_eq!(got[0], a.media_type.as_str());
        assert_eq!(got[1], String::from_utf8(a.data.clone()).unwrap().as_str());
    }
    assert_eq!(report["attachments"].as_object().unwrap().len(), run.attachments.len());
}

fn check_fixture(rec: &Recording, report: &serde_json::Value) {
    let counts = common::topic_counts(report);
    let rust_counts: BTreeMap<String, u64> = rec.topics.iter().map(|t| (t.topic.clone(), t.messages)).collect();
    assert_eq!(rust_counts, counts);
    let n = rec.sensors.len();
    assert_eq!(n as u64, counts["/bench/sensors"]);
    assert_eq!(rec.channels(), vec!["p_A", "p_B", "x", "F_L"]); // schema property order
    let (pa, pb, x, fl) = (
        rec.sensors.require("p_A").unwrap(),
        rec.sensors.require("p_B").unwrap(),
        rec.sensors.require("x").unwrap(),
        rec.sensors.require("F_L").unwrap(),
    );
    for i in 0..n {
        assert_eq!(rec.sensors.seq()[i], i as u64);
        assert_eq!(rec.sensors.t()[i], i as f64 / 1000.0);
        assert_eq!(pa[i], 1e5 + 0.5 * i as f64);
        assert_eq!(x[i], 1e-4 * i as f64);
        assert_eq!(fl[i], i as f64 - 250.0);
        if i % 100 == 7 {
            assert!(pb[i].is_nan(), "p_B absent at {i}");
        } else {
            assert_eq!(pb[i], 2e5);
        }
    }
    let cmd = rec.commands().unwrap();
    assert_eq!(cmd[25].valves[0], 0);
    assert_eq!(cmd[15].valves[0], 1);
    assert_eq!(cmd[15].mode, Mode::Run);
    let ctl = rec.controllers().unwrap();
    assert_eq!(ctl[50].index, 7);
    assert_eq!(ctl[50].pumps, Pumps(0b101));
    assert_eq!(ctl[50].chamber_mode, ChamberMode::F0);
    let sp = rec.setpoints();
    assert_eq!(sp[500].p_ac_set, Some(5e6));
    assert_eq!(sp[100].p_ac_set, None);
    assert_eq!(rec.health_messages().unwrap()[0].queue_depth, 3);
    let ph = rec.phases();
    assert_eq!(ph.len(), 1);
    assert_eq!((ph[0].t_start, ph[0].t_end), (0.2, Some(0.8)));
    assert_eq!(ph[0].experiment(), Some("friction"));
    assert_eq!(ph[0].f64("p_AC"), Some(5e6));
    assert_eq!(rec.sensors.in_phase(&ph[0]).len(), 601);
    assert_eq!(rec.events.iter().filter(|e| e.name == "sensor_fault").count(), n / 100);
    assert_eq!(rec.metadata.operator, "python fixture");
    assert_eq!(rec.metadata.seed, Some(7));
    assert_eq!(rec.metadata.backend, Backend::Sim);
    assert_eq!(rec.metadata.software.name, "write_fixture.py");
    assert_eq!(rec.start_unix_ns(), Some(1_709_287_200_250_000_000));
    assert_eq!(rec.attachment("rig.toml").unwrap().data, b"[rig]\nname = \"ufsc-deha\"\n");
    assert_eq!(rec.library, "write_fixture.py");
}

#[test]
fn rust_reads_a_file_python_wrote_from_format_md() {
    let Some(py) = common::python("rust_reads_a_file_python_wrote_from_format_md") else { return };
    let dir = tempfile::tempdir().unwrap();
    for no_summary in [false, true] {
        let path = dir.path().join(format!("py-{no_summary}.mcap"));
        let mut args: Vec<&OsStr> = vec![path.as_os_str(), OsStr::new("--seconds"), OsStr::new("3")];
        if no_summary {
            args.push(OsStr::new("--no-summary"));
        }
        let (ok, report, stderr) = common::run(&py, "write_fixture.py", &args);
        assert!(ok, "write_fixture.py failed: {stderr}");
        let rec = Recording::open(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(rec.complete);
        check_fixture(&rec, &report);
        // Single-threaded decoding gives the same tables.
        let one = Recording::open_with(&path, &ReadOptions { threads: 1, ..Default::default() }).unwrap();
        assert_eq!(one.sensors, rec.sensors);
        assert_eq!(one.setpoint, rec.setpoint);
    }
}

#[test]
fn python_fixture_cut_short_is_read_and_recovered() {
    let Some(py) = common::python("python_fixture_cut_short_is_read_and_recovered") else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("py.mcap");
    let (ok, _, stderr) =
        common::run(&py, "write_fixture.py", &[path.as_os_str(), OsStr::new("--seconds"), OsStr::new("4")]);
    assert!(ok, "{stderr}");
    let data = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.mcap.active");
    std::fs::write(&cut, &data[..data.len() * 2 / 3]).unwrap();
    assert!(matches!(Recording::open(&cut), Err(RecordingError::Truncated { .. })));
    let partial = Recording::open_partial(&cut).unwrap();
    let n = partial.sensors.len();
    assert!(n > 1000 && n < 4000, "{n}");
    let (_, report, _) = common::run(&py, "read_check.py", &[cut.as_os_str(), OsStr::new("--partial")]);
    let py_counts = common::topic_counts(&report);
    let rust_counts: BTreeMap<String, u64> =
        partial.topics.iter().filter(|t| t.messages > 0).map(|t| (t.topic.clone(), t.messages)).collect();
    assert_eq!(py_counts, rust_counts, "Python and Rust see the same complete chunks");
    assert!(report["error"].is_string(), "Python stops at the cut with an exception");
    let rep = recover(&cut, None).unwrap();
    assert_eq!(rep.messages, rust_counts.values().sum::<u64>());
    let (ok, report, stderr) = common::run(&py, "read_check.py", &[rep.output.as_os_str()]);
    assert!(ok, "{report} {stderr}");
    assert_eq!(common::topic_counts(&report), rust_counts);
}
