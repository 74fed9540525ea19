//! The CAN side of the hardware backend: the booster-board client, and (feature
//! `test-support`) a sim backend whose valves are driven through it.
//!
//! [`BoosterClient`] is the daemon's end of the protocol in `booster/PROTOCOL.md`:
//! - start: one configuration frame per board (V_PEAK, V_HOLD, t_PEAK, t_REV from the
//!   rig file's `[boosters]`, the watchdog timeout from `[hardware]`), each confirmed by
//!   the board with the values it applied; a confirmation that differs is a
//!   [`CanError::ConfigMismatch`]; then `Arm`, confirmed by an `armed` status;
//! - per tick, from the loop thread ([`BoosterClient::send_command`]): one broadcast
//!   command frame with all eleven valve bits, the rolling counter and the CRC, so a
//!   stalled loop stops the frames and the boards' watchdogs put the valves in the safe
//!   state;
//! - status monitoring ([`BoosterClient::poll`]): a board that reports itself not armed
//!   (watchdog tripped, configuration lost), a coil fault, or that stays silent for
//!   [`SILENT_TICKS`] ticks is an error, which the loop reports as a trip;
//! - edge times: each command's `t_sent` is kept by its counter; a board's CLOCK frames
//!   (board time at which command N arrived) give (t_sent, board time) pairs that
//!   `timebase::ClockFit` turns into the board clock's offset and drift, and its EDGE
//!   frames (board time of an output change) are mapped through that fit onto the scan
//!   clock, plus the command frame's shortest wire time ([`MIN_COMMAND_TRANSFER`]), and
//!   handed out by [`BoosterClient::next_edge`] once the fit covers them
//!   ([`EDGE_HOLD`]). A measured solenoid delay then excludes bus and scheduling
//!   delays.
//!
//! `CanSimBackend` (feature `test-support`: daq's integration tests) routes the sim
//! backend's valve commands through that path: daemon → real `can_frame` datagrams
//! over a Unix socket pair → the booster emulator → the emulator's coil outputs drive
//! the sim backend through its `write_command`. The emulator runs in the virtual rig's
//! time (scan index × period), in the loop's thread, so a run stays deterministic.

#[cfg(feature = "test-support")]
mod emulated;
#[cfg(feature = "test-support")]
pub use emulated::{bus_delay, CanSimBackend, BUS_DELAY_MAX};

use booster::protocol::{
    self, encode_control, BoardState, Command, Config, ConfigRangeError, ControlOp, Message, Status, BOARDS,
    OUTPUTS_PER_BOARD, VALVES,
};
use booster::{BusError, CanBus, Frame};
use config::rigfile::BoosterSpec;
use recording::ValveEdge;
use std::collections::VecDeque;
use std::time::{Duration, Instant};
use timebase::{ClockFit, Unwrap32};

/// The shortest time a command frame takes on the bus at the protocol's 1 Mbit/s: 76
/// bits without stuffing (start of frame to end of frame, 4 data bytes). The clock fit
/// puts the fastest commands at zero delay; this adds their wire time back, so an
/// aligned edge is when the output switched, not when the fastest frame would have
/// left (booster/PROTOCOL.md, "Board time").
pub const MIN_COMMAND_TRANSFER: f64 = 76e-6;

/// Window of the board-clock fits [s of the scan clock] ([`ClockFit::new`]).
pub const CLOCK_WINDOW: f64 = 0.5;

/// An edge is held until its board has reported this much later board time [s], so
/// the clock fit maps it from observations on both sides (interpolation, not the
/// first second's extrapolation).
pub const EDGE_HOLD: f64 = 1.0;

/// Edges the client holds or has ready at most (a second of every valve switching at
/// every tick is far beyond any experiment); beyond it the oldest is dropped.
const EDGE_QUEUE: usize = 4096;

/// Ticks without a status frame from a board before it counts as silent (five status
/// periods at 1 kHz).
pub const SILENT_TICKS: u32 = 50;

/// Default watchdog timeout of the boards (20 command periods).
pub const DEFAULT_WATCHDOG: Duration = Duration::from_millis(20);

/// How long [`BoosterClient::start`] waits for the boards' confirmations.
pub const START_TIMEOUT: Duration = Duration::from_millis(500);

/// Boost masks per board: board 0 drives the eight LCU valves peak-and-hold, board 1
/// the three (normally open, unboosted) pump valves as plain switches (MODEL.md §6).
pub const BOOST_MASKS: [u8; BOARDS] = [0xFF, 0x00];

/// What can go wrong on the CAN side.
#[derive(Debug, thiserror::Error)]
pub enum CanError {
    /// The bus or socket failed.
    #[error("CAN bus: {0}")]
    Bus(#[from] BusError),
    /// A rig-file value cannot be carried by the configuration frame.
    #[error("{0}")]
    Range(#[from] ConfigRangeError),
    /// A board did not answer the start-up handshake.
    #[error(
        "booster board {board} did not {what} within {} ms: is it powered and on the bus? (watch the bus with `candump can0`)",
        timeout.as_millis()
    )]
    NoAnswer {
        /// The board.
        board: usize,
        /// What it failed to do (`confirm its configuration`, `report armed`).
        what: &'static str,
        /// How long we waited.
        timeout: Duration,
    },
    /// A board confirmed a configuration other than the one sent.
    #[error("booster board {board}: configuration mismatch: {detail}")]
    ConfigMismatch {
        /// The board.
        board: usize,
        /// What was sent.
        sent: Config,
        /// What the board applied.
        confirmed: Config,
        /// The differing fields, in physical units.
        detail: String,
    },
    /// A board left the armed state during the run.
    #[error("booster board {board} is {}: its outputs are off", state.as_str())]
    NotArmed {
        /// The board.
        board: usize,
        /// What it reports.
        state: BoardState,
    },
    /// A board reports a coil fault.
    #[error("booster board {board}: coil fault on output(s) {outputs:#010b} (open coil or short circuit)")]
    CoilFault {
        /// The board.
        board: usize,
        /// Fault flags, bit per output.
        outputs: u8,
    },
    /// No status from a board for too long.
    #[error("booster board {board} silent for {ticks} ticks (no status frame)")]
    Silent {
        /// The board.
        board: usize,
        /// Ticks since its last status.
        ticks: u32,
    },
}

/// The boards' configurations, in frame units.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoosterSettings {
    /// One configuration per board.
    pub boards: [Config; BOARDS],
}

impl BoosterSettings {
    /// From the rig file's `[boosters]` and the watchdog timeout: the LCU board
    /// peak-and-hold, the pump-valve board plain switches ([`BOOST_MASKS`]).
    pub fn from_rig(spec: &BoosterSpec, watchdog: Duration) -> Result<BoosterSettings, ConfigRangeError> {
        let mut boards = [Config::default(); BOARDS];
        for (b, mask) in boards.iter_mut().zip(BOOST_MASKS) {
            *b = Config::from_physical(spec.v_peak, spec.v_hold, spec.t_peak, spec.t_rev, watchdog, mask)?;
        }
        Ok(BoosterSettings { boards })
    }
}

fn mismatch_detail(sent: &Config, got: &Config) -> String {
    let mut d = Vec::new();
    let v = |x: u16| f64::from(x) * 0.01;
    let ms = |x: u8| f64::from(x) * 0.1;
    if sent.v_peak != got.v_peak {
        d.push(format!("V_PEAK sent {:.2} V, confirmed {:.2} V", v(sent.v_peak), v(got.v_peak)));
    }
    if sent.v_hold != got.v_hold {
        d.push(format!("V_HOLD sent {:.2} V, confirmed {:.2} V", v(sent.v_hold), v(got.v_hold)));
    }
    if sent.t_peak != got.t_peak {
        d.push(format!("t_PEAK sent {:.1} ms, confirmed {:.1} ms", ms(sent.t_peak), ms(got.t_peak)));
    }
    if sent.t_rev != got.t_rev {
        d.push(format!("t_REV sent {:.1} ms, confirmed {:.1} ms", ms(sent.t_rev), ms(got.t_rev)));
    }
    if sent.watchdog_ms != got.watchdog_ms {
        d.push(format!("watchdog sent {} ms, confirmed {} ms", sent.watchdog_ms, got.watchdog_ms));
    }
    if sent.boost_mask != got.boost_mask {
        d.push(format!("boost mask sent {:#010b}, confirmed {:#010b}", sent.boost_mask, got.boost_mask));
    }
    d.join("; ")
}

/// Where the start-up handshake is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    Idle,
    Configuring,
    Arming,
    Running,
}

/// The daemon's end of the booster protocol, over any [`CanBus`].
#[derive(Debug)]
pub struct BoosterClient<B: CanBus> {
    bus: B,
    settings: BoosterSettings,
    stage: Stage,
    confirmed: [bool; BOARDS],
    armed: [bool; BOARDS],
    counter: u8,
    status: [Option<Status>; BOARDS],
    since_status: [u32; BOARDS],
    /// The last command sent with each counter value: `(tick, t_sent, valve bits)`.
    sent: [Option<(u64, f64, u16)>; 256],
    clocks: [BoardClock; BOARDS],
    held: VecDeque<ValveEdge>,
    ready: VecDeque<ValveEdge>,
    edges_dropped: u64,
}

/// One board's clock as the daemon sees it: its wrapping µs stamps unwrapped, and
/// their fit onto the scan clock from (t_sent, board receive time) pairs.
#[derive(Debug, Clone)]
struct BoardClock {
    unwrap: Unwrap32,
    fit: ClockFit,
    /// The latest board time reported [s].
    latest: f64,
}

impl BoardClock {
    fn new() -> BoardClock {
        BoardClock { unwrap: Unwrap32::new(), fit: ClockFit::new(CLOCK_WINDOW), latest: f64::NEG_INFINITY }
    }
}

impl<B: CanBus> BoosterClient<B> {
    /// A client on `bus`; nothing is sent until [`BoosterClient::begin`] or
    /// [`BoosterClient::start`].
    pub fn new(bus: B, settings: BoosterSettings) -> BoosterClient<B> {
        BoosterClient {
            bus,
            settings,
            stage: Stage::Idle,
            confirmed: [false; BOARDS],
            armed: [false; BOARDS],
            counter: 0,
            status: [None; BOARDS],
            since_status: [0; BOARDS],
            sent: [None; 256],
            clocks: std::array::from_fn(|_| BoardClock::new()),
            held: VecDeque::with_capacity(EDGE_QUEUE),
            ready: VecDeque::with_capacity(EDGE_QUEUE),
            edges_dropped: 0,
        }
    }

    /// The bus (tests drive the far end through it).
    pub fn bus(&self) -> &B {
        &self.bus
    }

    /// Send the configuration frames (first step of the handshake).
    pub fn begin(&mut self) -> Result<(), CanError> {
        for (b, c) in self.settings.boards.iter().enumerate() {
            self.bus.send(&c.encode(b as u8))?;
        }
        self.stage = Stage::Configuring;
        self.confirmed = [false; BOARDS];
        self.armed = [false; BOARDS];
        // Armed boards start their command-receipt pairs afresh (a power cycle may have
        // restarted their clocks).
        self.clocks = std::array::from_fn(|_| BoardClock::new());
        self.sent = [None; 256];
        Ok(())
    }

    /// Process what has arrived (without waiting) and advance the handshake;
    /// `Ok(true)` once every board has confirmed its configuration and reported armed.
    pub fn poll_start(&mut self) -> Result<bool, CanError> {
        while let Some(f) = self.bus.recv_timeout(Duration::ZERO)? {
            self.on_start_frame(&f)?;
        }
        self.advance()
    }

    fn advance(&mut self) -> Result<bool, CanError> {
        if self.stage == Stage::Configuring && self.confirmed.iter().all(|&c| c) {
            for b in 0..BOARDS {
                self.bus.send(&encode_control(b as u8, ControlOp::Arm))?;
            }
            self.stage = Stage::Arming;
        }
        if self.stage == Stage::Arming && self.armed.iter().all(|&a| a) {
            self.stage = Stage::Running;
            self.since_status = [0; BOARDS];
        }
        Ok(self.stage == Stage::Running)
    }

    fn on_start_frame(&mut self, f: &Frame) -> Result<(), CanError> {
        match protocol::decode(f) {
            Ok(Message::ConfigAck { board, config }) => {
                let b = usize::from(board);
                if let Some(sent) = self.settings.boards.get(b) {
                    if *sent != config {
                        return Err(CanError::ConfigMismatch {
                            board: b,
                            sent: *sent,
                            confirmed: config,
                            detail: mismatch_detail(sent, &config),
                        });
                    }
                    self.confirmed[b] = true;
                }
            }
            Ok(Message::Status(s)) => {
                let b = usize::from(s.board);
                if b < BOARDS {
                    self.status[b] = Some(s);
                    if self.stage == Stage::Arming && s.state == BoardState::Armed {
                        self.armed[b] = true;
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// The whole handshake, waiting up to `timeout` for the boards (real time).
    pub fn start(&mut self, timeout: Duration) -> Result<(), CanError> {
        self.begin()?;
        let deadline = Instant::now() + timeout;
        loop {
            if self.poll_start()? {
                return Ok(());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(self.no_answer(timeout));
            }
            if let Some(f) = self.bus.recv_timeout(left.min(Duration::from_millis(5)))? {
                self.on_start_frame(&f)?;
            }
        }
    }

    fn no_answer(&self, timeout: Duration) -> CanError {
        if let Some(b) = self.confirmed.iter().position(|&c| !c) {
            return CanError::NoAnswer { board: b, what: "confirm its configuration", timeout };
        }
        let b = self.armed.iter().position(|&a| !a).unwrap_or(0);
        CanError::NoAnswer { board: b, what: "report armed", timeout }
    }

    /// True once the handshake is done.
    #[cfg(test)]
    pub fn is_running(&self) -> bool {
        self.stage == Stage::Running
    }

    /// Send tick `tick`'s command frame (counter + 1). Call from the loop thread.
    /// `clock` reads the scan clock just before the frame goes to the bus; its reading
    /// is the command's `t_sent`, which is returned and kept to match the boards'
    /// reports (CLOCK and EDGE frames carry the counter).
    pub fn send_command(
        &mut self,
        valves: &[bool; VALVES],
        tick: u64,
        clock: impl FnOnce() -> f64,
    ) -> Result<f64, CanError> {
        self.counter = self.counter.wrapping_add(1);
        let cmd = Command::from_valves(valves, self.counter);
        let t_sent = clock();
        self.bus.send(&cmd.encode())?;
        self.sent[usize::from(self.counter)] = Some((tick, t_sent, cmd.valves));
        Ok(t_sent)
    }

    /// The next output edge, aligned to the scan clock (see [`BoosterClient::poll`]).
    pub fn next_edge(&mut self) -> Option<ValveEdge> {
        self.ready.pop_front()
    }

    /// Aligns every held edge with the fits as they are now (the run ends).
    pub fn flush_edges(&mut self) {
        self.release(true);
    }

    /// Edges lost because the queue was full (never in a sane run).
    pub fn edges_dropped(&self) -> u64 {
        self.edges_dropped
    }

    /// A CLOCK frame: board `b` received the command with `counter` at `received_us`.
    fn on_clock(&mut self, b: usize, counter: u8, received_us: u32) {
        let c = &mut self.clocks[b];
        let t_board = c.unwrap.seconds(received_us);
        c.latest = c.latest.max(t_board);
        if let Some((_, t_sent, _)) = self.sent[usize::from(counter)] {
            c.fit.observe(t_sent, t_board);
        }
    }

    /// An EDGE frame: one held edge per output that changed.
    fn on_edge(&mut self, e: &protocol::Edge) {
        let b = usize::from(e.board);
        let c = &mut self.clocks[b];
        let t_board = c.unwrap.seconds(e.time_us);
        c.latest = c.latest.max(t_board);
        let cause = self.sent[usize::from(e.counter)];
        for o in 0..OUTPUTS_PER_BOARD {
            let valve = b * OUTPUTS_PER_BOARD + o;
            if e.changed & (1 << o) == 0 || valve >= VALVES {
                continue;
            }
            let on = e.outputs & (1 << o) != 0;
            // The command with that counter caused it if it asked for this state.
            let by = cause.filter(|(_, _, bits)| (bits & (1 << valve) != 0) == on);
            if self.held.len() == EDGE_QUEUE {
                self.held.pop_front();
                self.edges_dropped += 1;
            }
            self.held.push_back(ValveEdge {
                t: f64::NAN,
                valve: valve as u8,
                state: u8::from(on),
                board: e.board,
                t_board,
                command_seq: by.map(|(tick, _, _)| tick),
                t_sent: by.map(|(_, t, _)| t),
            });
        }
    }

    /// Moves the held edges whose board has reported [`EDGE_HOLD`] more board time (or
    /// all, with `all`) to the ready queue, mapped onto the scan clock. An edge of a
    /// board whose fit has no observation keeps `t` = its command's `t_sent` when it
    /// has one (else it is dropped and counted).
    fn release(&mut self, all: bool) {
        while let Some(&front) = self.held.front() {
            let c = &self.clocks[usize::from(front.board)];
            if !all && c.latest - front.t_board < EDGE_HOLD {
                break;
            }
            self.held.pop_front();
            let mut e = front;
            match c.fit.to_local(e.t_board).map(|t| t + MIN_COMMAND_TRANSFER).or(e.t_sent) {
                Some(t) => {
                    e.t = t;
                    if self.ready.len() == EDGE_QUEUE {
                        self.ready.pop_front();
                        self.edges_dropped += 1;
                    }
                    self.ready.push_back(e);
                }
                None => self.edges_dropped += 1,
            }
        }
    }

    /// Counter of the last command sent.
    pub fn counter(&self) -> u8 {
        self.counter
    }

    /// Process the status frames that have arrived (without waiting); call once per
    /// tick. A board not armed, a coil fault or a silent board is an error.
    pub fn poll(&mut self) -> Result<(), CanError> {
        for t in &mut self.since_status {
            *t = t.saturating_add(1);
        }
        while let Some(f) = self.bus.recv_timeout(Duration::ZERO)? {
            match protocol::decode(&f) {
                Ok(Message::Status(s)) if usize::from(s.board) < BOARDS => {
                    self.status[usize::from(s.board)] = Some(s);
                    self.since_status[usize::from(s.board)] = 0;
                }
                Ok(Message::Clock(c)) if usize::from(c.board) < BOARDS => {
                    self.on_clock(usize::from(c.board), c.counter, c.received_us)
                }
                Ok(Message::Edge(e)) if usize::from(e.board) < BOARDS => self.on_edge(&e),
                _ => {}
            }
        }
        self.release(false);
        for b in 0..BOARDS {
            if let Some(s) = self.status[b] {
                if s.state != BoardState::Armed {
                    return Err(CanError::NotArmed { board: b, state: s.state });
                }
                if s.faults != 0 {
                    return Err(CanError::CoilFault { board: b, outputs: s.faults });
                }
            }
            if self.since_status[b] > SILENT_TICKS {
                return Err(CanError::Silent { board: b, ticks: self.since_status[b] });
            }
        }
        Ok(())
    }

    /// The last status of a board.
    pub fn status(&self, board: usize) -> Option<Status> {
        self.status.get(board).copied().flatten()
    }

    /// Orderly stop: all valves off, then disarm every board (best effort).
    pub fn shutdown(&mut self) -> Result<(), CanError> {
        let last = self.sent[usize::from(self.counter)].map_or((0, 0.0), |(k, t, _)| (k, t));
        let r = self.send_command(&[false; VALVES], last.0, || last.1).map(|_| ());
        for b in 0..BOARDS {
            self.bus.send(&encode_control(b as u8, ControlOp::Disarm))?;
        }
        self.stage = Stage::Idle;
        r
    }
}

/// For the tests that talk in wall-clock time to an emulator thread, on a machine
/// whose two cores the other tests share.
#[cfg(test)]
pub(crate) mod wall_clock {
    use super::*;
    use booster::emulator::{Emulator, EmulatorThread};

    /// The longest watchdog the configuration frame carries (255 ms), so a test
    /// thread descheduled for a few tens of milliseconds is not taken for a dead
    /// daemon (the watchdog itself is tested in simulated time and in `can_path`).
    pub(crate) fn wall_clock_settings(spec: &BoosterSpec) -> BoosterSettings {
        BoosterSettings::from_rig(spec, Duration::from_millis(255)).unwrap()
    }

    /// The handshake's patience in these tests: a loaded machine may take far longer
    /// than the daemon's [`START_TIMEOUT`] to schedule the emulator thread (only a
    /// failing handshake waits it out).
    pub(crate) const START_PATIENCE: Duration = Duration::from_secs(10);

    /// Waits (up to 1 s) until the emulator thread, which serves in its own time,
    /// shows `done`; the caller then asserts on the state.
    pub(crate) fn settle(emu: &EmulatorThread, done: impl Fn(&Emulator) -> bool) {
        let deadline = Instant::now() + Duration::from_secs(1);
        while !done(&emu.lock()) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::wall_clock::{settle, wall_clock_settings, START_PATIENCE};
    use super::*;
    use booster::bus::MemBus;
    use booster::emulator::{Emulator, EmulatorThread, Fault};

    fn settings() -> BoosterSettings {
        let spec = BoosterSpec { v_peak: 24.0, t_peak: 9e-3, v_hold: 5.0, t_rev: 9e-3 };
        BoosterSettings::from_rig(&spec, DEFAULT_WATCHDOG).unwrap()
    }

    #[test]
    fn settings_from_the_rig_by_hand() {
        let s = settings();
        assert_eq!(
            s.boards[0],
            Config { v_peak: 2400, v_hold: 500, t_peak: 90, t_rev: 90, watchdog_ms: 20, boost_mask: 0xFF }
        );
        assert_eq!(s.boards[1].boost_mask, 0);
        let bad = BoosterSpec { v_peak: 24.0, t_peak: 40e-3, v_hold: 5.0, t_rev: 9e-3 };
        assert!(BoosterSettings::from_rig(&bad, DEFAULT_WATCHDOG).unwrap_err().to_string().contains("t_PEAK"));
    }

    #[test]
    fn handshake_and_commands_over_an_in_process_bus() {
        let bus = MemBus::new();
        let emu = EmulatorThread::spawn(bus.endpoint(), Emulator::bench()).unwrap();
        let spec = BoosterSpec { v_peak: 24.0, t_peak: 9e-3, v_hold: 5.0, t_rev: 9e-3 };
        let mut c = BoosterClient::new(bus.endpoint(), wall_clock_settings(&spec));
        c.start(START_PATIENCE).unwrap();
        assert!(c.is_running());
        let mut v = [false; VALVES];
        v[0] = true;
        v[9] = true;
        for k in 0..30 {
            c.send_command(&v, k, || k as f64 * 1e-3).unwrap();
            std::thread::sleep(Duration::from_millis(1));
            c.poll().unwrap();
        }
        settle(&emu, |e| e.valves() == v);
        assert_eq!(emu.lock().valves(), v);
        c.shutdown().unwrap();
        settle(&emu, |e| e.boards().iter().all(|b| b.state() == BoardState::Disarmed));
        assert_eq!(emu.lock().valves(), [false; VALVES]);
        assert!(emu.lock().boards().iter().all(|b| b.state() == BoardState::Disarmed));
    }

    #[test]
    fn no_boards_is_a_clear_error() {
        let bus = MemBus::new();
        let _nobody = bus.endpoint();
        let mut c = BoosterClient::new(bus.endpoint(), settings());
        let e = c.start(Duration::from_millis(30)).unwrap_err();
        assert!(matches!(e, CanError::NoAnswer { board: 0, .. }), "{e}");
        assert!(e.to_string().contains("candump"), "{e}");
    }

    #[test]
    fn supply_below_v_peak_is_a_configuration_mismatch() {
        let bus = MemBus::new();
        let mut emu = Emulator::bench();
        emu.board_mut(1).unwrap().inject(Fault::Supply(20.0));
        let _t = EmulatorThread::spawn(bus.endpoint(), emu).unwrap();
        let mut c = BoosterClient::new(bus.endpoint(), settings());
        let e = c.start(START_PATIENCE).unwrap_err();
        let CanError::ConfigMismatch { board, confirmed, .. } = &e else { panic!("{e}") };
        assert_eq!((*board, confirmed.v_peak), (1, 2000));
        assert!(e.to_string().contains("V_PEAK sent 24.00 V, confirmed 20.00 V"), "{e}");
    }
}
