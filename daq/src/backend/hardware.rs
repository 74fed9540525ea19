//! The `hardware` backend: the real bench, analog inputs through a Comedi DAQ card and
//! the eleven valves through the CAN booster boards.
//!
//! - Time base: the card's scan clock. [`HardwareBackend::read_scan`] blocks until the
//!   next hardware-timed scan arrives, so the loop is paced by arriving scans (run it
//!   with `Speed::Max`: a software timer on top would only add jitter); the sample
//!   index counts scans, not wall-clock time.
//! - Overruns: when more than [`BACKLOG_LIMIT`] scans wait in the card's buffer the
//!   loop is behind the scan clock: the scan is marked late (the loop counts it as an
//!   overrun and trips after the rig's `overrun_limit` in a row) and the health is
//!   [`Health::Degraded`]; a buffer overflow fails the backend.
//! - Raw values: the card measures volts; the rig's channel map
//!   ([`config::rigfile::HardwareMap`]) turns them into the scan's raw values (mA across a
//!   shunt, V directly, trimmed), and the calibration into SI with the rig's
//!   `[[sensors]]` ([`fitted_sensors`]), so a broken 4–20 mA loop (0 V across its shunt) is a wire-break
//!   fault in the calibration layer and trips the bench.
//! - Valves: [`BoosterClient`] sends one command frame per `write_command` from the
//!   loop thread; a board error (watchdog tripped, coil fault, configuration mismatch,
//!   silence) fails the call, which the loop reports as a trip.
//!
//! [`open`] checks the devices before anything is opened, so a machine without the
//! card or the CAN interface gets an error saying which one and how to check it.

pub use super::analog::{AnalogInput, ScanInfo};
use super::can::{BoosterClient, BoosterSettings, CanError, START_TIMEOUT};
use super::{Backend, BackendError, Capabilities, Health, Scan};
use booster::bus::CanSocket;
use booster::protocol::VALVES;
use booster::CanBus;
use config::rigfile::{HardwareMap, RigFile, SensorSpec};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use timebase::ClockFit;

/// Scan period of the acquisition [s] (1 kHz, the loop's tick).
pub const PERIOD: f64 = 1e-3;

/// Scans waiting in the card's buffer beyond which the loop counts as behind.
pub const BACKLOG_LIMIT: u32 = 2;

/// Why the hardware backend cannot start.
#[derive(Debug, thiserror::Error)]
pub enum HardwareError {
    /// The rig file has no channel map.
    #[error(
        "rig file {} has no [hardware] section: the hardware backend needs the Comedi device, CAN interface and channel map (rigs/README.md)",
        path.display()
    )]
    NoHardwareSection {
        /// The rig file.
        path: PathBuf,
    },
    /// The rig file has no booster settings.
    #[error("rig file {} has no [boosters] section: the booster boards need V_peak, t_peak, V_hold, t_rev", path.display())]
    NoBoosterSection {
        /// The rig file.
        path: PathBuf,
    },
    /// The channel map is empty.
    #[error("rig file {}: [hardware] maps no channels ([hardware.channels.<sensor>])", path.display())]
    NoChannels {
        /// The rig file.
        path: PathBuf,
    },
    /// The Comedi device file does not exist.
    #[error(
        "DAQ card not found: {} does not exist. Is the comedi kernel driver loaded and the card configured? \
         Check with `ls /dev/comedi*` and `lsmod | grep comedi` (attach a legacy card with `comedi_config`); \
         the device is [hardware] comedi_device in {}",
        device.display(),
        rig.display()
    )]
    MissingDaqDevice {
        /// The device path.
        device: PathBuf,
        /// The rig file.
        rig: PathBuf,
    },
    /// The CAN interface does not exist.
    #[error(
        "CAN interface {interface:?} not found. Check with `ip link show {interface}` (is the CAN adapter plugged \
         in and its driver loaded? bring it up with `ip link set {interface} up type can bitrate 1000000`); \
         the interface is [hardware] can_interface in {}",
        rig.display()
    )]
    MissingCanInterface {
        /// The interface name.
        interface: String,
        /// The rig file.
        rig: PathBuf,
    },
    /// The daemon was built without the Comedi backend.
    #[error(
        "this daq was built without the `comedi` feature, so it cannot read the DAQ card: \
         rebuild with `cargo build -p daq --features comedi` (needs libcomedi-dev)"
    )]
    ComediNotBuilt,
    /// The card refused something (open, subdevice, range, command).
    #[error("DAQ card {}: {message}", device.display())]
    Comedi {
        /// The device path.
        device: PathBuf,
        /// What failed.
        message: String,
    },
    /// The CAN socket could not be opened.
    #[error("CAN interface {interface:?}: {source}")]
    CanSocket {
        /// The interface name.
        interface: String,
        /// The socket error.
        source: std::io::Error,
    },
    /// A booster setting is out of the protocol's range.
    #[error("{0}")]
    Booster(#[from] CanError),
}

/// The real bench.
pub struct HardwareBackend<A: AnalogInput = Box<dyn AnalogInput + Send>, B: CanBus = CanSocket> {
    adc: A,
    boosters: BoosterClient<B>,
    map: HardwareMap,
    caps: Capabilities,
    volts: Vec<f64>,
    next_index: u64,
    backlog: u32,
    failed: Option<String>,
    /// Origin of the monotonic readings the scan-clock fit works in.
    epoch: Instant,
    /// The scan clock against the monotonic clock (scan arrivals, lower envelope).
    scan_clock: ClockFit,
}

impl<A: AnalogInput, B: CanBus> HardwareBackend<A, B> {
    /// A backend over an analog input and a booster client; runs the booster
    /// handshake now (waiting up to [`START_TIMEOUT`]). A handshake failure (no
    /// answer, configuration mismatch) is reported by the first `read_scan`, so the run
    /// records it as a trip.
    pub fn new(map: &HardwareMap, adc: A, boosters: BoosterClient<B>) -> HardwareBackend<A, B> {
        Self::with_start_timeout(map, adc, boosters, START_TIMEOUT)
    }

    /// [`HardwareBackend::new`] with an explicit handshake timeout.
    pub fn with_start_timeout(
        map: &HardwareMap,
        adc: A,
        mut boosters: BoosterClient<B>,
        timeout: Duration,
    ) -> HardwareBackend<A, B> {
        let failed = boosters.start(timeout).err().map(|e| e.to_string());
        let caps = Capabilities {
            channels: map.channels.iter().map(|c| c.name.clone()).collect(),
            valves: [true; VALVES],
            period: PERIOD,
        };
        HardwareBackend {
            adc,
            boosters,
            volts: vec![f64::NAN; map.channels.len()],
            map: map.clone(),
            caps,
            next_index: 0,
            backlog: 0,
            failed,
            epoch: Instant::now(),
            scan_clock: ClockFit::new(super::can::CLOCK_WINDOW),
        }
    }

    /// The booster client (status of the boards).
    pub fn boosters(&self) -> &BoosterClient<B> {
        &self.boosters
    }

    fn fail(&mut self, m: String) -> BackendError {
        self.failed = Some(m.clone());
        BackendError::Failed(m)
    }
}

impl<A: AnalogInput, B: CanBus> Backend for HardwareBackend<A, B> {
    fn capabilities(&self) -> &Capabilities {
        &self.caps
    }

    fn read_scan(&mut self, scan: &mut Scan) -> Result<(), BackendError> {
        if let Some(m) = &self.failed {
            return Err(BackendError::Failed(m.clone()));
        }
        let info = match self.adc.read_volts(&mut self.volts) {
            Ok(i) => i,
            Err(m) => return Err(self.fail(format!("DAQ card: {m}"))),
        };
        // Scan k was acquired at k·period on the scan clock and seen now: the fit's
        // lower envelope is the card's clock against the monotonic one.
        self.scan_clock.observe(self.next_index as f64 * PERIOD, self.epoch.elapsed().as_secs_f64());
        self.backlog = info.backlog;
        scan.late = info.backlog > BACKLOG_LIMIT;
        scan.index = self.next_index;
        scan.raw.clear();
        scan.raw.extend(self.map.channels.iter().zip(&self.volts).map(|(c, &v)| c.raw_from_volts(v)));
        self.next_index += 1;
        Ok(())
    }

    fn write_command(&mut self, cmd: &[bool; VALVES], at: f64) -> Result<f64, BackendError> {
        if let Some(m) = &self.failed {
            return Err(BackendError::Failed(m.clone()));
        }
        // The frame's send time on the scan clock: the monotonic clock mapped through
        // the fit of the scans' arrivals (the loop's own reading before any scan).
        let (epoch, fit) = (self.epoch, &self.scan_clock);
        let tick = self.next_index.saturating_sub(1);
        let clock = || fit.to_local(epoch.elapsed().as_secs_f64()).unwrap_or(at);
        match self.boosters.send_command(cmd, tick, clock).and_then(|t| self.boosters.poll().map(|()| t)) {
            Ok(t_sent) => Ok(t_sent),
            Err(e) => Err(self.fail(e.to_string())),
        }
    }

    fn next_edge(&mut self) -> Option<recording::ValveEdge> {
        self.boosters.next_edge()
    }

    fn flush_edges(&mut self) {
        self.boosters.flush_edges();
    }

    fn edges_dropped(&self) -> u64 {
        self.boosters.edges_dropped()
    }

    fn health(&self) -> Health {
        match &self.failed {
            Some(m) => Health::Failed(m.clone()),
            None if self.backlog > BACKLOG_LIMIT => {
                Health::Degraded(format!("overrun: the loop is {} scans behind the scan clock", self.backlog))
            }
            None => Health::Ok,
        }
    }
}

impl<A: AnalogInput, B: CanBus> Drop for HardwareBackend<A, B> {
    fn drop(&mut self) {
        // All valves off and the boards disarmed; if this fails (bus gone) the
        // boards' watchdogs do the same within their timeout.
        let _ = self.boosters.shutdown();
    }
}

/// The sensors the hardware scan is calibrated with
/// ([`ScanCalibration::new`](super::calibration::ScanCalibration::new) over the mapped
/// channels): the rig's `[[sensors]]`, a sensor without a documented `signal` taking
/// the one its channel map implies (the load cell's 0–10 V amplifier).
pub fn fitted_sensors(rig: &RigFile, map: &HardwareMap) -> Vec<SensorSpec> {
    let mut sensors = rig.sensors.clone();
    for s in &mut sensors {
        if s.signal.is_none() {
            if let Some(c) = map.channels.iter().find(|c| c.name == s.name) {
                s.signal = Some(c.signal());
            }
        }
    }
    sensors
}

/// Check that the rig file describes the hardware and that the devices exist.
fn check(rig: &RigFile) -> Result<(&HardwareMap, BoosterSettings), HardwareError> {
    let path = rig.path.clone();
    let hw = rig.hardware.as_ref().ok_or_else(|| HardwareError::NoHardwareSection { path: path.clone() })?;
    let spec = rig.boosters.ok_or_else(|| HardwareError::NoBoosterSection { path: path.clone() })?;
    if hw.channels.is_empty() {
        return Err(HardwareError::NoChannels { path });
    }
    let settings = BoosterSettings::from_rig(&spec, Duration::from_secs_f64(hw.watchdog)).map_err(CanError::from)?;
    if !hw.comedi_device.exists() {
        return Err(HardwareError::MissingDaqDevice { device: hw.comedi_device.clone(), rig: path });
    }
    if !booster::bus::interface_exists(&hw.can_interface) {
        return Err(HardwareError::MissingCanInterface { interface: hw.can_interface.clone(), rig: path });
    }
    Ok((hw, settings))
}

#[cfg(feature = "comedi")]
fn open_adc(hw: &HardwareMap) -> Result<Box<dyn AnalogInput + Send>, HardwareError> {
    let adc = super::comedi::ComediInput::open(hw, PERIOD)
        .map_err(|e| HardwareError::Comedi { device: e.device, message: e.message })?;
    Ok(Box::new(adc))
}

#[cfg(not(feature = "comedi"))]
fn open_adc(_hw: &HardwareMap) -> Result<Box<dyn AnalogInput + Send>, HardwareError> {
    Err(HardwareError::ComediNotBuilt)
}

/// The `hardware` backend for a rig file: the Comedi card and the CAN boosters named
/// in its `[hardware]` section, the boosters configured from `[boosters]`. Missing
/// devices are errors saying which device and how to check it (`daq run` exits 2 on
/// any error here); a booster handshake failure is reported by the first scan.
pub fn open(rig: &RigFile) -> Result<HardwareBackend, HardwareError> {
    let (hw, settings) = check(rig)?;
    let adc = open_adc(hw)?;
    let sock = booster::bus::open_interface(&hw.can_interface)
        .map_err(|source| HardwareError::CanSocket { interface: hw.can_interface.clone(), source })?;
    Ok(HardwareBackend::new(hw, adc, BoosterClient::new(sock, settings)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::calibration::{Fault, ScanCalibration};
    use crate::backend::can::wall_clock::{settle, wall_clock_settings, START_PATIENCE};
    use booster::bus::MemBus;
    use booster::emulator::{Emulator, EmulatorThread, Fault as BoardFault};
    use std::path::Path;

    fn ufsc() -> RigFile {
        config::rigfile::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs/ufsc-deha.toml")).unwrap()
    }

    /// Scripted card: each scan returns the next row (the last repeats).
    struct FakeAdc {
        rows: Vec<Vec<f64>>,
        k: usize,
        backlog: u32,
    }

    impl AnalogInput for FakeAdc {
        fn read_volts(&mut self, volts: &mut [f64]) -> Result<ScanInfo, String> {
            let row = self.rows.get(self.k).or(self.rows.last()).ok_or("no data")?;
            volts.copy_from_slice(row);
            self.k += 1;
            Ok(ScanInfo { backlog: self.backlog })
        }
    }

    /// A card whose scan clock starts at the first read: scan k arrives k ms later.
    struct PacedAdc {
        row: Vec<f64>,
        start: Option<std::time::Instant>,
        k: u32,
    }

    impl AnalogInput for PacedAdc {
        fn read_volts(&mut self, volts: &mut [f64]) -> Result<ScanInfo, String> {
            let start = *self.start.get_or_insert_with(std::time::Instant::now);
            let due = start + Duration::from_millis(u64::from(self.k));
            if let Some(wait) = due.checked_duration_since(std::time::Instant::now()) {
                std::thread::sleep(wait);
            }
            volts.copy_from_slice(&self.row);
            self.k += 1;
            Ok(ScanInfo { backlog: 0 })
        }
    }

    #[test]
    fn t_sent_is_the_frames_send_time_on_the_scan_clock() {
        let rf = ufsc();
        let hw = rf.hardware.clone().unwrap();
        let bus = MemBus::new();
        let _emu = EmulatorThread::spawn(bus.endpoint(), Emulator::bench()).unwrap();
        let settings = wall_clock_settings(&rf.boosters.unwrap());
        let adc = PacedAdc { row: volts_of(&rf, |_| 3.0), start: None, k: 0 };
        let mut b =
            HardwareBackend::with_start_timeout(&hw, adc, BoosterClient::new(bus.endpoint(), settings), START_PATIENCE);
        let mut scan = Scan::default();
        let mut last = f64::NEG_INFINITY;
        for k in 0..200u64 {
            b.read_scan(&mut scan).unwrap();
            if k == 150 {
                // The loop is descheduled for 3 ms between its scan and its command.
                std::thread::sleep(Duration::from_millis(3));
            }
            // `at` (the loop's own guess) is ignored: the backend has a clock of its own.
            let t_sent = b.write_command(&[false; VALVES], -1.0).unwrap();
            let scan_t = k as f64 * PERIOD;
            // Scans arrive at or after their scan-clock time, so the fit's origin is at
            // most the fastest arrival late: no command is sent before its scan.
            assert!(t_sent >= scan_t - 1e-4, "tick {k}: t_sent {t_sent} before its scan {scan_t}");
            assert!(t_sent >= last, "in order");
            last = t_sent;
            if k == 150 {
                assert!(t_sent >= scan_t + 2.9e-3, "the late command says so: t_sent {t_sent}, scan {scan_t}");
            }
        }
    }

    /// The calibration `daq run` gives the hardware scan.
    fn scan_calibration(rf: &RigFile, hw: &HardwareMap) -> ScanCalibration {
        let names: Vec<String> = hw.channels.iter().map(|c| c.name.clone()).collect();
        ScanCalibration::new(&names, &fitted_sensors(rf, hw)).unwrap()
    }

    fn volts_of(rf: &RigFile, f: impl Fn(&str) -> f64) -> Vec<f64> {
        rf.hardware.as_ref().unwrap().channels.iter().map(|c| f(&c.name)).collect()
    }

    #[test]
    fn channel_map_calibration_by_hand() {
        let rf = ufsc();
        let hw = rf.hardware.clone().unwrap();
        let cal = scan_calibration(&rf, &hw);
        let ch = |n: &str| hw.channels.iter().position(|c| c.name == n).unwrap();
        let si = |n: &str, volts: f64| cal.channels[ch(n)].to_si(hw.channels[ch(n)].raw_from_volts(volts));
        // p_A: IFM PU5401 0–250 bar, 4–20 mA over 250 Ω. 3 V → 12 mA → 125 bar.
        assert!((si("p_A", 3.0).unwrap() - 125e5).abs() < 1e-6);
        // 1 V → 4 mA → 0 bar; 5 V → 20 mA → 250 bar; 2 V → 8 mA → 62.5 bar.
        assert!(si("p_A", 1.0).unwrap().abs() < 1e-6);
        assert!((si("p_A", 5.0).unwrap() - 250e5).abs() < 1e-6);
        assert!((si("p_1", 2.0).unwrap() - 62.5e5).abs() < 1e-6);
        // x: Balluff 0–10 V over 0–200 mm. 2.5 V → 50 mm.
        assert!((si("x", 2.5).unwrap() - 0.05).abs() < 1e-15);
        // F_L: 0–10 V over −50..50 kN (signal from the channel map): 7.5 V → 25 kN, 5 V → 0.
        assert!((si("F_L", 7.5).unwrap() - 25e3).abs() < 1e-9);
        assert!(si("F_L", 5.0).unwrap().abs() < 1e-9);
        // Wire break: an open loop leaves 0 V across the shunt → 0 mA → fault;
        // 0.85 V = 3.4 mA is below the 3.6 mA threshold too.
        assert_eq!(si("p_A", 0.0), Err(Fault::WireBreak { raw: 0.0 }));
        assert!(matches!(si("p_S", 0.85), Err(Fault::WireBreak { .. })));
        assert!(si("p_S", 0.9).is_ok(), "3.6 mA is a (saturated) reading");
        // Short / over-range: 5.5 V = 22 mA.
        assert!(matches!(si("p_T", 5.5), Err(Fault::OutOfRange { .. })));
    }

    #[test]
    fn scans_boosters_and_wire_break_through_the_backend() {
        let rf = ufsc();
        let hw = rf.hardware.clone().unwrap();
        let bus = MemBus::new();
        let emu = EmulatorThread::spawn(bus.endpoint(), Emulator::bench()).unwrap();
        let settings = wall_clock_settings(&rf.boosters.unwrap());
        let ok = volts_of(&rf, |n| if n.starts_with("p_") { 3.0 } else { 5.0 });
        let broken = volts_of(&rf, |n| {
            if n == "p_B" {
                0.0
            } else if n.starts_with("p_") {
                3.0
            } else {
                5.0
            }
        });
        let adc = FakeAdc { rows: vec![ok.clone(), ok, broken], k: 0, backlog: 0 };
        let mut b =
            HardwareBackend::with_start_timeout(&hw, adc, BoosterClient::new(bus.endpoint(), settings), START_PATIENCE);
        assert_eq!(b.health(), Health::Ok);
        assert_eq!(b.capabilities().channels.len(), hw.channels.len());
        let cal = scan_calibration(&rf, &hw);
        let mut scan = Scan::default();
        let mut si = Vec::new();
        let mut cmd = [false; VALVES];
        cmd[2] = true;
        for k in 0..3u64 {
            b.read_scan(&mut scan).unwrap();
            assert_eq!(scan.index, k);
            b.write_command(&cmd, 0.0).unwrap();
            std::thread::sleep(Duration::from_millis(2));
        }
        cal.apply(&scan.raw, &mut si);
        let ib = b.capabilities().channel("p_B").unwrap();
        assert!(matches!(si[ib], Err(Fault::WireBreak { .. })), "{:?}", si[ib]);
        assert_eq!(si.iter().filter(|r| r.is_err()).count(), 1);
        settle(&emu, |e| e.valves() == cmd);
        assert_eq!(emu.lock().valves(), cmd, "the command reached the boards");
        drop(b);
        settle(&emu, |e| e.valves() == [false; VALVES]);
        assert_eq!(emu.lock().valves(), [false; VALVES], "shutdown switches everything off");
    }

    #[test]
    fn backlog_is_an_overrun_and_a_board_fault_fails_the_backend() {
        let rf = ufsc();
        let hw = rf.hardware.clone().unwrap();
        let bus = MemBus::new();
        let emu = EmulatorThread::spawn(bus.endpoint(), Emulator::bench()).unwrap();
        let settings = wall_clock_settings(&rf.boosters.unwrap());
        let adc = FakeAdc { rows: vec![volts_of(&rf, |_| 3.0)], k: 0, backlog: 5 };
        let mut b =
            HardwareBackend::with_start_timeout(&hw, adc, BoosterClient::new(bus.endpoint(), settings), START_PATIENCE);
        let mut scan = Scan::default();
        b.read_scan(&mut scan).unwrap();
        assert!(scan.late, "a scan that waited behind 5 others is late");
        assert!(matches!(b.health(), Health::Degraded(m) if m.contains("5 scans behind")));
        emu.lock().board_mut(0).unwrap().inject(BoardFault::ShortCircuit(1));
        let mut cmd = [false; VALVES];
        cmd[1] = true;
        let mut err = None;
        // The emulator thread reports the fault in its own time: up to a second.
        let deadline = std::time::Instant::now() + Duration::from_secs(1);
        while std::time::Instant::now() < deadline {
            if let Err(e) = b.write_command(&cmd, 0.0) {
                err = Some(e);
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let e = err.expect("the coil fault is reported").to_string();
        assert!(e.contains("coil fault"), "{e}");
        assert!(matches!(b.health(), Health::Failed(_)));
        assert!(b.read_scan(&mut scan).is_err(), "failed stays failed");
    }

    #[test]
    fn missing_daq_device_says_which_and_how_to_check() {
        let mut rf = ufsc();
        rf.hardware.as_mut().unwrap().comedi_device = PathBuf::from("/nonexistent/comedi0");
        let e = open(&rf).err().expect("no card here").to_string();
        assert!(e.contains("/nonexistent/comedi0"), "{e}");
        assert!(e.contains("ls /dev/comedi*"), "{e}");
        assert!(e.contains("comedi kernel driver"), "{e}");
    }

    #[test]
    fn missing_can_interface_says_which_and_how_to_check() {
        let mut rf = ufsc();
        let hw = rf.hardware.as_mut().unwrap();
        hw.comedi_device = PathBuf::from("/dev/null"); // exists: the CAN check comes next
        hw.can_interface = "nocan9".into();
        let e = open(&rf).err().expect("no CAN interface here").to_string();
        assert!(e.contains("\"nocan9\""), "{e}");
        assert!(e.contains("ip link show nocan9"), "{e}");
    }

    #[test]
    fn rig_without_hardware_section_is_refused() {
        let mut rf = ufsc();
        rf.hardware = None;
        assert!(matches!(open(&rf), Err(HardwareError::NoHardwareSection { .. })));
        let mut rf = ufsc();
        rf.boosters = None;
        assert!(matches!(open(&rf), Err(HardwareError::NoBoosterSection { .. })));
    }
}
