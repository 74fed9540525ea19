//! The plain baseline of the friction acceptance (issue: "a plain least-squares fit
//! of all windows, written in an afternoon"): per `friction` window the mean F_h and
//! the slope of x over the window's second half — no steadiness detection, no
//! weights, no outlier handling — and an unweighted least-squares fit of the same
//! Stribeck curve |F| = F_C + (F_S − F_C)·exp(−(|v|/v_s)²) + σ2·|v| (α = 2) per
//! direction. Test code only: the tool must beat it, it is not part of the tool.
#![allow(dead_code)]

use identify::input::Dataset;

/// One window reduced the plain way: (|v|, |F|, direction positive).
pub fn points(ds: &Dataset) -> Vec<(f64, f64, bool)> {
    let a = ds.rig.rig.cylinder.areas;
    let s = &ds.rec.sensors;
    let t = s.t();
    let col = |n: &str| s.f64(n).expect("channel");
    let (x, pa, pb, pc, pd) = (col("x"), col("p_A"), col("p_B"), col("p_C"), col("p_D"));
    let mut out = Vec::new();
    for ph in ds.rec.phases().iter().filter(|p| p.experiment() == Some("friction")) {
        let pos = ph.str("direction") == Some("+");
        let i0 = t.partition_point(|&v| v < ph.t_start);
        let i1 = ph.t_end.map_or(t.len(), |e| t.partition_point(|&v| v <= e));
        let h = (i0 + i1) / 2;
        if i1 < h + 10 {
            continue;
        }
        let idx: Vec<usize> = (h..i1).filter(|&i| x[i].is_finite() && pa[i].is_finite() && pd[i].is_finite()).collect();
        let n = idx.len() as f64;
        let tm = idx.iter().map(|&i| t[i]).sum::<f64>() / n;
        let xm = idx.iter().map(|&i| x[i]).sum::<f64>() / n;
        let stt: f64 = idx.iter().map(|&i| (t[i] - tm).powi(2)).sum();
        let v = idx.iter().map(|&i| (t[i] - tm) * (x[i] - xm)).sum::<f64>() / stt;
        let f = idx.iter().map(|&i| a[0] * pa[i] - a[1] * pb[i] + a[2] * pc[i] - a[3] * pd[i]).sum::<f64>() / n;
        out.push((v.abs(), f.abs(), pos));
    }
    out
}

/// (F_S, F_C, v_s, σ2) per direction, positive first (NaN where the fit fails).
pub fn fit(ds: &Dataset) -> [(f64, f64, f64, f64); 2] {
    let pts = points(ds);
    [true, false].map(|pos| {
        let (v, f): (Vec<f64>, Vec<f64>) = pts.iter().filter(|p| p.2 == pos).map(|p| (p.0, p.1)).unzip();
        if v.len() < 5 {
            return (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
        }
        let model = |th: &[f64], v: f64| th[1] + (th[0] - th[1]) * (-(v / th[2]).powi(2)).exp() + th[3] * v;
        let fmax = f.iter().cloned().fold(f64::MIN, f64::max);
        let fmin = f.iter().cloned().fold(f64::MAX, f64::min);
        let vmed = {
            let mut s = v.clone();
            s.sort_by(f64::total_cmp);
            s[s.len() / 2]
        };
        let starts: Vec<Vec<f64>> = [0.3, 1.0, 3.0].iter().map(|m| vec![fmax, 0.8 * fmin, vmed * m, 1000.0]).collect();
        let tr = [identify::fit::Transform::Positive; 4];
        match identify::fit::fit(&model, &v, &f, &vec![1.0; v.len()], &starts, &tr, false) {
            Ok(r) => (r.theta[0], r.theta[1], r.theta[2], r.theta[3]),
            Err(_) => (f64::NAN, f64::NAN, f64::NAN, f64::NAN),
        }
    })
}
