//! The daemon in daily use, through its socket as a technician drives it: a runs
//! folder that does not exist yet, 200 back-to-back runs that end every way a run can
//! end (completed, `stop`, `abort`) with memory and file descriptors flat, and a disk
//! that fills up during a recording.

use end_to_end::{daq, limit_file_size, run_ok, ufsc, wait_for, Daemon};
use recording::{EventKind, Recording};
use serde_json::Value;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

/// Half a second on the documented rig: a hold and a 10 mm step.
const SHORT: &str = r#"
kind = "position"
name = "soak-short"
duration = "0.5 s"
[initial]
x = "50 mm"
[[reference]]
hold = { duration = "0.2 s" }
[[reference]]
step = { to = "60 mm" }
[[reference]]
hold = { duration = "0.3 s" }
"#;

/// A long hold, stopped or aborted while it runs.
const LONG: &str = r#"
kind = "position"
name = "soak-long"
duration = "60 s"
[initial]
x = "80 mm"
[[reference]]
hold = { duration = "60 s" }
"#;

/// Twenty seconds of steps: about 2.8 MB of recording.
const STEPS: &str = r#"
kind = "position"
name = "disk-full-steps"
duration = "20 s"
[initial]
x = "50 mm"
[[reference]]
hold = { duration = "2 s" }
[[reference]]
step = { to = "100 mm" }
[[reference]]
hold = { duration = "8 s" }
[[reference]]
step = { to = "50 mm" }
[[reference]]
hold = { duration = "10 s" }
"#;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// `daq start` of `exp` into `out`; the client's reply must be ok.
fn start(d: &Daemon, exp: &Path, out: &Path, speed: &str) {
    let o = d.client(
        "start",
        &[
            OsStr::new("--experiment"),
            exp.as_os_str(),
            OsStr::new("--out"),
            out.as_os_str(),
            OsStr::new("--speed"),
            OsStr::new(speed),
        ],
    );
    assert!(o.status.success(), "daq start {}: {}", out.display(), String::from_utf8_lossy(&o.stderr));
}

/// How a soak run ends.
#[derive(Clone, Copy, Debug, PartialEq)]
enum End {
    Completed,
    Stop,
    Abort,
}

#[test]
fn two_hundred_runs_through_the_socket_leave_memory_and_descriptors_flat() {
    let dir = tempfile::tempdir().unwrap();
    let (short, long) = (write(dir.path(), "short.toml", SHORT), write(dir.path(), "long.toml", LONG));
    let runs = dir.path().join("lab/runs/today");
    let d = Daemon::start(&ufsc(), &dir.path().join("daq.sock"), &runs, |_| {});
    assert!(runs.is_dir(), "daq serve creates its runs folder");
    assert!(d.log().contains("created the runs folder"), "and says so: {}", d.log());

    let mut figures: Vec<(usize, u64, usize)> = Vec::new();
    let mut made: Vec<(PathBuf, End)> = Vec::new();
    for i in 1..=200usize {
        let end = match i % 5 {
            3 => End::Stop,
            4 => End::Abort,
            _ => End::Completed,
        };
        let out = runs.join(format!("run-{i:03}.mcap"));
        if end == End::Completed {
            start(&d, &short, &out, "max");
        } else {
            start(&d, &long, &out, "realtime");
            wait_for("the run to be under way", || d.status()["ticks"].as_u64().unwrap_or(0) > 0);
            let o = d.client(if end == End::Stop { "stop" } else { "abort" }, &[]);
            assert!(o.status.success(), "run {i}: {}", String::from_utf8_lossy(&o.stderr));
        }
        let st = d.wait_idle();
        let last = &st["last"];
        assert_eq!(last["error"], Value::Null, "run {i}: {last}");
        let trips: Vec<&str> = last["trips"].as_array().unwrap().iter().filter_map(Value::as_str).collect();
        match end {
            End::Completed => {
                assert!(trips.is_empty(), "run {i}: {last}");
                assert_eq!(last["samples"], 500, "run {i}: {last}");
            }
            End::Stop => assert_eq!(trips, ["stop"], "run {i}: {last}"),
            End::Abort => assert_eq!(trips, ["abort"], "run {i}: {last}"),
        }
        assert_eq!(st["runs"], i as u64, "run {i}");
        if [1, 10, 50, 100, 150, 200].contains(&i) {
            figures.push((i, d.rss_kb(), d.open_fds()));
        }
        made.push((out, end));
    }
    for (i, rss, fds) in &figures {
        eprintln!("soak: after run {i:3}: RSS {rss} kB, {fds} open file descriptors");
    }
    let (first, warm, last) = (figures[0], figures[1], figures[figures.len() - 1]);
    assert!(figures.iter().all(|f| f.2 <= first.2), "file descriptors grew: {figures:?}");
    // The first long runs leave the allocator holding what a run needs at most (the
    // writer's 9 MB queue, per-thread arenas); from then on memory must stay flat. A
    // leak of one run's queue would add 9 MB a run, 1.7 GB over the 190 runs after
    // `warm`; 4 MB is allocator noise.
    assert!(last.1 <= warm.1 + 4096, "RSS grew from {} kB (run 10) to {} kB (run 200): {figures:?}", warm.1, last.1);

    // Every recording opens, and says how it ended.
    for (out, end) in &made {
        let rec = Recording::open(out).unwrap_or_else(|e| panic!("{e}"));
        let trips: Vec<&str> =
            rec.events.iter().filter(|e| e.kind == EventKind::Trip).map(|e| e.name.as_str()).collect();
        let want: &[&str] = match end {
            End::Completed => &[],
            End::Stop => &["stop"],
            End::Abort => &["abort"],
        };
        assert_eq!(trips, want, "{}", out.display());
        assert!(rec.events.iter().any(|e| e.kind == EventKind::RunEnd), "{}: run_end", out.display());
    }
}

#[test]
fn a_disk_that_fills_during_a_recording_trips_the_run_and_keeps_what_was_written() {
    const LIMIT: u64 = 1_500_000;
    let dir = tempfile::tempdir().unwrap();
    let steps = write(dir.path(), "steps.toml", STEPS);
    let runs = dir.path().join("runs");
    // The daemon's files stop growing at 1.5 MB, as on a full disk (EFBIG).
    let d = Daemon::start(&ufsc(), &dir.path().join("daq.sock"), &runs, |c| limit_file_size(c, LIMIT));

    let out = runs.join("full.mcap");
    start(&d, &steps, &out, "max");
    let st = d.wait_idle();
    let last = &st["last"];
    eprintln!("disk full: daemon reported {last}");
    assert_eq!(last["trips"], serde_json::json!(["disk_full"]), "{last}");
    let error = last["error"].as_str().unwrap_or_else(|| panic!("the run reports why: {last}"));
    assert!(error.contains("the disk is full") && error.contains("daq recover"), "{error}");
    let written = last["samples"].as_u64().unwrap();
    assert!(written > 0 && written < 20_000, "the run ended early: {written} ticks");

    // What was written up to the failure is there, and `daq recover` rebuilds it.
    let active = runs.join("full.mcap.active");
    assert!(!out.exists(), "no complete file claims to be the whole run");
    let size = std::fs::metadata(&active).unwrap().len();
    assert!(size <= LIMIT, "{size} bytes");
    let recovered = dir.path().join("recovered.mcap");
    run_ok(daq().arg("recover").arg(&active).arg("--out").arg(&recovered), "daq recover");
    let rec = Recording::open(&recovered).unwrap_or_else(|e| panic!("{e}"));
    let kept = rec.sensors.len() as u64;
    let seq = rec.sensors.seq();
    assert!(seq.iter().enumerate().all(|(k, &s)| s == k as u64), "kept ticks are contiguous from 0");
    eprintln!(
        "disk full: {size} of {LIMIT} bytes written; {kept} of {written} ticks kept ({:.1} s of {:.1} s)",
        kept as f64 / 1e3,
        written as f64 / 1e3
    );
    // Lost at most: the chunk being written (a second of samples) and what the loop
    // had queued for the writer (32768 messages, four a tick, at --speed max).
    assert!(kept > 0 && kept <= written && written - kept <= 1_000 + 32_768 / 4, "kept {kept} of {written}");

    // The daemon goes on serving; with the disk still full the next run says so too.
    let again = runs.join("again.mcap");
    start(&d, &steps, &again, "max");
    let st = d.wait_idle();
    assert_eq!(st["last"]["trips"], serde_json::json!(["disk_full"]), "{}", st["last"]);
    assert_eq!(st["runs"], 2);
}

#[test]
fn a_disk_too_full_for_the_file_header_refuses_the_start_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let steps = write(dir.path(), "steps.toml", STEPS);
    let runs = dir.path().join("runs");
    let d = Daemon::start(&ufsc(), &dir.path().join("daq.sock"), &runs, |c| limit_file_size(c, 2_000));
    let out = runs.join("never.mcap");
    let o = d.client(
        "start",
        &[
            OsStr::new("--experiment"),
            steps.as_os_str(),
            OsStr::new("--out"),
            out.as_os_str(),
            OsStr::new("--speed"),
            OsStr::new("max"),
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("the disk is full"), "{err}");
    assert!(!runs.join("never.mcap.active").exists(), "no half-written header is left to block the next try");
    assert_eq!(d.status()["state"], "idle");
}
