//! An emulator of the booster boards: the board's side of the protocol.
//!
//! [`Emulator`] hosts the boards of one bus and is driven by explicit time (`now`, a
//! [`Duration`] since an arbitrary origin), so a test decides how time passes: the
//! virtual rig runs it in simulated time, [`EmulatorThread`] in wall-clock time.
//!
//! A [`Board`]'s behaviour, as the firmware must implement it (PROTOCOL.md):
//! - power-up: [`BoardState::Unconfigured`], outputs off; a configuration frame is
//!   applied (V_PEAK clamped to the board's supply rail, V_HOLD to V_PEAK) and
//!   confirmed with the applied values; the board is then `Disarmed`;
//! - `Arm` (needs a configuration) → `Armed`: the board follows command frames with a
//!   correct CRC and an advancing counter ([`counter_advances`]; the first command
//!   after arming may carry any counter); anything else is counted as rejected;
//! - watchdog: armed and no valid command for longer than the configured timeout →
//!   `WatchdogTripped`, every output switched off, and commands ignored until the
//!   master arms the board again;
//! - peak and hold on boosted outputs: switch-on applies V_PEAK for t_PEAK, then
//!   V_HOLD; switch-off applies −V_PEAK for t_REV, then nothing. Outputs outside the
//!   boost mask are plain switches (supply rail on or off);
//! - a status frame every [`STATUS_PERIOD`] and at once on a change of state (the
//!   periodic schedule is not moved by the on-change frames, so it stays periodic
//!   while outputs switch);
//! - an [`Edge`] frame at once whenever the energised state of an output changes
//!   (switch-on, switch-off by command, watchdog, disarm, configuration or short
//!   circuit; not peak → hold or reverse → off), stamped with the board time of the
//!   change and the counter of the last accepted command;
//! - a [`Clock`] frame with every periodic status once a command has been accepted
//!   since the last `Arm`: that command's counter and the board time it arrived at.
//!
//! Board time: each board has its own clock, `board time = offset + now · (1 + drift)`
//! ([`Board::set_clock`], default offset 0 and drift 0), so the master's clock fit can
//! be tested against a known offset and drift. `now` is the true time; the board only
//! knows its clock, and stamps in whole microseconds, wrapping at 2³² µs
//! ([`Board::time_us`]). The board time of a command's receipt is the `now` passed to
//! [`Emulator::handle_frame`].
//!
//! Fault injection ([`Fault`]) covers what the daemon must detect: coil faults (open
//! coil, short circuit), a board that goes silent, a board whose supply cannot give
//! the V_PEAK asked for (configuration mismatch), a power cycle (configuration lost).

use crate::bus::{BusError, CanBus, Frame};
use crate::protocol::{
    counter_advances, decode, outputs_of, BoardState, Clock, Config, ControlOp, Edge, Message, Status, ID_COMMAND,
    OUTPUTS_PER_BOARD, STATUS_PERIOD, VALVES,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A fault injected into a board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// The coil of an output is open: the driver switches, no current flows (the
    /// valve does not move); flagged when the output is switched on.
    OpenCoil(u8),
    /// The coil of an output is short-circuited: the driver switches the output off at
    /// once and flags it.
    ShortCircuit(u8),
    /// The board stops transmitting (it still receives and drives its outputs).
    Silent,
    /// The board's supply rail [V]: a V_PEAK above it is applied (and confirmed) as the
    /// rail voltage, which the master must see as a configuration mismatch.
    Supply(f64),
}

/// Drive phase of one output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// Not driven.
    Off,
    /// V_PEAK until the given time, then hold.
    Peak(Duration),
    /// V_HOLD.
    Hold,
    /// Plain switch on (supply rail).
    On,
    /// −V_PEAK until the given time, then off.
    Reverse(Duration),
}

impl Phase {
    fn energised(self) -> bool {
        matches!(self, Phase::Peak(_) | Phase::Hold | Phase::On)
    }
}

/// Default supply rail of a board [V].
pub const DEFAULT_SUPPLY: f64 = 24.0;

/// Largest board-clock offset [`Board::set_clock`] accepts [s] (≈ 31.7 years): keeps
/// the clock's nanosecond arithmetic exact and far from overflow; the stamps wrap
/// every 71.6 min anyway, so a larger offset would test nothing new.
pub const MAX_CLOCK_OFFSET: f64 = 1e9;

/// Largest magnitude of a board-clock drift [`Board::set_clock`] accepts (a fraction):
/// ±50 % keeps the clock running forward; real crystals are within ±10⁻⁴.
pub const MAX_CLOCK_DRIFT: f64 = 0.5;

/// One emulated booster board.
#[derive(Debug, Clone)]
pub struct Board {
    index: u8,
    config: Option<Config>,
    state: BoardState,
    phases: [Phase; OUTPUTS_PER_BOARD],
    last_counter: Option<u8>,
    last_valid: Duration,
    rejected: u8,
    faults: u8,
    open_coil: u8,
    short: u8,
    silent: bool,
    supply: f64,
    next_status: Duration,
    dirty: bool,
    clock_offset: f64,
    clock_drift: f64,
    received_us: Option<u32>,
}

impl Board {
    /// A board at power-up with address `index`.
    pub fn new(index: u8) -> Board {
        Board {
            index,
            config: None,
            state: BoardState::Unconfigured,
            phases: [Phase::Off; OUTPUTS_PER_BOARD],
            last_counter: None,
            last_valid: Duration::ZERO,
            rejected: 0,
            faults: 0,
            open_coil: 0,
            short: 0,
            silent: false,
            supply: DEFAULT_SUPPLY,
            next_status: Duration::ZERO,
            dirty: true,
            clock_offset: 0.0,
            clock_drift: 0.0,
            received_us: None,
        }
    }

    /// The board's address.
    pub fn index(&self) -> u8 {
        self.index
    }

    /// Current state.
    pub fn state(&self) -> BoardState {
        self.state
    }

    /// The configuration applied, if any.
    pub fn config(&self) -> Option<Config> {
        self.config
    }

    /// Drive phase of an output (`Off` for an output beyond the board).
    pub fn phase(&self, output: usize) -> Phase {
        self.phases.get(output).copied().unwrap_or(Phase::Off)
    }

    /// Voltage across an output's coil now [V].
    pub fn voltage(&self, output: usize) -> f64 {
        let Some(c) = self.config else { return 0.0 };
        match self.phase(output) {
            Phase::Off => 0.0,
            Phase::Peak(_) => c.v_peak_volts(),
            Phase::Hold => c.v_hold_volts(),
            Phase::On => self.supply,
            Phase::Reverse(_) => -c.v_peak_volts(),
        }
    }

    /// Outputs the driver has switched on (bit per output).
    pub fn outputs(&self) -> u8 {
        self.phases.iter().enumerate().fold(0, |b, (i, p)| b | (u8::from(p.energised()) << i))
    }

    /// Coils that carry current (switched on and not faulty): what moves the valves.
    pub fn coils(&self) -> u8 {
        self.outputs() & !self.open_coil & !self.short
    }

    /// Commands rejected so far.
    pub fn rejected(&self) -> u8 {
        self.rejected
    }

    /// Inject a fault.
    pub fn inject(&mut self, fault: Fault) {
        match fault {
            Fault::OpenCoil(o) => self.open_coil |= bit(o),
            Fault::ShortCircuit(o) => self.short |= bit(o),
            Fault::Silent => self.silent = true,
            Fault::Supply(v) => self.supply = if v.is_finite() { v.max(0.0) } else { 0.0 },
        }
        self.dirty = true;
    }

    /// Remove injected faults (latched flags stay until `ClearFaults`).
    pub fn repair(&mut self) {
        self.open_coil = 0;
        self.short = 0;
        self.silent = false;
        self.supply = DEFAULT_SUPPLY;
    }

    /// A power cycle: configuration and state lost, outputs off. The supply and the
    /// clock's offset and drift are the hardware's and stay (a real board's clock
    /// restarts at power-up; the master restarts its clock fit when it re-arms).
    pub fn power_cycle(&mut self) {
        let (index, supply, offset, drift) = (self.index, self.supply, self.clock_offset, self.clock_drift);
        *self = Board::new(index);
        self.supply = supply;
        self.set_clock(offset, drift);
    }

    /// Set the board's clock: `board time = offset_s + now · (1 + drift)`, `offset_s`
    /// in seconds, `drift` a fraction (150e-6 = 150 ppm fast), so tests can give the
    /// master a board whose clock disagrees with its own by a known offset and drift.
    /// The offset is clamped to `0 ..= MAX_CLOCK_OFFSET`, the drift to
    /// `±MAX_CLOCK_DRIFT`; a non-finite value leaves that parameter as it was.
    pub fn set_clock(&mut self, offset_s: f64, drift: f64) {
        if offset_s.is_finite() {
            self.clock_offset = offset_s.clamp(0.0, MAX_CLOCK_OFFSET);
        }
        if drift.is_finite() {
            self.clock_drift = drift.clamp(-MAX_CLOCK_DRIFT, MAX_CLOCK_DRIFT);
        }
    }

    /// The board's clock reading at the true time `now` in whole microseconds, wrapped
    /// to u32: what the board stamps into EDGE and CLOCK frames (so a test can predict
    /// them). `floor((offset + now · (1 + drift)) · 10⁶) mod 2³²`, computed in integer
    /// nanoseconds (offset and drift term each rounded to the nanosecond) so that a
    /// decimal offset such as 12.345 s floors as written, not a float ulp below.
    pub fn time_us(&self, now: Duration) -> u32 {
        let now_ns = now.as_nanos();
        let offset_ns = (self.clock_offset * 1e9).round() as u128;
        let drift_ns = (now_ns as f64 * self.clock_drift).round();
        // |drift| ≤ 0.5, so the drift term never takes more than half of `now` away.
        let drifted = if drift_ns >= 0.0 {
            now_ns.saturating_add(drift_ns as u128)
        } else {
            now_ns.saturating_sub((-drift_ns) as u128)
        };
        (offset_ns.saturating_add(drifted) / 1000) as u32
    }

    fn status(&self) -> Status {
        let mut peak = 0;
        let mut reverse = 0;
        for (i, p) in self.phases.iter().enumerate() {
            match p {
                Phase::Peak(_) => peak |= 1 << i,
                Phase::Reverse(_) => reverse |= 1 << i,
                _ => {}
            }
        }
        Status {
            board: self.index,
            outputs: self.outputs(),
            faults: self.faults,
            counter: self.last_counter.unwrap_or(0),
            state: self.state,
            rejected: self.rejected,
            peak,
            reverse,
        }
    }

    fn set_state(&mut self, state: BoardState) {
        if self.state != state {
            self.state = state;
            self.dirty = true;
        }
    }

    /// Drive the outputs to `bits` at `now` (peak-and-hold transitions, coil faults);
    /// an output whose energised state changes is reported at once by an EDGE frame.
    fn drive(&mut self, bits: u8, now: Duration, out: &mut Vec<Frame>) {
        let Some(c) = self.config else { return };
        let before = self.outputs();
        let n = outputs_of(usize::from(self.index));
        for o in 0..OUTPUTS_PER_BOARD {
            let b = 1u8 << o;
            let mut want = o < n && bits & b != 0;
            if want && self.short & b != 0 {
                want = false;
                self.faults |= b;
            }
            if want && self.open_coil & b != 0 {
                self.faults |= b;
            }
            let boosted = c.boost_mask & b != 0;
            let p = self.phases[o];
            self.phases[o] = match (p.energised(), want) {
                (false, true) if boosted && c.t_peak > 0 => Phase::Peak(now + c.t_peak()),
                (false, true) if boosted => Phase::Hold,
                (false, true) => Phase::On,
                (true, false) if boosted && c.t_rev > 0 => Phase::Reverse(now + c.t_rev()),
                (true, false) => Phase::Off,
                _ => p,
            };
            if p.energised() != self.phases[o].energised() {
                self.dirty = true;
            }
        }
        let changed = before ^ self.outputs();
        if changed != 0 {
            let edge = Edge {
                board: self.index,
                outputs: self.outputs(),
                changed,
                time_us: self.time_us(now),
                counter: self.last_counter.unwrap_or(0),
            };
            self.transmit(edge.encode(), out);
        }
    }

    /// The clock pair of the last command accepted since arming, if any.
    fn clock(&self) -> Option<Clock> {
        Some(Clock { board: self.index, counter: self.last_counter?, received_us: self.received_us? })
    }

    fn handle(&mut self, msg: &Message, now: Duration, out: &mut Vec<Frame>) {
        match *msg {
            Message::Config { board, config } if board == self.index => {
                let v_peak = config.v_peak.min((self.supply * 100.0).round().clamp(0.0, 65535.0) as u16);
                let applied = Config { v_peak, v_hold: config.v_hold.min(v_peak), ..config };
                self.drive(0, now, out);
                self.config = Some(applied);
                self.set_state(BoardState::Disarmed);
                self.transmit(applied.encode_ack(self.index), out);
            }
            Message::Control { board, op } if board == self.index => {
                match op {
                    ControlOp::Arm if self.config.is_some() => {
                        self.last_counter = None;
                        self.received_us = None;
                        self.last_valid = now;
                        self.set_state(BoardState::Armed);
                    }
                    ControlOp::Arm => {}
                    ControlOp::Disarm => {
                        self.drive(0, now, out);
                        if self.config.is_some() {
                            self.set_state(BoardState::Disarmed);
                        }
                    }
                    ControlOp::ClearFaults => self.faults = 0,
                }
                self.dirty = true;
            }
            Message::Command(cmd) if self.state == BoardState::Armed => {
                let fresh = self.last_counter.is_none_or(|last| counter_advances(last, cmd.counter));
                if fresh {
                    self.last_counter = Some(cmd.counter);
                    self.received_us = Some(self.time_us(now));
                    self.last_valid = now;
                    self.drive(cmd.board_bits(usize::from(self.index)), now, out);
                } else {
                    self.rejected = self.rejected.saturating_add(1);
                }
            }
            _ => {}
        }
    }

    fn reject(&mut self) {
        if self.state == BoardState::Armed {
            self.rejected = self.rejected.saturating_add(1);
        }
    }

    fn tick(&mut self, now: Duration, out: &mut Vec<Frame>) {
        if let (BoardState::Armed, Some(c)) = (self.state, self.config) {
            if now.saturating_sub(self.last_valid) > c.watchdog() {
                self.drive(0, now, out);
                self.set_state(BoardState::WatchdogTripped);
            }
        }
        for p in &mut self.phases {
            *p = match *p {
                Phase::Peak(until) if now >= until => Phase::Hold,
                Phase::Reverse(until) if now >= until => Phase::Off,
                other => other,
            };
        }
        let periodic = now >= self.next_status;
        if periodic || self.dirty {
            self.dirty = false;
            self.transmit(self.status().encode(), out);
        }
        if periodic {
            self.next_status = now + STATUS_PERIOD;
            if let Some(clock) = self.clock() {
                self.transmit(clock.encode(), out);
            }
        }
    }

    fn transmit(&self, frame: Frame, out: &mut Vec<Frame>) {
        if !self.silent {
            out.push(frame);
        }
    }
}

fn bit(output: u8) -> u8 {
    1u8.checked_shl(u32::from(output)).unwrap_or(0)
}

/// The boards of one bus.
#[derive(Debug, Clone)]
pub struct Emulator {
    boards: Vec<Board>,
}

impl Emulator {
    /// `boards` boards at power-up, addresses 0, 1, … (at most 16).
    pub fn new(boards: usize) -> Emulator {
        Emulator { boards: (0..boards.min(16)).map(|i| Board::new(i as u8)).collect() }
    }

    /// The bench's boards ([`crate::protocol::BOARDS`]).
    pub fn bench() -> Emulator {
        Emulator::new(crate::protocol::BOARDS)
    }

    /// A received frame at `now`; the boards' answers are appended to `out`.
    pub fn handle_frame(&mut self, frame: &Frame, now: Duration, out: &mut Vec<Frame>) {
        match decode(frame) {
            Ok(msg) => self.boards.iter_mut().for_each(|b| b.handle(&msg, now, out)),
            Err(_) if frame.id() == ID_COMMAND => self.boards.iter_mut().for_each(Board::reject),
            Err(_) => {}
        }
    }

    /// Let time pass to `now`: watchdogs, peak/reverse phases, periodic status (the
    /// frames to send are appended to `out`).
    pub fn tick(&mut self, now: Duration, out: &mut Vec<Frame>) {
        self.boards.iter_mut().for_each(|b| b.tick(now, out));
    }

    /// The valves the coils actuate (`deha.Command` order): what the plant sees.
    pub fn valves(&self) -> [bool; VALVES] {
        std::array::from_fn(|i| {
            let (b, o) = (i / OUTPUTS_PER_BOARD, i % OUTPUTS_PER_BOARD);
            self.boards.get(b).is_some_and(|b| b.coils() & (1 << o) != 0)
        })
    }

    /// The boards.
    pub fn boards(&self) -> &[Board] {
        &self.boards
    }

    /// A board, for fault injection.
    pub fn board_mut(&mut self, index: usize) -> Option<&mut Board> {
        self.boards.get_mut(index)
    }
}

/// An [`Emulator`] served on a bus by its own thread in wall-clock time: the boards as
/// a separate node, as on the real bench. It keeps running when the master goes away
/// (the boards do not die with the daemon), so its watchdog can be tested.
pub struct EmulatorThread {
    emulator: Arc<Mutex<Emulator>>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<Result<(), BusError>>>,
}

impl EmulatorThread {
    /// Start serving `emulator` on `bus`.
    pub fn spawn<B: CanBus + Send + 'static>(bus: B, emulator: Emulator) -> std::io::Result<EmulatorThread> {
        let shared = Arc::new(Mutex::new(emulator));
        let stop = Arc::new(AtomicBool::new(false));
        let (e, s) = (shared.clone(), stop.clone());
        let handle = std::thread::Builder::new().name("booster-emulator".into()).spawn(move || serve(&bus, &e, &s))?;
        Ok(EmulatorThread { emulator: shared, stop, handle: Some(handle) })
    }

    /// The emulator's state (locked: keep the guard short).
    pub fn lock(&self) -> MutexGuard<'_, Emulator> {
        self.emulator.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Stop the thread; its result (a bus error other than the peer closing).
    pub fn stop(mut self) -> Result<(), BusError> {
        self.finish()
    }

    fn finish(&mut self) -> Result<(), BusError> {
        self.stop.store(true, Ordering::Relaxed);
        match self.handle.take().map(JoinHandle::join) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(BusError::Io(std::io::Error::other("emulator thread panicked"))),
            None => Ok(()),
        }
    }
}

impl Drop for EmulatorThread {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

fn serve(bus: &dyn CanBus, emulator: &Mutex<Emulator>, stop: &AtomicBool) -> Result<(), BusError> {
    let start = Instant::now();
    let mut out = Vec::with_capacity(8);
    // A dead daemon shows on both directions, not at the same moment: a failed status
    // send must not stop the reading of commands it sent before it died (dropping them
    // would trip the watchdog early), and reading stops only when the bus says closed.
    let (mut rx_closed, mut tx_closed) = (false, false);
    while !stop.load(Ordering::Relaxed) {
        let received = if rx_closed {
            std::thread::sleep(Duration::from_micros(500));
            None
        } else {
            match bus.recv_timeout(Duration::from_micros(500)) {
                Ok(f) => f,
                Err(BusError::Closed) => {
                    rx_closed = true;
                    None
                }
                Err(e) => return Err(e),
            }
        };
        {
            let mut e = emulator.lock().unwrap_or_else(|p| p.into_inner());
            let now = start.elapsed();
            if let Some(f) = received {
                e.handle_frame(&f, now, &mut out);
            }
            e.tick(now, &mut out);
        }
        for f in out.drain(..) {
            if !tx_closed {
                match bus.send(&f) {
                    Ok(()) => {}
                    Err(BusError::Closed) => tx_closed = true,
                    Err(e) => return Err(e),
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{encode_control, Command, ID_STATUS};

    const MS: Duration = Duration::from_millis(1);

    fn config(mask: u8) -> Config {
        Config::from_physical(24.0, 5.0, 9e-3, 9e-3, 20 * MS, mask).unwrap()
    }

    /// Configured and armed emulator of the bench, at t = 0.
    fn armed() -> Emulator {
        armed_at(Duration::ZERO)
    }

    /// Configured and armed emulator of the bench, at `now`.
    fn armed_at(now: Duration) -> Emulator {
        let mut e = Emulator::bench();
        let mut out = Vec::new();
        e.handle_frame(&config(0xFF).encode(0), now, &mut out);
        e.handle_frame(&config(0x00).encode(1), now, &mut out);
        e.handle_frame(&encode_control(0, ControlOp::Arm), now, &mut out);
        e.handle_frame(&encode_control(1, ControlOp::Arm), now, &mut out);
        assert!(e.boards().iter().all(|b| b.state() == BoardState::Armed));
        e
    }

    fn edges(out: &[Frame]) -> Vec<Edge> {
        out.iter()
            .filter_map(|f| match decode(f) {
                Ok(Message::Edge(e)) => Some(e),
                _ => None,
            })
            .collect()
    }

    fn clocks(out: &[Frame]) -> Vec<Clock> {
        out.iter()
            .filter_map(|f| match decode(f) {
                Ok(Message::Clock(c)) => Some(c),
                _ => None,
            })
            .collect()
    }

    fn statuses(out: &[Frame]) -> Vec<Status> {
        out.iter()
            .filter_map(|f| match decode(f) {
                Ok(Message::Status(s)) => Some(s),
                _ => None,
            })
            .collect()
    }

    fn send(e: &mut Emulator, valves: u16, counter: u8, now: Duration) -> Vec<Frame> {
        let mut out = Vec::new();
        e.handle_frame(&Command { valves, counter }.encode(), now, &mut out);
        e.tick(now, &mut out);
        out
    }

    #[test]
    fn configuration_is_confirmed_and_clamped_to_the_supply() {
        let mut e = Emulator::bench();
        let mut out = Vec::new();
        e.handle_frame(&config(0xFF).encode(0), Duration::ZERO, &mut out);
        assert_eq!(decode(&out[0]), Ok(Message::ConfigAck { board: 0, config: config(0xFF) }));
        assert_eq!(e.boards()[0].state(), BoardState::Disarmed);
        assert_eq!(e.boards()[1].state(), BoardState::Unconfigured, "addressed to board 0 only");
        e.board_mut(1).unwrap().inject(Fault::Supply(20.0));
        out.clear();
        e.handle_frame(&config(0).encode(1), Duration::ZERO, &mut out);
        let Ok(Message::ConfigAck { config: applied, .. }) = decode(&out[0]) else { panic!("{out:?}") };
        assert_eq!(applied.v_peak, 2000);
        assert_ne!(applied, config(0));
    }

    #[test]
    fn arm_needs_a_configuration() {
        let mut e = Emulator::bench();
        let mut out = Vec::new();
        e.handle_frame(&encode_control(0, ControlOp::Arm), Duration::ZERO, &mut out);
        assert_eq!(e.boards()[0].state(), BoardState::Unconfigured);
        send(&mut e, 0x7FF, 1, MS);
        assert_eq!(e.valves(), [false; VALVES]);
    }

    #[test]
    fn peak_and_hold_timing() {
        let mut e = armed();
        let b = &e.boards()[0];
        assert_eq!(b.voltage(0), 0.0);
        send(&mut e, 0b1 | (1 << 8), 1, 10 * MS);
        let b = &e.boards()[0];
        assert_eq!(b.phase(0), Phase::Peak(19 * MS));
        assert_eq!(b.voltage(0), 24.0);
        assert_eq!(e.boards()[1].phase(0), Phase::On, "pump valves are plain switches");
        assert_eq!(e.boards()[1].voltage(0), DEFAULT_SUPPLY);
        send(&mut e, 0b1 | (1 << 8), 2, 18 * MS);
        assert!(matches!(e.boards()[0].phase(0), Phase::Peak(_)), "still peak at 8 ms");
        send(&mut e, 0b1 | (1 << 8), 3, 19 * MS);
        assert_eq!(e.boards()[0].phase(0), Phase::Hold, "hold after t_PEAK = 9 ms");
        assert_eq!(e.boards()[0].voltage(0), 5.0);
        send(&mut e, 0, 4, 30 * MS);
        assert_eq!(e.boards()[0].phase(0), Phase::Reverse(39 * MS));
        assert_eq!(e.boards()[0].voltage(0), -24.0);
        assert_eq!(e.boards()[1].phase(0), Phase::Off);
        assert!(!e.valves()[0], "reverse phase does not hold the valve");
        send(&mut e, 0, 5, 39 * MS);
        assert_eq!(e.boards()[0].phase(0), Phase::Off);
    }

    #[test]
    fn stale_or_corrupted_commands_are_rejected() {
        let mut e = armed();
        send(&mut e, 0b11, 7, MS);
        assert_eq!(&e.valves()[..3], &[true, true, false]);
        send(&mut e, 0b100, 7, 2 * MS); // repeated counter
        assert_eq!(&e.valves()[..3], &[true, true, false]);
        send(&mut e, 0b100, 30, 3 * MS); // jump
        assert_eq!(&e.valves()[..3], &[true, true, false]);
        let f = Command { valves: 0b100, counter: 8 }.encode();
        let mut d = f.data().to_vec();
        d[3] ^= 0x01; // CRC
        let mut out = Vec::new();
        e.handle_frame(&Frame::new(ID_COMMAND, &d).unwrap(), 4 * MS, &mut out);
        assert_eq!(&e.valves()[..3], &[true, true, false]);
        assert_eq!(e.boards()[0].rejected(), 3);
        send(&mut e, 0b100, 8, 5 * MS);
        assert_eq!(&e.valves()[..3], &[false, false, true], "the next valid one is taken");
        send(&mut e, 0b100, 9, 6 * MS);
        let mut out = Vec::new();
        e.tick(12 * MS, &mut out);
        let s = statuses(&out);
        assert_eq!(s[0].rejected, 3);
        assert_eq!(s[0].counter, 9);
    }

    #[test]
    fn watchdog_drops_all_outputs_and_latches_until_rearmed() {
        let mut e = armed();
        let all = crate::protocol::VALVE_MASK;
        for k in 1..=10u8 {
            send(&mut e, all, k, u32::from(k) * MS);
        }
        assert_eq!(e.valves(), [true; VALVES]);
        // Last valid command at 10 ms; the timeout is 20 ms.
        let mut out = Vec::new();
        e.tick(30 * MS, &mut out);
        assert_eq!(e.valves(), [true; VALVES], "20 ms is not yet beyond the timeout");
        e.tick(30 * MS + Duration::from_micros(100), &mut out);
        assert_eq!(e.valves(), [false; VALVES]);
        assert!(e.boards().iter().all(|b| b.state() == BoardState::WatchdogTripped));
        let s = statuses(&out);
        assert!(s.iter().any(|s| s.state == BoardState::WatchdogTripped && s.outputs == 0));
        // Commands alone do not re-arm.
        send(&mut e, all, 11, 31 * MS);
        assert_eq!(e.valves(), [false; VALVES]);
        // Re-armed: any counter is accepted first.
        e.handle_frame(&encode_control(0, ControlOp::Arm), 32 * MS, &mut out);
        send(&mut e, all, 200, 33 * MS);
        assert_eq!(&e.valves()[..8], &[true; 8]);
        assert_eq!(&e.valves()[8..], &[false; 3], "board 1 still tripped");
    }

    #[test]
    fn status_is_periodic_and_immediate_on_change() {
        let mut e = armed();
        let mut out = Vec::new();
        e.tick(Duration::ZERO, &mut out);
        assert_eq!(statuses(&out).len(), 2);
        out.clear();
        e.tick(5 * MS, &mut out);
        assert!(out.is_empty());
        e.tick(10 * MS, &mut out);
        assert_eq!(statuses(&out).len(), 2);
        assert_eq!(out[0].id(), ID_STATUS);
        let out = send(&mut e, 1, 1, 11 * MS);
        let s = statuses(&out);
        assert_eq!(s.len(), 1, "only board 0 changed");
        assert_eq!((s[0].outputs, s[0].peak), (1, 1));
    }

    #[test]
    fn coil_faults_are_flagged() {
        let mut e = armed();
        e.board_mut(0).unwrap().inject(Fault::ShortCircuit(2));
        e.board_mut(0).unwrap().inject(Fault::OpenCoil(3));
        let s = statuses(&send(&mut e, 0b1100, 1, MS));
        assert_eq!(s[0].faults, 0b1100);
        assert_eq!(s[0].outputs, 0b1000, "short switched off, open coil driven");
        assert_eq!(&e.valves()[..4], &[false; 4], "neither valve moves");
        e.board_mut(0).unwrap().repair();
        let mut out = Vec::new();
        e.handle_frame(&encode_control(0, ControlOp::ClearFaults), 2 * MS, &mut out);
        e.tick(2 * MS, &mut out);
        assert_eq!(statuses(&out)[0].faults, 0);
    }

    #[test]
    fn silent_board_and_power_cycle() {
        let mut e = armed();
        e.board_mut(1).unwrap().inject(Fault::Silent);
        let mut out = Vec::new();
        e.tick(10 * MS, &mut out);
        assert!(statuses(&out).iter().all(|s| s.board == 0));
        e.board_mut(0).unwrap().power_cycle();
        out.clear();
        e.tick(11 * MS, &mut out);
        assert_eq!(statuses(&out)[0].state, BoardState::Unconfigured);
        assert_eq!(e.boards()[0].config(), None);
    }

    #[test]
    fn garbage_never_panics() {
        let mut e = armed();
        let mut out = Vec::new();
        for id in [0u16, ID_COMMAND, 0x20, 0x100, 0x180, 0x200, 0x7FF] {
            for len in 0..=8 {
                e.handle_frame(&Frame::new(id, &[0xA5; 8][..len]).unwrap(), MS, &mut out);
            }
        }
        e.board_mut(0).unwrap().inject(Fault::OpenCoil(200));
        e.board_mut(0).unwrap().inject(Fault::Supply(f64::NAN));
        e.tick(2 * MS, &mut out);
    }

    #[test]
    fn edge_is_stamped_in_board_time_with_the_commands_counter() {
        let mut e = armed_at(3490 * MS);
        e.board_mut(0).unwrap().set_clock(12.345, 200e-6);
        let mut out = Vec::new();
        e.tick(3495 * MS, &mut out);
        assert_eq!(statuses(&out).len(), 2, "periodic status");
        assert!(edges(&out).is_empty());
        assert!(clocks(&out).is_empty(), "no command accepted since arming yet");
        // Output 2 of board 0 switched on by the command with counter 7, at 3.5 s.
        let out = send(&mut e, 0b100, 7, 3500 * MS);
        // (12.345 + 3.5 · 1.0002) s = 15.8457 s.
        let edge = Edge { board: 0, outputs: 0b100, changed: 0b100, time_us: 15_845_700, counter: 7 };
        assert_eq!(edges(&out), vec![edge], "one edge, board 1 did not change");
        assert!(clocks(&out).is_empty(), "no clock with the on-change status");
        assert_eq!(statuses(&out).len(), 1);
        // The same valves again: no edge.
        let out = send(&mut e, 0b100, 8, 3501 * MS);
        assert!(edges(&out).is_empty());
        assert!(out.is_empty(), "nothing due at 3.501 s: {out:?}");
        // The next periodic status brings the clock pair of the last accepted command:
        // (12.345 + 3.501 · 1.0002) s = 15.8467002 s → 15 846 700 µs (floored).
        let mut out = Vec::new();
        e.tick(3505 * MS, &mut out);
        assert_eq!(statuses(&out).len(), 2);
        assert_eq!(
            clocks(&out),
            vec![
                Clock { board: 0, counter: 8, received_us: 15_846_700 },
                Clock { board: 1, counter: 8, received_us: 3_501_000 },
            ]
        );
        assert_eq!(e.boards()[0].time_us(3501 * MS), 15_846_700);
    }

    #[test]
    fn clock_comes_every_status_period_while_outputs_switch() {
        let mut e = armed();
        let mut clock_times = Vec::new();
        for k in 1..=40u8 {
            // Output 0 of board 0 toggles on every command, every millisecond.
            let now = u32::from(k) * MS;
            let out = send(&mut e, u16::from(k % 2), k, now);
            assert_eq!(edges(&out).len(), 1, "at {now:?}");
            if !clocks(&out).is_empty() {
                clock_times.push(now);
            }
        }
        assert_eq!(clock_times, vec![MS, 11 * MS, 21 * MS, 31 * MS], "on-change statuses do not move the period");
    }

    #[test]
    fn watchdog_switch_off_sends_an_edge() {
        let mut e = armed();
        send(&mut e, 0b1001, 1, MS);
        let out = send(&mut e, 0b1001 | (1 << 9), 2, 2 * MS);
        assert_eq!(edges(&out), vec![Edge { board: 1, outputs: 0b10, changed: 0b10, time_us: 2000, counter: 2 }]);
        let mut out = Vec::new();
        e.tick(22 * MS, &mut out);
        assert!(edges(&out).is_empty(), "20 ms is not yet beyond the timeout");
        e.tick(22 * MS + Duration::from_micros(1), &mut out);
        assert_eq!(
            edges(&out),
            vec![
                Edge { board: 0, outputs: 0, changed: 0b1001, time_us: 22_001, counter: 2 },
                Edge { board: 1, outputs: 0, changed: 0b10, time_us: 22_001, counter: 2 },
            ]
        );
        // Tripped with the outputs already off: no more edges.
        let mut out = Vec::new();
        e.tick(40 * MS, &mut out);
        assert!(edges(&out).is_empty());
    }

    #[test]
    fn phase_changes_send_no_edge() {
        let mut e = armed();
        let out = send(&mut e, 0b1, 1, 10 * MS);
        assert_eq!(edges(&out).len(), 1, "switch-on");
        assert_eq!(e.boards()[0].phase(0), Phase::Peak(19 * MS));
        let out = send(&mut e, 0b1, 2, 19 * MS);
        assert_eq!(e.boards()[0].phase(0), Phase::Hold);
        assert!(edges(&out).is_empty(), "peak → hold is no edge");
        let out = send(&mut e, 0, 3, 30 * MS);
        assert_eq!(e.boards()[0].phase(0), Phase::Reverse(39 * MS));
        assert_eq!(edges(&out), vec![Edge { board: 0, outputs: 0, changed: 0b1, time_us: 30_000, counter: 3 }]);
        let out = send(&mut e, 0, 4, 39 * MS);
        assert_eq!(e.boards()[0].phase(0), Phase::Off);
        assert!(edges(&out).is_empty(), "reverse → off is no edge");
    }

    #[test]
    fn board_time_wraps_at_2_pow_32_us() {
        let mut e = armed();
        e.board_mut(0).unwrap().set_clock(4294.9, 0.0);
        let mut times = Vec::new();
        for k in 1..=6u8 {
            // On from 50 ms, off at 100 ms, a command every 10 ms for the watchdog.
            let on = if k < 6 { 1 } else { 0 };
            let out = send(&mut e, on, k, (40 + 10 * u32::from(k)) * MS);
            times.extend(edges(&out).iter().map(|e| e.time_us));
        }
        // 4294.95 s = 4 294 950 000 µs; 4295.0 s = 4 295 000 000 µs − 2³² = 32 704 µs.
        assert_eq!(times, vec![4_294_950_000, 32_704]);
        assert_eq!(times[1].wrapping_sub(times[0]), 50_000, "50 ms apart across the wrap");
        let mut unwrap = timebase::Unwrap32::new();
        assert_eq!(unwrap.seconds(times[0]), 4294.95);
        assert_eq!(unwrap.seconds(times[1]), 4295.0, "the master's unwrapping crosses the wrap");
        let mut out = Vec::new();
        e.tick(110 * MS, &mut out);
        assert_eq!(clocks(&out)[0], Clock { board: 0, counter: 6, received_us: 32_704 });
    }

    #[test]
    fn every_switch_off_sends_an_edge() {
        let mut e = armed();
        send(&mut e, 0b11, 1, MS);
        // Short circuit: switched off at the next command, which still asks for it on.
        e.board_mut(0).unwrap().inject(Fault::ShortCircuit(1));
        let out = send(&mut e, 0b11, 2, 2 * MS);
        assert_eq!(edges(&out), vec![Edge { board: 0, outputs: 0b01, changed: 0b10, time_us: 2000, counter: 2 }]);
        // Disarm.
        let mut out = Vec::new();
        e.handle_frame(&encode_control(0, ControlOp::Disarm), 3 * MS, &mut out);
        assert_eq!(edges(&out), vec![Edge { board: 0, outputs: 0, changed: 0b01, time_us: 3000, counter: 2 }]);
        // A new configuration switches the outputs off too.
        let out = send(&mut e, 1 << 8, 3, 4 * MS);
        assert_eq!(edges(&out), vec![Edge { board: 1, outputs: 1, changed: 1, time_us: 4000, counter: 3 }]);
        let mut out = Vec::new();
        e.handle_frame(&config(0).encode(1), 5 * MS, &mut out);
        assert_eq!(edges(&out), vec![Edge { board: 1, outputs: 0, changed: 1, time_us: 5000, counter: 3 }]);
        // Re-arming forgets the clock pair until the next accepted command; disarmed,
        // board 0 keeps its last pair (it ignored command 3).
        e.handle_frame(&encode_control(1, ControlOp::Arm), 6 * MS, &mut out);
        let mut out = Vec::new();
        e.tick(20 * MS, &mut out);
        assert_eq!(clocks(&out), vec![Clock { board: 0, counter: 2, received_us: 2000 }], "board 1 re-armed");
    }

    #[test]
    fn set_clock_clamps_and_ignores_nonsense() {
        let mut b = Board::new(0);
        assert_eq!(b.time_us(Duration::from_millis(2500)), 2_500_000, "default: the true time");
        b.set_clock(-3.0, 2.0);
        assert_eq!(b.time_us(2000 * MS), 3_000_000, "offset 0, drift +50 %");
        b.set_clock(f64::NAN, f64::INFINITY);
        assert_eq!(b.time_us(2000 * MS), 3_000_000, "non-finite values leave the clock as it was");
        b.set_clock(1e300, -1e300);
        // Offset 10⁹ s, drift −50 %: (10¹⁵ + 10⁶) µs mod 2³².
        assert_eq!(b.time_us(2000 * MS), ((1_000_000_000_000_000u64 + 1_000_000) % (1 << 32)) as u32);
        let _ = b.time_us(Duration::MAX);
        b.set_clock(1.5, 100e-6);
        b.power_cycle();
        assert_eq!(b.time_us(1000 * MS), 2_500_100, "the clock is the hardware's: kept over a power cycle");
    }

    #[test]
    fn silent_board_sends_no_edge_or_clock() {
        let mut e = armed();
        e.board_mut(0).unwrap().inject(Fault::Silent);
        let mut out = send(&mut e, 0b1 | (1 << 8), 1, MS);
        e.tick(20 * MS, &mut out);
        assert!(out.iter().all(|f| f.id() & 0xF == 1), "only board 1 talks: {out:?}");
        assert_eq!(edges(&out).len(), 1);
        assert_eq!(clocks(&out).len(), 2, "at 1 ms and 20 ms");
        assert!(e.valves()[0], "a silent board still drives its outputs");
    }
}
