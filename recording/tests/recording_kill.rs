//! Crash safety: a process writing a recording at 1 kHz (real-time paced) is killed
//! with SIGKILL; everything it pushed up to one second before the kill must be
//! readable from the `.active` file it leaves, by this reader and by Python's `mcap`
//! package, and `recover` must turn it into a complete file Python opens.
//!
//! Mechanism: the test re-executes its own binary (`current_exe()`) running only
//! `kill_child_writer`, which becomes the writer when `DEHA_KILL_CHILD_OUT` is set
//! (and does nothing otherwise). The child reports `pushed <seq>` on stdout every
//! 100 ticks; the parent kills it right after reading a report, so the loss is
//! measured in samples the child had pushed.

mod common;

use recording::*;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const CHILD_ENV: &str = "DEHA_KILL_CHILD_OUT";

/// Child side: write a 1 kHz recording until killed. Not a test on its own.
#[test]
fn kill_child_writer() {
    let Some(path) = std::env::var_os(CHILD_ENV) else { return };
    let start = SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as u64;
    let run = synthetic::run(60.0, start, 11);
    let mut w = RecordingWriter::create(&path, &run.metadata, &run.attachments, &run.channels).unwrap();
    let t0 = Instant::now();
    let mut out = std::io::stdout().lock();
    for i in 0..run.ticks {
        let due = t0 + Duration::from_micros(i * 1000);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        for m in run.tick(i) {
            w.push(m);
        }
        if i % 100 == 0 {
            writeln!(out, "pushed {i}").unwrap();
            out.flush().unwrap();
        }
    }
    w.finish().unwrap();
}

#[test]
fn sigkill_loses_at_most_one_second() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("killed.mcap");
    let active = dir.path().join("killed.mcap.active");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["kill_child_writer", "--exact", "--nocapture", "--test-threads=1"])
        .env(CHILD_ENV, &path)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel::<u64>();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Some(n) = line.strip_prefix("pushed ").and_then(|s| s.trim().parse().ok()) {
                if tx.send(n).is_err() {
                    break;
                }
            }
        }
    });
    // Let it run 5.9 s of samples (late in a chunk, so that chunks longer than 1 s
    // would lose more than 1 s), then kill it right after a report.
    let mut last_report = None;
    loop {
        match rx.recv_timeout(Duration::from_secs(30)) {
            Ok(n) => {
                last_report = Some(n);
                if n >= 5900 {
                    break;
                }
            }
            Err(_) => {
                let _ = child.kill();
                panic!("writer child stopped reporting (last: {last_report:?})");
            }
        }
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    let pushed = last_report.unwrap();

    assert!(active.exists(), "a killed run leaves F.mcap.active");
    assert!(!path.exists(), "F.mcap appears only on a clean close");
    assert!(matches!(Recording::open(&active), Err(RecordingError::Truncated { .. })));
    let rec = Recording::open_partial(&active).unwrap();
    assert!(!rec.complete);
    let seq = rec.sensors.seq();
    let last = *seq.last().expect("some samples survive");
    assert!(seq.iter().enumerate().all(|(i, &s)| s == i as u64), "samples 0..={last} without gaps");
    // Every sample pushed up to 1 s before the kill is there (200-sample margin for
    // the report granularity and the writer thread's polling).
    eprintln!("pushed {pushed}, survived up to {last}");
    assert!(last + 1000 + 200 >= pushed, "pushed {pushed}, survived up to {last}: lost more than 1 s");
    for t in [&rec.command, &rec.controller, &rec.setpoint] {
        assert!(t.len() as u64 + 1200 >= pushed, "{}: {} rows", t.topic(), t.len());
    }
    assert_eq!(rec.metadata.experiment, "friction-map");
    assert_eq!(rec.attachments.len(), 3);

    let rep = recover(&active, None).unwrap();
    assert_eq!(rep.output, path);
    let counts: BTreeMap<String, u64> =
        rec.topics.iter().filter(|t| t.messages > 0).map(|t| (t.topic.clone(), t.messages)).collect();
    assert_eq!(rep.messages, counts.values().sum::<u64>());
    assert!(rep.truncated_at.is_some());
    let back = Recording::open(&path).unwrap();
    assert!(back.complete);
    assert_eq!(back.sensors, rec.sensors);

    let Some(py) = common::python("sigkill_loses_at_most_one_second (Python part)") else { return };
    let (_, partial, _) = common::run(&py, "read_check.py", &[active.as_os_str(), "--partial".as_ref()]);
    assert_eq!(common::topic_counts(&partial), counts, "Python reads every complete chunk of the killed file");
    let (ok, full, stderr) = common::run(&py, "read_check.py", &[path.as_os_str()]);
    assert!(ok, "Python opens the recovered file without error: {full} {stderr}");
    assert_eq!(common::topic_counts(&full), counts);
    assert_eq!(full["has_summary"], true);
}
