//! The loop of one run: per 1 ms tick
//!
//! 1. [`Backend::read_scan`] (raw electrical values),
//! 2. calibration to SI ([`ScanCalibration`]),
//! 3. safety ([`Safety`]): a calibration fault (wire break below 3.6 mA, above 21 mA,
//!    not finite), a pressure channel above the limit, the rod outside the soft
//!    limits, a stop/abort request or signal ([`RunControl`]), or too many
//!    consecutive overruns, or a recording that can no longer be written (`disk_full`,
//!    `recording_failed`: the run ends in that tick) trips the bench: every valve is de-energised (LCU valves
//!    closed = cylinder locked, pump valves open = pumps to tank), a `trip` event names
//!    the cause, and the run ends after at most [`AFTER_TRIP`] in mode `"safe"`,
//! 4. the experiment [`Program`] (controller or sequence) decides commands, apparatus
//!    settings and phase events; its controller step is timed as a stage of its own,
//! 5. the interlock: commands that would open V_Pj and V_Rj of one chamber together
//!    trip the bench instead of reaching the valves,
//! 6. [`Backend::write_command`], which says when the command really left (`t_sent`),
//! 7. `Sensors`, `Command` (with `t_sent`), `Controller`, `Setpoint` to the recording
//!    writer, then the valve edges the boards reported (`Health` once per second with
//!    the loop timing and the cost of each stage ([`crate::tick_cost`]); events
//!    `run_start`, `run_end`, `phase_*`, `trip`).
//!
//! Nothing is allocated or freed per tick except events (`daq/tests/no_alloc.rs`): the
//! buffers are sized before the loop, the messages go through the writer's wait-free
//! ring, the health to watchers through [`LatestHealth`]; the only system calls are the
//! backend's own I/O and the pacing sleep.
//! [`Speed::Realtime`] paces against absolute deadlines (start + k·period,
//! [`Pacer`]) and counts overruns; a late tick is late, never skipped (the time base
//! is the tick count). A
//! scan the backend marks late (`Scan::late`: the hardware scan clock ran ahead of the
//! loop) is an overrun at any speed.
//! [`Speed::Max`] runs as fast as the backend allows (it waits for the logger
//! instead of dropping samples).

use crate::backend::calibration::{Fault as CalFault, ScanCalibration};
use crate::backend::{BackendError, Plant, Scan};
use crate::program::{Output, Program};
use crate::realtime::Pacer;
use crate::tick_cost::{nanos, CostMeter, Series, SERIES};
use model::rig::{Chamber, Valve};
use recording::{self as rec, EventKind, Mode, RecordingWriter};
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::time::{Duration, Instant};

/// How fast the loop runs (`--speed`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Speed {
    /// Paced at the backend's period, wall clock.
    Realtime,
    /// As fast as possible.
    Max,
}

impl Speed {
    /// `"realtime"` / `"max"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Speed::Realtime => "realtime",
            Speed::Max => "max",
        }
    }
}

/// Limits the loop enforces whatever the program asks (from the rig's `[safety]`;
/// the pressure limits are per channel, in [`Channels`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Safety {
    /// Soft position limits (x_min, x_max) [m].
    pub soft_limits: (f64, f64),
    /// Consecutive overruns (late ticks at realtime, late scans on any backend) that
    /// trip the bench.
    pub overrun_limit: u32,
}

impl Safety {
    /// The rig file's limits.
    pub fn from_rig(s: &config::rigfile::SafetyLimits) -> Safety {
        Safety { soft_limits: (s.x_min, s.x_max), overrun_limit: s.overrun_limit }
    }
}

/// Options of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// Pacing.
    pub speed: Speed,
    /// Safety limits.
    pub safety: Safety,
}

/// After a trip the run records this long in the safe state, then ends [s].
pub const AFTER_TRIP: f64 = 0.5;

/// What a controlling party (socket client, signal handler) asks of a running loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Request {
    /// Nothing.
    None = 0,
    /// Stop: safe state, close the recording.
    Stop = 1,
    /// Abort: the same, recorded as an abort.
    Abort = 2,
    /// SIGINT/SIGTERM: the same as stop, recorded as the signal.
    Signal = 3,
}

/// Shared between the loop and whoever watches or controls it (lock-free).
#[derive(Debug, Default)]
pub struct RunControl {
    request: AtomicU8,
    /// Ticks done so far.
    pub ticks: AtomicU64,
    /// Ticks planned (progress display).
    pub planned: AtomicU64,
    /// The last second's `/bench/health`, for `daq status`.
    pub health: LatestHealth,
    /// The latest sample in brief (position, reference, chamber mode, highest
    /// pressure, trips), every 10 ticks, for `daq status --follow`.
    pub now: LatestSample,
    /// The run's sensor channels (set when the loop starts; names the pressure
    /// channel of [`Snapshot::p_max_channel`]).
    pub channels: std::sync::OnceLock<Vec<String>>,
    /// The live view's counters when the run streams (`--live`): the loop puts them
    /// in `/bench/health` (`live_clients`, `live_dropped`).
    pub live: std::sync::OnceLock<std::sync::Arc<crate::live::Stats>>,
}

/// Values of [`LatestSample`]: t, x, x_ref, chamber mode, p_max, its channel, trips.
const SAMPLE_VALUES: usize = 7;

/// The latest sample in brief, as `daq status --follow` shows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// Sample time [s].
    pub t: f64,
    /// Rod position [m], if the bench measures it.
    pub x: Option<f64>,
    /// Position reference [m] (closed loop or a position set point).
    pub x_ref: Option<f64>,
    /// The controller's chamber mode (closed loop).
    pub chamber_mode: Option<rec::ChamberMode>,
    /// The highest pressure of the sample [Pa] and its channel (index into
    /// [`RunControl::channels`]).
    pub p_max: Option<(f64, usize)>,
    /// Trips so far.
    pub trips: u64,
}

/// A sequence lock over `N` numbers: the loop, the only writer, makes the version odd
/// while it stores the values and even when done; a reader retries while the version
/// is odd or changed. So the writer never waits and a reader never sees a torn set.
#[derive(Debug)]
struct SeqLock<const N: usize> {
    version: AtomicU64,
    values: [AtomicU64; N],
}

impl<const N: usize> Default for SeqLock<N> {
    fn default() -> SeqLock<N> {
        SeqLock { version: AtomicU64::new(0), values: std::array::from_fn(|_| AtomicU64::new(0)) }
    }
}

impl<const N: usize> SeqLock<N> {
    /// Publish `x` (the single writer; wait-free). Extra items are ignored, missing
    /// ones keep their previous value.
    fn publish(&self, x: impl IntoIterator<Item = f64>) {
        let v = self.version.load(Ordering::Relaxed);
        self.version.store(v + 1, Ordering::Relaxed);
        std::sync::atomic::fence(Ordering::Release);
        for (slot, x) in self.values.iter().zip(x) {
            slot.store(x.to_bits(), Ordering::Relaxed);
        }
        self.version.store(v + 2, Ordering::Release);
    }

    /// The last published values (`None` before the first).
    fn read(&self) -> Option<[f64; N]> {
        loop {
            let v0 = self.version.load(Ordering::Acquire);
            if v0 == 0 {
                return None;
            }
            if v0 % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let x: [f64; N] = std::array::from_fn(|i| f64::from_bits(self.values[i].load(Ordering::Relaxed)));
            std::sync::atomic::fence(Ordering::Acquire);
            if self.version.load(Ordering::Relaxed) == v0 {
                return Some(x);
            }
        }
    }
}

/// The latest [`Snapshot`], handed from the loop to a watcher without a lock
/// ([`SeqLock`], as [`LatestHealth`]).
#[derive(Debug, Default)]
pub struct LatestSample(SeqLock<SAMPLE_VALUES>);

impl LatestSample {
    /// Publish `s` (the loop thread; wait-free).
    pub fn publish(&self, s: &Snapshot) {
        let mode = s
            .chamber_mode
            .and_then(|m| rec::ChamberMode::ALL.iter().position(|&x| x == m))
            .map_or(f64::NAN, |i| i as f64);
        self.0.publish([
            s.t,
            s.x.unwrap_or(f64::NAN),
            s.x_ref.unwrap_or(f64::NAN),
            mode,
            s.p_max.map_or(f64::NAN, |p| p.0),
            s.p_max.map_or(f64::NAN, |p| p.1 as f64),
            s.trips as f64,
        ]);
    }

    /// The latest published snapshot (`None` before the first).
    pub fn read(&self) -> Option<Snapshot> {
        let x = self.0.read()?;
        let finite = |v: f64| v.is_finite().then_some(v);
        Some(Snapshot {
            t: x[0],
            x: finite(x[1]),
            x_ref: finite(x[2]),
            chamber_mode: finite(x[3]).and_then(|i| rec::ChamberMode::ALL.get(i as usize).copied()),
            p_max: finite(x[4]).zip(finite(x[5]).map(|i| i as usize)),
            trips: x[6] as u64,
        })
    }
}

/// Values of the last `/bench/health`: t, period p50/p99/max, overruns, dropped, live
/// clients and drops (NaN: no live view), then the [`recording::COST_FIELDS`].
const HEALTH_VALUES: usize = 8 + rec::TickCost::VALUES;

/// The last second's health, handed from the loop to a watcher without a lock
/// ([`SeqLock`]): the loop never waits and a reader never sees half a second's numbers.
#[derive(Debug, Default)]
pub struct LatestHealth(SeqLock<HEALTH_VALUES>);

impl LatestHealth {
    /// Publish `h` (the loop thread, once per second; wait-free).
    pub fn publish(&self, h: &rec::Health) {
        let live = |v: Option<u64>| v.map_or(f64::NAN, |n| n as f64);
        let head = [
            h.t,
            h.period_p50_us,
            h.period_p99_us,
            h.period_max_us,
            h.overruns as f64,
            h.dropped as f64,
            live(h.live_clients),
            live(h.live_dropped),
        ];
        self.0.publish(head.into_iter().chain(h.cost.unwrap_or_default().values()));
    }

    /// The last published health (`None` before the first second of a run).
    pub fn read(&self) -> Option<rec::Health> {
        let x = self.0.read()?;
        Some(rec::Health {
            t: x[0],
            period_p50_us: x[1],
            period_p99_us: x[2],
            period_max_us: x[3],
            overruns: x[4] as u64,
            dropped: x[5] as u64,
            queue_depth: 0,
            cost: Some(rec::TickCost::from_values(&std::array::from_fn(|k| x[8 + k]))),
            live_clients: x[6].is_finite().then_some(x[6] as u64),
            live_dropped: x[7].is_finite().then_some(x[7] as u64),
        })
    }
}

impl RunControl {
    /// Ask the loop to stop (idempotent; the first request wins).
    pub fn request(&self, r: Request) {
        let _ = self.request.compare_exchange(0, r as u8, Ordering::SeqCst, Ordering::SeqCst);
    }

    /// The pending request.
    pub fn pending(&self) -> Request {
        match self.request.load(Ordering::Relaxed) {
            1 => Request::Stop,
            2 => Request::Abort,
            3 => Request::Signal,
            _ => Request::None,
        }
    }
}

/// The run's channels as the loop needs them.
pub struct Channels {
    /// Raw → SI per backend channel.
    pub calibration: ScanCalibration,
    /// Per backend channel: the trip limit of a pressure channel [Pa], `None` for the
    /// others.
    pub pressure_limits: Vec<Option<f64>>,
    /// The backend channel of the rod position `x`, if the bench has one.
    pub position: Option<usize>,
}

/// A trip of the run.
#[derive(Debug, Clone, PartialEq)]
pub struct Trip {
    /// Sample time [s].
    pub t: f64,
    /// The interlock or limit (`"sensor_fault"`, `"pressure_limit"`, `"soft_limit"`,
    /// `"interlock"`, `"overrun"`, `"stop"`, `"abort"`, `"signal"`, `"backend_failure"`).
    pub name: String,
    /// Human-readable detail.
    pub detail: String,
}

impl Trip {
    /// Whether the trip was asked for (stop, signal) rather than a fault.
    pub fn requested(&self) -> bool {
        self.name == "stop" || self.name == "signal"
    }
}

/// What the loop did.
#[derive(Debug, Clone, PartialEq)]
pub struct RunReport {
    /// Ticks run (samples recorded).
    pub samples: u64,
    /// Trips (at most one: the bench stays safe after the first), or a backend failure.
    pub trips: Vec<Trip>,
    /// Tick period statistics over the run [µs].
    pub period_p50_us: f64,
    /// 99th percentile [µs].
    pub period_p99_us: f64,
    /// Maximum [µs].
    pub period_max_us: f64,
    /// Ticks that finished after their deadline (realtime only).
    pub overruns: u64,
    /// Final position error x_ref − x [m] (closed-loop programs).
    pub final_error: Option<f64>,
    /// Phase windows recorded.
    pub phases: u64,
    /// What the ticks cost over the run, stage by stage (percentiles within 1/64).
    pub cost: rec::TickCost,
}

/// p50/p99/max of `v` [µs] (reordered in place).
fn percentiles(v: &mut [u32]) -> (f64, f64, f64) {
    let [p50, p99, max] = crate::tick_cost::order_statistics(v).map(f64::from);
    (p50, p99, max)
}

/// Pushes a message; at `Speed::Max` waits for room instead of dropping.
fn push(w: &mut RecordingWriter, speed: Speed, m: impl Into<rec::Message>) {
    if speed == Speed::Max {
        w.push_waiting(m);
    } else {
        w.push(m);
    }
}

/// The trip event of this tick's calibrated scan, if any: the first channel with a
/// calibration fault, a pressure above the limit, or the rod outside the soft limits.
pub fn scan_trip(
    t: f64,
    cal: &[Result<f64, CalFault>],
    channels: &[String],
    ch: &Channels,
    safety: &Safety,
) -> Option<rec::Event> {
    for (i, (c, name)) in cal.iter().zip(channels).enumerate() {
        match c {
            Err(f) => {
                return Some(
                    rec::Event::new(t, EventKind::Trip, "sensor_fault")
                        .with("channel", name.as_str())
                        .with("fault", f.to_string()),
                )
            }
            Ok(p) if ch.pressure_limits[i].is_some_and(|l| *p > l) => {
                return Some(
                    rec::Event::new(t, EventKind::Trip, "pressure_limit")
                        .with("channel", name.as_str())
                        .with("value", *p)
                        .with("limit", ch.pressure_limits[i].unwrap_or(f64::INFINITY)),
                )
            }
            Ok(x) if ch.position == Some(i) && (*x < safety.soft_limits.0 || *x > safety.soft_limits.1) => {
                return Some(
                    rec::Event::new(t, EventKind::Trip, "soft_limit")
                        .with("channel", name.as_str())
                        .with("value", *x)
                        .with("min", safety.soft_limits.0)
                        .with("max", safety.soft_limits.1),
                )
            }
            Ok(_) => {}
        }
    }
    None
}

/// The trip event if `commands` would open V_Pj and V_Rj of one chamber together (a
/// short circuit from pump line to tank through the chamber).
pub fn interlock_trip(t: f64, commands: &[bool; 11]) -> Option<rec::Event> {
    for ch in Chamber::ALL {
        let (p, r) = (Valve::supply(ch), Valve::ret(ch));
        if commands[p.index()] && commands[r.index()] {
            return Some(
                rec::Event::new(t, EventKind::Trip, "interlock")
                    .with("chamber", ch.name())
                    .with("valves", format!("{} and {}", p.name(), r.name())),
            );
        }
    }
    None
}

/// The loop's state of one run.
struct Loop<'w> {
    writer: &'w mut RecordingWriter,
    speed: Speed,
    trips: Vec<Trip>,
    mode: Mode,
    /// The run ends at this tick (after a trip).
    end_at: u64,
    period: f64,
}

impl Loop<'_> {
    fn trip(&mut self, k: u64, ev: rec::Event) {
        if self.mode != Mode::Run {
            return;
        }
        let detail = format!("{} {}", ev.name, serde_json::Value::Object(ev.data.clone()));
        self.trips.push(Trip { t: ev.t, name: ev.name.clone(), detail });
        push(self.writer, self.speed, ev);
        self.mode = Mode::Safe;
        self.end_at = self.end_at.min(k + (AFTER_TRIP / self.period).round() as u64);
    }

    fn backend_failure(&mut self, t: f64, e: &BackendError) {
        let message = e.to_string();
        push(
            self.writer,
            self.speed,
            rec::Event::new(t, EventKind::Trip, "backend_failure").with("message", message.clone()),
        );
        self.trips.push(Trip { t, name: "backend_failure".into(), detail: message });
        self.mode = Mode::Safe;
    }
}

/// Runs `program` on `backend`, logging to `writer` (which the caller creates with
/// the backend's channels and finishes afterwards). `notes` (e.g. the real-time
/// privileges granted or refused) are recorded right after `run_start`; `control` may
/// stop the run and shows its progress.
pub fn run<B: Plant + ?Sized>(
    backend: &mut B,
    program: &mut dyn Program,
    ch: &Channels,
    options: &RunOptions,
    writer: &mut RecordingWriter,
    control: &RunControl,
    notes: Vec<rec::Event>,
) -> RunReport {
    let caps = backend.capabilities().clone();
    let period = caps.period;
    let n_ch = caps.channels.len();
    let max_ticks = (program.max_duration() / period).round().max(0.0) as u64;
    let planned = (program.planned_duration() / period).round().max(0.0) as u64;
    control.planned.store(planned.min(max_ticks), Ordering::Relaxed);
    let speed = options.speed;
    let safety = options.safety;

    let mut scan = Scan { index: 0, raw: Vec::with_capacity(n_ch), late: false };
    let mut cal = Vec::with_capacity(n_ch);
    let mut values = vec![f64::NAN; n_ch];
    let mut periods: Vec<u32> = Vec::with_capacity(max_ticks.min(100_000_000) as usize);
    let ticks_per_s = (1.0 / period).round().max(1.0) as u64;
    let mut second: Vec<u32> = Vec::with_capacity(ticks_per_s as usize);
    let mut overruns = 0u64;
    let mut consecutive_overruns = 0u32;
    let mut second_overruns = 0u64;
    let mut samples = 0u64;
    let mut phases = 0u64;
    let mut out = Output { events: Vec::with_capacity(8), ..Default::default() };
    let mut meter = CostMeter::new(ticks_per_s as usize);
    let mut lp = Loop { writer, speed, trips: Vec::new(), mode: Mode::Run, end_at: max_ticks, period };
    let _ = control.channels.set(caps.channels.clone());
    // The live view's drops count from this run's start.
    let live = control.live.get().map(|s| (std::sync::Arc::clone(s), s.dropped()));
    let pressures: Vec<usize> = (0..n_ch).filter(|&i| ch.pressure_limits.get(i).is_some_and(Option::is_some)).collect();

    push(
        lp.writer,
        speed,
        rec::Event::new(0.0, EventKind::RunStart, "run_start")
            .with("planned_ticks", planned)
            .with("period", period)
            .with("speed", speed.as_str()),
    );
    for n in notes {
        push(lp.writer, speed, n);
    }

    let pacer = Pacer::start();
    let start = pacer.origin();
    let mut prev_tick: Option<Instant> = None;
    let mut t = 0.0;
    let mut k = 0u64;
    while k < lp.end_at {
        t = k as f64 * period;
        if speed == Speed::Realtime {
            pacer.wait_until(t);
        }
        // Stage boundaries: each `lap` closes the stage since the previous one.
        let tick = Instant::now();
        let mut lap = tick;
        let mut cost = [0u32; SERIES];
        let mut close = |cost: &mut [u32; SERIES], s: Series| {
            let now = Instant::now();
            cost[s as usize] = nanos(now - lap);
            lap = now;
        };
        if speed == Speed::Realtime {
            cost[Series::WakeLate as usize] = nanos(tick.saturating_duration_since(start + Duration::from_secs_f64(t)));
        }
        if let Some(p) = prev_tick {
            let us = (tick - p).as_micros().min(u32::MAX as u128) as u32;
            periods.push(us);
            second.push(us);
        }
        prev_tick = Some(tick);

        // 1. Acquire.
        if let Err(e) = backend.read_scan(&mut scan) {
            lp.backend_failure(t, &e);
            break;
        }
        close(&mut cost, Series::Read);
        // 2. Calibrate.
        ch.calibration.apply(&scan.raw, &mut cal);
        for (v, c) in values.iter_mut().zip(&cal) {
            *v = *c.as_ref().unwrap_or(&f64::NAN);
        }
        close(&mut cost, Series::Calibrate);
        // 3. Safety on the scan, the recording and the requests.
        let writer_failed = lp.writer.failed();
        if lp.mode == Mode::Run {
            if let Some(ev) = scan_trip(t, &cal, &caps.channels, ch, &safety) {
                lp.trip(k, ev);
            }
            match control.pending() {
                Request::None => {}
                r => {
                    let name = match r {
                        Request::Stop => "stop",
                        Request::Abort => "abort",
                        _ => "signal",
                    };
                    lp.trip(k, rec::Event::new(t, EventKind::Trip, name));
                    lp.end_at = k + 1;
                }
            }
            if writer_failed {
                let name = if lp.writer.storage_full() { "disk_full" } else { "recording_failed" };
                let file = lp.writer.path().display().to_string();
                lp.trip(k, rec::Event::new(t, EventKind::Trip, name).with("file", file));
            }
            if consecutive_overruns > safety.overrun_limit {
                lp.trip(
                    k,
                    rec::Event::new(t, EventKind::Trip, "overrun")
                        .with("consecutive", consecutive_overruns as u64)
                        .with("limit", safety.overrun_limit as u64),
                );
            }
        }
        if writer_failed {
            // Nothing of the rest of the run can be kept: end it in this tick, which
            // still commands the safe state (the trip above, or an earlier one).
            lp.end_at = lp.end_at.min(k + 1);
        }
        close(&mut cost, Series::Safety);
        // 4. Program (its controller timed apart).
        out.events.clear();
        out.configure = None;
        out.controller_time = Duration::ZERO;
        program.tick(t, &values, &mut out);
        if lp.mode == Mode::Run {
            if let Some(c) = out.configure {
                if let Err(e) = backend.configure(c) {
                    lp.backend_failure(t, &e);
                    break;
                }
            }
            backend.set_apparatus(&out.apparatus);
        }
        close(&mut cost, Series::Program);
        let controller = nanos(out.controller_time);
        cost[Series::Program as usize] = cost[Series::Program as usize].saturating_sub(controller);
        cost[Series::Controller as usize] = controller;
        // 5. Interlock.
        if lp.mode == Mode::Run {
            if let Some(ev) = interlock_trip(t, &out.commands) {
                lp.trip(k, ev);
            }
        }
        let commands = if lp.mode == Mode::Run { out.commands } else { [false; 11] };
        // 6. Actuate: the backend says when the command really left.
        let at = if speed == Speed::Realtime { pacer.elapsed() } else { t };
        let t_sent = match backend.write_command(&commands, at) {
            Ok(ts) => ts,
            Err(e) => {
                lp.backend_failure(t, &e);
                break;
            }
        };
        close(&mut cost, Series::Actuate);
        // 7. Log.
        for ev in out.events.drain(..) {
            if ev.kind == EventKind::PhaseEnd {
                phases += 1;
            }
            push(lp.writer, speed, ev);
        }
        let valves = commands.map(u8::from);
        push(lp.writer, speed, rec::Sensors::new(k, t, &values));
        push(lp.writer, speed, rec::Command { seq: k, t, valves, mode: lp.mode, t_sent: Some(t_sent) });
        if let Some(mut c) = out.controller {
            c.seq = k;
            c.t = t;
            push(lp.writer, speed, c);
        }
        let mut sp = out.setpoint;
        sp.seq = k;
        sp.t = t;
        push(lp.writer, speed, sp);
        while let Some(edge) = backend.next_edge() {
            push(lp.writer, speed, edge);
        }
        samples = k + 1;
        control.ticks.store(samples, Ordering::Relaxed);
        if k.is_multiple_of(10) {
            let p_max = pressures
                .iter()
                .filter(|&&i| values[i].is_finite())
                .map(|&i| (values[i], i))
                .fold(None, |m: Option<(f64, usize)>, p| if m.is_none_or(|m| p.0 > m.0) { Some(p) } else { m });
            control.now.publish(&Snapshot {
                t,
                x: ch.position.map(|i| values[i]).filter(|x| x.is_finite()),
                x_ref: out.controller.map(|c| c.x_ref).or(out.setpoint.x_ref),
                chamber_mode: out.controller.map(|c| c.chamber_mode),
                p_max,
                trips: lp.trips.len() as u64,
            });
        }
        close(&mut cost, Series::Record);
        let done = Instant::now();
        cost[Series::Work as usize] = nanos(done - tick);
        meter.record(&cost);

        if scan.late || (speed == Speed::Realtime && done > start + Duration::from_secs_f64(t + period)) {
            overruns += 1;
            second_overruns += 1;
            consecutive_overruns += 1;
        } else {
            consecutive_overruns = 0;
        }
        if (k + 1).is_multiple_of(ticks_per_s) {
            let (p50, p99, max) = percentiles(&mut second);
            second.clear();
            let health = rec::Health {
                t,
                period_p50_us: p50,
                period_p99_us: p99,
                period_max_us: max,
                overruns: second_overruns,
                dropped: lp.writer.dropped() + backend.edges_dropped(),
                queue_depth: lp.writer.queue_depth() as u64,
                cost: Some(meter.close_second()),
                live_clients: live.as_ref().map(|(s, _)| s.clients()),
                live_dropped: live.as_ref().map(|(s, base)| s.dropped().saturating_sub(*base)),
            };
            control.health.publish(&health);
            push(lp.writer, speed, health);
            second_overruns = 0;
        }
        if out.done && lp.mode == Mode::Run {
            lp.end_at = k + 1;
        }
        k += 1;
    }
    // Edges the boards reported after the last tick, or held for the clock fit.
    backend.flush_edges();
    while let Some(edge) = backend.next_edge() {
        push(lp.writer, speed, edge);
    }
    let (p50, p99, max) = percentiles(&mut periods);
    let mode = lp.mode;
    push(
        lp.writer,
        speed,
        rec::Event::new(t, EventKind::RunEnd, "run_end")
            .with("samples", samples)
            .with("trips", lp.trips.len() as u64)
            .with("mode", mode.as_str())
            .with("overruns", overruns)
            .with("phases", phases),
    );
    RunReport {
        samples,
        trips: lp.trips,
        period_p50_us: p50,
        period_p99_us: p99,
        period_max_us: max,
        overruns,
        final_error: program.final_error(),
        phases,
        cost: meter.run(),
    }
}

#[cfg(test)]
mod health_tests {
    use super::*;

    #[test]
    fn the_latest_health_reads_back_as_published() {
        let h = LatestHealth::default();
        assert!(h.read().is_none(), "nothing before the first second");
        let mut cost = rec::TickCost::default();
        cost.stages[3] = rec::Spread { p50_us: 1.5, p99_us: 4.25, max_us: 9.0 };
        cost.wake_late.max_us = 310.0;
        let m = rec::Health {
            t: 2.999,
            period_p50_us: 1000.0,
            period_p99_us: 1040.0,
            period_max_us: 2100.0,
            overruns: 3,
            dropped: 0,
            queue_depth: 0,
            cost: Some(cost),
            live_clients: Some(2),
            live_dropped: None,
        };
        h.publish(&m);
        assert_eq!(h.read(), Some(m));
        let later = rec::Health { t: 3.999, ..m };
        h.publish(&later);
        assert_eq!(h.read().unwrap().t, 3.999);
    }
}

#[cfg(test)]
mod safety_tests {
    use super::*;
    use crate::backend::calibration::ScanCalibration;
    use crate::backend::sim::{Fault, SimBackend};
    use crate::backend::{Backend, Configuration};
    use crate::program::PositionProgram;
    use config::rigfile::RigFile;
    use config::virtual_rig::VirtualRig;
    use model::controller::Controller;
    use model::experiment::{Profile, Segment};
    use model::velocity_set::{ChamberMode, VelocitySet};
    use proptest::prelude::*;
    use recording::{Attachment, Backend as RecBackend, Recording, RunMetadata, Software};
    use std::path::Path;
    use std::sync::OnceLock;

    fn rigs() -> &'static (RigFile, VirtualRig) {
        static R: OnceLock<(RigFile, VirtualRig)> = OnceLock::new();
        R.get_or_init(|| {
            let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
            (
                config::rigfile::load(&root.join("rigs/ufsc-deha.toml")).unwrap(),
                config::virtual_rig::load(&root.join("rigs/virtual/ufsc-deha.toml")).unwrap(),
            )
        })
    }

    fn metadata() -> RunMetadata {
        RunMetadata {
            operator: "test".into(),
            started_utc: rec::rfc3339_from_unix_ns(1_700_000_000_000_000_000),
            host: "test".into(),
            software: Software { name: "daq".into(), version: "0".into(), git: "none".into() },
            backend: RecBackend::Sim,
            seed: Some(1),
            experiment: "safety".into(),
            rig: "ufsc-deha".into(),
            extra: Default::default(),
        }
    }

    /// Commands from a script, one per tick (the last repeats).
    struct Scripted(Vec<[bool; 11]>, usize, f64);

    impl Program for Scripted {
        fn configuration(&self) -> Configuration {
            Configuration::Deha
        }
        fn required_channels(&self) -> &'static [model::Channel] {
            &[]
        }
        fn bind(&mut self, _: &[String]) -> Result<(), String> {
            Ok(())
        }
        fn planned_duration(&self) -> f64 {
            self.2
        }
        fn tick(&mut self, _t: f64, _v: &[f64], out: &mut Output) {
            out.commands = self.0[self.1.min(self.0.len() - 1)];
            self.1 += 1;
        }
    }

    /// Runs `program` on the virtual rig with `faults` injected from tick `at`;
    /// returns the report and the recording.
    fn run_with(program: &mut dyn Program, faults: &[Fault], at: u64, x0: f64) -> (RunReport, Recording) {
        run_limited(program, faults, at, x0, None)
    }

    /// As [`run_with`], with the pump-side pressure limit replaced.
    fn run_limited(
        program: &mut dyn Program,
        faults: &[Fault],
        at: u64,
        x0: f64,
        pump_limit: Option<f64>,
    ) -> (RunReport, Recording) {
        run_injected(program, faults, at, x0, pump_limit, false)
    }

    /// As [`run_limited`]; with `late`, every scan from tick `at` on is marked late, as
    /// a hardware backend marks the scans of a loop behind the scan clock.
    fn run_injected(
        program: &mut dyn Program,
        faults: &[Fault],
        at: u64,
        x0: f64,
        pump_limit: Option<f64>,
        late: bool,
    ) -> (RunReport, Recording) {
        let (rf, vr) = rigs();
        let mut safety = rf.safety;
        if let Some(l) = pump_limit {
            safety.pump_pressure_limit = l;
        }
        let mut b = SimBackend::new(vr, 1, x0, 0.0).unwrap();
        let channels = b.capabilities().channels.clone();
        program.bind(&channels).unwrap();
        let ch = Channels {
            calibration: ScanCalibration::new(&channels, &vr.truth.sensors).unwrap(),
            pressure_limits: channels
                .iter()
                .map(|c| c.starts_with("p_").then(|| safety.pressure_limit_of(c)))
                .collect(),
            position: channels.iter().position(|c| c == "x"),
        };
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("s.mcap");
        let mut w =
            RecordingWriter::create(&out, &metadata(), &[Attachment::toml("rig.toml", rf.text.clone())], &channels)
                .unwrap();
        let opts = RunOptions { speed: Speed::Max, safety: Safety::from_rig(&rf.safety) };
        // Inject at tick `at` by running a wrapper backend.
        struct Injecting<'a> {
            b: &'a mut SimBackend,
            faults: &'a [Fault],
            at: u64,
            k: u64,
            late: bool,
        }
        impl Backend for Injecting<'_> {
            fn capabilities(&self) -> &crate::backend::Capabilities {
                self.b.capabilities()
            }
            fn read_scan(&mut self, scan: &mut Scan) -> Result<(), BackendError> {
                if self.k == self.at {
                    for f in self.faults {
                        self.b.inject(*f);
                    }
                }
                self.k += 1;
                self.b.read_scan(scan)?;
                scan.late = self.late && self.k > self.at;
                Ok(())
            }
            fn write_command(&mut self, cmd: &[bool; 11], at: f64) -> Result<f64, BackendError> {
                self.b.write_command(cmd, at)
            }
            fn health(&self) -> crate::backend::Health {
                self.b.health()
            }
        }
        impl Plant for Injecting<'_> {
            fn set_apparatus(&mut self, a: &crate::backend::Apparatus) {
                self.b.set_apparatus(a)
            }
        }
        let mut inj = Injecting { b: &mut b, faults, at, k: 0, late };
        let report = run(&mut inj, program, &ch, &opts, &mut w, &RunControl::default(), Vec::new());
        w.finish().unwrap();
        let rec = Recording::open(&out).unwrap();
        (report, rec)
    }

    /// The sim backend, keeping every command the loop sent it.
    struct Commanded<'a> {
        b: &'a mut SimBackend,
        sent: Vec<[bool; 11]>,
    }
    impl Backend for Commanded<'_> {
        fn capabilities(&self) -> &crate::backend::Capabilities {
            self.b.capabilities()
        }
        fn read_scan(&mut self, scan: &mut Scan) -> Result<(), BackendError> {
            self.b.read_scan(scan)
        }
        fn write_command(&mut self, cmd: &[bool; 11], at: f64) -> Result<f64, BackendError> {
            self.sent.push(*cmd);
            self.b.write_command(cmd, at)
        }
        fn health(&self) -> crate::backend::Health {
            self.b.health()
        }
    }
    impl Plant for Commanded<'_> {
        fn set_apparatus(&mut self, a: &crate::backend::Apparatus) {
            self.b.set_apparatus(a)
        }
    }

    #[test]
    fn a_recording_that_can_no_longer_be_written_trips_and_the_valves_go_safe() {
        let (rf, vr) = rigs();
        let mut b = SimBackend::new(vr, 1, 0.05, 0.0).unwrap();
        let channels = b.capabilities().channels.clone();
        let mut program = holding(0.12, 5.0);
        program.bind(&channels).unwrap();
        let ch = Channels {
            calibration: ScanCalibration::new(&channels, &vr.truth.sensors).unwrap(),
            pressure_limits: vec![None; channels.len()],
            position: channels.iter().position(|c| c == "x"),
        };
        // The writer starts a new part after 1 s of samples; a file already where that
        // part goes makes it fail then, as a full disk would.
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("s.mcap");
        std::fs::write(dir.path().join("s.part002.mcap.active"), b"").unwrap();
        let wo = rec::WriterOptions { rotate_after_s: Some(1.0), ..Default::default() };
        let mut w = RecordingWriter::create_with(&out, &metadata(), &[], &channels, wo).unwrap();
        let opts = RunOptions { speed: Speed::Max, safety: Safety::from_rig(&rf.safety) };
        let mut plant = Commanded { b: &mut b, sent: Vec::new() };
        let report = run(&mut plant, &mut program, &ch, &opts, &mut w, &RunControl::default(), Vec::new());
        assert!(w.finish().is_err(), "the writer failed");
        assert_eq!(report.trips.len(), 1, "{:?}", report.trips);
        assert_eq!(report.trips[0].name, "recording_failed", "not a full disk: {:?}", report.trips);
        let k = (report.trips[0].t * 1000.0).round() as u64;
        assert!(k >= 1000, "tripped at tick {k}, before the writer could fail");
        assert_eq!(report.samples, k + 1, "the run ends in the tick that saw the failure");
        assert_eq!(plant.sent.len() as u64, report.samples);
        assert!(plant.sent[..k as usize].iter().any(|c| c.contains(&true)), "the valves were moving the rod");
        assert_eq!(plant.sent.last(), Some(&[false; 11]), "the last command the plant got is the safe state");
    }

    /// The one trip: its name, and the tick that detected it commanded the safe state
    /// (all de-energised) while every tick before it was in mode run.
    fn assert_tripped_safely(report: &RunReport, rec: &Recording, name: &str) -> u64 {
        assert_eq!(report.trips.len(), 1, "{:?}", report.trips);
        assert_eq!(report.trips[0].name, name, "{:?}", report.trips);
        let k = (report.trips[0].t * 1000.0).round() as usize;
        let mode = rec.command.text("mode").unwrap();
        let mode: Vec<Option<&str>> = mode.iter().collect();
        assert!(mode[..k].iter().all(|&m| m == Some("run")), "run mode before the trip");
        assert!(mode[k..].iter().all(|&m| m == Some("safe")), "safe from the tripping tick on");
        for v in rec::VALVES {
            let c = rec.command.require(v).unwrap();
            assert!(c[k..].iter().all(|&c| c == 0.0), "{v} de-energised from tick {k}");
        }
        let ev: Vec<_> = rec.events.iter().filter(|e| e.kind == EventKind::Trip).collect();
        assert_eq!(ev.len(), 1);
        assert_eq!(ev[0].name, name);
        k as u64
    }

    /// The position controller of the UFSC rig holding `x` for `duration`, no load.
    fn holding(x: f64, duration: f64) -> PositionProgram {
        let (rf, _) = rigs();
        PositionProgram::new(
            Profile::constant(x),
            Profile::constant(0.0),
            duration,
            Controller::new(&rf.rig, &rf.rig.controller),
        )
    }

    fn forward_all_pumps() -> [bool; 11] {
        let (rf, _) = rigs();
        let vs = VelocitySet::from_rig(&rf.rig);
        vs.entries.iter().find(|e| e.chamber_mode == ChamberMode::F0 && e.pumps == 0b111).unwrap().valve_commands()
    }

    #[test]
    fn wire_break_trips_to_the_safe_state_and_the_run_continues() {
        let (_, vr) = rigs();
        let p_a = SimBackend::new(vr, 1, 0.05, 0.0).unwrap().capabilities().channel("p_A").unwrap();
        let mut program = holding(0.06, 0.2);
        let (report, rec) = run_with(&mut program, &[Fault::WireBreak(p_a)], 0, 0.05);
        assert_eq!(report.samples, 200);
        assert_eq!(report.trips.len(), 1, "{:?}", report.trips);
        assert_eq!(report.trips[0].name, "sensor_fault");
        assert_eq!(report.trips[0].t, 0.0);
        assert_eq!(rec.command.len(), 200);
        let mode = rec.command.text("mode").unwrap();
        assert!(mode.iter().all(|m| m == Some("safe")));
        for v in rec::VALVES {
            assert!(rec.command.require(v).unwrap().iter().all(|&c| c == 0.0), "{v}");
        }
        let trip = rec.events.iter().find(|e| e.kind == EventKind::Trip).unwrap();
        assert_eq!(trip.data.get("channel").and_then(|c| c.as_str()), Some("p_A"));
        // The broken channel is absent from the samples, never NaN or 0.
        assert!(rec.sensors.f64("p_A").is_none_or(|c| c.iter().all(|v| v.is_nan())));
    }

    #[test]
    fn wire_break_trips_in_the_tick_it_appears() {
        let (_, vr) = rigs();
        let b = SimBackend::new(vr, 1, 0.1, 0.0).unwrap();
        let ip = b.capabilities().channel("p_B").unwrap();
        let mut p = holding(0.1, 1.0);
        let (report, rec) = run_with(&mut p, &[Fault::WireBreak(ip)], 200, 0.1);
        let k = assert_tripped_safely(&report, &rec, "sensor_fault");
        assert_eq!(k, 200, "detected in the first faulty sample");
        assert_eq!(report.samples, 200 + 500, "the run records the safe state for AFTER_TRIP, then ends");
    }

    #[test]
    fn late_scans_trip_as_overruns_at_any_speed() {
        // A hardware backend behind its scan clock marks the scans late; the loop runs
        // at Speed::Max there, and the rig's overrun limit (100) still trips it.
        let (rf, _) = rigs();
        let mut p = holding(0.1, 1.0);
        let (report, rec) = run_injected(&mut p, &[], 100, 0.1, None, true);
        let k = assert_tripped_safely(&report, &rec, "overrun");
        // More than the limit in a row (ticks 100..=200 are late), tripped by the next tick
        // as a late realtime tick is.
        assert_eq!(k, 100 + rf.safety.overrun_limit as u64 + 1);
        assert!(report.overruns > rf.safety.overrun_limit as u64, "counted: {}", report.overruns);
    }

    #[test]
    fn blocked_line_overpressure_trips_at_the_first_sample_above_the_limit() {
        // The UFSC rig trips its pump side only when the relief valves fail; a rig that
        // trips before they act sets the limit below their 125 bar, as here.
        let mut p = Scripted(vec![forward_all_pumps()], 0, 2.0);
        let limit = 110e5;
        let (report, rec) = run_limited(&mut p, &[Fault::BlockedLine], 100, 0.1, Some(limit));
        let k = assert_tripped_safely(&report, &rec, "pressure_limit") as usize;
        let ev = rec.events.iter().find(|e| e.kind == EventKind::Trip).unwrap();
        let name = ev.data["channel"].as_str().unwrap().to_string();
        assert!(["p_1", "p_2", "p_3", "p_S"].contains(&name.as_str()), "{name}");
        let p = rec.sensors.require(&name).unwrap();
        assert!(p[k] > limit && p[..k].iter().all(|&x| x <= limit), "{name}: first sample above {limit} is {k}");
    }

    #[test]
    fn stuck_open_valve_runaway_trips_at_the_soft_limit() {
        let (rf, _) = rigs();
        // V_PA, V_RB, V_RD stuck open and 1V1 stuck closed: pump P1 drives the rod
        // forward whatever is commanded (here: everything de-energised, the cylinder
        // should be locked), until the soft limit trips.
        let mut p = Scripted(vec![[false; 11]], 0, 4.0);
        let faults = [
            Fault::StuckValve(model::Valve::PA, true),
            Fault::StuckValve(model::Valve::RB, true),
            Fault::StuckValve(model::Valve::RD, true),
            Fault::StuckValve(model::Valve::P1, false),
        ];
        let (report, rec) = run_with(&mut p, &faults, 300, 0.18);
        let k = assert_tripped_safely(&report, &rec, "soft_limit") as usize;
        let x = rec.sensors.require("x").unwrap();
        let x_max = rf.safety.x_max;
        assert!(x[k] > x_max && x[..k].iter().all(|&v| v <= x_max), "trips at the first sample past {x_max}: {}", x[k]);
    }

    #[test]
    fn runaway_reference_trips_at_the_soft_limit() {
        let (rf, _) = rigs();
        let reference = Profile { initial: 0.1, segments: vec![Segment::Ramp { to: 0.5, duration: 4.0 }] };
        let mut p =
            PositionProgram::new(reference, Profile::constant(0.0), 4.0, Controller::new(&rf.rig, &rf.rig.controller));
        let (report, rec) = run_with(&mut p, &[], u64::MAX, 0.1);
        let k = assert_tripped_safely(&report, &rec, "soft_limit") as usize;
        assert!(rec.sensors.require("x").unwrap()[k] > rf.safety.x_max);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
        /// Random controller outputs: the valves never see V_Pj and V_Rj of one chamber
        /// energised together; a program asking for it trips the bench in that tick.
        #[test]
        fn interlock_holds_for_random_commands(script in proptest::collection::vec(proptest::array::uniform11(any::<bool>()), 1..60)) {
            let n = script.len();
            let first_bad = script.iter().position(|c| interlock_trip(0.0, c).is_some());
            let mut p = Scripted(script, 0, n as f64 * 1e-3);
            let (report, rec) = run_with(&mut p, &[], u64::MAX, 0.1);
            let cols: Vec<Vec<f64>> = rec::VALVES.iter().map(|v| rec.command.require(v).unwrap().to_vec()).collect();
            for k in 0..rec.command.len() {
                let mut c = [false; 11];
                for (i, col) in cols.iter().enumerate() {
                    c[i] = col[k] == 1.0;
                }
                prop_assert!(interlock_trip(0.0, &c).is_none(), "tick {k}: short circuit reached the valves");
            }
            match first_bad {
                None => prop_assert!(report.trips.is_empty()),
                Some(k) => {
                    prop_assert_eq!(report.trips.len(), 1);
                    prop_assert_eq!(report.trips[0].name.as_str(), "interlock");
                    prop_assert_eq!((report.trips[0].t * 1000.0).round() as usize, k);
                }
            }
        }
    }
}
