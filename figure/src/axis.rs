//! Axis helpers every plot of the tools shares: the data range with a margin, and
//! tick labels with as many decimals as the step between them needs (so an axis
//! reads "800", not "800.0", and never "-0").

/// (lo, hi) of the finite values, padded by `frac` of the span (at least `floor`
/// relative to the values); (0, 1) when there are none.
pub fn padded_range(vals: impl Iterator<Item = f64>, frac: f64, floor: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * frac).max(floor * (1.0 + hi.abs()));
    (lo - pad, hi + pad)
}

/// The step between the tick labels plotters puts on an axis spanning `lo..hi` with
/// at most `n` labels (its algorithm for `f64` ranges: a power of ten, divided by
/// 2, 5 or 10 while the labels stay at most `n`).
pub fn tick_step(lo: f64, hi: f64, n: usize) -> f64 {
    let span = hi - lo;
    if !(span.is_finite() && span > f64::EPSILON) || n == 0 {
        return 1.0;
    }
    let rem = |a: f64, b: f64| {
        let r = a - (a / b).floor() * b;
        if (r - b).abs() < f64::EPSILON {
            0.0
        } else {
            r
        }
    };
    let mut scale = 10f64.powf(span.log10().floor());
    if 1 + (span / scale).floor() as usize > n {
        scale *= 10.0;
    }
    for _ in 0..40 {
        let old = scale;
        for nxt in [2.0, 5.0, 10.0] {
            let mut left = lo - rem(lo, old / nxt);
            if left < lo {
                left += old / nxt;
            }
            let right = hi - rem(hi, old / nxt);
            if (1.0 + (right - left) / old * nxt).round() as usize > n {
                return scale;
            }
            scale = old / nxt;
        }
    }
    scale
}

/// Decimals the tick labels of `lo..hi` (at most `n` labels) need, at most `max`.
pub fn tick_decimals(lo: f64, hi: f64, n: usize, max: usize) -> usize {
    (-(tick_step(lo, hi, n).log10() + 1e-9).floor()).clamp(0.0, max as f64) as usize
}

/// `v` with `d` decimals, "0" rather than "-0.00".
pub fn fixed_label(v: f64, d: usize) -> String {
    let s = format!("{v:.d$}");
    if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        "0".into()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_and_labels_follow_plotters() {
        assert_eq!(tick_step(-790.0, 830.0, 10), 200.0);
        assert_eq!(tick_decimals(0.0, 0.3, 10, 6), 2);
        assert_eq!(fixed_label(-0.0001, 2), "0");
        assert_eq!(fixed_label(12.5, 1), "12.5");
        let (lo, hi) = padded_range([1.0, 3.0, f64::NAN].into_iter(), 0.05, 1e-12);
        assert!((lo - 0.9).abs() < 1e-12 && (hi - 3.1).abs() < 1e-12);
        assert_eq!(padded_range(std::iter::empty(), 0.05, 1e-12), (0.0, 1.0));
    }
}
