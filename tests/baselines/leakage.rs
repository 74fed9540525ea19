//! The plain baseline of the pump-leakage acceptance: per `pump-leakage` window the
//! means of the delivered flow `q_m` and of the pressure rise (outlet − `p_T` when
//! recorded) over the window's second half, then per pump the line
//! `q = D·n − k·Δp` by unweighted least squares (n from the phase data). No
//! steadiness detection, no weights, no lag correction. Test code only.
#![allow(dead_code)]

use identify::input::Dataset;
use std::collections::BTreeMap;

/// `(D, k_leak)` per pump number (1, 2, 3).
pub fn fit(ds: &Dataset) -> BTreeMap<u32, (f64, f64)> {
    let s = &ds.rec.sensors;
    let t = s.t();
    let q = s.f64("q_m").expect("q_m");
    let tank = s.f64("p_T");
    // pump → (speed, [(Δp, q)])
    let mut points: BTreeMap<u32, (f64, Vec<(f64, f64)>)> = BTreeMap::new();
    for ph in ds.rec.phases().iter().filter(|p| p.experiment() == Some("pump-leakage")) {
        let (Some(pump), Some(speed)) = (ph.f64("pump"), ph.f64("speed")) else { continue };
        let pump = pump as u32;
        let outlet = s.f64(&format!("p_{pump}")).expect("outlet pressure");
        let i0 = t.partition_point(|&v| v < ph.t_start);
        let i1 = ph.t_end.map_or(t.len(), |e| t.partition_point(|&v| v <= e));
        let idx: Vec<usize> = ((i0 + i1) / 2..i1).filter(|&i| outlet[i].is_finite() && q[i].is_finite()).collect();
        if idx.len() < 10 {
            continue;
        }
        let n = idx.len() as f64;
        let dp = idx.iter().map(|&i| outlet[i] - tank.map_or(0.0, |p| p[i])).sum::<f64>() / n;
        let qm = idx.iter().map(|&i| q[i]).sum::<f64>() / n;
        points.entry(pump).or_insert((speed, Vec::new())).1.push((dp, qm));
    }
    points
        .into_iter()
        .filter(|(_, (_, p))| p.len() >= 2)
        .map(|(pump, (speed, p))| {
            let n = p.len() as f64;
            let (xm, ym) = (p.iter().map(|a| a.0).sum::<f64>() / n, p.iter().map(|a| a.1).sum::<f64>() / n);
            let sxx: f64 = p.iter().map(|a| (a.0 - xm).powi(2)).sum();
            let slope = p.iter().map(|a| (a.0 - xm) * (a.1 - ym)).sum::<f64>() / sxx;
            let intercept = ym - slope * xm;
            (pump, (intercept / speed, -slope))
        })
        .collect()
}
