//! `daq export` and `daq recover` from the command line: files written, exit codes,
//! messages that name the file.

mod common;

use assert_cmd::Command;
use common::daq;
use predicates::prelude::*;
use recording::{synthetic, Recording, RecordingWriter};
use std::path::Path;

/// `daq export <input> --format <fmt> --out <out>`.
fn export(input: &Path, fmt: &str, out: &Path) -> Command {
    let mut cmd = daq();
    cmd.args(["export", input.to_str().unwrap(), "--format", fmt, "--out", out.to_str().unwrap()]);
    cmd
}

fn write_run(path: &Path, seconds: f64) {
    let run = synthetic::run(seconds, 1_700_000_000_000_000_000, 9);
    let mut w = RecordingWriter::create(path, &run.metadata, &run.attachments, &run.channels).unwrap();
    for m in run.messages() {
        w.push_waiting(m);
    }
    w.finish().unwrap();
}

// Export needs the `export` feature (polars), which the workspace's test build turns
// on; `cargo test -p daq` alone checks the message of a build without it.
#[cfg(feature = "export")]
#[test]
fn export_writes_one_file_per_topic() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("r.mcap");
    write_run(&f, 2.0);
    for fmt in ["csv", "parquet"] {
        let out = dir.path().join(fmt);
        export(&f, fmt, &out).assert().success().stdout(predicate::str::is_empty());
        for t in ["sensors", "command", "controller", "setpoint", "events", "health"] {
            assert!(out.join(format!("{t}.{fmt}")).exists(), "{t}.{fmt}");
        }
    }
    let csv = std::fs::read_to_string(dir.path().join("csv/sensors.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2001);
    assert!(csv.starts_with("seq,t,p_A,"));
}

#[cfg(not(feature = "export"))]
#[test]
fn export_without_the_feature_says_how_to_build_it() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("r.mcap");
    write_run(&f, 1.0);
    export(&f, "csv", &dir.path().join("o")).assert().code(2).stderr(predicate::str::contains("--features export"));
}

#[test]
fn export_of_bad_input_exits_2_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("junk.mcap");
    std::fs::write(&f, b"this is not a recording").unwrap();
    export(&f, "csv", &dir.path().join("o"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("junk.mcap").and(predicate::str::contains("not an MCAP file")));
}

#[test]
fn recover_rebuilds_a_cut_file() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("r.mcap");
    write_run(&f, 3.0);
    let data = std::fs::read(&f).unwrap();
    let active = dir.path().join("cut.mcap.active");
    std::fs::write(&active, &data[..data.len() / 2]).unwrap();
    // Export refuses a truncated file and says what to do.
    export(&active, "csv", &dir.path().join("o"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("cut short").and(predicate::str::contains("daq recover")));
    daq()
        .args(["recover", active.to_str().unwrap()])
        .assert()
        .success()
        .stderr(predicate::str::contains("kept").and(predicate::str::contains("messages")));
    let rec = Recording::open(dir.path().join("cut.mcap")).unwrap();
    assert!(rec.complete && rec.sensors.len() > 500);
    // Never overwrites.
    daq()
        .args(["recover", active.to_str().unwrap()])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("already exists"));
    // --out elsewhere works.
    let g = dir.path().join("g.mcap");
    daq().args(["recover", active.to_str().unwrap(), "--out", g.to_str().unwrap()]).assert().success();
    assert_eq!(Recording::open(&g).unwrap().sensors, rec.sensors);
}
