//! Dynamic LuGre fit: the bristle stiffness σ0 and damping σ1 (and the static force
//! F_S, which sets when the rod breaks away) per direction, from the measured
//! position trajectory of the transients of a friction map (MODEL.md §2).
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
//! ([`crate::fit::levenberg_marquardt`]). F_C, v_s, σ2 and α are held at the steady-state
//! fit: the steady windows determine them directly and much better than a few short
//! transients, and they enter the segments only through the few milliseconds of
//! sliding. F_S is re-estimated because the breakaway time on a 50 N/s ramp moves by
//! 20 ms per newton of F_S: a 1 % error of the extrapolated steady-state F_S would
//! otherwise leave large residuals right where the creep is largest, and bias σ0.
//! The dynamic F_S is reported but not written to the rig (the steady-state fit's is).
//!
//! **Uncertainties** from the Jacobian at the optimum: cov = (JᵀJ)⁻¹·χ²_red·τ, with τ
//! the integrated autocorrelation time of the residuals ([`crate::stats::inflation`],
//! averaged over the segments): neighbouring residuals of an output-error fit are
//! correlated, and an uncorrected covariance would be far too optimistic.
//!
//! **Identifiability**: a parameter is *not identifiable* when it sits at a bound,
//! when its Jacobian column is (nearly) a combination of the others (variance
//! inflation factor above [`MAX_VIF`]), or when its relative standard error exceeds
//! [`MAX_RSE`]. Parameters that are not identifiable are then held at the rig's value
//! and the others refitted, so an undetermined σ1 cannot drag σ0.
//!
//! # JSON (`"dynamic"` of `identify friction --json`)
//!
//! ```text
//! "dynamic": {
//!   "positive": { "sigma0": {"value", "se", "identified", "reason"},
//!                 "sigma1": {...}, "F_S": {...} },
//!   "negative": { ... },
//!   "x_rmse": m, "sigma_x": m, "chi2_red": -, "inflation": -,
//!   "segments": [ {"kind": "breakaway", "direction", "t": [t0, t1],
//!                  "samples", "x_rmse"} ]
//! }
//! ```
//!
//! `value`/`se` SI (N/m, N·s/m, N); `reason` is null when identified; `se` is null for a
//! parameter not identified (held: `value` is then the rig's).

use crate::fit::{levenberg_marquardt, LmProblem};
use crate::friction::{Direction, DirectionFit};
use crate::input::{label, Dataset};
use crate::stats::{fit_line, inflation};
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

/// One breakaway ramp of the recording with its measured input and output; the rod
/// starts at rest.
#[derive(Debug, Clone)]
pub struct Segment {
    /// Direction of the phase it belongs to.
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
    /// RMS position residual over all segments [m].
    pub x_rmse: f64,
    /// Position noise used as weight [m].
    pub sigma_x: f64,
    /// Reduced χ² of the weighted residuals.
    pub chi2_red: f64,
    /// Residual correlation factor τ applied to the covariance.
    pub inflation: f64,
    /// Every segment with its simulation.
    pub segments: Vec<SegmentFit>,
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
        }
        out.push(x);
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

/// The breakaway ramps of the recording, as segments.
pub fn segments(ds: &Dataset, base: &Friction, warnings: &mut Vec<String>) -> crate::error::Result<Vec<Segment>> {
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
    let make = |dir: Direction, lab: String, r: std::ops::Range<usize>| -> Option<Segment> {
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
        Some(Segment {
            direction: dir,
            label: lab,
            f_h: centred_average(&centred_average(&fh[r.clone()], RAMP_SMOOTHING), RAMP_SMOOTHING),
            f_l: fl.map_or(vec![0.0; r.len()], |f| f[r.clone()].to_vec()),
            t: tt,
            x: xs,
            substeps: substeps(dt, mass, set, v_max),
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
        match make(dir, label(ph), i0..end) {
            Some(s) => out.push(s),
            None => warnings.push(format!(
                "dynamic fit: breakaway search {} has missing samples or is too short; left out",
                label(ph)
            )),
        }
    }
    Ok(out)
}

fn set_mut(f: &mut Friction, d: usize) -> &mut LuGreSet {
    if d == 0 {
        &mut f.positive
    } else {
        &mut f.negative
    }
}

fn apply(base: &Friction, th: &[f64]) -> Friction {
    let mut f = *base;
    for d in 0..2 {
        let s = set_mut(&mut f, d);
        s.sigma0 = th[3 * d];
        s.sigma1 = th[3 * d + 1];
        s.f_s = th[3 * d + 2];
    }
    f
}

/// Fits σ0, σ1, F_S per direction to the segments. `base` holds the steady-state
/// parameters (and the rig's σ0, σ1 as the values held when not identifiable).
pub fn fit(segs: Vec<Segment>, mass: f64, base: &Friction) -> std::result::Result<DynamicFit, String> {
    if segs.is_empty() {
        return Err("no breakaway search in the recording".into());
    }
    // Position noise from the first differences of the ramps, pooled (as
    // stats::noise_from_differences): the rod is (nearly) at rest there, so the
    // differences are noise alone.
    let sigma_x = {
        let d: Vec<f64> = segs.iter().flat_map(|s| s.x.windows(2).map(|w| w[1] - w[0])).collect();
        (crate::stats::mad_sigma(&d) / std::f64::consts::SQRT_2).max(1e-9)
    };
    let has = [Direction::Positive, Direction::Negative].map(|d| segs.iter().any(|s| s.direction == d));
    // Initial σ0 from the creep of the breakaway ramps: x − x0 against F_h below half
    // the static force is a line of slope 1/σ0.
    let mut th0 = Vec::new();
    let (mut lo, mut hi, mut scale) = (Vec::new(), Vec::new(), Vec::new());
    for (d, set) in [base.positive, base.negative].iter().enumerate() {
        let dir = if d == 0 { Direction::Positive } else { Direction::Negative };
        let mut s0 = set.sigma0;
        if let Some(s) = segs.iter().find(|s| s.direction == dir) {
            let keep: Vec<usize> = (0..s.t.len()).filter(|&i| s.f_h[i].abs() < 0.5 * set.f_s).collect();
            if keep.len() > 50 {
                let f: Vec<f64> = keep.iter().map(|&i| s.f_h[i]).collect();
                let xx: Vec<f64> = keep.iter().map(|&i| s.x[i]).collect();
                let l = fit_line(&f, &xx, true);
                if l.slope.is_finite() && l.slope * f[f.len() - 1].signum() > 0.0 {
                    s0 = (1.0 / l.slope.abs()).clamp(1e5, 1e9);
                }
            }
        }
        let crit = 2.0 * (s0 * mass).sqrt();
        th0.extend([s0, (0.1 * crit).max(set.sigma1), set.f_s]);
        lo.extend([1e4, 0.0, 0.7 * set.f_s]);
        hi.extend([1e10, 5.0 * crit, 1.3 * set.f_s]);
        scale.extend([s0, crit, set.f_s]);
    }
    let mut free = vec![true; 6];
    for d in 0..2 {
        if !has[d] {
            for k in 0..3 {
                free[3 * d + k] = false;
            }
            th0[3 * d] = [base.positive, base.negative][d].sigma0;
            th0[3 * d + 1] = [base.positive, base.negative][d].sigma1;
        }
    }
    let n_total: usize = segs.iter().map(|s| s.t.len()).sum();
    let residuals = |th: &[f64]| -> Option<Vec<f64>> {
        let fr = apply(base, th);
        let mut r = Vec::with_capacity(n_total);
        for s in &segs {
            let sim = simulate(s, mass, &fr)?;
            r.extend(residuals_of(s, &sim).into_iter().map(|v| v / sigma_x));
        }
        Some(r)
    };
    let mut reasons: Vec<Option<String>> = vec![None; 6];
    for d in 0..2 {
        if !has[d] {
            for k in 0..3 {
                reasons[3 * d + k] = Some("no breakaway search in this direction".into());
            }
        }
    }
    let mut theta = th0.clone();
    let mut result = None;
    let mut first: Option<Vec<f64>> = None;
    for _round in 0..7 {
        let pr = LmProblem { lower: &lo, upper: &hi, scale: &scale, free: &free };
        let r = levenberg_marquardt(&residuals, &theta, &pr, 40)?;
        theta = r.theta.clone();
        first.get_or_insert_with(|| theta.clone());
        // Verdicts.
        let mut changed = false;
        let nseg = segs.len();
        let dof = (r.residuals.len() as f64 - r.free_count() as f64 - nseg as f64).max(1.0);
        let chi2_red = r.residuals.iter().map(|v| v * v).sum::<f64>() / dof;
        let mut tau_sum = 0.0;
        let mut off = 0;
        for s in &segs {
            let k = s.t.len();
            tau_sum += inflation(&r.residuals[off..off + k]) * k as f64;
            off += k;
        }
        let tau = tau_sum / off.max(1) as f64;
        let cov = r.covariance().map(|c| c * (chi2_red * tau));
        let vif = r.vif();
        let mut worst: Option<(f64, usize, String)> = None;
        for k in 0..6 {
            if !free[k] {
                continue;
            }
            let at_bound = theta[k] <= lo[k] + 1e-6 * scale[k] || theta[k] >= hi[k] - 1e-6 * scale[k];
            let se = cov.as_ref().map(|c| c[(k, k)].max(0.0).sqrt());
            let reason = if at_bound {
                Some(format!("at its bound ({:.3e}) of the search range [{:.3e}, {:.3e}]", theta[k], lo[k], hi[k]))
            } else if vif[k] > MAX_VIF {
                Some(format!(
                    "its effect on x is nearly a combination of the other parameters' (variance inflation {:.0} > {MAX_VIF})",
                    vif[k]
                ))
            } else if let Some(se) = se.filter(|se| *se > MAX_RSE * theta[k].abs() || !se.is_finite()) {
                Some(format!(
                    "relative standard error {:.0} % (> {:.0} %): the transients barely depend on it",
                    100.0 * se / theta[k].abs(),
                    100.0 * MAX_RSE
                ))
            } else if se.is_none() {
                Some("singular Fisher information (no effect on x)".into())
            } else {
                None
            };
            if let Some(reason) = reason {
                // Badness: a parameter at a bound first, then the largest relative
                // standard error (of two parameters that explain the same, the one
                // the data determine worse is the one to hold).
                let rse = se.map_or(f64::INFINITY, |se| se / theta[k].abs().max(1e-300));
                let bad = if at_bound { f64::INFINITY } else { rse };
                if worst.as_ref().is_none_or(|(b, _, _)| bad > *b) {
                    worst = Some((bad, k, reason));
                }
            }
        }
        if let Some((_, k, reason)) = worst {
            reasons[k] = Some(reason);
            free[k] = false;
            changed = true;
        }
        result = Some((r, cov, chi2_red, tau));
        if !changed {
            break;
        }
        // Hold what is not identifiable at the rig's value and refit the rest.
        for k in 0..6 {
            if !free[k] && reasons[k].is_some() {
                let set = [base.positive, base.negative][k / 3];
                theta[k] = [set.sigma0, set.sigma1, set.f_s][k % 3];
            }
        }
        if !free.iter().any(|&f| f) {
            break;
        }
    }
    let (_, cov, chi2_red, tau) = result.ok_or("no fit")?;
    // When the last round held parameters, simulate with the held values.
    let fr = apply(base, &theta);
    let mut seg_fits = Vec::new();
    let (mut ss, mut nn) = (0.0, 0usize);
    for s in segs {
        let sim = simulate(&s, mass, &fr).ok_or("the simulation diverged at the fitted parameters")?;
        let res = residuals_of(&s, &sim);
        let off = s.x.iter().zip(&sim).map(|(m, v)| m - v).sum::<f64>() / sim.len() as f64;
        let rms = (res.iter().map(|v| v * v).sum::<f64>() / res.len() as f64).sqrt();
        ss += res.iter().map(|v| v * v).sum::<f64>();
        nn += res.len();
        seg_fits.push(SegmentFit { x_sim: sim.iter().map(|v| v + off).collect(), rmse: rms, segment: s });
    }
    let param = |k: usize| {
        let identified = reasons[k].is_none();
        Param {
            value: theta[k],
            se: if identified { cov.as_ref().map(|c| c[(k, k)].max(0.0).sqrt()) } else { None },
            identified,
            reason: reasons[k].clone(),
            fitted: first.as_ref().map_or(theta[k], |f| f[k]),
        }
    };
    let dd = |d: usize| DirectionDynamic { sigma0: param(3 * d), sigma1: param(3 * d + 1), f_s: param(3 * d + 2) };
    Ok(DynamicFit {
        positive: dd(0),
        negative: dd(1),
        x_rmse: (ss / nn.max(1) as f64).sqrt(),
        sigma_x,
        chi2_red,
        inflation: tau,
        segments: seg_fits,
        friction: fr,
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
        let dir = |d: &DirectionDynamic| {
            let mut m = serde_json::Map::new();
            for (name, p) in d.params() {
                m.insert(
                    name.into(),
                    json!({ "value": p.value, "se": p.se, "identified": p.identified, "reason": p.reason, "fitted": p.fitted }),
                );
            }
            Value::Object(m)
        };
        json!({
            "positive": dir(&self.positive),
            "negative": dir(&self.negative),
            "x_rmse": self.x_rmse,
            "sigma_x": self.sigma_x,
            "chi2_red": self.chi2_red,
            "inflation": self.inflation,
            "segments": self.segments.iter().map(|s| json!({
                "kind": "breakaway", "direction": s.segment.direction.name(),
                "window": s.segment.label,
                "t": [s.segment.t[0], s.segment.t[s.segment.t.len() - 1]],
                "samples": s.segment.t.len(), "x_rmse": s.rmse,
            })).collect::<Vec<_>>(),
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
                    (Some(r), _) => format!(
                        "  {name} {pname:6}: not identifiable ({r}); fit reached {:.3e}, kept {:.4e} {unit}\n",
                        p.fitted, p.value
                    ),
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
    let panels: Vec<Panel> = d
        .segments
        .iter()
        .map(|s| {
            let g = &s.segment;
            let x0 = s.x_sim[0];
            let dd = d.direction(g.direction);
            Panel {
                title: format!("{} breakaway", g.direction.name()),
                series: vec![Series {
                    label: "measured x, simulated".into(),
                    note: format!(
                        "σ0 = {:.3e} N/m{}, RMSE {:.1} µm",
                        dd.sigma0.value,
                        if dd.sigma0.identified { "" } else { " (not identified)" },
                        s.rmse * 1e6
                    ),
                    points: g.t.iter().zip(&g.x).map(|(t, x)| (t - g.t[0], (x - x0) * 1e6)).collect(),
                    curve: g.t.iter().zip(&s.x_sim).map(|(t, x)| (t - g.t[0], (x - x0) * 1e6)).collect(),
                    residuals: g
                        .t
                        .iter()
                        .zip(g.x.iter().zip(&s.x_sim))
                        .map(|(t, (m, x))| (t - g.t[0], (m - x) * 1e6))
                        .collect(),
                }],
            }
        })
        .collect();
    if panels.is_empty() {
        return Ok(());
    }
    let l = Labels {
        title: "Breakaway ramps: measured x and the LuGre simulation driven by the measured F_h",
        x: "time from the ramp's start [s]",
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
        }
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
}
