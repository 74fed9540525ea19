//! Interoperability with Foxglove's TypeScript MCAP reader (`@mcap/core`, the library
//! of Foxglove's web and desktop apps; zstd through `fzstd`): files this writer
//! produces, and the archived datasets, are read by it with every message decoded and
//! checked against its JSON Schema, and the schemas it sees list the fields this
//! project added (`t_sent`, the tick costs of `deha.Health`, `/bench/valve_edges`).
//! The Node side is `tests/node/read_check.mjs`; it needs Node (`DEHA_NODE`, default
//! `node`) and `npm ci --prefix recording/tests/node` (`.ci/run` does it). Either
//! missing: the test prints a skip notice, except under `CI=true`, where it fails.

mod common;

use recording::*;
use std::collections::BTreeMap;
use std::ffi::{OsStr, OsString};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

const START: u64 = 1_700_000_000_000_000_000;

const INSTALL: &str = "npm ci --prefix recording/tests/node";

/// `recording/tests/node/`, with package.json and read_check.mjs.
fn package_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/node")
}

/// Node from `DEHA_NODE` (default `node`), if it runs and the package's dependencies
/// are installed. Otherwise the test prints a skip notice and gets `None`, except
/// under `CI=true`, where it fails saying how to install them.
fn node(test: &str) -> Option<OsString> {
    let node = std::env::var_os("DEHA_NODE").filter(|n| !n.is_empty()).unwrap_or_else(|| "node".into());
    let missing = match Command::new(&node).arg("--version").output() {
        Ok(o) if o.status.success() => {
            let modules = package_dir().join("node_modules");
            ["@mcap/core", "fzstd"]
                .iter()
                .find(|p| !modules.join(p).join("package.json").is_file())
                .map(|p| format!("{} has no {p}", modules.display()))
        }
        Ok(o) => Some(format!("`{} --version` failed: {}", node.to_string_lossy(), o.status)),
        Err(e) => Some(format!("cannot run `{}` ({e})", node.to_string_lossy())),
    };
    let Some(why) = missing else { return Some(node) };
    let how = format!(
        "install Node.js 20 or later (or point DEHA_NODE at it), then from the repository root run `{INSTALL}`"
    );
    if std::env::var("CI").as_deref() == Ok("true") {
        panic!("{test}: {why}, but CI=true: the TypeScript MCAP interoperability tests must run in CI; {how}");
    }
    eprintln!("SKIPPED {test}: {why}; {how}");
    None
}

/// Starts `node read_check.mjs FILE [ARGS]`.
fn spawn(node: &OsStr, file: &Path, args: &[&str]) -> Child {
    Command::new(node)
        .arg(package_dir().join("read_check.mjs"))
        .arg(file)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {} read_check.mjs: {e}", node.to_string_lossy()))
}

/// Waits for a read_check.mjs run; returns (exit success, its report, stderr).
fn report(child: Child, file: &Path) -> (bool, serde_json::Value, String) {
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let json = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| {
        panic!("read_check.mjs {} printed no JSON ({e}); stdout: {stdout}; stderr: {stderr}", file.display());
    });
    (out.status.success(), json, stderr)
}

fn read_check(node: &OsStr, file: &Path, args: &[&str]) -> (bool, serde_json::Value, String) {
    report(spawn(node, file, args), file)
}

/// The `properties` keys of a topic's JSON Schema, as the TypeScript reader saw them.
fn properties(report: &serde_json::Value, topic: &str) -> Vec<String> {
    serde_json::from_value(report["schemas"][topic]["properties"].clone())
        .unwrap_or_else(|e| panic!("no schema properties for {topic} ({e}): {}", report["schemas"]))
}

/// Messages per topic as the writer counted them (topics without messages left out).
fn written(summary: &WriteSummary) -> BTreeMap<String, u64> {
    Topic::ALL.iter().zip(summary.messages).filter(|(_, n)| *n > 0).map(|(t, n)| (t.name().into(), n)).collect()
}

/// Rows per topic of the Rust reader's tables (topics without messages left out).
fn rust_rows(rec: &Recording) -> BTreeMap<String, u64> {
    Topic::ALL
        .iter()
        .map(|&t| (t.name().to_string(), rec.table(t).map_or(rec.events.len(), |tb| tb.len()) as u64))
        .filter(|(_, n)| *n > 0)
        .collect()
}

#[test]
fn typescript_reads_everything_the_writer_writes() {
    let Some(node) = node("typescript_reads_everything_the_writer_writes") else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rust.mcap");
    let (run, summary) = common::write_synthetic_with_fault(&path, START);
    assert_eq!(summary.dropped, [0; Topic::COUNT]);
    let rec = Recording::open(&path).unwrap();

    let (ok, report, stderr) = read_check(&node, &path, &[]);
    assert!(ok, "read_check.mjs failed: {report} {stderr}");
    assert_eq!(report["error"], serde_json::Value::Null);
    assert_eq!(report["problems"], serde_json::json!([]));
    assert_eq!(report["reader"], "indexed");
    assert_eq!(report["has_summary"], true);
    assert_eq!(report["library"], rec.library.as_str());
    let counts = common::topic_counts(&report);
    assert_eq!(counts, written(&summary), "TypeScript reads every message written");
    assert_eq!(counts, rust_rows(&rec), "and the Rust reader too");
    assert_eq!(counts["/bench/sensors"], 8000);
    assert_eq!(counts["/bench/command"], 8000);
    assert_eq!(counts["/bench/health"], 8);
    for t in Topic::ALL {
        let s = &report["schemas"][t.name()];
        assert_eq!(
            [&s["name"], &s["encoding"], &s["message_encoding"]],
            [t.schema_name(), "jsonschema", "json"],
            "{}",
            t.name()
        );
        assert!(counts.get(t.name()).is_some_and(|&n| n > 0), "{} has no messages: {counts:?}", t.name());
    }

    // The fields this project added, as a tool that knows only the schemas sees them.
    let command = properties(&report, "/bench/command");
    assert!(command.iter().any(|p| p == "t_sent"), "deha.Command: {command:?}");
    let health = properties(&report, "/bench/health");
    for f in ["wake_late_p99_us", "work_p99_us"].into_iter().chain(COST_FIELDS) {
        assert!(health.iter().any(|p| p == f), "deha.Health lacks {f}: {health:?}");
    }
    assert_eq!(&health[health.len() - COST_FIELDS.len()..], COST_FIELDS, "tick costs last, in order");
    assert_eq!(
        properties(&report, "/bench/valve_edges"),
        ["t", "valve", "state", "board", "t_board", "command_seq", "t_sent"],
        "deha.ValveEdge"
    );
    assert_eq!(counts["/bench/valve_edges"], 159, "one edge report per phase change");

    let md: BTreeMap<String, String> = serde_json::from_value(report["metadata"]["run"].clone()).unwrap();
    assert_eq!(md, run.metadata.to_map());
    let attachments: BTreeMap<String, String> = serde_json::from_value(report["attachments"].clone()).unwrap();
    let attached: BTreeMap<String, String> =
        run.attachments.iter().map(|a| (a.name.clone(), a.media_type.clone())).collect();
    assert_eq!(attachments, attached);

    // The stream reader, fed the complete file, sees the same.
    let (ok, streamed, stderr) = read_check(&node, &path, &["--partial"]);
    assert!(ok, "read_check.mjs --partial failed: {streamed} {stderr}");
    assert_eq!((&streamed["reader"], &streamed["error"]), (&"stream".into(), &serde_json::Value::Null));
    assert_eq!(common::topic_counts(&streamed), counts);
    assert_eq!(streamed["schemas"], report["schemas"]);
}

#[test]
fn typescript_reads_a_file_cut_short_and_its_recovery() {
    let Some(node) = node("typescript_reads_a_file_cut_short_and_its_recovery") else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("whole.mcap");
    let run = synthetic::run(4.0, START, 9);
    let mut w = RecordingWriter::create(&path, &run.metadata, &run.attachments, &run.channels).unwrap();
    for m in run.messages() {
        assert!(w.push_waiting(m));
    }
    let summary = w.finish().unwrap();
    assert_eq!(common::topic_counts(&read_check(&node, &path, &[]).1), written(&summary));
    let data = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.mcap.active");
    std::fs::write(&cut, &data[..data.len() * 2 / 3]).unwrap();
    let partial = Recording::open_partial(&cut).unwrap();
    let n = partial.sensors.len();
    assert!(n > 1000 && n < 4000, "{n}");

    let (ok, report, stderr) = read_check(&node, &cut, &["--partial"]);
    assert!(ok, "{report} {stderr}");
    assert_eq!(report["problems"], serde_json::json!([]));
    assert!(report["error"].as_str().is_some_and(|e| e.contains("before its footer")), "{}", report["error"]);
    assert_eq!(common::topic_counts(&report), rust_rows(&partial), "TypeScript and Rust see the same complete chunks");
    let (ok, whole, _) = read_check(&node, &cut, &[]);
    assert!(!ok && whole["error"].is_string(), "the indexed reader refuses a file without footer: {whole}");

    let rep = recover(&cut, None).unwrap();
    let (ok, report, stderr) = read_check(&node, &rep.output, &[]);
    assert!(ok, "{report} {stderr}");
    assert_eq!(report["has_summary"], true);
    assert_eq!(common::topic_counts(&report), rust_rows(&partial));
}

#[test]
fn typescript_reads_every_dataset() {
    let Some(node) = node("typescript_reads_every_dataset") else { return };
    let datasets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../datasets");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&datasets)
        .unwrap_or_else(|e| panic!("{}: {e}", datasets.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension() == Some(OsStr::new("mcap")))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no datasets/*.mcap in {}", datasets.display());
    // One Node process per file, all at once: the reading is single-threaded JS.
    let children: Vec<Child> = files.iter().map(|f| spawn(&node, f, &[])).collect();
    for (file, child) in files.iter().zip(children) {
        let name = file.file_name().unwrap().to_string_lossy();
        let (ok, report, stderr) = report(child, file);
        assert!(ok, "{name}: read_check.mjs failed: {report} {stderr}");
        assert_eq!(report["error"], serde_json::Value::Null, "{name}");
        assert_eq!(report["problems"], serde_json::json!([]), "{name}");
        assert_eq!(report["has_summary"], true, "{name}");
        let counts = common::topic_counts(&report);
        assert!(counts.get("/bench/sensors").is_some_and(|&n| n > 0), "{name}: no sensor messages: {counts:?}");
        let rec = Recording::open(file).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(counts, rust_rows(&rec), "{name}: TypeScript and Rust read the same messages");
        eprintln!("{name}: {counts:?}");
    }
}
