//! `identify valve-timing --write-rig`: the model's valve parameters from measured
//! pressure-based times (MODEL.md §2).
//!
//! The measured t_SOD … t_SCR include the fluid's compressibility and the
//! transmitter's response, so they are not the model's solenoid delays and natural
//! frequencies. This module rebuilds the valve-timing bench in the model
//! (`model::circuits::timing_bench`) with a set-up estimated from the recording —
//! flow from the open-valve pressure and the rig's k_v, bypass from the closed
//! level, volume from the steepest pressure rise (dp/dt = β·q/V once the valve has
//! closed) — and the transmitter's response time from the rig's sensor list, then
//! chooses per edge the delay and ω together: the delay that puts the simulated
//! 10 % time on the measured one, and the ω for which the simulated 10 → 90 % time
//! at that delay matches the measured one (bisection in log ω: the motion time falls
//! monotonically with ω). On sampled crossings the delay moves the edge against the
//! samples, so it cannot be found as a shift after ω ([`BenchModel::fit`]).
//! Written: t_SOD/omega_on and t_SCD/omega_off from the match, t_SOR and t_SCR as
//! measured (the rig file's published, pressure-based times). ω's standard error
//! (printed, and `model` in the JSON) is the change of the matched ω over the
//! standard errors of the mean times ([`Report::model_edge`]).

use crate::error::{IdentifyError, Result};
use crate::stats::median;
use crate::timing::{Report, ValveTiming};
use config::rigwrite::{quantity, Change, RigEdit};
use model::circuits::timing_bench::{TimingBench, TimingBenchSetup};
use model::components::transmitter::FirstOrderLag;
use model::rig::{ReliefParams, Rig, Valve};
use model::Channel;
use std::collections::BTreeMap;
use std::path::Path;

/// The model parameters matched for one edge direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Matched {
    /// Solenoid delay [s].
    pub delay: f64,
    /// Natural frequency [rad/s].
    pub omega: f64,
    /// Simulated command → 10 % time with these parameters [s].
    pub t10: f64,
    /// Simulated 10 → 90 % time [s].
    pub motion: f64,
}

/// The simulated valve-timing bench of one valve, settled in both states.
#[derive(Debug, Clone)]
pub struct BenchModel {
    valve: Valve,
    /// Settled de-energised, and settled energised.
    settled: [TimingBench; 2],
    levels: [f64; 2],
    tau: f64,
    /// Sample period and command → first sample time, when the crossing times are
    /// to be taken from samples the way the measurement takes them.
    sampling: Option<(f64, f64)>,
}

impl BenchModel {
    /// Builds and settles the bench for `valve` of `rig` with `setup`; `tau` is the
    /// pressure transmitter's response time.
    pub fn new(rig: &Rig, valve: Valve, setup: TimingBenchSetup, tau: f64) -> std::result::Result<BenchModel, String> {
        let mut off = TimingBench::new(rig, valve, setup, Default::default());
        off.advance(0.5).map_err(|e| e.to_string())?;
        let mut on = off.clone();
        on.command(true);
        on.advance(1.0).map_err(|e| e.to_string())?;
        let levels = [off.p_v1(), on.p_v1()];
        Ok(BenchModel { valve, settled: [off, on], levels, tau, sampling: None })
    }

    /// Takes the crossing times from the simulated transmitter signal sampled every
    /// `period`, the first sample `phase` after the command, interpolated as the
    /// measurement interpolates ([`crate::timing::crossings`]) instead of from the
    /// continuous signal. At 1 kHz a 2–3 ms edge's sampled 10 % time comes out
    /// ≈ 0.2 ms early and its 10–90 % time ≈ 0.3 ms long; a bench model matched to
    /// measured times must carry the same error, or ω absorbs it (40 % low for the
    /// LCU valves).
    pub fn with_sampling(mut self, period: f64, phase: f64) -> BenchModel {
        self.sampling = Some((period, phase));
        self
    }

    /// Simulated (command → 10 %, 10 → 90 %) of the edge to `energise` with solenoid
    /// delay `delay` and natural frequency `omega` on that edge.
    pub fn times(&self, energise: bool, delay: f64, omega: f64) -> std::result::Result<(f64, f64), String> {
        let from = usize::from(!energise);
        let mut b = self.settled[from].clone();
        let p = &mut b.net.valves[0].params;
        if energise {
            p.t_sod = delay;
            p.omega_on = omega;
        } else {
            p.t_scd = delay;
            p.omega_off = omega;
        }
        let (p0, p1) = (self.levels[from], self.levels[1 - from]);
        let d = p1 - p0;
        let (l10, l90) = (p0 + 0.1 * d, p0 + 0.9 * d);
        let t0 = b.time();
        b.command(energise);
        let dt = 2e-5;
        // The transmitter's first-order lag, exact for an input linear over dt.
        let mut lag = FirstOrderLag::new(self.tau);
        lag.follow_after(p0, 0.0);
        let (mut prev_t, mut prev_y) = (0.0, p0);
        let mut t10 = None;
        let mut t90 = None;
        // Samples: three before the command (settled), then one every period.
        let mut samples: Vec<(f64, f64)> = Vec::new();
        let mut next_sample = 0.0;
        if let Some((period, phase)) = self.sampling {
            samples.extend((1..=3).rev().map(|j| (phase - j as f64 * period, p0)));
            next_sample = phase;
        }
        let mut after_90 = 0;
        let limit = delay + 200.0 / omega + 0.2;
        let mut t = 0.0;
        while t < limit {
            t += dt;
            b.advance(t0 + t).map_err(|e| e.to_string())?;
            let y = lag.follow_after(b.p_v1(), dt);
            if t10.is_none() && (y - l10) * d.signum() >= 0.0 {
                t10 = Some(prev_t + (l10 - prev_y) / (y - prev_y) * (t - prev_t));
            }
            if t90.is_none() && (y - l90) * d.signum() >= 0.0 {
                t90 = Some(prev_t + (l90 - prev_y) / (y - prev_y) * (t - prev_t));
            }
            match self.sampling {
                None => {
                    if let Some(t90) = t90 {
                        let t10 = t10.unwrap_or(t90);
                        return Ok((t10, t90 - t10));
                    }
                }
                Some((period, _)) => {
                    while next_sample <= t {
                        let ys = prev_y + (y - prev_y) * (next_sample - prev_t) / (t - prev_t);
                        samples.push((next_sample, ys));
                        next_sample += period;
                        if t90.is_some() {
                            after_90 += 1;
                        }
                    }
                    // The cubic interpolation needs two samples beyond the crossing.
                    if after_90 >= 3 {
                        let (ts, ys): (Vec<f64>, Vec<f64>) = samples.iter().copied().unzip();
                        let (t10, t90) = crate::timing::crossings(&ts, &ys, 3, l10, l90)?;
                        return Ok((t10, t90 - t10));
                    }
                }
            }
            (prev_t, prev_y) = (t, y);
        }
        Err(format!("{}: the simulated pressure never reached 90 % of its change", self.valve.name()))
    }

    /// The (delay, ω) whose simulated crossing times match `t10` and `motion`.
    ///
    /// Both are solved together: for a trial ω the delay is the one whose simulated
    /// 10 % time is `t10` ([`BenchModel::delay_for`]), and ω is searched until the
    /// simulated 10–90 % time at that delay is `motion` ([`BenchModel::omega_for`]).
    /// With continuous crossings a delay only shifts the response, so this is the
    /// 10 % time's difference; with sampled crossings ([`BenchModel::with_sampling`])
    /// the delay also moves the edge against the samples, and the sampled 10–90 % time
    /// changes with the delay's sub-sample phase by up to 0.2 ms at 1 kHz — several
    /// times what ω changes it by on a fast valve (a 2–3 ms closing edge on a stiff
    /// bench: 0.04 ms for 10 % of ω). Alternating between ω at a fixed delay and the
    /// delay at a fixed ω therefore does not converge there: stopping after a few
    /// passes left ω 8–16 % low on such valves (their own noise-free sampled times
    /// at 6.5 ms and 2700 rad/s gave back 6.42 ms and 2409 rad/s).
    pub fn fit(&self, energise: bool, t10: f64, motion: f64, omega0: f64) -> std::result::Result<Matched, String> {
        let omega = self.omega_for(energise, t10, motion, omega0)?;
        let (delay, t10_sim, m_sim) = self.delay_for(energise, omega, t10, None)?;
        Ok(Matched { delay, omega, t10: t10_sim, motion: m_sim })
    }

    /// The delay (≥ 0) whose simulated 10 % time with natural frequency `omega` is
    /// `t10`, with the simulated (10 % time, 10–90 % time) there; `guess` is where to
    /// start. The 10 % time rises monotonically with the delay (sampled: with a slope
    /// between about 0.5 and 2, as the edge moves against the samples): secant steps
    /// kept inside a bracket, bisection when a step leaves it.
    pub fn delay_for(
        &self,
        energise: bool,
        omega: f64,
        t10: f64,
        guess: Option<f64>,
    ) -> std::result::Result<(f64, f64, f64), String> {
        // A zero delay would put the solenoid edge exactly on the command instant,
        // which the integrator's break-point logic does not see: start from 1 ms.
        const REF: f64 = 1e-3;
        // Well inside the write-back's 0.1 ms acceptance and the noise of a mean of
        // a few edges.
        const TOL: f64 = 1e-8;
        let at = |d: f64| self.times(energise, d, omega);
        let mut d0 = guess.unwrap_or(REF).max(0.0);
        let (mut t0, mut m0) = at(d0)?;
        if guess.is_none() {
            // A pure shift from the reference delay: exact for continuous crossings.
            let d = (d0 + t10 - t0).max(0.0);
            if d != d0 {
                d0 = d;
                (t0, m0) = at(d0)?;
            }
        }
        // Bracket (delay with t10_sim below, delay with t10_sim above the target).
        let (mut lo, mut hi): (Option<f64>, Option<f64>) = (None, None);
        let mut prev: Option<(f64, f64)> = None;
        for _ in 0..40 {
            let f0 = t0 - t10;
            if f0.abs() < TOL {
                break;
            }
            if f0 < 0.0 {
                lo = Some(lo.map_or(d0, |l: f64| l.max(d0)));
            } else {
                hi = Some(hi.map_or(d0, |h: f64| h.min(d0)));
            }
            if f0 > 0.0 && d0 == 0.0 {
                // Even no delay is too late: the bench model cannot match (the caller
                // checks the residual).
                break;
            }
            // Secant through the last two points, slope 1 (a pure shift) for the first.
            let slope = match prev {
                Some((dp, fp)) if (d0 - dp).abs() > 0.0 && (f0 - fp) / (d0 - dp) > 0.0 => (f0 - fp) / (d0 - dp),
                _ => 1.0,
            };
            let mut d = (d0 - f0 / slope).max(0.0);
            if let (Some(l), Some(h)) = (lo, hi) {
                if d <= l.min(h) || d >= l.max(h) {
                    d = 0.5 * (l + h);
                }
            }
            if (d - d0).abs() < 1e-12 {
                break;
            }
            prev = Some((d0, f0));
            d0 = d;
            (t0, m0) = at(d0)?;
        }
        Ok((d0, t0, m0))
    }

    /// The ω for which the simulated 10–90 % time is `motion` at the delay that puts
    /// the simulated 10 % time at `t10` ([`BenchModel::delay_for`]).
    ///
    /// The motion time falls with ω until the valve is so fast that the bench's own
    /// response dominates (at extreme ω it may even rise again, numerically): a coarse
    /// log-spaced scan from ω0/30 to 30·ω0 brackets the measured time on the first
    /// falling stretch, then bisection in log ω refines it.
    fn omega_for(&self, energise: bool, t10: f64, motion: f64, omega0: f64) -> std::result::Result<f64, String> {
        let mut guess = None;
        let mut m_at = |lw: f64| -> std::result::Result<f64, String> {
            let (d, _, m) = self.delay_for(energise, lw.exp(), t10, guess)?;
            guess = Some(d);
            Ok(m)
        };
        let grid: Vec<f64> = (0..=16).map(|k| (omega0 / 30.0).ln() + k as f64 * (900f64).ln() / 16.0).collect();
        let mut vals = Vec::with_capacity(grid.len());
        let mut bracket = None;
        for (k, &lw) in grid.iter().enumerate() {
            let m = m_at(lw)?;
            vals.push(m);
            if k > 0 && vals[k - 1] >= motion && m <= motion {
                bracket = Some((grid[k - 1], lw));
                break;
            }
        }
        let Some((mut lo, mut hi)) = bracket else {
            let fastest = vals.iter().copied().fold(f64::INFINITY, f64::min);
            return Err(format!(
                "measured 10–90 % time {:.3} ms is outside what the bench model gives for ω in {:.0}..{:.0} rad/s \
                 (fastest {:.3} ms, slowest {:.3} ms)",
                motion * 1e3,
                omega0 / 30.0,
                omega0 * 30.0,
                fastest * 1e3,
                vals.first().copied().unwrap_or(f64::NAN) * 1e3
            ));
        };
        // To 1e-5 in log ω (0.001 %), or the motion time to 10 ns.
        while hi - lo > 1e-5 {
            let mid = 0.5 * (lo + hi);
            let m = m_at(mid)?;
            if (m - motion).abs() < 1e-8 {
                lo = mid;
                hi = mid;
                break;
            }
            if m > motion {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Ok((0.5 * (lo + hi)).exp())
    }
}

/// The bench set-up estimated from the recording (see the module docs).
pub fn estimate_setup(r: &Report, name: &str) -> Option<TimingBenchSetup> {
    let rig = &r.rig.rig;
    let valve = Valve::from_name(name)?;
    let v = r.valves.get(name)?;
    let hi: Vec<f64> = v.edges.iter().map(|e| e.p_before.max(e.p_after)).collect();
    let lo: Vec<f64> = v.edges.iter().map(|e| e.p_before.min(e.p_after)).collect();
    let (p_hi, p_lo) = (median(&hi), median(&lo));
    let q = r.bench.flow.unwrap_or_else(|| rig.valve(valve).k_v(true, rig.fluid.density) * p_lo.max(0.0).sqrt());
    let k_by = 1e-9;
    // Steepest rise of the pressure at the port, with the transmitter's first-order
    // lag undone (u = y + τ·dy/dt), which otherwise flattens the rise.
    let tau = r.rig.sensor(Channel::ValvePort1.name()).and_then(|s| s.response_time).unwrap_or(0.0);
    let mut slopes = Vec::new();
    for tr in v.edges.iter().map(|e| &e.trace) {
        if tr.len() < 4 {
            continue;
        }
        let u: Vec<(f64, f64)> = (1..tr.len() - 1)
            .map(|i| {
                let dy = (tr[i + 1].1 - tr[i - 1].1) / (tr[i + 1].0 - tr[i - 1].0);
                (tr[i].0, tr[i].1 + tau * dy)
            })
            .collect();
        let s = u.windows(2).map(|w| (w[1].1 - w[0].1) / (w[1].0 - w[0].0)).fold(0.0, f64::max);
        if s > 0.0 {
            slopes.push(s);
        }
    }
    let volume = match r.bench.volume {
        Some(v) => v,
        None if slopes.is_empty() => 5e-5,
        None => (rig.fluid.bulk_modulus * q / median(&slopes)).clamp(1e-6, 1e-2),
    };
    Some(TimingBenchSetup {
        volume,
        flow: q,
        bypass: ReliefParams { p_set: (p_hi - q / k_by).max(p_lo), k: k_by },
        tank_pressure: 0.0,
    })
}

/// One edge direction matched.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MatchedEdge {
    /// The energising edge (else the de-energising one).
    energise: bool,
    /// The model's delay and ω.
    matched: Matched,
    /// The measured (sampled) 10 → 90 % time [s], mean over the edges.
    motion: f64,
    /// Edges averaged.
    edges: usize,
    /// Standard error of ω [rad/s]: half the ω range that the standard error of the
    /// mean 10 → 90 % time spans, and that of the mean 10 % time (which moves the
    /// sampled motion time through the delay's sub-sample phase), in quadrature.
    /// `None` for a single edge, or when the bench volume was not given (ω is then not
    /// determined by the data: a smaller volume with a slower valve gives the same
    /// times). On the UFSC and rebuilt truths' valve-timing recordings the ω errors
    /// are 1.25 and 1.48 of these RMS (tests/identify_truths.rs).
    omega_se: Option<f64>,
}

/// A valve's bench model matched to its measured times ([`match_all`]): the set-up
/// used and the edges matched, or why it could not be matched.
pub(crate) type ValveMatch = std::result::Result<(TimingBenchSetup, Vec<MatchedEdge>), String>;

/// The pressure transmitter's response time the bench models use (the rig's `p_v1`).
fn transmitter_tau(r: &Report) -> f64 {
    r.rig.sensor(Channel::ValvePort1.name()).and_then(|s| s.response_time).unwrap_or(0.0)
}

/// [`match_valve`] for every valve of the report with what it knows of the bench
/// (`r.bench`), by valve name.
pub(crate) fn match_all(r: &Report) -> BTreeMap<String, ValveMatch> {
    let tau = transmitter_tau(r);
    r.valves
        .iter()
        .filter_map(|(name, vt)| Some((name.clone(), match_valve(r, Valve::from_name(name)?, vt, tau))))
        .collect()
}

/// The bench model of `valve` matched to its measured (sampled) times: the set-up
/// used and, per edge direction with both times measured, `(energise, matched,
/// measured motion time)`. A known volume is used as is; an estimated one is an upper
/// bound, halved until the model can match.
fn match_valve(
    r: &Report,
    valve: Valve,
    vt: &ValveTiming,
    tau: f64,
) -> std::result::Result<(TimingBenchSetup, Vec<MatchedEdge>), String> {
    let name = valve.name();
    let setup0 = estimate_setup(r, name).ok_or("cannot estimate the valve-timing bench set-up")?;
    let st = vt.stats();
    let p = r.rig.rig.valve(valve);
    // The bench model samples its signal as the recording sampled this valve's edges.
    let period = median(&vt.edges.iter().map(|e| e.sampling.0).collect::<Vec<_>>());
    let phase = median(&vt.edges.iter().map(|e| e.sampling.1).collect::<Vec<_>>());
    let mut last_err = String::new();
    let tries = if r.bench.volume.is_some() { 1 } else { 10 };
    'tries: for k in 0..tries {
        let setup = TimingBenchSetup { volume: setup0.volume * 0.5f64.powi(k), ..setup0 };
        let bm = match BenchModel::new(&r.rig.rig, valve, setup, tau) {
            Ok(b) => b.with_sampling(period, phase),
            Err(x) => {
                last_err = x;
                continue;
            }
        };
        let mut found = Vec::new();
        for (energise, (sd, sr)) in [(true, (st[0], st[1])), (false, (st[2], st[3]))] {
            let (Some(sd), Some(sr)) = (sd, sr) else { continue };
            let omega0 = if energise { p.omega_on } else { p.omega_off };
            match bm.fit(energise, sd.mean, sr.mean, omega0) {
                Ok(m) if (m.t10 - sd.mean).abs() <= 1e-4 && (m.motion - sr.mean).abs() <= 1e-4 => {
                    // ω at the motion time ± its standard error, and at the 10 % time
                    // ± its own (on sampled crossings the delay's sub-sample phase
                    // moves the sampled motion time), added in quadrature.
                    let (se_m, se_d) = (sr.std / (sr.n as f64).sqrt(), sd.std / (sd.n as f64).sqrt());
                    let omega_se = (r.bench.volume.is_some() && sr.n >= 2 && se_m > 0.0)
                        .then(|| {
                            let half = |t10: [f64; 2], motion: [f64; 2]| -> Option<f64> {
                                let a = bm.omega_for(energise, t10[0], motion[0], m.omega).ok()?;
                                let b = bm.omega_for(energise, t10[1], motion[1], m.omega).ok()?;
                                Some(0.5 * (a - b).abs())
                            };
                            let by_motion = half([sd.mean; 2], [sr.mean - se_m, sr.mean + se_m])?;
                            let by_t10 = half([sd.mean - se_d, sd.mean + se_d], [sr.mean; 2])?;
                            Some(by_motion.hypot(by_t10))
                        })
                        .flatten();
                    found.push(MatchedEdge { energise, matched: m, motion: sr.mean, edges: sr.n, omega_se })
                }
                Ok(m) => {
                    last_err = format!(
                        "the bench model matches the measured times only to {:+.3} / {:+.3} ms",
                        (m.t10 - sd.mean) * 1e3,
                        (m.motion - sr.mean) * 1e3
                    );
                    continue 'tries;
                }
                Err(x) => {
                    last_err = x;
                    continue 'tries;
                }
            }
        }
        return Ok((setup, found));
    }
    Err(last_err)
}

/// The measured times corrected for the sampling, per valve `[t_SOD, t_SOR, t_SCD,
/// t_SCR]`: the bench model matched to the sampled crossing times
/// ([`BenchModel::with_sampling`], `matches` from [`match_all`]), then its crossing
/// times of the continuous signal.
///
/// Why: 1 kHz samples see a 2–3 ms edge at three or four points, and the edge starts
/// with a kink (the valve begins to open), which no interpolation between samples
/// follows: on the virtual rig the sampled 10 % time comes out up to 0.12 ms early
/// and the 10–90 % time as much too long, for every edge alike, so averaging cycles
/// does not remove it. The model's pressure response knows the shape; what it cannot
/// match is an error (`Err`) and the sampled time stands.
pub(crate) fn sampling_corrected(
    r: &Report,
    matches: &BTreeMap<String, ValveMatch>,
) -> BTreeMap<String, std::result::Result<[Option<f64>; 4], String>> {
    let tau = transmitter_tau(r);
    let mut out = BTreeMap::new();
    for (name, m) in matches {
        let Some(valve) = Valve::from_name(name) else { continue };
        let got = m.clone().and_then(|(setup, found)| {
            let bm = BenchModel::new(&r.rig.rig, valve, setup, tau)?;
            let mut c = [None; 4];
            for MatchedEdge { energise, matched: m, .. } in found {
                let (t10, motion) = bm.times(energise, m.delay, m.omega)?;
                let i = if energise { 0 } else { 2 };
                (c[i], c[i + 1]) = (Some(t10), Some(motion));
            }
            Ok(c)
        });
        out.insert(name.clone(), got);
    }
    out
}

/// Matches and writes every valve of the report (see the module docs).
///
/// The bench volume is only bounded by the data: at 1 kHz the steepest sampled rise
/// is limited by the valve's own motion, so β·q/slope is an upper bound. The
/// largest volume at or below it (halving from the bound) for which every edge of
/// the valve can be matched is used, unless the user gave the volume
/// ([`crate::timing::BenchKnown`]): then ω and the delay are determined, otherwise only the
/// crossing times are guaranteed (a smaller volume with a slower valve gives the
/// same times).
///
/// `progress(done, total, valve)` is called before each valve's bench model is
/// matched (the slow part: a second or more for a whole bench).
pub fn write_rig_reporting(
    r: &Report,
    path: &Path,
    progress: &mut dyn FnMut(usize, usize, &str),
) -> Result<Vec<Change>> {
    let mut e = RigEdit::open(path)?;
    let tau = transmitter_tau(r);
    let mut skipped = Vec::new();
    let matches = current_matches(r);
    for (i, name) in r.valves.keys().enumerate() {
        progress(i, r.valves.len(), name);
        let Some(m) = matches.get(name.as_str()) else { continue };
        if estimate_setup(r, name).is_none() {
            return Err(IdentifyError::Fit(format!("{name}: cannot estimate the valve-timing bench set-up")));
        }
        let (setup, found) = match m.clone() {
            Ok(x) => x,
            Err(x) => {
                skipped.push(format!("{name}: {x}"));
                continue;
            }
        };
        eprintln!(
            "{name}: bench model with q = {:.2} L/min, V = {:.1} cm³, bypass {:.1} bar, transmitter {:.2} ms",
            setup.flow * 6e4,
            setup.volume * 1e6,
            setup.bypass.p_set / 1e5,
            tau * 1e3
        );
        let t = ["valves", name.as_str()];
        for MatchedEdge { energise, matched: m, motion, edges, omega_se } in found {
            let (kd, kw, kr) = if energise { ("t_SOD", "omega_on", "t_SOR") } else { ("t_SCD", "omega_off", "t_SCR") };
            match omega_se {
                Some(se) => eprintln!(
                    "  {kw} = {:.1} ± {se:.1} rad/s (± from the standard errors of the mean 10 % and 10–90 % times, {edges} edges)",
                    m.omega
                ),
                None if r.bench.volume.is_none() => eprintln!(
                    "  {kw} = {:.1} rad/s, no standard error: without --bench-volume the data bound the volume, \
                     not ω (a smaller volume with a slower valve gives the same times)",
                    m.omega
                ),
                None => eprintln!("  {kw} = {:.1} rad/s, no standard error ({edges} edge)", m.omega),
            }
            e.set(&t, kd, quantity(m.delay * 1e3, "ms"));
            e.set(&t, kw, quantity(m.omega, "rad/s"));
            e.set(&t, kr, quantity(motion * 1e3, "ms"));
        }
    }
    for w in &skipped {
        eprintln!("warning: not written: {w}");
    }
    if e.changes().is_empty() {
        return Err(IdentifyError::Fit(format!("no valve edge could be matched: {}", skipped.join("; "))));
    }
    Ok(e.save()?)
}

impl Report {
    /// The model's solenoid delay and ω matched to `valve`'s energising (or
    /// de-energising) edges with the bench as [`Report::bench`] knows it, and ω's
    /// standard error: what `--write-rig` writes. `None` where the edge was not
    /// matched (or the valve is unknown).
    pub fn model_edge(&self, valve: &str, energise: bool) -> Option<(Matched, Option<f64>)> {
        edge_of(&current_matches(self), valve, energise)
    }
}

/// The bench models matched with the bench as `r.bench` knows it: the analysis's,
/// unless the caller changed what is known of the bench since (then matched again).
pub(crate) fn current_matches(r: &Report) -> std::borrow::Cow<'_, BTreeMap<String, ValveMatch>> {
    match &r.matched {
        Some((bench, m)) if *bench == r.bench => std::borrow::Cow::Borrowed(m),
        _ => std::borrow::Cow::Owned(match_all(r)),
    }
}

/// `valve`'s matched energising (or de-energising) edge in `matches`, with ω's
/// standard error.
pub(crate) fn edge_of(
    matches: &BTreeMap<String, ValveMatch>,
    valve: &str,
    energise: bool,
) -> Option<(Matched, Option<f64>)> {
    let (_, found) = matches.get(valve)?.as_ref().ok()?;
    found.iter().find(|e| e.energise == energise).map(|e| (e.matched, e.omega_se))
}

/// The valve-timing report: its analysis (JSON, text, plot) from [`crate::timing`],
/// its write-back from here — so the analysis does not depend on the write-back.
impl crate::Report for Report {
    fn to_json(&self) -> serde_json::Value {
        Report::to_json(self)
    }
    fn text(&self) -> String {
        Report::text(self)
    }
    fn plot(&self, path: &Path) -> Result<()> {
        Report::plot(self, path)
    }
    /// Writes the model parameters (solenoid delays t_SOD/t_SCD and ω_on/ω_off) per
    /// valve, found by matching the simulated valve-timing bench to the measured
    /// crossing times.
    fn write_rig_reporting(&self, path: &Path, progress: &mut crate::Progress<'_>) -> Result<Vec<Change>> {
        write_rig_reporting(self, path, progress)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::timing::crossings;

    /// The sampled (command → 10 %, 10 → 90 %) times of a de-energising edge, taken
    /// independently of [`BenchModel::times`]: the bench simulated at 10 µs steps,
    /// the transmitter's lag followed at every step, 1 kHz samples from 3 ms before the
    /// command (on the command's instant, as the virtual rig samples), the measured
    /// edge's crossings ([`crossings`]) between the settled levels.
    fn sampled_closing(rig: &Rig, valve: Valve, setup: TimingBenchSetup, tau: f64) -> (f64, f64) {
        let mut b = TimingBench::new(rig, valve, setup, Default::default());
        b.advance(0.5).unwrap();
        let p_off = b.p_v1();
        b.command(true);
        b.advance(1.5).unwrap();
        let p_on = b.p_v1();
        let t0 = b.time();
        b.command(false);
        let (h, per_sample) = (1e-5, 100);
        let mut lag = FirstOrderLag::new(tau);
        lag.follow_after(p_on, 0.0);
        let (mut t, mut y) = (vec![-3e-3, -2e-3, -1e-3, 0.0], vec![p_on; 4]);
        for k in 1..=3000 {
            b.advance(t0 + k as f64 * h).unwrap();
            let s = lag.follow_after(b.p_v1(), h);
            if k % per_sample == 0 {
                t.push(k as f64 * h);
                y.push(s);
            }
        }
        let d = p_off - p_on;
        let (t10, t90) = crossings(&t, &y, 3, p_on + 0.1 * d, p_on + 0.9 * d).unwrap();
        (t10, t90 - t10)
    }

    #[test]
    fn sampled_fit_recovers_a_fast_closing_valve_whatever_its_delays_phase_against_the_samples() {
        // A fast LCU valve closing on a stiff bench: its 10–90 % time is dominated by
        // V/β and the transmitter, and the sampled 10–90 % time moves more with the
        // delay's sub-sample phase (≈ 0.2 ms over a sample period) than with ω (≈ 0.04
        // ms for 10 %). The delay and ω must be matched together: matched one after
        // the other (four alternating passes), ω came out 8–11 % low here.
        let mut rig = model::rig::reference::ufsc();
        rig.fluid.bulk_modulus = 1.5e9;
        let valve = Valve::RB;
        let setup = TimingBenchSetup {
            volume: 5e-5,
            flow: 14.0 / 6e4,
            bypass: ReliefParams { p_set: 40e5, k: 1e-9 },
            tank_pressure: 0.0,
        };
        let tau = 1e-3;
        let omega = 2700.0;
        for t_scd in [6.0e-3, 6.25e-3, 6.5e-3, 6.75e-3] {
            let mut truth = rig.clone();
            let p = &mut truth.valves[valve.index()];
            (p.t_scd, p.omega_off) = (t_scd, omega);
            let (t10, motion) = sampled_closing(&truth, valve, setup, tau);
            // The bench model knows the bench, not the valve's timing (the rig's
            // documented 9 ms and 2000 rad/s).
            let bm = BenchModel::new(&rig, valve, setup, tau).unwrap().with_sampling(1e-3, 0.0);
            let m = bm.fit(false, t10, motion, rig.valve(valve).omega_off).unwrap();
            assert!(
                (m.delay - t_scd).abs() < 5e-6 && (m.omega / omega - 1.0).abs() < 0.01,
                "t_SCD {:.3} ms: matched {:.4} ms, ω {:.1} rad/s (sampled times {:.4} / {:.4} ms)",
                t_scd * 1e3,
                m.delay * 1e3,
                m.omega,
                t10 * 1e3,
                motion * 1e3
            );
        }
    }
}
