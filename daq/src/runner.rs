//! The loop of one run: per 1 ms tick
//!
//! 1. [`Backend::read_scan`] (raw electrical values),
//! 2. calibration to SI ([`ScanCalibration`]),
//! 3. safety: a calibration fault (wire break, out of range, not finite) or a pressure
//!    channel above [`RunOptions::pressure_limit`] trips the bench: every valve is
//!    de-energised (LCU valves closed, pump valves open = pumps to tank), a `trip`
//!    event names the limit, and the run continues in mode `"safe"` to its end,
//! 4. [`Controller::step`] on the experiment's reference,
//! 5. [`Backend::write_command`],
//! 6. `Sensors`, `Command`, `Controller`, `Setpoint` to the recording writer
//!    (`Health` once per second with the loop timing; events `run_start`, `run_end`,
//!    `trip`).
//!
//! Nothing is allocated per tick except events: buffers are sized before the loop.
//! [`Speed::Realtime`] paces against absolute deadlines (start + k·period) and counts
//! overruns; [`Speed::Max`] runs as fast as the backend allows (it waits for the
//! logger instead of dropping samples).

use crate::backend::calibration::ScanCalibration;
use crate::backend::sim::SimBackend;
use crate::backend::{Backend, BackendError, Scan};
use bench::recording::{self as rec, EventKind, Mode, RecordingWriter};
use model::controller::Controller;
use model::experiment::Profile;
use model::velocity_set::ChamberMode;
use std::time::{Duration, Instant};

/// How fast the loop runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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

/// Options of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// Pacing.
    pub speed: Speed,
    /// A pressure channel above this trips the bench [Pa] (default: the rig's relief
    /// setting + 10 bar, see [`default_pressure_limit`]).
    pub pressure_limit: f64,
}

/// The default pressure trip limit of a rig: relief p_set + 10 bar.
pub fn default_pressure_limit(rig: &model::Rig) -> f64 {
    rig.relief.p_set + 10e5
}

/// A backend the runner can also hand the experiment's load to (the virtual rig
/// applies it to the model; a hardware backend would drive the load cylinder).
pub trait Plant: Backend {
    /// The external load force of this tick [N] (positive opposes forward motion).
    fn set_load(&mut self, _force: f64) {}
}

impl Plant for SimBackend {
    fn set_load(&mut self, force: f64) {
        SimBackend::set_load(self, force);
    }
}

/// A closed-loop position run.
pub struct PositionRun<'a> {
    /// Position reference [m].
    pub reference: &'a Profile,
    /// Load [N].
    pub load: &'a Profile,
    /// Duration [s]; the run has `round(duration / period)` ticks.
    pub duration: f64,
    /// The controller (from the documented rig and the experiment's settings).
    pub controller: Controller,
    /// Raw → SI per backend channel.
    pub calibration: ScanCalibration,
    /// Per backend channel: whether it is a pressure (checked against the limit).
    pub is_pressure: Vec<bool>,
    /// The backend channel of the rod position `x`.
    pub position_channel: usize,
}

/// A trip of the run.
#[derive(Debug, Clone, PartialEq)]
pub struct Trip {
    /// Sample time [s].
    pub t: f64,
    /// The interlock or limit (`"sensor_fault"`, `"pressure_limit"`, `"backend_failure"`).
    pub name: String,
    /// Human-readable detail.
    pub detail: String,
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
    /// Final position error x_ref − x [m] (NaN if never measured).
    pub final_error: f64,
}

fn chamber_mode(m: ChamberMode) -> rec::ChamberMode {
    match m {
        ChamberMode::F0 => rec::ChamberMode::F0,
        ChamberMode::FB => rec::ChamberMode::FB,
        ChamberMode::FD => rec::ChamberMode::FD,
        ChamberMode::B0 => rec::ChamberMode::B0,
        ChamberMode::BA => rec::ChamberMode::BA,
        ChamberMode::BC => rec::ChamberMode::BC,
        ChamberMode::Stop => rec::ChamberMode::Stop,
    }
}

/// p50/p99/max of `v` [µs] (sorted in place).
fn percentiles(v: &mut [u32]) -> (f64, f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    v.sort_unstable();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64;
    (at(0.5), at(0.99), v[v.len() - 1] as f64)
}

/// Pushes a message; at `Speed::Max` waits for room instead of dropping.
fn push(w: &mut RecordingWriter, speed: Speed, m: impl Into<rec::Message>) {
    if speed == Speed::Max {
        while w.free_slots() == 0 && !w.failed() {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    w.push(m);
}

/// Records a backend failure at `t` (the run stops after it).
fn backend_failure(w: &mut RecordingWriter, speed: Speed, trips: &mut Vec<Trip>, t: f64, e: &BackendError) {
    let message = e.to_string();
    push(w, speed, rec::Event::new(t, EventKind::Trip, "backend_failure").with("message", message.clone()));
    trips.push(Trip { t, name: "backend_failure".into(), detail: message });
}

/// The trip event of this tick's calibrated scan, if any: the first channel with a
/// calibration fault or a pressure above `limit`.
fn safety_trip(
    t: f64,
    cal: &[Result<f64, crate::backend::calibration::Fault>],
    channels: &[String],
    is_pressure: &[bool],
    limit: f64,
) -> Option<rec::Event> {
    for ((c, ch), &pressure) in cal.iter().zip(channels).zip(is_pressure) {
        match c {
            Err(f) => {
                return Some(
                    rec::Event::new(t, EventKind::Trip, "sensor_fault")
                        .with("channel", ch.as_str())
                        .with("fault", f.to_string()),
                )
            }
            Ok(p) if pressure && *p > limit => {
                return Some(
                    rec::Event::new(t, EventKind::Trip, "pressure_limit")
                        .with("channel", ch.as_str())
                        .with("value", *p)
                        .with("limit", limit),
                )
            }
            Ok(_) => {}
        }
    }
    None
}

/// Runs a closed-loop position experiment on `backend`, logging to `writer` (which
/// the caller creates with the backend's channels and finishes afterwards).
pub fn run_position<B: Plant>(
    backend: &mut B,
    mut plan: PositionRun<'_>,
    options: &RunOptions,
    writer: &mut RecordingWriter,
) -> RunReport {
    let caps = backend.capabilities().clone();
    let period = caps.period;
    let n_ch = caps.channels.len();
    let ticks = (plan.duration / period).round().max(0.0) as u64;
    let speed = options.speed;

    let mut scan = Scan { index: 0, raw: Vec::with_capacity(n_ch) };
    let mut cal = Vec::with_capacity(n_ch);
    let mut values = vec![f64::NAN; n_ch];
    let mut periods: Vec<u32> = Vec::with_capacity(ticks as usize);
    let ticks_per_s = (1.0 / period).round().max(1.0) as u64;
    let mut second: Vec<u32> = Vec::with_capacity(ticks_per_s as usize);
    let mut overruns = 0u64;
    let mut second_overruns = 0u64;
    let mut trips: Vec<Trip> = Vec::new();
    let mut mode = Mode::Run;
    let mut x_last = f64::NAN;
    let mut final_error = f64::NAN;
    let mut samples = 0u64;

    push(
        writer,
        speed,
        rec::Event::new(0.0, EventKind::RunStart, "run_start")
            .with("ticks", ticks)
            .with("period", period)
            .with("speed", speed.as_str()),
    );

    let start = Instant::now();
    let mut prev_tick: Option<Instant> = None;
    let mut t = 0.0;
    for k in 0..ticks {
        t = k as f64 * period;
        if speed == Speed::Realtime {
            let deadline = start + Duration::from_secs_f64(t);
            let now = Instant::now();
            if deadline > now {
                std::thread::sleep(deadline - now);
            }
        }
        let tick = Instant::now();
        if let Some(p) = prev_tick {
            let us = (tick - p).as_micros().min(u32::MAX as u128) as u32;
            periods.push(us);
            second.push(us);
        }
        prev_tick = Some(tick);

        // Inputs of this tick.
        let x_ref = plan.reference.value(t);
        let f_load = plan.load.value(t);
        backend.set_load(f_load);

        // 1. Acquire.
        if let Err(e) = backend.read_scan(&mut scan) {
            backend_failure(writer, speed, &mut trips, t, &e);
            break;
        }
        // 2. Calibrate.
        plan.calibration.apply(&scan.raw, &mut cal);
        for (v, c) in values.iter_mut().zip(&cal) {
            *v = *c.as_ref().unwrap_or(&f64::NAN);
        }
        // 3. Safety.
        if mode == Mode::Run {
            if let Some(ev) = safety_trip(t, &cal, &caps.channels, &plan.is_pressure, options.pressure_limit) {
                let detail = format!("{} {}", ev.name, serde_json::Value::Object(ev.data.clone()));
                trips.push(Trip { t, name: ev.name.clone(), detail });
                push(writer, speed, ev);
                mode = Mode::Safe;
            }
        }
        // 4. Control.
        let x = values[plan.position_channel];
        if x.is_finite() {
            x_last = x;
        }
        let out = plan.controller.step(t, x_ref, x_last);
        final_error = x_ref - x_last;
        let commands = if mode == Mode::Run { out.commands } else { [false; 11] };
        // 5. Actuate.
        if let Err(e) = backend.write_command(&commands) {
            backend_failure(writer, speed, &mut trips, t, &e);
            break;
        }
        // 6. Log.
        let valves = commands.map(u8::from);
        push(writer, speed, rec::Sensors::new(k, t, &values));
        push(writer, speed, rec::Command { seq: k, t, valves, mode });
        push(
            writer,
            speed,
            rec::Controller {
                seq: k,
                t,
                x_ref: out.x_ref,
                e: out.e,
                u1: out.u1,
                index: out.index as u32,
                v_sel: out.v_sel,
                chamber_mode: chamber_mode(out.chamber_mode),
                pumps: rec::Pumps(out.pumps),
            },
        );
        push(
            writer,
            speed,
            rec::Setpoint { seq: k, t, x_ref: Some(x_ref), f_l_set: Some(f_load), ..Default::default() },
        );
        samples = k + 1;

        if speed == Speed::Realtime && Instant::now() > start + Duration::from_secs_f64(t + period) {
            overruns += 1;
            second_overruns += 1;
        }
        if (k + 1) % ticks_per_s == 0 {
            let (p50, p99, max) = percentiles(&mut second);
            second.clear();
            push(
                writer,
                speed,
                rec::Health {
                    t,
                    period_p50_us: p50,
                    period_p99_us: p99,
                    period_max_us: max,
                    overruns: second_overruns,
                    dropped: 0,
                    queue_depth: writer.queue_depth() as u64,
                },
            );
            second_overruns = 0;
        }
    }
    let (p50, p99, max) = percentiles(&mut periods);
    push(
        writer,
        speed,
        rec::Event::new(t, EventKind::RunEnd, "run_end")
            .with("samples", samples)
            .with("trips", trips.len() as u64)
            .with("mode", mode.as_str())
            .with("overruns", overruns),
    );
    RunReport { samples, trips, period_p50_us: p50, period_p99_us: p99, period_max_us: max, overruns, final_error }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::sim::Fault;
    use bench::recording::{Attachment, Backend as RecBackend, Recording, RunMetadata, Software};
    use std::path::Path;

    fn metadata() -> RunMetadata {
        RunMetadata {
            operator: "test".into(),
            started_utc: rec::rfc3339_from_unix_ns(1_700_000_000_000_000_000),
            host: "test".into(),
            software: Software { name: "daq".into(), version: "0".into(), git: "none".into() },
            backend: RecBackend::Sim,
            seed: Some(3),
            experiment: "unit".into(),
            rig: "ufsc-deha".into(),
            extra: Default::default(),
        }
    }

    #[test]
    fn wire_break_trips_to_the_safe_state_and_the_run_continues() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let rf = bench::rigfile::load(&root.join("rigs/ufsc-deha.toml")).unwrap();
        let vr = bench::virtual_rig::load(&root.join("rigs/virtual/ufsc-deha.toml")).unwrap();
        let mut b = SimBackend::new(&vr, 3, 0.05, 0.0).unwrap();
        let channels = b.capabilities().channels.clone();
        let p_a = channels.iter().position(|c| c == "p_A").unwrap();
        b.inject(Fault::WireBreak(p_a));
        let cal = ScanCalibration::new(&channels, &vr.truth.sensors).unwrap();
        let reference = Profile::constant(0.06);
        let load = Profile::constant(0.0);
        let plan = PositionRun {
            reference: &reference,
            load: &load,
            duration: 0.2,
            controller: Controller::new(&rf.rig, &rf.rig.controller),
            calibration: cal,
            is_pressure: channels.iter().map(|c| c.starts_with("p_")).collect(),
            position_channel: channels.iter().position(|c| c == "x").unwrap(),
        };
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("t.mcap");
        let mut w =
            RecordingWriter::create(&out, &metadata(), &[Attachment::toml("rig.toml", rf.text.clone())], &channels)
                .unwrap();
        let opts = RunOptions { speed: Speed::Max, pressure_limit: default_pressure_limit(&rf.rig) };
        let report = run_position(&mut b, plan, &opts, &mut w);
        w.finish().unwrap();
        assert_eq!(report.samples, 200);
        assert_eq!(report.trips.len(), 1, "{:?}", report.trips);
        assert_eq!(report.trips[0].name, "sensor_fault");
        assert_eq!(report.trips[0].t, 0.0);
        let rec = Recording::open(&out).unwrap();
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
}
