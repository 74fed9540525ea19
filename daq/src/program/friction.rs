//! Friction map (MODEL.md §7): source pressures p_AC (chambers A and C) and p_BD (B and
//! D) that set the hydraulic force F_h = p_AC·(A_A + A_C) − p_BD·(A_B + A_D): A and C at
//! a constant p_AC (MODEL.md's map), or the outflow side at a constant back pressure
//! and the other raised for the force ([`config::experiment::FrictionSupply`]).
//! The windows alternate: forward (`direction "+"`), backward (`"-"`), forward, ...,
//! each direction's forces in rising order, so that both directions see the same
//! part of the run (friction that drifts as the oil warms then drifts alike in both,
//! and `identify friction` can fit the drift over the whole run for each). Before
//! each window a return move (a larger force the other way) brings the rod to the
//! end of the travel window it starts from (after a window the other way the rod is
//! mostly there already); a window ends after its hold time or when the rod reaches
//! the other end. A direction that has run out of windows leaves the other to go on
//! alone. Setpoints `p_AC_set`, `p_BD_set`; phase data as
//! FORMAT.md says.
//!
//! The driving forces are either the experiment's fixed list (`drive`), or found by
//! the bench itself (`breakaway_ramp`): in each direction, before the windows, a
//! breakaway search — after a return move the force is set to
//! `breakaway_from`, the rod left to settle (its position and position noise
//! measured), then the force ramped at `breakaway_ramp` until the rod has moved more
//! than `breakaway_motion` (at least six noise σ) from where it was, sustained for
//! 20 ms; the force at the first sample of that run is the breakaway force F_b
//! (phase `friction-breakaway`, its `phase_end` carries `F_breakaway`). The
//! windows are then F_b·(1 + e) with the excess e of
//! [`BreakawaySearch::excess`] — dense just above F_b (Stribeck region), then
//! geometric — until a window's velocity (over its last 0.2 s) reaches
//! `max_velocity` or the force reaches `max_drive` (default: p_BD = 0).
//!
//! In search mode each direction also runs a **reference window** at F_b·1.25 (mostly
//! Coulomb friction; phase data `"reference": true`): first, before its map, then
//! after every [`REFERENCE_EVERY`] of its windows and once more at the end, so that
//! the friction at one velocity is sampled over the whole run (from the first
//! window's time on): how the friction drifts in time (the oil warming, seals bedding
//! in), apart from how it depends on the velocity. And the map ends with **repeat
//! windows**, run again at the same forces, alternating directions like the map: per
//! direction the window nearest F_b·2 and its last, fastest one (mostly viscous
//! friction). Every reference after the first and every repeat carries `"repeat":
//! true`; its velocity and force against the first run's tell whether the friction
//! changed; `identify friction` compares them, and fits the drift when they differ.
//!
//! With `presliding` the map ends with a **presliding sweep** (phase
//! `friction-presliding`, after a [`SETTLE`] at zero force): A and C held at the
//! supply's zero-force pressure, B and D swinging around theirs so that the force is
//! a logarithmic sine sweep over `presliding_band` at `presliding_force` times the
//! smaller breakaway force found, tapered at each end ([`rec::sweep`]): the
//! rod stays at rest on its bristles, whose damping σ1 `identify friction --dynamic`
//! fits to it. Last, so that it does not move the windows later in the run.
//!
//! A tare phase comes first ([`super::tare`]): both sources at tank, no hydraulic
//! force, the rod at rest; `p_A p_B p_C p_D` at rest (0). With a `span_pressure` a
//! span phase follows ([`SPAN_HOLD`] long, phase `span`, `data = {"experiment":
//! "span", "groups": [["p_A", "p_C"], ["p_B", "p_D"]]}`): B and D at the span
//! pressure, A and C at the pressure that makes the hydraulic force zero by the rig's
//! areas, the rod at rest and no flow, so each pair on one source reads one pressure
//! and `identify` matches the pair's transmitter gains (a gain error between B and D
//! otherwise grows into the forces with the flow, where the two chambers' supply
//! drops differ).

use super::tare::{TarePhase, TareState, Tared};
use super::{phase_end, phase_start, Clock, HeldChannel, Output, Program};
use crate::backend::Configuration;
use crate::data;
use config::experiment::{BreakawaySearch, DriveForces, FrictionMapExperiment};
use model::rig::Chamber;
use model::Channel;
use model::Channel::{ChamberA, ChamberB, ChamberC, ChamberD};
use model::Rig;
use recording as rec;

/// What follows a return move.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Then {
    Search,
    Window(usize),
    Reference,
}

/// What a friction window is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum WindowKind {
    /// A window of the map.
    Regular,
    /// A map window run again at the end.
    Repeat,
    /// The direction's reference window (its first run or a later one).
    Reference { first: bool },
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Step {
    /// The span phase (started yet?), then `Then` of direction 0.
    Span(bool),
    /// Return move of direction `d` (0 forward, 1 backward) to its start position.
    Return(usize, Then),
    /// Force at `breakaway_from`, the rod settling before the ramp.
    Settle(usize),
    /// The breakaway ramp.
    Ramp(usize),
    /// No force, the rod settling before the presliding sweep.
    PreslidingSettle,
    /// The presliding sweep of this force amplitude [N].
    Presliding(f64, rec::sweep::Sweep),
    /// Window `k` of direction `d`.
    Window(usize, usize),
    Done,
}

/// The friction-map program: the tare phase, then [`FrictionSequence`].
pub type FrictionMapProgram = Tared<FrictionSequence>;

impl FrictionMapProgram {
    /// The program for the documented rig's areas.
    pub fn new(s: FrictionMapExperiment, rig: &Rig) -> FrictionMapProgram {
        let rest = [ChamberA, ChamberB, ChamberC, ChamberD].map(|c| (c, 0.0));
        let state = TareState {
            configuration: Configuration::FrictionMap { supply_k: s.supply_k },
            commands: [false; 11],
            apparatus: Default::default(),
            setpoint: rec::Setpoint { p_ac_set: Some(0.0), p_bd_set: Some(0.0), ..Default::default() },
            close_after: 0.0,
        };
        Tared::after(TarePhase::new(s.tare, &rest), state, FrictionSequence::new(s, rig))
    }
}

/// The friction-map sequence proper (after the tare).
pub struct FrictionSequence {
    s: FrictionMapExperiment,
    area_ac: f64,
    area_bd: f64,
    /// Largest driving force (search mode) [N].
    f_max: f64,
    step: Step,
    clock: Clock,
    x: HeldChannel,
    /// Breakaway force found per direction [N].
    f_b: [Option<f64>; 2],
    /// Force magnitude of the current window [N].
    force: f64,
    /// Settle statistics over its second half: n, Σx, Σx².
    settle: (f64, f64, f64),
    /// Position at the start of the ramp and the displacement threshold [m].
    x0: f64,
    threshold: f64,
    /// Ramp: consecutive samples beyond the threshold and the force at the first.
    beyond: u32,
    f_onset: f64,
    /// Next regular window per direction; `None` once the direction is done (or
    /// before its breakaway was found).
    next: [Option<usize>; 2],
    /// Index of the last regular window per direction, once it has run.
    last_window: [Option<usize>; 2],
    /// Windows still to run once the map is done: (direction, `Some(window)` for a
    /// repeat, `None` for the reference).
    repeats: Option<std::collections::VecDeque<(usize, Option<usize>)>>,
    /// What the current window is.
    kind: WindowKind,
    /// Regular windows of each direction since its last reference window; `None`
    /// before its first.
    since_reference: [Option<usize>; 2],
    /// Recent (t, x) of the current window, a ring of [`RING`] samples.
    ring: Vec<(f64, f64)>,
    ring_n: usize,
}

/// Longest return move before the sequence goes on anyway (with a warning) [s].
const RETURN_TIMEOUT: f64 = 10.0;
/// Rest at `breakaway_from` before the ramp [s].
const SETTLE: f64 = 0.5;
/// Samples beyond the threshold that make a breakaway (20 ms at 1 kHz).
const SUSTAIN: u32 = 20;
/// Most windows per direction in search mode.
const MAX_WINDOWS: usize = 30;
/// Samples kept for a window's final velocity (0.2 s at 1 kHz, plus margin).
const RING: usize = 256;
/// Span of the final velocity [s].
const VELOCITY_SPAN: f64 = 0.2;
/// Length of the span phase [s]: the chambers fill through the supply restrictions
/// in well under a second; the rest is averaged.
pub const SPAN_HOLD: f64 = 3.0;
/// Excesses over F_b of the windows each direction repeats at the end (and its last).
const REPEAT_EXCESSES: [f64; 1] = [1.0];
/// Excess over F_b of the reference window.
const REFERENCE_EXCESS: f64 = 0.25;
/// Regular windows of a direction between two of its reference windows.
pub const REFERENCE_EVERY: usize = 4;
/// Most windows per direction after its map: the last reference and the repeats.
const MAX_REPEATS: usize = REPEAT_EXCESSES.len() + 2;

/// The sequence's first step after the span phase (or without one): direction 0's
/// search, or its first window of a fixed list.
fn first_step(s: &FrictionMapExperiment) -> Step {
    match s.forces {
        DriveForces::Breakaway(_) => Step::Return(0, Then::Search),
        DriveForces::Fixed(_) => Step::Return(0, Then::Window(0)),
    }
}

fn sign(d: usize) -> f64 {
    if d == 0 {
        1.0
    } else {
        -1.0
    }
}

fn dir_name(d: usize) -> &'static str {
    if d == 0 {
        "+"
    } else {
        "-"
    }
}

impl FrictionSequence {
    /// The sequence for the documented rig's areas.
    pub fn new(s: FrictionMapExperiment, rig: &Rig) -> FrictionSequence {
        let a = |c: Chamber| rig.cylinder.area(c);
        let area_ac = a(Chamber::A) + a(Chamber::C);
        let area_bd = a(Chamber::B) + a(Chamber::D);
        let f_max = match &s.forces {
            DriveForces::Breakaway(b) => b.max_drive.unwrap_or(s.supply.max_force(area_ac, area_bd)),
            DriveForces::Fixed(d) => d.iter().copied().fold(0.0, f64::max),
        };
        let (step, next) = match &s.forces {
            DriveForces::Fixed(d) if d.is_empty() => (Step::Done, [None; 2]),
            DriveForces::Fixed(_) => (first_step(&s), [Some(0); 2]),
            DriveForces::Breakaway(_) => (first_step(&s), [None; 2]),
        };
        let step = if s.span_pressure > 0.0 && step != Step::Done { Step::Span(false) } else { step };
        FrictionSequence {
            area_ac,
            area_bd,
            f_max,
            s,
            step,
            clock: Clock::default(),
            x: HeldChannel::UNBOUND,
            f_b: [None; 2],
            force: 0.0,
            settle: (0.0, 0.0, 0.0),
            x0: 0.0,
            threshold: 0.0,
            beyond: 0,
            f_onset: 0.0,
            next,
            last_window: [None; 2],
            repeats: None,
            kind: WindowKind::Regular,
            since_reference: [None; 2],
            ring: vec![(0.0, 0.0); RING],
            ring_n: 0,
        }
    }

    fn search(&self) -> Option<&BreakawaySearch> {
        match &self.s.forces {
            DriveForces::Breakaway(b) => Some(b),
            DriveForces::Fixed(_) => None,
        }
    }

    /// Force magnitude of window `k` of direction `d`, `None` past the last.
    fn window_force(&self, d: usize, k: usize) -> Option<f64> {
        match &self.s.forces {
            DriveForces::Fixed(list) => list.get(k).copied(),
            DriveForces::Breakaway(_) => {
                let fb = self.f_b[d]?;
                (k < MAX_WINDOWS).then(|| (fb * (1.0 + BreakawaySearch::excess(k))).min(self.f_max))
            }
        }
    }

    /// Source pressures (p_AC, p_BD) for a hydraulic force `f` (positive forward).
    fn pressures(&self, f: f64) -> (f64, f64) {
        self.s.supply.pressures(f, self.area_ac, self.area_bd)
    }

    fn set(&self, f: f64, out: &mut Output) {
        let (p_ac, p_bd) = self.pressures(f);
        out.apparatus.p_ac = p_ac;
        out.apparatus.p_bd = p_bd;
        out.setpoint = rec::Setpoint { p_ac_set: Some(p_ac), p_bd_set: Some(p_bd), ..Default::default() };
    }

    fn data(&self, d: usize) -> serde_json::Map<String, serde_json::Value> {
        let (p_ac, p_bd) = self.pressures(sign(d) * self.force);
        let mut m = data! {
            "experiment": "friction",
            "direction": dir_name(d),
            "p_AC": p_ac,
            "p_BD": p_bd,
        };
        match self.kind {
            WindowKind::Regular => {}
            WindowKind::Repeat => {
                m.insert("repeat".into(), true.into());
            }
            WindowKind::Reference { first } => {
                m.insert("reference".into(), true.into());
                if !first {
                    m.insert("repeat".into(), true.into());
                }
            }
        }
        m
    }

    /// The windows a direction repeats after its last regular window `last`: those
    /// whose excesses are nearest [`REPEAT_EXCESSES`], and `last`, in rising order.
    fn repeat_indices(last: usize) -> Vec<usize> {
        let mut out: Vec<usize> = REPEAT_EXCESSES
            .iter()
            .map(|&e| {
                (0..=last)
                    .min_by(|&a, &b| {
                        (BreakawaySearch::excess(a) - e).abs().total_cmp(&(BreakawaySearch::excess(b) - e).abs())
                    })
                    .unwrap_or(0)
            })
            .chain([last])
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    fn span_data() -> serde_json::Map<String, serde_json::Value> {
        rec::tare::span_data(&[&[ChamberA.name(), ChamberC.name()], &[ChamberB.name(), ChamberD.name()]])
    }

    fn breakaway_data(&self, d: usize) -> serde_json::Map<String, serde_json::Value> {
        let b = self.search().expect("a breakaway search");
        // p_AC at the start of the ramp (with a back pressure the driving side then
        // rises with the force).
        let (p_ac, _) = self.pressures(sign(d) * b.from);
        data! {
            "experiment": "friction-breakaway",
            "direction": dir_name(d),
            "p_AC": p_ac,
            "ramp": b.ramp,
            "x_start": self.x0,
            "threshold": self.threshold,
        }
    }

    /// The ramp's force magnitude at `t` (the ramp started at the clock's start).
    fn ramp_force(&self, t: f64) -> f64 {
        let b = self.search().expect("a breakaway search");
        (b.from + b.ramp * self.clock.elapsed(t)).min(self.f_max)
    }

    /// Time the ramp takes from `breakaway_from` to the largest force [s].
    fn ramp_time(&self) -> f64 {
        self.search().map_or(0.0, |b| (self.f_max - b.from).max(0.0) / b.ramp)
    }

    /// After direction `d`'s search (found or not): the other direction's search, or
    /// the windows.
    fn after_search(&mut self, d: usize, out: &mut Output) {
        if d == 0 {
            self.step = Step::Return(1, Then::Search);
        } else {
            self.advance(None, out);
        }
    }

    /// Length of the phases that do not depend on the bench [s]: the span phase and
    /// the presliding sweep with its settling.
    fn fixed_phases(&self) -> f64 {
        let span = if self.s.span_pressure > 0.0 { SPAN_HOLD } else { 0.0 };
        span + self.s.presliding.map_or(0.0, |p| SETTLE + p.duration)
    }

    /// Force amplitude of the presliding sweep [N]: `presliding_force` times the
    /// smaller breakaway force found, at most what the B/D source can swing around its
    /// rest pressure; `None` without a breakaway.
    fn presliding_amplitude(&self) -> Option<f64> {
        let p = self.s.presliding?;
        let base = self.f_b.iter().flatten().copied().reduce(f64::min)?;
        let (_, p_bd) = self.pressures(0.0);
        Some((p.force * base).min(0.9 * p_bd * self.area_bd))
    }

    /// Source pressures of the presliding phase for force `f`: A and C at the
    /// supply's zero-force pressure, B and D swinging around theirs.
    fn set_presliding(&self, f: f64, out: &mut Output) {
        let (p_ac, p_bd0) = self.pressures(0.0);
        let p_bd = p_bd0 - f / self.area_bd;
        out.apparatus.p_ac = p_ac;
        out.apparatus.p_bd = p_bd;
        out.setpoint = rec::Setpoint { p_ac_set: Some(p_ac), p_bd_set: Some(p_bd), ..Default::default() };
    }

    /// The presliding phase's `data`.
    fn presliding_data(&self, sweep: &rec::sweep::Sweep, amplitude: f64) -> serde_json::Map<String, serde_json::Value> {
        let (p_ac, p_bd) = self.pressures(0.0);
        sweep.data(amplitude, p_ac, p_bd)
    }

    /// The next window after one of direction `just` (or after the searches): the
    /// other direction's next regular window, else this one's, else the next repeat
    /// window (search mode), else the end.
    fn advance(&mut self, just: Option<usize>, out: &mut Output) {
        let order = match just {
            Some(d) => [1 - d, d],
            None => [0, 1],
        };
        if let Some((d, k)) = order.into_iter().find_map(|d| self.next[d].map(|k| (d, k))) {
            let due = self.since_reference[d].is_none_or(|n| n >= REFERENCE_EVERY);
            if self.search().is_some() && due {
                self.kind = WindowKind::Reference { first: self.since_reference[d].is_none() };
                self.since_reference[d] = Some(0);
                self.step = Step::Return(d, Then::Reference);
            } else {
                self.kind = WindowKind::Regular;
                self.step = Step::Return(d, Then::Window(k));
            }
            return;
        }
        if self.repeats.is_none() {
            let mut queue = std::collections::VecDeque::new();
            if self.search().is_some() {
                // Per direction: the reference once more, then the repeats.
                let lists = self.last_window.map(|l| {
                    l.map(|l| std::iter::once(None).chain(Self::repeat_indices(l).into_iter().map(Some)).collect())
                        .unwrap_or_else(Vec::new)
                });
                for i in 0..MAX_REPEATS {
                    for (d, list) in lists.iter().enumerate() {
                        if let Some(&k) = list.get(i) {
                            queue.push_back((d, k));
                        }
                    }
                }
            }
            self.repeats = Some(queue);
        }
        match self.repeats.as_mut().and_then(|q| q.pop_front()) {
            Some((d, Some(k))) => {
                self.kind = WindowKind::Repeat;
                self.step = Step::Return(d, Then::Window(k));
            }
            Some((d, None)) => {
                self.kind = WindowKind::Reference { first: false };
                self.step = Step::Return(d, Then::Reference);
            }
            // The sweep last (it does not move the windows in time: a drift is fitted
            // back to the recording's start, and the warm-up is fastest early); the
            // sequence ends after it.
            None if self.s.presliding.is_some() => self.step = Step::PreslidingSettle,
            None => {
                self.step = Step::Done;
                out.done = true;
            }
        }
    }

    /// Starts window `k` of direction `d` at `t` (`None`: the reference window).
    fn start_window(&mut self, t: f64, d: usize, k: Option<usize>, out: &mut Output) {
        self.force = match k {
            Some(k) => self.window_force(d, k).expect("a window to start"),
            None => (self.f_b[d].expect("a reference after the search") * (1.0 + REFERENCE_EXCESS)).min(self.f_max),
        };
        // A reference window is not a window of the map: its index is not used.
        self.step = Step::Window(d, k.unwrap_or(usize::MAX));
        self.ring_n = 0;
        self.set(sign(d) * self.force, out);
        out.events.push(phase_start(t, "friction", self.data(d)));
    }

    /// Velocity over the last [`VELOCITY_SPAN`] of the window (signed) [m/s].
    fn final_velocity(&self) -> f64 {
        if self.ring_n < 2 {
            return 0.0;
        }
        let last = self.ring[(self.ring_n - 1) % RING];
        let oldest = self.ring_n.saturating_sub(RING);
        let mut first = self.ring[oldest % RING];
        for i in oldest..self.ring_n {
            let p = self.ring[i % RING];
            if last.0 - p.0 <= VELOCITY_SPAN + 1e-9 {
                first = p;
                break;
            }
        }
        if last.0 > first.0 {
            (last.1 - first.1) / (last.0 - first.0)
        } else {
            0.0
        }
    }
}

impl Program for FrictionSequence {
    fn configuration(&self) -> Configuration {
        Configuration::FrictionMap { supply_k: self.s.supply_k }
    }

    fn initial_position(&self) -> f64 {
        0.5 * (self.s.travel.0 + self.s.travel.1)
    }

    fn required_channels(&self) -> &'static [Channel] {
        &[Channel::Position]
    }

    fn bind(&mut self, channels: &[String]) -> Result<(), String> {
        self.x.bind(channels, Channel::Position)
    }

    fn planned_duration(&self) -> f64 {
        self.fixed_phases()
            + match &self.s.forces {
                DriveForces::Fixed(d) => 2.0 * d.len() as f64 * (self.s.hold + 1.0),
                // Typically about 14 windows a direction and a ramp to a quarter of the
                // largest force.
                DriveForces::Breakaway(b) => {
                    2.0 * (1.0 + SETTLE + (0.25 * self.f_max - b.from).max(0.0) / b.ramp + 21.0 * (self.s.hold + 1.0))
                }
            }
    }

    fn max_duration(&self) -> f64 {
        self.fixed_phases()
            + match &self.s.forces {
                DriveForces::Fixed(d) => 2.0 * d.len() as f64 * (self.s.hold + RETURN_TIMEOUT) + 1.0,
                DriveForces::Breakaway(_) => {
                    let ramp = self.ramp_time() + 2.0;
                    2.0 * (RETURN_TIMEOUT
                        + SETTLE
                        + ramp
                        + (MAX_WINDOWS + MAX_WINDOWS / REFERENCE_EVERY + 1 + MAX_REPEATS) as f64
                            * (self.s.hold + RETURN_TIMEOUT))
                        + 1.0
                }
            }
    }

    fn tick(&mut self, t: f64, values: &[f64], out: &mut Output) {
        let x = self.x.read(values);
        out.commands = [false; 11];
        match self.step {
            Step::Span(started) => {
                // No force: A and C at the span pressure scaled by the area ratio.
                let p_bd = self.s.span_pressure;
                let p_ac = p_bd * self.area_bd / self.area_ac;
                out.apparatus.p_ac = p_ac;
                out.apparatus.p_bd = p_bd;
                out.setpoint = rec::Setpoint { p_ac_set: Some(p_ac), p_bd_set: Some(p_bd), ..Default::default() };
                if !started {
                    self.clock.restart(t);
                    self.step = Step::Span(true);
                    out.events.push(phase_start(t, rec::tare::SPAN_PHASE, Self::span_data()));
                } else if self.clock.elapsed(t) >= SPAN_HOLD {
                    out.events.push(phase_end(t, rec::tare::SPAN_PHASE, Self::span_data()));
                    self.clock.restart(t);
                    self.step = first_step(&self.s);
                }
            }
            Step::Return(d, then) => {
                // Start forward windows at the low end, backward ones at the high end.
                let (start, arrived) = if d == 0 {
                    (self.s.travel.0, x <= self.s.travel.0)
                } else {
                    (self.s.travel.1, x >= self.s.travel.1)
                };
                self.set(-sign(d) * self.s.return_drive, out);
                let timed_out = self.clock.elapsed(t) > RETURN_TIMEOUT;
                if arrived || timed_out {
                    if timed_out {
                        out.events.push(
                            rec::Event::new(t, rec::EventKind::Warning, "return_timeout")
                                .with("target", start)
                                .with("x", x),
                        );
                    }
                    self.clock.restart(t);
                    match then {
                        Then::Window(k) => self.start_window(t, d, Some(k), out),
                        Then::Reference => self.start_window(t, d, None, out),
                        Then::Search => {
                            self.step = Step::Settle(d);
                            self.settle = (0.0, 0.0, 0.0);
                            let from = self.search().map_or(0.0, |b| b.from);
                            self.set(sign(d) * from, out);
                        }
                    }
                }
            }
            Step::Settle(d) => {
                let b = self.search().expect("a breakaway search").clone();
                self.set(sign(d) * b.from, out);
                let el = self.clock.elapsed(t);
                if el >= 0.5 * SETTLE {
                    let (n, s, s2) = self.settle;
                    self.settle = (n + 1.0, s + x, s2 + x * x);
                }
                if el >= SETTLE {
                    let (n, s, s2) = self.settle;
                    let n = n.max(1.0);
                    self.x0 = s / n;
                    let sigma = (s2 / n - self.x0 * self.x0).max(0.0).sqrt();
                    self.threshold = b.motion.max(6.0 * sigma);
                    self.beyond = 0;
                    self.step = Step::Ramp(d);
                    self.clock.restart(t);
                    out.events.push(phase_start(t, "friction-breakaway", self.breakaway_data(d)));
                }
            }
            Step::Ramp(d) => {
                let f = self.ramp_force(t);
                self.set(sign(d) * f, out);
                if sign(d) * (x - self.x0) > self.threshold {
                    if self.beyond == 0 {
                        self.f_onset = f;
                    }
                    self.beyond += 1;
                } else {
                    self.beyond = 0;
                }
                if self.beyond >= SUSTAIN {
                    let fb = self.f_onset;
                    self.f_b[d] = Some(fb);
                    self.next[d] = Some(0);
                    let mut e = phase_end(t, "friction-breakaway", self.breakaway_data(d));
                    e.data.insert("F_breakaway".into(), fb.into());
                    out.events.push(e);
                    self.clock.restart(t);
                    self.after_search(d, out);
                } else if f >= self.f_max && self.clock.elapsed(t) > self.ramp_time() + 1.0 {
                    out.events.push(phase_end(t, "friction-breakaway", self.breakaway_data(d)));
                    out.events.push(
                        rec::Event::new(t, rec::EventKind::Warning, "no_breakaway")
                            .with("direction", dir_name(d))
                            .with("F_max", self.f_max),
                    );
                    self.clock.restart(t);
                    self.after_search(d, out);
                }
            }
            Step::PreslidingSettle => {
                self.set_presliding(0.0, out);
                if self.clock.elapsed(t) >= SETTLE {
                    self.clock.restart(t);
                    let duration = self.s.presliding.map_or(0.0, |p| p.duration);
                    let band = self.s.presliding.map_or((0.0, 0.0), |p| p.band);
                    let sweep = rec::sweep::Sweep { t0: t, duration, band };
                    match self.presliding_amplitude() {
                        Some(a) => {
                            self.step = Step::Presliding(a, sweep);
                            out.events.push(phase_start(t, rec::sweep::PHASE, self.presliding_data(&sweep, a)));
                        }
                        None => {
                            // No breakaway found either way: no force to scale the sweep by.
                            out.events.push(rec::Event::new(t, rec::EventKind::Warning, "no_presliding"));
                            self.step = Step::Done;
                            out.done = true;
                        }
                    }
                }
            }
            Step::Presliding(a, sweep) => {
                self.set_presliding(sweep.force(a, t), out);
                if self.clock.elapsed(t) >= sweep.duration {
                    out.events.push(phase_end(t, rec::sweep::PHASE, self.presliding_data(&sweep, a)));
                    self.step = Step::Done;
                    out.done = true;
                }
            }
            Step::Window(d, k) => {
                self.set(sign(d) * self.force, out);
                self.ring[self.ring_n % RING] = (t, x);
                self.ring_n += 1;
                let past_end = if d == 0 { x >= self.s.travel.1 } else { x <= self.s.travel.0 };
                if self.clock.elapsed(t) >= self.s.hold || past_end {
                    out.events.push(phase_end(t, "friction", self.data(d)));
                    self.clock.restart(t);
                    let fast = match self.search() {
                        Some(b) => sign(d) * self.final_velocity() >= b.max_velocity || self.force >= self.f_max,
                        None => false,
                    };
                    if self.kind == WindowKind::Regular {
                        self.since_reference[d] = self.since_reference[d].map(|n| n + 1);
                        if self.window_force(d, k + 1).is_some() && !fast {
                            self.next[d] = Some(k + 1);
                        } else {
                            self.next[d] = None;
                            self.last_window[d] = Some(k);
                        }
                    }
                    self.advance(Some(d), out);
                }
            }
            Step::Done => out.done = true,
        }
    }
}
