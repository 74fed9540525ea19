//! Robust statistics shared by the experiments: state levels (median), noise
//! (MAD), straight-line fits whose standard errors account for correlated noise, and
//! the detection of the steady part of a measurement window.
//!
//! Windows start when the set point changes, so their first part holds the
//! transient; they may also end in one (a rod reaching a stop, a flow set point
//! changing before `phase_end`). Nothing here assumes a window length or settle
//! time: the steady part is found from the data.

/// Median (NaN-free input; 0 for an empty slice).
pub fn median(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Standard deviation estimated from the median absolute deviation (1.4826·MAD):
/// the scale of the bulk of the data, blind to a few outliers.
pub fn mad_sigma(x: &[f64]) -> f64 {
    let m = median(x);
    let d: Vec<f64> = x.iter().map(|v| (v - m).abs()).collect();
    1.4826 * median(&d)
}

/// Mean and population standard deviation.
pub fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len().max(1) as f64;
    let m = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, var.sqrt())
}

/// `n` standard normal deviates, reproducible from `seed` (xorshift64 and Box–Muller):
/// noise for the tests' synthetic records.
#[cfg(test)]
pub(crate) fn normal_deviates(n: usize, seed: u64) -> Vec<f64> {
    let mut state = seed.max(1);
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n).map(|_| (-2.0 * (1.0 - uniform()).ln()).sqrt() * (std::f64::consts::TAU * uniform()).cos()).collect()
}

/// Variance inflation of a mean of correlated samples: the integrated
/// autocorrelation time 1 + 2·Σρ_k, summed while ρ_k stays above 0.05 (at most
/// n/4 lags). Sensor response times (a turbine flow meter's 50 ms) and ripple make
/// neighbouring samples correlated, and an uncorrected σ/√n would then understate
/// the standard error of a window mean or slope many times over.
pub fn inflation(r: &[f64]) -> f64 {
    let n = r.len();
    if n < 8 {
        return 1.0;
    }
    let m = r.iter().sum::<f64>() / n as f64;
    let d: Vec<f64> = r.iter().map(|v| v - m).collect();
    let c0: f64 = d.iter().map(|v| v * v).sum();
    if c0 <= 0.0 {
        return 1.0;
    }
    let mut tau = 1.0;
    for k in 1..n / 4 {
        let ck: f64 = d[..n - k].iter().zip(&d[k..]).map(|(a, b)| a * b).sum::<f64>() / c0;
        if ck < 0.05 {
            break;
        }
        tau += 2.0 * ck;
    }
    tau.min(n as f64 / 4.0)
}

/// A level or a straight line fitted to a steady window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    /// Value at the window's mean time `t0`.
    pub level: f64,
    /// Slope [unit/s] (0 for a level fit).
    pub slope: f64,
    /// Standard error of `level` (correlation-corrected).
    pub se_level: f64,
    /// Standard error of `slope` (correlation-corrected).
    pub se_slope: f64,
    /// Mean time of the samples.
    pub t0: f64,
    /// Residual standard deviation.
    pub sigma: f64,
    /// Samples used.
    pub n: usize,
}

/// Least-squares level (`linear = false`) or line (`linear = true`) of `y(t)`.
pub fn fit_line(t: &[f64], y: &[f64], linear: bool) -> LineFit {
    let n = t.len();
    let nf = n.max(1) as f64;
    let t0 = t.iter().sum::<f64>() / nf;
    let ym = y.iter().sum::<f64>() / nf;
    let stt: f64 = t.iter().map(|v| (v - t0).powi(2)).sum();
    let slope = if linear && stt > 0.0 {
        t.iter().zip(y).map(|(ti, yi)| (ti - t0) * (yi - ym)).sum::<f64>() / stt
    } else {
        0.0
    };
    let r: Vec<f64> = t.iter().zip(y).map(|(ti, yi)| yi - ym - slope * (ti - t0)).collect();
    let p = if linear { 2.0 } else { 1.0 };
    let s2 = r.iter().map(|v| v * v).sum::<f64>() / (nf - p).max(1.0);
    let k = inflation(&r);
    LineFit {
        level: ym,
        slope,
        se_level: (s2 * k / nf).sqrt(),
        se_slope: if linear && stt > 0.0 { (s2 * k / stt).sqrt() } else { 0.0 },
        t0,
        sigma: s2.sqrt(),
        n,
    }
}

/// Noise scale of a signal from its first differences (robust to slow trends and
/// to the transient): 1.4826·MAD(Δy)/√2.
pub fn noise_from_differences(y: &[f64]) -> f64 {
    let d: Vec<f64> = y.windows(2).map(|w| w[1] - w[0]).collect();
    mad_sigma(&d) / std::f64::consts::SQRT_2
}

/// How each signal behaves in the steady part of a window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Steady {
    /// Constant level (pressures, flows, forces).
    Level,
    /// Constant slope (a position moving at a steady velocity).
    Line,
}

/// The steady part `[start, end)` of a window, found jointly for several signals.
///
/// Per signal: fit its steady model on a reference part (the second half, then
/// the middle of what is left), smooth the residuals of the whole window with a
/// centred (zero-phase) moving average, and keep the contiguous stretch around the
/// reference where they stay within four standard errors of the smoothed noise plus
/// `rel_tol`·|level|. The result is the intersection over the signals.
pub fn steady_range(t: &[f64], signals: &[(&[f64], Steady)], rel_tol: f64) -> std::ops::Range<usize> {
    let n = t.len();
    if n < 8 {
        return 0..n;
    }
    let (mut start, mut end) = (0usize, n);
    for pass in 0..2 {
        let (mut s_new, mut e_new) = (start, end);
        let len = end - start;
        let (r0, r1) = if pass == 0 { (start + len / 2, end) } else { (start + len / 4, end - len / 4) };
        if r1 <= r0 + 2 {
            break;
        }
        for (y, kind) in signals {
            let f = fit_line(&t[r0..r1], &y[r0..r1], *kind == Steady::Line);
            let r: Vec<f64> = (0..n).map(|i| y[i] - f.level - f.slope * (t[i] - f.t0)).collect();
            let sigma = mad_sigma(&r[r0..r1]).max(noise_from_differences(&y[r0..r1]));
            let m = (len / 50).clamp(3, 25) | 1;
            let h = m / 2;
            // Centred moving average (prefix sums): zero phase, so no shift of where
            // the transient ends.
            let mut cs = vec![0.0; n + 1];
            for i in 0..n {
                cs[i + 1] = cs[i] + r[i];
            }
            let smooth = |i: usize| {
                let a = i.saturating_sub(h);
                let b = (i + h + 1).min(n);
                (cs[b] - cs[a]) / (b - a) as f64
            };
            // The smoothed residual's own spread on the reference part: σ/√m for white
            // noise, but slow fluctuations (a steady velocity that wanders by a few µm,
            // interference below the averaging frequency) pass a short moving average
            // unattenuated and must not read as a transient.
            let smoothed: Vec<f64> = (r0..r1).map(smooth).collect();
            let spread = (sigma / (m as f64).sqrt()).max(mad_sigma(&smoothed));
            let thr = 4.0 * spread + rel_tol * f.level.abs() + 1e-12 * (1.0 + f.level.abs());
            let mid = (r0 + r1) / 2;
            let mut s = mid;
            while s > start && smooth(s - 1).abs() <= thr {
                s -= 1;
            }
            let mut e = mid;
            while e < end && smooth(e).abs() <= thr {
                e += 1;
            }
            // The moving average spreads a violation over h samples: step past it.
            // Then keep a margin of half the transient's length: the noise decides
            // where the smoothed residual first dips below the threshold, and a cut
            // that wanders with the noise would add its tail's bias as scatter.
            let s = if s > start { (s + h + (s + h - start) / 2).min(mid) } else { s };
            let e = if e < end { e.saturating_sub(h).max(mid + 1) } else { e };
            s_new = s_new.max(s);
            e_new = e_new.min(e);
        }
        start = s_new;
        end = e_new.max(start + 1);
    }
    start..end
}

/// The steady part of a window ([`steady_range`]) if it is long enough to measure on
/// — [`crate::input::MIN_SAMPLES`] samples and a tenth of the window — else its length.
pub fn steady_part(t: &[f64], signals: &[(&[f64], Steady)]) -> std::result::Result<std::ops::Range<usize>, usize> {
    let r = steady_range(t, signals, 0.0);
    if r.len() < crate::input::MIN_SAMPLES.max(t.len() / 10) {
        Err(r.len())
    } else {
        Ok(r)
    }
}

/// The steady part of a window that may be steady only in a part of it — its
/// second half after a slow start, or a middle part when the window also ends in a
/// transient (a set point changing before the window's end, as other acquisition
/// programs do). [`steady_range`] takes the second half as its reference, so a
/// transient at the end spoils the reference and the steady middle is lost. Here the
/// window is also searched with its end cut back (to 85, 70, 55 and 40 % of its
/// length), and the longest steady part any of the searches finds wins; a window
/// that is steady to its end gives the same range as [`steady_part`].
pub fn steady_part_anywhere(
    t: &[f64],
    signals: &[(&[f64], Steady)],
) -> std::result::Result<std::ops::Range<usize>, usize> {
    let n = t.len();
    let min = crate::input::MIN_SAMPLES.max(n / 10);
    let mut best = steady_range(t, signals, 0.0);
    if best.len() >= n / 2 && best.end + n / 20 >= n {
        return Ok(best);
    }
    for frac in [0.85, 0.7, 0.55, 0.4] {
        let end = (n as f64 * frac) as usize;
        if end < 2 * crate::input::MIN_SAMPLES {
            continue;
        }
        let cut: Vec<(&[f64], Steady)> = signals.iter().map(|(y, k)| (&y[..end], *k)).collect();
        let r = steady_range(&t[..end], &cut, 0.0);
        if r.len() > best.len() {
            best = r;
        }
    }
    if best.len() < min {
        Err(best.len())
    } else {
        Ok(best)
    }
}

/// Huber weight of a standardised residual: 1 inside ±c, c/|u| outside, so an
/// outlying window pulls the fit linearly rather than quadratically.
pub fn huber(u: f64, c: f64) -> f64 {
    let a = u.abs();
    if a <= c {
        1.0
    } else {
        c / a
    }
}

/// A weighted linear least-squares solution.
#[derive(Debug, Clone)]
pub struct Wls {
    /// Coefficients β.
    pub beta: Vec<f64>,
    /// (XᵀWX)⁻¹: the covariance of β for absolute weights (1/σ²). The callers use
    /// it as is — the per-window errors are measured — and warn when `chi2_red`
    /// says the windows scatter more than those errors (then it covers the noise
    /// only, not the model error).
    pub cov: nalgebra::DMatrix<f64>,
    /// Residuals y − Xβ.
    pub residuals: Vec<f64>,
    /// Reduced χ² of the weighted residuals.
    pub chi2_red: f64,
}

/// Weighted linear least squares `y ≈ X·β` (rows of `x`), weights `w` (1/σ²).
/// `None` when the design is singular or there are no degrees of freedom.
pub fn wls(x: &[Vec<f64>], y: &[f64], w: &[f64]) -> Option<Wls> {
    use nalgebra::{DMatrix, DVector};
    let n = y.len();
    let p = x.first()?.len();
    if n <= p {
        return None;
    }
    let a = DMatrix::from_fn(n, p, |i, j| x[i][j] * w[i].sqrt());
    let b = DVector::from_fn(n, |i, _| y[i] * w[i].sqrt());
    let inv = (a.transpose() * &a).try_inverse()?;
    let beta = &inv * (a.transpose() * &b);
    let residuals: Vec<f64> = (0..n).map(|i| y[i] - (0..p).map(|j| x[i][j] * beta[j]).sum::<f64>()).collect();
    let chi2: f64 = (0..n).map(|i| w[i] * residuals[i] * residuals[i]).sum();
    Some(Wls { beta: beta.iter().copied().collect(), cov: inv, residuals, chi2_red: chi2 / (n - p) as f64 })
}

/// Upper tail P(X > q) of the χ² distribution with one degree of freedom: erfc(√(q/2)).
/// erfc by Abramowitz & Stegun 7.1.26 (absolute error below 1.5·10⁻⁷).
pub fn chi2_1_tail(q: f64) -> f64 {
    if q <= 0.0 {
        return 1.0;
    }
    let x = (0.5 * q).sqrt();
    let t = 1.0 / (1.0 + 0.3275911 * x);
    let poly = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))));
    (poly * (-x * x).exp()).clamp(0.0, 1.0)
}

/// Likelihood-ratio statistic of freeing one parameter in a least-squares fit with
/// correlated residuals: (S₀ − S₁)/(s²·τ), with S₀ the residual sum of squares with the
/// parameter held, S₁ with it free, s² = S₁/dof the residual variance and τ the
/// residuals' integrated autocorrelation time ([`inflation`]). For white Gaussian
/// residuals (τ = 1) it is the F statistic of one extra parameter, χ²₁ for large dof
/// when the parameter has no effect; τ > 1 counts the residuals as N/τ independent
/// ones, as the standard errors do.
pub fn lr_statistic(s_held: f64, s_free: f64, dof: f64, tau: f64) -> f64 {
    let s2 = s_free / dof.max(1.0);
    if s2 <= 0.0 {
        return f64::INFINITY;
    }
    ((s_held - s_free) / (s2 * tau.max(1.0))).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi2_1_tail_matches_the_tabulated_quantiles() {
        // Tabulated χ²₁ quantiles (e.g. NIST/SEMATECH handbook, table 1.3.6.7.4).
        for (q, p) in [(0.0158, 0.90), (2.706, 0.10), (3.841, 0.05), (6.635, 0.01), (10.828, 0.001)] {
            let got = chi2_1_tail(q);
            assert!((got - p).abs() < 2e-3 * p.max(0.01) + 1e-4, "P(χ²₁ > {q}) = {got}, table {p}");
        }
        assert_eq!(chi2_1_tail(-1.0), 1.0);
    }

    #[test]
    fn lr_statistic_of_white_residuals_is_the_f_statistic() {
        // A mean of n points against a fixed value μ0: S0 − S1 = n·(ȳ − μ0)², s² = S1/(n−1).
        let y: Vec<f64> = (0..20).map(|i| ((i * 13) % 7) as f64 * 0.1).collect();
        let n = y.len() as f64;
        let m = y.iter().sum::<f64>() / n;
        let mu0 = 0.1;
        let s1: f64 = y.iter().map(|v| (v - m).powi(2)).sum();
        let s0: f64 = y.iter().map(|v| (v - mu0).powi(2)).sum();
        let t = (m - mu0) / (s1 / (n - 1.0) / n).sqrt(); // Student's t
        let lr = lr_statistic(s0, s1, n - 1.0, 1.0);
        assert!((lr - t * t).abs() < 1e-9 * t * t, "{lr} against t² = {}", t * t);
        // Correlated residuals count τ times less.
        assert!((lr_statistic(s0, s1, n - 1.0, 4.0) - lr / 4.0).abs() < 1e-12);
    }

    #[test]
    fn steady_range_excludes_an_exponential_transient_at_the_start() {
        let t: Vec<f64> = (0..1000).map(|i| i as f64 * 1e-3).collect();
        let noise = |i: usize| ((i * 7919 % 1000) as f64 / 1000.0 - 0.5) * 0.02;
        let y: Vec<f64> = t.iter().enumerate().map(|(i, &t)| 10.0 - 5.0 * (-t / 0.03).exp() + noise(i)).collect();
        let r = steady_range(&t, &[(&y, Steady::Level)], 0.0);
        // 5·exp(−t/0.03) falls below the ≈0.01 threshold after ≈ 0.19 s.
        assert!(r.start > 120 && r.start < 320, "{r:?}");
        assert!(r.end > 950, "{r:?}");
        let f = fit_line(&t[r.clone()], &y[r], false);
        assert!((f.level - 10.0).abs() < 3.0 * f.se_level + 1e-3, "{f:?}");
    }

    #[test]
    fn a_slow_fluctuation_is_not_mistaken_for_a_transient() {
        // A level with white noise and a slow 5 Hz fluctuation (a velocity that wanders
        // a little, flow pulsation) many times the white noise's σ/√m: the whole
        // window after the transient is steady.
        let t: Vec<f64> = (0..2000).map(|i| i as f64 * 1e-3).collect();
        let noise = |i: usize| ((i * 7919 % 1000) as f64 / 1000.0 - 0.5) * 0.02;
        let y: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(i, &t)| {
                10.0 - 5.0 * (-t / 0.03).exp() + 0.05 * (2.0 * std::f64::consts::PI * 5.0 * t + 0.3).sin() + noise(i)
            })
            .collect();
        let r = steady_range(&t, &[(&y, Steady::Level)], 0.0);
        assert!(r.start > 120 && r.start < 400, "{r:?}");
        assert!(r.end > 1900, "{r:?}");
    }

    #[test]
    fn line_fit_recovers_slope_and_an_honest_error() {
        let t: Vec<f64> = (0..500).map(|i| i as f64 * 1e-3).collect();
        let y: Vec<f64> =
            t.iter().enumerate().map(|(i, &t)| 0.1 + 0.05 * t + if i % 2 == 0 { 1e-5 } else { -1e-5 }).collect();
        let f = fit_line(&t, &y, true);
        assert!((f.slope - 0.05).abs() < 1e-4, "{f:?}");
        assert!(f.se_slope > 0.0 && f.se_slope < 1e-3);
    }

    #[test]
    fn huber_and_median_behave() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(huber(1.0, 2.0), 1.0);
        assert_eq!(huber(-4.0, 2.0), 0.5);
    }
}
