//! Alignment: one per-tick grid of everything a recording holds, so that the replay
//! and the metrics index bench and model by the same tick number.
//!
//! The grid is the `seq` range of `/bench/sensors` (FORMAT.md: `seq` counts samples,
//! +1 per tick, `t = seq × period`). Every other per-tick topic is placed on it by
//! `seq`, not by time, so a topic with a gap cannot shift the others. Missing samples
//! of a measured signal stay NaN (the metrics skip them); missing samples of an input
//! (reference, load, reservoir pressure, commands) hold the previous value, because
//! the bench held it too. What is missing altogether is a [`ValidateError::Input`]
//! naming the file, topic and field.

use crate::{Mode, ValidateError, SIGNALS};
use model::Channel;
use recording::{Recording, Table, VALVES};
use std::path::PathBuf;

/// Where a replay input came from (reported, because a fallback changes what the
/// comparison means).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// A measured channel of `/bench/sensors`.
    Sensor,
    /// The experiment's set point in `/bench/setpoint`.
    Setpoint,
    /// The experiment file or the rig file (a constant).
    Configuration,
}

/// The recording on one tick grid.
#[derive(Debug, Clone)]
pub struct Aligned {
    /// The recording.
    pub file: PathBuf,
    /// `seq` of tick 0.
    pub seq0: u64,
    /// Sample period from the recorded time base [s].
    pub dt: f64,
    /// Recorded `t` of each tick [s] (`t0 + k·dt` where a tick is missing).
    pub t: Vec<f64>,
    /// Measured signals present in the file, in [`SIGNALS`] order (NaN = sample absent).
    pub bench: Vec<(&'static str, Vec<f64>)>,
    /// Position reference per tick [m] (from `/bench/setpoint.x_ref`), if recorded.
    pub x_ref: Option<Vec<f64>>,
    /// Load force per tick [N] (positive opposes forward motion), if recorded.
    pub f_load: Option<(Vec<f64>, Source)>,
    /// Measured reservoir pressure per tick [Pa], if recorded.
    pub p_tank: Option<Vec<f64>>,
    /// Recorded valve commands per tick (`deha.Command` order, true = energised).
    pub commands: Option<Vec<[bool; 11]>>,
    /// Whether the bench was in mode `"run"` at each tick (false after a trip).
    pub run: Vec<bool>,
    /// How long after its tick's `t` each tick's command left for the boosters
    /// (`deha.Command.t_sent − t`, FORMAT.md) [s]: 0 where not recorded, never
    /// negative, and below the sample period, so the commands keep their order.
    pub send_delay: Vec<f64>,
    /// Human-readable remarks (fallbacks, gaps).
    pub notes: Vec<String>,
}

impl Aligned {
    /// Number of ticks.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when the grid has no tick.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The measured signal `name`, if recorded.
    pub fn signal(&self, name: &str) -> Option<&[f64]> {
        self.bench.iter().find(|(n, _)| *n == name).map(|(_, v)| v.as_slice())
    }
}

/// Index of each row of `table` on the grid (`None` outside it).
fn grid_index(table: &Table, seq0: u64, n: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
    table.seq().iter().enumerate().filter_map(move |(row, &s)| {
        let k = s.checked_sub(seq0)? as usize;
        (k < n).then_some((row, k))
    })
}

/// A column of `table` on the grid, NaN where absent; `None` if the column is absent
/// or holds no finite value.
fn on_grid(table: &Table, name: &str, seq0: u64, n: usize) -> Option<Vec<f64>> {
    let col = table.f64(name)?;
    let mut out = vec![f64::NAN; n];
    for (row, k) in grid_index(table, seq0, n) {
        out[k] = col[row];
    }
    out.iter().any(|v| v.is_finite()).then_some(out)
}

/// Fills NaN samples with the previous finite value (the first ones with the first
/// finite value). Returns how many were filled.
fn hold_last(v: &mut [f64]) -> usize {
    let Some(first) = v.iter().copied().find(|x| x.is_finite()) else { return 0 };
    let mut last = first;
    let mut filled = 0;
    for x in v.iter_mut() {
        if x.is_finite() {
            last = *x;
        } else {
            *x = last;
            filled += 1;
        }
    }
    filled
}

/// Puts a recording on its tick grid. `mode` decides which inputs are required:
/// the reference in closed loop, the commands with `--mode valves`.
pub fn align(rec: &Recording, mode: Mode) -> Result<Aligned, ValidateError> {
    let file = rec.path.clone();
    let sensors = &rec.sensors;
    if sensors.len() < 2 {
        return Err(ValidateError::input(
            &file,
            "/bench/sensors",
            format!("{} message(s); expected at least 2 samples to validate", sensors.len()),
        ));
    }
    let seq = sensors.seq();
    let (seq0, seq1) = (seq[0], seq[seq.len() - 1]);
    if seq1 <= seq0 {
        return Err(ValidateError::input(
            &file,
            "/bench/sensors.seq",
            format!("seq runs from {seq0} to {seq1}; expected increasing sample numbers"),
        ));
    }
    let n = (seq1 - seq0 + 1) as usize;
    let t_rec = sensors.t();
    let dt = (t_rec[t_rec.len() - 1] - t_rec[0]) / (seq1 - seq0) as f64;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(ValidateError::input(
            &file,
            "/bench/sensors.t",
            format!("t runs from {} to {} s; expected t = seq × period, increasing", t_rec[0], t_rec[t_rec.len() - 1]),
        ));
    }
    let mut t: Vec<f64> = (0..n).map(|k| t_rec[0] + k as f64 * dt).collect();
    for (row, k) in grid_index(sensors, seq0, n) {
        t[k] = t_rec[row];
    }
    let mut notes = Vec::new();
    if sensors.len() < n {
        notes.push(format!(
            "/bench/sensors: {} of {n} samples missing (seq gaps); skipped in the metrics",
            n - sensors.len()
        ));
    }

    let mut bench = Vec::new();
    for name in SIGNALS.map(Channel::name) {
        match on_grid(sensors, name, seq0, n) {
            Some(v) => {
                let absent = v.iter().filter(|x| x.is_nan()).count();
                if absent > 0 && absent + sensors.len() > n {
                    notes.push(format!("{name}: {absent} sample(s) absent (sensor faults); skipped in the metrics"));
                }
                bench.push((name, v));
            }
            None if name == Channel::Position.name() => {
                return Err(ValidateError::input(
                    &file,
                    "/bench/sensors.x",
                    "no rod position channel `x`; validation compares the position and needs it".to_string(),
                ))
            }
            None => notes.push(format!("{name}: not recorded; not compared")),
        }
    }

    let x_ref = on_grid(&rec.setpoint, "x_ref", seq0, n).map(|mut v| {
        let filled = hold_last(&mut v);
        if filled > 0 {
            notes.push(format!("/bench/setpoint.x_ref: {filled} tick(s) missing; previous value held"));
        }
        v
    });
    if mode == Mode::ClosedLoop && x_ref.is_none() {
        return Err(ValidateError::input(
            &file,
            "/bench/setpoint.x_ref",
            "no position reference; closed-loop replay needs the recorded reference (use --mode valves for \
             open-loop recordings)",
        ));
    }

    // The measured load is what acted on the rod; the set point is only what was asked.
    let f_load = match on_grid(sensors, Channel::LoadForce.name(), seq0, n) {
        Some(mut v) => {
            hold_last(&mut v);
            Some((v, Source::Sensor))
        }
        None => on_grid(&rec.setpoint, "F_L_set", seq0, n).map(|mut v| {
            hold_last(&mut v);
            notes.push("load: no load cell channel F_L; the set point F_L_set drives the model".into());
            (v, Source::Setpoint)
        }),
    };
    let p_tank = on_grid(sensors, Channel::Tank.name(), seq0, n).map(|mut v| {
        hold_last(&mut v);
        v
    });

    let commands = command_grid(rec, seq0, n)?;
    if mode == Mode::Valves && commands.is_none() {
        return Err(ValidateError::input(
            &file,
            "/bench/command",
            "no valve commands; --mode valves replays the recorded commands",
        ));
    }
    let mut run = vec![true; n];
    if let Some(mode_col) = rec.command.text("mode") {
        let mut seen = vec![false; n];
        for (row, k) in grid_index(&rec.command, seq0, n) {
            run[k] = mode_col.get(row) == Some("run");
            seen[k] = true;
        }
        hold_over_gaps(&mut run, &seen, true);
        if let Some(k) = run.iter().position(|r| !r) {
            notes.push(format!(
                "bench left mode \"run\" at t = {:.3} s (trip); the replay de-energises every valve from there, as the bench did",
                t[k]
            ));
        }
    }

    let send_delay = send_delays(&rec.command, seq0, n, dt);
    Ok(Aligned { file, seq0, dt, t, bench, x_ref, f_load, p_tank, commands, run, send_delay, notes })
}

/// `t_sent − t` of each tick's command on the grid (see [`Aligned::send_delay`]).
fn send_delays(table: &Table, seq0: u64, n: usize, dt: f64) -> Vec<f64> {
    let mut out = vec![0.0; n];
    let Some(sent) = table.f64("t_sent") else { return out };
    let t = table.t();
    for (row, k) in grid_index(table, seq0, n) {
        let d = sent[row] - t[row];
        if d.is_finite() {
            out[k] = d.clamp(0.0, 0.99 * dt);
        }
    }
    out
}

/// The recorded commands on the grid (previous command held over gaps; all valves
/// de-energised before the first one).
fn command_grid(rec: &Recording, seq0: u64, n: usize) -> Result<Option<Vec<[bool; 11]>>, ValidateError> {
    let table = &rec.command;
    if table.is_empty() {
        return Ok(None);
    }
    let mut cols = Vec::with_capacity(VALVES.len());
    for v in VALVES {
        cols.push(table.require(v)?);
    }
    let mut out = vec![[false; 11]; n];
    let mut seen = vec![false; n];
    for (row, k) in grid_index(table, seq0, n) {
        for (i, c) in cols.iter().enumerate() {
            out[k][i] = c[row] >= 0.5;
        }
        seen[k] = true;
    }
    hold_over_gaps(&mut out, &seen, [false; 11]);
    Ok(Some(out))
}

/// Ticks the recording did not reach (`!seen`) take the previous tick's value, `first`
/// before any was seen.
fn hold_over_gaps<T: Copy>(values: &mut [T], seen: &[bool], first: T) {
    let mut last = first;
    for (v, &s) in values.iter_mut().zip(seen) {
        if s {
            last = *v;
        } else {
            *v = last;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hold_last_fills_gaps_and_leading_nans() {
        let mut v = [f64::NAN, 1.0, f64::NAN, f64::NAN, 3.0, f64::NAN];
        assert_eq!(hold_last(&mut v), 4);
        assert_eq!(v, [1.0, 1.0, 1.0, 1.0, 3.0, 3.0]);
        let mut all_nan = [f64::NAN; 3];
        assert_eq!(hold_last(&mut all_nan), 0);
    }
}
