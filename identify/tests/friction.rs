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
            let r = identify(&dataset(&p), &Options { dynamic: true, ..Default::default() }).unwrap();
            for w in &r.warnings {
                eprintln!("truth {ti} seed {seed} warning: {w}");
            }
            // Asked for, but no breakaway search in these maps: no dynamic fit, and a
            // warning says why.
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

#[path = "../../tests/baselines/friction.rs"]
mod friction_baseline;

/// How a window of the foreign recording is driven.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Shape {
    Whole,
    SecondHalf,
    Middle,
}

/// A friction map as another acquisition program records it: other window lengths
/// (0.6–1.6 s, 120 ms of rest between), several windows steady only in their second
/// half (the force creeps up over the first half) or only in a middle part (up over
/// the first 30 %, down again over the last 30 %).
fn partly_steady_trace(truth: &Rig) -> Trace {
    use model::circuits::friction_bench::{FrictionBench, FrictionBenchSetup};
    use model::components::lugre::steady_state_force;
    use recording::Setpoint;
    const WINDOWS: [(f64, f64, Shape); 11] = [
        (0.004, 1.6, Shape::Whole),
        (0.007, 1.4, Shape::SecondHalf),
        (0.011, 1.2, Shape::Whole),
        (0.017, 1.2, Shape::Middle),
        (0.025, 1.0, Shape::SecondHalf),
        (0.035, 0.9, Shape::Whole),
        (0.05, 0.9, Shape::Middle),
        (0.07, 0.8, Shape::SecondHalf),
        (0.09, 0.8, Shape::Whole),
        (0.12, 0.7, Shape::Middle),
        (0.16, 0.6, Shape::Whole),
    ];
    let ch = ["p_A", "p_B", "p_C", "p_D", "x"];
    let mut tr = Trace::new(&ch, &[PRESSURE, PRESSURE, PRESSURE, PRESSURE, POSITION]);
    let a = truth.cylinder.areas;
    let (a_f, a_b) = (a[0] + a[2], a[1] + a[3]);
    let s3: f64 = a.iter().map(|x| x.powi(3)).sum();
    let p0 = 20e5;
    for (w, &(speed, dur, shape)) in WINDOWS.iter().flat_map(|w| [w, w]).enumerate() {
        let dir = if w % 2 == 0 { 1.0 } else { -1.0 };
        let v = dir * speed;
        let k = a[0] * speed / 4e5f64.sqrt();
        let f = steady_state_force(&truth.friction, v);
        let (p_ac, p_bd) = if dir > 0.0 {
            ((f + a_b * p0 + s3 * (v / k).powi(2)) / a_f, p0)
        } else {
            (p0, (a_f * p0 + s3 * (v / k).powi(2) - f) / a_b)
        };
        let rest = (p0, p0 * a_f / a_b);
        let x0 = 0.1 - dir * 0.045;
        let mut b = FrictionBench::new(truth, FrictionBenchSetup { supply_k: k }, x0, p0, Default::default());
        let row = |b: &FrictionBench| {
            let s = b.state();
            vec![s.p_chambers[0], s.p_chambers[1], s.p_chambers[2], s.p_chambers[3], s.x]
        };
        b.set_pressures(rest.0, rest.1);
        let sp0 = Setpoint { p_ac_set: Some(rest.0), p_bd_set: Some(rest.1), ..Default::default() };
        for _ in 0..120 {
            let t = b.integ.t + 1e-3;
            b.advance(t).unwrap();
            tr.push(row(&b), [0; 11], sp0);
        }
        tr.phase_start(
            "map point",
            serde_json::json!({"experiment": "friction", "direction": if dir > 0.0 { "+" } else { "-" }}),
        );
        let n = (dur * 1000.0) as usize;
        for j in 0..n {
            let u = j as f64 / n as f64;
            let l = match shape {
                Shape::Whole => 1.0,
                Shape::SecondHalf => (0.6 + 0.4 * u / 0.5).min(1.0),
                Shape::Middle if u < 0.3 => 0.6 + 0.4 * u / 0.3,
                Shape::Middle if u < 0.7 => 1.0,
                Shape::Middle => 1.0 - 0.35 * (u - 0.7) / 0.3,
            };
            let (pa, pb) =
                if dir > 0.0 { (rest.0 + l * (p_ac - rest.0), p_bd) } else { (p_ac, rest.1 + l * (p_bd - rest.1)) };
            b.set_pressures(pa, pb);
            let t = b.integ.t + 1e-3;
            b.advance(t).unwrap();
            tr.push(row(&b), [0; 11], Setpoint { p_ac_set: Some(pa), p_bd_set: Some(pb), ..Default::default() });
        }
        tr.phase_end("map point");
    }
    tr
}

/// The acceptance on a partly-steady foreign recording: every window gives
/// its steady part, and per parameter the worst error over the directions is at most
/// half the plain baseline's, or within the tolerance where the baseline is already
/// within a quarter of it.
#[test]
fn partly_steady_windows_contribute_their_steady_part() {
    let truth = truth_a();
    let tr = partly_steady_trace(&truth);
    let dir = tempfile::tempdir().unwrap();
    let tol = [0.03, 0.03, 0.10, 0.05];
    let names = ["F_S", "F_C", "v_s", "sigma2"];
    let mut failures = Vec::new();
    for seed in [1, 2] {
        let p = dir.path().join(format!("foreign-{seed}.mcap"));
        tr.write(&p, seed, "friction-map", |_, _| {});
        let ds = dataset(&p);
        let r = identify(&ds, &Options::default()).unwrap();
        let skipped: Vec<&String> = r.warnings.iter().filter(|w| w.contains("skipped")).collect();
        assert!(skipped.is_empty(), "seed {seed}: {skipped:?}");
        assert_eq!(r.points.len(), 22, "seed {seed}: every window contributes");
        let base = friction_baseline::fit(&ds);
        let sets = [truth.friction.positive, truth.friction.negative];
        let fits = [r.positive.as_ref().unwrap(), r.negative.as_ref().unwrap()];
        for k in 0..4 {
            let (mut tool, mut bl) = (0.0f64, 0.0f64);
            for d in 0..2 {
                let s = sets[d];
                let want = [s.f_s, s.f_c, s.v_s, s.sigma2][k];
                let f = fits[d];
                let got = [f.f_s, f.f_c, f.v_s, f.sigma2][k];
                let b = [base[d].0, base[d].1, base[d].2, base[d].3][k];
                tool = tool.max(((got - want) / want).abs());
                bl = bl.max(((b - want) / want).abs());
            }
            eprintln!("foreign seed {seed} {}: tool {:.2} %, baseline {:.2} %", names[k], 100.0 * tool, 100.0 * bl);
            let ok = tool <= 0.5 * bl || (bl <= 0.25 * tol[k] && tool <= tol[k]);
            if !ok {
                failures.push(format!(
                    "seed {seed} {}: tool {:.2} % against {:.2} %",
                    names[k],
                    100.0 * tool,
                    100.0 * bl
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
