//! Fixed-displacement pump: theoretical flow `q_i = D_i·n` from suction into the
//! outlet, minus internal leakage `q_leak(Δp)` back to suction, `Δp = p_out − p_suction`.
//! Leakage is laminar (`k·Δp`) or a table (linear interpolation through the points,
//! from (0, 0) when the table starts above zero, linear extrapolation past the ends).

use super::Flow;
use crate::rig::PumpLeakage;

/// Leakage flow at pressure rise `dp` and its derivative `(q, dq/dΔp)`.
pub fn leakage(leak: &PumpLeakage, dp: f64) -> (f64, f64) {
    match leak {
        PumpLeakage::Laminar(k) => (k * dp, *k),
        PumpLeakage::Table(points) => table_leakage(points, dp),
    }
}

fn table_leakage(points: &[(f64, f64)], dp: f64) -> (f64, f64) {
    // Segment list with an implicit (0, 0) origin when the table starts above zero.
    let origin = points.first().is_none_or(|p| p.0 > 0.0);
    let at = |i: usize| -> (f64, f64) {
        if origin {
            if i == 0 {
                (0.0, 0.0)
            } else {
                points[i - 1]
            }
        } else {
            points[i]
        }
    };
    let n = points.len() + usize::from(origin);
    if n < 2 {
        return (0.0, 0.0);
    }
    let mut i = 0;
    while i + 2 < n && dp > at(i + 1).0 {
        i += 1;
    }
    let (x0, y0) = at(i);
    let (x1, y1) = at(i + 1);
    let slope = (y1 - y0) / (x1 - x0);
    (y0 + slope * (dp - x0), slope)
}

/// Net flow delivered into the outlet (a = outlet, b = suction): `D·n − q_leak(p_a − p_b)`.
/// The returned [`Flow`] is oriented outlet → suction, so `q` is **minus** the delivery.
#[inline]
pub fn flow(displacement: f64, speed: f64, leak: &PumpLeakage, p_out: f64, p_suction: f64) -> Flow {
    let (ql, dql) = leakage(leak, p_out - p_suction);
    Flow { q: -(displacement * speed - ql), dq_dpa: dql, dq_dpb: -dql }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_interpolates_from_origin_and_extrapolates() {
        let t = PumpLeakage::Table(vec![(50e5, 1e-6), (100e5, 3e-6)]);
        assert!((leakage(&t, 25e5).0 - 0.5e-6).abs() < 1e-18);
        assert!((leakage(&t, 75e5).0 - 2e-6).abs() < 1e-18);
        assert!((leakage(&t, 150e5).0 - 5e-6).abs() < 1e-18);
        assert!((leakage(&PumpLeakage::Laminar(1e-12), 1e7).0 - 1e-5).abs() < 1e-18);
    }
}
