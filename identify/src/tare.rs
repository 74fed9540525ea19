//! Transmitter zero offsets from the recording's tare phase, removed before any fit.
//!
//! The daemon starts every identification sequence with a phase named `tare`
//! (`data = {"experiment": "tare", "rest_channels": [...], "rest_values": [...]}`,
//! docs/recording-format.md): the bench at zero flow and zero load with those
//! channels at a known true value (0 Pa gauge at tank, 0 m³/s, 0 N). A channel's zero
//! offset is then
//!
//! ```text
//! offset = mean(y over the steady part of the phase) − rest value
//! se     = the mean's standard error (batch means over the steady part: [`batch_means_se`])
//! ```
//!
//! ([`crate::stats::steady_part`], [`crate::stats::fit_line`]), and `offset` is
//! subtracted from the channel's samples over the whole recording before the tool
//! fits. Every tool passes through it ([`crate::input::Dataset::open`]); its reports
//! carry the [`TareReport`] (`identify` prints it and adds `"tare"` to `--json`).
//!
//! An offset is *not* removed, with a warning naming the channel, when it is
//! implausible: larger than [`PLAUSIBLE_FRACTION`] of the transmitter's range (from
//! the rig file's `[[sensors]]`), or the channel was not steady during the tare
//! (steady part shorter than [`STEADY_FRACTION`] of the phase). Either means the
//! bench was not at rest or the transmitter is faulty: subtracting such a number
//! would shift the whole recording by an error, not remove one. A tare measures
//! offsets only: a gain error is invisible at zero.
//!
//! A **span phase** (`span`, `data = {"experiment": "span", "groups": [["p_A",
//! "p_C"], ["p_B", "p_D"]]}`; the friction map's `span_pressure`) then shows gain
//! errors *within* a group: the bench at rest with every channel of a group at one
//! pressure, whose value is not known. After the offsets are removed each channel's
//! level over the phase is measured as above, and each channel is scaled by
//!
//! ```text
//! factor = mean of the group's levels / the channel's level
//! ```
//!
//! over the whole recording, so that the group reads alike ([`ChannelGain`]). A gain
//! error common to a group stays (no reference pressure is known); what goes is the
//! difference, which on the friction map grows into the forces with the flow (the
//! chambers of one source then sit at different pressures). A group is left as it is,
//! with a warning, when a channel was not steady, its level is not clearly above the
//! noise, or a factor is further than [`PLAUSIBLE_GAIN`] from 1.

use crate::error::{IdentifyError, Result};
use crate::stats::{self, Steady};
use config::rigfile::RigFile;
use recording::{Phase, Recording};
use serde_json::json;

/// Phase name and `data.experiment` of the tare phase ([`recording::tare`] has its
/// layout).
pub const PHASE: &str = recording::tare::PHASE;

/// Largest plausible offset, as a fraction of the transmitter's range (max − min).
pub const PLAUSIBLE_FRACTION: f64 = 0.05;

/// Shortest steady part, as a fraction of the tare phase, for a channel to count as
/// at rest.
pub const STEADY_FRACTION: f64 = 0.5;

/// Largest plausible gain correction of the span phase, |factor − 1|: transmitters
/// are specified to a fraction of a per cent; more means a fault or a bench not at rest.
pub const PLAUSIBLE_GAIN: f64 = 0.05;

/// The report's note when the recording has no tare phase.
pub const NO_TARE: &str = "no tare phase: transmitter zero offsets not removed";

/// The zero offset of one channel at rest.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelOffset {
    /// Channel (field of `/bench/sensors`).
    pub channel: String,
    /// Its true value during the tare (SI).
    pub rest_value: f64,
    /// Mean over the steady part minus the rest value (SI).
    pub offset: f64,
    /// Standard error of `offset` (SI).
    pub se: f64,
    /// Noise (residual standard deviation) over the steady part (SI).
    pub noise: f64,
    /// Samples averaged.
    pub samples: usize,
    /// Whether the channel was steady over the phase.
    pub steady: bool,
    /// Whether the offset was subtracted from the recording.
    pub applied: bool,
}

/// The gain match of one channel in the span phase.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelGain {
    /// Channel (field of `/bench/sensors`).
    pub channel: String,
    /// Index of its group in the phase's `groups`.
    pub group: usize,
    /// Its level over the steady part, offset removed (SI).
    pub level: f64,
    /// Standard error of `level` (SI).
    pub se: f64,
    /// The group's mean level over this channel's: the samples' scale factor.
    pub factor: f64,
    /// Whether the channel was scaled.
    pub applied: bool,
}

/// What the tare phase measured and what was done with it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TareReport {
    /// The tare phase (start, end) [s]; `None` when the recording has none.
    pub phase: Option<(f64, f64)>,
    /// One entry per rest channel measured.
    pub offsets: Vec<ChannelOffset>,
    /// The span phase (start, end) [s]; `None` when the recording has none.
    pub span_phase: Option<(f64, f64)>,
    /// The gains matched in the span phase (module doc).
    pub gains: Vec<ChannelGain>,
    /// Warnings (implausible offsets, unsteady channels, channels not recorded).
    pub warnings: Vec<String>,
}

impl TareReport {
    /// Finds the tare phase of `rec` and measures its rest channels' offsets (ranges
    /// from `rig`'s sensors). Nothing is changed yet: [`TareReport::apply`].
    pub fn measure(rec: &Recording, rig: &RigFile) -> Result<TareReport> {
        let Some((phase, t_end)) = find_phase(rec, PHASE) else {
            return Ok(TareReport::default());
        };
        let file = rec.path.as_path();
        let rest = recording::tare::rest(&phase).map_err(|e| {
            IdentifyError::input(file, format!("tare phase at t = {:.3} s data.{}", phase.t_start, e.field), e.reason)
        })?;
        let mut report = TareReport { phase: Some((phase.t_start, t_end)), ..TareReport::default() };
        for (channel, rest) in rest {
            let channel = channel.as_str();
            if rec.sensors.f64(channel).is_none() {
                report.warnings.push(format!("tare: {channel} is listed at rest but not recorded; skipped"));
                continue;
            }
            match measure_channel(rec, &phase, channel, rest) {
                Ok(mut o) => {
                    let span = rig.sensors.iter().find(|s| s.name == channel).map(|s| s.max - s.min);
                    let limit = span.map(|s| PLAUSIBLE_FRACTION * s.abs());
                    let plausible = limit.is_none_or(|l| o.offset.abs() <= l);
                    if !o.steady {
                        report.warnings.push(format!(
                            "tare: {channel} was not steady during the tare (steady over {} of the phase's samples): \
                             offset {} not removed — was the bench at rest?",
                            o.samples,
                            show(channel, o.offset)
                        ));
                    } else if !plausible {
                        report.warnings.push(format!(
                            "tare: {channel} offset {} exceeds {:.0} % of the transmitter's range ({}): not removed — \
                             check the transmitter and that the bench was at rest",
                            show(channel, o.offset),
                            100.0 * PLAUSIBLE_FRACTION,
                            show(channel, limit.unwrap_or(0.0)).trim_start_matches('+'),
                        ));
                    }
                    o.applied = o.steady && plausible;
                    report.offsets.push(o);
                }
                Err(e) => report.warnings.push(format!("tare: {channel}: {e}; offset not measured")),
            }
        }
        Ok(report)
    }

    /// Subtracts every applied offset from its channel's samples, whole recording.
    pub fn apply(&self, rec: &mut Recording) {
        for o in self.offsets.iter().filter(|o| o.applied) {
            if let Some(y) = rec.sensors.f64_mut(&o.channel) {
                y.iter_mut().for_each(|v| *v -= o.offset);
            }
        }
    }

    /// Measures the span phase of `rec` (after [`TareReport::apply`]: the levels are
    /// offset-free), module doc. Nothing is changed yet: [`TareReport::apply_span`].
    pub fn measure_span(&mut self, rec: &Recording) -> Result<()> {
        let Some((phase, t_end)) = find_phase(rec, recording::tare::SPAN_PHASE) else {
            return Ok(());
        };
        let groups = recording::tare::span_groups(&phase).map_err(|e| {
            IdentifyError::input(
                rec.path.as_path(),
                format!("span phase at t = {:.3} s data.{}", phase.t_start, e.field),
                e.reason,
            )
        })?;
        self.span_phase = Some((phase.t_start, t_end));
        for (g, group) in groups.iter().enumerate() {
            let mut got = Vec::new();
            for channel in group {
                if rec.sensors.f64(channel).is_none() {
                    self.warnings.push(format!("span: {channel} is listed but not recorded; skipped"));
                    continue;
                }
                match measure_channel(rec, &phase, channel, 0.0) {
                    Ok(o) => got.push(o),
                    Err(e) => self.warnings.push(format!("span: {channel}: {e}; gain not matched")),
                }
            }
            if got.len() < 2 {
                continue;
            }
            let mean = got.iter().map(|o| o.offset).sum::<f64>() / got.len() as f64;
            let names = group.join(", ");
            let mut ok = true;
            let factors: Vec<f64> = got.iter().map(|o| mean / o.offset).collect();
            for (o, &factor) in got.iter().zip(&factors) {
                let why = if !o.steady {
                    Some(format!("{} was not steady", o.channel))
                } else if o.offset.abs() < 50.0 * o.se.max(f64::MIN_POSITIVE) {
                    Some(format!(
                        "{} reads {} ± {}, too little to scale by",
                        o.channel,
                        show(&o.channel, o.offset),
                        show(&o.channel, o.se).trim_start_matches('+')
                    ))
                } else if (factor - 1.0).abs() > PLAUSIBLE_GAIN || !factor.is_finite() {
                    Some(format!(
                        "{} would be scaled by {factor:.4}, beyond ±{:.0} %",
                        o.channel,
                        100.0 * PLAUSIBLE_GAIN
                    ))
                } else {
                    None
                };
                if let Some(why) = why {
                    self.warnings.push(format!(
                        "span: {why}: the gains of {names} not matched — was the bench at rest, the transmitter sound?"
                    ));
                    ok = false;
                }
            }
            for (o, factor) in got.into_iter().zip(factors) {
                self.gains.push(ChannelGain {
                    factor,
                    channel: o.channel,
                    group: g,
                    level: o.offset,
                    se: o.se,
                    applied: ok,
                });
            }
        }
        Ok(())
    }

    /// Scales every matched channel by its factor, whole recording.
    pub fn apply_span(&self, rec: &mut Recording) {
        for g in self.gains.iter().filter(|g| g.applied) {
            if let Some(y) = rec.sensors.f64_mut(&g.channel) {
                y.iter_mut().for_each(|v| *v *= g.factor);
            }
        }
    }

    /// The offset measured on `channel`, if any.
    pub fn offset(&self, channel: &str) -> Option<&ChannelOffset> {
        self.offsets.iter().find(|o| o.channel == channel)
    }

    /// The `"tare"` object of a `--json` report: per channel `offset`, `se`, `noise`,
    /// `rest_value` (SI), `samples`, `steady`, `applied`; plus `phase` [t0, t1] and
    /// `warnings`; or `{"phase": null, "note": ...}` without a tare phase.
    pub fn to_json(&self) -> serde_json::Value {
        let Some((t0, t1)) = self.phase else { return json!({ "phase": null, "note": NO_TARE }) };
        let mut channels = serde_json::Map::new();
        for o in &self.offsets {
            channels.insert(
                o.channel.clone(),
                json!({
                    "offset": o.offset, "se": o.se, "noise": o.noise, "rest_value": o.rest_value,
                    "samples": o.samples, "steady": o.steady, "applied": o.applied,
                }),
            );
        }
        let span = self.span_phase.map_or(serde_json::Value::Null, |(s0, s1)| {
            let mut ch = serde_json::Map::new();
            for g in &self.gains {
                ch.insert(
                    g.channel.clone(),
                    json!({ "group": g.group, "level": g.level, "se": g.se, "factor": g.factor, "applied": g.applied }),
                );
            }
            json!({ "phase": [s0, s1], "channels": ch })
        });
        json!({ "phase": [t0, t1], "channels": channels, "span": span, "warnings": self.warnings })
    }

    /// The text block of a report.
    pub fn text(&self) -> String {
        let Some((t0, t1)) = self.phase else { return format!("note: {NO_TARE}\n") };
        let mut s = format!("tare phase t = {t0:.3}..{t1:.3} s: zero offsets (mean − rest value ± standard error)\n");
        if self.offsets.is_empty() {
            s.push_str("  no channel at rest measured\n");
        }
        for o in &self.offsets {
            s.push_str(&format!(
                "  {:<5} {} ± {} (rest {}, noise {}, {} samples) {}\n",
                o.channel,
                show(&o.channel, o.offset),
                show(&o.channel, o.se).trim_start_matches('+'),
                show(&o.channel, o.rest_value).trim_start_matches('+'),
                show(&o.channel, o.noise).trim_start_matches('+'),
                o.samples,
                if o.applied { "removed" } else { "NOT removed" }
            ));
        }
        if let Some((s0, s1)) = self.span_phase {
            s.push_str(&format!(
                "span phase t = {s0:.3}..{s1:.3} s: gains matched at one pressure per group (group mean / channel level)\n"
            ));
            for g in &self.gains {
                s.push_str(&format!(
                    "  {:<5} {} ± {} (group {})  ×{:.5} {}\n",
                    g.channel,
                    show(&g.channel, g.level),
                    show(&g.channel, g.se).trim_start_matches('+'),
                    g.group + 1,
                    g.factor,
                    if g.applied { "applied" } else { "NOT applied" }
                ));
            }
        }
        for w in &self.warnings {
            s.push_str(&format!("warning: {w}\n"));
        }
        s
    }
}

/// The first phase named `name` (or of `data.experiment` `name`) and its end (the
/// recording's last sample where it has none).
fn find_phase(rec: &Recording, name: &str) -> Option<(Phase, f64)> {
    let phase = rec.phases().into_iter().find(|p| p.name == name || p.experiment() == Some(name))?;
    let t_end = phase.t_end.unwrap_or_else(|| rec.sensors.t().last().copied().unwrap_or(phase.t_start));
    Some((phase, t_end))
}

/// The offset of one channel over the tare phase (not yet judged plausible).
fn measure_channel(rec: &Recording, phase: &Phase, channel: &str, rest: f64) -> Result<ChannelOffset> {
    let w = crate::input::window(&rec.sensors, phase, &[channel])?;
    let y = &w.cols[0];
    let (range, steady) = match stats::steady_part(&w.t, &[(y, Steady::Level)]) {
        Ok(r) if r.len() as f64 >= STEADY_FRACTION * w.t.len() as f64 => (r, true),
        Ok(r) => (r, false),
        Err(_) => (0..w.t.len(), false),
    };
    let f = stats::fit_line(&w.t[range.clone()], &y[range.clone()], false);
    Ok(ChannelOffset {
        channel: channel.to_string(),
        rest_value: rest,
        offset: f.level - rest,
        se: batch_means_se(&y[range.clone()]).unwrap_or(f.se_level),
        noise: f.sigma,
        samples: range.len(),
        steady,
        applied: false,
    })
}

/// Blocks of [`batch_means_se`].
pub const BATCHES: usize = 20;

/// Standard error of the mean of `y` by batch means: the scatter of the means of
/// [`BATCHES`] consecutive equal blocks, over √BATCHES. Interference (mains hum, an
/// inverter's ripple) is correlated from sample to sample but averages out within a
/// block of several periods; an autocorrelation-time correction counts it as slow
/// noise and overstated the tare's standard errors about twofold on the virtual rig
/// (and with them the friction forces' share of it). `None` below 10 samples a block.
fn batch_means_se(y: &[f64]) -> Option<f64> {
    let m = y.len() / BATCHES;
    if m < 10 {
        return None;
    }
    let means: Vec<f64> = y.chunks_exact(m).take(BATCHES).map(|b| b.iter().sum::<f64>() / m as f64).collect();
    Some(stats::mean_std(&means).1 / (BATCHES as f64).sqrt())
}

/// A value of `channel` in the unit a technician reads it in
/// ([`model::channel::Quantity::reading_unit`]).
fn show(channel: &str, v: f64) -> String {
    use model::channel::Quantity;
    match model::Channel::from_name(channel).map(|c| c.quantity()) {
        Some(q) => {
            let (k, unit) = q.reading_unit();
            let digits = if q == Quantity::Force { 2 } else { 4 };
            format!("{:+.digits$} {unit}", v * k)
        }
        None => format!("{v:+.6e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The offset estimate on synthetic noise: a known offset in white noise of σ
    /// comes back within 4 standard errors, and the standard error is σ/√n.
    #[test]
    fn offset_of_a_level_in_white_noise_is_the_mean_with_its_standard_error() {
        // Gaussian noise by Box–Muller from a 64-bit LCG (no dependency for a test).
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut uniform = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (sigma, offset, n) = (2000.0, 3500.0, 1000);
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 1e-3).collect();
        let y: Vec<f64> = (0..n)
            .map(|_| {
                let (u1, u2) = (uniform(), uniform());
                offset + sigma * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
            })
            .collect();
        let r = stats::steady_part(&t, &[(&y, Steady::Level)]).unwrap();
        assert!(r.len() as f64 >= STEADY_FRACTION * n as f64, "white noise is steady: {r:?}");
        let f = stats::fit_line(&t[r.clone()], &y[r.clone()], false);
        let want_se = sigma / (r.len() as f64).sqrt();
        assert!((f.se_level / want_se - 1.0).abs() < 0.2, "se {} vs {want_se}", f.se_level);
        assert!((f.level - offset).abs() < 4.0 * f.se_level, "{} vs {offset}", f.level);
    }

    #[test]
    fn batch_means_see_white_noise_and_average_out_hum() {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut uniform = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (sigma, n) = (5000.0, 1000);
        let white: Vec<f64> = (0..n)
            .map(|_| sigma * (-2.0 * uniform().ln()).sqrt() * (std::f64::consts::TAU * uniform()).cos())
            .collect();
        let want = sigma / (n as f64).sqrt();
        let se = batch_means_se(&white).unwrap();
        assert!((se / want - 1.0).abs() < 0.4, "white: {se} vs {want}");
        // 50 Hz hum of 0.4σ and 730 Hz ripple of 0.6σ at 1 kHz: the mean of whole
        // seconds hardly moves, so the standard error stays the white noise's, where
        // the autocorrelation correction inflates it.
        let hum: Vec<f64> = white
            .iter()
            .enumerate()
            .map(|(i, w)| {
                let t = i as f64 * 1e-3;
                w + 0.4 * sigma * (std::f64::consts::TAU * 50.0 * t + 0.3).sin()
                    + 0.6 * sigma * (std::f64::consts::TAU * 730.0 * t + 1.1).sin()
            })
            .collect();
        let se_hum = batch_means_se(&hum).unwrap();
        assert!((se_hum / se - 1.0).abs() < 0.2, "with hum {se_hum} vs {se}");
        assert_eq!(batch_means_se(&white[..150]), None);
    }

    #[test]
    fn a_decaying_pressure_is_not_steady() {
        let t: Vec<f64> = (0..1000).map(|i| i as f64 * 1e-3).collect();
        let y: Vec<f64> = t.iter().map(|t| 5e5 * (-t / 0.3).exp() + 100.0 * (t * 7919.0).sin()).collect();
        let steady = match stats::steady_part(&t, &[(&y, Steady::Level)]) {
            Ok(r) => r.len() as f64 >= STEADY_FRACTION * t.len() as f64,
            Err(_) => false,
        };
        assert!(!steady);
    }

    #[test]
    fn values_read_in_the_channels_units() {
        assert_eq!(show("p_A", 1e5), "+1.0000 bar");
        assert_eq!(show("q_m", 1.0 / 60_000.0), "+1.0000 L/min");
        assert_eq!(show("F_L", -3.0), "-3.00 N");
    }

    #[test]
    fn without_a_tare_phase_the_report_says_so() {
        let r = TareReport::default();
        assert_eq!(r.text(), format!("note: {NO_TARE}\n"));
        assert_eq!(r.to_json()["note"], NO_TARE);
    }
}
