//! The backend interface: what the daemon needs from a bench, real or simulated.
//!
//! Per tick (1 ms) the loop reads one [`Scan`] — the raw electrical value of every
//! channel, in [`Capabilities::channels`] order, with its sample index — and writes
//! one valve command (the eleven valves in `deha.Command` order, `true` = energised).
//! Raw values are **mA** for 4–20 mA transmitters and **V** for 0–10 V ones;
//! [`calibration`] turns them into SI values, or into a fault (wire break).
//!
//! Tick order: `read_scan` returns sample `k` (time `k`·1 ms; the first call returns
//! sample 0); a command written after it acts from the time it was sent (`t_sent`,
//! which `write_command` returns: `k`·1 ms plus the tick's lateness and work), so it
//! shapes sample `k + 1` — or a later one, when the tick was late. Nothing above this interface knows whether the bench is real: a
//! simulated backend applies its fault injections internally and shows only raw values.

pub mod analog;
pub mod calibration;
pub mod can;
#[cfg(feature = "comedi")]
pub mod comedi;
pub mod hardware;
pub mod sim;

use model::Channel;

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
    /// The backend's clock ran ahead of the loop: this scan waited for it (a
    /// hardware backlog). The loop counts it as an overrun, as a late tick at
    /// `--speed realtime`.
    pub late: bool,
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
    /// Drive the valves (`deha.Command` order, `true` = energised). `at` is the loop's
    /// reading of the time base as it hands the command over [s] (since the start at
    /// `--speed realtime`, the tick's own time at `--speed max`). Returns `t_sent`:
    /// when the command actually left for the valves, on the scans' time base. A
    /// backend with a clock of its own measures it (the hardware: the CAN frame's send
    /// time on the scan clock); the virtual rig applies the command to the plant then,
    /// so a late tick acts late, as on the bench.
    fn write_command(&mut self, cmd: &[bool; 11], at: f64) -> Result<f64, BackendError>;
    /// The next valve edge a booster board reported (when the output really changed,
    /// on the scans' time base), if any; the loop records them as they come.
    fn next_edge(&mut self) -> Option<recording::ValveEdge> {
        None
    }
    /// Release the edges held back until the board clock's fit covered them (the run
    /// ends); [`Backend::next_edge`] then returns them.
    fn flush_edges(&mut self) {}
    /// Valve edges lost so far (a full edge queue, or a board clock without any fit):
    /// counted into `/bench/health`'s `dropped`, which must stay 0.
    fn edges_dropped(&self) -> u64 {
        0
    }
    /// Current health.
    fn health(&self) -> Health;
}

/// How the bench is plumbed for a run (MODEL.md §7: each identification experiment is
/// a separate bench configuration). The channels of a run follow from its
/// [`Configuration::family`]; a run may re-plumb within the family (the next valve
/// under test, the next pump).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Configuration {
    /// The DEHA: digital pump, LCU, four-chamber cylinder, load cylinder.
    Deha,
    /// Friction map: A and C fed from one pressure source, B and D from another,
    /// through supply restrictions of flow coefficient `supply_k` [m³/(s·Pa^0.5)].
    FrictionMap {
        /// Supply restriction [m³/(s·Pa^0.5)].
        supply_k: f64,
    },
    /// Valve flow coefficient: a set flow through the open valve under test.
    FlowCoefficient {
        /// The valve under test.
        valve: model::Valve,
        /// Flow enters at port 1 (`"12"`), else at port 2 (`"21"`).
        from_port_1: bool,
    },
    /// Valve response times: a constant flow through the valve under test, bypass
    /// relief while it is closed.
    ValveTiming {
        /// The valve under test.
        valve: model::Valve,
        /// Bench flow [m³/s].
        flow: f64,
        /// Bypass relief setting [Pa].
        bypass_pressure: f64,
    },
    /// Pump leakage: one pump alone against an adjustable pressure-relief valve.
    PumpLeakage {
        /// The pump (0-based).
        pump: usize,
    },
}

/// Channel families: which instruments a configuration has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// The DEHA bench.
    Deha,
    /// Friction map.
    Friction,
    /// Flow coefficient.
    Flow,
    /// Valve timing.
    Timing,
    /// Pump leakage.
    Leakage,
}

impl Family {
    /// The reserved channels this bench has sensors for (a rig may fit fewer).
    pub fn channels(self) -> &'static [Channel] {
        use Channel::*;
        match self {
            Family::Deha => &[
                ChamberA,
                ChamberB,
                ChamberC,
                ChamberD,
                PumpOutlet1,
                PumpOutlet2,
                PumpOutlet3,
                PumpLine,
                Tank,
                Position,
                LoadForce,
                PumpSpeed,
            ],
            Family::Friction => &[ChamberA, ChamberB, ChamberC, ChamberD, Position],
            Family::Flow => &[ValvePort1, ValvePort2, FlowMeter],
            Family::Timing => &[ValvePort1],
            Family::Leakage => &[PumpOutlet1, PumpOutlet2, PumpOutlet3, FlowMeter, Tank, PumpSpeed],
        }
    }
}

impl Configuration {
    /// The channel family.
    pub fn family(&self) -> Family {
        match self {
            Configuration::Deha => Family::Deha,
            Configuration::FrictionMap { .. } => Family::Friction,
            Configuration::FlowCoefficient { .. } => Family::Flow,
            Configuration::ValveTiming { .. } => Family::Timing,
            Configuration::PumpLeakage { .. } => Family::Leakage,
        }
    }
}

/// What the bench's apparatus is set to this tick (load cylinder, external power
/// unit, throttle, pressure-setting valve): the inputs of an experiment that are not
/// valve commands. Fields that do not apply to the configuration are ignored.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Apparatus {
    /// External load [N] (positive opposes forward motion).
    pub load: f64,
    /// Friction map: pressure on A and C [Pa].
    pub p_ac: f64,
    /// Friction map: pressure on B and D [Pa].
    pub p_bd: f64,
    /// Flow-coefficient bench: the set flow [m³/s].
    pub flow: f64,
    /// Pump-leakage bench: the relief valve's setting [Pa].
    pub p_set: f64,
}

/// A backend the runner can also set the apparatus of (the virtual rig applies it to
/// the model; on the real bench these are the technician's or analog outputs).
pub trait Plant: Backend {
    /// Plumb the bench as `c` from now on.
    fn configure(&mut self, c: Configuration) -> Result<(), BackendError> {
        match c {
            Configuration::Deha => Ok(()),
            other => {
                Err(BackendError::Failed(format!("this backend cannot switch to the bench configuration {other:?}")))
            }
        }
    }
    /// The apparatus settings of this tick.
    fn set_apparatus(&mut self, _a: &Apparatus) {}
}

/// The real bench: the DEHA configuration only (re-plumbing for an identification
/// bench is the technician's job), apparatus driven by the technician.
impl<A: hardware::AnalogInput, B: booster::CanBus> Plant for hardware::HardwareBackend<A, B> {}
