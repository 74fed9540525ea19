//! Experiment programs: what the loop does each tick once the scan is calibrated and
//! the safety checks passed. One program per experiment kind (DESIGN.md,
//! `experiments/*.toml`): the closed-loop position experiment runs the model's
//! controller; the open-loop velocity test and the four identification sequences
//! step through their windows and mark each with `phase_start`/`phase_end`
//! (FORMAT.md). The identification sequences start with a tare phase ([`tare`]):
//! the bench at rest, the channels at a known value listed in its `data`. The loop
//! enforces safety whatever a program asks for.

use crate::backend::{Apparatus, Configuration};
use model::Channel;
use recording::{self as rec, EventKind};

mod flow;
mod friction;
mod leakage;
mod position;
pub mod tare;
pub mod timeline;
mod timing;
mod velocity;

pub use flow::flow_coefficient;
pub use friction::{FrictionMapProgram, FrictionSequence};
pub use leakage::pump_leakage;
pub use position::PositionProgram;
pub use tare::{TarePhase, TareState, Tared};
pub use timeline::{Step, Timeline, TimelineProgram};
pub use timing::valve_timing;
pub use velocity::VelocityOpenLoopProgram;

/// What a program asks for this tick. The loop resets `configure` and `events` before
/// every tick; the other fields keep their last value.
#[derive(Debug, Clone, Default)]
pub struct Output {
    /// Valve commands (`deha.Command` order, `true` = energised).
    pub commands: [bool; 11],
    /// Apparatus settings (load, source pressures, bench flow, relief setting).
    pub apparatus: Apparatus,
    /// The experiment's inputs as recorded (`seq`/`t` are filled by the loop).
    pub setpoint: rec::Setpoint,
    /// Controller state, when a controller runs.
    pub controller: Option<rec::Controller>,
    /// Re-plumb the bench before this tick's command (next valve or pump under test).
    pub configure: Option<Configuration>,
    /// Events of this tick (phase markers, notes).
    pub events: Vec<rec::Event>,
    /// The sequence is complete: the loop ends the run after this tick.
    pub done: bool,
    /// Time this tick spent in the controller ([`Output::time_controller`]), which the
    /// loop reports as its own stage; reset by the loop every tick.
    pub controller_time: std::time::Duration,
}

impl Output {
    /// Runs the controller step `f`, adding its time to [`Output::controller_time`].
    pub fn time_controller<T>(&mut self, f: impl FnOnce() -> T) -> T {
        let start = std::time::Instant::now();
        let r = f();
        self.controller_time += start.elapsed();
        r
    }
}

/// One experiment as the loop drives it.
pub trait Program: Send {
    /// The bench configuration the run starts in.
    fn configuration(&self) -> Configuration;
    /// Rod position at the start [m] (where the bench has a rod).
    fn initial_position(&self) -> f64 {
        0.1
    }
    /// Channels the program reads; [`Program::bind`] resolves them.
    fn required_channels(&self) -> &'static [Channel];
    /// Resolve channel indices in the run's channel list.
    fn bind(&mut self, channels: &[String]) -> Result<(), String>;
    /// Expected duration [s] (progress display); the run ends when the program says
    /// `done` or at [`Program::max_duration`].
    fn planned_duration(&self) -> f64;
    /// Hard end of the run [s].
    fn max_duration(&self) -> f64 {
        self.planned_duration()
    }
    /// One tick at sample time `t` with this sample's SI values (NaN = faulty channel).
    fn tick(&mut self, t: f64, values: &[f64], out: &mut Output);
    /// Final position error x_ref − x [m], for closed-loop programs.
    fn final_error(&self) -> Option<f64> {
        None
    }
}

/// Index of `name` in `channels`, or an error naming it.
pub(crate) fn channel(channels: &[String], channel: Channel) -> Result<usize, String> {
    let name = channel.name();
    channels.iter().position(|c| c == name).ok_or_else(|| format!("no sensor channel {name:?} in this run"))
}

/// A channel a program reads every tick, its last finite value held over a missing
/// sample (a sensor fault trips the bench anyway; the program must not see NaN).
#[derive(Debug, Clone, Copy)]
pub(crate) struct HeldChannel {
    index: usize,
    last: f64,
}

impl HeldChannel {
    /// Not yet bound: reads NaN until [`HeldChannel::bind`].
    pub(crate) const UNBOUND: HeldChannel = HeldChannel { index: 0, last: f64::NAN };

    /// Binds to channel `name` of the scan.
    pub(crate) fn bind(&mut self, channels: &[String], channel: Channel) -> Result<(), String> {
        self.index = self::channel(channels, channel)?;
        Ok(())
    }

    /// This tick's value (the last finite one).
    pub(crate) fn read(&mut self, values: &[f64]) -> f64 {
        let v = values[self.index];
        if v.is_finite() {
            self.last = v;
        }
        self.last
    }
}

/// A `phase_start` event with its `data`.
pub(crate) fn phase_start(t: f64, name: &str, data: serde_json::Map<String, serde_json::Value>) -> rec::Event {
    let mut e = rec::Event::new(t, EventKind::PhaseStart, name);
    e.data = data;
    e
}

/// The `phase_end` closing a window of the same name and data.
pub(crate) fn phase_end(t: f64, name: &str, data: serde_json::Map<String, serde_json::Value>) -> rec::Event {
    let mut e = rec::Event::new(t, EventKind::PhaseEnd, name);
    e.data = data;
    e
}

/// Builds an event `data` object.
#[macro_export]
#[doc(hidden)]
macro_rules! data {
    ($($k:literal : $v:expr),* $(,)?) => {{
        let mut m = serde_json::Map::new();
        $( m.insert($k.to_string(), serde_json::Value::from($v)); )*
        m
    }};
}

/// A timed list of steps: which one is active at `t` and when each began.
#[derive(Debug, Clone, Default)]
pub(crate) struct Clock {
    /// Start time of the current step [s].
    pub since: f64,
}

impl Clock {
    /// Time in the current step.
    pub fn elapsed(&self, t: f64) -> f64 {
        t - self.since
    }
    /// Start a new step now.
    pub fn restart(&mut self, t: f64) {
        self.since = t;
    }
}

#[cfg(test)]
mod tests;
