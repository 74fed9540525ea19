//! The plain baseline of the valve-timing acceptance ("10 %/90 % crossings by linear
//! interpolation"): per command edge of the valve under test (timed at the command's
//! `t_sent`, else its tick's `t`), the level before = the mean of the 20 samples
//! before the edge, the level after = the mean of the last 20 samples before the next
//! edge (or the window's end); the first samples past 10 % and 90 % of the change,
//! interpolated linearly with the sample before. Mean over the cycles. Test code only.
#![allow(dead_code)]

use identify::input::Dataset;
use std::collections::BTreeMap;

/// `[t_SOD, t_SOR, t_SCD, t_SCR]` per valve name (mean over the edges; NaN where no
/// edge gave a crossing).
pub fn fit(ds: &Dataset) -> BTreeMap<String, [f64; 4]> {
    let s = &ds.rec.sensors;
    let t = s.t();
    let cmd = &ds.rec.command;
    let ct = cmd.t();
    let sent = cmd.f64("t_sent");
    let mut sums: BTreeMap<String, [(f64, usize); 4]> = BTreeMap::new();
    for ph in ds.rec.phases().iter().filter(|p| p.experiment() == Some("valve-timing")) {
        let Some(valve) = ph.str("valve") else { continue };
        let p = s.f64(ph.str("pressure").unwrap_or("p_v1")).expect("pressure channel");
        let c = cmd.f64(valve).expect("command column");
        let a = ct.partition_point(|&x| x < ph.t_start).max(1);
        let b = ph.t_end.map_or(ct.len(), |e| ct.partition_point(|&x| x <= e));
        let edges: Vec<(f64, bool)> = (a..b)
            .filter(|&i| (c[i - 1] > 0.5) != (c[i] > 0.5))
            .map(|i| (sent.map_or(ct[i], |s| s[i]), c[i] > 0.5))
            .collect();
        let end = ph.t_end.map_or(t.len(), |e| t.partition_point(|&x| x <= e));
        for (m, &(te, on)) in edges.iter().enumerate() {
            let k = t.partition_point(|&x| x < te);
            let next = edges.get(m + 1).map_or(end, |e| t.partition_point(|&x| x < e.0));
            if k < 20 || next < k + 40 {
                continue;
            }
            let before = p[k - 20..k].iter().sum::<f64>() / 20.0;
            let after = p[next - 20..next].iter().sum::<f64>() / 20.0;
            let d = after - before;
            let cross = |level: f64| {
                let j = (k..next).find(|&j| (p[j] - level) * d.signum() >= 0.0)?;
                (j > 0).then(|| t[j - 1] + (level - p[j - 1]) / (p[j] - p[j - 1]) * (t[j] - t[j - 1]))
            };
            let (Some(t10), Some(t90)) = (cross(before + 0.1 * d), cross(before + 0.9 * d)) else { continue };
            let e = sums.entry(valve.to_string()).or_default();
            let i = if on { 0 } else { 2 };
            e[i].0 += t10 - te;
            e[i].1 += 1;
            e[i + 1].0 += t90 - t10;
            e[i + 1].1 += 1;
        }
    }
    sums.into_iter().map(|(v, s)| (v, s.map(|(sum, n)| if n > 0 { sum / n as f64 } else { f64::NAN }))).collect()
}
