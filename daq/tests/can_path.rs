//! The CAN path end to end: daemon → command frames over a SocketCAN socket (a Unix
//! `SOCK_SEQPACKET` pair through the `socketcan` crate) → booster emulator → virtual
//! rig, against the direct sim backend; the boards' watchdog when the daemon stops;
//! configuration mismatch and lost configuration reported as backend failures (the
//! loop's `backend_failure` trip).

use booster::bus::socket_pair;
use booster::emulator::{Emulator, EmulatorThread, Fault};
use booster::protocol::{BoardState, VALVES};
use daq::backend::calibration::ScanCalibration;
use daq::backend::can::{bus_delay, BoosterClient, BoosterSettings, CanSimBackend, DEFAULT_WATCHDOG, START_TIMEOUT};
use daq::backend::sim::SimBackend;
use daq::backend::{Backend, BackendError, Scan};
use model::controller::Controller;
use std::path::Path;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn rig() -> &'static config::rigfile::RigFile {
    static RF: OnceLock<config::rigfile::RigFile> = OnceLock::new();
    RF.get_or_init(|| config::rigfile::load(&root().join("rigs/ufsc-deha.toml")).unwrap())
}

fn twin() -> &'static config::virtual_rig::VirtualRig {
    static VR: OnceLock<config::virtual_rig::VirtualRig> = OnceLock::new();
    VR.get_or_init(|| config::virtual_rig::load(&root().join("rigs/virtual/ufsc-deha.toml")).unwrap())
}

fn settings() -> BoosterSettings {
    BoosterSettings::from_rig(&rig().boosters.expect("the UFSC rig documents its boosters"), DEFAULT_WATCHDOG).unwrap()
}

type Timeline = Vec<(u64, [bool; VALVES])>;

/// A closed-loop position run of `ticks` ticks on any backend (the loop's order:
/// read, calibrate, control, write). Returns the commands, the scans and, for the
/// direct backend, the valve timeline as the CAN backend records it.
fn run(b: &mut dyn Backend, ticks: u64, at: impl Fn(u64) -> f64) -> (Timeline, Vec<Scan>) {
    let rf = rig();
    let channels = b.capabilities().channels.clone();
    let cal = ScanCalibration::new(&channels, &twin().truth.sensors).unwrap();
    let ix = channels.iter().position(|c| c == "x").unwrap();
    let mut ctl = Controller::new(&rf.rig, &rf.rig.controller);
    let mut timeline: Timeline = vec![(0, [false; VALVES])];
    let mut scans = Vec::new();
    let mut scan = Scan::default();
    let mut si = Vec::new();
    for k in 0..ticks {
        let t = k as f64 * 1e-3;
        b.read_scan(&mut scan).unwrap();
        cal.apply(&scan.raw, &mut si);
        let x = *si[ix].as_ref().unwrap();
        // A step of the reference at 20 ms, back at 250 ms: forward and backward motion.
        let x_ref = if (0.02..0.25).contains(&t) { 0.09 } else { 0.05 };
        let cmd = ctl.step(t, x_ref, x).commands;
        b.write_command(&cmd, at(k)).unwrap();
        if timeline.last().is_some_and(|(_, v)| *v != cmd) {
            timeline.push((scan.index, cmd));
        }
        scans.push(scan.clone());
    }
    (timeline, scans)
}

#[test]
fn virtual_rig_through_the_can_path_has_the_same_valve_timeline_as_the_direct_sim() {
    let vr = twin();
    let ticks = 450;
    // The direct sim with each command sent as late as the CAN frame reaches the
    // boards (the emulated bus's delay, 76–230 µs).
    let mut direct = SimBackend::new(vr, 11, 0.05, 0.0).unwrap();
    let (commanded, direct_scans) = run(&mut direct, ticks, |k| k as f64 * 1e-3 + bus_delay(k));
    let mut can = CanSimBackend::new(SimBackend::new(vr, 11, 0.05, 0.0).unwrap(), settings()).unwrap();
    let (commanded_can, can_scans) = run(&mut can, ticks, |k| k as f64 * 1e-3);

    assert!(commanded.len() > 4, "the run switches valves: {commanded:?}");
    assert_eq!(commanded, commanded_can, "the controller saw the same bench");
    // What the emulator applied to the virtual rig is what the loop commanded, tick for tick.
    assert_eq!(can.timeline(), &commanded[..]);
    assert_eq!(direct_scans, can_scans, "identical scans: the CAN path adds the bus's delay and nothing else");
    let (a, b) = (direct.truth_state(), can.sim().truth_state());
    assert_eq!(a.x, b.x);
    assert!(commanded.iter().any(|(_, v)| v[..8].iter().any(|&o| o)), "LCU valves were driven");
    // The boards ran armed all along and rejected nothing.
    for board in can.emulator().boards() {
        assert_eq!(board.state(), BoardState::Armed);
        assert_eq!(board.rejected(), 0);
    }
}

#[test]
fn stalled_daemon_the_watchdog_switches_the_virtual_rig_valves_off() {
    let vr = twin();
    let mut b = CanSimBackend::new(SimBackend::new(vr, 3, 0.1, 0.0).unwrap(), settings()).unwrap();
    let mut all = [true; VALVES];
    all[1] = false; // not PA and RA together
    let mut scan = Scan::default();
    for _ in 0..40 {
        b.read_scan(&mut scan).unwrap();
        b.write_command(&all, 0.0).unwrap();
    }
    let last_sent = scan.index;
    assert_eq!(b.emulator().valves(), all);
    b.stop_sending();
    let mut failure = None;
    for _ in 0..40 {
        b.read_scan(&mut scan).unwrap();
        if let Err(e) = b.write_command(&all, 0.0) {
            failure = Some((scan.index, e));
            break;
        }
    }
    // The last valid command (tick 39) reached the boards 39 ms + its bus delay after
    // the start; the timeout is 20 ms, so they trip at the first moment their time is
    // past that: the scan at 59 ms, or tick 59's (unsent) command time plus its bus
    // delay, or the scan at 60 ms.
    let arrival = last_sent as f64 * 1e-3 + bus_delay(last_sent);
    let first_past = [(59e-3, 59), (59e-3 + bus_delay(59), 59), (60e-3, 60)]
        .into_iter()
        .find(|(t, _)| *t > arrival + 20e-3)
        .map(|(_, k)| k)
        .unwrap();
    let (_, off) = *b.timeline().last().unwrap();
    assert_eq!(off, [false; VALVES]);
    assert_eq!(b.timeline().last().unwrap().0, first_past);
    assert!(b.emulator().boards().iter().all(|x| x.state() == BoardState::WatchdogTripped));
    let (at, e) = failure.expect("the daemon sees the boards trip");
    assert_eq!(at, first_past);
    assert!(matches!(&e, BackendError::Failed(m) if m.contains("watchdog tripped")), "{e}");
    // The valves follow in the virtual rig (LCU valves NC close, pump valves NO open);
    // the backend has failed, so advance the virtual rig itself.
    for _ in 0..150 {
        b.sim_mut().read_scan(&mut scan).unwrap();
    }
    assert!(b.sim().valve_opening(model::Valve::PA) < 0.01);
    assert!(b.sim().valve_opening(model::Valve::P1) > 0.99);
}

/// The environment variable that makes [`killed_daemon_child`] the daemon process of
/// [`killed_daemon_the_boards_drop_all_outputs_after_the_timeout`] (its value: the
/// descriptor of the daemon's end of the CAN socket pair).
const CHILD_FD_VAR: &str = "DAQ_CAN_CHILD_FD";
/// The descriptor the daemon's end of the socket pair gets in the child.
const CHILD_FD: libc::c_int = 3;
/// The prefix of the child's protocol lines on its stdout (libtest prints there too).
const CHILD_TAG: &str = "DAQ_CAN_CHILD";
/// Commands the child sends before it reports ready.
const CHILD_READY_AFTER: u32 = 50;
/// The watchdog of the killed-daemon test: 200 ms (20 ms in the simulated-time test
/// above): it runs in wall-clock time on a shared 2-core machine beside the other
/// tests, and a descheduled daemon process (or test thread) must not look like a
/// dead one. 255 ms is the longest the configuration frame can carry.
const KILL_WATCHDOG: Duration = Duration::from_millis(200);

/// `CLOCK_MONOTONIC` in nanoseconds: one clock for the test and its child process (what
/// `Instant` reads on Linux, so it also orders with the emulator thread's clock).
fn mono_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid timespec for clock_gettime to fill.
    let r = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    assert_eq!(r, 0, "clock_gettime: {}", std::io::Error::last_os_error());
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn ms(ns: u64) -> f64 {
    ns as f64 * 1e-6
}

/// The daemon process of the killed-daemon test: the daemon's real CAN client on the
/// socket it inherited as descriptor 3, commanding every valve on every millisecond
/// until it is killed. Run as a test without [`CHILD_FD_VAR`], it does nothing.
///
/// Protocol on stdout (one line each, flushed): `DAQ_CAN_CHILD SENT <counter>
/// <ns>` after each command (`<ns>`: `CLOCK_MONOTONIC` read just *before* the send, so
/// the board received that command no earlier), and `DAQ_CAN_CHILD READY` once after
/// the first [`CHILD_READY_AFTER`] commands. Any error (the boards not armed, the socket
/// or stdout gone) panics, so the child does not outlive a dead test.
#[test]
fn killed_daemon_child() {
    use booster::bus::CanSocket;
    use std::io::Write;
    use std::os::fd::{FromRawFd, OwnedFd};
    let Ok(fd) = std::env::var(CHILD_FD_VAR) else { return };
    let fd: libc::c_int = fd.parse().expect("a descriptor number");
    // SAFETY: the parent dup2'ed the daemon's end of the socket pair to this descriptor
    // for this process; nothing else here owns it.
    let sock = CanSocket::from(unsafe { OwnedFd::from_raw_fd(fd) });
    let settings = BoosterSettings::from_rig(&rig().boosters.unwrap(), KILL_WATCHDOG).unwrap();
    let mut c = BoosterClient::new(sock, settings);
    // A loaded machine may be slow to schedule the emulator thread: be patient (only a
    // failing handshake waits this long).
    c.start(START_TIMEOUT * 20).expect("handshake with the emulator");
    let mut out = std::io::stdout().lock();
    let v = [true; VALVES];
    for n in 1u32.. {
        let t = mono_ns();
        c.send_command(&v, u64::from(n), || f64::from(n) * 1e-3).expect("command sent");
        writeln!(out, "{CHILD_TAG} SENT {} {t}", c.counter()).unwrap();
        if n == CHILD_READY_AFTER {
            writeln!(out, "{CHILD_TAG} READY").unwrap();
        }
        out.flush().unwrap();
        c.poll().expect("the boards follow the daemon");
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// What the test reads from the child's stdout.
enum ChildLine {
    Ready,
    /// Counter and `CLOCK_MONOTONIC` before the send, in ns.
    Sent(u8, u64),
    Eof,
}

/// Kills (SIGKILL) and reaps the child on every way out of the test.
struct ChildGuard(std::process::Child);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn killed_daemon_the_boards_drop_all_outputs_after_the_timeout() {
    use booster::bus::CanSocket;
    use booster::CanBus;
    use std::io::BufRead;
    use std::os::fd::{AsFd, AsRawFd};
    use std::os::unix::process::CommandExt;
    use std::process::{Command, Stdio};
    use std::sync::mpsc;

    let (daemon, boards) = socket_pair().unwrap();
    // A second handle on the boards' end, to leave a frame unread in the daemon's
    // receive queue when it dies (below).
    let inject = CanSocket::from(boards.as_fd().try_clone_to_owned().unwrap());
    let emu = EmulatorThread::spawn(boards, Emulator::bench()).unwrap();
    // The daemon: this test binary again, running only `killed_daemon_child`, with the
    // daemon's end of the pair as its descriptor 3.
    let src = daemon.as_raw_fd();
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.args(["--exact", "killed_daemon_child", "--nocapture", "--test-threads=1"])
        .env(CHILD_FD_VAR, CHILD_FD.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    // SAFETY: between fork and exec the closure only makes async-signal-safe calls
    // (dup2, fcntl, prctl) on descriptors it does not otherwise touch.
    unsafe {
        cmd.pre_exec(move || {
            if src == CHILD_FD {
                // dup2 onto itself would keep FD_CLOEXEC: clear it.
                if libc::fcntl(src, libc::F_SETFD, 0) == -1 {
                    return Err(std::io::Error::last_os_error());
                }
            } else if libc::dup2(src, CHILD_FD) == -1 {
                return Err(std::io::Error::last_os_error());
            }
            // Belt and braces: the child dies with the test (it also panics once the
            // emulator's end of the socket is closed).
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            Ok(())
        });
    }
    let mut child = ChildGuard(cmd.spawn().expect("spawn the daemon process"));
    // Only the child holds the daemon's end now: killing it closes the socket, as on
    // the bench.
    drop(daemon);

    let stdout = child.0.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    let reader = std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            let mut w = line.split_whitespace();
            if w.next() != Some(CHILD_TAG) {
                continue; // libtest's own lines
            }
            let msg = match (w.next(), w.next(), w.next()) {
                (Some("READY"), ..) => ChildLine::Ready,
                (Some("SENT"), Some(n), Some(t)) => ChildLine::Sent(n.parse().unwrap(), t.parse().unwrap()),
                _ => panic!("child: {line}"),
            };
            if tx.send(msg).is_err() {
                break;
            }
        }
        let _ = tx.send(ChildLine::Eof);
    });

    // Wait for the child to run: exec, handshake, 50 commands.
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut last_sent = None;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(ChildLine::Ready) => break,
            Ok(ChildLine::Sent(n, t)) => last_sent = Some((n, t)),
            Ok(ChildLine::Eof) => {
                let status = child.0.wait();
                panic!("the daemon process ended before it was ready: {status:?}");
            }
            Err(_) => panic!("the daemon process was not ready within 20 s (last command: {last_sent:?})"),
        }
    }
    assert!(last_sent.is_some_and(|(n, _)| u32::from(n) == CHILD_READY_AFTER), "{last_sent:?}");
    // Let it run a little longer, so the kill falls anywhere in its loop.
    std::thread::sleep(Duration::from_millis(20));
    assert_eq!(emu.lock().valves(), [true; VALVES], "the boards follow the daemon process");

    // A killed daemon usually leaves status frames unread; closing a socket with unread
    // data resets the connection (the emulator then reads ECONNRESET, not end of file).
    // Make that certain: stop the child, queue a frame for it, then kill it. In between,
    // let the emulator take in every command the child sent (its receive queue empty):
    // it stops reading once it finds the peer gone, so a backlog left by a descheduled
    // emulator thread would be lost and the timeout would seem to run from an earlier
    // command.
    let pid = child.0.id() as libc::pid_t;
    // SAFETY: plain syscalls on our own child's pid (not yet reaped: the guard holds it).
    let stopped = unsafe {
        let mut st = 0;
        libc::kill(pid, libc::SIGSTOP) == 0
            && libc::waitpid(pid, &mut st, libc::WUNTRACED) == pid
            && libc::WIFSTOPPED(st)
    };
    assert!(stopped, "SIGSTOP the daemon process: {}", std::io::Error::last_os_error());
    let stopped_at = mono_ns();
    loop {
        let mut queued: libc::c_int = 0;
        // SAFETY: FIONREAD writes one int; `inject` is an open socket.
        let r = unsafe { libc::ioctl(inject.as_raw_fd(), libc::FIONREAD, &mut queued) };
        assert_eq!(r, 0, "FIONREAD: {}", std::io::Error::last_os_error());
        if queued == 0 {
            break;
        }
        assert!(mono_ns() - stopped_at < 5_000_000_000, "the emulator does not read its commands");
        std::thread::sleep(Duration::from_micros(100));
    }
    inject.send(&booster::Frame::new(0x7FF, &[]).unwrap()).unwrap();
    drop(inject);
    // SIGKILL: no goodbye frame; the kernel closes the socket when the process is gone.
    child.0.kill().unwrap();
    let killed = mono_ns();
    let on_at_kill = emu.lock().valves();
    let mut reaped = None;
    let mut off = None;
    while mono_ns() - killed < 1_000_000_000 {
        if reaped.is_none() {
            if let Some(status) = child.0.try_wait().unwrap() {
                reaped = Some((mono_ns(), status));
            }
        }
        if emu.lock().valves() == [false; VALVES] {
            off = Some(mono_ns());
            break;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    let status = match reaped {
        Some((_, s)) => s,
        None => child.0.wait().unwrap(),
    };
    let reaped_after = reaped.map(|(t, _)| t - killed);
    // The child's last report: the last command it sent before it died.
    let mut reports = 0u32;
    while let Ok(m) = rx.recv_timeout(Duration::from_secs(5)) {
        match m {
            ChildLine::Sent(n, t) => {
                last_sent = Some((n, t));
                reports += 1;
            }
            ChildLine::Ready => {}
            ChildLine::Eof => break,
        }
    }
    reader.join().unwrap();
    let (last_counter, last_ns) = last_sent.unwrap();

    use std::os::unix::process::ExitStatusExt;
    assert_eq!(status.signal(), Some(libc::SIGKILL), "the daemon process was killed: {status:?}");
    assert_eq!(on_at_kill, [true; VALVES], "outputs were on when the daemon died");
    let Some(off) = off else {
        let outputs = emu.lock().valves();
        panic!("outputs {outputs:?} still on 1 s after the kill; the emulator thread: {:?}", emu.stop());
    };
    let (off_after_kill, off_after_last) = (off - killed, off - last_ns);
    eprintln!(
        "watchdog {KILL_WATCHDOG:?}: all outputs off {:.2} ms after SIGKILL, {:.2} ms after the daemon's last \
         command (counter {last_counter}, {:.2} ms before the kill, {} reported after READY; SIGSTOP {:.3} ms \
         before the kill); daemon reaped {} after the kill",
        ms(off_after_kill),
        ms(off_after_last),
        ms(killed.saturating_sub(last_ns)),
        reports,
        ms(killed - stopped_at),
        reaped_after.map_or("after the outputs went off".into(), |t| format!("{:.2} ms", ms(t))),
    );
    // The board received the last command no earlier than `last_ns`, and trips only once
    // more than the timeout has passed since the last valid command.
    assert!(
        off_after_last >= KILL_WATCHDOG.as_nanos() as u64,
        "not before the timeout: off {:.2} ms after the last command",
        ms(off_after_last)
    );
    assert!(off_after_kill <= 600_000_000, "off {:.2} ms after the kill", ms(off_after_kill));
    // Latched: still off (tripped) later, though nothing re-armed the boards.
    std::thread::sleep(Duration::from_millis(60));
    {
        let e = emu.lock();
        assert_eq!(e.valves(), [false; VALVES]);
        assert!(e.boards().iter().all(|b| b.state() == BoardState::WatchdogTripped));
    }
    // The emulator's thread outlived the closed socket: it is still serving (it only
    // returns when stopped) and stops without an error.
    emu.stop().expect("the emulator thread survived the daemon's death");
}

#[test]
fn configuration_mismatch_is_reported_by_the_first_scan() {
    let vr = twin();
    let mut emu = Emulator::bench();
    emu.board_mut(0).unwrap().inject(Fault::Supply(20.0)); // cannot give V_PEAK = 24 V
    let mut b = CanSimBackend::with_emulator(SimBackend::new(vr, 1, 0.1, 0.0).unwrap(), settings(), emu).unwrap();
    let mut scan = Scan::default();
    let e = b.read_scan(&mut scan).unwrap_err().to_string();
    assert!(e.contains("booster board 0: configuration mismatch"), "{e}");
    assert!(e.contains("V_PEAK sent 24.00 V, confirmed 20.00 V"), "{e}");
    assert!(b.write_command(&[false; VALVES], 0.0).is_err());
    assert!(matches!(b.health(), daq::backend::Health::Failed(_)));
}

#[test]
fn a_board_that_loses_its_configuration_fails_the_run() {
    let vr = twin();
    let mut b = CanSimBackend::new(SimBackend::new(vr, 1, 0.1, 0.0).unwrap(), settings()).unwrap();
    let mut scan = Scan::default();
    for _ in 0..5 {
        b.read_scan(&mut scan).unwrap();
        b.write_command(&[false; VALVES], 0.0).unwrap();
    }
    b.emulator_mut().board_mut(1).unwrap().power_cycle();
    b.read_scan(&mut scan).unwrap();
    let e = b.write_command(&[false; VALVES], 0.0).unwrap_err().to_string();
    assert!(e.contains("booster board 1 is unconfigured"), "{e}");
}

#[test]
fn a_silent_board_fails_the_run() {
    let vr = twin();
    let mut b = CanSimBackend::new(SimBackend::new(vr, 1, 0.1, 0.0).unwrap(), settings()).unwrap();
    b.emulator_mut().board_mut(0).unwrap().inject(Fault::Silent);
    let mut scan = Scan::default();
    let mut err = None;
    for _ in 0..100 {
        b.read_scan(&mut scan).unwrap();
        if let Err(e) = b.write_command(&[false; VALVES], 0.0) {
            err = Some((scan.index, e.to_string()));
            break;
        }
    }
    let (k, e) = err.expect("silence detected");
    assert!(e.contains("booster board 0 silent"), "{e}");
    assert!((50..=60).contains(&k), "after about 50 ticks: {k}");
}

#[test]
fn configuration_mismatch_is_a_trip_in_the_loop_and_the_recording() {
    use daq::backend::Plant;
    use daq::runner::{RunControl, Speed};
    use daq::session::{self, BackendChoice, RunSpec};
    use recording::{EventKind, Recording};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    let dir = tempfile::tempdir().unwrap();
    let experiment = dir.path().join("mismatch.toml");
    std::fs::write(
        &experiment,
        "kind = \"position\"\nname = \"mismatch\"\nduration = \"0.5 s\"\n[initial]\nx = \"100 mm\"\n\
         [[reference]]\nhold = { duration = \"0.5 s\" }\n",
    )
    .unwrap();
    let out = dir.path().join("mismatch.mcap");
    let spec = RunSpec {
        rig: root().join("rigs/ufsc-deha.toml"),
        experiment,
        backend: BackendChoice::Sim { virtual_rig: None, seed: 1 },
        out: out.clone(),
        speed: Speed::Max,
        pressure_limit: None,
    };
    // The run as `daq run` assembles it, its valve commands through a board whose
    // supply reads 20 V where 24 V is configured.
    let prepared = session::prepare_wrapped(&spec, &mut |sim| {
        let mut emu = Emulator::bench();
        emu.board_mut(0).unwrap().inject(Fault::Supply(20.0));
        Ok(Box::new(CanSimBackend::with_emulator(sim, settings(), emu)?) as Box<dyn Plant + Send>)
    })
    .unwrap();
    let summary =
        session::execute(prepared, &Arc::new(RunControl::default()), &AtomicBool::new(false), |_| {}).unwrap();
    let report = summary.report;
    assert_eq!(report.trips.len(), 1, "{:?}", report.trips);
    assert_eq!(report.trips[0].name, "backend_failure");
    assert!(report.trips[0].detail.contains("configuration mismatch"), "{}", report.trips[0].detail);
    let rec = Recording::open(&out).unwrap();
    let trip = rec.events.iter().find(|e| e.kind == EventKind::Trip).expect("trip event");
    assert!(trip.data["message"].as_str().unwrap().contains("V_PEAK sent 24.00 V, confirmed 20.00 V"));
    assert_eq!(rec.sensors.len(), 0, "no sample is taken from a misconfigured bench");
}
