//! Shared by the recording integration tests: finding the Python interpreter that
//! has the `mcap` package, and running the scripts in `tests/python/`.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// The Python interpreter from `DEHA_PYTHON` (CI's `.ci/run` makes a venv with
/// `pip install mcap` and exports it). Unset: the test prints a skip notice and
/// returns `None`, except under `CI=true`, where a missing interpreter fails.
pub fn python(test: &str) -> Option<PathBuf> {
    match std::env::var_os("DEHA_PYTHON") {
        Some(p) if !p.is_empty() => Some(PathBuf::from(p)),
        _ => {
            if std::env::var("CI").as_deref() == Ok("true") {
                panic!("{test}: DEHA_PYTHON is not set, but CI=true: the Python interoperability tests must run in CI");
            }
            eprintln!("SKIPPED {test}: set DEHA_PYTHON to a Python with the `mcap` package (python3 -m venv .venv && .venv/bin/pip install mcap)");
            None
        }
    }
}

/// Path of a script in `recording/tests/python/`.
pub fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python").join(name)
}

/// Runs a script; returns (exit success, stdout parsed as JSON, stderr).
pub fn run(py: &Path, name: &str, args: &[&std::ffi::OsStr]) -> (bool, serde_json::Value, String) {
    let out = Command::new(py).arg(script(name)).args(args).output().unwrap_or_else(|e| {
        panic!("cannot run {} {}: {e}", py.display(), name);
    });
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let json = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| {
        panic!("{name} printed no JSON ({e}); stdout: {stdout}; stderr: {stderr}");
    });
    (out.status.success(), json, stderr)
}

/// Message counts per topic from a read_check.py / write_fixture.py report.
pub fn topic_counts(report: &serde_json::Value) -> std::collections::BTreeMap<String, u64> {
    report["topics"]
        .as_object()
        .map(|o| o.iter().map(|(k, v)| (k.clone(), v.as_u64().unwrap_or(0))).collect())
        .unwrap_or_default()
}

/// Writes the 8 s synthetic run (seed 5) to `path` with a sensor fault at samples
/// 100–109, so readers also see the events the writer adds itself; returns the run and
/// the writer's summary.
pub fn write_synthetic_with_fault(
    path: &Path,
    start: u64,
) -> (recording::synthetic::SyntheticRun, recording::WriteSummary) {
    use recording::{synthetic, Message, RecordingWriter};
    let run = synthetic::run(8.0, start, 5);
    let mut w = RecordingWriter::create(path, &run.metadata, &run.attachments, &run.channels).unwrap();
    for m in run.messages() {
        let m = match m {
            Message::Sensors(mut s) if (100..110).contains(&s.seq) => {
                s.values[0] = f64::NAN;
                Message::Sensors(s)
            }
            m => m,
        };
        assert!(w.push_waiting(m));
    }
    let summary = w.finish().unwrap();
    (run, summary)
}
