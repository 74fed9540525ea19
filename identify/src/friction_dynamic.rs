//! Dynamic LuGre fit: the bristle stiffness σ0 and damping σ1 (and the static force
//! F_S, which sets when the rod breaks away) per direction, from the measured
//! position trajectory of the transients of a friction map (MODEL.md §2): σ0 and F_S
//! from the breakaway ramps (below), σ1 from the presliding sweep
//! ([`crate::friction_presliding`]) when the map ran one.
//!
//! # Method (output error)
//!
//! The steady-state map ([`crate::friction`]) only sees the curve g(v) + σ2·v; the
//! bristle parameters show in the transients. Each transient segment is simulated
//! through the model's own rod and LuGre equations ([`model::components::rod::Rod`],
//! [`model::components::lugre`]):
//!
//! ```text
//! M·dv/dt = F_h − F_L − F_fr(v, z),   dz/dt = v − σ0·|v|·z/g(v),   dx/dt = v
//! ```
//!
//! driven by the *measured* hydraulic force F_h(t) = A_A p_A − A_B p_B + A_C p_C − A_D p_D
//! (areas from the rig) and the measured load force F_L when the recording has the
//! `F_L` channel, and the simulated x is compared with the measured x. The segments
//! are the **breakaway ramps** (`friction-breakaway` phases): the rod at rest, the
//! force ramping; x creeps by z ≈ F_h/σ0 (pre-sliding, ≈ 120 µm at 600 N for
//! σ0 = 5e6 N/m) until it breaks away. A segment runs from the phase start until the
//! rod has moved [`BREAKAWAY_SPAN`] beyond its rest position (or the phase end).
//! Initial state at rest: v = 0, z from the force balance σ0·z = F_h − F_L.
//!
//! **Window starts are not used.** At the start of a `friction` window the rod stops
//! from its return move, its bristles take the new load (a damped oscillation of
//! ω = √(σ0/M), damping ratio (σ1 + σ2)/(2√(σ0·M)): what σ1 shows in) and it starts
//! off the other way. But on the daemon's friction map (return moves at 2000 N,
//! windows at F_b·1.005 and above) the rod reverses within 5–8 ms, so such a segment
//! holds 6–8 samples, almost all of them sliding; the open-loop simulation of a
//! sliding rod from a velocity measured over 20 noisy samples drifted by 12–20 µm RMS
//! there (3× the noise). Fitted with them, σ0 moved 10 % off the truth, F_S 15 %, and
//! σ1 = 0.1 N·s/m came out "identified" at 2.5e4 N·s/m: the drift, not the bristles,
//! decided the fit. The breakaway ramps alone are simulated to within the position
//! noise (RMSE 5–6 µm against σ_x ≈ 6 µm).
//!
//! Beyond [`BREAKAWAY_SPAN`] the open-loop simulation of a sliding rod drifts (on the
//! falling Stribeck branch it is unstable without the hydraulic feedback, which the
//! measured F_h does not give back), and sliding carries no bristle information anyway.
//!
//! The position offset of every segment is profiled out (the simulated x starts at 0;
//! its mean residual is removed: variable projection), so the measured start position
//! carries no weight. The residuals are weighted by the position noise σ_x
//! ([`crate::stats::noise_from_differences`] of the measured x, pooled over the
//! segments).
//!
//! **Integration**: the LuGre equation is stiff while sliding (σ0·|v|/g ~ 10³–10⁴ 1/s)
//! and the bristle oscillation is lightly damped: the trapezoidal rule (A-stable, no
//! numerical damping of the oscillation), solved by Newton's method with the
//! component's analytic partials, with [`substeps`] sub-steps per sample chosen from
//! the fastest rate of the segment (h·max(ω, σ0|v|_max/F_C) ≤ 0.25) and kept fixed
//! during the fit so that the simulated x is a smooth function of the parameters.
//! F_h is interpolated linearly between samples. A unit test checks it against a step
//! eight times finer.
//!
//! **Parameters**: σ0, σ1, F_S per direction, by bounded Levenberg–Marquardt
//! ([`crate::fit::levenberg_marquardt`]), each direction on its own ramps (the two
//! directions share no parameter; they are fitted on two threads). F_C, v_s, σ2 and α
//! are held at the steady-state fit: the steady windows determine them directly and
//! much better than a few short transients, and they enter the segments only through
//! the few milliseconds of sliding. F_S is re-estimated because the creep near the
//! breakaway depends on it as much as on σ0 (the quasi-static law below). The dynamic
//! F_S is reported but not written to the rig (the steady-state fit's is).
//!
//! **One set per ramp.** A ramp of direction d is simulated with set d for both signs
//! of the velocity. The bristle state z is one state; the simulated rod's velocity
//! changes sign by a hair during pre-sliding (the residual force noise), and with the
//! other direction's σ0 (the rig's, not being fitted) the bristle force σ0·z then jumps.
//! Fitting each direction with the other set at the rig's σ0 = 5e6 on truth C
//! (σ0 = 3e6) drove σ0 to 5e6 with a 30 µm RMS misfit.
//!
//! **Start values** from the quasi-static creep law, the slow limit of the equations
//! above (v → 0, g = F_S, σ0·z = F_h − F_L):
//!
//! ```text
//! x − x0 = −(F_S/σ0)·ln(1 − F/F_S)
//! ```
//!
//! fitted to the ramps' (F, x) samples by a grid over F_S above the largest force
//! with x linear in 1/σ0 ([`creep_start`]). The segment ends [`BREAKAWAY_SPAN`] past
//! rest, which on the virtual benches the creep reaches at 70–85 % of F_S, before the
//! breakaway: the ramp's largest force is *not* F_S (started there, the fit broke the
//! simulated rod away inside the segment and stalled at σ0 80 % off), and the
//! steady-state F_S as the start (as before) left truth B seed 2 in a local minimum
//! with σ0 10 % off.
//!
//! **Stage 1**: σ0 and F_S with σ1 = 0 (the null hypothesis: no measurable bristle
//! damping). A parameter that is not identifiable (below) is held (σ0 at the rig's, F_S
//! at the steady-state fit's) and the rest refitted.
//!
//! **Excitation of σ1.** σ1 shows only where the bristles move fast (dz/dt): a
//! force step or the damped bristle oscillation ω = √(σ0/M). On a 50 N/s ramp dz/dt is
//! ~10⁻⁵ m/s, σ1·ż a few hundredths of a newton. Before fitting σ1 the fit asks
//! whether the recording could show it at all: at the stage-1 optimum it simulates
//! σ1 = 2√(σ0·M) (critical damping, the most the bristles plausibly have) and σ1 = 0
//! and computes
//!
//! ```text
//! E = Σ (x(σ1 = crit) − x(σ1 = 0))² / (s²·τ)       (offsets profiled out)
//! ```
//!
//! with s² the residual variance and τ the residuals' correlation time: the squared
//! number of standard errors by which the data tell the two apart (the non-centrality
//! of the test below). E < [`MIN_EXCITATION`] = 16 (a σ1 at critical damping would not
//! be determined to ±50 % at two standard errors): σ1 is *not identifiable, not
//! excited*, and the report gives the RMS and largest change of x it would make. On
//! the friction map's breakaway ramps E is 2–12 on all three virtual truths (σ1 at
//! critical damping moves x by 0.1–0.2 µm RMS, 1–6 µm at the very end of a ramp,
//! against 5 µm noise): σ1 is not identifiable from this experiment on any bench,
//! including truth C's 2000 N·s/m (which moves x by 0.01–0.03 σ_x RMS).
//!
//! **Stage 2** (only when excited): σ1 free in [0, 2·crit] with σ0 and F_S, from the
//! stage-1 optimum with σ1 = 0.1·crit, and the verdicts on σ0 and F_S made again
//! with σ1 free: stage 1's, made with σ1 = 0, do not hold on a record that shows the
//! bristle damping (on force steps below the breakaway, σ1 = 0 misfitted the ringing,
//! drove F_S to its bound and σ0 to 4.5e6 for a truth of 3e6, and both were then
//! called not identifiable). σ1 is identified only if it is not at a bound, its
//! relative standard error is below [`MAX_RSE`], and freeing it improves the fit
//! significantly: the likelihood ratio Λ = (S₁ − S₂)/(s²·τ)
//! ([`crate::stats::lr_statistic`], S the residual sums of squares without and with
//! σ1, the same σ0 and F_S free in both) is at least [`MIN_LR`] = 10.83 (the 99.9 %
//! point of χ²₁). The unit test
//! `sigma1_is_identified_within_a_factor_two_where_force_steps_excite_the_bristles`
//! shows the branch on such a record: σ0 = 3.005e6 ± 6e3 and σ1 = 1999 ± 12 N·s/m for
//! 3e6 and 2000, F_S held (the force never nears the breakaway). The relative standard
//! error alone let model error make σ1 "identified" (truth B seed 1: 6.6e4 N·s/m for a
//! truth of 0.1); with the search range capped at 2·crit such a value sits at the bound.
//!
//! **Uncertainties.** The residuals of an output-error fit are correlated (the
//! position transmitter's 50 Hz and 20 Hz interference, the smoothed force noise
//! propagated through the creep, model error near the breakaway), and the information
//! on F_S and σ0 is concentrated at the end of each ramp, where the creep is fastest.
//! (JᵀJ)⁻¹·χ²_red·τ, used before, gave σ0 ± 3–30 N/m against true errors of
//! 1e4–3e4 N/m (60–2500 standard errors). Three estimates now, the largest reported:
//!
//! - the cluster-robust sandwich [`crate::fit::LmResult::cluster_covariance`] over
//!   contiguous blocks of at least [`MIN_BLOCK`] samples and 20 correlation times,
//!   which makes no assumption on the residuals within a block;
//! - a delete-one-block jackknife over [`JACKKNIFE_BLOCKS`] blocks per ramp, each
//!   deletion refitted from the optimum: it also sees the fit's nonlinearity (F_S
//!   near the end of the ramp);
//! - the stationary sandwich [`crate::fit::LmResult::stationary_covariance`] (the
//!   residuals' autocovariance to [`STATIONARY_LAG`] lags): the first two rest on a
//!   few blocks at the end of a ramp and scatter by a factor of three from one noise
//!   realisation to the next (σ0 ± 0.14–0.58 % on 24 seeds of truth A, whose σ0
//!   errors scatter by 0.27 %); this one does not, so a realisation whose blocks
//!   happen to line up small is not reported as more precise than it is.
//!
//! Measured on 24 seeds of truth A's friction map (`identify friction --dynamic --json`,
//! 96 checks of σ0 and F_S): σ0 errors scatter by 0.27–0.31 %, F_S by 0.22–0.25 %, the
//! reported standard errors average 0.28–0.32 % and 0.21–0.25 %; RMS error/SE 1.07, 2
//! of 96 beyond 3 (one ramp, seed 2 forward: σ0 −0.8 %, F_S +0.7 %, 3 standard
//! deviations of the seeds' own scatter), the worst 4.3. On
//! truth C the negative ramp's F_S comes out 2.5–3.1 % below the cold value, beyond its
//! standard error: that ramp runs 90–100 s into the run, when the friction has drifted
//! (−6 %·(1 − e^(−95/150)) ≈ −2.8 %), so it is measured, not missed.
//!
//! **Identifiability** of σ0 and F_S: not identifiable when at a bound, when the
//! Jacobian column is (nearly) a combination of the others (variance inflation factor
//! above [`MAX_VIF`]), or when the sandwich's relative standard error exceeds
//! [`MAX_RSE`]. Not identifiable values are held (σ0, σ1 at the rig's; they are not
//! written by `--write-rig`).
//!
//! # JSON (`"dynamic"` of `identify friction --json`)
//!
//! ```text
//! "dynamic": {
//!   "positive": { "sigma0": {"value", "se", "identified", "reason", "fitted"},
//!                 "sigma1": {...}, "F_S": {...},
//!                 "sigma1_test": {"critical", "excitation", "effect_rms",
//!                                 "effect_max", "lr", "p"} },
//!   "negative": { ... },
//!   "x_rmse": m, "sigma_x": m, "chi2_red": -, "inflation": -,
//!   "segments": [ {"kind": "breakaway" | "presliding", "direction", "t": [t0, t1],
//!                  "samples", "x_rmse"} ],
//!   "presliding": null | { "x_rmse": m, "chi2_red": -,
//!                  "position_lag": {"value": s, "se", "identified", "reason",
//!                                   "fitted", "documented": bool},
//!                  "mass": {"value": kg, "se", "identified", "reason", "fitted",
//!                           "rig": kg} }
//! }
//! ```
//!
//! `x_rmse` and `chi2_red` at the top are the ramps'; `"presliding"` is the sweep's fit
//! (null without a sweep), its x RMSE with the slow creep profiled out.
//!
//! `value`/`se` SI (N/m, N·s/m, N); `reason` is null when identified; `se` is null for a
//! parameter not identified (held: `value` is then the rig's); `fitted` is what the fit
//! reached before the verdict (null for σ1 when it was not excited, hence not fitted).
//! `sigma1_test`: critical damping [N·s/m], E, the RMS and largest change of x [m] that
//! σ1 = critical makes, and Λ with its χ²₁ tail probability (null when not fitted).
//! The simulation of the report (plot, `x_rmse`) uses σ1 = 0 where σ1 is not identified.
//!
//! # σ1 from the presliding sweep
//!
//! σ1 needs fast bristle motion. The stop before each breakaway search is one such
//! transient, but on truth C (σ1 = 2000 N·s/m) the rod stops within 2 ms and springs
//! back in ≈ 7 ms, damped mostly by the oil flowing through the supply restrictions,
//! which the fit sees only through pressure transmitters with a 1 ms response time:
//! nothing of σ1 is left to see there. The friction map therefore runs a
//! **presliding sweep** at its end (phase `friction-presliding`):
//! the rod at rest, the force swept in a sine through the bristle resonance well
//! below the breakaway. Its segments ([`SegmentKind::Presliding`]) are fitted by
//! [`crate::friction_presliding`] after the ramps, with σ0 from the ramps; the σ1 and
//! σ1 test of each direction reported here are then the sweep's. Without a sweep (a
//! recording of another program, or an older map) σ1 comes from the ramps as above,
//! and is "not excited".

use crate::fit::{levenberg_marquardt, LmProblem};
use crate::friction::{Direction, DirectionFit};
use crate::input::{label, Dataset};
use crate::stats::inflation;
use model::components::rod::Rod;
use model::rig::{Friction, LuGreSet};
use model::Channel;
use serde_json::{json, Value};

/// How far past its rest position a breakaway segment follows the rod [m].
pub const BREAKAWAY_SPAN: f64 = 0.3e-3;
/// Half-width [samples] of the centred moving average applied to the measured F_h of a
/// breakaway ramp. The pressure noise on F_h (a few newtons a sample, white) would
/// shake the simulated rod at its bristle resonance, and the LuGre model turns such a
/// vibration into a creep (the |v| in dz/dt relaxes z whatever the sign of v): over a
/// 15 s ramp that creep grows to millimetres the real rod, pushed by the smooth true
/// force, never makes. Two passes of a zero-phase 101-sample average (≈ 0.1 s: whole
/// periods of 20 Hz inverter and 50 Hz mains interference) leave a 50 N/s ramp
/// unchanged and take the noise below what the creep can pick up.
pub const RAMP_SMOOTHING: usize = 50;
/// Largest relative standard error of an identified parameter.
pub const MAX_RSE: f64 = 0.5;
/// Largest variance inflation factor 1/(1 − R²) of a Jacobian column on the others.
pub const MAX_VIF: f64 = 100.0;
/// Shortest block [samples] of the cluster-robust covariance; a block is also at
/// least 20 residual correlation times long ([`crate::stats::inflation`]).
pub const MIN_BLOCK: usize = 100;
/// Longest lag [samples] of the residual autocovariance in the stationary
/// covariance ([`crate::fit::LmResult::stationary_covariance`]): the residuals of a
/// ramp stay correlated for a few tenths of a second (the smoothed force noise carried
/// through the creep). On 24 seeds of truth A's friction map, 100 lags left the
/// standard errors of F_S 1.65× too small (RMS error/SE), 400 lags 1.4×.
pub const STATIONARY_LAG: usize = 400;
/// Blocks per segment of the delete-one-block jackknife of the standard errors.
pub const JACKKNIFE_BLOCKS: usize = 8;
/// Smallest excitation E of σ1 (module doc) for it to be fitted at all. E is the
/// squared number of standard errors by which the data tell σ1 = 2√(σ0·M) (critical
/// damping) from σ1 = 0, so a σ1 at critical damping would be determined to
/// ±1/√E of itself: E ≥ 16 asks for ±50 % at two standard errors. Below it even the
/// most damped bristles the model allows could not be told from none.
pub const MIN_EXCITATION: f64 = 16.0;
/// Smallest likelihood-ratio statistic of freeing σ1 for it to be identified: the
/// 99.9 % quantile of χ²₁ (a false "identified" one time in a thousand).
pub const MIN_LR: f64 = 10.83;

/// What a segment is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SegmentKind {
    /// A breakaway ramp (`friction-breakaway`), fitted per direction.
    Breakaway,
    /// A presliding sweep (`friction-presliding`), fitted by
    /// [`crate::friction_presliding`] with both directions' sets.
    Presliding,
}

impl SegmentKind {
    /// The JSON name.
    pub fn name(self) -> &'static str {
        match self {
            SegmentKind::Breakaway => "breakaway",
            SegmentKind::Presliding => "presliding",
        }
    }
}

/// One breakaway ramp or presliding sweep of the recording with its measured input
/// and output; the rod starts at rest.
#[derive(Debug, Clone)]
pub struct Segment {
    /// Breakaway ramp or presliding sweep.
    pub kind: SegmentKind,
    /// Direction of the phase it belongs to (a sweep: positive; it moves both ways).
    pub direction: Direction,
    /// Phase label (for messages).
    pub label: String,
    /// Sample times [s].
    pub t: Vec<f64>,
    /// Measured hydraulic force [N].
    pub f_h: Vec<f64>,
    /// Measured load force [N] (zeros when not recorded).
    pub f_l: Vec<f64>,
    /// Measured position [m].
    pub x: Vec<f64>,
    /// Sub-steps per sample interval (fixed during the fit).
    pub substeps: usize,
    /// Drift factors (F_S and F_C, σ2) of the steady-state fit at the segment's
    /// middle, positive and negative direction ((1, 1) without a drift); used by the
    /// sweep's fit, whose friction is held.
    pub drift: [(f64, f64); 2],
}

/// One fitted parameter with its verdict.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// Value [SI]: the fitted one when identified, else the one held (rig's).
    pub value: f64,
    /// Standard error (None when not identified).
    pub se: Option<f64>,
    /// Whether the data determine it.
    pub identified: bool,
    /// Why not, when not.
    pub reason: Option<String>,
    /// The value the fit reached before the verdict (for the record).
    pub fitted: f64,
}

/// σ0, σ1, F_S of one direction.
#[derive(Debug, Clone, PartialEq)]
pub struct DirectionDynamic {
    /// Bristle stiffness [N/m].
    pub sigma0: Param,
    /// Bristle damping [N·s/m].
    pub sigma1: Param,
    /// Static force F_S [N] (re-estimated from the breakaway timing; not written).
    pub f_s: Param,
}

/// The identifiability test of σ1 of one direction (module doc).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sigma1Test {
    /// Critical damping 2√(σ0·M) at the fitted σ0 [N·s/m].
    pub critical: f64,
    /// Σ(Δx)²/(s²·τ) of σ1 = critical against σ1 = 0 (offsets profiled out).
    pub excitation: f64,
    /// RMS of that Δx [m].
    pub effect_rms: f64,
    /// Largest |Δx| [m].
    pub effect_max: f64,
    /// Likelihood-ratio statistic of freeing σ1 (None when not excited: not fitted).
    pub lr: Option<f64>,
    /// Its χ²₁ tail probability.
    pub p: Option<f64>,
}

/// Residual summary of one segment.
#[derive(Debug, Clone)]
pub struct SegmentFit {
    /// The segment.
    pub segment: Segment,
    /// Simulated x with the fitted parameters, offset removed to match [m].
    pub x_sim: Vec<f64>,
    /// RMS residual [m].
    pub rmse: f64,
}

/// The dynamic fit of both directions.
#[derive(Debug, Clone)]
pub struct DynamicFit {
    /// Positive direction.
    pub positive: DirectionDynamic,
    /// Negative direction.
    pub negative: DirectionDynamic,
    /// The σ1 test of each direction (positive, negative).
    pub sigma1_tests: [Sigma1Test; 2],
    /// RMS position residual over all segments [m].
    pub x_rmse: f64,
    /// Position noise used as weight [m].
    pub sigma_x: f64,
    /// Reduced χ² of the weighted residuals.
    pub chi2_red: f64,
    /// Residual correlation factor τ applied to the covariance.
    pub inflation: f64,
    /// Every breakaway segment with its simulation.
    pub segments: Vec<SegmentFit>,
    /// The presliding sweeps' fit (σ1 and the position lag), when the recording has
    /// sweeps; its σ1 and tests are those of `positive`/`negative`/`sigma1_tests`.
    pub presliding: Option<crate::friction_presliding::PreslidingFit>,
    /// Friction used in the final simulation (both directions).
    pub friction: Friction,
}

/// Parameter order of the fit: σ0+, σ1+, F_S+, σ0−, σ1−, F_S−.
const NAMES: [&str; 3] = ["sigma0", "sigma1", "F_S"];

/// Sub-steps per sample of `dt` so that h·max(√(σ0/M), σ0·|v|max/F_C, (σ1+σ2)/M) ≤ 0.25.
pub fn substeps(dt: f64, mass: f64, set: &LuGreSet, v_max: f64) -> usize {
    let rate =
        (set.sigma0 / mass).sqrt().max(set.sigma0 * v_max / set.f_c.max(1.0)).max((set.sigma1 + set.sigma2) / mass);
    ((dt * rate / 0.25).ceil() as usize).clamp(1, 40)
}

/// Simulates the rod over the segment with friction `fr` (positions relative to the
/// start, x(t0) = 0). `None` when the Newton iteration diverges.
pub fn simulate(seg: &Segment, mass: f64, fr: &Friction) -> Option<Vec<f64>> {
    simulate_seen(seg, mass, fr, 0.0)
}

/// As [`simulate`], x as a transmitter of first-order response time `tau` shows it:
/// the lag follows x at every sub-step (following it only at the samples, the
/// straight lines between them cut a 100 Hz oscillation's lagged part by 3 %).
pub fn simulate_seen(seg: &Segment, mass: f64, fr: &Friction, tau: f64) -> Option<Vec<f64>> {
    let mut lag = model::components::transmitter::FirstOrderLag::new(tau);
    let t_start = seg.t[0];
    lag.follow(0.0, t_start);
    let rod = Rod { mass, stroke: f64::INFINITY, friction: *fr };
    let n = seg.t.len();
    let mut out = Vec::with_capacity(n);
    // At rest: the bristles carry the net force.
    let f0 = seg.f_h[0] - seg.f_l[0];
    let mut last_positive = f0 >= 0.0;
    let set = if last_positive { &fr.positive } else { &fr.negative };
    let (mut v, mut z) = (0.0, f0 / set.sigma0);
    let mut x = 0.0;
    out.push(0.0);
    let m = seg.substeps.max(1);
    for i in 1..n {
        let dt = seg.t[i] - seg.t[i - 1];
        let h = dt / m as f64;
        for k in 0..m {
            let a0 = k as f64 / m as f64;
            let a1 = (k + 1) as f64 / m as f64;
            let f_at = |a: f64, y: &[f64]| y[i - 1] + a * (y[i] - y[i - 1]);
            let (fh0, fl0) = (f_at(a0, &seg.f_h), f_at(a0, &seg.f_l));
            let (fh1, fl1) = (f_at(a1, &seg.f_h), f_at(a1, &seg.f_l));
            let e0 = rod.eval(v, z, fh0, fl0, last_positive);
            let (mut v1, mut z1) = (v + h * e0.accel, z + h * e0.lugre.zdot);
            // Newton; the |v| kink can make it alternate around v = 0 by a hair, and the
            // last iterate is then as good as the step.
            for _ in 0..40 {
                let lp = if v1 != 0.0 { v1 > 0.0 } else { last_positive };
                let e1 = rod.eval(v1, z1, fh1, fl1, lp);
                let r1 = v1 - v - 0.5 * h * (e0.accel + e1.accel);
                let r2 = z1 - z - 0.5 * h * (e0.lugre.zdot + e1.lugre.zdot);
                let j11 = 1.0 + 0.5 * h * e1.lugre.df_dv / mass;
                let j12 = 0.5 * h * e1.lugre.df_dz / mass;
                let j21 = -0.5 * h * e1.lugre.dzdot_dv;
                let j22 = 1.0 - 0.5 * h * e1.lugre.dzdot_dz;
                let det = j11 * j22 - j12 * j21;
                if !det.is_finite() || det == 0.0 {
                    return None;
                }
                let dv = (r1 * j22 - r2 * j12) / det;
                let dz = (j11 * r2 - j21 * r1) / det;
                v1 -= dv;
                z1 -= dz;
                if !v1.is_finite() || !z1.is_finite() {
                    return None;
                }
                if dv.abs() <= 1e-13 * (1.0 + v1.abs()) && dz.abs() <= 1e-16 + 1e-12 * z1.abs() {
                    break;
                }
            }
            x += 0.5 * h * (v + v1);
            if v1 != 0.0 {
                last_positive = v1 > 0.0;
            }
            v = v1;
            z = z1;
            if lag.lags() {
                lag.follow(x, seg.t[i - 1] + (k + 1) as f64 * h);
            }
        }
        out.push(if lag.lags() { lag.follow(x, seg.t[i]) } else { x });
    }
    Some(out)
}

/// Centred moving average of half-width `h` (shrinking at the ends; `h = 0`: a copy).
pub fn centred_average(y: &[f64], h: usize) -> Vec<f64> {
    let n = y.len();
    let mut cs = vec![0.0; n + 1];
    for i in 0..n {
        cs[i + 1] = cs[i] + y[i];
    }
    (0..n)
        .map(|i| {
            let w = h.min(i).min(n - 1 - i);
            (cs[i + w + 1] - cs[i - w]) / (2 * w + 1) as f64
        })
        .collect()
}

/// The residuals of one segment with the offset profiled out.
fn residuals_of(seg: &Segment, sim: &[f64]) -> Vec<f64> {
    let r: Vec<f64> = seg.x.iter().zip(sim).map(|(m, s)| m - s).collect();
    let off = r.iter().sum::<f64>() / r.len().max(1) as f64;
    r.into_iter().map(|v| v - off).collect()
}

/// The breakaway ramps and presliding sweeps of the recording, as segments. `drift`
/// gives the steady-state fit's drift factors at a recording time (positive,
/// negative direction).
pub fn segments(
    ds: &Dataset,
    base: &Friction,
    drift: &dyn Fn(f64) -> [(f64, f64); 2],
    warnings: &mut Vec<String>,
) -> crate::error::Result<Vec<Segment>> {
    let s = &ds.rec.sensors;
    let names = [Channel::Position, Channel::ChamberA, Channel::ChamberB, Channel::ChamberC, Channel::ChamberD];
    for c in names {
        s.require(c.name())?;
    }
    let cyl = &ds.rig.rig.cylinder;
    let t = s.t();
    let col = |c: Channel| s.f64(c.name()).unwrap_or(&[]);
    let (x, pa, pb, pc, pd) = (
        col(Channel::Position),
        col(Channel::ChamberA),
        col(Channel::ChamberB),
        col(Channel::ChamberC),
        col(Channel::ChamberD),
    );
    let fl = s.f64(Channel::LoadForce.name());
    let n = t.len();
    let fh: Vec<f64> = (0..n).map(|i| cyl.hydraulic_force([pa[i], pb[i], pc[i], pd[i]])).collect();
    let finite =
        |i: usize| t[i].is_finite() && x[i].is_finite() && fh[i].is_finite() && fl.is_none_or(|f| f[i].is_finite());
    let idx = |time: f64| t.partition_point(|&v| v < time);
    let mass = ds.rig.rig.mass;
    // The chamber transmitters' documented first-order response times (for the sweeps).
    let taus = [Channel::ChamberA, Channel::ChamberB, Channel::ChamberC, Channel::ChamberD]
        .map(|c| ds.rig.sensor(c.name()).and_then(|s| s.response_time).unwrap_or(0.0));
    let make = |kind: SegmentKind,
                dir: Direction,
                lab: String,
                r: std::ops::Range<usize>,
                sweep: Option<recording::sweep::Sweep>|
     -> Option<Segment> {
        if r.len() < crate::input::MIN_SAMPLES || !r.clone().all(finite) {
            return None;
        }
        let tt = t[r.clone()].to_vec();
        let xs = x[r.clone()].to_vec();
        let v_max = xs
            .windows(2)
            .zip(tt.windows(2))
            .map(|(p, q)| ((p[1] - p[0]) / (q[1] - q[0])).abs())
            .fold(0.0, f64::max)
            .min(0.05);
        let dt = (tt[tt.len() - 1] - tt[0]) / (tt.len() - 1) as f64;
        let set = match dir {
            Direction::Positive => &base.positive,
            Direction::Negative => &base.negative,
        };
        let (f_h, substeps) = match kind {
            SegmentKind::Breakaway => (
                centred_average(&centred_average(&fh[r.clone()], RAMP_SMOOTHING), RAMP_SMOOTHING),
                substeps(dt, mass, set, v_max),
            ),
            SegmentKind::Presliding => (
                {
                    let restored = [pa, pb, pc, pd]
                        .iter()
                        .zip(taus)
                        .map(|(p, tau)| {
                            crate::friction_presliding::restore(&t[r.clone()], &p[r.clone()], tau, sweep.as_ref())
                        })
                        .collect::<Vec<_>>();
                    (0..r.len())
                        .map(|i| cyl.hydraulic_force([restored[0][i], restored[1][i], restored[2][i], restored[3][i]]))
                        .collect()
                },
                substeps(dt, mass, &base.positive, v_max).max(substeps(dt, mass, &base.negative, v_max)),
            ),
        };
        Some(Segment {
            kind,
            direction: dir,
            label: lab,
            f_h,
            f_l: fl.map_or(vec![0.0; r.len()], |f| f[r.clone()].to_vec()),
            drift: drift(0.5 * (tt[0] + tt[tt.len() - 1])),
            t: tt,
            x: xs,
            substeps,
        })
    };
    let sign = |d: Direction| if d == Direction::Positive { 1.0 } else { -1.0 };
    let mut out = Vec::new();
    for ph in ds.rec.phases().iter().filter(|p| p.experiment() == Some("friction-breakaway")) {
        let dir = match ph.str("direction") {
            Some("+") => Direction::Positive,
            Some("-") => Direction::Negative,
            _ => continue,
        };
        let i0 = idx(ph.t_start);
        let i1 = ph.t_end.map_or(n, |e| t.partition_point(|&v| v <= e));
        if i1 <= i0 + 2 * crate::input::MIN_SAMPLES {
            continue;
        }
        let k = 50.min((i1 - i0) / 4);
        let x0 = x[i0..i0 + k].iter().sum::<f64>() / k as f64;
        let end = (i0..i1).find(|&i| sign(dir) * (x[i] - x0) > BREAKAWAY_SPAN).unwrap_or(i1);
        match make(SegmentKind::Breakaway, dir, label(ph), i0..end, None) {
            Some(s) => out.push(s),
            None => warnings.push(format!(
                "dynamic fit: breakaway search {} has missing samples or is too short; left out",
                label(ph)
            )),
        }
    }
    for ph in ds.rec.phases().iter().filter(|p| p.experiment() == Some(recording::sweep::PHASE)) {
        let i0 = idx(ph.t_start);
        let i1 = ph.t_end.map_or(n, |e| t.partition_point(|&v| v <= e));
        let sweep = recording::sweep::Sweep::of(ph);
        if sweep.is_none() {
            warnings.push(format!(
                "dynamic fit: presliding sweep {} has no data.band [f_low, f_high] of a logarithmic sweep; its \
                 force is taken sample by sample, with all its noise (σ1 biased high by the force noise)",
                label(ph)
            ));
        }
        match make(SegmentKind::Presliding, Direction::Positive, label(ph), i0..i1, sweep) {
            Some(s) => out.push(s),
            None => warnings.push(format!(
                "dynamic fit: presliding sweep {} has missing samples or is too short; left out",
                label(ph)
            )),
        }
    }
    Ok(out)
}

/// Why a fitted parameter `value` is not identified (`None`: it is) — at a bound of
/// `range` (within 10⁻⁶ of its `scale`), its Jacobian column a combination of the
/// others (variance inflation `vif` above [`MAX_VIF`]), its standard error `se` above
/// [`MAX_RSE`] of it, or none — with how bad that is (the worst is held first).
pub(crate) fn unidentified(
    value: f64,
    range: (f64, f64),
    scale: f64,
    vif: f64,
    se: Option<f64>,
) -> Option<(f64, String)> {
    let (lo, hi) = range;
    if value <= lo + 1e-6 * scale || value >= hi - 1e-6 * scale {
        Some((f64::INFINITY, format!("at its bound ({value:.3e}) of the search range [{lo:.3e}, {hi:.3e}]")))
    } else if vif > MAX_VIF {
        Some((
            f64::MAX,
            format!("its effect on x is nearly a combination of the other parameters' (variance inflation {vif:.0} > {MAX_VIF})"),
        ))
    } else if let Some(se) = se.filter(|se| *se > MAX_RSE * value.abs() || !se.is_finite()) {
        Some((
            se / value.abs().max(1e-300),
            format!(
                "relative standard error {:.0} % (> {:.0} %): the transients barely depend on it",
                100.0 * se / value.abs(),
                100.0 * MAX_RSE
            ),
        ))
    } else if se.is_none() {
        Some((f64::MAX, "singular Fisher information (no effect on x)".into()))
    } else {
        None
    }
}

/// The residuals' correlation time [samples] ([`crate::stats::inflation`]) over
/// segments of lengths `lens` laid end to end, weighted by their lengths.
pub(crate) fn correlation_time(residuals: &[f64], lens: &[usize]) -> f64 {
    let mut off = 0;
    let mut acc = 0.0;
    for &k in lens {
        acc += inflation(&residuals[off..off + k]) * k as f64;
        off += k;
    }
    acc / off.max(1) as f64
}

fn set_mut(f: &mut Friction, d: usize) -> &mut LuGreSet {
    if d == 0 {
        &mut f.positive
    } else {
        &mut f.negative
    }
}

/// The blocks (residual index ranges) of the cluster-robust covariance over segments
/// of lengths `lens` laid end to end: every segment cut into contiguous blocks of
/// `len` samples (the last one of a segment takes the remainder; a segment shorter
/// than two blocks is one block).
pub fn blocks(lens: &[usize], len: usize) -> Vec<std::ops::Range<usize>> {
    let len = len.max(1);
    let mut out = Vec::new();
    let mut off = 0;
    for &n in lens {
        let k = (n / len).max(1);
        for b in 0..k {
            let end = if b + 1 == k { n } else { (b + 1) * len };
            out.push(off + b * len..off + end);
        }
        off += n;
    }
    out
}

/// σ0 and F_S of the quasi-static creep law x − x0 = −(F_S/σ0)·ln(1 − F/F_S) (the
/// slow limit of the rod and LuGre equations: v → 0, g = F_S, σ0·z = F) fitted to the
/// (F_h − F_L, x) samples of the ramps up to their largest force F_max: for each F_S of
/// a geometric grid above F_max, x is linear in 1/σ0 and the offsets (one per ramp);
/// the F_S with the least squares wins. `sgn` is the direction's sign. The start of
/// the simulation fit; `None` without a usable ramp.
pub fn creep_start(segs: &[&Segment], sgn: f64) -> Option<(f64, f64)> {
    let f_max = segs.iter().flat_map(|s| s.f_h.iter().zip(&s.f_l).map(|(h, l)| sgn * (h - l))).fold(0.0, f64::max);
    if f_max <= 0.0 {
        return None;
    }
    let mut best: Option<(f64, f64, f64)> = None;
    for k in 1..=80 {
        let f_s = f_max * (1.0 + 1e-3 * 1.1f64.powi(k)); // 1.001 … ≈ 2·F_max
        let (mut suu, mut sux, mut sxx) = (0.0, 0.0, 0.0);
        for s in segs {
            // u = −F_S·ln(1 − F/F_S) (sign of the direction), per-ramp means removed.
            let u: Vec<f64> = s
                .f_h
                .iter()
                .zip(&s.f_l)
                .map(|(h, l)| {
                    let f = (sgn * (h - l)).max(0.0);
                    sgn * -f_s * (1.0 - f / f_s).ln()
                })
                .collect();
            let n = u.len() as f64;
            let (um, xm) = (u.iter().sum::<f64>() / n, s.x.iter().sum::<f64>() / n);
            for (ui, xi) in u.iter().zip(&s.x) {
                suu += (ui - um) * (ui - um);
                sux += (ui - um) * (xi - xm);
                sxx += (xi - xm) * (xi - xm);
            }
        }
        if suu <= 0.0 || sux <= 0.0 {
            continue;
        }
        let sse = sxx - sux * sux / suu;
        let sigma0 = suu / sux;
        if best.is_none_or(|(b, _, _)| sse < b) {
            best = Some((sse, sigma0, f_s));
        }
    }
    best.map(|(_, s0, fs)| (s0.clamp(1e4, 1e10), fs))
}

/// What one direction's fit gives back.
struct DirResult {
    params: DirectionDynamic,
    theta: [f64; 3],
    chi2_red: f64,
    tau: f64,
    sigma1_test: Sigma1Test,
}

/// Fits σ0, σ1, F_S per direction to the breakaway ramps (module doc), then σ1 and
/// the position lag to the presliding sweeps when the recording has them
/// ([`crate::friction_presliding`]; their σ1 replaces the ramps'). `base` holds the
/// steady-state parameters (F_S is the start and the value held when not identifiable;
/// the rig's σ0, σ1 are the values kept when those are not); `position_lag` is the rig
/// file's response time of x (fitted on the sweeps when `None`).
pub fn fit(
    segs: Vec<Segment>,
    mass: f64,
    base: &Friction,
    position_lag: Option<f64>,
) -> std::result::Result<DynamicFit, String> {
    let (sweeps, segs): (Vec<Segment>, Vec<Segment>) =
        segs.into_iter().partition(|s| s.kind == SegmentKind::Presliding);
    if segs.is_empty() {
        return Err("no breakaway search in the recording".into());
    }
    // Position noise from the first differences of the ramps, pooled (as
    // stats::noise_from_differences): the rod is (nearly) at rest there, so the
    // differences are noise alone. Only a scale for the residuals: the standard errors
    // and tests use the residuals' own variance.
    let sigma_x = {
        let d: Vec<f64> = segs.iter().flat_map(|s| s.x.windows(2).map(|w| w[1] - w[0])).collect();
        (crate::stats::mad_sigma(&d) / std::f64::consts::SQRT_2).max(1e-9)
    };
    let dirs = [Direction::Positive, Direction::Negative];
    let results: Vec<std::result::Result<Option<DirResult>, String>> = std::thread::scope(|sc| {
        let handles: Vec<_> = dirs
            .iter()
            .enumerate()
            .map(|(d, &dir)| {
                let mine: Vec<&Segment> = segs.iter().filter(|s| s.direction == dir).collect();
                sc.spawn(move || {
                    if mine.is_empty() {
                        Ok(None)
                    } else {
                        fit_direction(&mine, mass, base, d, sigma_x).map(Some)
                    }
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|_| Err("the fit panicked".into()))).collect()
    });
    let mut fr = *base;
    let mut out: Vec<(DirectionDynamic, Sigma1Test)> = Vec::new();
    let (mut chi2_sum, mut tau_sum, mut n_dirs) = (0.0, 0.0, 0.0f64);
    for (d, r) in results.into_iter().enumerate() {
        let set0 = [base.positive, base.negative][d];
        match r? {
            Some(r) => {
                let s = set_mut(&mut fr, d);
                (s.sigma0, s.sigma1, s.f_s) = (r.theta[0], r.theta[1], r.theta[2]);
                chi2_sum += r.chi2_red;
                tau_sum += r.tau;
                n_dirs += 1.0;
                out.push((r.params, r.sigma1_test));
            }
            None => {
                let held = |v: f64| Param {
                    value: v,
                    se: None,
                    identified: false,
                    reason: Some("no breakaway search in this direction".into()),
                    fitted: v,
                };
                out.push((
                    DirectionDynamic { sigma0: held(set0.sigma0), sigma1: held(set0.sigma1), f_s: held(set0.f_s) },
                    Sigma1Test::default(),
                ));
            }
        }
    }
    let mut seg_fits = Vec::new();
    let (mut ss, mut nn) = (0.0, 0usize);
    for s in segs {
        let set = if s.direction == Direction::Positive { fr.positive } else { fr.negative };
        let one = Friction { positive: set, negative: set };
        let sim = simulate(&s, mass, &one).ok_or("the simulation diverged at the fitted parameters")?;
        let res = residuals_of(&s, &sim);
        let off = s.x.iter().zip(&sim).map(|(m, v)| m - v).sum::<f64>() / sim.len() as f64;
        let rms = (res.iter().map(|v| v * v).sum::<f64>() / res.len() as f64).sqrt();
        ss += res.iter().map(|v| v * v).sum::<f64>();
        nn += res.len();
        seg_fits.push(SegmentFit { x_sim: sim.iter().map(|v| v + off).collect(), rmse: rms, segment: s });
    }
    let (mut neg, mut pos) = (out.pop().ok_or("no result")?, out.pop().ok_or("no result")?);
    // The sweeps: σ1 where the bristles were made to move, with σ0 from the ramps.
    let presliding = if sweeps.is_empty() {
        None
    } else {
        let mut held = fr;
        (held.positive.sigma0, held.negative.sigma0) = (pos.0.sigma0.value, neg.0.sigma0.value);
        (held.positive.sigma1, held.negative.sigma1) = (base.positive.sigma1, base.negative.sigma1);
        let p = crate::friction_presliding::fit(&sweeps, mass, &held, position_lag, sigma_x)?;
        for (d, (dd, test)) in [&mut pos, &mut neg].into_iter().enumerate() {
            dd.sigma1 = p.sigma1[d].clone();
            *test = p.tests[d].clone();
            let s = set_mut(&mut fr, d);
            s.sigma1 = if p.sigma1[d].identified { p.sigma1[d].value } else { 0.0 };
        }
        Some(p)
    };
    Ok(DynamicFit {
        positive: pos.0,
        negative: neg.0,
        sigma1_tests: [pos.1, neg.1],
        presliding,
        x_rmse: (ss / nn.max(1) as f64).sqrt(),
        sigma_x,
        chi2_red: chi2_sum / n_dirs.max(1.0),
        inflation: tau_sum / n_dirs.max(1.0),
        segments: seg_fits,
        friction: fr,
    })
}

/// The fit of one direction's segments: θ = [σ0, σ1, F_S] of set `d` (module doc:
/// stage 1 with σ1 = 0, the excitation of σ1, stage 2 with σ1 free when excited).
fn fit_direction(
    segs: &[&Segment],
    mass: f64,
    base: &Friction,
    d: usize,
    sigma_x: f64,
) -> std::result::Result<DirResult, String> {
    let set = [base.positive, base.negative][d];
    let first = segs[0];
    let sgn = if first.direction == Direction::Positive { 1.0 } else { -1.0 };
    // Start values from the quasi-static creep law (module doc), fitted to the force
    // and position of the ramps: no simulation needed.
    let (s0, f_s0) = creep_start(segs, sgn).unwrap_or((set.sigma0, set.f_s));
    // F_S within 30 % of the creep law's and of the steady-state map's: a record that
    // stays well below the breakaway (force steps, a short ramp) gives a creep F_S
    // just above its largest force, and the F_S held when it is not identifiable is
    // the steady-state map's, which the range must contain.
    let lo = [1e4, 0.0, 0.7 * f_s0.min(set.f_s)];
    let mut hi = [1e10, 0.0, 1.3 * f_s0.max(set.f_s)];
    let lens: Vec<usize> = segs.iter().map(|s| s.t.len()).collect();
    let n_total: usize = lens.iter().sum();
    let sims = |th: &[f64]| -> Option<Vec<Vec<f64>>> {
        let mut s = set;
        (s.sigma0, s.sigma1, s.f_s) = (th[0], th[1], th[2]);
        let fr = Friction { positive: s, negative: s };
        segs.iter().map(|g| simulate(g, mass, &fr)).collect()
    };
    let residuals = |th: &[f64]| -> Option<Vec<f64>> {
        let mut r = Vec::with_capacity(n_total);
        for (g, sim) in segs.iter().zip(sims(th)?) {
            r.extend(residuals_of(g, &sim).into_iter().map(|v| v / sigma_x));
        }
        Some(r)
    };
    // One fit with the free mask `free` from `theta`, the held parameters' verdicts
    // given; returns the fit, its sandwich covariance, χ²_red, τ.
    struct Stage {
        r: crate::fit::LmResult,
        cov: Option<nalgebra::DMatrix<f64>>,
        sse: f64,
        dof: f64,
        tau: f64,
    }
    let run = |theta: &[f64], free: &[bool], hi: &[f64], scale: &[f64]| -> std::result::Result<Stage, String> {
        let pr = LmProblem { lower: &lo, upper: hi, scale, free };
        let r = levenberg_marquardt(&residuals, theta, &pr, 40)?;
        let sse = r.residuals.iter().map(|v| v * v).sum::<f64>();
        let dof = (r.residuals.len() as f64 - r.free_count() as f64 - segs.len() as f64).max(1.0);
        let tau = correlation_time(&r.residuals, &lens);
        let block = MIN_BLOCK.max((20.0 * tau).ceil() as usize);
        let cov = r.cluster_covariance(&blocks(&lens, block));
        Ok(Stage { cov, sse, dof, tau, r })
    };
    let crit = 2.0 * (s0 * mass).sqrt();
    let scale = [s0, crit, f_s0];
    let se_of = |st: &Stage, k: usize| st.cov.as_ref().map(|c| c[(k, k)].max(0.0).sqrt());
    // Verdict on a free parameter of a stage: None when identified.
    let verdict = |st: &Stage, k: usize, hi: &[f64]| {
        unidentified(st.r.theta[k], (lo[k], hi[k]), scale[k], st.r.vif()[k], se_of(st, k))
    };
    // Stage 1: σ0 and F_S with σ1 = 0, holding the worst non-identifiable one and
    // refitting until the rest are identified.
    let theta = vec![s0, 0.0, f_s0];
    let mut free = vec![true, false, true];
    let mut reasons: [Option<String>; 3] = [None, None, None];
    let mut fitted = [s0, f64::NAN, f_s0];
    let mut stage = run(&theta, &free, &hi, &scale)?;
    for k in [0, 2] {
        fitted[k] = stage.r.theta[k];
    }
    // The stage-1 optimum with σ0 and F_S both free: stage 2 starts from it, and the
    // likelihood ratio compares with it (the two differ by σ1 alone).
    let (stage1_theta, stage1_sse) = (stage.r.theta.clone(), stage.sse);
    // Holds the worst non-identifiable one of σ0 and F_S and refits, until the rest
    // are identified (σ1 as `free` has it).
    let hold_unidentified = |mut stage: Stage,
                             free: &mut [bool],
                             reasons: &mut [Option<String>; 3],
                             hi: &[f64],
                             scale: &[f64]|
     -> std::result::Result<Stage, String> {
        loop {
            let mut theta = stage.r.theta.clone();
            let worst = [0, 2]
                .into_iter()
                .filter(|&k| free[k])
                .filter_map(|k| verdict(&stage, k, hi).map(|(b, r)| (b, k, r)))
                .max_by(|a, b| a.0.total_cmp(&b.0));
            let Some((_, k, reason)) = worst else { return Ok(stage) };
            reasons[k] = Some(reason);
            free[k] = false;
            theta[k] = [set.sigma0, 0.0, set.f_s][k];
            stage = run(&theta, free, hi, scale)?;
            if !free.iter().any(|&f| f) {
                return Ok(stage);
            }
        }
    };
    stage = hold_unidentified(stage, &mut free, &mut reasons, &hi, &scale)?;
    // Excitation of σ1: how much σ1 at critical damping 2√(σ0·M) would move the
    // simulated x, against the residual noise (the non-centrality of the test below).
    let s0_fit = stage.r.theta[0];
    let crit = 2.0 * (s0_fit * mass).sqrt();
    let s2 = stage.sse / stage.dof * sigma_x * sigma_x;
    let mut test = Sigma1Test { critical: crit, ..Default::default() };
    let at = |s1: f64| {
        let mut th = stage.r.theta.clone();
        th[1] = s1;
        sims(&th)
    };
    let (with, without) = (at(crit).ok_or("the simulation diverged")?, at(0.0).ok_or("the simulation diverged")?);
    let mut ssd = 0.0;
    let mut dmax = 0.0f64;
    for (a, b) in with.iter().zip(&without) {
        let dd: Vec<f64> = a.iter().zip(b).map(|(p, q)| p - q).collect();
        let m = dd.iter().sum::<f64>() / dd.len().max(1) as f64; // offsets are profiled out
        ssd += dd.iter().map(|v| (v - m).powi(2)).sum::<f64>();
        dmax = dmax.max(dd.iter().map(|v| (v - m).abs()).fold(0.0, f64::max));
    }
    test.excitation = ssd / (s2 * stage.tau);
    test.effect_rms = (ssd / n_total as f64).sqrt();
    test.effect_max = dmax;
    let noise = (s2).sqrt();
    let mut final_stage = stage;
    if test.excitation < MIN_EXCITATION {
        reasons[1] = Some(format!(
            "not excited: σ1 at critical damping ({crit:.3e} N·s/m) would move the simulated x by {:.2} µm RMS \
             ({:.2} µm at most) against a residual noise of {:.2} µm; excitation {:.2} < {MIN_EXCITATION}",
            test.effect_rms * 1e6,
            dmax * 1e6,
            noise * 1e6,
            test.excitation
        ));
    } else {
        // Stage 2: σ1 free in [0, 2·critical] with σ0 and F_S, from the stage-1
        // optimum. Stage 1's verdicts on σ0 and F_S were made with σ1 = 0, which
        // misfits a record that shows the bristle damping (on force steps it drove
        // F_S to its bound and σ0 50 % off), so they are made again below.
        hi[1] = 2.0 * crit;
        let scale2 = [scale[0], crit, scale[2]];
        let mut th2 = stage1_theta.clone();
        th2[1] = 0.1 * crit;
        let mut free2 = vec![true, true, true];
        let mut reasons2: [Option<String>; 3] = [None, None, None];
        let st2 = run(&th2, &free2, &hi, &scale2)?;
        let st2 = hold_unidentified(st2, &mut free2, &mut reasons2, &hi, &scale2)?;
        fitted[1] = st2.r.theta[1];
        // The fit without σ1 with the same σ0 and F_S free: the two differ by σ1 alone.
        let sse_without = if free2 == [true, true, true] {
            stage1_sse
        } else {
            let mut th = st2.r.theta.clone();
            th[1] = 0.0;
            run(&th, &[free2[0], false, free2[2]], &hi, &scale)?.sse
        };
        let lr = crate::stats::lr_statistic(sse_without, st2.sse, st2.dof, st2.tau);
        test.lr = Some(lr);
        test.p = Some(crate::stats::chi2_1_tail(lr));
        let v = verdict(&st2, 1, &hi);
        if let Some((_, r)) = v {
            reasons[1] = Some(r);
        } else if lr < MIN_LR {
            reasons[1] = Some(format!(
                "freeing it does not improve the fit significantly (likelihood ratio {lr:.2} < {MIN_LR}, p = {:.2e})",
                crate::stats::chi2_1_tail(lr)
            ));
        } else {
            final_stage = st2;
            (reasons[0], reasons[2]) = (reasons2[0].take(), reasons2[2].take());
            for k in [0, 2].into_iter().filter(|&k| free2[k]) {
                fitted[k] = final_stage.r.theta[k];
            }
        }
    }
    let th = final_stage.r.theta.clone();
    // Standard errors: delete-one-block jackknife over JACKKNIFE_BLOCKS contiguous
    // blocks per segment, each refit from the optimum without that block.
    let jk = {
        let jb: Vec<std::ops::Range<usize>> = {
            let mut out = Vec::new();
            let mut off = 0;
            for &n in &lens {
                let k = JACKKNIFE_BLOCKS.min(n / MIN_BLOCK).max(1);
                out.extend((0..k).map(|b| off + b * n / k..off + (b + 1) * n / k));
                off += n;
            }
            out
        };
        let hi_f = if reasons[1].is_none() { hi } else { [hi[0], 0.0, hi[2]] };
        let scale_f = [scale[0], crit, scale[2]];
        let pr = LmProblem { lower: &lo, upper: &hi_f, scale: &scale_f, free: &final_stage.r.free };
        let mut thetas = Vec::new();
        for b in &jb {
            let without = |t: &[f64]| -> Option<Vec<f64>> {
                let mut r = residuals(t)?;
                r[b.clone()].iter_mut().for_each(|v| *v = 0.0);
                Some(r)
            };
            if let Ok(r) = levenberg_marquardt(&without, &th, &pr, 15) {
                thetas.push(r.theta);
            }
        }
        let g = thetas.len() as f64;
        (g >= 2.0).then(|| {
            let mut cov = nalgebra::DMatrix::<f64>::zeros(3, 3);
            for a in 0..3 {
                for c in 0..3 {
                    let (ma, mc) =
                        (thetas.iter().map(|t| t[a]).sum::<f64>() / g, thetas.iter().map(|t| t[c]).sum::<f64>() / g);
                    cov[(a, c)] = (g - 1.0) / g * thetas.iter().map(|t| (t[a] - ma) * (t[c] - mc)).sum::<f64>();
                }
            }
            cov
        })
    };
    // The largest of the three estimates (module doc, "Uncertainties"); the stationary
    // one, the costliest (STATIONARY_LAG lags), for the final stage only.
    let stationary = final_stage.r.stationary_covariance(&blocks(&lens, usize::MAX), STATIONARY_LAG);
    let se_final = |k: usize| {
        let diag = |c: &Option<nalgebra::DMatrix<f64>>| c.as_ref().map(|c| c[(k, k)].max(0.0).sqrt());
        [diag(&jk), se_of(&final_stage, k), diag(&stationary)].into_iter().flatten().reduce(f64::max)
    };
    let kept = [set.sigma0, set.sigma1, set.f_s];
    let param = |k: usize| {
        let identified = reasons[k].is_none();
        Param {
            value: if identified { th[k] } else { kept[k] },
            se: if identified { se_final(k) } else { None },
            identified,
            reason: reasons[k].clone(),
            fitted: fitted[k],
        }
    };
    Ok(DirResult {
        params: DirectionDynamic { sigma0: param(0), sigma1: param(1), f_s: param(2) },
        theta: [th[0], th[1], th[2]],
        chi2_red: final_stage.sse / final_stage.dof,
        tau: final_stage.tau,
        sigma1_test: test,
    })
}

/// The base friction for the dynamic fit: the rig's sets with the steady-state fit's
/// F_S, F_C, v_s, σ2, α where that direction was fitted.
pub fn base_friction(rig: &Friction, fits: [Option<&DirectionFit>; 2]) -> Friction {
    let mut f = *rig;
    for (d, fit) in fits.iter().enumerate() {
        if let Some(p) = fit {
            let s = set_mut(&mut f, d);
            (s.f_s, s.f_c, s.v_s, s.sigma2, s.alpha) = (p.f_s, p.f_c, p.v_s, p.sigma2, p.alpha);
        }
    }
    f
}

impl Param {
    /// `{"value", "se", "identified", "reason", "fitted"}` (`fitted` null when not
    /// fitted), module doc.
    pub fn to_json(&self) -> Value {
        let fitted = if self.fitted.is_finite() { Some(self.fitted) } else { None };
        json!({ "value": self.value, "se": self.se, "identified": self.identified, "reason": self.reason, "fitted": fitted })
    }
}

impl DirectionDynamic {
    /// (name, parameter) in report order.
    pub fn params(&self) -> [(&'static str, &Param); 3] {
        [(NAMES[0], &self.sigma0), (NAMES[1], &self.sigma1), (NAMES[2], &self.f_s)]
    }
}

impl DynamicFit {
    /// The direction's result.
    pub fn direction(&self, d: Direction) -> &DirectionDynamic {
        match d {
            Direction::Positive => &self.positive,
            Direction::Negative => &self.negative,
        }
    }

    /// The `"dynamic"` JSON object (module doc).
    pub fn to_json(&self) -> Value {
        let dir = |d: &DirectionDynamic, t: &Sigma1Test| {
            let mut m = serde_json::Map::new();
            for (name, p) in d.params() {
                m.insert(name.into(), p.to_json());
            }
            m.insert(
                "sigma1_test".into(),
                json!({ "critical": t.critical, "excitation": t.excitation, "effect_rms": t.effect_rms,
                        "effect_max": t.effect_max, "lr": t.lr, "p": t.p }),
            );
            Value::Object(m)
        };
        json!({
            "positive": dir(&self.positive, &self.sigma1_tests[0]),
            "negative": dir(&self.negative, &self.sigma1_tests[1]),
            "x_rmse": self.x_rmse,
            "sigma_x": self.sigma_x,
            "chi2_red": self.chi2_red,
            "inflation": self.inflation,
            "segments": self.segments.iter().chain(self.presliding.iter().flat_map(|p| &p.segments)).map(|s| json!({
                "kind": s.segment.kind.name(), "direction": s.segment.direction.name(),
                "window": s.segment.label,
                "t": [s.segment.t[0], s.segment.t[s.segment.t.len() - 1]],
                "samples": s.segment.t.len(), "x_rmse": s.rmse,
            })).collect::<Vec<_>>(),
            "presliding": self.presliding.as_ref().map(|p| {
                let with = |param: &Param, key: &str, v: Value| {
                    let mut j = param.to_json();
                    j[key] = v;
                    j
                };
                json!({
                    "x_rmse": p.x_rmse,
                    "chi2_red": p.chi2_red,
                    "mass": with(&p.mass, "rig", p.rig_mass.into()),
                    "position_lag": with(&p.position_lag, "documented", p.position_lag_documented.into()),
                })
            }),
        })
    }

    /// The human report's lines.
    pub fn text(&self) -> String {
        let mut s = format!(
            "dynamic LuGre fit ({} breakaway ramps; x RMSE {:.2} µm against σ_x {:.2} µm, χ²_red {:.2}, correlation factor {:.1}):\n",
            self.segments.len(),
            self.x_rmse * 1e6,
            self.sigma_x * 1e6,
            self.chi2_red,
            self.inflation
        );
        if let Some(p) = &self.presliding {
            s += &format!(
                "  presliding sweep ({} sweep(s); x RMSE {:.2} µm with the creep profiled out, χ²_red {:.2}): σ1 from it\n",
                p.segments.len(),
                p.x_rmse * 1e6,
                p.chi2_red
            );
            let l = &p.position_lag;
            s += &match (p.position_lag_documented, &l.reason, l.se) {
                (true, _, _) => format!("  position transducer response time {:.2} ms (rig file)\n", l.value * 1e3),
                (false, None, Some(se)) => format!(
                    "  position transducer response time {:.3} ± {:.3} ms (fitted; the rig file gives none)\n",
                    l.value * 1e3,
                    se * 1e3
                ),
                (false, Some(r), _) => format!(
                    "  position transducer response time: not identifiable ({r}); fit reached {:.3} ms, taken as 0\n",
                    l.fitted * 1e3
                ),
                (false, None, None) => {
                    format!("  position transducer response time {:.3} ms (fitted)\n", l.value * 1e3)
                }
            };
            let m = &p.mass;
            s += &match (&m.reason, m.se) {
                (None, Some(se)) => {
                    format!("  moving mass {:.2} ± {:.2} kg (rig file {:.2} kg)\n", m.value, se, p.rig_mass)
                }
                (Some(r), _) => {
                    format!("  moving mass: not identifiable ({r}); the rig file's {:.2} kg kept\n", p.rig_mass)
                }
                (None, None) => format!("  moving mass {:.2} kg (rig file {:.2} kg)\n", m.value, p.rig_mass),
            };
        }
        for (d, name) in [(&self.positive, "positive"), (&self.negative, "negative")] {
            for (pname, p) in d.params() {
                let unit = match pname {
                    "sigma0" => "N/m",
                    "sigma1" => "N·s/m",
                    _ => "N",
                };
                s += &match (&p.reason, p.se) {
                    (None, Some(se)) => format!("  {name} {pname:6} = {:.4e} ± {:.1e} {unit}\n", p.value, se),
                    (None, None) => format!("  {name} {pname:6} = {:.4e} {unit}\n", p.value),
                    (Some(r), _) if p.fitted.is_finite() => format!(
                        "  {name} {pname:6}: not identifiable ({r}); fit reached {:.3e}, kept {:.4e} {unit}\n",
                        p.fitted, p.value
                    ),
                    (Some(r), _) => {
                        format!("  {name} {pname:6}: not identifiable ({r}); kept {:.4e} {unit}\n", p.value)
                    }
                };
            }
        }
        s
    }
}

/// Where the dynamic plot of `--plot OUT.png` goes: `OUT-dynamic.png`.
pub fn plot_path(path: &std::path::Path) -> std::path::PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "friction".into());
    path.with_file_name(format!("{stem}-dynamic.png"))
}

/// Measured against simulated x over the breakaway ramps (one panel each; time from
/// the ramp's start, x from its rest position, µm), residuals below.
pub fn plot(d: &DynamicFit, path: &std::path::Path) -> crate::error::Result<()> {
    use crate::plot::{fit_grid, Labels, Panel, Series};
    // Measured and simulated x against the segment's time, both from the first
    // simulated point, in µm.
    let series = |s: &SegmentFit, label: &str, note: String| {
        let (g, x0) = (&s.segment, s.x_sim[0]);
        let at = |x: &[f64]| g.t.iter().zip(x).map(|(t, x)| (t - g.t[0], (x - x0) * 1e6)).collect();
        Series {
            label: label.into(),
            note,
            points: at(&g.x),
            curve: at(&s.x_sim),
            residuals: g
                .t
                .iter()
                .zip(g.x.iter().zip(&s.x_sim))
                .map(|(t, (m, x))| (t - g.t[0], (m - x) * 1e6))
                .collect(),
        }
    };
    let mut panels: Vec<Panel> = d
        .segments
        .iter()
        .map(|s| {
            let dd = d.direction(s.segment.direction);
            let note = format!(
                "σ0 = {:.3e} N/m{}, RMSE {:.1} µm",
                dd.sigma0.value,
                if dd.sigma0.identified { "" } else { " (not identified)" },
                s.rmse * 1e6
            );
            Panel {
                title: format!("{} breakaway", s.segment.direction.name()),
                series: vec![series(s, "measured x, simulated", note)],
            }
        })
        .collect();
    let s1 = |p: &Param| match p.se {
        Some(se) if p.identified => format!("{:.0} ± {:.0}", p.value, se),
        _ => "not identified".into(),
    };
    for s in d.presliding.iter().flat_map(|p| &p.segments) {
        let note = format!(
            "σ1 +: {}, −: {} N·s/m; RMSE {:.1} µm",
            s1(&d.positive.sigma1),
            s1(&d.negative.sigma1),
            s.rmse * 1e6
        );
        panels.push(Panel {
            title: "presliding sweep (simulated with the creep added back)".into(),
            series: vec![series(s, "measured x, simulated", note)],
        });
    }
    if panels.is_empty() {
        return Ok(());
    }
    let l = Labels {
        title: "Dynamic LuGre fit: measured x and the simulation driven by the measured F_h",
        x: "time from the segment's start [s]",
        y: "x − x_rest [µm]",
        residual: "residual [µm]",
    };
    fit_grid(path, &l, &panels)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set() -> LuGreSet {
        LuGreSet { sigma0: 5e6, sigma1: 0.1, sigma2: 1700.0, f_s: 800.0, f_c: 500.0, v_s: 0.01, alpha: 2.0 }
    }

    fn ramp_then_step(n: usize, dt: f64) -> Segment {
        // A ramp to 700 N in 0.4 s (pre-sliding), a step to 900 N (breakaway and
        // sliding), then −1200 N (stop, reversal).
        let t: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
        let f_h: Vec<f64> = t
            .iter()
            .map(|&t| {
                if t < 0.4 {
                    1750.0 * t
                } else if t < 0.6 {
                    900.0
                } else {
                    -1200.0
                }
            })
            .collect();
        Segment {
            direction: Direction::Positive,
            label: "test".into(),
            x: vec![0.0; n],
            f_l: vec![0.0; n],
            f_h,
            t,
            substeps: 1,
            kind: SegmentKind::Breakaway,
            drift: [(1.0, 1.0); 2],
        }
    }

    /// Where the data show the bristle damping, the fit finds it. A force held below
    /// the breakaway and stepped by ±150 N every 0.25 s: after each step the bristles
    /// ring at √(σ0/M) ≈ 53 Hz, damped by σ1 + σ2 (ζ = 0.28, 40 % of it σ1). The
    /// record is simulated with eight times the fit's sub-steps, 5 µm of position
    /// noise added; the fit starts from the rig's σ0 = 5e6 and σ1 = 0.1, σ2 held at
    /// the truth (the steady-state map's job).
    #[test]
    fn sigma1_is_identified_within_a_factor_two_where_force_steps_excite_the_bristles() {
        let truth =
            LuGreSet { sigma0: 3e6, sigma1: 2000.0, sigma2: 3000.0, f_s: 740.0, f_c: 230.0, v_s: 0.05, alpha: 2.0 };
        let (n, dt, mass, noise) = (4000, 1e-3, 27.0, 5e-6);
        let t: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
        let f_h: Vec<f64> = t
            .iter()
            .map(|&t| 200.0 + 40.0 * t + if (t / 0.25).floor() as i64 % 2 == 0 { 150.0 } else { -150.0 })
            .collect();
        let mut seg = Segment {
            direction: Direction::Positive,
            label: "steps".into(),
            t,
            f_l: vec![0.0; n],
            f_h,
            x: vec![0.0; n],
            substeps: 8 * substeps(dt, mass, &truth, 0.05),
            kind: SegmentKind::Breakaway,
            drift: [(1.0, 1.0); 2],
        };
        let clean = simulate(&seg, mass, &Friction { positive: truth, negative: truth }).unwrap();
        seg.x = clean.iter().zip(crate::stats::normal_deviates(n, 17)).map(|(x, g)| x + noise * g).collect();
        seg.substeps /= 8;
        let rig = LuGreSet { sigma0: 5e6, sigma1: 0.1, ..truth };
        let fit = fit(vec![seg], mass, &Friction { positive: rig, negative: rig }, None).unwrap();
        let d = &fit.positive;
        assert!(d.sigma0.identified && (d.sigma0.value / 3e6 - 1.0).abs() < 0.2, "σ0 {:?}", d.sigma0);
        assert!(d.sigma1.identified, "σ1 not identified: {:?} ({:?})", d.sigma1.reason, fit.sigma1_tests[0]);
        let ratio = d.sigma1.value / truth.sigma1;
        assert!((0.5..=2.0).contains(&ratio), "σ1 = {:.4e} for a truth of 2000 ({:?})", d.sigma1.value, d.sigma1);
        let se = d.sigma1.se.expect("a standard error");
        assert!((d.sigma1.value - truth.sigma1).abs() < 4.0 * se, "σ1 = {:.4e} ± {se:.2e}", d.sigma1.value);
        assert!(fit.sigma1_tests[0].excitation >= MIN_EXCITATION, "{:?}", fit.sigma1_tests[0]);
    }

    #[test]
    fn the_integration_agrees_with_an_eight_times_finer_step() {
        let fr = Friction { positive: set(), negative: set() };
        let mut s = ramp_then_step(800, 1e-3);
        s.substeps = substeps(1e-3, 27.0, &set(), 0.2);
        assert!(s.substeps >= 2, "{}", s.substeps);
        let coarse = simulate(&s, 27.0, &fr).unwrap();
        s.substeps *= 8;
        let fine = simulate(&s, 27.0, &fr).unwrap();
        let scale = fine.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let err = coarse.iter().zip(&fine).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        eprintln!("largest difference {err:.3e} m of a {scale:.3e} m excursion");
        assert!(scale > 1e-3, "the rod slides in the test ({scale})");
        // Well below the 5 µm position noise over a motion of millimetres.
        assert!(err < 0.5e-6, "coarse and fine differ by {err:.3e} m");
    }

    #[test]
    fn pre_sliding_creep_follows_the_quasi_static_bristle_law() {
        // Quasi-static (v → 0, g = F_S): z = F/σ0 and dz/dx = 1 − σ0·z/F_S, so
        // x = −(F_S/σ0)·ln(1 − F/F_S) (→ F/σ0 for F ≪ F_S).
        let fr = Friction { positive: set(), negative: set() };
        let mut s = ramp_then_step(300, 1e-3);
        s.substeps = 2;
        let x = simulate(&s, 27.0, &fr).unwrap();
        let (f, got) = (s.f_h[299], x[299]);
        let want = -(800.0 / 5e6) * (1.0 - f / 800.0).ln();
        assert!((got - want).abs() < 0.01 * want, "x = {got:.4e}, quasi-static law {want:.4e}");
        // At a tenth of F_S it is the linear spring within 6 %.
        let (f1, x1) = (s.f_h[46], x[46]);
        assert!((x1 - f1 / 5e6).abs() < 0.06 * f1 / 5e6, "x = {x1:.4e}, F/σ0 = {:.4e}", f1 / 5e6);
    }
    #[test]
    fn creep_start_recovers_the_quasi_static_law() {
        // x = x0 − (F_S/σ0)·ln(1 − F/F_S) on a ramp to 0.8·F_S, computed here
        // independently, plus a ±3 µm deterministic ripple; both directions.
        let (s0, fs) = (4e6, 700.0);
        for sgn in [1.0, -1.0] {
            let n = 4000;
            let f_h: Vec<f64> = (0..n).map(|i| sgn * 0.8 * fs * i as f64 / n as f64).collect();
            let x: Vec<f64> = f_h
                .iter()
                .enumerate()
                .map(|(i, f)| {
                    0.02 + sgn * (-(fs / s0) * (1.0 - f.abs() / fs).ln()) + 3e-6 * ((i % 7) as f64 - 3.0) / 3.0
                })
                .collect();
            let dir = if sgn > 0.0 { Direction::Positive } else { Direction::Negative };
            let seg = Segment {
                direction: dir,
                label: "t".into(),
                t: (0..n).map(|i| i as f64 * 1e-3).collect(),
                f_l: vec![0.0; n],
                f_h,
                x,
                substeps: 1,
                kind: SegmentKind::Breakaway,
                drift: [(1.0, 1.0); 2],
            };
            let (g0, gs) = creep_start(&[&seg], sgn).unwrap();
            assert!((g0 - s0).abs() < 0.02 * s0, "σ0 {g0:.4e} against {s0:.4e}");
            assert!((gs - fs).abs() < 0.03 * fs, "F_S {gs:.1} against {fs}");
        }
    }

    #[test]
    fn blocks_tile_the_segments() {
        let b = blocks(&[250, 99, 420], 100);
        assert_eq!(b, vec![0..100, 100..250, 250..349, 349..449, 449..549, 549..649, 649..769]);
    }
}
