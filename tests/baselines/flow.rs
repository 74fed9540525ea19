//! The plain baseline of the flow-coefficient acceptance ("an unweighted least-squares
//! fit of the same windows, as one would write in an afternoon"): per
//! `flow-coefficient` window the means of `q_m` and of the pressure drop over the
//! window's second half, then per valve and direction `q = k_v·√Δp` through the
//! origin by unweighted least squares. No steadiness detection, no weights, no
//! flow-regime check. Test code only: the tool must beat it.
#![allow(dead_code)]

use identify::input::Dataset;
use std::collections::BTreeMap;

/// `k_v` per (valve, direction "12" | "21"), from the windows of `ds`.
pub fn fit(ds: &Dataset) -> BTreeMap<(String, String), f64> {
    let s = &ds.rec.sensors;
    let t = s.t();
    let col = |n: &str| s.f64(n).expect("channel");
    let (p1, p2, q) = (col("p_v1"), col("p_v2"), col("q_m"));
    // (valve, direction) → Σ q·√Δp, Σ Δp
    let mut sums: BTreeMap<(String, String), (f64, f64)> = BTreeMap::new();
    for ph in ds.rec.phases().iter().filter(|p| p.experiment() == Some("flow-coefficient")) {
        let (Some(valve), Some(dir)) = (ph.str("valve"), ph.str("direction")) else { continue };
        let i0 = t.partition_point(|&v| v < ph.t_start);
        let i1 = ph.t_end.map_or(t.len(), |e| t.partition_point(|&v| v <= e));
        let idx: Vec<usize> =
            ((i0 + i1) / 2..i1).filter(|&i| p1[i].is_finite() && p2[i].is_finite() && q[i].is_finite()).collect();
        if idx.len() < 10 {
            continue;
        }
        let n = idx.len() as f64;
        let sign = if dir == "12" { 1.0 } else { -1.0 };
        let dp = idx.iter().map(|&i| sign * (p1[i] - p2[i])).sum::<f64>() / n;
        let qm = idx.iter().map(|&i| q[i]).sum::<f64>() / n;
        if dp <= 0.0 {
            continue;
        }
        let e = sums.entry((valve.to_string(), dir.to_string())).or_default();
        e.0 += qm.abs() * dp.sqrt();
        e.1 += dp;
    }
    sums.into_iter().map(|(k, (num, den))| (k, num / den)).collect()
}
