//! What the end-to-end tests share: the workspace, the built binaries, and a daemon
//! (`daq serve`) started and spoken to as a technician does, through its socket.
//!
//! The binaries are the ones `cargo test --workspace` (or `cargo build`) just built
//! next to the test executable: `target/<profile>/daq`, `identify`, `validate`. A
//! test binary run on its own (`cargo test -p end-to-end`) after a code change needs
//! `cargo build --workspace` first, or it runs the previous build.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The workspace root (the parent of `tests/`).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ sits in the workspace").to_path_buf()
}

/// The documented UFSC rig file.
pub fn ufsc() -> PathBuf {
    workspace_root().join("rigs/ufsc-deha.toml")
}

/// Path of a built binary of the workspace (`daq`, `identify`, `validate`).
pub fn binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable's path");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe.parent().and_then(Path::parent).expect("the test executable sits in target/<profile>/deps");
    let p = dir.join(name);
    assert!(
        p.is_file(),
        "{} is not built: run `cargo build --workspace` (or `cargo test --workspace`, which builds it)",
        p.display()
    );
    p
}

/// A command running the binary `name` in the workspace root.
pub fn command(name: &str) -> Command {
    let mut c = Command::new(binary(name));
    c.current_dir(workspace_root());
    c
}

/// The `daq` binary, in the workspace root.
pub fn daq() -> Command {
    command("daq")
}

/// Runs `c`; panics with its stderr unless it exits 0; returns (stdout, stderr).
pub fn run_ok(c: &mut Command, what: &str) -> (String, String) {
    let o = c.output().unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
    let (out, err) = (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned());
    assert!(o.status.success(), "{what}: exit {:?}\nstderr:\n{err}", o.status.code());
    (out, err)
}

/// Runs `c` with `--json`-style output: the one JSON object on stdout.
pub fn run_json(c: &mut Command, what: &str) -> serde_json::Value {
    let (out, err) = run_ok(c, what);
    serde_json::from_str(out.trim())
        .unwrap_or_else(|e| panic!("{what}: stdout is not one JSON object ({e}): {out}\n{err}"))
}

/// `daq run --rig rigs/ufsc-deha.toml --virtual-rig VIRTUAL --experiment EXPERIMENT
/// --speed max --seed SEED` into `DIR/NAME-STEM-SEED.mcap` (STEM: the experiment file's
/// stem), as the lab records on a virtual rig: the daemon gets the documented rig, the
/// truth only through the virtual rig it simulates. A recording is never overwritten,
/// so an old one is removed first.
pub fn record_virtual(virtual_rig: &str, name: &str, experiment: &str, seed: u64, dir: &Path) -> PathBuf {
    let stem = Path::new(experiment).file_stem().expect("an experiment file").to_string_lossy().into_owned();
    let out = dir.join(format!("{name}-{stem}-{seed}.mcap"));
    let _ = std::fs::remove_file(&out);
    run_ok(
        daq()
            .args(["run", "--rig", "rigs/ufsc-deha.toml", "--virtual-rig", virtual_rig, "--experiment", experiment])
            .arg("--out")
            .arg(&out)
            .args(["--speed", "max", "--seed", &seed.to_string()]),
        &format!("daq run {experiment} on {virtual_rig} (seed {seed})"),
    );
    out
}

/// [`record_virtual`] made once per test process and shared by every test that asks for
/// the same (virtual rig, experiment, seed); concurrent askers wait for the one recording.
pub fn shared_recording(virtual_rig: &str, name: &str, experiment: &str, seed: u64, dir: &Path) -> PathBuf {
    use std::collections::HashMap;
    use std::sync::{Arc, Mutex, OnceLock};
    type Made = HashMap<(String, String, u64), Arc<OnceLock<PathBuf>>>;
    static MADE: OnceLock<Mutex<Made>> = OnceLock::new();
    let slot = {
        let mut made = MADE.get_or_init(Default::default).lock().expect("the recordings' registry");
        Arc::clone(made.entry((virtual_rig.to_string(), experiment.to_string(), seed)).or_default())
    };
    slot.get_or_init(|| {
        std::fs::create_dir_all(dir).expect("the recordings' directory");
        record_virtual(virtual_rig, name, experiment, seed, dir)
    })
    .clone()
}

/// Polls `f` every 20 ms for up to 60 s (a loaded 2-core machine is slow, never
/// this slow); panics naming `what` when it never holds.
pub fn wait_for(what: &str, mut f: impl FnMut() -> bool) {
    let start = Instant::now();
    while !f() {
        assert!(start.elapsed() < Duration::from_secs(60), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A `daq serve` child process; killed (and its socket removed) when dropped.
pub struct Daemon {
    /// The child.
    pub child: Child,
    /// Its control socket.
    pub socket: PathBuf,
}

impl Daemon {
    /// Starts `daq serve --rig RIG --socket SOCKET --runs RUNS`, `prepare` applied to
    /// the command first (e.g. a resource limit), and waits until it answers `status`.
    /// Its stderr goes to `SOCKET.log` (see [`Daemon::log`]).
    pub fn start(rig: &Path, socket: &Path, runs: &Path, prepare: impl FnOnce(&mut Command)) -> Daemon {
        let mut c = daq();
        c.arg("serve").arg("--rig").arg(rig).arg("--socket").arg(socket).arg("--runs").arg(runs);
        let log = std::fs::File::create(socket.with_extension("log")).expect("the daemon's log file");
        c.stdin(Stdio::null()).stdout(Stdio::null()).stderr(log);
        prepare(&mut c);
        let child = c.spawn().expect("daq serve starts");
        let mut d = Daemon { child, socket: socket.to_path_buf() };
        wait_for("the daemon's socket", || {
            if let Ok(Some(st)) = d.child.try_wait() {
                panic!("daq serve exited at start-up: {st}: {}", d.log());
            }
            socket.exists() && d.try_status().is_some()
        });
        d
    }

    /// What the daemon wrote on stderr so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.socket.with_extension("log")).unwrap_or_default()
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// `daq status --socket S --json`, if the daemon answers.
    pub fn try_status(&self) -> Option<serde_json::Value> {
        let o = daq().arg("status").arg("--socket").arg(&self.socket).arg("--json").output().ok()?;
        if !o.status.success() {
            return None;
        }
        serde_json::from_slice(&o.stdout).ok()
    }

    /// `daq status`, which must answer.
    pub fn status(&self) -> serde_json::Value {
        self.try_status().expect("the daemon answers status")
    }

    /// `daq <cmd> --socket S` with `args`; the client's output.
    pub fn client(&self, cmd: &str, args: &[&std::ffi::OsStr]) -> std::process::Output {
        daq().arg(cmd).arg("--socket").arg(&self.socket).args(args).output().expect("the daq client runs")
    }

    /// Waits until no run is in progress; returns the status then.
    pub fn wait_idle(&self) -> serde_json::Value {
        let mut last = serde_json::Value::Null;
        wait_for("the run to end", || {
            last = self.status();
            last["state"] == "idle"
        });
        last
    }

    /// Resident memory of the daemon [kB] (Linux `/proc`).
    pub fn rss_kb(&self) -> u64 {
        let s = std::fs::read_to_string(format!("/proc/{}/status", self.pid())).expect("/proc/PID/status");
        s.lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .expect("VmRSS in /proc/PID/status")
    }

    /// Open file descriptors of the daemon (Linux `/proc`).
    /// Open file descriptors of the daemon once it has settled: the fewest seen over
    /// 200 ms. The connection of the request that just returned may still be closing
    /// in the daemon's socket task for a moment; a leak stays open.
    pub fn open_fds(&self) -> usize {
        let count = || std::fs::read_dir(format!("/proc/{}/fd", self.pid())).expect("/proc/PID/fd").count();
        let mut fewest = count();
        for _ in 0..10 {
            std::thread::sleep(std::time::Duration::from_millis(20));
            fewest = fewest.min(count());
        }
        fewest
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.socket);
    }
}

/// The Python interpreter for the interoperability checks: `DEHA_PYTHON` (`.ci/run`
/// makes a venv from `tests/python/requirements.txt` and exports it). Unset: the test
/// prints a skip notice and returns `None`, except under `CI=true`, where it fails.
pub fn python(test: &str) -> Option<PathBuf> {
    match std::env::var_os("DEHA_PYTHON") {
        Some(p) if !p.is_empty() => Some(PathBuf::from(p)),
        _ => {
            if std::env::var("CI").as_deref() == Ok("true") {
                panic!("{test}: DEHA_PYTHON is not set, but CI=true: the Python checks must run in CI");
            }
            eprintln!(
                "SKIPPED {test}: set DEHA_PYTHON to a Python with tests/python/requirements.txt installed \
                 (python3 -m venv .venv && .venv/bin/pip install -r tests/python/requirements.txt)"
            );
            None
        }
    }
}

/// Sets the file-size limit (`RLIMIT_FSIZE`, bytes) of the process `c` starts: every
/// file it writes stops growing there, as on a full disk (writes fail with `EFBIG`).
pub fn limit_file_size(c: &mut Command, bytes: u64) {
    use std::os::unix::process::CommandExt;
    // SAFETY: setrlimit is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        c.pre_exec(move || {
            let lim = libc::rlimit { rlim_cur: bytes as libc::rlim_t, rlim_max: bytes as libc::rlim_t };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}
