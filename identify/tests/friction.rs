//! `identify friction` on simulated friction maps with known LuGre parameters.

mod common;

use common::*;
use identify::friction::{identify, Options};
use model::rig::{LuGreSet, Rig};
use std::sync::OnceLock;

fn traces() -> &'static [(Rig, Trace); 2] {
    static T: OnceLock<[(Rig, Trace); 2]> = OnceLock::new();
    T.get_or_init(|| {
        let a = truth_a();
        let b = truth_b();
        let (ta, tb) = std::thread::scope(|s| {
            let ha = s.spawn(|| friction_trace(&a));
            let hb = s.spawn(|| friction_trace(&b));
            (ha.join().unwrap(), hb.join().unwrap())
        });
        [(a, ta), (b, tb)]
    })
}

fn check(set: &LuGreSet, f: &identify::friction::DirectionFit, tag: &str) -> Vec<f64> {
    let truth = [set.f_s, set.f_c, set.v_s, set.sigma2];
    let got = [f.f_s, f.f_c, f.v_s, f.sigma2];
    let tol = [0.03, 0.03, 0.10, 0.05];
    let mut rel = Vec::new();
    for k in 0..4 {
        let e = (got[k] - truth[k]) / truth[k];
        eprintln!(
            "{tag} {}: fitted {:.5e} ± {:.2e}, true {:.5e}, error {:+.3} % ({:+.2} stderr)",
            identify::friction::DirectionFit::PARAMS[k],
            got[k],
            f.stderr[k],
            truth[k],
            100.0 * e,
            (got[k] - truth[k]) / f.stderr[k]
        );
        assert!(
            e.abs() < tol[k],
            "{tag} {}: relative error {e:.4} beyond {}",
            identify::friction::DirectionFit::PARAMS[k],
            tol[k]
        );
        rel.push(e);
    }
    rel
}

#[test]
fn recovers_both_truths_for_two_seeds() {
    let dir = tempfile::tempdir().unwrap();
    for (ti, (truth, tr)) in traces().iter().enumerate() {
        for seed in [1, 2] {
            let p = dir.path().join(format!("f{ti}-{seed}.mcap"));
            tr.write(&p, seed, "friction-map", |_, _| {});
            let r = identify(&dataset(&p), &Options::default()).unwrap();
            for w in &r.warnings {
                eprintln!("truth {ti} seed {seed} warning: {w}");
            }
            // No breakaway search in these maps: no dynamic fit, and a warning says why.
            assert!(r.dynamic.is_none());
            assert!(r.warnings.iter().any(|w| w.contains("dynamic LuGre fit not made")), "{:?}", r.warnings);
            let pos = r.positive.as_ref().expect("positive fit");
            let neg = r.negative.as_ref().expect("negative fit");
            check(&truth.friction.positive, pos, &format!("truth {ti} seed {seed} +"));
            check(&truth.friction.negative, neg, &format!("truth {ti} seed {seed} -"));
            assert_eq!(pos.points + neg.points, 2 * FRICTION_SPEEDS.len());
            assert_eq!(pos.alpha, 2.0);
            assert_eq!(pos.sigma0, 5e6, "sigma0 from the rig");
            let rule = 2.0 * (5e6f64 * 27.0).sqrt() - pos.sigma2;
            assert!((pos.sigma1 - rule).abs() < 1e-9);
        }
    }
}

#[test]
fn standard_errors_are_honest_over_seeds() {
    let dir = tempfile::tempdir().unwrap();
    let (_, tr) = &traces()[0];
    let seeds = 12;
    let mut est: Vec<[f64; 8]> = Vec::new();
    let mut se: Vec<[f64; 8]> = Vec::new();
    for seed in 0..seeds {
        let p = dir.path().join(format!("h{seed}.mcap"));
        tr.write(&p, 100 + seed, "friction-map", |_, _| {});
        let r = identify(&dataset(&p), &Options::default()).unwrap();
        let (a, b) = (r.positive.unwrap(), r.negative.unwrap());
        est.push([a.f_s, a.f_c, a.v_s, a.sigma2, b.f_s, b.f_c, b.v_s, b.sigma2]);
        let (x, y) = (&a.stderr, &b.stderr);
        se.push([x[0], x[1], x[2], x[3], y[0], y[1], y[2], y[3]]);
        std::fs::remove_file(&p).unwrap();
    }
    for k in 0..8 {
        let m = est.iter().map(|e| e[k]).sum::<f64>() / seeds as f64;
        let spread = (est.iter().map(|e| (e[k] - m).powi(2)).sum::<f64>() / (seeds - 1) as f64).sqrt();
        let mean_se = (se.iter().map(|s| s[k] * s[k]).sum::<f64>() / seeds as f64).sqrt();
        let ratio = spread / mean_se;
        eprintln!("param {k}: spread {spread:.3e}, reported stderr {mean_se:.3e}, ratio {ratio:.2}");
        assert!((0.5..=2.0).contains(&ratio), "param {k}: spread/stderr = {ratio:.2}");
    }
}

#[test]
fn free_alpha_is_fitted_near_two() {
    let dir = tempfile::tempdir().unwrap();
    let (_, tr) = &traces()[0];
    let p = dir.path().join("a.mcap");
    tr.write(&p, 5, "friction-map", |_, _| {});
    let r = identify(&dataset(&p), &Options { free_alpha: true, ..Default::default() }).unwrap();
    let pos = r.positive.unwrap();
    eprintln!("alpha = {} ± {}", pos.alpha, pos.stderr[4]);
    assert!(pos.alpha_fitted && (pos.alpha - 2.0).abs() < 0.3);
}

#[test]
fn one_direction_missing_and_end_stop_windows_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let (_, tr) = &traces()[0];
    // Keep only the positive windows; pin the position of one window at the stop.
    let mut t2 = tr.clone();
    t2.events.retain(|(_, e)| !e.data.get("direction").is_some_and(|d| d == "-"));
    // Drop phase_end events of the removed phases: pair by order.
    let mut fixed = Vec::new();
    let mut open = false;
    for e in t2.events.drain(..) {
        match e.1.kind {
            recording::EventKind::PhaseStart => {
                open = true;
                fixed.push(e);
            }
            recording::EventKind::PhaseEnd if open => {
                open = false;
                fixed.push(e);
            }
            _ => {}
        }
    }
    t2.events = fixed;
    let first = t2.events[0].0;
    let end = t2.events[1].0;
    let p = dir.path().join("one.mcap");
    t2.write(&p, 3, "friction-map", |i, row| {
        if i >= first && i <= end {
            row[4] = 0.2; // rod at the end stop
        }
    });
    let r = identify(&dataset(&p), &Options::default()).unwrap();
    assert!(r.negative.is_none());
    assert!(r.positive.is_some());
    let all = r.warnings.join("\n");
    eprintln!("{all}");
    assert!(all.contains("negative: no usable window"), "{all}");
    assert!(all.contains("end stop") || all.contains("does not move"), "{all}");
    assert!(all.contains(&format!("t = {:.3} s", first as f64 * 1e-3)), "window named: {all}");
}
