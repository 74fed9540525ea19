//! Presliding fit: the LuGre bristle damping σ1 of each direction, the position
//! transducer's response time and the moving mass, from the friction map's presliding
//! sweep (phase `friction-presliding`: the rod at rest, the hydraulic force swept in a
//! sine well below the breakaway, MODEL.md §2).
//!
//! # Why a sweep
//!
//! σ1 damps the bristles' own oscillation: for small motion (|σ0·z| ≪ g) dz/dt ≈ v and
//! the rod is a mass on the bristle spring,
//!
//! ```text
//! M·ẍ + (σ1 + σ2)·ẋ + σ0·x = F_h − F_L,     resonance ω_n = √(σ0/M)
//! ```
//!
//! so σ1 shows in the phase of x against F_h, and near ω_n in the height of the
//! resonance (1/((σ1 + σ2)·ω_n)). The breakaway ramps move the bristles at 10⁻⁵ m/s
//! and do not show it ([`crate::friction_dynamic`], "Excitation of σ1"). On truth C
//! (σ0 = 3e6 N/m, M = 27 kg: ω_n/2π = 53 Hz; σ2 = 3000 N·s/m) σ1 = 2000 N·s/m shifts
//! x by 9° at 30 Hz and lowers the resonance by 40 %.
//!
//! # The measurement chain
//!
//! A phase of a few degrees is what the transducers' response times give too: a 1 ms
//! first-order lag is 11° at 30 Hz. Both are modelled:
//!
//! - **the chamber pressures** are restored from their transmitters' documented
//!   response times τ_p (rig file `[[sensors]] response_time`, a first-order lag):
//!   p = p_m + τ_p·dp_m/dt ([`restore`]), value and slope from a lock-in fit to the
//!   sweep, which also keeps the transmitters' noise out of the simulated rod;
//! - **the position transducer's** first-order lag τ_x is applied to the simulated x
//!   ([`crate::friction_dynamic::simulate_seen`]): held at the documented
//!   `response_time` of `x`, and *fitted* when the rig file does not give one (the
//!   UFSC bench's does not). It is told from σ1 by the band: a lag's phase grows in
//!   proportion to the frequency at every frequency, the bristles' turns through 90°
//!   at ω_n and sets the resonance's height. On truth C (whose x lags by 1 ms,
//!   undocumented), with τ_x held at 0 σ1 came out 21–30 % high, the mass 10–13 %
//!   high and the x misfit 30–50 % larger (both seeds); with a 10–40 Hz sweep, below
//!   the resonance, σ1 was not identifiable at all (variance inflation 220–230: a
//!   combination of τ_x and the mass);
//! - **the moving mass** M is fitted too: it sets the resonance with σ0 (truth B's
//!   rod is 31 kg where the rig file says 27 kg; held at 27 kg, the fit damped the
//!   misplaced resonance with σ1 up to 2300 N·s/m for a truth of 0.1).
//!
//! # Slow creep is profiled out
//!
//! The LuGre relaxation term σ0·|v|·z/g rectifies the oscillation into a creep of
//! up to 0.3 mm over the sweep, fastest near the resonance, whose rate rests on the
//! mean force to a newton and on the asymmetry of g between the directions. The
//! sweep's information is at 10 Hz and above, so a polynomial in time
//! ([`CREEP_DEGREE`]) is profiled out of every segment's residuals (variable
//! projection), where the ramps profile out an offset.
//!
//! # Fit and verdicts
//!
//! θ = [σ1+, σ1−, τ_x, M], σ1 in [0, 2·critical] (critical 2√(σ0·M) at the
//! direction's σ0 from the ramps), τ_x in [0, [`MAX_POSITION_LAG`]], M within a factor
//! of four of the rig file's, by bounded Levenberg–Marquardt
//! ([`crate::fit::levenberg_marquardt`]) through the model's rod and LuGre
//! ([`crate::friction_dynamic::simulate_seen`]), both direction sets switching
//! with the sign of the velocity as in the model. σ0, F_S, F_C, v_s, σ2 and α are
//! held: σ0 at the ramps' fit, the steady parameters at the map's, at the sweep's time
//! when the map found a drift. Per direction, as on the ramps:
//!
//! - the excitation E of σ1 (σ1 = critical against σ1 = 0, in standard errors
//!   squared, [`crate::friction_dynamic::MIN_EXCITATION`]): below it "not excited";
//! - identified only if not at a bound, its relative standard error is below
//!   [`crate::friction_dynamic::MAX_RSE`], it is not a combination of the others
//!   (variance inflation below [`crate::friction_dynamic::MAX_VIF`]) and freeing it
//!   improves the fit significantly (likelihood ratio ≥
//!   [`crate::friction_dynamic::MIN_LR`], the others refitted without it), and it is
//!   at least [`RESOLUTION`] of σ2. A σ1 far below what the sweep resolves (truths A
//!   and B: 0.1 N·s/m) is then "not identifiable", with the bound the sweep sets on
//!   it.
//!
//! The standard errors do not contain the model error: on truth C σ1 came out −3 to
//! +17 % off (seed 1 backward: 6 standard errors), the position lag within 0.2 ms
//! and the mass within 4.2 % on all three truths (`cargo test -p end-to-end --test
//! dynamic_friction -- --nocapture`).
//!
//! Standard errors: the largest of the cluster-robust and the stationary sandwich
//! (as [`crate::friction_dynamic`], "Uncertainties").

use crate::fit::{levenberg_marquardt, LmProblem};
use crate::friction_dynamic::{
    blocks, correlation_time, simulate_seen, unidentified, Param, Segment, SegmentFit, Sigma1Test, MIN_BLOCK,
    MIN_EXCITATION, MIN_LR, STATIONARY_LAG,
};
use model::rig::Friction;
use recording::sweep::Sweep;

/// Half-width of the lock-in window of [`restore`], in periods of the sweep's
/// frequency at the sample (2 and 8 gave σ1 within 35 N·s/m of 4's on truths B and C).
pub const LOCK_IN_PERIODS: f64 = 4.0;

/// A transmitter's signal `p` (samples at `t`) restored from its first-order response
/// time `tau`: p + τ·dp/dt. With the `sweep`, value and slope come from a lock-in
/// fit at every sample: c0 + c1·(t − tᵢ) + w(t)·(A·sin φ(t) + B·cos φ(t)) (w the
/// sweep's taper, [`Sweep::envelope`]) by least squares
/// over ±[`LOCK_IN_PERIODS`] periods of the sweep's local frequency, which keeps
/// the sweep (and slow changes) and leaves out the transmitter's noise and
/// interference at other frequencies. That noise matters: the simulated rod, driven
/// by it, rings at its bristle resonance, which the real rod (driven by the true
/// force) does not, and the fit damps that ringing by raising σ1 — by 370–420 N·s/m
/// on truths B and C with the samples taken as they are. Without a sweep: central
/// differences on the samples.
pub fn restore(t: &[f64], p: &[f64], tau: f64, sweep: Option<&Sweep>) -> Vec<f64> {
    let n = t.len();
    let Some(sw) = sweep else {
        return (0..n)
            .map(|i| {
                let (a, b) = (i.saturating_sub(1), (i + 1).min(n.saturating_sub(1)));
                let dt = t[b] - t[a];
                if dt > 0.0 {
                    p[i] + tau * (p[b] - p[a]) / dt
                } else {
                    p[i]
                }
            })
            .collect();
    };
    let phase: Vec<f64> = t.iter().map(|&ti| sw.phase(ti)).collect();
    let dt = if n > 1 { (t[n - 1] - t[0]) / (n - 1) as f64 } else { 1e-3 };
    (0..n)
        .map(|i| {
            let half = ((LOCK_IN_PERIODS / sw.frequency(t[i]) / dt).ceil() as usize).max(3);
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(n));
            let mut m = nalgebra::Matrix4::<f64>::zeros();
            let mut v = nalgebra::Vector4::<f64>::zeros();
            for j in a..b {
                let w = sw.envelope(t[j]).0;
                let q = nalgebra::Vector4::new(1.0, t[j] - t[i], w * phase[j].sin(), w * phase[j].cos());
                m += q * q.transpose();
                v += q * p[j];
            }
            match m.try_inverse() {
                Some(inv) => {
                    let c = inv * v;
                    let w = 2.0 * std::f64::consts::PI * sw.frequency(t[i]);
                    let (s, co) = phase[i].sin_cos();
                    // The simulation drives the rod with the samples joined by straight
                    // lines, whose fundamental is the sine's times sinc²(π·f·Δt) (2 % at
                    // 80 Hz): the sine part is raised by that much, so the rod feels the
                    // sine measured (the mass came out 3 % low without it).
                    let x = std::f64::consts::PI * sw.frequency(t[i]) * dt;
                    let g = if x > 0.0 { (x.sin() / x).powi(2) } else { 1.0 };
                    let (e, de) = sw.envelope(t[i]);
                    let value = c[0] + e * (c[2] * s + c[3] * co) / g;
                    let slope = c[1] + (de * (c[2] * s + c[3] * co) + e * w * (c[2] * co - c[3] * s)) / g;
                    value + tau * slope
                }
                None => p[i],
            }
        })
        .collect()
}

/// Smallest σ1 the sweep attributes to the bristles, as a fraction of the viscous σ2
/// (held at the steady-state map's) it adds to in the presliding damping σ1 + σ2.
/// The sweep measures that sum; what the model does not contain shows in it as a few
/// per cent of damping: on truth B (σ1 = 0.1 N·s/m, σ2 = 2400 and 1400 N·s/m) the
/// fit found 0–185 N·s/m on seven recordings (up to 13 % of σ2 and 3–4 of its
/// standard errors; 50–80 N·s/m on a noise-free one). A σ1 below a fifth of σ2 is
/// therefore "below the sweep's resolution", whatever its standard error says.
pub const RESOLUTION: f64 = 0.2;

/// Largest position-transducer response time the fit considers [s].
pub const MAX_POSITION_LAG: f64 = 10e-3;

/// What the sweep gives.
#[derive(Debug, Clone)]
pub struct PreslidingFit {
    /// σ1 of the positive and the negative direction.
    pub sigma1: [Param; 2],
    /// The σ1 test of each direction on the sweep.
    pub tests: [Sigma1Test; 2],
    /// The position transducer's response time τ_x [s] (held when documented).
    pub position_lag: Param,
    /// Whether τ_x is the rig file's (held) rather than fitted.
    pub position_lag_documented: bool,
    /// The moving mass M [kg], fitted (the rig file's when not identifiable).
    pub mass: Param,
    /// The rig file's moving mass [kg].
    pub rig_mass: f64,
    /// RMS position residual over the sweeps, creep profiled out [m].
    pub x_rmse: f64,
    /// Reduced χ² of the residuals weighted by σ_x.
    pub chi2_red: f64,
    /// Every sweep with its simulation (creep added back, to compare with x).
    pub segments: Vec<SegmentFit>,
}

/// The friction of a sweep: `base` with the drift factors of the segment's time.
fn at_time(base: &Friction, seg: &Segment) -> Friction {
    let mut f = *base;
    for (s, (kf, ks)) in [&mut f.positive, &mut f.negative].into_iter().zip(seg.drift) {
        s.f_s *= kf;
        s.f_c *= kf;
        s.sigma2 *= ks;
    }
    f
}

/// Degree of the polynomial in time profiled out of a sweep's residuals (module doc).
/// Not higher: the creep's course also tells of the resonance's height, hence of σ1,
/// and with degree 6 or 10 the standard errors of σ1 tripled on truth C and σ1 of
/// 200–590 N·s/m came out on truths A and B (σ1 = 0.1 N·s/m), two of them "identified".
pub const CREEP_DEGREE: usize = 2;

/// Residuals `x − x_sim` with a polynomial of [`CREEP_DEGREE`] in time profiled out
/// (module doc): Legendre polynomials over the segment, by least squares.
fn detrended(t: &[f64], r: &[f64]) -> Vec<f64> {
    let n = r.len();
    let k = CREEP_DEGREE + 1;
    if n <= k {
        return vec![0.0; n];
    }
    let (t0, t1) = (t[0], t[n - 1]);
    let (mid, half) = (0.5 * (t0 + t1), (0.5 * (t1 - t0)).max(1e-12));
    let basis = |ti: f64| -> Vec<f64> {
        let u = (ti - mid) / half;
        let mut p = vec![1.0, u];
        for j in 2..k {
            let jf = j as f64;
            p.push(((2.0 * jf - 1.0) * u * p[j - 1] - (jf - 1.0) * p[j - 2]) / jf);
        }
        p.truncate(k);
        p
    };
    let mut a = nalgebra::DMatrix::<f64>::zeros(k, k);
    let mut b = nalgebra::DVector::<f64>::zeros(k);
    let rows: Vec<Vec<f64>> = t.iter().map(|&ti| basis(ti)).collect();
    for (q, ri) in rows.iter().zip(r) {
        for i in 0..k {
            b[i] += q[i] * ri;
            for j in 0..k {
                a[(i, j)] += q[i] * q[j];
            }
        }
    }
    let c = a.lu().solve(&b).unwrap_or_else(|| nalgebra::DVector::zeros(k));
    rows.iter().zip(r).map(|(q, ri)| ri - q.iter().zip(c.iter()).map(|(x, y)| x * y).sum::<f64>()).collect()
}

/// The simulated, lagged x of a sweep for θ = [σ1+, σ1−, τ_x, M].
fn sweep(seg: &Segment, base: &Friction, th: &[f64]) -> Option<Vec<f64>> {
    let mut fr = at_time(base, seg);
    (fr.positive.sigma1, fr.negative.sigma1) = (th[0], th[1]);
    simulate_seen(seg, th[3], &fr, th[2])
}

/// Fits σ1± and τ_x to the sweeps `segs` (module doc). `base`: the friction with σ0
/// from the ramps and the steady-state parameters; `documented_lag`: the rig file's
/// response time of x; `sigma_x`: the position noise the residuals are weighted by.
pub fn fit(
    segs: &[Segment],
    mass: f64,
    base: &Friction,
    documented_lag: Option<f64>,
    sigma_x: f64,
) -> Result<PreslidingFit, String> {
    if segs.is_empty() {
        return Err("no presliding sweep in the recording".into());
    }
    let crit = [base.positive.sigma0, base.negative.sigma0].map(|s0| 2.0 * (s0 * mass).sqrt());
    let lo = [0.0, 0.0, 0.0, 0.25 * mass];
    let hi = [2.0 * crit[0], 2.0 * crit[1], MAX_POSITION_LAG, 4.0 * mass];
    let scale = [crit[0], crit[1], 1e-3, 0.1 * mass];
    let lens: Vec<usize> = segs.iter().map(|s| s.t.len()).collect();
    let residuals = |th: &[f64]| -> Option<Vec<f64>> {
        let mut out = Vec::with_capacity(lens.iter().sum());
        for s in segs {
            let sim = sweep(s, base, th)?;
            let r: Vec<f64> = s.x.iter().zip(&sim).map(|(m, v)| m - v).collect();
            out.extend(detrended(&s.t, &r).into_iter().map(|v| v / sigma_x));
        }
        Some(out)
    };
    let lag_free = documented_lag.is_none();
    let run = |theta: &[f64], free: &[bool]| {
        levenberg_marquardt(&residuals, theta, &LmProblem { lower: &lo, upper: &hi, scale: &scale, free }, 40)
    };
    let start = [0.1 * crit[0], 0.1 * crit[1], documented_lag.unwrap_or(0.5e-3), mass];
    let free = [true, true, lag_free, true];
    let best = run(&start, &free)?;
    let sse = |r: &crate::fit::LmResult| r.residuals.iter().map(|v| v * v).sum::<f64>();
    let n_total: usize = lens.iter().sum();
    // The polynomial's coefficients of every segment are profiled out.
    let dof = (n_total as f64 - best.free_count() as f64 - (CREEP_DEGREE + 1) as f64 * segs.len() as f64).max(1.0);
    let s_best = sse(&best);
    let tau = correlation_time(&best.residuals, &lens);
    let block = MIN_BLOCK.max((20.0 * tau).ceil() as usize);
    let cov = best.cluster_covariance(&blocks(&lens, block));
    let stationary = best.stationary_covariance(&blocks(&lens, usize::MAX), STATIONARY_LAG);
    let se = |k: usize| {
        let d = |c: &Option<nalgebra::DMatrix<f64>>| c.as_ref().map(|c| c[(k, k)].max(0.0).sqrt());
        [d(&cov), d(&stationary)].into_iter().flatten().reduce(f64::max)
    };
    let s2 = s_best / dof * sigma_x * sigma_x;
    let vif = best.vif();
    let th = best.theta.clone();
    let verdict = |k: usize| unidentified(th[k], (lo[k], hi[k]), scale[k], vif[k], se(k)).map(|(_, why)| why);
    // Parameter k as reported: the fit's when identified, else `held`.
    let param = |k: usize, held: f64, reason: Option<String>| {
        let identified = reason.is_none();
        Param {
            value: if identified { th[k] } else { held },
            se: if identified { se(k) } else { None },
            identified,
            reason,
            fitted: th[k],
        }
    };
    let kept = [base.positive.sigma1, base.negative.sigma1];
    let sigma2 = [base.positive.sigma2, base.negative.sigma2];
    let mut sigma1: Vec<Param> = Vec::new();
    let mut tests: Vec<Sigma1Test> = Vec::new();
    for d in 0..2 {
        // Excitation: σ1 of this direction at critical damping against none, the
        // other parameters at the optimum, the creep profiled out of the difference.
        let at = |s1: f64| -> Option<Vec<Vec<f64>>> {
            let mut t = th.clone();
            t[d] = s1;
            segs.iter().map(|s| sweep(s, base, &t)).collect()
        };
        let (with, without) =
            (at(crit[d]).ok_or("the simulation diverged")?, at(0.0).ok_or("the simulation diverged")?);
        let (mut ssd, mut dmax) = (0.0, 0.0f64);
        for ((a, b), s) in with.iter().zip(&without).zip(segs) {
            let dd: Vec<f64> = a.iter().zip(b).map(|(p, q)| p - q).collect();
            let dd = detrended(&s.t, &dd);
            ssd += dd.iter().map(|v| v * v).sum::<f64>();
            dmax = dmax.max(dd.iter().map(|v| v.abs()).fold(0.0, f64::max));
        }
        let mut test = Sigma1Test {
            critical: crit[d],
            excitation: ssd / (s2 * tau),
            effect_rms: (ssd / n_total as f64).sqrt(),
            effect_max: dmax,
            lr: None,
            p: None,
        };
        let reason = if test.excitation < MIN_EXCITATION {
            Some(format!(
                "not excited by the presliding sweep: σ1 at critical damping ({:.3e} N·s/m) would move x by {:.2} µm RMS \
                 against a residual noise of {:.2} µm; excitation {:.2} < {MIN_EXCITATION}",
                crit[d],
                test.effect_rms * 1e6,
                s2.sqrt() * 1e6,
                test.excitation
            ))
        } else {
            // The fit without σ1 of this direction, the rest refitted.
            let mut t0 = th.clone();
            t0[d] = 0.0;
            let mut f0 = free;
            f0[d] = false;
            let held = run(&t0, &f0)?;
            let lr = crate::stats::lr_statistic(sse(&held), s_best, dof, tau);
            test.lr = Some(lr);
            test.p = Some(crate::stats::chi2_1_tail(lr));
            let upper = th[d] + 2.0 * se(d).unwrap_or(f64::INFINITY);
            let floor = RESOLUTION * sigma2[d];
            match verdict(d) {
                Some(r) => Some(format!("{r}; the sweep puts it below {upper:.3e} N·s/m (2 standard errors)")),
                None if th[d] < floor => Some(format!(
                    "{:.3e} ± {:.1e} N·s/m is below the sweep's resolution, {RESOLUTION} of the viscous σ2 = {:.4e} \
                     the bristles' damping adds to ({floor:.3e} N·s/m)",
                    th[d],
                    se(d).unwrap_or(f64::NAN),
                    sigma2[d]
                )),
                None if lr < MIN_LR => Some(format!(
                    "freeing it does not improve the sweep's fit significantly (likelihood ratio {lr:.2} < {MIN_LR}); \
                     the sweep puts it below {upper:.3e} N·s/m (2 standard errors)"
                )),
                None => None,
            }
        };
        sigma1.push(param(d, kept[d], reason));
        tests.push(test);
    }
    let position_lag = if lag_free {
        param(2, 0.0, verdict(2))
    } else {
        Param { value: th[2], se: None, identified: true, reason: None, fitted: th[2] }
    };
    let mut seg_fits = Vec::new();
    let (mut ss, mut nn) = (0.0, 0usize);
    for s in segs {
        let sim = sweep(s, base, &th).ok_or("the simulation diverged at the fitted parameters")?;
        let r: Vec<f64> = s.x.iter().zip(&sim).map(|(m, v)| m - v).collect();
        let res = detrended(&s.t, &r);
        // The simulation with the profiled creep added back, to lie on the measured x.
        let x_sim: Vec<f64> = s.x.iter().zip(&res).map(|(m, e)| m - e).collect();
        let sq = res.iter().map(|v| v * v).sum::<f64>();
        ss += sq;
        nn += res.len();
        seg_fits.push(SegmentFit { x_sim, rmse: (sq / res.len().max(1) as f64).sqrt(), segment: s.clone() });
    }
    let mass_param = param(3, mass, verdict(3));
    let [p, n]: [Param; 2] = sigma1.try_into().map_err(|_| "two directions")?;
    let [tp, tn]: [Sigma1Test; 2] = tests.try_into().map_err(|_| "two directions")?;
    Ok(PreslidingFit {
        sigma1: [p, n],
        tests: [tp, tn],
        position_lag,
        position_lag_documented: !lag_free,
        mass: mass_param,
        rig_mass: mass,
        x_rmse: (ss / nn.max(1) as f64).sqrt(),
        chi2_red: s_best / dof,
        segments: seg_fits,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::friction::Direction;
    use crate::friction_dynamic::simulate;
    use crate::friction_dynamic::{substeps, SegmentKind};
    use model::components::transmitter::FirstOrderLag;
    use model::rig::LuGreSet;

    /// A 6 s logarithmic sweep 10–120 Hz of 140 N (the archived sweep's shape) on a rod
    /// of `mass` with bristle damping `sigma1`, simulated with eight times the fit's
    /// sub-steps, its x lagged by 1 ms and 5 µm of noise added; fitted with the rig's
    /// mass 27 kg and no documented lag.
    fn fitted(sigma1: f64, mass: f64, seed: u64) -> PreslidingFit {
        let truth = LuGreSet { sigma0: 3e6, sigma1, sigma2: 2800.0, f_s: 730.0, f_c: 410.0, v_s: 0.03, alpha: 2.0 };
        let neg = LuGreSet { sigma2: 1700.0, f_s: 710.0, f_c: 300.0, v_s: 0.06, ..truth };
        let fr = Friction { positive: truth, negative: neg };
        let (n, dt, dur) = (6000, 1e-3, 6.0);
        let t: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
        let k = (120.0f64 / 10.0).ln() / dur;
        let f_h: Vec<f64> = t
            .iter()
            .map(|&t| {
                let w = 0.5 * (1.0 - (std::f64::consts::PI * (t.min(dur - t).clamp(0.0, 0.2) / 0.2)).cos());
                140.0 * w * (2.0 * std::f64::consts::PI * 10.0 * (k * t).exp_m1() / k).sin()
            })
            .collect();
        let fine = 8 * substeps(dt, mass, &truth, 0.05);
        let mut seg = Segment {
            kind: SegmentKind::Presliding,
            direction: Direction::Positive,
            label: "sweep".into(),
            t,
            f_l: vec![0.0; n],
            f_h,
            x: vec![0.0; n],
            substeps: fine,
            drift: [(1.0, 1.0); 2],
        };
        let clean = simulate(&seg, mass, &fr).unwrap();
        let mut lag = FirstOrderLag::new(1e-3);
        seg.x = clean
            .iter()
            .zip(&seg.t)
            .zip(crate::stats::normal_deviates(n, seed))
            .map(|((&x, &t), g)| lag.follow(x, t) + 5e-6 * g)
            .collect();
        seg.substeps = fine / 8;
        let mut held = fr;
        (held.positive.sigma1, held.negative.sigma1) = (0.1, 0.1);
        fit(&[seg], 27.0, &held, None, 5e-6).unwrap()
    }

    #[test]
    fn the_sweep_finds_sigma1_the_position_lag_and_the_mass() {
        let f = fitted(2000.0, 31.0, 5);
        for (d, p) in f.sigma1.iter().enumerate() {
            assert!(p.identified, "direction {d}: {:?}", p.reason);
            assert!((p.value / 2000.0 - 1.0).abs() < 0.1, "σ1 {d}: {} ± {:?}", p.value, p.se);
            assert!((p.value - 2000.0).abs() < 4.0 * p.se.unwrap(), "σ1 {d}: {} ± {:?}", p.value, p.se);
        }
        assert!(f.position_lag.identified && (f.position_lag.value - 1e-3).abs() < 0.1e-3, "{:?}", f.position_lag);
        assert!(f.mass.identified && (f.mass.value / 31.0 - 1.0).abs() < 0.02, "{:?}", f.mass);
        assert!(f.x_rmse < 6e-6, "{}", f.x_rmse);
    }

    #[test]
    fn a_sigma1_below_the_sweeps_resolution_is_not_identified_and_bounded() {
        let f = fitted(0.1, 27.0, 6);
        for p in &f.sigma1 {
            assert!(!p.identified, "σ1 = {} ± {:?} for a truth of 0.1 N·s/m", p.value, p.se);
            let r = p.reason.as_deref().unwrap();
            assert!(r.contains("the sweep puts it below"), "{r}");
        }
        assert!(f.tests.iter().all(|t| t.excitation >= MIN_EXCITATION), "the sweep excites σ1: {:?}", f.tests);
    }

    /// A transmitter's view of the archived sweep (1 ms lag, exact, on a 0.1 ms grid;
    /// 0.05 bar of white noise and 0.03 bar of 50 Hz interference) restored: within
    /// 2 % RMS of the true signal's swing (the noise left is 1.4 %), tapers included,
    /// where the samples themselves are off by more than 10 % (the lag, 37° at 120 Hz,
    /// and the noise).
    #[test]
    fn restore_takes_the_lag_and_the_noise_off_a_swept_pressure() {
        let sw = Sweep { t0: 10.0, duration: 6.0, band: (10.0, 120.0) };
        let truth = |t: f64| 5e5 + 6e4 * sw.envelope(t).0 * sw.phase(t).sin();
        let mut lag = model::components::transmitter::FirstOrderLag::new(1e-3);
        let (mut t, mut p) = (Vec::new(), Vec::new());
        let noise = crate::stats::normal_deviates(6001, 3);
        for k in 0..=60_000 {
            let tk = 10.0 + k as f64 * 1e-4;
            let y = lag.follow(truth(tk), tk);
            if k % 10 == 0 {
                let i = k / 10;
                t.push(tk);
                p.push(y + 5e3 * noise[i] + 3e3 * (2.0 * std::f64::consts::PI * 50.0 * tk).sin());
            }
        }
        let r = restore(&t, &p, 1e-3, Some(&sw));
        // restore raises the sine by 1/sinc²(π·f·Δt) for the simulation's straight
        // lines between samples.
        let want = |tk: f64| {
            let x = std::f64::consts::PI * sw.frequency(tk) * 1e-3;
            5e5 + (truth(tk) - 5e5) / (x.sin() / x).powi(2)
        };
        let rms =
            |v: &[f64]| (t.iter().zip(v).map(|(&tk, v)| (v - want(tk)).powi(2)).sum::<f64>() / t.len() as f64).sqrt();
        let (restored, raw) = (rms(&r), rms(&p));
        assert!(restored < 0.02 * 6e4, "restored within {restored:.0} Pa RMS");
        assert!(raw > 0.1 * 6e4, "the samples themselves are off by {raw:.0} Pa RMS");
    }

    #[test]
    fn the_quadratic_creep_is_profiled_out_and_an_oscillation_is_kept() {
        let t: Vec<f64> = (0..2000).map(|i| i as f64 * 1e-3).collect();
        let creep: Vec<f64> = t.iter().map(|&t| 3e-5 + 2e-5 * t - 4e-6 * t * t).collect();
        assert!(detrended(&t, &creep).iter().all(|v| v.abs() < 1e-15));
        let sine: Vec<f64> = t.iter().map(|&t| 1e-5 * (2.0 * std::f64::consts::PI * 20.0 * t).sin()).collect();
        let both: Vec<f64> = creep.iter().zip(&sine).map(|(a, b)| a + b).collect();
        let kept = detrended(&t, &both);
        let err = kept.iter().zip(&sine).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(err < 5e-7, "a 20 Hz sine of 10 µm kept to {err:e} m (5 %)");
    }
}
