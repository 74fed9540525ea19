//! `identify valve-timing`: response times of on/off valves from command edges and
//! the pressure trace of the valve-timing bench (MODEL.md §2, §7).
//!
//! For every edge of the valve under test (its column in `/bench/command`) inside a
//! `valve-timing` window: the pressure baseline before the edge and the settled
//! level after it are robust state levels (medians of the last 40 % of the stretch
//! before the edge and of the stretch before the next edge), the thresholds are 10 %
//! and 90 % of the change, and the crossing times are interpolated linearly between
//! samples (sub-sample resolution). No filter is applied unless the noise exceeds
//! 2 % of the change, and then only a symmetric (zero-phase) 3-tap filter: a causal
//! filter would shift the crossings by its group delay. Delay = edge → 10 %,
//! motion = 10 % → 90 %: energising edges give t_SOD/t_SOR, de-energising edges
//! t_SCD/t_SCR. Edges whose change is not distinguishable from the noise are
//! rejected with a warning.
//!
//! Sampled at 1 kHz, an edge of 2–3 ms is three or four samples, and it starts with a
//! kink where the valve begins to open: no interpolation between samples follows it,
//! and the 10 % time comes out up to 0.12 ms early (the 10–90 % time as much too
//! long), alike in every cycle. The report therefore also gives each time corrected
//! for the sampling: the valve-timing bench model matched to the sampled times, then
//! read on its continuous signal ([`crate::timing_match::sampling_corrected`];
//! `corrected` in the JSON).
//!
//! These are pressure-based times (they include the fluid's compressibility and the
//! transmitter's response), not the model's parameters: `--write-rig` finds the
//! model's solenoid delay and ω by simulating the model's valve-timing bench
//! ([`crate::timing_match`]) until its crossing times match the measured ones. The
//! JSON's `model` per valve gives them (`t_SOD`, `omega_on`, `t_SCD`, `omega_off`, SI)
//! with ω's standard error (`omega_on_se`, `omega_off_se`: from the standard errors
//! of the mean 10 % and 10–90 % times; null without `--bench-volume`, when the data
//! bound the bench volume but do not determine ω, or with a single edge).

use crate::error::{IdentifyError, Result};
use crate::input::{label, Dataset};
use crate::plot::{edge_grid, EdgeGrid, EdgeGroup, EdgePanel, Mark};
use crate::stats::{mad_sigma, mean_std, median};
use model::Channel;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::Path;

/// Where an edge's time comes from, best first: a late tick sends its command late,
/// so only the first two say when the valve was really switched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgeClock {
    /// The booster board's own time stamp of the output change (`/bench/valve_edges`).
    Board,
    /// When the command left for the boosters (`t_sent` of `/bench/command`).
    Sent,
    /// The command's tick (`t`): late by however late the tick was.
    Tick,
}

impl EdgeClock {
    /// Name in the JSON report.
    pub fn as_str(self) -> &'static str {
        match self {
            EdgeClock::Board => "board",
            EdgeClock::Sent => "t_sent",
            EdgeClock::Tick => "t",
        }
    }
}

/// The board edge of `valve` switching to `on` for the command with `seq`, at `t`
/// (that command's tick): the board's report names the command; a report without one
/// counts if it is the first of that valve and state within 50 ms after the tick.
fn board_edge(edges: &[recording::ValveEdge], valve: usize, on: bool, seq: u64, t: f64) -> Option<f64> {
    let same = |e: &&recording::ValveEdge| usize::from(e.valve) == valve && (e.state != 0) == on;
    edges.iter().filter(same).find(|e| e.command_seq == Some(seq)).map(|e| e.t).or_else(|| {
        edges.iter().filter(same).filter(|e| e.command_seq.is_none() && e.t >= t && e.t < t + 0.05).map(|e| e.t).next()
    })
}

/// One analysed command edge.
#[derive(Debug, Clone)]
pub struct Edge {
    /// Window label.
    pub window: String,
    /// Energising (0 → 1) or de-energising edge.
    pub energise: bool,
    /// When the command reached the valve [s]: the board's edge time, else the
    /// command's `t_sent`, else its tick's `t` ([`EdgeClock`]).
    pub t_cmd: f64,
    /// Where `t_cmd` comes from.
    pub clock: EdgeClock,
    /// Baseline before the edge [Pa].
    pub p_before: f64,
    /// Settled level after the edge [Pa].
    pub p_after: f64,
    /// 10 % and 90 % thresholds [Pa].
    pub thresholds: (f64, f64),
    /// Noise (robust σ) of the levels [Pa].
    pub noise: f64,
    /// Time of the 10 % crossing [s].
    pub t10: f64,
    /// Time of the 90 % crossing [s].
    pub t90: f64,
    /// Whether the zero-phase filter was applied.
    pub filtered: bool,
    /// Sample period around the edge [s] and the time from the command to the first
    /// sample at or after it [s]: how the edge was sampled, for a bench model that
    /// takes its crossing times the same way ([`crate::timing_match`]).
    pub sampling: (f64, f64),
    /// The pressure around the edge, against time since the command (plot, write-back).
    pub trace: EdgeTrace,
}

impl Edge {
    /// Command → 10 % [s].
    pub fn delay(&self) -> f64 {
        self.t10 - self.t_cmd
    }
    /// 10 % → 90 % [s].
    pub fn motion(&self) -> f64 {
        self.t90 - self.t10
    }
}

/// Mean, standard deviation and count of one timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stat {
    /// Mean [s].
    pub mean: f64,
    /// Standard deviation [s] (0 for a single edge).
    pub std: f64,
    /// Edges.
    pub n: usize,
}

fn stat(x: &[f64]) -> Option<Stat> {
    if x.is_empty() {
        return None;
    }
    let (m, s) = mean_std(x);
    Some(Stat { mean: m, std: if x.len() > 1 { s } else { 0.0 }, n: x.len() })
}

/// Timings of one valve.
#[derive(Debug, Clone, Default)]
pub struct ValveTiming {
    /// Analysed edges.
    pub edges: Vec<Edge>,
}

impl ValveTiming {
    /// (t_SOD, t_SOR, t_SCD, t_SCR) statistics.
    pub fn stats(&self) -> [Option<Stat>; 4] {
        let sel = |en: bool, delay: bool| -> Vec<f64> {
            self.edges.iter().filter(|e| e.energise == en).map(|e| if delay { e.delay() } else { e.motion() }).collect()
        };
        [stat(&sel(true, true)), stat(&sel(true, false)), stat(&sel(false, true)), stat(&sel(false, false))]
    }
}

/// Names of the four timings in [`ValveTiming::stats`] order.
pub const TIMINGS: [&str; 4] = ["t_SOD", "t_SOR", "t_SCD", "t_SCR"];

/// Pressure against time since the command, `(s, Pa)`, around one edge.
pub type EdgeTrace = Vec<(f64, f64)>;

/// The result of `identify valve-timing`.
#[derive(Debug, Clone)]
pub struct Report {
    /// Per valve name.
    pub valves: BTreeMap<String, ValveTiming>,
    /// Warnings.
    pub warnings: Vec<String>,
    /// What is known about the bench for the write-back (set by the caller).
    pub bench: BenchKnown,
    /// Rig file constants used by the write-back (fluid, valve geometry, sensor).
    pub(crate) rig: config::rigfile::RigFile,
    /// Per valve the times corrected for the sampling, `[t_SOD, t_SOR, t_SCD, t_SCR]`
    /// ([`crate::timing_match::sampling_corrected`]; `None` where the bench model
    /// could not be matched: the sampled time stands).
    pub corrected: BTreeMap<String, [Option<f64>; 4]>,
    /// The bench models matched by the analysis and the bench known then, for the
    /// write-back to reuse (it matches again only when `bench` has changed since).
    pub(crate) matched: Option<(BenchKnown, BTreeMap<String, crate::timing_match::ValveMatch>)>,
}

/// Sub-sample time where the sampled signal crosses `level` between samples `i` and
/// `i + 1`: the cubic through samples i−1..i+2 (Lagrange), solved by bisection on
/// the interval, falling back to the straight line at the ends of the data. A
/// straight line between 1 kHz samples cuts the corner of a curved 3 ms transition
/// and biases the 10 % time early and the 90 % time late by ≈ 0.1 ms.
fn cross(t: &[f64], y: &[f64], i: usize, level: f64) -> f64 {
    let lin = t[i] + (level - y[i]) / (y[i + 1] - y[i]) * (t[i + 1] - t[i]);
    if y[i + 1] == y[i] {
        return t[i];
    }
    if i == 0 || i + 2 >= y.len() {
        return lin;
    }
    // Uniform sampling assumed locally (s in sample units from i).
    let (a, b, c, d) = (y[i - 1], y[i], y[i + 1], y[i + 2]);
    let f = |s: f64| {
        let (s0, s1, s2, s3) = (s + 1.0, s, s - 1.0, s - 2.0);
        -a * s1 * s2 * s3 / 6.0 + b * s0 * s2 * s3 / 2.0 - c * s0 * s1 * s3 / 2.0 + d * s0 * s1 * s2 / 6.0 - level
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    let (flo, fhi) = (f(lo), f(hi));
    if flo * fhi > 0.0 {
        return lin;
    }
    let rising = fhi > flo;
    for _ in 0..40 {
        let m = 0.5 * (lo + hi);
        if (f(m) < 0.0) == rising {
            lo = m;
        } else {
            hi = m;
        }
    }
    t[i] + 0.5 * (lo + hi) * (t[i + 1] - t[i])
}

/// The 10 % and 90 % crossing times of a sampled edge starting at sample `k`: the
/// first sample at or past `l90`, and the last sample before it still short of
/// `l10`, each interpolated with [`cross`].
pub(crate) fn crossings(t: &[f64], y: &[f64], k: usize, l10: f64, l90: f64) -> std::result::Result<(f64, f64), String> {
    let s = (l90 - l10).signum();
    let j = (k..y.len()).find(|&i| (y[i] - l90) * s >= 0.0).ok_or("the pressure never reaches 90 % of its change")?;
    if j == 0 {
        return Err("90 % reached before the edge".into());
    }
    let t90 = cross(t, y, j - 1, l90);
    let i = (0..j).rev().find(|&i| (y[i] - l10) * s < 0.0).ok_or("no sample below 10 % before the 90 % crossing")?;
    Ok((cross(t, y, i, l10), t90))
}

/// Median sample period of `t` [s].
fn median_period(t: &[f64]) -> f64 {
    let d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    median(&d)
}

/// Analyses one edge. `t`, `p`: the samples between the previous and next edge
/// (`k` = index of the first sample at or after the command).
fn analyse(t: &[f64], p: &[f64], k: usize, t_cmd: f64) -> std::result::Result<(f64, f64, f64, f64, f64, bool), String> {
    let n = t.len();
    if k < 5 || n - k < 10 {
        return Err(format!("too few samples around the edge ({k} before, {} after)", n - k));
    }
    let before = &p[k - (k * 2 / 5).max(5)..k];
    let after_len = n - k;
    let after = &p[n - (after_len * 2 / 5).max(5)..];
    let (pb, pa) = (median(before), median(after));
    let noise = mad_sigma(before).max(mad_sigma(after));
    let d = pa - pb;
    if d.abs() < (10.0 * noise).max(1e-9 * (pa.abs() + pb.abs())) || d.abs() < 1e3 {
        return Err(format!(
            "pressure change {:.3} bar is not distinguishable from the noise ({:.3} bar)",
            d / 1e5,
            noise / 1e5
        ));
    }
    let filtered = noise > 0.02 * d.abs();
    let y: Vec<f64> = if filtered {
        (0..n)
            .map(|i| if i == 0 || i + 1 == n { p[i] } else { 0.25 * p[i - 1] + 0.5 * p[i] + 0.25 * p[i + 1] })
            .collect()
    } else {
        p.to_vec()
    };
    let (t10, t90) = crossings(t, &y, k, pb + 0.1 * d, pb + 0.9 * d)?;
    if t10 < t_cmd {
        return Err(format!("the pressure changed {:.1} ms before the command", (t_cmd - t10) * 1e3));
    }
    Ok((pb, pa, noise, t10, t90, filtered))
}

/// What the user knows about the valve-timing bench (`--bench-volume`,
/// `--bench-flow`); unknown values are estimated from the recording.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BenchKnown {
    /// Volume at the valve's port 1 [m³].
    pub volume: Option<f64>,
    /// Bench flow [m³/s].
    pub flow: Option<f64>,
}

/// Runs the analysis over all valve-timing windows, the bench set-up estimated from
/// the recording ([`identify_with`]).
pub fn identify(ds: &Dataset) -> Result<Report> {
    identify_with(ds, BenchKnown::default())
}

/// Runs the analysis over all valve-timing windows, with what is known of the bench,
/// and corrects the measured times for the sampling
/// ([`crate::timing_match::sampling_corrected`]).
pub fn identify_with(ds: &Dataset, bench: BenchKnown) -> Result<Report> {
    let file = ds.file().to_path_buf();
    let phases = ds.phases("valve-timing")?;
    let mut warnings = Vec::new();
    let mut valves: BTreeMap<String, ValveTiming> = BTreeMap::new();
    let board_edges = ds.rec.valve_edges()?;
    let t_sent = ds.rec.command.f64("t_sent");
    if board_edges.is_empty() && t_sent.is_none() {
        warnings.push(
            "the recording has neither board edge times (/bench/valve_edges) nor t_sent on /bench/command: \
             edges are timed at their tick's t, late by however late each tick ran"
                .to_string(),
        );
    }
    for ph in &phases {
        let vname = crate::input::phase_valve(&file, ph)?.name();
        let chan = ph.str("pressure").unwrap_or(Channel::ValvePort1.name()).to_string();
        let w = crate::input::window(&ds.rec.sensors, ph, &[chan.as_str()])?;
        let cmd_all = ds.rec.command.require(vname).map_err(|_| {
            IdentifyError::input(&file, format!("/bench/command {vname}"), "the valve under test has no command column")
        })?;
        let ct = ds.rec.command.t();
        let a = ct.partition_point(|&x| x < ph.t_start);
        let b = match ph.t_end {
            Some(e) => ct.partition_point(|&x| x <= e),
            None => ct.len(),
        };
        let vi = recording::VALVES.iter().position(|n| *n == vname).unwrap_or(usize::MAX);
        let mut edges: Vec<(f64, bool, EdgeClock)> = Vec::new();
        for i in a.max(1)..b {
            let (c0, c1) = (cmd_all[i - 1], cmd_all[i]);
            if c0.is_finite() && c1.is_finite() && (c0 > 0.5) != (c1 > 0.5) {
                let on = c1 > 0.5;
                let seq = ds.rec.command.seq().get(i).copied().unwrap_or(i as u64);
                let sent = t_sent.map(|c| c[i]).filter(|v| v.is_finite());
                let (te, clock) = match (board_edge(&board_edges, vi, on, seq, ct[i]), sent) {
                    (Some(tb), _) => (tb, EdgeClock::Board),
                    (None, Some(ts)) => (ts, EdgeClock::Sent),
                    (None, None) => (ct[i], EdgeClock::Tick),
                };
                if !board_edges.is_empty() && clock != EdgeClock::Board {
                    warnings.push(format!(
                        "window {}: no board edge report for the {} command of {vname} at t = {:.4} s: timed at its {}",
                        label(ph),
                        if on { "energise" } else { "de-energise" },
                        ct[i],
                        clock.as_str()
                    ));
                }
                edges.push((te, on, clock));
            }
        }
        if edges.is_empty() {
            warnings.push(format!("window {}: no command edge of {vname} inside the window", label(ph)));
            continue;
        }
        let (t, p) = (&w.t, &w.cols[0]);
        for (m, &(te, en, clock)) in edges.iter().enumerate() {
            let lo = if m == 0 { 0 } else { t.partition_point(|&x| x < edges[m - 1].0) };
            let hi = if m + 1 < edges.len() { t.partition_point(|&x| x < edges[m + 1].0) } else { t.len() };
            let k = t.partition_point(|&x| x < te);
            if k <= lo || hi <= k {
                warnings.push(format!("window {}: edge at t = {te:.4} s has no samples around it", label(ph)));
                continue;
            }
            match analyse(&t[lo..hi], &p[lo..hi], k - lo, te) {
                Ok((pb, pa, noise, t10, t90, filtered)) => {
                    let span = (t90 - te) * 3.0 + 0.01;
                    let trace = (lo..hi)
                        .filter(|&i| t[i] >= te - 0.005 && t[i] <= te + span)
                        .map(|i| (t[i] - te, p[i]))
                        .collect();
                    let e = Edge {
                        window: label(ph),
                        energise: en,
                        t_cmd: te,
                        clock,
                        p_before: pb,
                        p_after: pa,
                        thresholds: (pb + 0.1 * (pa - pb), pb + 0.9 * (pa - pb)),
                        noise,
                        t10,
                        t90,
                        filtered,
                        sampling: (median_period(&t[lo..hi]), t[k] - te),
                        trace,
                    };
                    valves.entry(vname.to_string()).or_default().edges.push(e);
                }
                Err(why) => warnings.push(format!(
                    "window {}: {} edge of {vname} at t = {te:.4} s rejected: {why}",
                    label(ph),
                    if en { "energise" } else { "de-energise" }
                )),
            }
        }
    }
    if valves.is_empty() {
        return Err(IdentifyError::input(
            file,
            "valve-timing windows",
            format!("no command edge could be timed: {}", warnings.join("; ")),
        ));
    }
    let mut r = Report { valves, warnings, bench, rig: ds.rig.clone(), corrected: BTreeMap::new(), matched: None };
    let matches = crate::timing_match::match_all(&r);
    for (name, c) in crate::timing_match::sampling_corrected(&r, &matches) {
        match c {
            Ok(c) => {
                r.corrected.insert(name, c);
            }
            Err(e) => r.warnings.push(format!("{name}: times not corrected for the sampling: {e}")),
        }
    }
    r.matched = Some((bench, matches));
    Ok(r)
}

impl Report {
    /// The corrected value of timing `k` ([`TIMINGS`] order) of `valve`, if any.
    pub fn corrected(&self, valve: &str, k: usize) -> Option<f64> {
        self.corrected.get(valve).and_then(|c| c[k])
    }
}

impl Report {
    /// The `--json` object.
    pub fn to_json(&self) -> Value {
        let matches = crate::timing_match::current_matches(self);
        let mut m = serde_json::Map::new();
        for (name, v) in &self.valves {
            let mut o = serde_json::Map::new();
            for (k, s) in v.stats().iter().enumerate() {
                if let Some(s) = s {
                    let c = self.corrected(name, k);
                    o.insert(TIMINGS[k].into(), json!({"mean": s.mean, "std": s.std, "n": s.n, "corrected": c}));
                }
            }
            let th: Vec<Value> = v
                .edges
                .iter()
                .map(|e| {
                    json!({"t_cmd": e.t_cmd, "clock": e.clock.as_str(), "energise": e.energise, "p_before": e.p_before, "p_after": e.p_after,
                    "p_10": e.thresholds.0, "p_90": e.thresholds.1, "t_10": e.t10, "t_90": e.t90, "noise": e.noise,
                    "filtered": e.filtered})
                })
                .collect();
            o.insert("edges".into(), th.into());
            let edge = |energise: bool| crate::timing_match::edge_of(&matches, name, energise);
            let (on, off) = (edge(true), edge(false));
            o.insert(
                "model".into(),
                json!({"t_SOD": on.map(|e| e.0.delay), "omega_on": on.map(|e| e.0.omega), "omega_on_se": on.and_then(|e| e.1),
                       "t_SCD": off.map(|e| e.0.delay), "omega_off": off.map(|e| e.0.omega), "omega_off_se": off.and_then(|e| e.1)}),
            );
            m.insert(name.clone(), Value::Object(o));
        }
        json!({ "valves": m, "warnings": self.warnings })
    }

    /// Human-readable report, with the thresholds used per edge.
    pub fn text(&self) -> String {
        let mut s = String::new();
        for (name, v) in &self.valves {
            s += &format!("{name}:\n");
            for (k, st) in v.stats().iter().enumerate() {
                match st {
                    Some(st) => {
                        s += &format!(
                            "  {} = {:7.3} ms (std {:.3} ms, n = {}){}\n",
                            TIMINGS[k],
                            st.mean * 1e3,
                            st.std * 1e3,
                            st.n,
                            self.corrected(name, k)
                                .map_or(String::new(), |c| format!(", {:.3} ms corrected for the sampling", c * 1e3))
                        )
                    }
                    None => s += &format!("  {}: no edge\n", TIMINGS[k]),
                }
            }
            for e in &v.edges {
                s += &format!(
                    "    {} at {:.4} s ({}): {:.2} → {:.2} bar, thresholds 10 % {:.2} bar / 90 % {:.2} bar{}, delay {:.3} ms, motion {:.3} ms\n",
                    if e.energise { "energise   " } else { "de-energise" },
                    e.t_cmd,
                    e.clock.as_str(),
                    e.p_before / 1e5,
                    e.p_after / 1e5,
                    e.thresholds.0 / 1e5,
                    e.thresholds.1 / 1e5,
                    if e.filtered { " (zero-phase 3-tap filter)" } else { "" },
                    e.delay() * 1e3,
                    e.motion() * 1e3
                );
            }
        }
        for w in &self.warnings {
            s += &format!("warning: {w}\n");
        }
        s
    }

    /// Plot: small multiples, one panel per valve: pressure against time since the
    /// command of every energising and de-energising edge (samples as dots, the mean
    /// trace as a line), with vertical marks at the identified mean 10 % crossing
    /// (t_SOD, t_SCD after the command) and 90 % crossing (t_SOR, t_SCR after that),
    /// the 10–90 % span shaded.
    pub fn plot(&self, path: &Path) -> Result<()> {
        let panels: Vec<EdgePanel> =
            self.valves.iter().map(|(name, v)| edge_panel(name, v, self.corrected.get(name).copied())).collect();
        let title = format!(
            "Valve timing: pressure after each command edge, {} valve{}",
            panels.len(),
            if panels.len() == 1 { "" } else { "s" }
        );
        let g = EdgeGrid {
            title: &title,
            x: "time since command [ms]",
            y: "pressure [bar]",
            kinds: &["energise (0 → 1): samples of every edge, mean trace", "de-energise (1 → 0): samples, mean trace"],
            marks: ("t_SOD, t_SCD: command → 10 % of the change", "t_SOR, t_SCR: 10 % → 90 % (shaded)"),
            panels: &panels,
        };
        edge_grid(path, &g)
    }
}

/// The mean of the traces, sample by sample (the traces of a group are sampled alike).
fn mean_trace(group: &[&EdgeTrace]) -> EdgeTrace {
    let Some(first) = group.iter().max_by_key(|g| g.len()) else { return Vec::new() };
    first
        .iter()
        .enumerate()
        .map(|(i, &(t, _))| {
            let vals: Vec<f64> = group.iter().filter_map(|g| g.get(i).map(|p| p.1)).collect();
            (t, vals.iter().sum::<f64>() / vals.len() as f64)
        })
        .collect()
}

/// The plot panel of one valve (ms, bar); `corrected`: its times corrected for the
/// sampling, shown after the sampled ones.
fn edge_panel(name: &str, v: &ValveTiming, corrected: Option<[Option<f64>; 4]>) -> EdgePanel {
    let st = v.stats();
    let ms = |s: &Stat| {
        if s.n > 1 {
            format!("{:.3} ± {:.3} ms", s.mean * 1e3, s.std * 1e3)
        } else {
            format!("{:.3} ms", s.mean * 1e3)
        }
    };
    let fixed = |k: usize| corrected.and_then(|c| c[k]);
    let mut notes = Vec::new();
    let mut groups = Vec::new();
    for (en, (kd, kr), (sd, sr), k) in
        [(true, ("t_SOD", "t_SOR"), (st[0], st[1]), 0), (false, ("t_SCD", "t_SCR"), (st[2], st[3]), 2)]
    {
        let edges: Vec<&Edge> = v.edges.iter().filter(|e| e.energise == en).collect();
        let (Some(sd), Some(sr)) = (sd, sr) else {
            notes.push(format!("{}: no edge timed", if en { "energise" } else { "de-energise" }));
            groups.push(None);
            continue;
        };
        // The corrected times where the bench model matched (the best estimate; the
        // marks stay on the sampled crossings of the plotted samples), else the sampled.
        notes.push(match (fixed(k), fixed(k + 1)) {
            (Some(d), Some(r)) => {
                format!("{kd} = {:.3} ms, {kr} = {:.3} ms (n = {}, sampling-corrected)", d * 1e3, r * 1e3, sd.n)
            }
            _ => format!("{kd} = {}, {kr} = {} (n = {})", ms(&sd), ms(&sr), sd.n),
        });
        let traces: Vec<&EdgeTrace> = edges.iter().map(|e| &e.trace).collect();
        let bar = |tr: &[(f64, f64)]| -> Vec<(f64, f64)> { tr.iter().map(|&(t, p)| (t * 1e3, p / 1e5)).collect() };
        let n = edges.len() as f64;
        let l10 = edges.iter().map(|e| e.thresholds.0).sum::<f64>() / n / 1e5;
        let l90 = edges.iter().map(|e| e.thresholds.1).sum::<f64>() / n / 1e5;
        groups.push(Some(EdgeGroup {
            traces: traces.iter().map(|t| bar(t)).collect(),
            mean: bar(&mean_trace(&traces)),
            marks: vec![
                Mark { label: kd.into(), x: sd.mean * 1e3, level: Some(l10), dashed: true },
                Mark { label: kr.into(), x: (sd.mean + sr.mean) * 1e3, level: Some(l90), dashed: false },
            ],
        }));
    }
    EdgePanel { title: name.to_string(), notes, groups }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic edge: a ramp from `p0` to `p1` starting `delay` after the command.
    fn edge(energise: bool, delay: f64, motion: f64) -> Edge {
        let (p0, p1) = if energise { (2e5, 40e5) } else { (40e5, 2e5) };
        let trace: EdgeTrace = (-5..120)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let x = ((t - delay) / (motion / 0.8)).clamp(0.0, 1.0);
                (t, p0 + (p1 - p0) * x)
            })
            .collect();
        Edge {
            window: "w".into(),
            energise,
            t_cmd: 1.0,
            clock: EdgeClock::Sent,
            p_before: p0,
            p_after: p1,
            thresholds: (p0 + 0.1 * (p1 - p0), p0 + 0.9 * (p1 - p0)),
            noise: 1e3,
            t10: 1.0 + delay,
            t90: 1.0 + delay + motion,
            filtered: false,
            sampling: (1e-3, 0.0),
            trace,
        }
    }

    #[test]
    fn small_multiples_for_one_and_for_many_valves_with_missing_edges() {
        let dir = tempfile::tempdir().unwrap();
        let draw = |valves: &BTreeMap<String, ValveTiming>, file: &str| {
            let panels: Vec<EdgePanel> = valves.iter().map(|(n, v)| edge_panel(n, v, None)).collect();
            let g = EdgeGrid {
                title: "t",
                x: "t [ms]",
                y: "p [bar]",
                kinds: &["energise", "de-energise"],
                marks: ("10 %", "90 %"),
                panels: &panels,
            };
            let p = dir.path().join(file);
            edge_grid(&p, &g).unwrap();
            assert_eq!(&std::fs::read(&p).unwrap()[1..4], b"PNG");
            panels
        };
        let one: BTreeMap<String, ValveTiming> = [(
            "V_PA".to_string(),
            ValveTiming { edges: vec![edge(true, 0.01, 0.003), edge(false, 0.008, 0.002), edge(true, 0.0101, 0.003)] },
        )]
        .into();
        let p = draw(&one, "one.png");
        assert_eq!(p[0].groups.iter().filter(|g| g.is_some()).count(), 2);
        // Eleven valves (names the repository does not know): some with only one
        // direction, one with marks 0.5 ms apart, one without any edge.
        let many: BTreeMap<String, ValveTiming> = (0..11)
            .map(|k| {
                let edges = match k % 4 {
                    0 => vec![edge(true, 0.02, 0.005)],
                    1 => vec![edge(false, 0.03, 0.0005), edge(false, 0.0301, 0.0005)],
                    2 => vec![],
                    _ => vec![edge(true, 0.07, 0.008), edge(false, 0.03, 0.003)],
                };
                (format!("valve-{k}"), ValveTiming { edges })
            })
            .collect();
        let p = draw(&many, "many.png");
        assert_eq!(p.len(), 11);
        assert!(p[0].groups[1].is_none() && p[1].groups[0].is_none() && p[2].groups.iter().all(|g| g.is_none()));
    }
}
