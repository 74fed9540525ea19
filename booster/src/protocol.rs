//! The booster-board protocol: identifiers, frame layouts, encode/decode, bus load.
//!
//! `booster/PROTOCOL.md` is the prose version of this module, for the firmware side.
//! All frames are classic CAN 2.0A (11-bit identifiers, ≤ 8 data bytes); multi-byte
//! fields are little endian. Board `b` (0-based) drives the global valve bits
//! `8b .. 8b + 7` (`deha.Command` order, [`VALVES`] bits in all): board 0 the eight LCU
//! valves (peak and hold), board 1 the three pump valves (plain switches).
//!
//! Timing: each board runs its own free-running microsecond clock ("board time", a
//! wrapping u32, [`BOARD_CLOCK_WRAP`]). An [`Edge`] says when, in board time, an
//! output switched; a [`Clock`] says when, in board time, the last accepted command
//! arrived. The master keeps the send time of each counter on its own clock, so every
//! CLOCK gives a (send time, board receive time) pair whose difference is the bus and
//! scheduling delay (≥ 0) plus the clock offset; the lower envelope of those pairs is
//! the board clock's offset and drift, which maps an EDGE's board time onto the
//! master's time base. A solenoid delay measured from the mapped edge time excludes
//! the bus and scheduling delays (PROTOCOL.md, "Board time").

use crate::bus::Frame;
use crate::crc::frame_crc;
use std::time::Duration;

/// Valves on the bench (`deha.Command` order).
pub const VALVES: usize = 11;
/// Outputs of one booster board.
pub const OUTPUTS_PER_BOARD: usize = 8;
/// Boards needed for [`VALVES`] outputs.
pub const BOARDS: usize = VALVES.div_ceil(OUTPUTS_PER_BOARD);
/// Highest number of boards the identifier plan has room for.
pub const MAX_BOARDS: usize = 16;
/// Mask of the valid valve bits of a command.
pub const VALVE_MASK: u16 = (1 << VALVES) - 1;

/// Broadcast valve command, master → all boards, every tick (1 kHz). Lowest identifier
/// on the bus: it wins arbitration against everything else.
pub const ID_COMMAND: u16 = 0x010;
/// Control (arm, disarm, clear faults), master → board `b` at `ID_CONTROL + b`.
pub const ID_CONTROL: u16 = 0x020;
/// Configuration, master → board `b` at `ID_CONFIG + b`, at start.
pub const ID_CONFIG: u16 = 0x100;
/// Configuration as applied (the confirmation), board `b` → master at `ID_CONFIG_ACK + b`.
pub const ID_CONFIG_ACK: u16 = 0x180;
/// Status, board `b` → master at `ID_STATUS + b`, every [`STATUS_PERIOD`] and on change.
pub const ID_STATUS: u16 = 0x200;
/// Output edge, board `b` → master at `ID_EDGE + b`, at once whenever the energised
/// state of an output changes: when it happened in board time, so the master need not
/// rely on when the frame arrives. Ranked below STATUS: the frame carries its own time
/// stamp, so losing arbitration delays it without making it wrong.
pub const ID_EDGE: u16 = 0x280;
/// Clock pair, board `b` → master at `ID_CLOCK + b`, with every periodic status: the
/// board time at which the last accepted command arrived, for the master's fit of the
/// board clock. Lowest priority: like EDGE it is time-stamped on the board.
pub const ID_CLOCK: u16 = 0x300;

/// Period of the command frame (the loop's tick).
pub const COMMAND_PERIOD: Duration = Duration::from_millis(1);
/// Period of a board's status frame.
pub const STATUS_PERIOD: Duration = Duration::from_millis(10);
/// Largest accepted counter step: up to 14 lost command frames in a row are tolerated;
/// a repeated counter (step 0, a stale frame) or a larger jump (out of order, a
/// restarted sender) is rejected.
pub const MAX_COUNTER_STEP: u8 = 15;
/// Key byte of a control frame: a control frame needs it, so a stray frame of the
/// right length cannot arm a board.
pub const CONTROL_KEY: u8 = 0x5A;

/// Data length of the command frame.
pub const COMMAND_LEN: usize = 4;
/// Data length of the control frame.
pub const CONTROL_LEN: usize = 3;
/// Data length of the configuration and confirmation frames.
pub const CONFIG_LEN: usize = 8;
/// Data length of the status frame.
pub const STATUS_LEN: usize = 8;
/// Data length of the edge frame.
pub const EDGE_LEN: usize = 8;
/// Data length of the clock frame.
pub const CLOCK_LEN: usize = 6;

/// Period of the boards' time stamps: board time is a u32 count of microseconds, so it
/// wraps every 2³² µs ≈ 71.6 min (the master unwraps it: `timebase::Unwrap32`).
pub const BOARD_CLOCK_WRAP: Duration = Duration::from_micros(1 << 32);

/// True if `new` is a valid successor of the last accepted counter `last`.
pub fn counter_advances(last: u8, new: u8) -> bool {
    let step = new.wrapping_sub(last);
    (1..=MAX_COUNTER_STEP).contains(&step)
}

/// Why a frame is not a valid protocol message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The identifier belongs to no message of this protocol (or to a board beyond
    /// [`MAX_BOARDS`]).
    #[error("identifier 0x{0:03X} is not a booster message")]
    UnknownId(u16),
    /// Wrong data length for the identifier.
    #[error("identifier 0x{id:03X}: {got} data bytes, expected {expected}")]
    Length {
        /// The identifier.
        id: u16,
        /// Data length of the message.
        expected: usize,
        /// Data length received.
        got: usize,
    },
    /// The end-to-end checksum does not match.
    #[error("identifier 0x{id:03X}: CRC 0x{got:02X}, expected 0x{expected:02X}")]
    Crc {
        /// The identifier.
        id: u16,
        /// CRC computed over the frame.
        expected: u8,
        /// CRC byte received.
        got: u8,
    },
    /// A field holds a value the protocol does not define (reserved bits set, unknown
    /// control operation or board state, wrong control key, an edge that changed
    /// nothing).
    #[error("identifier 0x{id:03X}: {what}")]
    Invalid {
        /// The identifier.
        id: u16,
        /// What is wrong.
        what: String,
    },
}

fn check_len(frame: &Frame, expected: usize) -> Result<(), DecodeError> {
    if frame.data().len() != expected {
        return Err(DecodeError::Length { id: frame.id(), expected, got: frame.data().len() });
    }
    Ok(())
}

fn check_crc(frame: &Frame) -> Result<(), DecodeError> {
    let d = frame.data();
    let (payload, crc) = d.split_at(d.len().saturating_sub(1));
    let expected = frame_crc(frame.id(), payload);
    let got = crc.first().copied().unwrap_or(0);
    if expected != got {
        return Err(DecodeError::Crc { id: frame.id(), expected, got });
    }
    Ok(())
}

fn with_crc<const N: usize>(id: u16, mut data: [u8; N]) -> Frame {
    data[N - 1] = frame_crc(id, &data[..N - 1]);
    Frame::new(id, &data).unwrap_or_else(|| unreachable_frame(id))
}

/// Only reached if a layout constant exceeded 8 bytes, which the tests rule out; an
/// empty frame then fails every decoder instead of panicking.
fn unreachable_frame(id: u16) -> Frame {
    Frame::new(id, &[]).unwrap_or_default()
}

/// The broadcast valve command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Command {
    /// Valve bits, bit `i` = valve `i` of `deha.Command` energised; bits 11–15 zero.
    pub valves: u16,
    /// Rolling counter, +1 per frame (wrapping).
    pub counter: u8,
}

impl Command {
    /// The command for the eleven valves (`true` = energised).
    pub fn from_valves(valves: &[bool; VALVES], counter: u8) -> Command {
        let bits = valves.iter().enumerate().fold(0u16, |b, (i, &on)| b | (u16::from(on) << i));
        Command { valves: bits, counter }
    }

    /// The valve bits as the daemon's array.
    pub fn valves(&self) -> [bool; VALVES] {
        std::array::from_fn(|i| self.valves & (1 << i) != 0)
    }

    /// The eight bits of board `board`'s outputs.
    pub fn board_bits(&self, board: usize) -> u8 {
        board_bits(self.valves, board)
    }

    /// The frame: `[valves lo, valves hi, counter, crc]`.
    pub fn encode(&self) -> Frame {
        let [lo, hi] = (self.valves & VALVE_MASK).to_le_bytes();
        with_crc(ID_COMMAND, [lo, hi, self.counter, 0])
    }
}

/// The outputs of board `board` within a global valve word.
pub fn board_bits(valves: u16, board: usize) -> u8 {
    if board >= BOARDS {
        return 0;
    }
    ((valves >> (board * OUTPUTS_PER_BOARD)) & 0xFF) as u8
}

/// Number of outputs in use on board `board` (board 1 drives only three valves).
pub fn outputs_of(board: usize) -> usize {
    VALVES.saturating_sub(board * OUTPUTS_PER_BOARD).min(OUTPUTS_PER_BOARD)
}

/// A control operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlOp {
    /// Leave the safe state and accept commands (needs a configuration; clears a
    /// watchdog trip). The first command after arming may carry any counter.
    Arm = 1,
    /// Outputs off, commands ignored until armed again.
    Disarm = 2,
    /// Forget latched coil-fault flags (outputs stay off until commanded again).
    ClearFaults = 3,
}

impl ControlOp {
    fn from_u8(v: u8) -> Option<ControlOp> {
        match v {
            1 => Some(ControlOp::Arm),
            2 => Some(ControlOp::Disarm),
            3 => Some(ControlOp::ClearFaults),
            _ => None,
        }
    }
}

/// Encode a control frame for `board`: `[op, CONTROL_KEY, crc]`.
pub fn encode_control(board: u8, op: ControlOp) -> Frame {
    with_crc(ID_CONTROL + u16::from(board), [op as u8, CONTROL_KEY, 0])
}

/// A configuration value that the frame cannot carry.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("booster {name} = {value} {unit} cannot be sent: the frame carries {range}")]
pub struct ConfigRangeError {
    /// The parameter (`V_PEAK`, …).
    pub name: &'static str,
    /// The value asked for.
    pub value: f64,
    /// Its unit.
    pub unit: &'static str,
    /// What the field can hold.
    pub range: &'static str,
}

/// A board's configuration, in the frame's units (so what is sent and what is
/// confirmed compare exactly).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Config {
    /// Peak voltage V_PEAK [10 mV].
    pub v_peak: u16,
    /// Hold voltage V_HOLD [10 mV].
    pub v_hold: u16,
    /// Peak duration t_PEAK [0.1 ms].
    pub t_peak: u8,
    /// Reverse-voltage duration at switch-off t_REV [0.1 ms].
    pub t_rev: u8,
    /// Watchdog timeout [ms], 1–255.
    pub watchdog_ms: u8,
    /// Outputs driven peak-and-hold (bit set) or as plain switches (bit clear).
    pub boost_mask: u8,
}

fn quantise(
    name: &'static str,
    value: f64,
    unit: &'static str,
    step: f64,
    max: u16,
    range: &'static str,
) -> Result<u16, ConfigRangeError> {
    let q = (value / step).round();
    if !value.is_finite() || q < 0.0 || q > f64::from(max) {
        return Err(ConfigRangeError { name, value, unit, range });
    }
    Ok(q as u16)
}

impl Config {
    /// Configuration from physical values (V, s): rounded to the frame's resolution;
    /// an out-of-range value is an error naming it.
    pub fn from_physical(
        v_peak: f64,
        v_hold: f64,
        t_peak: f64,
        t_rev: f64,
        watchdog: Duration,
        boost_mask: u8,
    ) -> Result<Config, ConfigRangeError> {
        let v = "0 to 655.35 V in 10 mV steps";
        let t = "0 to 25.5 ms in 0.1 ms steps";
        let ms = watchdog.as_secs_f64() * 1e3;
        let wd = quantise("watchdog timeout", ms, "ms", 1.0, 255, "1 to 255 ms")?;
        if wd == 0 {
            return Err(ConfigRangeError { name: "watchdog timeout", value: ms, unit: "ms", range: "1 to 255 ms" });
        }
        Ok(Config {
            v_peak: quantise("V_PEAK", v_peak, "V", 0.01, u16::MAX, v)?,
            v_hold: quantise("V_HOLD", v_hold, "V", 0.01, u16::MAX, v)?,
            t_peak: quantise("t_PEAK", t_peak * 1e3, "ms", 0.1, 255, t)? as u8,
            t_rev: quantise("t_REV", t_rev * 1e3, "ms", 0.1, 255, t)? as u8,
            watchdog_ms: wd as u8,
            boost_mask,
        })
    }

    /// V_PEAK [V].
    pub fn v_peak_volts(&self) -> f64 {
        f64::from(self.v_peak) * 0.01
    }
    /// V_HOLD [V].
    pub fn v_hold_volts(&self) -> f64 {
        f64::from(self.v_hold) * 0.01
    }
    /// t_PEAK.
    pub fn t_peak(&self) -> Duration {
        Duration::from_micros(u64::from(self.t_peak) * 100)
    }
    /// t_REV.
    pub fn t_rev(&self) -> Duration {
        Duration::from_micros(u64::from(self.t_rev) * 100)
    }
    /// Watchdog timeout.
    pub fn watchdog(&self) -> Duration {
        Duration::from_millis(u64::from(self.watchdog_ms))
    }

    fn bytes(&self) -> [u8; CONFIG_LEN] {
        let [p0, p1] = self.v_peak.to_le_bytes();
        let [h0, h1] = self.v_hold.to_le_bytes();
        [p0, p1, h0, h1, self.t_peak, self.t_rev, self.watchdog_ms, self.boost_mask]
    }

    fn from_bytes(d: &[u8]) -> Option<Config> {
        let d: &[u8; CONFIG_LEN] = d.try_into().ok()?;
        Some(Config {
            v_peak: u16::from_le_bytes([d[0], d[1]]),
            v_hold: u16::from_le_bytes([d[2], d[3]]),
            t_peak: d[4],
            t_rev: d[5],
            watchdog_ms: d[6],
            boost_mask: d[7],
        })
    }

    /// The configuration frame for `board`.
    pub fn encode(&self, board: u8) -> Frame {
        Frame::new(ID_CONFIG + u16::from(board), &self.bytes()).unwrap_or_default()
    }

    /// The confirmation frame of `board` (the configuration as applied).
    pub fn encode_ack(&self, board: u8) -> Frame {
        Frame::new(ID_CONFIG_ACK + u16::from(board), &self.bytes()).unwrap_or_default()
    }
}

/// State of a board, as its status frame reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoardState {
    /// After power-up: no configuration, outputs off.
    Unconfigured = 0,
    /// Configured, outputs off (safe), commands ignored until armed.
    Disarmed = 1,
    /// Following commands.
    Armed = 2,
    /// No valid command within the watchdog timeout: outputs off until re-armed.
    WatchdogTripped = 3,
}

impl BoardState {
    fn from_u8(v: u8) -> Option<BoardState> {
        match v {
            0 => Some(BoardState::Unconfigured),
            1 => Some(BoardState::Disarmed),
            2 => Some(BoardState::Armed),
            3 => Some(BoardState::WatchdogTripped),
            _ => None,
        }
    }

    /// Name for messages.
    pub fn as_str(self) -> &'static str {
        match self {
            BoardState::Unconfigured => "unconfigured",
            BoardState::Disarmed => "disarmed",
            BoardState::Armed => "armed",
            BoardState::WatchdogTripped => "watchdog tripped",
        }
    }
}

/// A board's status frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Status {
    /// The board.
    pub board: u8,
    /// Outputs energised (peak or hold phase, or a plain switch on).
    pub outputs: u8,
    /// Latched coil-fault flags (open coil or short circuit), per output.
    pub faults: u8,
    /// Counter of the last accepted command.
    pub counter: u8,
    /// Board state (watchdog state included).
    pub state: BoardState,
    /// Commands rejected since power-up (bad CRC, length or counter), saturating.
    pub rejected: u8,
    /// Outputs in the peak phase.
    pub peak: u8,
    /// Outputs in the reverse-voltage phase.
    pub reverse: u8,
}

impl Status {
    /// The frame: `[outputs, faults, counter, state, rejected, peak, reverse, crc]`.
    pub fn encode(&self) -> Frame {
        with_crc(
            ID_STATUS + u16::from(self.board),
            [self.outputs, self.faults, self.counter, self.state as u8, self.rejected, self.peak, self.reverse, 0],
        )
    }
}

/// An output edge: the energised state of some outputs changed at `time_us`.
///
/// Sent at once on every switch-on and switch-off (by command, watchdog, disarm,
/// configuration or short circuit), not on the peak → hold or reverse → off phase
/// changes (the output stays energised, resp. off). One frame covers every output that
/// changed at the same moment, so a command causes at most one edge per board.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Edge {
    /// The board.
    pub board: u8,
    /// Outputs energised after the change (same meaning as [`Status::outputs`]).
    pub outputs: u8,
    /// Outputs that changed (bit per output; never zero in a valid frame).
    pub changed: u8,
    /// Board time of the change [µs], wrapping ([`BOARD_CLOCK_WRAP`]).
    pub time_us: u32,
    /// Counter of the last accepted command at the time of the change; for a change a
    /// command caused, that command's counter (so the master can tell which command it
    /// answered). 0 if none was accepted since arming, as in [`Status::counter`].
    pub counter: u8,
}

impl Edge {
    /// The frame: `[outputs, changed, time_us (4 bytes LE), counter, crc]`.
    pub fn encode(&self) -> Frame {
        let [t0, t1, t2, t3] = self.time_us.to_le_bytes();
        with_crc(ID_EDGE + u16::from(self.board), [self.outputs, self.changed, t0, t1, t2, t3, self.counter, 0])
    }
}

/// A clock pair: the last accepted command and the board time it arrived at.
///
/// With the send time of that counter on its own clock, the master gets one point of
/// the board clock against its own per frame (PROTOCOL.md, "Board time").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Clock {
    /// The board.
    pub board: u8,
    /// Counter of the last accepted command.
    pub counter: u8,
    /// Board time at which that command was received [µs], wrapping
    /// ([`BOARD_CLOCK_WRAP`]).
    pub received_us: u32,
}

impl Clock {
    /// The frame: `[counter, received_us (4 bytes LE), crc]`.
    pub fn encode(&self) -> Frame {
        let [t0, t1, t2, t3] = self.received_us.to_le_bytes();
        with_crc(ID_CLOCK + u16::from(self.board), [self.counter, t0, t1, t2, t3, 0])
    }
}

/// Any protocol message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Message {
    /// The broadcast valve command.
    Command(Command),
    /// A control operation for a board.
    Control {
        /// The board.
        board: u8,
        /// The operation.
        op: ControlOp,
    },
    /// A configuration for a board.
    Config {
        /// The board.
        board: u8,
        /// The configuration.
        config: Config,
    },
    /// A board's confirmation of its configuration.
    ConfigAck {
        /// The board.
        board: u8,
        /// The configuration as applied.
        config: Config,
    },
    /// A board's status.
    Status(Status),
    /// A board's output edge.
    Edge(Edge),
    /// A board's clock pair.
    Clock(Clock),
}

fn board_of(id: u16, base: u16) -> Option<u8> {
    let b = id.checked_sub(base)?;
    (usize::from(b) < MAX_BOARDS).then_some(b as u8)
}

/// Decode any frame of the protocol (checks length, CRC and reserved values).
pub fn decode(frame: &Frame) -> Result<Message, DecodeError> {
    let id = frame.id();
    let d = frame.data();
    if id == ID_COMMAND {
        check_len(frame, COMMAND_LEN)?;
        check_crc(frame)?;
        let valves = u16::from_le_bytes([d[0], d[1]]);
        if valves & !VALVE_MASK != 0 {
            return Err(DecodeError::Invalid { id, what: format!("reserved valve bits set: 0x{valves:04X}") });
        }
        return Ok(Message::Command(Command { valves, counter: d[2] }));
    }
    if let Some(board) = board_of(id, ID_CONTROL) {
        check_len(frame, CONTROL_LEN)?;
        check_crc(frame)?;
        if d[1] != CONTROL_KEY {
            return Err(DecodeError::Invalid { id, what: format!("control key 0x{:02X}", d[1]) });
        }
        let op = ControlOp::from_u8(d[0])
            .ok_or_else(|| DecodeError::Invalid { id, what: format!("unknown control operation {}", d[0]) })?;
        return Ok(Message::Control { board, op });
    }
    for (base, ack) in [(ID_CONFIG, false), (ID_CONFIG_ACK, true)] {
        if let Some(board) = board_of(id, base) {
            check_len(frame, CONFIG_LEN)?;
            let config = Config::from_bytes(d).ok_or(DecodeError::UnknownId(id))?;
            return Ok(if ack { Message::ConfigAck { board, config } } else { Message::Config { board, config } });
        }
    }
    if let Some(board) = board_of(id, ID_STATUS) {
        check_len(frame, STATUS_LEN)?;
        check_crc(frame)?;
        let state = BoardState::from_u8(d[3])
            .ok_or_else(|| DecodeError::Invalid { id, what: format!("unknown board state {}", d[3]) })?;
        return Ok(Message::Status(Status {
            board,
            outputs: d[0],
            faults: d[1],
            counter: d[2],
            state,
            rejected: d[4],
            peak: d[5],
            reverse: d[6],
        }));
    }
    if let Some(board) = board_of(id, ID_EDGE) {
        check_len(frame, EDGE_LEN)?;
        check_crc(frame)?;
        if d[1] == 0 {
            return Err(DecodeError::Invalid { id, what: "edge without a changed output".into() });
        }
        let time_us = u32::from_le_bytes([d[2], d[3], d[4], d[5]]);
        return Ok(Message::Edge(Edge { board, outputs: d[0], changed: d[1], time_us, counter: d[6] }));
    }
    if let Some(board) = board_of(id, ID_CLOCK) {
        check_len(frame, CLOCK_LEN)?;
        check_crc(frame)?;
        let received_us = u32::from_le_bytes([d[1], d[2], d[3], d[4]]);
        return Ok(Message::Clock(Clock { board, counter: d[0], received_us }));
    }
    Err(DecodeError::UnknownId(id))
}

/// Worst-case length on the wire of a classic CAN frame with an 11-bit identifier and
/// `data_len` data bytes, in bits, including maximal bit stuffing and the 3-bit
/// interframe space: `47 + 8n + ⌊(34 + 8n − 1) / 4⌋` (Davis et al., "Controller Area
/// Network (CAN) schedulability analysis: refuted, revisited and revised", 2007).
pub fn worst_case_frame_bits(data_len: usize) -> u32 {
    let n = data_len.min(8) as u32;
    47 + 8 * n + (34 + 8 * n - 1) / 4
}

/// Worst-case bus load of the protocol in steady state at `bitrate` [bit/s] with
/// `boards` boards and no output switching: one command frame per `COMMAND_PERIOD`
/// plus one status and one clock frame per board per `STATUS_PERIOD` (the start-up
/// frames are a one-off). Fraction of the bus. [`bus_load_with_edges`] adds switching.
pub fn bus_load(bitrate: f64, boards: usize) -> f64 {
    bus_load_with_edges(bitrate, boards, 0.0)
}

/// Worst-case bus load as [`bus_load`], with each board's outputs switching
/// `edges_per_second` times a second: every switching moment costs an EDGE frame and
/// the on-change STATUS it triggers (an upper bound: the periodic status is counted
/// as well). EDGE frames are event-driven, so their load depends on the valve pattern;
/// a board switches at most once per command (one EDGE covers every output of a
/// command), so the rate is capped at one per `COMMAND_PERIOD` (1 kHz, the absolute
/// worst case). A negative or NaN rate counts as none.
pub fn bus_load_with_edges(bitrate: f64, boards: usize, edges_per_second: f64) -> f64 {
    let per_s = |bits: u32, period: Duration| f64::from(bits) / period.as_secs_f64();
    let max_rate = 1.0 / COMMAND_PERIOD.as_secs_f64();
    let rate = if edges_per_second.is_nan() { 0.0 } else { edges_per_second.clamp(0.0, max_rate) };
    let command = per_s(worst_case_frame_bits(COMMAND_LEN), COMMAND_PERIOD);
    let periodic = per_s(worst_case_frame_bits(STATUS_LEN), STATUS_PERIOD)
        + per_s(worst_case_frame_bits(CLOCK_LEN), STATUS_PERIOD);
    let switching = rate * f64::from(worst_case_frame_bits(EDGE_LEN) + worst_case_frame_bits(STATUS_LEN));
    (command + boards as f64 * (periodic + switching)) / bitrate
}

/// Worst-case bus load of the rejected alternative: one frame per valve per tick
/// (2 data bytes: state + counter), for comparison in PROTOCOL.md.
pub fn bus_load_frame_per_valve(bitrate: f64) -> f64 {
    VALVES as f64 * f64::from(worst_case_frame_bits(2)) / COMMAND_PERIOD.as_secs_f64() / bitrate
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cfg() -> Config {
        Config::from_physical(24.0, 5.0, 9e-3, 9e-3, Duration::from_millis(20), 0xFF).unwrap()
    }

    #[test]
    fn command_layout_by_hand() {
        let mut v = [false; VALVES];
        v[0] = true; // PA
        v[3] = true; // RB
        v[10] = true; // P3
        let c = Command::from_valves(&v, 0x7E);
        assert_eq!(c.valves, 0b100_0000_1001);
        let f = c.encode();
        assert_eq!(f.id(), 0x010);
        assert_eq!(&f.data()[..3], &[0x09, 0x04, 0x7E]);
        assert_eq!(f.data()[3], crate::crc::crc8(&[0x10, 0x00, 0x09, 0x04, 0x7E]));
        assert_eq!(c.board_bits(0), 0x09);
        assert_eq!(c.board_bits(1), 0x04);
        assert_eq!(c.board_bits(2), 0);
        assert_eq!(decode(&f), Ok(Message::Command(c)));
        assert_eq!(c.valves(), v);
    }

    #[test]
    fn config_layout_by_hand() {
        let c = cfg();
        assert_eq!(c, Config { v_peak: 2400, v_hold: 500, t_peak: 90, t_rev: 90, watchdog_ms: 20, boost_mask: 0xFF });
        let f = c.encode(1);
        assert_eq!(f.id(), 0x101);
        assert_eq!(f.data(), &[0x60, 0x09, 0xF4, 0x01, 90, 90, 20, 0xFF]);
        assert_eq!(decode(&f), Ok(Message::Config { board: 1, config: c }));
        assert_eq!(decode(&c.encode_ack(0)), Ok(Message::ConfigAck { board: 0, config: c }));
        assert!((c.v_peak_volts() - 24.0).abs() < 1e-12);
        assert_eq!(c.t_peak(), Duration::from_millis(9));
    }

    #[test]
    fn config_out_of_range_is_an_error() {
        let wd = Duration::from_millis(20);
        let e = Config::from_physical(24.0, 5.0, 30e-3, 9e-3, wd, 0).unwrap_err();
        assert_eq!(e.name, "t_PEAK");
        assert!(e.to_string().contains("25.5 ms"), "{e}");
        assert!(Config::from_physical(f64::NAN, 5.0, 9e-3, 9e-3, wd, 0).is_err());
        assert!(Config::from_physical(-1.0, 5.0, 9e-3, 9e-3, wd, 0).is_err());
        assert!(Config::from_physical(24.0, 5.0, 9e-3, 9e-3, Duration::ZERO, 0).is_err());
        assert!(Config::from_physical(24.0, 5.0, 9e-3, 9e-3, Duration::from_millis(300), 0).is_err());
    }

    #[test]
    fn corrupted_frames_are_rejected() {
        let f = Command { valves: 0x155, counter: 9 }.encode();
        // Any single flipped bit in any byte fails the CRC.
        for byte in 0..COMMAND_LEN {
            for bit in 0..8 {
                let mut d = f.data().to_vec();
                d[byte] ^= 1 << bit;
                let g = Frame::new(f.id(), &d).unwrap();
                assert!(decode(&g).is_err(), "byte {byte} bit {bit}");
            }
        }
        // The right bytes under another identifier fail too.
        let g = Frame::new(ID_CONTROL, f.data()).unwrap();
        assert!(decode(&g).is_err());
        // Wrong length.
        let g = Frame::new(ID_COMMAND, &f.data()[..3]).unwrap();
        assert_eq!(decode(&g), Err(DecodeError::Length { id: ID_COMMAND, expected: 4, got: 3 }));
        // Reserved valve bits with a correct CRC.
        let mut d = [0xFF, 0xFF, 1, 0];
        d[3] = frame_crc(ID_COMMAND, &d[..3]);
        assert!(matches!(decode(&Frame::new(ID_COMMAND, &d).unwrap()), Err(DecodeError::Invalid { .. })));
        // Unknown identifier, board beyond the plan.
        assert_eq!(decode(&Frame::new(0x7FF, &[]).unwrap()), Err(DecodeError::UnknownId(0x7FF)));
        assert_eq!(decode(&Frame::new(ID_STATUS + 16, &[0; 8]).unwrap()), Err(DecodeError::UnknownId(0x210)));
        // Control frame without the key.
        let mut d = [ControlOp::Arm as u8, 0x00, 0];
        d[2] = frame_crc(ID_CONTROL, &d[..2]);
        assert!(decode(&Frame::new(ID_CONTROL, &d).unwrap()).is_err());
    }

    #[test]
    fn edge_layout_by_hand() {
        let e = Edge { board: 1, outputs: 0b0000_0101, changed: 0b0000_0100, time_us: 0x1234_5678, counter: 0x7E };
        let f = e.encode();
        assert_eq!(f.id(), 0x281);
        assert_eq!(f.data().len(), 8);
        assert_eq!(&f.data()[..7], &[0x05, 0x04, 0x78, 0x56, 0x34, 0x12, 0x7E]);
        assert_eq!(f.data()[7], crate::crc::crc8(&[0x81, 0x02, 0x05, 0x04, 0x78, 0x56, 0x34, 0x12, 0x7E]));
        assert_eq!(decode(&f), Ok(Message::Edge(e)));
    }

    #[test]
    fn clock_layout_by_hand() {
        let c = Clock { board: 0, counter: 9, received_us: 0xDEAD_BEEF };
        let f = c.encode();
        assert_eq!(f.id(), 0x300);
        assert_eq!(f.data().len(), 6);
        assert_eq!(&f.data()[..5], &[0x09, 0xEF, 0xBE, 0xAD, 0xDE]);
        assert_eq!(f.data()[5], crate::crc::crc8(&[0x00, 0x03, 0x09, 0xEF, 0xBE, 0xAD, 0xDE]));
        assert_eq!(decode(&f), Ok(Message::Clock(c)));
    }

    #[test]
    fn corrupted_edge_and_clock_frames_are_rejected() {
        let frames = [
            Edge { board: 0, outputs: 0x01, changed: 0x01, time_us: 4_000_000_000, counter: 3 }.encode(),
            Clock { board: 1, counter: 3, received_us: 4_000_000_000 }.encode(),
        ];
        for f in frames {
            for byte in 0..f.data().len() {
                for bit in 0..8 {
                    let mut d = f.data().to_vec();
                    d[byte] ^= 1 << bit;
                    assert!(
                        decode(&Frame::new(f.id(), &d).unwrap()).is_err(),
                        "0x{:03X} byte {byte} bit {bit}",
                        f.id()
                    );
                }
            }
            // Truncated, and the same bytes under the other frame's identifier.
            let short = Frame::new(f.id(), &f.data()[..f.data().len() - 1]).unwrap();
            assert!(matches!(decode(&short), Err(DecodeError::Length { .. })));
            let other = if f.id() == ID_EDGE { ID_CLOCK + 1 } else { ID_EDGE };
            assert!(decode(&Frame::new(other, f.data()).unwrap()).is_err());
        }
        assert_eq!(
            decode(&Frame::new(ID_CLOCK, &[0; 5]).unwrap()),
            Err(DecodeError::Length { id: ID_CLOCK, expected: 6, got: 5 })
        );
        // An edge that changed nothing, with a correct CRC.
        let mut d = [0x01, 0x00, 1, 2, 3, 4, 5, 0];
        d[7] = frame_crc(ID_EDGE, &d[..7]);
        assert!(matches!(decode(&Frame::new(ID_EDGE, &d).unwrap()), Err(DecodeError::Invalid { .. })));
        // Boards beyond the plan.
        assert_eq!(decode(&Frame::new(ID_EDGE + 16, &[0; 8]).unwrap()), Err(DecodeError::UnknownId(0x290)));
        assert_eq!(decode(&Frame::new(ID_CLOCK + 16, &[0; 6]).unwrap()), Err(DecodeError::UnknownId(0x310)));
    }

    #[test]
    fn counter_must_advance() {
        assert!(counter_advances(0, 1));
        assert!(counter_advances(255, 0), "wraps");
        assert!(counter_advances(10, 25));
        assert!(!counter_advances(10, 10), "stale frame");
        assert!(!counter_advances(10, 9), "going back");
        assert!(!counter_advances(10, 26), "jump of 16");
    }

    #[test]
    fn frame_bits_and_bus_load_by_hand() {
        assert_eq!(worst_case_frame_bits(0), 55);
        assert_eq!(worst_case_frame_bits(4), 95);
        assert_eq!(worst_case_frame_bits(6), 115);
        assert_eq!(worst_case_frame_bits(8), 135);
        assert_eq!(worst_case_frame_bits(EDGE_LEN), 135);
        assert_eq!(worst_case_frame_bits(CLOCK_LEN), 115);
        // 95 bit/ms + 2 × (135 + 115) bit / 10 ms = 95 + 50 = 145 kbit/s.
        assert!((bus_load(1e6, 2) - 0.145).abs() < 1e-12);
        assert!((bus_load(500e3, 2) - 0.290).abs() < 1e-12);
        assert_eq!(bus_load_with_edges(1e6, 2, 0.0), bus_load(1e6, 2));
        // 100 switching moments per second per board: + 2 × 100 × (135 + 135) bit/s
        // = 54 kbit/s → 199 kbit/s.
        assert!((bus_load_with_edges(1e6, 2, 100.0) - 0.199).abs() < 1e-12);
        // The absolute worst case, a switch on every command: + 2 × 1000 × 270 bit/s
        // = 540 kbit/s → 685 kbit/s: fits 1 Mbit/s, not 500 kbit/s.
        assert!((bus_load_with_edges(1e6, 2, 1000.0) - 0.685).abs() < 1e-12);
        assert!((bus_load_with_edges(500e3, 2, 1000.0) - 1.37).abs() < 1e-12);
        // The rate is capped at one per command; nonsense counts as none.
        assert_eq!(bus_load_with_edges(1e6, 2, 1e9), bus_load_with_edges(1e6, 2, 1000.0));
        assert_eq!(bus_load_with_edges(1e6, 2, f64::NAN), bus_load(1e6, 2));
        assert_eq!(bus_load_with_edges(1e6, 2, -5.0), bus_load(1e6, 2));
        // One frame per valve: 11 × 75 bit per ms = 825 kbit/s.
        assert_eq!(worst_case_frame_bits(2), 75);
        assert!((bus_load_frame_per_valve(500e3) - 1.65).abs() < 1e-12);
        assert_eq!(BOARDS, 2);
        assert_eq!(outputs_of(0), 8);
        assert_eq!(outputs_of(1), 3);
        assert_eq!(outputs_of(2), 0);
    }

    proptest! {
        #[test]
        fn command_round_trip(valves in 0u16..=VALVE_MASK, counter: u8) {
            let c = Command { valves, counter };
            prop_assert_eq!(decode(&c.encode()), Ok(Message::Command(c)));
            prop_assert_eq!(Command::from_valves(&c.valves(), counter), c);
        }

        #[test]
        fn config_round_trip(v_peak: u16, v_hold: u16, t_peak: u8, t_rev: u8, watchdog_ms: u8, boost_mask: u8, board in 0u8..16) {
            let config = Config { v_peak, v_hold, t_peak, t_rev, watchdog_ms, boost_mask };
            prop_assert_eq!(decode(&config.encode(board)), Ok(Message::Config { board, config }));
            prop_assert_eq!(decode(&config.encode_ack(board)), Ok(Message::ConfigAck { board, config }));
        }

        #[test]
        fn status_round_trip(outputs: u8, faults: u8, counter: u8, s in 0u8..4, rejected: u8, peak: u8, reverse: u8, board in 0u8..16) {
            let state = BoardState::from_u8(s).unwrap();
            let st = Status { board, outputs, faults, counter, state, rejected, peak, reverse };
            prop_assert_eq!(decode(&st.encode()), Ok(Message::Status(st)));
        }

        #[test]
        fn edge_round_trip(outputs: u8, changed in 1u8..=255, time_us: u32, counter: u8, board in 0u8..16) {
            let e = Edge { board, outputs, changed, time_us, counter };
            prop_assert_eq!(decode(&e.encode()), Ok(Message::Edge(e)));
        }

        #[test]
        fn clock_round_trip(counter: u8, received_us: u32, board in 0u8..16) {
            let c = Clock { board, counter, received_us };
            prop_assert_eq!(decode(&c.encode()), Ok(Message::Clock(c)));
        }

        #[test]
        fn corrupted_edge_and_clock_rejected(time_us: u32, counter: u8, byte in 0usize..8, bit in 0u8..8) {
            let f = Edge { board: 1, outputs: 0x02, changed: 0x03, time_us, counter }.encode();
            let mut d = f.data().to_vec();
            d[byte] ^= 1 << bit;
            prop_assert!(decode(&Frame::new(f.id(), &d).unwrap()).is_err());
            let f = Clock { board: 1, counter, received_us: time_us }.encode();
            let mut d = f.data().to_vec();
            d[byte % CLOCK_LEN] ^= 1 << bit;
            prop_assert!(decode(&Frame::new(f.id(), &d).unwrap()).is_err());
        }

        #[test]
        fn control_round_trip(op in 1u8..4, board in 0u8..16) {
            let op = ControlOp::from_u8(op).unwrap();
            prop_assert_eq!(decode(&encode_control(board, op)), Ok(Message::Control { board, op }));
        }

        #[test]
        fn corrupted_status_rejected(outputs: u8, counter: u8, byte in 0usize..8, bit in 0u8..8) {
            let st = Status { board: 1, outputs, faults: 0, counter, state: BoardState::Armed, rejected: 0, peak: 0, reverse: 0 };
            let f = st.encode();
            let mut d = f.data().to_vec();
            d[byte] ^= 1 << bit;
            prop_assert!(decode(&Frame::new(f.id(), &d).unwrap()).is_err());
        }

        #[test]
        fn decode_never_panics(id in 0u16..0x800, data in proptest::collection::vec(any::<u8>(), 0..=8)) {
            let _ = decode(&Frame::new(id, &data).unwrap());
        }
    }
}
