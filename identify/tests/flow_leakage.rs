//! `identify flow-coefficient` and `identify pump-leakage` on simulated benches with
//! known valve flow coefficients, pump displacements and leakage.

mod common;

use common::*;
use model::rig::{PumpLeakage, Rig, Valve};
use std::sync::OnceLock;

const VALVES: [Valve; 2] = [Valve::PA, Valve::P1];

fn flow_traces() -> &'static [(Rig, Trace); 2] {
    static T: OnceLock<[(Rig, Trace); 2]> = OnceLock::new();
    T.get_or_init(|| {
        let (a, b) = (truth_a(), truth_b());
        let (ta, tb) = (flow_trace(&a, &VALVES), flow_trace(&b, &VALVES));
        [(a, ta), (b, tb)]
    })
}

fn leak_traces() -> &'static [(Rig, Trace); 2] {
    static T: OnceLock<[(Rig, Trace); 2]> = OnceLock::new();
    T.get_or_init(|| {
        let (a, b) = (truth_a(), truth_b());
        let nominal = model::rig::reference::ufsc();
        let (ta, tb) = (leakage_trace(&a, &[0, 1], &nominal), leakage_trace(&b, &[0, 1], &nominal));
        [(a, ta), (b, tb)]
    })
}

#[test]
fn flow_coefficients_within_two_percent_for_two_truths_and_seeds() {
    let dir = tempfile::tempdir().unwrap();
    for (ti, (truth, tr)) in flow_traces().iter().enumerate() {
        for seed in [1, 2] {
            let p = dir.path().join(format!("q{ti}-{seed}.mcap"));
            tr.write(&p, seed, "flow-coefficient", |_, _| {});
            let r = identify::flow::identify(&dataset(&p)).unwrap();
            for w in &r.warnings {
                eprintln!("truth {ti} seed {seed} warning: {w}");
            }
            for v in VALVES {
                let f = &r.valves[v.name()];
                for (fwd, d) in [(true, f.d12.as_ref().unwrap()), (false, f.d21.as_ref().unwrap())] {
                    let want = truth.valve(v).k_v(fwd, truth.fluid.density);
                    let e = (d.k_v - want) / want;
                    eprintln!(
                        "truth {ti} seed {seed} {} {}: k_v {:.5e} ± {:.1e}, true {want:.5e}, error {:+.3} % ({:+.2} se), n = {:.3}, c_d {:.4}, chi2 {:.2}",
                        v.name(),
                        if fwd { "12" } else { "21" },
                        d.k_v,
                        d.se_k_v,
                        100.0 * e,
                        (d.k_v - want) / d.se_k_v,
                        d.n,
                        d.c_d,
                        d.chi2_red
                    );
                    assert!(e.abs() < 0.02, "k_v error {e}");
                    assert_eq!(d.points.len(), FLOWS.len());
                    let cd = if fwd { truth.valve(v).c_d12 } else { truth.valve(v).c_d21 };
                    assert!((d.c_d - cd).abs() < 0.02 * cd);
                    assert!((d.n - 0.5).abs() < 0.05, "exponent {}", d.n);
                }
            }
        }
    }
}

#[test]
fn flow_coefficient_standard_errors_are_honest() {
    let dir = tempfile::tempdir().unwrap();
    let (_, tr) = &flow_traces()[0];
    let mut est = Vec::new();
    let mut se = Vec::new();
    for seed in 0..12 {
        let p = dir.path().join(format!("h{seed}.mcap"));
        tr.write(&p, 200 + seed, "flow-coefficient", |_, _| {});
        let r = identify::flow::identify(&dataset(&p)).unwrap();
        let d = r.valves["V_PA"].d12.clone().unwrap();
        est.push(d.k_v);
        se.push(d.se_k_v);
    }
    let n = est.len() as f64;
    let m = est.iter().sum::<f64>() / n;
    let spread = (est.iter().map(|e| (e - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let rse = (se.iter().map(|s| s * s).sum::<f64>() / n).sqrt();
    eprintln!("k_v spread {spread:.3e}, reported {rse:.3e}, ratio {:.2}", spread / rse);
    assert!((0.5..=2.0).contains(&(spread / rse)));
}

#[test]
fn pump_displacement_and_leakage_for_two_truths_and_seeds() {
    let dir = tempfile::tempdir().unwrap();
    for (ti, (truth, tr)) in leak_traces().iter().enumerate() {
        for seed in [1, 2] {
            let p = dir.path().join(format!("l{ti}-{seed}.mcap"));
            tr.write(&p, seed, "pump-leakage", |_, _| {});
            let r = identify::leakage::identify(&dataset(&p)).unwrap();
            for w in &r.warnings {
                eprintln!("truth {ti} seed {seed} warning: {w}");
            }
            for i in [0usize, 1] {
                let f = &r.pumps[&(i as u32 + 1)];
                let d = truth.pump.pumps[i].displacement;
                let PumpLeakage::Laminar(k) = truth.pump.pumps[i].leakage else { panic!() };
                let (ed, ek) = ((f.d - d) / d, (f.k - k) / k);
                eprintln!(
                    "truth {ti} seed {seed} pump {}: D {:.5e} ± {:.1e} (true {d:.4e}, {:+.3} %), k {:.4e} ± {:.1e} (true {k:.3e}, {:+.2} %, {:+.2} se)",
                    i + 1,
                    f.d,
                    f.se.0,
                    100.0 * ed,
                    f.k,
                    f.se.1,
                    100.0 * ek,
                    (f.k - k) / f.se.1
                );
                assert!(ed.abs() < 0.01 && ek.abs() < 0.05, "D {ed}, k {ek}");
                assert_eq!(f.d_nominal, Some(model::rig::reference::ufsc().pump.pumps[i].displacement));
                for pt in &f.points {
                    let eta = 1.0 - k * pt.dp / (d * truth.pump.speed);
                    assert!((f.eta_v(pt) - eta).abs() < 0.01, "eta {} vs {eta}", f.eta_v(pt));
                }
            }
        }
    }
}

#[test]
fn leakage_standard_errors_are_honest() {
    let dir = tempfile::tempdir().unwrap();
    let (_, tr) = &leak_traces()[0];
    let mut est = Vec::new();
    for seed in 0..12 {
        let p = dir.path().join(format!("h{seed}.mcap"));
        tr.write(&p, 300 + seed, "pump-leakage", |_, _| {});
        let r = identify::leakage::identify(&dataset(&p)).unwrap();
        let f = &r.pumps[&1];
        est.push((f.d, f.k, f.se.0, f.se.1));
    }
    let n = est.len() as f64;
    for (k, name) in ["D", "k"].iter().enumerate() {
        let val = |e: &(f64, f64, f64, f64)| if k == 0 { e.0 } else { e.1 };
        let se = |e: &(f64, f64, f64, f64)| if k == 0 { e.2 } else { e.3 };
        let m = est.iter().map(val).sum::<f64>() / n;
        let spread = (est.iter().map(|e| (val(e) - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let rse = (est.iter().map(|e| se(e).powi(2)).sum::<f64>() / n).sqrt();
        eprintln!("{name}: spread {spread:.3e}, reported {rse:.3e}, ratio {:.2}", spread / rse);
        assert!((0.5..=2.0).contains(&(spread / rse)), "{name}");
    }
}
