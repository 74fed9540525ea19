//! The live view as an outside viewer sees it (issue 16): an independent Python client
//! (`tests/python/live_client.py`, written from the published description of the
//! Foxglove WebSocket protocol, not from the server's code) watches a `daq run
//! --speed realtime --live` of a valve-timing experiment on the virtual rig, and what
//! it received is checked against the run's recording: the decimated sensor samples
//! (≥ 95 %, in order), every payload valid against the schema its channel advertised,
//! the run's phase windows and its end.
//!
//! Needs `DEHA_PYTHON` with `tests/python/requirements.txt` (websockets, jsonschema):
//! skipped with a notice without it, except under `CI=true`, where it fails.

use end_to_end::{daq, python, ufsc, workspace_root};
use recording::{EventKind, Recording, Topic};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::process::Stdio;
use std::time::{Duration, Instant};

/// Two valves, four cycles each, after a 1 s tare: phase windows all through the run.
const EXPERIMENT: &str = r#"kind = "valve-timing"
name = "live-view"
valves = ["V_PA", "V_RB"]
flow = "14 L/min"
bypass_pressure = "40 bar"
cycles = 4
on_time = "0.2 s"
off_time = "0.2 s"
settle = "0.3 s"
tare = "1 s"
"#;

#[test]
fn an_independent_viewer_receives_the_run_live_as_recorded() {
    let Some(py) = python("an_independent_viewer_receives_the_run_live_as_recorded") else { return };
    let dir = tempfile::tempdir().unwrap();
    let exp = dir.path().join("live-view.toml");
    std::fs::write(&exp, EXPERIMENT).unwrap();
    let out = dir.path().join("live.mcap");
    let mut run = daq()
        .arg("run")
        .arg("--rig")
        .arg(ufsc())
        .arg("--experiment")
        .arg(&exp)
        .arg("--out")
        .arg(&out)
        .args(["--speed", "realtime", "--seed", "3", "--live", "127.0.0.1:0"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("daq run starts");
    let mut err = BufReader::new(run.stderr.take().unwrap());
    let mut said = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    let url = loop {
        let mut l = String::new();
        if err.read_line(&mut l).unwrap() == 0 || Instant::now() > deadline {
            panic!("daq run never said where the live view listens:\n{}", said.join(""));
        }
        if let Some(a) = l.split("live view on ").nth(1).and_then(|r| r.split_whitespace().next()) {
            break a.to_string();
        }
        said.push(l);
    };
    assert!(url.starts_with("ws://127.0.0.1:"), "{url}");
    let seen_path = dir.path().join("seen.json");
    let client = std::process::Command::new(&py)
        .arg(workspace_root().join("tests/python/live_client.py"))
        .arg(&url)
        .arg(&seen_path)
        .args(["--seconds", "120"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the Python client starts");
    let rest = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut err, &mut s);
        s
    });
    let status = run.wait().unwrap();
    let stderr = rest.join().unwrap();
    assert!(status.success(), "daq run failed:\n{stderr}");
    let c = client.wait_with_output().unwrap();
    assert!(
        c.status.success(),
        "the Python client failed:\n{}{}",
        String::from_utf8_lossy(&c.stdout),
        String::from_utf8_lossy(&c.stderr)
    );
    let seen: Value = serde_json::from_slice(&std::fs::read(&seen_path).unwrap()).unwrap();
    let rec = Recording::open(&out).unwrap();

    // The protocol: subprotocol, serverInfo, the recording's channels by name and schema.
    assert_eq!(seen["subprotocol"], "foxglove.websocket.v1");
    assert_eq!(seen["server_info"]["op"], "serverInfo");
    assert_eq!(seen["protocol_errors"], serde_json::json!([]), "{}", seen["protocol_errors"]);
    let advertised = seen["advertised"].as_array().unwrap();
    for t in Topic::ALL {
        assert!(
            advertised.iter().any(|a| a["topic"] == t.name() && a["schemaName"] == t.schema_name()),
            "{} advertised as {}: {advertised:?}",
            t.name(),
            t.schema_name()
        );
    }

    // Every payload valid against its advertised schema.
    let topics = seen["topics"].as_object().unwrap();
    for (name, t) in topics {
        assert_eq!(t["invalid"], 0, "{name}: payloads not valid against the advertised schema: {}", t["errors"]);
        assert_eq!(t["stamps_in_order"], true, "{name}: time stamps in order");
    }
    for name in ["/bench/sensors", "/bench/command", "/bench/setpoint", "/bench/events", "/bench/health"] {
        assert!(topics.get(name).is_some_and(|t| t["count"].as_u64() > Some(0)), "{name} received: {topics:?}");
    }

    // ≥ 95 % of the decimated sensor samples from the first one received, in order.
    let seqs: Vec<u64> =
        topics["/bench/sensors"]["seqs"].as_array().unwrap().iter().map(|s| s.as_u64().unwrap()).collect();
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "in order");
    assert!(seqs.iter().all(|s| s % 10 == 0), "100 Hz: every 10th sample");
    let first = seqs[0];
    let expected = rec.sensors.seq().iter().filter(|&&s| s >= first && s % 10 == 0).count();
    let share = seqs.len() as f64 / expected as f64;
    eprintln!(
        "live view: {} of {expected} decimated sensor samples from seq {first} ({:.1} %); recording {} samples",
        seqs.len(),
        share * 100.0,
        rec.sensors.len()
    );
    assert!(share >= 0.95, "{} of {expected} decimated sensor samples ({:.1} %)", seqs.len(), share * 100.0);
    assert!(first <= 2000, "the viewer was watching from the first two seconds on (seq {first})");

    // The run's phase windows (those after the viewer connected) and its end.
    let got: Vec<(String, String, f64)> = seen["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (e["kind"].as_str().unwrap().into(), e["name"].as_str().unwrap().into(), e["t"].as_f64().unwrap()))
        .collect();
    let t0 = first as f64 * 1e-3;
    let phases: Vec<_> = rec
        .events
        .iter()
        .filter(|e| matches!(e.kind, EventKind::PhaseStart | EventKind::PhaseEnd) && e.t >= t0)
        .collect();
    assert!(phases.len() >= 4, "the recording has phase windows after t = {t0}: {phases:?}");
    for e in &phases {
        assert!(
            got.iter().any(|(k, n, t)| k == e.kind.as_str() && *n == e.name && *t == e.t),
            "{} {} at {} reached the viewer: {got:?}",
            e.kind.as_str(),
            e.name,
            e.t
        );
    }
    assert!(got.iter().any(|(k, _, _)| k == "phase_start") && got.iter().any(|(k, _, _)| k == "phase_end"));
    assert!(got.iter().any(|(k, _, _)| k == "run_end"), "run_end reached the viewer");
}
