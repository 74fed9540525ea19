//! The daemon: `daq serve` with `start`/`status`/`stop` over its socket, one run at a
//! time, leftovers recovered at start-up, and SIGTERM closing a well-formed file.

mod common;

use common::{daq, ufsc};
use recording::{EventKind, Recording};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const LONG: &str = r#"
kind = "position"
name = "long-hold"
duration = "60 s"
[initial]
x = "80 mm"
[[reference]]
hold = { duration = "1 s" }
[[reference]]
step = { to = "100 mm" }
[[reference]]
hold = { duration = "59 s" }
"#;

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_daq"))
}

/// Kills the daemon when the test ends, whatever happens.
struct Daemon(Child);

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn wait_for(what: &str, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < Duration::from_secs(60), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn status(socket: &Path) -> serde_json::Value {
    let o = daq().arg("status").arg("--socket").arg(socket).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn start(socket: &Path, exp: &Path, out: &Path, speed: &str) -> std::process::Output {
    daq()
        .arg("start")
        .arg("--socket")
        .arg(socket)
        .arg("--experiment")
        .arg(exp)
        .arg("--out")
        .arg(out)
        .args(["--speed", speed])
        .output()
        .unwrap()
}

#[test]
fn serve_start_status_stop_and_one_run_at_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("daq.sock");
    let exp = dir.path().join("long.toml");
    std::fs::write(&exp, LONG).unwrap();
    // A leftover of a crashed run is recovered when the daemon starts.
    let leftover = dir.path().join("crashed.mcap.active");
    {
        let short = dir.path().join("short.mcap");
        let o = daq()
            .args(["run", "--rig"])
            .arg(ufsc())
            .arg("--experiment")
            .arg(common::workspace_root().join("experiments/pump-leakage.toml"))
            .arg("--out")
            .arg(&short)
            .args(["--speed", "max"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::rename(&short, &leftover).unwrap();
    }
    let child = Command::new(bin())
        .arg("serve")
        .arg("--rig")
        .arg(ufsc())
        .arg("--socket")
        .arg(&socket)
        .arg("--runs")
        .arg(dir.path())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let _d = Daemon(child);
    wait_for("the socket", || socket.exists());
    assert!(dir.path().join("crashed.mcap").exists(), "leftover recovered at start-up");
    let mode = std::fs::metadata(&socket).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode & 0o007, 0, "no access for others: {mode:o}");

    assert_eq!(status(&socket)["state"], "idle");
    let out = dir.path().join("served.mcap");
    let o = start(&socket, &exp, &out, "realtime");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    wait_for("ticks", || status(&socket)["ticks"].as_u64().unwrap_or(0) > 200);
    let s = status(&socket);
    assert_eq!(s["state"], "running");
    assert_eq!(s["planned"], 60_000);

    // A second client cannot start a second run.
    let o = start(&socket, &exp, &dir.path().join("second.mcap"), "max");
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("already in progress"));
    assert!(!dir.path().join("second.mcap.active").exists());

    let o = daq().arg("stop").arg("--socket").arg(&socket).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    wait_for("idle", || status(&socket)["state"] == "idle");
    let last = &status(&socket)["last"];
    assert_eq!(last["trips"][0], "stop");
    let rec = Recording::open(&out).unwrap();
    assert!(rec.complete);
    let n = rec.sensors.len() as u64;
    assert!(n > 200 && n < 60_000);
    assert_eq!(last["samples"].as_u64(), Some(n));
    let trip = rec.events.iter().find(|e| e.kind == EventKind::Trip).unwrap();
    assert_eq!(trip.name, "stop");
    assert_eq!(rec.command.text("mode").unwrap().iter().last().unwrap(), Some("safe"));

    // Stopping when idle is refused.
    let o = daq().arg("stop").arg("--socket").arg(&socket).output().unwrap();
    assert_eq!(o.status.code(), Some(1));
}

#[test]
fn sigterm_during_a_run_closes_a_well_formed_file() {
    let dir = tempfile::tempdir().unwrap();
    let exp = dir.path().join("long.toml");
    std::fs::write(&exp, LONG).unwrap();
    let out = dir.path().join("term.mcap");
    let mut child = Command::new(bin())
        .args(["run", "--rig"])
        .arg(ufsc())
        .arg("--experiment")
        .arg(&exp)
        .arg("--out")
        .arg(&out)
        .args(["--speed", "realtime"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let status = child.wait().unwrap();
    assert!(status.success(), "a requested stop is a clean exit: {status:?}");
    assert!(!dir.path().join("term.mcap.active").exists());
    let rec = Recording::open(&out).unwrap();
    assert!(rec.complete, "summary section written");
    let n = rec.sensors.len();
    assert!(n > 500 && n < 60_000, "{n} samples");
    assert!(rec.sensors.seq().iter().enumerate().all(|(i, &s)| s == i as u64));
    let names: Vec<&str> = rec.events.iter().map(|e| e.name.as_str()).collect();
    assert!(names.contains(&"signal") && names.last() == Some(&"run_end"), "{names:?}");
}
