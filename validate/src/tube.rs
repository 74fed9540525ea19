//! The tube check: the fraction of model samples outside a band around the bench
//! signal, the band widened in time so that a small timing offset (valve delays,
//! loop jitter) is not scored as a large amplitude error.
//!
//! At tick `k` the band is `[min − width, max + width]` of the bench signal over the
//! ticks `k − w ..= k + w` (`w` = time widening / period). A step that the model
//! makes 20 ms late is inside a tube widened by ≥ 20 ms, however large the step;
//! RMSE would punish it in proportion to the step size. Sliding minimum and maximum
//! use monotonic deques (O(n)); NaN bench samples (sensor faults) are left out of
//! the windows, and ticks whose whole window is NaN, or whose model value is NaN,
//! are not counted.

use std::collections::VecDeque;

/// Tube settings of one signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tube {
    /// Half-width of the band around the bench signal [signal unit, SI].
    pub width: f64,
    /// Widening in time, each side [s].
    pub time: f64,
}

/// Result of a tube check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TubeResult {
    /// Ticks compared.
    pub compared: usize,
    /// Ticks where the model was outside the tube.
    pub outside: usize,
}

impl TubeResult {
    /// Fraction of compared ticks outside the tube (0 when nothing was compared).
    pub fn fraction(&self) -> f64 {
        if self.compared == 0 {
            0.0
        } else {
            self.outside as f64 / self.compared as f64
        }
    }
}

/// The sliding minimum (`sign = 1`) or maximum (`sign = −1`) of `v` over windows of
/// `w` ticks on each side, NaN where the window holds no finite value.
fn sliding_extreme(v: &[f64], w: usize, sign: f64) -> Vec<f64> {
    let n = v.len();
    let mut out = vec![f64::NAN; n];
    let mut dq: VecDeque<usize> = VecDeque::with_capacity(2 * w + 2);
    let mut next = 0; // next index to push
    for (k, o) in out.iter_mut().enumerate() {
        let hi = (k + w).min(n.saturating_sub(1));
        while next <= hi {
            let x = v[next];
            if x.is_finite() {
                while let Some(&b) = dq.back() {
                    if sign * v[b] >= sign * x {
                        dq.pop_back();
                    } else {
                        break;
                    }
                }
                dq.push_back(next);
            }
            next += 1;
        }
        let lo = k.saturating_sub(w);
        while dq.front().is_some_and(|&f| f < lo) {
            dq.pop_front();
        }
        if let Some(&f) = dq.front() {
            *o = v[f];
        }
    }
    out
}

/// Tube check of `model` against `bench` (same tick grid, period `dt`).
pub fn check(bench: &[f64], model: &[f64], dt: f64, tube: Tube) -> TubeResult {
    let n = bench.len().min(model.len());
    let w = if dt > 0.0 { (tube.time / dt).round().max(0.0) as usize } else { 0 };
    let lo = sliding_extreme(&bench[..n], w, 1.0);
    let hi = sliding_extreme(&bench[..n], w, -1.0);
    let mut r = TubeResult { compared: 0, outside: 0 };
    for k in 0..n {
        let m = model[k];
        if !m.is_finite() || !lo[k].is_finite() {
            continue;
        }
        r.compared += 1;
        if m < lo[k] - tube.width || m > hi[k] + tube.width {
            r.outside += 1;
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(n: usize, at: usize, h: f64) -> Vec<f64> {
        (0..n).map(|k| if k >= at { h } else { 0.0 }).collect()
    }

    #[test]
    fn identical_signals_are_inside() {
        let b: Vec<f64> = (0..500).map(|k| (k as f64 * 0.01).sin()).collect();
        let r = check(&b, &b, 1e-3, Tube { width: 0.0, time: 0.0 });
        assert_eq!(r, TubeResult { compared: 500, outside: 0 });
    }

    #[test]
    fn delayed_step_is_inside_only_when_the_tube_is_wide_enough_in_time() {
        // Bench steps at tick 100, model 20 ticks (20 ms) later; height 1.
        let b = step(400, 100, 1.0);
        let m = step(400, 120, 1.0);
        let narrow = check(&b, &m, 1e-3, Tube { width: 0.01, time: 0.010 });
        // Ticks 100..120 have model 0 and bench window [k-10, k+10]: the band excludes
        // 0 when the whole window is past the step, i.e. for k in 110..120 → 10 ticks.
        assert_eq!(narrow.outside, 10);
        assert_eq!(narrow.compared, 400);
        let wide = check(&b, &m, 1e-3, Tube { width: 0.01, time: 0.020 });
        assert_eq!(wide.outside, 0);
    }

    #[test]
    fn amplitude_error_beyond_the_width_counts() {
        let b = vec![1.0; 100];
        let mut m = vec![1.0; 100];
        for v in m.iter_mut().skip(50).take(25) {
            *v = 1.2;
        }
        let r = check(&b, &m, 1e-3, Tube { width: 0.1, time: 0.05 });
        assert_eq!(r.outside, 25);
        assert!((r.fraction() - 0.25).abs() < 1e-12);
        let r = check(&b, &m, 1e-3, Tube { width: 0.25, time: 0.0 });
        assert_eq!(r.outside, 0);
    }

    #[test]
    fn nan_bench_samples_are_skipped() {
        let mut b = vec![0.0; 10];
        b[3] = f64::NAN;
        let m = vec![0.0; 10];
        let r = check(&b, &m, 1e-3, Tube { width: 0.0, time: 0.0 });
        assert_eq!(r.compared, 9);
        assert_eq!(r.outside, 0);
    }

    #[test]
    fn sliding_extremes_match_brute_force() {
        let v: Vec<f64> = (0..200).map(|k| ((k * 37 % 101) as f64).sin()).collect();
        for w in [0, 1, 5, 17] {
            let lo = sliding_extreme(&v, w, 1.0);
            let hi = sliding_extreme(&v, w, -1.0);
            for k in 0..v.len() {
                let win = &v[k.saturating_sub(w)..(k + w + 1).min(v.len())];
                assert_eq!(lo[k], win.iter().copied().fold(f64::INFINITY, f64::min));
                assert_eq!(hi[k], win.iter().copied().fold(f64::NEG_INFINITY, f64::max));
            }
        }
    }
}
