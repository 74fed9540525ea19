//! The CAN path end to end: daemon → command frames over a SocketCAN socket (a Unix
//! `SOCK_SEQPACKET` pair through the `socketcan` crate) → booster emulator → virtual
//! rig, against the direct sim backend; the boards' watchdog when the daemon stops;
//! configuration mismatch and lost configuration reported as backend failures (the
//! loop's `backend_failure` trip).

use booster::bus::socket_pair;
use booster::emulator::{Emulator, EmulatorThread, Fault};
use booster::protocol::{BoardState, VALVES};
use daq::backend::calibration::ScanCalibration;
use daq::backend::can::{BoosterClient, BoosterSettings, CanSimBackend, DEFAULT_WATCHDOG, START_TIMEOUT};
use daq::backend::sim::SimBackend;
use daq::backend::{Backend, BackendError, Scan};
use model::controller::Controller;
use std::path::Path;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn rig() -> &'static bench::rigfile::RigFile {
    static RF: OnceLock<bench::rigfile::RigFile> = OnceLock::new();
    RF.get_or_init(|| bench::rigfile::load(&root().join("rigs/ufsc-deha.toml")).unwrap())
}

fn twin() -> &'static bench::virtual_rig::VirtualRig {
    static VR: OnceLock<bench::virtual_rig::VirtualRig> = OnceLock::new();
    VR.get_or_init(|| bench::virtual_rig::load(&root().join("rigs/virtual/ufsc-deha.toml")).unwrap())
}

fn settings() -> BoosterSettings {
    BoosterSettings::from_rig(&rig().boosters.expect("the UFSC rig documents its boosters"), DEFAULT_WATCHDOG).unwrap()
}

type Timeline = Vec<(u64, [bool; VALVES])>;

/// A closed-loop position run of `ticks` ticks on any backend (the loop's order:
/// read, calibrate, control, write). Returns the commands, the scans and, for the
/// direct backend, the valve timeline as the CAN backend records it.
fn run(b: &mut dyn Backend, ticks: u64) -> (Timeline, Vec<Scan>) {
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
        b.write_command(&cmd).unwrap();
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
    let mut direct = SimBackend::new(vr, 11, 0.05, 0.0).unwrap();
    let (commanded, direct_scans) = run(&mut direct, ticks);
    let mut can = CanSimBackend::new(SimBackend::new(vr, 11, 0.05, 0.0).unwrap(), settings()).unwrap();
    let (commanded_can, can_scans) = run(&mut can, ticks);

    assert!(commanded.len() > 4, "the run switches valves: {commanded:?}");
    assert_eq!(commanded, commanded_can, "the controller saw the same bench");
    // What the emulator applied to the virtual rig is what the loop commanded, tick for tick.
    assert_eq!(can.timeline(), &commanded[..]);
    assert_eq!(direct_scans, can_scans, "identical scans: the CAN path adds no delay");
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
        b.write_command(&all).unwrap();
    }
    let last_sent = scan.index;
    assert_eq!(b.emulator().valves(), all);
    b.stop_sending();
    let mut failure = None;
    for _ in 0..40 {
        b.read_scan(&mut scan).unwrap();
        if let Err(e) = b.write_command(&all) {
            failure = Some((scan.index, e));
            break;
        }
    }
    // Last valid command at tick 39 (39 ms); the timeout is 20 ms, so the boards trip
    // at the first tick more than 20 ms later: 60 ms.
    let (_, off) = *b.timeline().last().unwrap();
    assert_eq!(off, [false; VALVES]);
    assert_eq!(b.timeline().last().unwrap().0, last_sent + 21);
    assert!(b.emulator().boards().iter().all(|x| x.state() == BoardState::WatchdogTripped));
    let (at, e) = failure.expect("the daemon sees the boards trip");
    assert_eq!(at, last_sent + 21);
    assert!(matches!(&e, BackendError::Failed(m) if m.contains("watchdog tripped")), "{e}");
    // The valves follow in the virtual rig (LCU valves NC close, pump valves NO open);
    // the backend has failed, so advance the virtual rig itself.
    for _ in 0..150 {
        b.sim_mut().read_scan(&mut scan).unwrap();
    }
    assert!(b.sim().valve_opening(model::Valve::PA) < 0.01);
    assert!(b.sim().valve_opening(model::Valve::P1) > 0.99);
}

#[test]
fn killed_daemon_the_boards_drop_all_outputs_after_the_timeout() {
    // A 50 ms watchdog here (20 ms in the simulated-time test above): this test runs in
    // wall-clock time on a shared machine, and a descheduled daemon thread must not
    // look like a dead one.
    let spec = rig().boosters.unwrap();
    let settings = BoosterSettings::from_rig(&spec, Duration::from_millis(50)).unwrap();
    let (daemon, boards) = socket_pair().unwrap();
    let emu = EmulatorThread::spawn(boards, Emulator::bench()).unwrap();
    // The daemon: handshake, then commands every millisecond until it is "killed":
    // the thread ends without any goodbye frame and its socket closes, as the kernel
    // does for a killed process.
    let daemon = std::thread::spawn(move || {
        let mut c = BoosterClient::new(daemon, settings);
        c.start(START_TIMEOUT).unwrap();
        let v = [true; VALVES];
        for _ in 0..60 {
            c.send_command(&v).unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
        let healthy = c.poll();
        (Instant::now(), healthy.map_err(|e| e.to_string()))
    });
    let (killed, healthy) = daemon.join().unwrap();
    assert_eq!(healthy, Ok(()), "the boards followed the daemon while it ran");
    let on_at_kill = emu.lock().valves();
    let mut off_after = None;
    while killed.elapsed() < Duration::from_millis(500) {
        if emu.lock().valves() == [false; VALVES] {
            off_after = Some(killed.elapsed());
            break;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    let off_after = off_after.expect("outputs dropped within 500 ms");
    assert_eq!(on_at_kill, [true; VALVES], "outputs were on when the daemon died");
    assert!(off_after >= Duration::from_millis(45), "not before the timeout: {off_after:?}");
    assert!(off_after <= Duration::from_millis(400), "{off_after:?}");
    // Latched: still off (tripped) later, though nothing re-armed the boards.
    std::thread::sleep(Duration::from_millis(60));
    let e = emu.lock();
    assert_eq!(e.valves(), [false; VALVES]);
    assert!(e.boards().iter().all(|b| b.state() == BoardState::WatchdogTripped));
    eprintln!("watchdog: all outputs off {off_after:?} after the daemon's last command");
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
    assert!(b.write_command(&[false; VALVES]).is_err());
    assert!(matches!(b.health(), daq::backend::Health::Failed(_)));
}

#[test]
fn a_board_that_loses_its_configuration_fails_the_run() {
    let vr = twin();
    let mut b = CanSimBackend::new(SimBackend::new(vr, 1, 0.1, 0.0).unwrap(), settings()).unwrap();
    let mut scan = Scan::default();
    for _ in 0..5 {
        b.read_scan(&mut scan).unwrap();
        b.write_command(&[false; VALVES]).unwrap();
    }
    b.emulator_mut().board_mut(1).unwrap().power_cycle();
    b.read_scan(&mut scan).unwrap();
    let e = b.write_command(&[false; VALVES]).unwrap_err().to_string();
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
        if let Err(e) = b.write_command(&[false; VALVES]) {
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
    use bench::recording::{Attachment, EventKind, Recording, RecordingWriter};
    use daq::program::{PositionProgram, Program};
    use daq::runner::{self, Channels, RunControl, RunOptions, Safety, Speed};
    use model::experiment::Profile;
    let (rf, vr) = (rig(), twin());
    let mut emu = Emulator::bench();
    emu.board_mut(0).unwrap().inject(Fault::Supply(20.0));
    let mut b = CanSimBackend::with_emulator(SimBackend::new(vr, 1, 0.1, 0.0).unwrap(), settings(), emu).unwrap();
    let channels = b.capabilities().channels.clone();
    let mut p = PositionProgram::new(
        Profile::constant(0.1),
        Profile::constant(0.0),
        0.5,
        Controller::new(&rf.rig, &rf.rig.controller),
    );
    p.bind(&channels).unwrap();
    let ch = Channels {
        calibration: ScanCalibration::new(&channels, &vr.truth.sensors).unwrap(),
        pressure_limits: vec![None; channels.len()],
        position: channels.iter().position(|c| c == "x"),
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mismatch.mcap");
    let meta = bench::recording::RunMetadata {
        operator: "t".into(),
        started_utc: bench::recording::rfc3339_from_unix_ns(0),
        host: "t".into(),
        software: bench::recording::Software { name: "daq".into(), version: "0".into(), git: "-".into() },
        backend: bench::recording::Backend::Sim,
        seed: Some(1),
        experiment: "mismatch".into(),
        rig: "ufsc-deha".into(),
        extra: Default::default(),
    };
    let mut w =
        RecordingWriter::create(&out, &meta, &[Attachment::toml("rig.toml", rf.text.clone())], &channels).unwrap();
    let opts = RunOptions { speed: Speed::Max, safety: Safety::from_rig(&rf.safety) };
    let report = runner::run(&mut b, &mut p, &ch, &opts, &mut w, &RunControl::default(), Vec::new());
    w.finish().unwrap();
    assert_eq!(report.trips.len(), 1, "{:?}", report.trips);
    assert_eq!(report.trips[0].name, "backend_failure");
    assert!(report.trips[0].detail.contains("configuration mismatch"), "{}", report.trips[0].detail);
    let rec = Recording::open(&out).unwrap();
    let trip = rec.events.iter().find(|e| e.kind == EventKind::Trip).expect("trip event");
    assert!(trip.data["message"].as_str().unwrap().contains("V_PEAK sent 24.00 V, confirmed 20.00 V"));
    assert_eq!(rec.sensors.len(), 0, "no sample is taken from a misconfigured bench");
}
