//! The backend interface: what the daemon needs from a bench, real or simulated.
//!
//! Per tick (1 ms) the loop reads one [`Scan`] — the raw electrical value of every
//! channel, in [`Capabilities::channels`] order, with its sample index — and writes
//! one valve command (the eleven valves in `deha.Command` order, `true` = energised).
//! Raw values are **mA** for 4–20 mA transmitters and **V** for 0–10 V ones;
//! [`calibration`] turns them into SI values, or into a fault (wire break).
//!
//! Tick order: `read_scan` returns sample `k` (time `k`·1 ms; the first call returns
//! sample 0); a command written after it acts from that time on, so it shapes sample
//! `k + 1`. Nothing above this interface knows whether the bench is real: a
//! simulated backend applies its fault injections internally and shows only raw values.

pub mod calibration;
pub mod sim;

/// What a backend offers.
#[derive(Debug, Clone, PartialEq)]
pub struct Capabilities {
    /// Channel names (FORMAT.md's reserved sensor names), in scan order.
    pub channels: Vec<String>,
    /// Which of the eleven valves (`deha.Command` order, [`model::rig::Valve::ALL`])
    /// the backend can drive.
    pub valves: [bool; 11],
    /// Sample period [s] (one scan per tick).
    pub period: f64,
}

impl Capabilities {
    /// Position of a channel in the scan.
    pub fn channel(&self, name: &str) -> Option<usize> {
        self.channels.iter().position(|c| c == name)
    }
}

/// One acquisition: the raw electrical values of all channels at one sample.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scan {
    /// Sample index, 0 for the first scan; the time base is `index × period`.
    pub index: u64,
    /// Raw values in channel order (mA for current loops, V for voltage outputs).
    pub raw: Vec<f64>,
}

/// State of a backend as it reports it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Health {
    /// Running normally.
    Ok,
    /// Running, but something needs attention (e.g. an overrun).
    Degraded(String),
    /// Not able to deliver scans any more.
    Failed(String),
}

/// Why a backend call failed.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// The backend cannot provide a channel the rig lists.
    #[error("channel {channel:?} is not supported by the {backend} backend")]
    UnsupportedChannel {
        /// Backend name.
        backend: &'static str,
        /// The channel.
        channel: String,
    },
    /// A simulated sensor is not usable (e.g. no output signal in the truth rig).
    #[error("sensor {channel:?}: {reason}")]
    BadSensor {
        /// The channel.
        channel: String,
        /// What is wrong.
        reason: String,
    },
    /// The simulation of the virtual rig failed (solver error).
    #[error("simulation failed at t = {t} s: {message}")]
    Simulation {
        /// Simulated time [s].
        t: f64,
        /// The solver's message.
        message: String,
    },
    /// The backend has failed before and delivers no more scans.
    #[error("backend failed: {0}")]
    Failed(String),
}

/// A bench seen from the daemon: one scan in, one valve command out, per tick.
pub trait Backend {
    /// Channels (in scan order), drivable valves and sample period.
    fn capabilities(&self) -> &Capabilities;
    /// Acquire the next scan into `scan` (reusing its buffer): `scan.index` is set
    /// and `scan.raw` resized to the channel count.
    fn read_scan(&mut self, scan: &mut Scan) -> Result<(), BackendError>;
    /// Drive the valves (`deha.Command` order, `true` = energised) from now on.
    fn write_command(&mut self, cmd: &[bool; 11]) -> Result<(), BackendError>;
    /// Current health.
    fn health(&self) -> Health;
}
